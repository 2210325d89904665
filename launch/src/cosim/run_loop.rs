//! The run loop: starts the four processes, collects the per-step telemetry without taking part
//! in the chain (it polls; nobody wakes it), serves swap requests, supervises, and stops the
//! processes in order: the simulator first, so no step is half done.

use super::procs::{self, describe, sibling, spawn, Cores, Procs};
use super::record::{AgentExit, StepRec, SwapRecord};
use super::services::{launcher_node, start, wait_ready, Held, POLL, READY_TIMEOUT};
use super::soak;
use super::spec::AgentSpec;
use super::supervise::{self, ProcArgs};
use super::swap::{respond, PendingSwap};
use anyhow::{bail, ensure, Result};
use sa2co_core::guard::GuardFlags;
use sa2co_core::GuardConfig;
use sa2co_ipc::args::{GuardArgs, SimArgs, SolverArgs};
use sa2co_ipc::service;
use sa2co_ipc::wait::Doorbell;
use sa2co_ipc::{LifeKind, Role, RunId, StressArgs};
use sa2co_sim::PeriodName;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What to run, from `sa2co run`'s arguments.
pub struct Plan {
    /// The scenario file, absolute (the processes may start elsewhere).
    pub scenario: PathBuf,
    pub stress: StressArgs,
    pub period: PeriodName,
    pub steps: usize,
    pub realtime_ms: Option<u64>,
    pub repeat: bool,
    pub spin: bool,
    /// Restart an agent, guard or solver that dies or hangs.
    pub restart: bool,
    pub cores: Cores,
    pub agent_deadline_us: u64,
    pub solver_deadline_us: u64,
    /// What the guard process runs.
    pub guard: GuardConfig,
    /// Resident-set samples over the run.
    pub rss_samples: usize,
    /// Several hosts (`--netns-demo`): the roles placed on the second host.
    pub hosts: Option<super::hosts::Plan>,
}

