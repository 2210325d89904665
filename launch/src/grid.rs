//! Grid-only subcommands: `pf`, `uncontrolled`, `stress`.

use crate::args::{apply_injections, Inject};
use anyhow::{Context, Result};
use sa2co_sim::env::{full_charge_stress, rollout, RunSummary, StressTest};
use sa2co_sim::powerflow::{self, Injections, Method, NewtonOptions, Start};
use sa2co_sim::{Env, Network, PeriodName, Scenario};
use sa2co_store::JsonOut;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct PfArgs {
    /// MATPOWER case file (.m).
    case: PathBuf,
    /// Multiplies every bus load.
    #[arg(long, default_value_t = 1.0)]
    load_scale: f64,
    /// Generation added at a bus: `BUS=P_MW[,Q_MVAR]` (repeatable).
    #[arg(long = "inject")]
    inject: Vec<Inject>,
    /// newton (any network), sweep (single-source radial feeders) or auto (sweep where it applies).
    #[arg(long, default_value = "newton")]
    method: Method,
    /// Newton's iteration limit (per start).
    #[arg(long, default_value_t = powerflow::NEWTON_MAX_IT)]
    max_iter: usize,
    /// Newton's start: case (the file's Vm/Va, as MATPOWER), dc, or auto (case, then dc if it fails).
    #[arg(long, default_value = "auto")]
    start: Start,
    /// Solve this many hours, the loads scaled by each value in turn (comma-separated), each hour
    /// warm-started from the previous one; prints one line per hour.
    #[arg(long, value_delimiter = ',')]
    series: Vec<f64>,
    /// Write the report as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    json: Option<JsonOut>,
}

#[derive(Serialize)]
struct BusRow {
    bus: usize,
    vm_pu: f64,
    va_deg: f64,
}

#[derive(Serialize)]
struct PfReport {
    case: String,
    method: &'static str,
    buses: Vec<BusRow>,
    slack_p_mw: f64,
    slack_q_mvar: f64,
    loss_kw: f64,
    iterations: usize,
    mismatch_pu: f64,
    start: &'static str,
    start_note: Option<String>,
    conversions: Vec<String>,
    q_limit_violations: Vec<sa2co_sim::network::QLimitViolation>,
    solve_us: f64,
}

