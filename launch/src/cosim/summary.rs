//! What a run did, from the simulator's per-step telemetry: costs, provenance counts, voltages,
//! latencies; printed, and written as JSON and CSV.

use super::record::{AgentExit, Latency, StepRec, SwapRecord, COSIM_HOPS};
use super::soak::{RssSample, SoakReport};
use super::supervise::Fault;
use sa2co_ipc::{ExactCheck, Reason, Source};
use sa2co_sim::env::RunSummary;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

#[derive(Debug, Default, Serialize)]
pub struct Commands {
    pub agent: usize,
    pub optimiser: usize,
    pub hold: usize,
    pub least_violation: usize,
}

#[derive(Debug, Serialize)]
pub struct Summary {
    pub run_id: String,
    pub scenario: String,
    pub period: String,
    pub agent: String,
    /// What the guard process ran (it reports its mode, assessor kind and fallback when ready).
    pub guard: sa2co_core::GuardConfig,
    pub mode: &'static str,
    pub realtime_ms: Option<u64>,
    pub spin: bool,
    pub cores: BTreeMap<&'static str, usize>,
    pub steps: usize,
    pub steps_planned: usize,
    pub days: f64,
    /// £/day over the executed steps (eq. 1).
    pub cost_per_day: f64,
    /// The same steps with every ESS idle, computed in this process.
    pub uncontrolled_cost_per_day: f64,
    pub improvement_pct: f64,
    pub total_cost_gbp: f64,
    pub total_reward: f64,
    pub commands: Commands,
    /// Why the agent's proposal was not executed, by reason.
    pub fallback_reasons: BTreeMap<&'static str, usize>,
    /// Why the optimiser's command was not executed either, by reason (hold commands).
    pub hold_reasons: BTreeMap<&'static str, usize>,
    /// Messages on the command topic the simulator refused (unassessed, other step or run).
    pub refused_commands: u64,
    /// The guard's mode: `verified` (every command checked by the exact power flow before it is
    /// sent), `paper` or `unguarded`.
    pub guard_mode: &'static str,
    /// What the exact power flow said of the assessor's verdicts, from the guard's commands.
    pub assessor: sa2co_guard::Record,
    /// Steps whose executed command put a bus outside the limits (exact AC power flow).
    pub unsafe_executed: usize,
    /// Bus-steps outside the limits, and their depth (Σ of (V_min − |V|)⁺ and (|V| − V_max)⁺, p.u.·h).
    pub violations: usize,
    pub below_vmin_puh: f64,
    pub above_vmax_puh: f64,
    /// The same steps with every ESS idle: unsafe hours, bus-hours and depth (p.u.·h).
    pub uncontrolled_unsafe_hours: usize,
    pub uncontrolled_violations: usize,
    pub uncontrolled_depth_puh: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    pub agent_exits: Vec<AgentExit>,
    pub swaps: Vec<SwapRecord>,
    /// Agents, guards and solvers that died or hung and were restarted (`supervise`).
    pub restarts: Vec<Fault>,
    /// Resident set of each process (and the launcher), kB, at the first step and at 95 % of the run.
    pub rss_kb: Vec<RssSample>,
    /// `sa2co soak` only: latency of the first and last windows, resident sets.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub soak: Option<SoakReport>,
    pub latency_us: BTreeMap<&'static str, Latency>,
    /// With `--profile`: the same loop through function calls.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub in_process_us: Option<BTreeMap<&'static str, Latency>>,
    /// Which host each role ran on (several hosts: `--netns-demo`).
    pub placement: BTreeMap<&'static str, String>,
    /// The tunnel between the hosts: carrier, endpoints, messages and bytes each way, set-up,
    /// refused peers and the steps the link cost; null on one host.
    pub tunnel: Option<super::hosts::TunnelReport>,
    /// `sa2co soak --chaos` only: the faults sent, each with its detection and recovery.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chaos: Option<super::chaos::Report>,
    pub interrupted: bool,
}

/// The assessor's record, from what each executed command says of its decision.
pub fn assessor_record(steps: &[StepRec]) -> sa2co_guard::Record {
    let mut r = sa2co_guard::Record::default();
    for s in steps {
        r.count(ExactCheck::from_u8(s.h.exact_check), s.h.exact_checks);
    }
    r
}

/// Totals over the executed steps, by sa2co-sim's own accounting.
pub fn totals(steps: &[StepRec]) -> RunSummary {
    let mut s = RunSummary::new();
    for r in steps {
        s.record(&r.result());
    }
    s
}

