//! `sa2co train --cosim`: training through the four processes. The agent process learns
//! ([`sa2co_learn::process::serve_learning`]), the guard process judges with the learning assessor
//! (exact power flow teaching the security network until it freezes), the solver corrects, the
//! simulator runs the training period once per episode. The launcher turns the telemetry into
//! the same `metrics.csv` as in-process training, and at each episode's end pauses the
//! simulator, has agent and guard write their parts of the checkpoint into `checkpoint.tmp/`
//! and swaps it in. The run folder is the in-process one, so either can resume the other's run.

use super::procs::{describe, sibling, spawn, Procs};
use super::services::{launcher_node, start, wait_ready, Held, POLL};
use anyhow::{bail, ensure, Context, Result};
use sa2co_agent::train::{latest_checkpoint, read_metrics, swap_in_checkpoint, write_metrics, EpisodeMetrics, Progress, TrainConfig, UpdateStats};
use sa2co_ipc::args::{AgentArgs, GuardArgs, PolicyAgentArgs, SimArgs, SolverArgs};
use sa2co_ipc::msg::*;
use sa2co_ipc::service::{self, Role, RunId};
use sa2co_ipc::wait::Doorbell;
use sa2co_ipc::{LifeKind, Reason, Source};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::{atomic, RunFolder};
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;
use std::time::{Duration, Instant};

/// Deadlines far beyond one update, so no step of a training run falls back for lateness (which
/// would make it differ from the same run in-process); they still bound a stall.
const AGENT_DEADLINE_US: u64 = 20_000_000;
const SOLVER_DEADLINE_US: u64 = 40_000_000;
/// How long agent and guard may take to write their parts of a checkpoint (the replay is large).
const CHECKPOINT_TIMEOUT: Duration = Duration::from_secs(300);

