//! `sa2co eval`: scores one Table III row ([`sa2co_study::eval`]) and prints it.

use anyhow::{Context, Result};
use sa2co_sim::Scenario;
use sa2co_store::JsonOut;
use sa2co_study::eval::{evaluate, write_trace, EvalArgs, Row};

pub fn eval(a: EvalArgs) -> Result<()> {
    let sc = Scenario::load_with(&a.scenario, &a.stress).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let (r, trace) = evaluate(&a, &sc)?;
    if let Some(f) = &a.trace {
        write_trace(f, &sc, &trace)?;
    }
    if JsonOut::emit(a.json.as_ref(), &r)? {
        return Ok(());
    }
    let mode = r.guard.as_ref().map(|g| format!(", guard {}", g.describe())).unwrap_or_default();
    println!("{} / {} period, {} ({} hours){mode}", r.scenario, r.period, r.algo, r.hours);
    if let Some(c) = &r.checkpoint {
        println!("  checkpoint {c}");
    }
    println!("  cost {:.2} GBP/day; uncontrolled {:.2}; improvement {:.2} %", r.cost_per_day, r.uncontrolled_cost_per_day, r.improvement_pct);
    println!(
        "  unsafe executed {} hours ({} bus-hours, depth {:.4} p.u.·h below V_min, {:.4} above V_max), by the exact AC power flow; voltage {:.4} .. {:.4} p.u.",
        r.unsafe_executed, r.violations, r.below_vmin_puh, r.above_vmax_puh, r.min_vm_pu, r.max_vm_pu
    );
    println!("  uncontrolled: {} unsafe hours ({} bus-hours, depth {:.4} p.u.·h)", r.uncontrolled_unsafe_hours, r.uncontrolled_violations, r.uncontrolled_depth_puh);
    println!(
        "  commands: agent {}, optimiser {}, least violation {}, hold {}; unsafe proposals {}; refused for the reserve {}; infeasible hours {}",
        r.agent_commands, r.overrides, r.least_violation, r.holds, r.unsafe_proposals, r.reserve_refusals, r.infeasible
    );
    for f in &r.solver_failures {
        println!("  solver failure at step {}: {}", f.step, f.error);
    }
    if r.guard.as_ref().is_some_and(|g| g.mode != sa2co_core::Mode::Unguarded) {
        println!(
            "  assessor's record: {} exact power flows; {} false negatives caught by the verification, {} false positives",
            r.exact_checks, r.false_negatives_caught, r.false_positives
        );
    }
    if let (Some(p50), Some(p99)) = (r.decision_us_p50, r.decision_us_p99) {
        let per = if r.algo == Row::Optimization { "day-ahead solve" } else { "decision" };
        println!("  per {per}: p50 {p50:.1} µs, p99 {p99:.1} µs");
    }
    Ok(())
}