pub fn count(steps: &[StepRec]) -> (Commands, BTreeMap<&'static str, usize>, BTreeMap<&'static str, usize>) {
    let mut c = Commands::default();
    let (mut why, mut hold) = (BTreeMap::new(), BTreeMap::new());
    let name = |v: u8| Reason::from_u8(v).map_or("unknown", Reason::name);
    for s in steps {
        match s.source() {
            Some(Source::Agent) => c.agent += 1,
            Some(Source::Optimiser) => c.optimiser += 1,
            Some(Source::Hold) => c.hold += 1,
            Some(Source::LeastViolation) => c.least_violation += 1,
            None => {}
        }
        if s.source() != Some(Source::Agent) {
            *why.entry(name(s.h.reason)).or_insert(0) += 1;
        }
        if matches!(s.source(), Some(Source::Hold | Source::LeastViolation)) {
            *hold.entry(name(s.h.hold_reason)).or_insert(0) += 1;
        }
    }
    (c, why, hold)
}

/// Per-step CSV: provenance, cost, voltages, executed powers and SoE after the step. Floats are
/// written in Rust's shortest round-trip form, so reading them back gives the same bits.
pub fn trace_csv(steps: &[StepRec]) -> String {
    let n = steps.first().map_or(0, |s| s.p_ess_mw.len());
    let mut out = String::from("step,hour,source,reason,hold_reason,generation,cost_gbp,reward,violations,min_vm_pu,max_vm_pu");
    for k in 1..=n {
        write!(out, ",p_ess_mw_{k}").unwrap();
    }
    for k in 1..=n {
        write!(out, ",soe_{k}").unwrap();
    }
    out.push('\n');
    let name = |v: u8| Reason::from_u8(v).map_or("unknown", Reason::name);
    for s in steps {
        let h = &s.h;
        let src = s.source().map_or("unknown", Source::name);
        let generation = if h.generation == sa2co_ipc::msg::NO_GENERATION { String::new() } else { h.generation.to_string() };
        write!(
            out,
            "{},{},{src},{},{},{generation},{},{},{},{},{}",
            h.meta.step,
            h.hour,
            name(h.reason),
            name(h.hold_reason),
            h.cost_gbp,
            h.reward,
            h.violations,
            h.min_vm_pu,
            h.max_vm_pu
        )
        .unwrap();
        for v in s.p_ess_mw.iter().chain(&s.soe) {
            write!(out, ",{v}").unwrap();
        }
        out.push('\n');
    }
    out
}

/// The latency table, co-simulation beside the in-process loop when there is one.
pub fn latency_table(cosim: &BTreeMap<&'static str, Latency>, inproc: Option<&BTreeMap<&'static str, Latency>>) -> String {
    let mut out = String::new();
    let cols = "   p50    p90    p99  p99.9    max";
    write!(out, "{:<20} {:>7} {cols}", "hop (µs)", "count").unwrap();
    if inproc.is_some() {
        write!(out, "  | in-process{cols}").unwrap();
    }
    out.push('\n');
    let row = |l: &Latency| format!("{:>6.1} {:>6.1} {:>6.1} {:>6.1} {:>6.1}", l.p50, l.p90, l.p99, l.p999, l.max);
    for (name, _) in COSIM_HOPS {
        let Some(l) = cosim.get(name) else { continue };
        write!(out, "{name:<20} {:>7} {}", l.count, row(l)).unwrap();
        if let Some(i) = inproc.and_then(|m| m.get(name)) {
            write!(out, "  |           {}", row(i)).unwrap();
        }
        out.push('\n');
    }
    if let (Some(c), Some(i)) = (cosim.get("end_to_end"), inproc.and_then(|m| m.get("end_to_end"))) {
        writeln!(out, "end to end, co-simulation / in-process: p50 {:.1}x, p99 {:.1}x", c.p50 / i.p50.max(1e-3), c.p99 / i.p99.max(1e-3)).unwrap();
    }
    out
}

