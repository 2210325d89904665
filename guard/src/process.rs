//! The guard process: for each state, waits for the agent's proposal until the agent deadline,
//! decides the step with [`Guard::decide`] (asking the solver process until the solver
//! deadline), sends the command marked assessed, and commits it to its replica.
//!
//! While SA2CO trains (`sa2co train --cosim`) its assessor is a [`Learner`] (the training side's
//! `sa2co-guard-learn` runs this process with one): the replica restarts at each episode, each
//! episode's end is reported with the network's state, and the launcher's checkpoint requests
//! are answered with the assessor's part.

use crate::assess::{restore_assessor, Assessor, Learner};
use crate::fallback::{Answer, Optimiser, SolveInput};
use crate::rule::{Decision, Guard};
use anyhow::{Context, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use sa2co_core::{Algo, AssessorConfig, GuardConfig, Reserve};
use sa2co_ipc::args::GuardArgs as Args;
use sa2co_ipc::msg::*;
use sa2co_ipc::service::{self, open_topic, Error, Ipc, Role, RunId, TopicFactory};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown, MAX_BLOCK};
use sa2co_ipc::{now_ns, topic, Fallback, LifeKind, Meta, Reason, SolveStatus, Source, Trace, PROTOCOL_VERSION};
use sa2co_sim::{PeriodName, Scenario};
use sa2co_store::{Checkpoint, RunFolder};
use std::cell::Cell;
use std::path::Path;
use std::time::Duration;

/// Makes SA2CO's learning assessor for a training run: from the `security` part of its
/// config.json, the folder it freezes into and the run's seed.
pub type MakeLearner = fn(&Scenario, &serde_json::Value, &Path, u64) -> Result<Box<dyn Learner>>;

/// The parts of a run's config.json the guard needs (it is written by `sa2co train`).
#[derive(serde::Deserialize)]
struct TrainPart {
    algo: Algo,
    seed: u64,
    security: serde_json::Value,
}

/// The guard process, from its command line. `learner` trains SA2CO's network when a training
/// run asks for it: the deployed `sa2co-guard` has none and refuses such a run.
pub fn main(name: &'static str, learner: Option<MakeLearner>) -> Result<()> {
    let a: Args = sa2co_ipc::args::from_env(name, "Assesses every proposal of a co-simulated run, with the exact AC power flow or a frozen security network");
    let period = a.period;
    anyhow::ensure!(a.agent_deadline_us < a.solver_deadline_us, "--agent-deadline-us ({}) must be below --solver-deadline-us ({})", a.agent_deadline_us, a.solver_deadline_us);
    let sc = Scenario::load_with(&a.scenario, &a.stress).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    // The process's own configuration, exactly as the flags say; a training run's is its algorithm's.
    let mut config = a.guard.config(None).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        a.learn.is_none() || a.guard == sa2co_core::guard::GuardFlags::default(),
        "--learn: a training run's guard is its algorithm's (config.json); --guard, --exact-band, --guard-mode, --fallback and --reserve go with a run"
    );
    let mut assessor = Assessor::from_config(&config.assessor, &sc).context("--guard")?;
    let training = match &a.learn {
        None => None,
        Some(dir) => {
            let run = RunFolder::new(dir);
            let path = run.config();
            let cfg: TrainPart = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)
                .with_context(|| format!("parsing {}", path.display()))?;
            // Training judges as the paper does: the assessor alone (SA2CO's learning network, or exact).
            (config.mode, config.fallback, config.reserve) = (cfg.algo.training_mode(), cfg.algo.training_fallback(), Reserve::Off);
            if cfg.algo == Algo::Sa2co {
                let make = learner.with_context(|| {
                    format!("{}: SA2CO trains its security network in sa2co-guard-learn, the training side's guard; {name} only runs a frozen one", path.display())
                })?;
                assessor = Assessor::Learning(make(&sc, &cfg.security, run.security().dir(), cfg.seed)?);
            }
            if let Some(ck) = &a.resume_from {
                restore_assessor(&mut assessor, &sc, &run, &Checkpoint::new(ck))?;
            }
            let hours = sa2co_sim::Env::new(&sc, period)?.hours() as u64;
            Some(Training { dir: dir.clone(), hours, first_episode: a.first_episode })
        }
    };
    let args = GuardArgs {
        run: a.run,
        period,
        agent_deadline: Duration::from_micros(a.agent_deadline_us),
        solver_deadline: Duration::from_micros(a.solver_deadline_us),
        spin: a.spin,
        resume: a.resume,
        repeat: a.repeat,
        config,
    };
    serve(args, &sc, assessor, training)?;
    Ok(())
}

