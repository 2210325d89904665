//! The run loop: starts the four processes, collects the per-step telemetry without taking part
//! in the chain (it polls; nobody wakes it), serves swap requests, supervises, and stops the
//! processes in order: the simulator first, so no step is half done.

use super::chaos::{self, Chaos};
use super::procs::{self, describe, sibling, spawn, Cores, Procs};
use super::record::{AgentExit, StepRec, SwapRecord};
use super::services::{launcher_node, start, wait_ready, Held, LifeSub, TelemetrySub, POLL, READY_TIMEOUT};
use super::soak;
use super::spec::AgentSpec;
use super::supervise::{self, ProcArgs};
use super::swap::{respond, PendingSwap};
use anyhow::{bail, ensure, Result};
use iceoryx2::prelude::*;
use sa2co_core::guard::GuardFlags;
use sa2co_core::GuardConfig;
use sa2co_ipc::args::{GuardArgs, SimArgs, SolverArgs};
use sa2co_ipc::msg::{SwapRequest, SwapResponse};
use sa2co_ipc::service::{self, Ipc};
use sa2co_ipc::wait::Doorbell;
use sa2co_ipc::{LifeKind, Role, RunId, StressArgs};
use sa2co_sim::PeriodName;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

type SwapServer = iceoryx2::port::server::Server<Ipc, SwapRequest, (), SwapResponse, ()>;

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
    /// `sa2co soak --chaos`: faults to send at random steps.
    pub chaos: Option<chaos::Plan>,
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
    pub chaos: Option<chaos::Report>,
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

    let max_restarts = supervise::MAX_RESTARTS + a.chaos.map_or(0, |c| c.faults);
    let mut sup =
        supervise::Supervisor::new(a.restart, run, a.spin, agent.clone(), a.cores.of(Role::Agent), a.solver_deadline_us, a.realtime_ms, max_restarts, &held.state, &held.proposal)?;
    let mut procs = spawn_all(a, agent, run, &mut sup)?;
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
    let out = Outcome {
        run,
        steps: Vec::with_capacity(planned),
        planned,
        agent_exits: Vec::new(),
        swaps: Vec::new(),
        faults: Vec::new(),
        rss: Vec::new(),
        interrupted: false,
        hosts: None,
        chaos: None,
    };
    let mut r = Running { a, run, procs, sup, out, generation: 0, pending: None, bar };
    let mut rss = soak::RssSampler::new(planned, a.rss_samples);
    let mut chaos = a.chaos.map(|c| Chaos::new(c, planned));
    loop {
        drain(&telemetry, run, &mut r.out)?;
        r.bar.set_position(r.out.steps.len() as u64);
        r.on_lifecycle(&life_sub)?;
        r.on_swap_request(&swap_server)?;
        let ended = r.reap(&node)?;
        rss.observe(r.out.steps.len(), &r.procs);
        if let Some(c) = &mut chaos {
            c.tick(r.out.steps.len(), &r.procs, &r.sup.faults);
        }
        if let Some(msg) = ended.lost {
            r.bar.abandon();
            bail!(msg);
        }
        if ended.sim_done {
            drain(&telemetry, run, &mut r.out)?;
            ensure!(r.out.steps.len() == planned, "the simulator ended after {} of {planned} steps", r.out.steps.len());
            break;
        }
        if stop_flag.load(Ordering::Relaxed) {
            r.out.interrupted = true;
            r.procs.stop_role(Role::Sim);
            drain(&telemetry, run, &mut r.out)?;
            break;
        }
        std::thread::sleep(POLL);
    }
    let Running { procs, sup, mut out, generation, pending, bar, .. } = r;
    bar.finish_and_clear();
    if let Some(p) = pending {
        respond(&p.request, run, false, generation, "the run ended before the new agent was ready");
    }
    drop(procs);
    out.hosts = hosts.map(|h| h.finish(&out.steps));
    out.faults = sup.faults;
    out.rss = rss.samples;
    out.chaos = chaos.map(Chaos::report);
    Ok(out)
}

/// The simulator, the solver, the guard and the agent, each with its arguments from the plan.
fn spawn_all(a: &Plan, agent: &AgentSpec, run: RunId, sup: &mut supervise::Supervisor) -> Result<Procs> {
    let mut procs = Procs::default();
    let sim = SimArgs {
        period: a.period,
        steps: a.steps,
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
        period: a.period,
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
    Ok(procs)
}

/// Takes the simulator's per-step telemetry of this run.
fn drain(telemetry: &TelemetrySub, run: RunId, out: &mut Outcome) -> Result<()> {
    while let Some(s) = telemetry.receive().map_err(service::context("receiving telemetry"))? {
        let h = *s.user_header();
        if h.meta.is_for(run.0) {
            let (p, soe) = s.payload().split_at(s.payload().len() / 2);
            out.steps.push(StepRec { h, p_ess_mw: p.to_vec(), soe: soe.to_vec() });
        }
    }
    Ok(())
}

/// What the loop holds between polls.
struct Running<'a> {
    a: &'a Plan,
    run: RunId,
    procs: Procs,
    sup: supervise::Supervisor,
    out: Outcome,
    /// The newest agent's generation.
    generation: u32,
    pending: Option<PendingSwap>,
    bar: indicatif::ProgressBar,
}

