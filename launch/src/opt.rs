//! Optimisation subcommands: `opf` (one single-period OPF) and `opt` (the perfect-foresight
//! day-ahead baseline over a period, executed through the environment).

use crate::args::{apply_injections, EssAt, Inject};
use crate::grid::{print_header, report, ScenarioArgs};
use anyhow::{ensure, Result};
use sa2co_sim::env::RunSummary;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, Network};
use sa2co_solver::opf::{single_period_opf, OpfReport};
use sa2co_solver::period::{perfect_foresight, DayRecord, PeriodRun};
use sa2co_solver::Status;
use sa2co_store::JsonOut;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct OpfArgs {
    /// MATPOWER case file (.m) of a radial feeder.
    case: PathBuf,
    /// Multiplies every bus load.
    #[arg(long, default_value_t = 1.0)]
    load_scale: f64,
    /// Generation added at a bus: `BUS=P_MW[,Q_MVAR]` (repeatable).
    #[arg(long = "inject")]
    inject: Vec<Inject>,
    /// An ESS at a bus, free within ±PMAX: BUS=PMAX_MW (repeatable).
    #[arg(long = "ess")]
    ess: Vec<EssAt>,
    /// C_E, the price of ESS energy, £/MWh (may be negative; 35.65 is the scenarios' C_R).
    #[arg(long, default_value_t = 35.65, allow_negative_numbers = true)]
    price: f64,
    /// C_R, the price of substation energy, £/MWh.
    #[arg(long, default_value_t = 35.65, allow_negative_numbers = true)]
    grid_price: f64,
    /// Lower |V| limit, p.u.
    #[arg(long, default_value_t = 0.95)]
    vmin: f64,
    /// Upper |V| limit, p.u.
    #[arg(long, default_value_t = 1.05)]
    vmax: f64,
    /// Write the report as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    json: Option<JsonOut>,
}

/// `sa2co opf`: eq. 26 for one operating point, checked by the exact AC power flow.
pub fn opf(a: OpfArgs) -> Result<()> {
    let net = Network::from_file(&a.case)?;
    ensure!(a.load_scale.is_finite() && a.load_scale >= 0.0, "--load-scale must be a non-negative number, got {}", a.load_scale);
    ensure!(a.price.is_finite() && a.grid_price.is_finite(), "--price and --grid-price must be finite, got {} and {}", a.price, a.grid_price);
    ensure!(a.vmin > 0.0 && a.vmin < a.vmax && a.vmax.is_finite(), "--vmin and --vmax must satisfy 0 < vmin < vmax, got {} and {}", a.vmin, a.vmax);
    for e in &a.ess {
        ensure!(net.bus_index(e.bus).is_some(), "--ess {}={}: bus {} is not in {} (buses 1..{})", e.bus, e.p_max_mw, e.bus, net.file, net.n_bus());
    }
    let mut inj = Injections::from_loads(&net, a.load_scale);
    apply_injections(&net, &mut inj, &a.inject)?;
    let ess: Vec<(usize, f64)> = a.ess.iter().map(|e| (e.bus, e.p_max_mw)).collect();
    let r: OpfReport = single_period_opf(&net, &inj, &ess, a.price, a.grid_price, a.vmin, a.vmax)?;
    if JsonOut::emit(a.json.as_ref(), &r)? {
        return Ok(());
    }
    println!("{} ({} buses), single-period OPF, limits {:.3} .. {:.3} p.u., C_E {} / C_R {} GBP/MWh", net.name, net.n_bus(), a.vmin, a.vmax, a.price, a.grid_price);
    println!("status {}; objective {:.4} GBP/h; slack P {:.4} MW", r.status, r.objective, r.slack_p_mw);
    for e in &r.ess_mw {
        println!("  ESS at bus {:>3}: {:+.6} MW (charging positive)", e.bus, e.p_mw);
    }
    println!("{:>5} {:>10}", "bus", "|V| p.u.");
    for b in &r.buses {
        println!("{:>5} {:>10.5}", b.bus, b.vm_pu);
    }
    let (lo, hi) = r.buses.iter().fold((&r.buses[0], &r.buses[0]), |(lo, hi), b| (if b.vm_pu < lo.vm_pu { b } else { lo }, if b.vm_pu > hi.vm_pu { b } else { hi }));
    println!("min |V| {:.5} p.u. at bus {}, max {:.5} at bus {} (exact AC power flow)", lo.vm_pu, lo.bus, hi.vm_pu, hi.bus);
    println!("relaxation gap {:.1e} p.u.^2; solved in {:.2} ms", r.relaxation_gap, r.solve_ms);
    Ok(())
}

#[derive(clap::Args)]
pub struct OptArgs {
    #[command(flatten)]
    sc: ScenarioArgs,
}

