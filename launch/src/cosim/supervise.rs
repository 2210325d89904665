//! Supervision of a run: an agent, guard or solver that dies or hangs is killed, its shared
//! memory reclaimed and a fresh one started, and each fault is recorded with the time it took
//! to detect and to recover.
//!
//! Detection. A death is seen when the kernel announces it, by a thread waiting on the
//! process's pidfd (`procs::Proc`), and acted on at the launcher's next poll; iceoryx2's dead-node
//! cleanup then frees the ports it left, so its replacement finds room in every service. A
//! hang (SIGSTOP, a livelock) leaves the process alive, so it is told by deadlines:
//! - the agent: no proposal of its own for [`AGENT_HANG_STEPS`] steps in a row (the guard's
//!   agent deadline paces those steps);
//! - the solver: [`SOLVER_HANG_STEPS`] answers in a row missing the guard's solver deadline;
//!   while steps go by without asking it (an agent whose proposals are all safe asks it
//!   nothing), its process state is read every [`SOLVER_PROBE_NS`] instead, and it counts as
//!   hung when the kernel has it stopped;
//! - the guard: the state of the next step out longer than the solver deadline plus
//!   [`GUARD_GRACE_NS`] with no command (the guard answers by the solver deadline whatever the
//!   others do).
//!
//! The simulator is the grid and is not restarted: when it publishes no state for a step period
//! plus the same grace, or a step stalls again after the guard was replaced at it, the run ends
//! with an error that says so.
//!
//! What the grid sees meanwhile: a missing agent or solver is covered by the guard (optimiser,
//! then hold), as before. Without a guard the simulator pauses: it executes only assessed
//! commands, so it waits for the replacement, which takes over from the state in hand
//! (`sa2co-guard --resume`); that step goes to the optimiser, since the agent's proposal for it
//! went to the guard that died.

use super::procs::{describe, spawn, Proc, Procs};
use super::record::StepRec;
use super::spec::AgentSpec;
use anyhow::{bail, Result};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use sa2co_ipc::args::{GuardArgs, SolverArgs};
use sa2co_ipc::msg::{ProposalHeader, StateHeader};
use sa2co_ipc::service::{self, Ipc, Role, RunId, TopicFactory};
use sa2co_ipc::{now_ns, Reason, Source};
use serde::Serialize;
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::ExitStatus;

/// Steps without a proposal from the agent before it counts as hung.
pub const AGENT_HANG_STEPS: usize = 3;
/// Solver answers in a row past the deadline before the solver counts as hung.
pub const SOLVER_HANG_STEPS: usize = 2;
/// How often the state of a solver is read when steps were executed meanwhile and none asked it.
pub const SOLVER_PROBE_NS: u64 = 10_000_000;
/// Beyond the solver deadline, before a guard that sent no command counts as hung.
pub const GUARD_GRACE_NS: u64 = 500_000_000;
/// Restarts per role in one run (`sa2co soak --chaos` allows one per planned fault besides);
/// after that an agent or solver is left to the guard's fallback and a lost guard ends the run.
pub const MAX_RESTARTS: usize = 5;

/// One fault and how the run got over it. Times are CLOCK_MONOTONIC (`detected_ns` compares
/// with a stamp taken by whoever caused the fault) and ms from the detection.
#[derive(Debug, Clone, Serialize)]
pub struct Fault {
    pub role: &'static str,
    pub pid: u32,
    /// `exited (signal 9)`, or `hung: …` with the deadline that told.
    pub cause: String,
    /// Steps executed when it was detected.
    pub at_step: usize,
    pub detected_ns: u64,
    pub replacement_pid: Option<u32>,
    /// Detection → the launcher read the replacement's announcement that it was ready, or the
    /// step it first served if that was earlier.
    pub ready_ms: Option<f64>,
    /// The first step the replacement served: the agent's first executed proposal; for the
    /// guard any step; for the solver the first step it answered (none when it was not asked).
    pub recovered_at_step: Option<usize>,
    /// Detection → that step's telemetry was sent.
    pub recovery_ms: Option<f64>,
    /// Set once the replacement is ready.
    #[serde(skip)]
    ready_ns: Option<u64>,
    #[serde(skip)]
    generation: u32,
}

/// The typed arguments of a process the supervisor restarts (the agent's come from its spec).
#[derive(Debug, Clone)]
pub enum ProcArgs {
    Solver(SolverArgs),
    Guard(GuardArgs),
}