#[derive(Debug, Clone)]
pub struct GuardArgs {
    pub run: RunId,
    pub period: PeriodName,
    /// From the state's send time: no proposal by then → the solver.
    pub agent_deadline: Duration,
    /// From the state's send time: no solver answer by then → hold.
    pub solver_deadline: Duration,
    pub spin: bool,
    /// Started by the supervisor in place of a guard that died: take over the grid from the
    /// first state received, whatever its step.
    pub resume: bool,
    /// The simulator loops over the period (`sa2co-sim --repeat`): so does the replica.
    pub repeat: bool,
    /// What the process runs: its mode, fallback objective and reserve are reported in its ready message.
    pub config: GuardConfig,
}

/// The guard's ready message carries the mode and fallback codes it runs, its assessor's kind
/// (0 exact, 1 network, 2 hybrid) and its reserve (0 persistence, 1 none):
/// `[mode, 16·reserve + 4·kind + fallback]`.
pub fn ready_config(c: &GuardConfig) -> [f64; 2] {
    let kind = match c.assessor {
        AssessorConfig::Exact => 0,
        AssessorConfig::Network { .. } => 1,
        AssessorConfig::Hybrid { .. } => 2,
    };
    let reserve = match c.reserve {
        Reserve::Persistence => 0,
        Reserve::Off => 1,
    };
    [f64::from(c.mode.code()), f64::from(16 * reserve + 4 * kind + c.fallback.code())]
}

/// What the guard process does besides guarding while a policy trains.
#[derive(Debug, Clone)]
pub struct Training {
    /// The run folder (checkpoints go into `checkpoint.tmp/` there).
    pub dir: std::path::PathBuf,
    /// Steps per episode.
    pub hours: u64,
    /// Episodes done before this process started (a resumed run).
    pub first_episode: u64,
}

/// Shortest interval at which the guard looks for a state nobody has proposed for.
const TICK_MIN_NS: u64 = 100_000;

/// The solver process behind [`Optimiser`], bounded by the present step's deadline.
struct RemoteSolver<'a> {
    requests: &'a TopicFactory<SolveRequestHeader>,
    request_pub: Publisher<Ipc, [f64], SolveRequestHeader>,
    answer_sub: Subscriber<Ipc, [f64], SolveResponseHeader>,
    inbox: &'a Inbox,
    bell: Doorbell,
    stop: &'a Shutdown,
    run: RunId,
    step: u64,
    deadline_ns: u64,
    /// The step's trace, which the solver's hops are added to (read again when the command is sent).
    trace: &'a Cell<Trace>,
    fallback: Fallback,
}

impl RemoteSolver<'_> {
    /// Sends the request and waits for the answer until the deadline (`Ok(None)` when late).
    fn request(&mut self, i: &SolveInput) -> Result<Option<(SolveResponseHeader, Vec<f64>)>, Error> {
        let n_bus = i.injections.p_mw.len();
        // Project needs a usable proposal; without one (late, not finite) the cost objective, as in-process.
        let (objective, proposal) = match (self.fallback, &i.proposal) {
            (Fallback::Project, Some(p)) => (Fallback::Project, p.as_slice()),
            _ => (Fallback::Cost, &[][..]),
        };
        let header = SolveRequestHeader {
            meta: Meta::new(self.run.0, self.step),
            c_e: i.c_e,
            c_r: i.c_r,
            objective: objective.code(),
            n_bus: n_bus as u32,
            n_ess: i.lo.len() as u32,
            _reserved: 0,
            trace: self.trace.get(),
        };
        let parts = [&i.injections.p_mw[..], &i.injections.q_mvar, &i.lo, &i.hi, proposal];
        let sent = service::send(&self.request_pub, header, &parts).map_err(|e| Error(format!("a solver request: {e}")))?;
        self.trace.set(Trace { solver_sent_ns: sent, ..self.trace.get() });
        self.bell.ring()?;
        let (run, answers) = (self.run.0, &self.answer_sub);
        let answer = self.inbox.until(Some(self.deadline_ns), self.stop, || {
            // Answers to earlier requests (given up at their deadline) are passed over.
            while let Some(r) = answers.receive().map_err(service::context("receiving the solver's answer"))? {
                let h = *r.user_header();
                if h.meta.is_for(run) && h.trace.solver_sent_ns == sent {
                    return Ok(Some((h, r.payload().to_vec())));
                }
            }
            Ok(None)
        })?;
        if let Some((h, _)) = &answer {
            self.trace.set(Trace { solver_recv_ns: h.trace.solver_recv_ns, solver_reply_ns: h.meta.sent_ns, guard_reply_ns: now_ns(), ..self.trace.get() });
        }
        Ok(answer)
    }
}

