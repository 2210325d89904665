//! The simulator process of a co-simulated run, `sa2co-sim` (started by `sa2co run`).
//!
//! Owns the [`Env`]. Each step it publishes the state, waits for the guard's command, executes it
//! only when it is marked assessed and is for this run and step, then publishes the transition
//! and the step's telemetry. Lockstep by default; `--realtime-ms P` starts step t at t·P.
//!
//! Training (`sa2co train --cosim`) runs the period `--episodes` times over, resetting the grid
//! between episodes, and after every episode numbered a multiple of `--pause-every` waits for the
//! launcher's go-ahead while the agent and guard write a checkpoint.

use crate::scenario::PRICE_HORIZON;
use crate::{Env, PeriodName, Scenario};
use iceoryx2::port::update_connections::UpdateConnections;
use sa2co_ipc::args::SimArgs;
use sa2co_ipc::msg::*;
use sa2co_ipc::service::{self, open_topic, Ipc, Role, RunId};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown};
use sa2co_ipc::LifeKind;
use sa2co_ipc::{now_ns, topic, Meta, Trace};
use std::process::ExitCode;

type Res<T> = Result<T, String>;

/// The arguments, with the checks clap cannot make.
fn parse_args() -> Res<(SimArgs, PeriodName)> {
    let a: SimArgs = sa2co_ipc::args::from_env("sa2co-sim", "The simulator process of a co-simulated run");
    let period = a.period;
    if a.episodes == 0 || (a.episodes > 1 && (a.steps != 0 || a.repeat)) {
        return Err("--episodes must be at least 1, and several episodes run whole periods (no --steps)".into());
    }
    Ok((a, period))
}

/// A command taken off the topic.
struct Received {
    header: CommandHeader,
    p: Vec<f64>,
    recv_ns: u64,
}

/// The guard's command for step `t`, refusing (and counting) anything else on the topic.
fn command_for(
    sub: &iceoryx2::port::subscriber::Subscriber<Ipc, [f64], CommandHeader>,
    run: RunId,
    t: u64,
    n_ess: usize,
    refused: &mut u32,
) -> Result<Option<Received>, service::Error> {
    while let Some(s) = sub.receive().map_err(service::context("receiving a command"))? {
        let h = *s.user_header();
        let why = if !h.meta.is_for(run.0) {
            "it is for another run or protocol version"
        } else if h.assessed != ASSESSED {
            "it is not marked assessed by the guard"
        } else if h.meta.step != t {
            "it is for another step"
        } else if s.payload().len() != n_ess {
            "it has the wrong number of ESS powers"
        } else {
            return Ok(Some(Received { header: h, p: s.payload().to_vec(), recv_ns: now_ns() }));
        };
        *refused += 1;
        eprintln!("sa2co-sim: step {t}: refused a command for step {} from pid {}: {why}", h.meta.step, h.meta.sender_pid);
    }
    Ok(None)
}

/// (hours of an episode, steps in all) of the run the arguments ask for, in a period of `hours`.
fn step_count(a: &SimArgs, hours: usize) -> Res<(usize, usize)> {
    Ok(match (a.repeat, a.steps) {
        (true, 0) => (hours, hours),
        (true, n) => (hours, n),
        (false, n) => {
            let episode = if n == 0 { hours } else { n };
            if episode > hours {
                return Err(format!("--steps {episode}"));
            }
            (episode, episode * a.episodes as usize)
        }
    })
}

/// What the launcher records of an executed step: the grid's outcome and the command's provenance and latency.
fn telemetry(run: RunId, t: u64, r: &crate::env::StepResult, cmd: &Received, done: u32, refused: u32) -> TelemetryHeader {
    let h = &cmd.header;
    TelemetryHeader {
        meta: Meta::new(run.0, t),
        hour: r.hour as u64,
        cost_gbp: r.cost_gbp,
        reward: r.reward,
        min_vm_pu: r.min_vm_pu,
        max_vm_pu: r.max_vm_pu,
        slack_p_mw: r.slack_p_mw,
        below_pu: r.below_pu,
        above_pu: r.above_pu,
        violations: r.violations as u32,
        generation: h.generation,
        source: h.source,
        reason: h.reason,
        hold_reason: h.hold_reason,
        exact_check: h.exact_check,
        done,
        flagged: h.flagged,
        exact_checks: h.exact_checks,
        _reserved: 0,
        refused,
        trace: Trace { command_sent_ns: h.meta.sent_ns, sim_recv_ns: cmd.recv_ns, ..h.trace },
    }
}