/// What `sa2co opt` reports; the names match `sa2co run`'s summary where they mean the same.
#[derive(Serialize)]
struct OptReport {
    days: usize,
    /// £/day of the executed schedules, measured by the environment (eq. 1, exact power flow).
    cost_per_day: f64,
    uncontrolled_cost_per_day: f64,
    improvement_pct: f64,
    total_cost_gbp: f64,
    /// Hours with any bus outside the limits, by the exact AC power flow.
    unsafe_hours: usize,
    uncontrolled_unsafe_hours: usize,
    min_vm_pu: f64,
    max_vm_pu: f64,
    days_optimal: usize,
    days_infeasible: usize,
    days_unverified: usize,
    solve_ms_total: f64,
    solve_ms_median: f64,
    solve_ms_max: f64,
    max_relaxation_gap: f64,
    /// Largest correction (MW) made to put a model power exactly inside eq. 5–6.
    max_clamp_mw: f64,
    soe_carry_over: &'static str,
    per_day: Vec<DayRecord>,
}

fn opt_report(run: PeriodRun) -> OptReport {
    let (x, u): (&RunSummary, &RunSummary) = (&run.executed, &run.uncontrolled);
    let count = |s: fn(&Status) -> bool| run.days.iter().filter(|d| s(&d.status)).count();
    let max = |f: fn(&DayRecord) -> f64| run.days.iter().map(f).fold(0.0, f64::max);
    OptReport {
        days: run.days.len(),
        cost_per_day: x.cost_per_day_gbp,
        uncontrolled_cost_per_day: u.cost_per_day_gbp,
        improvement_pct: 100.0 * (u.cost_per_day_gbp - x.cost_per_day_gbp) / u.cost_per_day_gbp.abs(),
        total_cost_gbp: x.total_cost_gbp,
        unsafe_hours: x.hours_outside_limits,
        uncontrolled_unsafe_hours: u.hours_outside_limits,
        min_vm_pu: x.min_vm_pu,
        max_vm_pu: x.max_vm_pu,
        days_optimal: count(|s| matches!(s, Status::Optimal)),
        days_infeasible: count(|s| matches!(s, Status::Infeasible { .. })),
        days_unverified: count(|s| matches!(s, Status::Unverified { .. })),
        solve_ms_total: run.solve_time_total().as_secs_f64() * 1e3,
        solve_ms_median: run.solve_ms_median(),
        solve_ms_max: max(|d| d.solve_ms),
        max_relaxation_gap: max(|d| d.relaxation_gap),
        max_clamp_mw: max(|d| d.clamped_mw),
        soe_carry_over: "each day starts from the SoE the previous day ended with; day 1 from the scenario's soe_init",
        per_day: run.days,
    }
}

/// `sa2co opt`: the paper's "Optimization" row, one perfect-foresight day at a time.
pub fn opt(a: OptArgs) -> Result<()> {
    let sc = a.sc.load()?;
    let mut env = Env::new(&sc, a.sc.period)?;
    let n_days = env.hours() / 24;
    let quiet = a.sc.json == Some(JsonOut::Stdout);
    let run = perfect_foresight(&mut env, |d, r| {
        if !quiet && ((d + 1) % 20 == 0 || d + 1 == n_days) {
            eprintln!("  day {}/{n_days}: {} {:.2} GBP (idle {:.2}), solved in {:.0} ms", d + 1, r.status, r.cost_gbp, r.uncontrolled_cost_gbp, r.solve_ms);
        }
    })?;
    let r = report(&sc, &env, a.sc.period, opt_report(run));
    if JsonOut::emit(a.sc.json.as_ref(), &r)? {
        return Ok(());
    }
    print_header(&r);
    let s = &r.result;
    println!("  perfect-foresight day-ahead, {} days, SoE carried over from day to day; executed through the environment (exact AC power flow)", s.days);
    println!("  cost {:.2} GBP/day; uncontrolled {:.2} GBP/day; improvement {:.2} %", s.cost_per_day, s.uncontrolled_cost_per_day, s.improvement_pct);
    println!(
        "  days optimal {}, infeasible {}, unverified {}; {} hours with a bus outside limits (uncontrolled: {})",
        s.days_optimal, s.days_infeasible, s.days_unverified, s.unsafe_hours, s.uncontrolled_unsafe_hours
    );
    println!("  voltage range {:.4} .. {:.4} p.u.", s.min_vm_pu, s.max_vm_pu);
    println!("  solve time {:.2} s in all; per day median {:.1} ms, max {:.1} ms", s.solve_ms_total / 1e3, s.solve_ms_median, s.solve_ms_max);
    println!("  largest relaxation gap {:.1e} p.u.^2; largest clamp into eq. 5-6 {:.1e} MW", s.max_relaxation_gap, s.max_clamp_mw);
    Ok(())
}