impl Optimiser for RemoteSolver<'_> {
    fn solve(&mut self, i: &SolveInput) -> Result<Answer, Reason> {
        // Nobody to ask on this host. (A solver on another host is reached through the tunnel,
        // which subscribes for it: a dead one there shows as a late answer, and a hold.)
        if self.requests.dynamic_config().number_of_subscribers() == 0 {
            return Err(Reason::SolverUnavailable);
        }
        match self.request(i) {
            Ok(Some((h, p))) => match h.status() {
                Ok(SolveStatus::Optimal) if p.len() == i.lo.len() => Ok(Answer::Safe(p)),
                Ok(SolveStatus::Infeasible | SolveStatus::Unverified) if p.len() == i.lo.len() => Ok(Answer::LeastViolation(p, Reason::SolverInfeasible)),
                _ => Err(Reason::SolverFailed),
            },
            Ok(None) => Err(Reason::SolverLate),
            Err(e) => {
                eprintln!("sa2co-guard: step {}: {e}", self.step);
                Err(Reason::SolverFailed)
            }
        }
    }
}

/// One state, copied out of shared memory.
struct StateMsg {
    header: StateHeader,
    obs: Vec<f64>,
}

/// The state of step `t`; older ones (a history sample) are skipped, a newer one means a step
/// went by unassessed, which cannot happen in a sound run.
fn state_for(sub: &Subscriber<Ipc, [f64], StateHeader>, run: RunId, t: u64) -> Result<Option<StateMsg>, Error> {
    while let Some(s) = sub.receive().map_err(service::context("receiving a state"))? {
        let h = *s.user_header();
        if !h.meta.is_for(run.0) || h.meta.step < t {
            continue;
        }
        if h.meta.step > t {
            return Err(Error(format!("received the state of step {} while waiting for step {t}", h.meta.step)));
        }
        return Ok(Some(StateMsg { header: h, obs: sa2co_ipc::decode::state_obs(&h, s.payload()).map_err(Error)?.to_vec() }));
    }
    Ok(None)
}

/// The newest state of this run, whatever its step: where a resumed guard takes over.
fn any_state(sub: &Subscriber<Ipc, [f64], StateHeader>, run: RunId) -> Result<Option<StateMsg>, Error> {
    let mut newest = None;
    while let Some(s) = sub.receive().map_err(service::context("receiving a state"))? {
        let h = *s.user_header();
        if h.meta.is_for(run.0) {
            newest = Some(StateMsg { header: h, obs: sa2co_ipc::decode::state_obs(&h, s.payload()).map_err(Error)?.to_vec() });
        }
    }
    Ok(newest)
}

/// Says on stderr why a proposal on this run's service is ignored: another run's, or another
/// protocol version's (an outside agent built against another sa2co-ipc). The first few only.
fn report_foreign(m: &Meta, run: RunId, t: u64) {
    static REPORTED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    const MAX_REPORTS: usize = 5;
    let n = REPORTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    if n >= MAX_REPORTS {
        return;
    }
    let why = if m.protocol != PROTOCOL_VERSION {
        format!("it speaks protocol version {}, this guard {PROTOCOL_VERSION}", m.protocol)
    } else {
        format!("it is for run {:016x}, this is run {run}", m.run_id)
    };
    let more = if n + 1 == MAX_REPORTS { " (further ones are not reported)" } else { "" };
    eprintln!("sa2co-guard: step {t}: ignored a proposal from pid {}: {why}{more}", m.sender_pid);
}

/// A proposal for step `t` sent by `deadline_ns`. One sent later is late even when it is
/// already waiting when the guard looks (the guard is woken by proposals, not states), so
/// whether a step falls back depends on the agent alone. During a swap two agents may answer:
/// the first counts, but once a newer generation has proposed, older ones are ignored, so the
/// handover happens once and does not depend on how soon the old agent is stopped.
fn proposal_for(
    sub: &Subscriber<Ipc, [f64], ProposalHeader>,
    run: RunId,
    t: u64,
    deadline_ns: u64,
    newest_generation: &mut u32,
) -> Result<Option<(ProposalHeader, Vec<f64>, u64)>, Error> {
    while let Some(s) = sub.receive().map_err(service::context("receiving a proposal"))? {
        let h = *s.user_header();
        if !h.meta.is_for(run.0) {
            report_foreign(&h.meta, run, t);
            continue;
        }
        if h.generation < *newest_generation {
            continue;
        }
        *newest_generation = h.generation;
        if h.meta.step == t && h.meta.sent_ns <= deadline_ns {
            return Ok(Some((h, s.payload().to_vec(), now_ns())));
        }
    }
    Ok(None)
}