/// Waits for the launcher's `kind` message (`None`: stopped first).
fn wait_for(inbox: &Inbox, stop: &Shutdown, life_sub: &iceoryx2::port::subscriber::Subscriber<Ipc, Lifecycle, ()>, run: RunId, kind: LifeKind) -> Res<Option<()>> {
    inbox
        .until(None, stop, || {
            while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
                if m.is(run.0, kind) {
                    return Ok(Some(()));
                }
            }
            Ok(None)
        })
        .map_err(|x| x.to_string())
}

fn run((a, period): (SimArgs, PeriodName)) -> Res<()> {
    let stop = Shutdown::install().map_err(|e| e.to_string())?;
    let sc = Scenario::load_with(&a.scenario, &a.stress).map_err(|e| format!("loading scenario {}: {e}", a.scenario.display()))?;
    let mut env = Env::new(&sc, period).map_err(|e| e.to_string())?;
    let (hours, steps) = step_count(&a, env.hours()).map_err(|e| format!("{e}: the {period} period of {} has {} hours (--repeat loops over it)", sc.name, env.hours()))?;
    let layout = env.layout();
    let (n_obs, n_ess) = (layout.len(), layout.n_ess);
    let e = |x: service::Error| x.to_string();
    let node = service::node(Role::Sim, a.run).map_err(e)?;
    let state_pub = service::publisher::<topic::State>(&open_topic::<topic::State>(&node, a.run).map_err(e)?, n_obs + 2 * n_ess).map_err(e)?;
    let commands = open_topic::<topic::Command>(&node, a.run).map_err(e)?;
    let command_sub = commands.subscriber_builder().create().map_err(|x| format!("subscribing to commands: {x:?}"))?;
    let transition_pub = service::publisher::<topic::Transition>(&open_topic::<topic::Transition>(&node, a.run).map_err(e)?, 2 * n_obs + n_ess).map_err(e)?;
    let telemetry_pub = service::publisher::<topic::Telemetry>(&open_topic::<topic::Telemetry>(&node, a.run).map_err(e)?, 2 * n_ess).map_err(e)?;
    let inbox = Inbox::new(&service::open_wake(&node, a.run, Role::Sim).map_err(e)?, a.spin).map_err(e)?;
    let agent = Doorbell::new(&service::open_wake(&node, a.run, Role::Agent).map_err(e)?, a.spin).map_err(e)?;
    let life = service::open_lifecycle(&node, a.run).map_err(e)?;
    let life_pub = life.publisher_builder().create().map_err(|x| format!("creating the lifecycle publisher: {x:?}"))?;
    let life_sub = life.subscriber_builder().create().map_err(|x| format!("subscribing to the lifecycle: {x:?}"))?;
    let ready = Lifecycle::new(a.run.0, 0, LifeKind::Ready, Role::Sim, 0);
    life_pub.send_copy(ready).map_err(|x| format!("announcing readiness: {x:?}"))?;
    let launcher_says = |kind: LifeKind| wait_for(&inbox, &stop, &life_sub, a.run, kind);
    if launcher_says(LifeKind::Start)?.is_none() {
        return Ok(());
    }

    let t0 = now_ns();
    let mut obs = Vec::new();
    let mut next = Vec::new();
    env.observe(&mut obs);
    let state_header = |t: u64, hour: usize| StateHeader {
        meta: Meta::new(a.run.0, t),
        hour: hour as u64,
        steps: steps as u64,
        n_obs: n_obs as u32,
        n_bus: layout.n_bus as u32,
        n_ess: n_ess as u32,
        n_wt: layout.n_wt as u32,
        n_pv: layout.n_pv as u32,
        price_horizon: PRICE_HORIZON as u32,
    };
    for t in 0..steps as u64 {
        if a.realtime_ms > 0 {
            let due = t0 + t * a.realtime_ms * 1_000_000;
            std::thread::sleep(std::time::Duration::from_nanos(due.saturating_sub(now_ns())));
        }
        let bounds = (&obs[layout.p_min()], &obs[layout.p_max()]);
        service::send(&state_pub, state_header(t, env.hour()), &[&obs, bounds.0, bounds.1]).map_err(e)?;
        agent.ring().map_err(e)?;
        let mut refused = 0;
        let deadline = now_ns() + a.command_timeout_ms * 1_000_000;
        // Guard gone: nothing is executed until an assessed command comes (a restarted guard
        // takes over from the state in hand, delivered to it as history when it connects).
        let poll = || {
            let c = command_for(&command_sub, a.run, t, n_ess, &mut refused)?;
            if c.is_none() {
                state_pub.update_connections().map_err(service::context("connecting a new subscriber to the state"))?;
            }
            Ok(c)
        };
        let Some(cmd) = inbox.until(Some(deadline), &stop, poll).map_err(e)? else {
            if stop.requested() {
                return Ok(());
            }
            return Err(format!("no assessed command for step {t} within {} ms: is the guard running?", a.command_timeout_ms));
        };
        let r = env.step(&cmd.p).map_err(|x| format!("step {t}: the grid refused the guard's command: {x}"))?;
        if a.repeat && env.done() {
            env.rewind();
        }
        env.observe(&mut next);
        let done = u32::from(t + 1 == steps as u64);
        let th = TransitionHeader {
            meta: Meta::new(a.run.0, t),
            reward: env.reward(r.hour, r.cost_gbp, cmd.header.flagged as usize),
            cost_gbp: r.cost_gbp,
            n_obs: n_obs as u32,
            n_ess: n_ess as u32,
            done: u32::from(r.hour + 1 == hours),
            source: u32::from(cmd.header.source),
            flagged: cmd.header.flagged,
            _reserved: 0,
        };
        service::send(&transition_pub, th, &[&obs, &cmd.p, &next]).map_err(e)?;
        service::send(&telemetry_pub, telemetry(a.run, t, &r, &cmd, done, refused), &[&cmd.p, env.soe()]).map_err(e)?;
        std::mem::swap(&mut obs, &mut next);
        if !a.repeat && r.hour + 1 == hours && done == 0 {
            let episode = a.first_episode + (t + 1) / hours as u64;
            if a.pause_every > 0 && episode.is_multiple_of(a.pause_every) && launcher_says(LifeKind::Continue)?.is_none() {
                return Ok(());
            }
            env.reset().map_err(|x| x.to_string())?;
            env.observe(&mut obs);
        }
    }
    Ok(())
}

