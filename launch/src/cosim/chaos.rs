//! `sa2co soak --chaos SEED`: faults at random steps of a long run. A schedule drawn from the
//! seed sends kill -9 or SIGSTOP to the agent, the guard or the solver; the launcher sends each
//! while the run goes on, one at a time (the next only once the last is detected and its
//! replacement ready), and pairs it with the supervisor's record of its detection and recovery.
//! The same seed gives the same schedule; which step each fault lands on depends on how fast the
//! replacements start.

use super::procs::Procs;
use super::record::{Hops, Latency};
use super::supervise::{ms, Fault};
use rand::{Rng, SeedableRng};
use sa2co_ipc::{now_ns, Role};
use serde::Serialize;
use std::collections::BTreeMap;

/// A replacement that was ready and has served no step this many steps after its fault (a
/// solver that nobody asked) counts as recovered: the next fault may go.
const SETTLE_STEPS: usize = 24;
/// A fault the supervisor has not seen after this many steps is recorded as undetected, and a
/// stopped process is let go on (SIGCONT): a solver stopped while nobody asks it is harmless
/// until it is asked, and hangs are told only by missed deadlines.
const GIVE_UP_STEPS: usize = 1_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    /// kill -9: a crash.
    Kill,
    /// SIGSTOP: a hang, the process alive with its shared memory.
    Stop,
}

impl Signal {
    fn number(self) -> libc::c_int {
        match self {
            Signal::Kill => libc::SIGKILL,
            Signal::Stop => libc::SIGSTOP,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Signal::Kill => "kill -9",
            Signal::Stop => "SIGSTOP",
        }
    }
}

/// `--chaos SEED --faults N`.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    pub seed: u64,
    pub faults: usize,
}

#[derive(Debug, Clone, Copy)]
struct Planned {
    step: usize,
    role: Role,
    signal: Signal,
}

/// One fault sent, and what the supervisor made of it.
#[derive(Debug, Clone, Serialize)]
pub struct Injected {
    pub role: &'static str,
    pub signal: Signal,
    /// The step the schedule chose, and the steps executed when the signal went (later when the
    /// previous fault was still being recovered from).
    pub planned_step: usize,
    pub at_step: usize,
    pub pid: u32,
    /// Signal → the launcher's verdict, ms; none: not detected within the give-up steps.
    pub detected_ms: Option<f64>,
    pub cause: Option<String>,
    /// Signal → the replacement ready, and → the first step it served, ms.
    pub ready_ms: Option<f64>,
    pub recovery_ms: Option<f64>,
    pub recovered_at_step: Option<usize>,
    #[serde(skip)]
    sent_ns: u64,
}

/// The schedule being worked through.
pub struct Chaos {
    seed: u64,
    planned: Vec<Planned>,
    next: usize,
    /// The fault sent and not yet settled (an index into `injected`).
    pending: Option<usize>,
    injected: Vec<Injected>,
}

impl Chaos {
    /// `plan.faults` faults at distinct steps drawn uniformly over the middle of a run of
    /// `steps` (from 1 % to 95 %), each to a role and with a signal drawn uniformly.
    pub fn new(plan: Plan, steps: usize) -> Chaos {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(plan.seed);
        let (lo, hi) = (steps / 100 + 1, steps * 19 / 20);
        let mut at: Vec<usize> = rand::seq::index::sample(&mut rng, hi.saturating_sub(lo).max(1), plan.faults.min(hi.saturating_sub(lo))).into_iter().map(|i| lo + i).collect();
        at.sort_unstable();
        let planned = at
            .into_iter()
            .map(|step| Planned { step, role: [Role::Agent, Role::Guard, Role::Solver][rng.gen_range(0..3)], signal: if rng.gen_bool(0.5) { Signal::Kill } else { Signal::Stop } })
            .collect();
        Chaos { seed: plan.seed, planned, next: 0, pending: None, injected: Vec::new() }
    }