/// Serves until SIGTERM/SIGINT. Returns the number of commands sent.
pub fn serve(a: GuardArgs, sc: &Scenario, assessor: Assessor, training: Option<Training>) -> Result<u64> {
    let stop = Shutdown::install()?;
    let mut guard = Guard::new(sc, a.period, assessor, a.config.mode)?.with_reserve(a.config.reserve);
    let n_ess = sc.ess.len();
    let node = service::node(Role::Guard, a.run)?;
    let states = open_topic::<topic::State>(&node, a.run)?;
    let state_sub = states.subscriber_builder().create().map_err(service::context("subscribing to the state"))?;
    let proposals = open_topic::<topic::Proposal>(&node, a.run)?;
    let proposal_sub = proposals.subscriber_builder().create().map_err(service::context("subscribing to proposals"))?;
    let commands = open_topic::<topic::Command>(&node, a.run)?;
    let command_pub = service::publisher::<topic::Command>(&commands, n_ess)?;
    let requests = open_topic::<topic::SolveRequest>(&node, a.run)?;
    let answers = open_topic::<topic::SolveResponse>(&node, a.run)?;
    let inbox = Inbox::new(&service::open_wake(&node, a.run, Role::Guard)?, a.spin)?;
    let sim = Doorbell::new(&service::open_wake(&node, a.run, Role::Sim)?, a.spin)?;
    let trace = Cell::new(Trace::default());
    let mut solver = RemoteSolver {
        requests: &requests,
        request_pub: service::publisher::<topic::SolveRequest>(&requests, 2 * sc.network.n_bus() + 3 * n_ess)?,
        answer_sub: answers.subscriber_builder().create().map_err(service::context("subscribing to the solver's answers"))?,
        inbox: &inbox,
        bell: Doorbell::new(&service::open_wake(&node, a.run, Role::Solver)?, a.spin)?,
        stop: &stop,
        run: a.run,
        step: 0,
        deadline_ns: 0,
        trace: &trace,
        fallback: a.config.fallback,
    };
    let (life_pub, life_sub) = announce_ready(&node, &a)?;

    let (agent_ns, solver_ns) = (a.agent_deadline.as_nanos() as u64, a.solver_deadline.as_nanos() as u64);
    // The simulator does not wake the guard for a new state: the proposal does, so a step costs
    // one wake-up here, not two. Without a proposal the guard finds the state within a tick,
    // well before the agent deadline, and then waits for that deadline exactly.
    let tick = (agent_ns / 4).clamp(TICK_MIN_NS, MAX_BLOCK.as_nanos() as u64);
    let mut newest_generation = 0;
    let mut t = 0;
    // When resuming: the step the state in hand is for, and when this guard first saw it.
    let mut resumed: Option<(u64, u64)> = None;
    loop {
        let first = a.resume && resumed.is_none();
        let Some(st) = inbox.until(Some(now_ns() + tick), &stop, || {
            if let Some(tr) = &training {
                serve_checkpoints(&life_sub, &life_pub, a.run, tr, guard.assessor())?;
            }
            if first {
                any_state(&state_sub, a.run)
            } else {
                state_for(&state_sub, a.run, t)
            }
        })?
        else {
            if stop.requested() {
                break;
            }
            continue;
        };
        if let (Some(tr), Assessor::Learning(l)) = (training.as_ref().filter(|tr| t % tr.hours == 0), guard.assessor_mut()) {
            l.begin_episode(tr.first_episode + t / tr.hours);
        }
        if first {
            t = st.header.meta.step;
            take_over(&mut guard, &st)?;
            resumed = Some((t, now_ns()));
        } else {
            if a.repeat && guard.replica().env().done() {
                guard.replica_mut().rewind();
            }
            guard.replica_mut().sync(&st.obs).with_context(|| format!("step {t}"))?;
        }
        // The state a resumed guard takes over was sent before it started: its deadlines run
        // from when it was seen, so the step is still judged (the agent's proposal for it went
        // to the guard that died, so it falls to the solver).
        let state_sent = resumed.filter(|&(step, _)| step == t).map_or(st.header.meta.sent_ns, |(_, seen)| seen);
        let agent_deadline = state_sent + agent_ns;
        let proposal = inbox.until(Some(agent_deadline), &stop, || proposal_for(&proposal_sub, a.run, t, agent_deadline, &mut newest_generation))?;
        let (generation, step_trace, p) = match proposal {
            Some((h, p, recv)) => (h.generation, Trace { proposal_sent_ns: h.meta.sent_ns, guard_recv_ns: recv, ..h.trace }, Some(p)),
            None => (NO_GENERATION, Trace { state_sent_ns: state_sent, ..Default::default() }, None),
        };
        solver.step = t;
        solver.deadline_ns = state_sent + solver_ns;
        trace.set(step_trace);
        // Sent between the decision and the replica's commit: the commit's power flow is not on
        // the command's path.
        let send = |d: &Decision| -> Result<()> {
            service::send(&command_pub, command_header(a.run, t, d, generation, trace.get()), &[&d.p_ess_mw])?;
            sim.ring()?;
            Ok(())
        };
        guard.step_then(p.as_deref(), &mut solver, send).with_context(|| format!("step {t}"))?;
        t += 1;
        if let Some(tr) = training.as_ref().filter(|tr| t % tr.hours == 0) {
            end_episode(&mut guard, tr, &life_pub, a.run, t)?;
        }
    }
    Ok(t)
}

