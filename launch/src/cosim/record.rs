//! What the launcher keeps of each executed step (the simulator's telemetry) and of the run's
//! agent exits and swaps, and the latency of each hop from the timestamps every message carries.

use hdrhistogram::Histogram;
use sa2co_guard::in_process::Stamps;
use sa2co_ipc::msg::TelemetryHeader;
use sa2co_ipc::{Source, Trace};
use sa2co_sim::env::StepResult;
use serde::Serialize;
use std::collections::BTreeMap;

/// One executed step as the launcher received it.
pub struct StepRec {
    pub h: TelemetryHeader,
    pub p_ess_mw: Vec<f64>,
    pub soe: Vec<f64>,
}

impl StepRec {
    pub fn source(&self) -> Option<Source> {
        Source::from_u8(self.h.source)
    }
    pub fn result(&self) -> StepResult {
        let h = &self.h;
        StepResult {
            reward: h.reward,
            cost_gbp: h.cost_gbp,
            violations: h.violations as usize,
            below_pu: h.below_pu,
            above_pu: h.above_pu,
            min_vm_pu: h.min_vm_pu,
            max_vm_pu: h.max_vm_pu,
            slack_p_mw: h.slack_p_mw,
            hour: h.hour as usize,
            done: h.done == 1,
        }
    }
}

/// Percentiles of one latency, µs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Latency {
    pub count: u64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// Latencies by hop name, in ns, into HDR histograms.
#[derive(Default)]
pub struct Hops(BTreeMap<&'static str, Histogram<u64>>);

impl Hops {
    pub fn record(&mut self, hop: &'static str, ns: Option<u64>) {
        if let Some(ns) = ns {
            // 1 ns to an hour, 3 significant digits.
            let h = self.0.entry(hop).or_insert_with(|| Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds and precision"));
            h.saturating_record(ns.max(1));
        }
    }

    pub fn latencies(&self) -> BTreeMap<&'static str, Latency> {
        let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
        self.0.iter().map(|(k, h)| (*k, Latency { count: h.len(), p50: us(h, 0.5), p90: us(h, 0.9), p99: us(h, 0.99), p999: us(h, 0.999), max: h.max() as f64 / 1e3 })).collect()
    }
}

/// The hops of the co-simulation, in chain order; the measured spans of each [`Trace`].
/// `guard_solver_guard` is the request, the solve and the answer; the other three split it.
/// A hop's span in a trace, ns, when both its ends happened.
pub type Span = fn(&Trace) -> Option<u64>;

pub const COSIM_HOPS: [(&str, Span); 10] = [
    ("state_to_agent", |t| Trace::span(t.state_sent_ns, t.agent_recv_ns)),
    ("agent_compute", |t| Trace::span(t.agent_recv_ns, t.proposal_sent_ns)),
    ("agent_to_guard", |t| Trace::span(t.proposal_sent_ns, t.guard_recv_ns)),
    ("guard_compute", |t| Trace::span(t.guard_recv_ns, t.command_sent_ns)),
    ("guard_solver_guard", |t| Trace::span(t.solver_sent_ns, t.guard_reply_ns)),
    ("guard_to_solver", |t| Trace::span(t.solver_sent_ns, t.solver_recv_ns)),
    ("solver_compute", |t| Trace::span(t.solver_recv_ns, t.solver_reply_ns)),
    ("solver_to_guard", |t| Trace::span(t.solver_reply_ns, t.guard_reply_ns)),
    ("guard_to_sim", |t| Trace::span(t.command_sent_ns, t.sim_recv_ns)),
    ("end_to_end", |t| Trace::span(t.state_sent_ns, t.sim_recv_ns)),
];

pub fn cosim_latency(steps: &[StepRec]) -> BTreeMap<&'static str, Latency> {
    let mut hops = Hops::default();
    for s in steps {
        for (name, span) in COSIM_HOPS {
            hops.record(name, span(&s.h.trace));
        }
    }
    hops.latencies()
}

/// The same spans of the in-process loop: there the messages are function calls.
pub fn in_process_record(hops: &mut Hops, s: &Stamps) {
    hops.record("agent_compute", Trace::span(s.observed, s.proposed));
    hops.record("guard_compute", Trace::span(s.proposed, s.decided));
    hops.record("end_to_end", Trace::span(s.observed, s.decided));
}

/// An agent process that ended during the run, and how.
#[derive(Debug, Clone, Serialize)]
pub struct AgentExit {
    pub generation: u32,
    pub pid: u32,
    pub status: String,
    /// Steps executed when the launcher noticed.
    pub after_step: usize,
}

/// One `sa2co swap`.
#[derive(Debug, Clone, Serialize)]
pub struct SwapRecord {
    pub agent: String,
    pub to_generation: u32,
    /// Steps executed when the request arrived.
    pub requested_at_step: usize,
    /// First step executed from the new agent's proposal (none if it never proposed a safe one).
    pub first_step_of_new_agent: Option<usize>,
    /// Steps from the request to that one covered by the optimiser or hold.
    pub fallback_steps: usize,
}

impl SwapRecord {
    pub fn settle(&mut self, steps: &[StepRec]) {
        let from = self.requested_at_step.min(steps.len());
        self.first_step_of_new_agent = steps[from..].iter().position(|s| s.h.generation == self.to_generation).map(|i| from + i);
        let end = self.first_step_of_new_agent.unwrap_or(steps.len());
        self.fallback_steps = steps[from..end].iter().filter(|s| s.source() != Some(Source::Agent)).count();
    }
}