impl ProcArgs {
    fn role(&self) -> Role {
        match self {
            ProcArgs::Solver(_) => Role::Solver,
            ProcArgs::Guard(_) => Role::Guard,
        }
    }
    fn to_args(&self) -> Vec<String> {
        match self {
            ProcArgs::Solver(a) => a.to_args(),
            ProcArgs::Guard(a) => a.to_args(),
        }
    }
}

/// How a guard or solver was started, to start it again.
struct Recipe {
    exe: PathBuf,
    args: ProcArgs,
    core: Option<usize>,
}

/// The agent that is live (ready, newest generation) and the first step it has not yet proposed for.
struct AgentWatch {
    generation: u32,
    since_step: usize,
}

pub struct Supervisor {
    enabled: bool,
    run: RunId,
    spin: bool,
    /// What a restarted agent runs: the run's agent, or the last swapped-in one.
    pub agent: AgentSpec,
    agent_core: Option<usize>,
    recipes: BTreeMap<&'static str, Recipe>,
    states: Option<Subscriber<Ipc, [f64], StateHeader>>,
    proposals: Option<Subscriber<Ipc, [f64], ProposalHeader>>,
    /// The newest state: (step, sent_ns).
    newest_state: Option<(u64, u64)>,
    agent_watch: Option<AgentWatch>,
    guard_ready_ns: u64,
    solver_deadline_ns: u64,
    /// Real time: the step period; lockstep: 0.
    period_ns: u64,
    /// When the last step's telemetry was sent.
    last_step_ns: u64,
    solver_late: usize,
    /// Since `solver_probe_ns`: steps executed, and whether one of them asked the solver.
    probe_steps: usize,
    solver_asked: bool,
    solver_probe_ns: u64,
    /// Telemetry already looked at.
    seen_steps: usize,
    /// Processes killed as hung, awaiting their exit: pid → (cause, detected_ns).
    hung: BTreeMap<u32, (String, u64)>,
    restarts: BTreeMap<&'static str, usize>,
    max_restarts: usize,
    pub faults: Vec<Fault>,
}

impl Supervisor {
    /// `enabled: false` (`sa2co run --no-restart`) watches nothing and restarts nothing.
    pub fn new(
        enabled: bool,
        run: RunId,
        spin: bool,
        agent: AgentSpec,
        agent_core: Option<usize>,
        solver_deadline_us: u64,
        period_ms: Option<u64>,
        max_restarts: usize,
        states: &TopicFactory<StateHeader>,
        proposals: &TopicFactory<ProposalHeader>,
    ) -> Result<Self> {
        let (states, proposals) = if enabled {
            (
                Some(states.subscriber_builder().create().map_err(service::context("subscribing to the state to supervise"))?),
                Some(proposals.subscriber_builder().create().map_err(service::context("subscribing to proposals to supervise"))?),
            )
        } else {
            (None, None)
        };
        Ok(Supervisor {
            enabled,
            run,
            spin,
            agent,
            agent_core,
            recipes: BTreeMap::new(),
            states,
            proposals,
            newest_state: None,
            agent_watch: None,
            guard_ready_ns: 0,
            solver_deadline_ns: solver_deadline_us * 1000,
            period_ns: period_ms.unwrap_or(0) * 1_000_000,
            last_step_ns: 0,
            solver_late: 0,
            probe_steps: 0,
            solver_asked: false,
            solver_probe_ns: now_ns(),
            seen_steps: 0,
            hung: BTreeMap::new(),
            restarts: BTreeMap::new(),
            max_restarts,
            faults: Vec::new(),
        })
    }

    /// Starts a process and remembers how, so it can be started again.
    pub fn spawn(&mut self, exe: PathBuf, args: ProcArgs, core: Option<usize>) -> Result<Proc> {
        let role = args.role();
        let p = spawn(role, 0, &exe, &args.to_args(), core)?;
        self.recipes.insert(role.name(), Recipe { exe, args, core });
        Ok(p)
    }

    /// A process announced it is ready (`steps` executed so far).
    pub fn on_ready(&mut self, role: Role, generation: u32, steps: usize) {
        let now = now_ns();
        if role == Role::Agent && self.agent_watch.as_ref().is_none_or(|w| generation >= w.generation) {
            self.agent_watch = Some(AgentWatch { generation, since_step: steps });
        }
        if role == Role::Guard {
            self.guard_ready_ns = now;
        }
        if let Some(f) = self.faults.iter_mut().rev().find(|f| f.role == role.name() && f.ready_ns.is_none() && (role != Role::Agent || f.generation == generation)) {
            f.ready_ns = Some(now);
            f.ready_ms = Some(ms(now.saturating_sub(f.detected_ns)));
        }
    }