/// Trains `cfg` into `out` (continuing the run there when `resume`), calling `on_episode` after
/// each episode; `Break` checkpoints and stops there.
pub fn train(cfg: &TrainConfig, sc: &Scenario, out: &Path, resume: bool, mut on_episode: impl FnMut(&EpisodeMetrics) -> ControlFlow<()>) -> Result<Vec<EpisodeMetrics>> {
    let env = Env::new(sc, PeriodName::Train)?;
    let hours = env.hours();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (first, mut metrics, resume_from) = if resume {
        let (ck, p) = latest_checkpoint(out)?;
        (p.episodes_done, read_metrics(out, p.episodes_done)?, Some(ck.dir().canonicalize()?))
    } else {
        atomic::write_bytes(&RunFolder::new(out).config(), serde_json::to_string_pretty(cfg)?.as_bytes())?;
        (0, Vec::new(), None)
    };
    if first >= cfg.episodes {
        return Ok(metrics);
    }
    let out = &out.canonicalize()?;
    let run = RunId::fresh();
    let node = launcher_node(run)?;
    let held = Held::open(&node, run)?;
    let (telemetry, life_sub, life_pub) = held.launcher_ports()?;
    let sim_bell = Doorbell::new(&held.sim_wake, false)?;
    let agent_bell = Doorbell::new(&held.agent_wake, false)?;
    let guard_bell = Doorbell::new(&held.guard_wake, false)?;

    let scenario = cfg.scenario.canonicalize().with_context(|| format!("scenario {}", cfg.scenario.display()))?;
    let learn = Some(out.to_path_buf());
    let first_episode = first as u64;
    let sim = SimArgs { period: PeriodName::Train, episodes: (cfg.episodes - first) as u64, first_episode, pause_every: 1, ..SimArgs::new(run, scenario.clone()) };
    let guard = GuardArgs {
        period: PeriodName::Train,
        agent_deadline_us: AGENT_DEADLINE_US,
        solver_deadline_us: SOLVER_DEADLINE_US,
        learn: learn.clone(),
        first_episode,
        resume_from: resume_from.clone(),
        ..GuardArgs::new(run, scenario.clone())
    };
    let agent = PolicyAgentArgs { agent: AgentArgs { run, generation: 0, spin: false }, policy: "rule".into(), learn, first_episode, resume_from };
    let mut procs = Procs::default();
    procs.0.push(spawn(Role::Sim, 0, &sibling("sa2co-sim")?, &sim.to_args(), None)?);
    procs.0.push(spawn(Role::Solver, 0, &sibling("sa2co-solver")?, &SolverArgs { run, scenario, stress: Default::default(), spin: false }.to_args(), None)?);
    procs.0.push(spawn(Role::Guard, 0, &sibling("sa2co-guard-learn")?, &guard.to_args(), None)?);
    procs.0.push(spawn(Role::Agent, 0, &sibling("sa2co-agent-learn")?, &agent.to_args(), None)?);
    wait_ready(&life_sub, &mut procs, run, |_, _| {})?;
    start(&telemetry, &life_pub, &sim_bell, run)?;

    let mut reports: BTreeMap<(u32, u32), [f64; 2]> = BTreeMap::new();
    let mut episode = first;
    let mut m = EpisodeMetrics::new(episode + 1);
    let mut t0 = Instant::now();
    let check_alive = |procs: &mut Procs| -> Result<()> {
        for p in &mut procs.0 {
            if p.role != Role::Sim {
                if let Some(st) = p.child.try_wait()? {
                    bail!("{} exited during training ({}); `sa2co train --cosim --resume` continues from the last checkpoint", p.label(), describe(st));
                }
            }
        }
        Ok(())
    };
    let mut steps_in_episode = 0;
    while episode < cfg.episodes {
        let mut got = false;
        while let Some(x) = telemetry.receive().map_err(service::context("receiving telemetry"))? {
            let h = *x.user_header();
            if !h.meta.is_for(run.0) {
                continue;
            }
            got = true;
            let (reason, source, hold) = (Reason::from_u8(h.reason), Source::from_u8(h.source), Reason::from_u8(h.hold_reason));
            let (Some(reason), Some(source), Some(hold)) = (reason, source, hold) else { bail!("telemetry of step {} carries unknown codes", h.meta.step) };
            m.record(env.reward(h.hour as usize, h.cost_gbp, h.flagged as usize), h.cost_gbp, reason, source, hold, h.violations as usize);
            steps_in_episode += 1;
        }
        while let Some(l) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
            if l.is(run.0, LifeKind::Episode) {
                reports.insert((l.generation, l.role), l.value);
            }
        }
        let e = episode as u32 + 1;
        let (agent, guard) = (reports.get(&(e, Role::Agent as u32)), reports.get(&(e, Role::Guard as u32)));
        if let (true, Some(&[alpha, critic_loss]), Some(&[rmse, frozen])) = (steps_in_episode == hours, agent, guard) {
            let last = UpdateStats { alpha, critic_loss, ..Default::default() };
            m.finish(hours, (rmse.is_finite().then_some(rmse), frozen == 1.0), &last, t0.elapsed().as_secs_f64());
            let flow = on_episode(&m);
            metrics.push(std::mem::replace(&mut m, EpisodeMetrics::new(episode + 2)));
            episode += 1;
            write_metrics(out, &metrics)?;
            let progress = Progress { episodes_done: episode, env_steps: (episode * hours) as u64, lambda: None };
            if episode % cfg.checkpoint_every == 0 || episode == cfg.episodes || flow.is_break() {
                swap_in_checkpoint(out, &progress, |_| {
                    let last_step = ((episode - first) * hours - 1) as u64;
                    life_pub
                        .send_copy(Lifecycle::new(run.0, last_step, LifeKind::Checkpoint, Role::Launcher, episode as u32))
                        .map_err(service::context("requesting a checkpoint"))?;
                    agent_bell.ring()?;
                    guard_bell.ring()?;
                    let asked = Instant::now();
                    let mut done: Vec<u32> = Vec::new();
                    while done.len() < 2 {
                        while let Some(l) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
                            if l.is(run.0, LifeKind::Checkpointed) && l.generation == episode as u32 && !done.contains(&l.role) {
                                done.push(l.role);
                            }
                        }
                        check_alive(&mut procs)?;
                        ensure!(asked.elapsed() < CHECKPOINT_TIMEOUT, "agent and guard did not write the checkpoint of episode {episode} within {CHECKPOINT_TIMEOUT:?}");
                        std::thread::sleep(POLL);
                    }
                    Ok(())
                })?;
            }
            if flow.is_break() || episode == cfg.episodes {
                break;
            }
            steps_in_episode = 0;
            t0 = Instant::now();
            life_pub.send_copy(Lifecycle::new(run.0, 0, LifeKind::Continue, Role::Launcher, episode as u32)).map_err(service::context("telling the simulator to go on"))?;
            sim_bell.ring()?;
            continue;
        }
        if !got {
            check_alive(&mut procs)?;
            if let Some(p) = procs.0.iter_mut().find(|p| p.role == Role::Sim) {
                // After the last step it leaves with success; the last reports may still be on their way.
                match p.child.try_wait()? {
                    Some(st) if !st.success() || (steps_in_episode < hours && telemetry.receive().ok().flatten().is_none()) => {
                        bail!("the simulator exited ({}) in episode {} after {steps_in_episode} of its {hours} steps", describe(st), episode + 1)
                    }
                    _ => {}
                }
            }
            std::thread::sleep(POLL);
        }
    }
    drop(procs);
    Ok(metrics)
}