pub fn pf(a: PfArgs) -> Result<()> {
    let net = Network::from_file(&a.case)?;
    anyhow::ensure!(a.load_scale.is_finite() && a.load_scale >= 0.0, "--load-scale must be a non-negative number, got {}", a.load_scale);
    let mut inj = Injections::from_loads(&net, a.load_scale);
    apply_injections(&net, &mut inj, &a.inject)?;
    anyhow::ensure!(a.max_iter >= 1, "--max-iter must be at least 1");
    let opts = NewtonOptions { max_iter: a.max_iter, start: a.start };
    if !a.series.is_empty() {
        anyhow::ensure!(a.series.iter().all(|x| x.is_finite() && *x >= 0.0), "--series values must be non-negative numbers");
        let injs: Vec<Injections> = a
            .series
            .iter()
            .map(|&k| {
                let mut inj = Injections::from_loads(&net, a.load_scale * k);
                apply_injections(&net, &mut inj, &a.inject).map(|_| inj)
            })
            .collect::<Result<_>>()?;
        let t0 = Instant::now();
        let (sols, used) = powerflow::run_series(&net, &injs, a.method, opts)?;
        let solve_us = t0.elapsed().as_secs_f64() * 1e6;
        println!("{} ({} buses), {} power flow, {} hours in {:.1} us", net.name, net.n_bus(), used.name(), sols.len(), solve_us);
        println!("{:>5} {:>7} {:>10} {:>6} {:>12} {:>12}", "hour", "scale", "min |V|", "iter", "slack P MW", "losses kW");
        for (h, (s, k)) in sols.iter().zip(&a.series).enumerate() {
            println!("{:>5} {:>7.3} {:>10.5} {:>6} {:>12.4} {:>12.2}", h, k, s.min_vm().1, s.iterations, s.slack_p_mw, s.loss_mw * 1e3);
        }
        return Ok(());
    }
    let t0 = Instant::now();
    let (s, used) = powerflow::run_with_options(&net, &inj, a.method, opts)?;
    let solve_us = t0.elapsed().as_secs_f64() * 1e6;
    let rep = PfReport {
        case: net.name.clone(),
        method: used.name(),
        buses: net.buses.iter().enumerate().map(|(i, b)| BusRow { bus: b.id, vm_pu: s.vm_pu[i], va_deg: s.va_rad[i].to_degrees() }).collect(),
        slack_p_mw: s.slack_p_mw,
        slack_q_mvar: s.slack_q_mvar,
        loss_kw: s.loss_mw * 1e3,
        iterations: s.iterations,
        mismatch_pu: s.mismatch_pu,
        start: s.start,
        start_note: s.start_note.clone(),
        conversions: net.conversions.clone(),
        q_limit_violations: net.q_limit_violations(&s.source_q_mvar),
        solve_us,
    };
    if JsonOut::emit(a.json.as_ref(), &rep)? {
        return Ok(());
    }
    println!("{} ({} buses), {} power flow", rep.case, net.n_bus(), rep.method);
    for c in &rep.conversions {
        println!("  units: {c}");
    }
    println!("{:>5} {:>10} {:>10}", "bus", "|V| p.u.", "angle deg");
    for b in &rep.buses {
        println!("{:>5} {:>10.5} {:>10.4}", b.bus, b.vm_pu, b.va_deg);
    }
    let (imin, vmin) = s.min_vm();
    println!("slack P {:.4} MW, Q {:.4} MVAr; losses {:.2} kW", rep.slack_p_mw, rep.slack_q_mvar, rep.loss_kw);
    println!(
        "min |V| {:.5} p.u. at bus {}; converged in {} iterations from the {} start (mismatch {:.1e} p.u.)",
        vmin, net.buses[imin].id, rep.iterations, rep.start, rep.mismatch_pu
    );
    if let Some(n) = &rep.start_note {
        println!("note: {n}");
    }
    for v in &rep.q_limit_violations {
        println!("warning: bus {} reactive output {:.4} MVAr is outside its limits [{:.4}, {:.4}]", v.bus, v.q_mvar, v.qmin_mvar, v.qmax_mvar);
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct ScenarioArgs {
    /// Scenario file (TOML), e.g. scenarios/ieee33.toml.
    #[arg(long)]
    pub scenario: PathBuf,
    #[command(flatten)]
    pub stress: sa2co_core::StressArgs,
    /// train, validation or test.
    #[arg(long, default_value = "test")]
    pub period: PeriodName,
    /// Write the report as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    pub json: Option<JsonOut>,
}

impl ScenarioArgs {
    pub fn load(&self) -> Result<Scenario> {
        Scenario::load_with(&self.scenario, &self.stress).with_context(|| format!("loading scenario {}", self.scenario.display()))
    }
}

#[derive(clap::Args)]
pub struct UncontrolledArgs {
    #[command(flatten)]
    sc: ScenarioArgs,
}

/// A period's header (scenario, dates, limits, filled cells) around a command's result; `opt`
/// uses it too.
#[derive(Serialize)]
pub(crate) struct PeriodReport<T: Serialize> {
    scenario: String,
    period: String,
    first_day: String,
    last_day: String,
    vmin_pu: f64,
    vmax_pu: f64,
    /// Empty cells filled by interpolation in this period's data window.
    filled: Vec<String>,
    #[serde(flatten)]
    pub(crate) result: T,
}

pub(crate) fn report<T: Serialize>(sc: &Scenario, env: &Env, which: PeriodName, result: T) -> PeriodReport<T> {
    let p = env.profile().period;
    PeriodReport {
        scenario: sc.name.clone(),
        period: which.to_string(),
        first_day: p.first.to_string(),
        last_day: p.last.to_string(),
        vmin_pu: sc.limits.vmin_pu,
        vmax_pu: sc.limits.vmax_pu,
        filled: env.profile().window.filled.iter().map(|f| format!("{} {} (line {}) = {:.2}", f.column, f.time.format("%Y-%m-%dT%H:%MZ"), f.line, f.value)).collect(),
        result,
    }
}

pub(crate) fn print_header<T: Serialize>(r: &PeriodReport<T>) {
    println!("{} / {} period {} .. {} (limits {:.3} .. {:.3} p.u.)", r.scenario, r.period, r.first_day, r.last_day, r.vmin_pu, r.vmax_pu);
    for f in &r.filled {
        println!("  filled by linear interpolation: {f}");
    }
}

pub fn uncontrolled(a: UncontrolledArgs) -> Result<()> {
    let sc = a.sc.load()?;
    let mut env = Env::new(&sc, a.sc.period)?;
    let idle = vec![0.0; sc.ess.len()];
    let sum: RunSummary = rollout(&mut env, |_| idle.clone())?;
    let r = report(&sc, &env, a.sc.period, sum);
    if JsonOut::emit(a.sc.json.as_ref(), &r)? {
        return Ok(());
    }
    print_header(&r);
    let s = &r.result;
    println!("  ESS idle for {} hours ({} days)", s.steps, s.days);
    println!("  cost {:.2} GBP/day (total {:.2} GBP)", s.cost_per_day_gbp, s.total_cost_gbp);
    println!("  voltage range {:.4} .. {:.4} p.u.; {} hours with a bus outside limits ({} bus-hours)", s.min_vm_pu, s.max_vm_pu, s.hours_outside_limits, s.violations);
    Ok(())
}

#[derive(clap::Args)]
pub struct StressArgs {
    #[command(flatten)]
    sc: ScenarioArgs,
    /// Hour of the day (UTC, 0-23) at which every ESS charges at full power.
    #[arg(long, default_value_t = 18)]
    hour: usize,
}

pub fn stress(a: StressArgs) -> Result<()> {
    anyhow::ensure!(a.hour < 24, "--hour must be 0..23, got {}", a.hour);
    let sc = a.sc.load()?;
    let mut env = Env::new(&sc, a.sc.period)?;
    let st: StressTest = full_charge_stress(&mut env, a.hour)?;
    let r = report(&sc, &env, a.sc.period, st);
    if JsonOut::emit(a.sc.json.as_ref(), &r)? {
        return Ok(());
    }
    print_header(&r);
    let s = &r.result;
    println!("  every ESS charging at full power at {:02}:00 UTC, feeder otherwise idle:", s.hour_utc);
    println!("  {} of {} days put a bus outside the limits; lowest |V| {:.4} p.u.", s.days_outside_limits, s.days, s.min_vm_pu);
    Ok(())
}