    /// Reads what the supervisor watches: states, proposals and the steps executed.
    pub fn observe(&mut self, steps: &[StepRec]) -> Result<()> {
        if let Some(sub) = &self.states {
            while let Some(s) = sub.receive().map_err(service::context("receiving a state"))? {
                let h = s.user_header();
                if h.meta.is_for(self.run.0) {
                    self.newest_state = Some((h.meta.step, h.meta.sent_ns));
                }
            }
        }
        if let Some(sub) = &self.proposals {
            while let Some(s) = sub.receive().map_err(service::context("receiving a proposal"))? {
                let h = s.user_header();
                if let Some(w) = self.agent_watch.as_mut().filter(|w| h.meta.is_for(self.run.0) && h.generation == w.generation) {
                    w.since_step = w.since_step.max(h.meta.step as usize + 1);
                }
            }
        }
        for (i, s) in steps.iter().enumerate().skip(self.seen_steps) {
            self.last_step_ns = s.h.meta.sent_ns;
            let hold = Reason::from_u8(s.h.hold_reason);
            let source = s.source();
            let fell_back = matches!(source, Some(Source::Hold | Source::LeastViolation));
            let late = fell_back && matches!(hold, Some(Reason::SolverLate | Reason::SolverFailed));
            let answered = source == Some(Source::Optimiser) || (fell_back && !late && hold != Some(Reason::SolverUnavailable));
            self.probe_steps += 1;
            self.solver_asked |= late || answered;
            self.solver_late = if late {
                self.solver_late + 1
            } else if answered {
                0
            } else {
                self.solver_late
            };
            for f in self.faults.iter_mut().filter(|f| f.recovered_at_step.is_none()) {
                let Some(ready) = f.ready_ns else { continue };
                let served = match f.role {
                    "agent" => source == Some(Source::Agent) && s.h.generation == f.generation,
                    "guard" => s.h.meta.sent_ns >= ready,
                    _ => answered && s.h.meta.sent_ns >= ready,
                };
                if served {
                    let recovery = ms(s.h.meta.sent_ns.saturating_sub(f.detected_ns));
                    f.recovered_at_step = Some(i);
                    f.recovery_ms = Some(recovery);
                    // The launcher reads an announcement when it gets to it, on a loaded machine
                    // after the replacement has already served: it was ready by then at the latest.
                    f.ready_ms = f.ready_ms.map(|r| r.min(recovery));
                }
            }
        }
        self.seen_steps = steps.len();
        Ok(())
    }

    /// Kills (SIGKILL) whatever has missed its deadlines; its exit is then handled as a death
    /// with the hang as its cause. A step that stalls again after the guard was replaced at it
    /// is the simulator's doing, not the guard's: that ends the run.
    pub fn check_hangs(&mut self, procs: &Procs, steps: usize) -> Result<()> {
        if !self.enabled {
            return Ok(());
        }
        let now = now_ns();
        let mut verdicts: Vec<(Role, Option<u32>, String)> = Vec::new();
        if let Some(w) = &self.agent_watch {
            if steps >= w.since_step + AGENT_HANG_STEPS {
                verdicts.push((Role::Agent, Some(w.generation), format!("hung: no proposal for {AGENT_HANG_STEPS} steps")));
            }
        }
        if self.solver_late >= SOLVER_HANG_STEPS {
            verdicts.push((Role::Solver, None, format!("hung: {SOLVER_HANG_STEPS} answers in a row missed the solver deadline")));
        }
        // Steps that went by without the solver say nothing of it; while one waits for it, its
        // deadlines tell.
        if now.saturating_sub(self.solver_probe_ns) >= SOLVER_PROBE_NS {
            if self.probe_steps > 0 && !self.solver_asked && procs.0.iter().any(|p| p.role == Role::Solver && p.stopped()) {
                verdicts.push((Role::Solver, None, "hung: stopped while the steps went by without it (its process state)".into()));
            }
            (self.probe_steps, self.solver_asked, self.solver_probe_ns) = (0, false, now);
        }
        let published = self.newest_state.is_some_and(|(step, _)| step as usize >= steps);
        if steps > 0 && !published && now.saturating_sub(self.last_step_ns) > self.period_ns + GUARD_GRACE_NS {
            bail!("the simulator has published no state for step {steps} {:.0} ms after the last step: it is not restarted", ms(now - self.last_step_ns));
        }
        // While a replacement guard starts, the step waits for it, not for the dead one.
        let replacing = self.faults.iter().any(|f| f.role == "guard" && f.ready_ns.is_none());
        if let Some((step, sent)) = self.newest_state.filter(|_| !replacing) {
            let since = sent.max(self.guard_ready_ns);
            let limit = self.solver_deadline_ns + GUARD_GRACE_NS;
            if step as usize == steps && now.saturating_sub(since) > limit {
                if self.faults.iter().any(|f| f.role == "guard" && f.at_step == steps && f.ready_ns.is_some()) {
                    bail!("step {steps} has not completed since the guard was replaced at it: the simulator is not executing commands (it is not restarted)");
                }
                verdicts.push((Role::Guard, None, format!("hung: no command for step {step} {} ms after its state", ms(limit))));
            }
        }
        for (role, generation, cause) in verdicts {
            let Some(p) = procs.0.iter().find(|p| p.role == role && generation.is_none_or(|g| p.generation == g)) else { continue };
            if self.hung.contains_key(&p.pid()) || self.restarts.get(role.name()).copied().unwrap_or(0) >= self.max_restarts {
                continue;
            }
            // SAFETY: the pid is our own child, not yet reaped (it is still in `procs`).
            unsafe { libc::kill(p.pid() as libc::pid_t, libc::SIGKILL) };
            self.hung.insert(p.pid(), (cause, now));
            match role {
                Role::Agent => self.agent_watch = None,
                Role::Solver => self.solver_late = 0,
                _ => {}
            }
        }
        Ok(())
    }