/// The process's entry point: its arguments from the command line.
pub fn main() -> ExitCode {
    match parse_args().and_then(run) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sa2co-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa2co_ipc::PROTOCOL_VERSION;

    /// Everything on the command topic that is not this run's assessed command for this step,
    /// with one power per ESS, is refused and counted; the right one is taken.
    #[test]
    fn only_the_assessed_command_for_this_run_and_step_is_executed() {
        let run = RunId::fresh();
        let node = service::node(Role::Guard, run).unwrap();
        let topic = open_topic::<topic::Command>(&node, run).unwrap();
        let sub = topic.subscriber_builder().create().unwrap();
        let publisher = service::publisher::<topic::Command>(&topic, 5).unwrap();
        let good = CommandHeader { meta: Meta::new(run.0, 3), assessed: ASSESSED, ..Default::default() };
        let bad = [
            (CommandHeader { meta: Meta::new(run.0 ^ 1, 3), ..good }, 4),
            (CommandHeader { meta: Meta { protocol: PROTOCOL_VERSION + 1, ..good.meta }, ..good }, 4),
            (CommandHeader { assessed: 0, ..good }, 4),
            (CommandHeader { meta: Meta::new(run.0, 2), ..good }, 4),
            (good, 5),
        ];
        let mut refused = 0;
        for (h, n) in bad {
            service::send(&publisher, h, &[&vec![0.0; n]]).unwrap();
            // The buffer holds four: read as they come.
            assert!(command_for(&sub, run, 3, 4, &mut refused).unwrap().is_none());
        }
        assert_eq!(refused, 5);
        service::send(&publisher, good, &[&[0.1, 0.2, 0.3, 0.4]]).unwrap();
        let c = command_for(&sub, run, 3, 4, &mut refused).unwrap().expect("the assessed command");
        assert_eq!(c.p, [0.1, 0.2, 0.3, 0.4]);
        assert_eq!(refused, 5);
    }
}