/// What [`Running::reap`] found.
struct Ended {
    /// The simulator left with success: the period is done.
    sim_done: bool,
    /// A process the run cannot go on without is gone.
    lost: Option<String>,
}

impl Running<'_> {
    /// Readiness goes to the supervisor; a swapped-in agent's readiness completes its swap.
    fn on_lifecycle(&mut self, life_sub: &LifeSub) -> Result<()> {
        while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
            if !m.meta.is_for(self.run.0) {
                continue;
            }
            let (Ok(LifeKind::Ready), Ok(role)) = (m.kind(), m.role()) else { continue };
            self.sup.on_ready(role, m.generation, self.out.steps.len());
            if role == Role::Agent && self.pending.as_ref().is_some_and(|p| p.record.to_generation == m.generation) {
                let p = self.pending.take().expect("checked above");
                // The new agent is subscribed: retire the old ones; the guard takes whichever
                // proposal for a step comes first, so no step waits for a fallback.
                for old in self.procs.0.iter_mut().filter(|x| x.role == Role::Agent && x.generation < m.generation) {
                    procs::stop(old);
                }
                respond(&p.request, self.run, true, m.generation, &format!("agent generation {} ({}) is running", m.generation, p.record.agent));
                self.out.swaps.push(p.record);
            }
        }
        Ok(())
    }

    /// A swap request starts the new agent beside the old one, or is answered with why not; a
    /// new agent not ready in time is stopped and its swap refused.
    fn on_swap_request(&mut self, server: &SwapServer) -> Result<()> {
        if let Some(req) = server.receive().map_err(service::context("receiving a swap request"))? {
            let (run, generation) = (self.run, self.generation);
            let spec = req.payload().agent.as_str().to_string();
            match (&self.pending, spec.parse::<AgentSpec>()) {
                (Some(_), _) => respond(&req, run, false, generation, "another swap is in progress"),
                (None, Err(e)) => respond(&req, run, false, generation, &e),
                (None, Ok(agent)) => match agent.spawn(run, generation + 1, self.a.spin, self.a.cores.of(Role::Agent)) {
                    Err(e) => respond(&req, run, false, generation, &format!("{e:#}")),
                    Ok(p) => {
                        self.generation += 1;
                        self.bar.println(format!("swap: starting {} as agent generation {}", agent.name(), self.generation));
                        self.sup.agent = agent.clone();
                        self.procs.0.push(p);
                        let record = SwapRecord {
                            agent: agent.name(),
                            to_generation: self.generation,
                            requested_at_step: self.out.steps.len(),
                            first_step_of_new_agent: None,
                            fallback_steps: 0,
                        };
                        self.pending = Some(PendingSwap { request: req, record, since: Instant::now() });
                    }
                },
            }
        }
        if self.pending.as_ref().is_some_and(|p| p.since.elapsed() > READY_TIMEOUT) {
            let p = self.pending.take().expect("checked above");
            for x in self.procs.0.iter_mut().filter(|x| x.role == Role::Agent && x.generation == p.record.to_generation) {
                procs::stop(x);
            }
            respond(&p.request, self.run, false, self.generation, &format!("the new agent was not ready after {READY_TIMEOUT:?}"));
        }
        Ok(())
    }

    /// Collects the processes that exited: restarts those the supervisor restarts, records
    /// the agents', and says whether the period is done or the run is lost; then checks for hangs.
    fn reap(&mut self, node: &Node<Ipc>) -> Result<Ended> {
        let mut ended = Ended { sim_done: false, lost: None };
        let (mut agent_died, mut restart) = (false, Vec::new());
        self.sup.observe(&self.out.steps)?;
        let (steps, planned, generation) = (self.out.steps.len(), self.out.planned, self.generation);
        let (sup, out, bar) = (&mut self.sup, &mut self.out, &self.bar);
        self.procs.0.retain_mut(|p| {
            let Ok(Some(status)) = p.child.try_wait() else { return true };
            let cause = sup.exited(p, status, steps);
            let exit = AgentExit { generation: p.generation, pid: p.pid(), status: describe(status), after_step: steps };
            match p.role {
                // It leaves with success only after its last step (or when stopped).
                Role::Sim if status.success() => ended.sim_done = true,
                _ if cause.is_some() => {
                    bar.println(format!("{} {} after {steps} steps; restarting it", p.label(), cause.as_deref().unwrap_or_default()));
                    if p.role == Role::Agent {
                        out.agent_exits.push(exit);
                    }
                    restart.push(p.role);
                }
                Role::Agent => {
                    let what = if p.generation < generation { "was retired by the swap" } else { "the guard covers its steps" };
                    bar.println(format!("{} exited ({}) after {steps} steps; {what}", p.label(), describe(status)));
                    out.agent_exits.push(exit);
                    agent_died |= !status.success();
                }
                Role::Solver => bar.println(format!("{} exited ({}); the guard holds when it needs the optimiser", p.label(), describe(status))),
                _ => ended.lost = Some(format!("{} exited ({}) after {steps} of {planned} steps", p.label(), describe(status))),
            }
            false
        });
        if agent_died {
            // Its ports stay in the services until removed; enough dead agents would use up their slots.
            service::cleanup_dead_nodes(node);
        }
        for role in restart {
            self.sup.restart(role, &mut self.procs, node, &mut self.generation)?;
        }
        self.sup.check_hangs(&self.procs, self.out.steps.len())?;
        Ok(ended)
    }
}