/// The run's summary on stdout.
pub fn print(s: &Summary) {
    let mode = s.realtime_ms.map_or("lockstep".to_string(), |p| format!("real time, {p} ms per step"));
    println!(
        "sa2co run {}: {} / {}, {} steps ({:.1} days), agent {}, guard {}, {mode}{}",
        s.run_id,
        s.scenario,
        s.period,
        s.steps,
        s.days,
        s.agent,
        s.guard.describe(),
        if s.spin { ", spinning" } else { "" }
    );
    println!("  cost {:.2} GBP/day; uncontrolled {:.2} GBP/day; improvement {:.2} %", s.cost_per_day, s.uncontrolled_cost_per_day, s.improvement_pct);
    let reasons: Vec<String> = s.fallback_reasons.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!(
        "  commands: agent {}, optimiser {}, least violation {}, hold {}{}",
        s.commands.agent,
        s.commands.optimiser,
        s.commands.least_violation,
        s.commands.hold,
        if reasons.is_empty() { String::new() } else { format!(" (fallback: {})", reasons.join(", ")) }
    );
    println!(
        "  unsafe executed {} ({} bus-hours, depth {:.4} p.u.·h; uncontrolled {}, {} bus-hours, {:.4} p.u.·h); |V| {:.4} .. {:.4} p.u.; refused commands {}",
        s.unsafe_executed,
        s.violations,
        s.below_vmin_puh + s.above_vmax_puh,
        s.uncontrolled_unsafe_hours,
        s.uncontrolled_violations,
        s.uncontrolled_depth_puh,
        s.min_vm_pu,
        s.max_vm_pu,
        s.refused_commands
    );
    println!(
        "  guard {}: {} exact power flows; the assessor's false negatives caught {}, false positives {}",
        s.guard_mode, s.assessor.exact_checks, s.assessor.false_negatives_caught, s.assessor.false_positives
    );
    for x in &s.agent_exits {
        println!("  agent generation {} (pid {}) ended by {} after {} steps", x.generation, x.pid, x.status, x.after_step);
    }
    // Under chaos, the faults are summed up by kind below.
    for f in s.restarts.iter().filter(|_| s.chaos.is_none()) {
        let ms = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1} ms"));
        println!("  {} (pid {}) {} at step {}: restarted, ready after {}, serving again after {}", f.role, f.pid, f.cause, f.at_step, ms(f.ready_ms), ms(f.recovery_ms));
    }
    for w in &s.swaps {
        println!("  swap to {} (generation {}) at step {}: fallback covered {} steps", w.agent, w.to_generation, w.requested_at_step, w.fallback_steps);
    }
    if let Some(r) = &s.soak {
        super::soak::print(r);
    }
    if let Some(r) = &s.chaos {
        super::chaos::print(r);
    }
    if let Some(l) = s.latency_us.get("end_to_end") {
        println!("  end to end: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs", l.p50, l.p99, l.max);
    }
    if let Some(t) = &s.tunnel {
        let remote: Vec<String> = s.placement.iter().filter(|(_, h)| h.starts_with("second")).map(|(r, _)| r.to_string()).collect();
        println!(
            "  tunnel ({}, {}): {} on {}; set up in {:.0} ms; to the second host {} messages / {} bytes, back {} / {}; refused peers {}; steps the link cost: agent late {}, solver late {}",
            t.carrier,
            t.authentication,
            remote.join(", "),
            t.listen.join(" "),
            t.setup_ms,
            t.to_remote.messages,
            t.to_remote.bytes,
            t.from_remote.messages,
            t.from_remote.bytes,
            t.refused_peers,
            t.link_cost.agent_late_steps.len(),
            t.link_cost.solver_late_steps.len()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::super::record::cosim_latency;
    use super::*;
    use sa2co_ipc::msg::TelemetryHeader;
    use sa2co_ipc::Trace;

    fn rec(step: u64, source: Source, generation: u32) -> StepRec {
        let mut h = TelemetryHeader { source: source as u8, generation, cost_gbp: 1.5, ..Default::default() };
        h.meta.step = step;
        h.trace = Trace { state_sent_ns: 1_000, agent_recv_ns: 3_000, sim_recv_ns: 21_000, ..Default::default() };
        StepRec { h, p_ess_mw: vec![0.1, -0.2], soe: vec![0.5, 0.25] }
    }

    #[test]
    fn swaps_count_the_fallback_until_the_new_agent_takes_over() {
        let steps: Vec<_> = [(Source::Agent, 0), (Source::Hold, u32::MAX), (Source::Optimiser, u32::MAX), (Source::Agent, 1), (Source::Hold, u32::MAX)]
            .into_iter()
            .enumerate()
            .map(|(i, (s, g))| rec(i as u64, s, g))
            .collect();
        let mut sw = SwapRecord { agent: "rule".into(), to_generation: 1, requested_at_step: 1, first_step_of_new_agent: None, fallback_steps: 0 };
        sw.settle(&steps);
        assert_eq!((sw.first_step_of_new_agent, sw.fallback_steps), (Some(3), 2));
        let (c, why, _) = count(&steps);
        assert_eq!((c.agent, c.optimiser, c.hold), (2, 1, 2));
        assert_eq!(why.values().sum::<usize>(), 3);
    }

    #[test]
    fn hops_come_from_the_trace_and_the_csv_round_trips() {
        let steps = vec![rec(0, Source::Agent, 0)];
        let l = cosim_latency(&steps);
        assert_eq!(l["end_to_end"].count, 1);
        assert!((l["end_to_end"].p50 - 20.0).abs() < 0.1);
        assert!((l["state_to_agent"].p50 - 2.0).abs() < 0.01);
        assert!(!l.contains_key("guard_to_sim"));
        let csv = trace_csv(&steps);
        let last: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(last[2], "agent");
        assert_eq!(last[last.len() - 1].parse::<f64>().unwrap(), 0.25);
    }
}