    /// Call each time round the run loop: settles the pending fault from the supervisor's
    /// record, or sends the next one once its step has come.
    pub fn tick(&mut self, steps: usize, procs: &Procs, faults: &[Fault]) {
        if let Some(i) = self.pending {
            let x = &mut self.injected[i];
            match faults.iter().find(|f| f.pid == x.pid) {
                Some(f) => {
                    let from_signal = ms(f.detected_ns.saturating_sub(x.sent_ns));
                    x.detected_ms = Some(from_signal);
                    x.cause = Some(f.cause.clone());
                    x.ready_ms = f.ready_ms.map(|r| r + from_signal);
                    x.recovery_ms = f.recovery_ms.map(|r| r + from_signal);
                    x.recovered_at_step = f.recovered_at_step;
                    if f.recovered_at_step.is_some() || (f.ready_ms.is_some() && steps >= f.at_step + SETTLE_STEPS) {
                        self.pending = None;
                    }
                }
                None if steps >= x.at_step + GIVE_UP_STEPS => {
                    if x.signal == Signal::Stop {
                        // SAFETY: a signal to our own child, which the supervisor has not reaped.
                        unsafe { libc::kill(x.pid as libc::pid_t, libc::SIGCONT) };
                    }
                    self.pending = None;
                }
                None => {}
            }
            return;
        }
        let Some(&p) = self.planned.get(self.next).filter(|p| steps >= p.step) else { return };
        // The agent of the newest generation: an older one is on its way out of a swap.
        let Some(target) = procs.0.iter().filter(|x| x.role == p.role).max_by_key(|x| x.generation) else { return };
        self.next += 1;
        let (pid, sent_ns) = (target.pid(), now_ns());
        // SAFETY: a signal to our own child, still in `procs`, so not yet reaped.
        unsafe { libc::kill(pid as libc::pid_t, p.signal.number()) };
        self.injected.push(Injected {
            role: p.role.name(),
            signal: p.signal,
            planned_step: p.step,
            at_step: steps,
            pid,
            detected_ms: None,
            cause: None,
            ready_ms: None,
            recovery_ms: None,
            recovered_at_step: None,
            sent_ns,
        });
        self.pending = Some(self.injected.len() - 1);
    }

    pub fn report(self) -> Report {
        let mut by_fault: BTreeMap<String, Vec<&Injected>> = BTreeMap::new();
        for x in &self.injected {
            by_fault.entry(format!("{} {}", x.signal.name(), x.role)).or_default().push(x);
        }
        let summary = by_fault
            .into_iter()
            .map(|(k, xs)| {
                let mut times = Hops::default();
                let ns = |ms: Option<f64>| ms.map(|v| (v * 1e6) as u64);
                for x in &xs {
                    times.record("detected", ns(x.detected_ms));
                    times.record("ready", ns(x.ready_ms));
                    times.record("serving", ns(x.recovery_ms));
                }
                let s = FaultSummary {
                    sent: xs.len(),
                    detected: xs.iter().filter(|x| x.detected_ms.is_some()).count(),
                    recovered: xs.iter().filter(|x| x.recovered_at_step.is_some()).count(),
                    times_us: times.latencies(),
                };
                (k, s)
            })
            .collect();
        Report { seed: self.seed, planned: self.planned.len(), sent: self.injected.len(), summary, faults: self.injected }
    }
}

/// What `--chaos` reports: every fault, and per kind of fault how long it took.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub seed: u64,
    pub planned: usize,
    pub sent: usize,
    /// By "SIGNAL ROLE".
    pub summary: BTreeMap<String, FaultSummary>,
    pub faults: Vec<Injected>,
}

#[derive(Debug, Clone, Serialize)]
pub struct FaultSummary {
    pub sent: usize,
    pub detected: usize,
    pub recovered: usize,
    /// From the signal to the verdict (`detected`), to the replacement ready (`ready`) and to
    /// the first step it served (`serving`), µs; a time no fault of the kind reached is left out.
    pub times_us: BTreeMap<&'static str, Latency>,
}

pub fn print(r: &Report) {
    println!("  chaos (seed {}): {} of {} faults sent", r.seed, r.sent, r.planned);
    for (k, s) in &r.summary {
        let show = |t: &str| s.times_us.get(t).map_or("-".to_string(), |l| format!("p50 {:.1}, p99 {:.1}, max {:.1} ms", l.p50 / 1e3, l.p99 / 1e3, l.max / 1e3));
        println!(
            "    {k}: {} sent, {} detected, {} recovered; detected {}; ready {}; serving {}",
            s.sent,
            s.detected,
            s.recovered,
            show("detected"),
            show("ready"),
            show("serving")
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_gives_one_schedule_of_distinct_steps_inside_the_run() {
        let plan = Plan { seed: 7, faults: 120 };
        let (a, b) = (Chaos::new(plan, 100_000), Chaos::new(plan, 100_000));
        let steps: Vec<usize> = a.planned.iter().map(|p| p.step).collect();
        assert_eq!(steps, b.planned.iter().map(|p| p.step).collect::<Vec<_>>());
        assert_eq!(steps.len(), 120);
        assert!(steps.windows(2).all(|w| w[0] < w[1]), "distinct and in order");
        assert!(steps[0] > 1_000 && steps[119] < 95_000);
        // Every role gets both signals.
        for role in [Role::Agent, Role::Guard, Role::Solver] {
            for signal in [Signal::Kill, Signal::Stop] {
                assert!(a.planned.iter().any(|p| p.role == role && p.signal == signal), "{} {}", signal.name(), role.name());
            }
        }
        let other = Chaos::new(Plan { seed: 8, faults: 120 }, 100_000);
        assert_ne!(steps, other.planned.iter().map(|p| p.step).collect::<Vec<_>>());
    }
}