    /// A process exited. Returns the cause when it is to be restarted: an agent of the live
    /// generation that failed, a guard killed by a signal or hung, or the solver, within
    /// the run's restart budget.
    pub fn exited(&mut self, p: &Proc, status: ExitStatus, steps: usize) -> Option<String> {
        let hung = self.hung.remove(&p.pid());
        let live_agent = self.agent_watch.as_ref().is_none_or(|w| w.generation == p.generation) || hung.is_some();
        let supervised = match p.role {
            Role::Agent => live_agent && !status.success(),
            // A guard that stopped on its own error (a diverged replica, say) ends the run: a
            // replacement would take over the grid and hide it. Killed or hung, it is replaced.
            Role::Guard => hung.is_some() || status.signal().is_some(),
            Role::Solver => true,
            _ => false,
        };
        if !self.enabled || !supervised || self.restarts.get(p.role.name()).copied().unwrap_or(0) >= self.max_restarts {
            return None;
        }
        let (cause, detected_ns) = hung.unwrap_or_else(|| (format!("exited ({})", describe(status)), p.exited_ns().unwrap_or_else(now_ns)));
        if p.role == Role::Agent {
            self.agent_watch = None;
        }
        *self.restarts.entry(p.role.name()).or_insert(0) += 1;
        self.faults.push(Fault {
            role: p.role.name(),
            pid: p.pid(),
            cause: cause.clone(),
            at_step: steps,
            detected_ns,
            replacement_pid: None,
            ready_ms: None,
            recovered_at_step: None,
            recovery_ms: None,
            ready_ns: None,
            generation: 0,
        });
        Some(cause)
    }

    /// Starts the replacement of the process [`exited`](Self::exited) last reported, after
    /// reclaiming what the dead one left in shared memory. An agent comes back as the next
    /// generation, a guard with `--resume`.
    pub fn restart(&mut self, role: Role, procs: &mut Procs, node: &Node<Ipc>, generation: &mut u32) -> Result<()> {
        let (_, failed) = service::cleanup_dead_nodes(node);
        if failed > 0 {
            eprintln!("sa2co: {failed} dead iceoryx2 nodes could not be cleaned up before restarting the {}", role.name());
        }
        let p = match role {
            Role::Agent => {
                *generation += 1;
                self.agent.spawn(self.run, *generation, self.spin, self.agent_core)?
            }
            _ => {
                let Some(r) = self.recipes.get(role.name()) else { bail!("no way to restart the {}", role.name()) };
                let mut args = r.args.clone();
                if let ProcArgs::Guard(g) = &mut args {
                    g.resume = true;
                }
                spawn(role, 0, &r.exe, &args.to_args(), r.core)?
            }
        };
        if let Some(f) = self.faults.iter_mut().rev().find(|f| f.role == role.name() && f.replacement_pid.is_none()) {
            f.replacement_pid = Some(p.pid());
            f.generation = p.generation;
        }
        procs.0.push(p);
        Ok(())
    }
}

/// ns as ms.
pub(super) fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}