/// What a run did, as the launcher saw it.
pub struct Outcome {
    pub run: RunId,
    pub steps: Vec<StepRec>,
    pub planned: usize,
    pub agent_exits: Vec<AgentExit>,
    pub swaps: Vec<SwapRecord>,
    pub faults: Vec<supervise::Fault>,
    pub rss: Vec<soak::RssSample>,
    pub interrupted: bool,
    /// Several hosts: where each role ran, and the tunnel's report.
    pub hosts: Option<(std::collections::BTreeMap<&'static str, String>, super::hosts::TunnelReport)>,
}

/// Starts the processes, runs the period, stops them; returns what the simulator reported.
pub fn execute(a: &Plan, agent: &AgentSpec, stop_flag: &AtomicBool) -> Result<Outcome> {
    let planned = a.steps;
    let run = RunId::fresh();
    let node = launcher_node(run)?;
    let held = Held::open(&node, run)?;
    let (telemetry, life_sub, life_pub) = held.launcher_ports()?;
    let swap_server = held.swap.server_builder().create().map_err(service::context("creating the swap server"))?;
    let sim_bell = Doorbell::new(&held.sim_wake, a.spin)?;
    // Declared before the processes, so dropped after them: on every path the processes stop
    // first, then the tunnels, then the namespaces go.
    let hosts = match &a.hosts {
        Some(h) => Some(super::hosts::Hosts::start(h, run, &std::env::current_exe()?)?),
        None => None,
    };

    let mut procs = Procs::default();
    let mut sup = supervise::Supervisor::new(a.restart, run, a.spin, agent.clone(), a.cores.of(Role::Agent), a.solver_deadline_us, a.realtime_ms, &held.state, &held.proposal)?;
    let sim = SimArgs {
        period: a.period.to_string(),
        steps: planned,
        realtime_ms: a.realtime_ms.unwrap_or(0),
        repeat: a.repeat,
        spin: a.spin,
        stress: a.stress,
        ..SimArgs::new(run, a.scenario.clone())
    };
    procs.0.push(spawn(Role::Sim, 0, &sibling("sa2co-sim")?, &sim.to_args(), a.cores.of(Role::Sim))?);
    let solver = SolverArgs { run, scenario: a.scenario.clone(), stress: a.stress, spin: a.spin };
    procs.0.push(sup.spawn(sibling("sa2co-solver")?, ProcArgs::Solver(solver), a.cores.of(Role::Solver))?);
    let guard_args = GuardArgs {
        period: a.period.to_string(),
        agent_deadline_us: a.agent_deadline_us,
        solver_deadline_us: a.solver_deadline_us,
        guard: GuardFlags::from_config(&a.guard),
        spin: a.spin,
        repeat: a.repeat,
        stress: a.stress,
        ..GuardArgs::new(run, a.scenario.clone())
    };
    procs.0.push(sup.spawn(sibling("sa2co-guard")?, ProcArgs::Guard(guard_args), a.cores.of(Role::Guard))?);
    procs.0.push(agent.spawn(run, 0, a.spin, a.cores.of(Role::Agent))?);
    let pids: Vec<String> = procs.0.iter().map(|p| format!("{}={}", p.role.name(), p.pid())).collect();
    eprintln!("sa2co run {run}: {}", pids.join(" "));

    let t0 = Instant::now();
    let mut reported = None;
    wait_ready(&life_sub, &mut procs, run, |r, m| {
        if r == Role::Guard {
            reported = Some(m.value);
        }
        sup.on_ready(r, m.generation, 0)
    })?;
    // The guard process says what it runs: a setting lost on the way is refused, not run.
    ensure!(
        reported == Some(sa2co_guard::process::ready_config(&a.guard)),
        "the guard process reports running {reported:?} (mode, 4·assessor kind + fallback), not {} as asked",
        a.guard.describe()
    );
    start(&telemetry, &life_pub, &sim_bell, run)?;
    eprintln!("sa2co run {run}: all four ready after {:.1} s; started", t0.elapsed().as_secs_f64());

    let bar = indicatif::ProgressBar::new(planned as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps, {per_sec} {msg}").expect("a valid template"));
    let mut out = Outcome {
        run,
        steps: Vec::with_capacity(planned),
        planned,
        agent_exits: Vec::new(),
        swaps: Vec::new(),
        faults: Vec::new(),
        rss: Vec::new(),
        interrupted: false,
        hosts: None,
    };
    let mut rss = soak::RssSampler::new(planned, a.rss_samples);
    let mut generation = 0;
    let mut pending: Option<PendingSwap> = None;
    let drain = |out: &mut Outcome| -> Result<()> {
        while let Some(s) = telemetry.receive().map_err(service::context("receiving telemetry"))? {
            let h = *s.user_header();
            if h.meta.is_for(run.0) {
                let (p, soe) = s.payload().split_at(s.payload().len() / 2);
                out.steps.push(StepRec { h, p_ess_mw: p.to_vec(), soe: soe.to_vec() });
            }
        }
        Ok(())
    };
    loop {
        drain(&mut out)?;
        bar.set_position(out.steps.len() as u64);
        while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
            if !m.meta.is_for(run.0) {
                continue;
            }
            if let (Ok(LifeKind::Ready), Ok(r)) = (m.kind(), m.role()) {
                sup.on_ready(r, m.generation, out.steps.len());
            }
            match (m.kind(), m.role()) {
                (Ok(LifeKind::Ready), Ok(Role::Agent)) if pending.as_ref().is_some_and(|p| p.record.to_generation == m.generation) => {
                    let p = pending.take().expect("checked above");
                    // The new agent is subscribed: retire the old ones; the guard takes whichever
                    // proposal for a step comes first, so no step waits for a fallback.
                    for old in procs.0.iter_mut().filter(|x| x.role == Role::Agent && x.generation < m.generation) {
                        procs::stop(old);
                    }
                    respond(&p.request, run, true, m.generation, &format!("agent generation {} ({}) is running", m.generation, p.record.agent));
                    out.swaps.push(p.record);
                }
                _ => {}
            }
        }
        if let Some(req) = swap_server.receive().map_err(service::context("receiving a swap request"))? {
            let spec = req.payload().agent.as_str().to_string();
            match (&pending, spec.parse::<AgentSpec>()) {
                (Some(_), _) => respond(&req, run, false, generation, "another swap is in progress"),
                (None, Err(e)) => respond(&req, run, false, generation, &e),
                (None, Ok(agent)) => match agent.spawn(run, generation + 1, a.spin, a.cores.of(Role::Agent)) {
                    Err(e) => respond(&req, run, false, generation, &format!("{e:#}")),
                    Ok(p) => {
                        generation += 1;
                        bar.println(format!("swap: starting {} as agent generation {generation}", agent.name()));
                        sup.agent = agent.clone();
                        procs.0.push(p);
                        let record =
                            SwapRecord { agent: agent.name(), to_generation: generation, requested_at_step: out.steps.len(), first_step_of_new_agent: None, fallback_steps: 0 };
                        pending = Some(PendingSwap { request: req, record, since: Instant::now() });
                    }
                },
            }
        }
        if pending.as_ref().is_some_and(|p| p.since.elapsed() > READY_TIMEOUT) {
            let p = pending.take().expect("checked above");
            for x in procs.0.iter_mut().filter(|x| x.role == Role::Agent && x.generation == p.record.to_generation) {
                procs::stop(x);
            }
            respond(&p.request, run, false, generation, &format!("the new agent was not ready after {READY_TIMEOUT:?}"));
        }
        let mut sim_exited = false;
        let mut agent_died = false;
        let mut lost = None;
        let mut restart = Vec::new();
        sup.observe(&out.steps)?;
        procs.0.retain_mut(|p| {
            let Ok(Some(status)) = p.child.try_wait() else { return true };
            let cause = sup.exited(p, status, out.steps.len());
            match p.role {
                // It leaves with success only after its last step (or when stopped below).
                Role::Sim if status.success() => sim_exited = true,
                _ if cause.is_some() => {
                    bar.println(format!("{} {} after {} steps; restarting it", p.label(), cause.as_deref().unwrap_or_default(), out.steps.len()));
                    if p.role == Role::Agent {
                        out.agent_exits.push(AgentExit { generation: p.generation, pid: p.pid(), status: describe(status), after_step: out.steps.len() });
                    }
                    restart.push(p.role);
                }
                Role::Agent => {
                    let what = if p.generation < generation { "was retired by the swap" } else { "the guard covers its steps" };
                    bar.println(format!("{} exited ({}) after {} steps; {what}", p.label(), describe(status), out.steps.len()));
                    out.agent_exits.push(AgentExit { generation: p.generation, pid: p.pid(), status: describe(status), after_step: out.steps.len() });
                    agent_died |= !status.success();
                }
                Role::Solver => bar.println(format!("{} exited ({}); the guard holds when it needs the optimiser", p.label(), describe(status))),
                _ => lost = Some(format!("{} exited ({}) after {} of {planned} steps", p.label(), describe(status), out.steps.len())),
            }
            false
        });
        if agent_died {
            // Its ports stay in the services until removed; enough dead agents would use up their slots.
            service::cleanup_dead_nodes(&node);
        }
        for role in restart {
            sup.restart(role, &mut procs, &node, &mut generation)?;
        }
        sup.check_hangs(&procs, out.steps.len())?;
        rss.observe(out.steps.len(), &procs);
        if let Some(msg) = lost {
            bar.abandon();
            bail!(msg);
        }
        if sim_exited {
            drain(&mut out)?;
            ensure!(out.steps.len() == planned, "the simulator ended after {} of {planned} steps", out.steps.len());
            break;
        }
        if stop_flag.load(Ordering::Relaxed) {
            out.interrupted = true;
            procs.stop_role(Role::Sim);
            drain(&mut out)?;
            break;
        }
        std::thread::sleep(POLL);
    }
    bar.finish_and_clear();
    if let Some(p) = pending.take() {
        respond(&p.request, run, false, generation, "the run ended before the new agent was ready");
    }
    drop(procs);
    out.hosts = hosts.map(|h| h.finish(&out.steps));
    out.faults = sup.faults;
    out.rss = rss.samples;
    Ok(out)
}