/// The lifecycle ports, and the ready message, which says what this process runs for the
/// launcher to check against what it asked for.
fn announce_ready(node: &Node<Ipc>, a: &GuardArgs) -> Result<(LifePub, LifeSub)> {
    let life = service::open_lifecycle(node, a.run)?;
    let life_pub = life.publisher_builder().create().map_err(service::context("creating the lifecycle publisher"))?;
    let life_sub = life.subscriber_builder().create().map_err(service::context("subscribing to the lifecycle"))?;
    let mut ready = Lifecycle::new(a.run.0, 0, LifeKind::Ready, Role::Guard, 0);
    ready.value = ready_config(&a.config);
    life_pub.send_copy(ready).map_err(service::context("announcing readiness"))?;
    Ok((life_pub, life_sub))
}

/// A restarted guard takes over the run from the state in hand.
fn take_over(guard: &mut Guard, st: &StateMsg) -> Result<()> {
    let (t, hour) = (st.header.meta.step, st.header.hour);
    guard.replica_mut().resume(hour as usize, &st.obs).with_context(|| format!("taking over at step {t}, hour {hour}"))?;
    eprintln!("sa2co-guard: took over the run at step {t} (hour {hour}); its last safe command is not known here, so a hold is zero power");
    Ok(())
}

/// The command's header: the decision's provenance, marked assessed, with the agent's
/// generation only when the agent's proposal is what goes out.
fn command_header(run: RunId, t: u64, d: &Decision, generation: u32, trace: Trace) -> CommandHeader {
    CommandHeader {
        meta: Meta::new(run.0, t),
        assessed: ASSESSED,
        generation: if d.source == Source::Agent { generation } else { NO_GENERATION },
        source: d.source as u8,
        reason: d.reason as u8,
        hold_reason: d.hold_reason as u8,
        exact_check: d.exact_check as u8,
        flagged: d.flagged as u32,
        exact_checks: d.exact_checks,
        _reserved: 0,
        trace,
    }
}

/// A training episode ended after step `t − 1`: reports the security network's state to the
/// launcher and restarts the replica's episode.
fn end_episode(guard: &mut Guard, tr: &Training, life_pub: &LifePub, run: RunId, t: u64) -> Result<()> {
    let (rmse, frozen) = guard.assessor().security_state();
    let mut m = Lifecycle::new(run.0, t - 1, LifeKind::Episode, Role::Guard, (tr.first_episode + t / tr.hours) as u32);
    m.value = [rmse.unwrap_or(f64::NAN), f64::from(u8::from(frozen))];
    life_pub.send_copy(m).map_err(service::context("reporting the episode"))?;
    guard.replica_mut().restart()?;
    Ok(())
}

/// Answers the launcher's checkpoint requests with the assessor's part.
fn serve_checkpoints(life_sub: &LifeSub, life_pub: &LifePub, run: RunId, tr: &Training, assessor: &Assessor) -> Result<(), Error> {
    while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
        if m.is(run.0, LifeKind::Checkpoint) {
            crate::assess::save_assessor(assessor, &sa2co_store::RunFolder::new(&tr.dir).checkpoint_tmp()).map_err(|e| Error(format!("writing the guard's checkpoint: {e:#}")))?;
            life_pub
                .send_copy(Lifecycle::new(run.0, m.meta.step, LifeKind::Checkpointed, Role::Guard, m.generation))
                .map_err(service::context("answering the checkpoint request"))?;
        }
    }
    Ok(())
}

type LifeSub = iceoryx2::port::subscriber::Subscriber<Ipc, Lifecycle, ()>;
type LifePub = iceoryx2::port::publisher::Publisher<Ipc, Lifecycle, ()>;
