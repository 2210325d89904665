//! `sa2co eval`: one row of Table III over a period, in one process.
//!
//! Every row decides its commands its own way (the idle feeder; the perfect-foresight day-ahead
//! optimisation; a trained actor executed as it is, SAC and CSAC; a trained actor behind the
//! guard, ACPF-SAC and SA2CO), and then every row's executed commands are replayed through a
//! fresh environment: cost, voltages and unsafe hours come from that replay's exact AC power flow
//! alone, the same ground truth for all six.

use anyhow::{bail, ensure, Context, Result};
use sa2co_agent::policy::{MpcPolicy, Observation, Policy, Precision, Trained};
use sa2co_agent::train::Algo;
use sa2co_core::guard::GuardFlags;
use sa2co_core::{Reason, Source};
use sa2co_guard::{Guard, GuardConfig, LocalSolver, Optimiser, Transition};
use sa2co_sim::env::{rollout, RunSummary};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_solver::mpc::Mpc;
use sa2co_solver::period::perfect_foresight;
use sa2co_store::{atomic, shipped_model, RunFolder};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

/// A row of Table III.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Row {
    Uncontrolled,
    Optimization,
    /// Model-predictive control on persistence forecasts (`sa2co_solver::mpc`).
    Mpc,
    Rl(Algo),
    /// The actor taught by the MPC (`sa2co teach`, DAgger on the training days).
    Taught,
}

impl Row {
    pub const ALL: &'static [Row] =
        &[Row::Uncontrolled, Row::Optimization, Row::Mpc, Row::Rl(Algo::Sac), Row::Rl(Algo::AcpfSac), Row::Rl(Algo::Csac), Row::Rl(Algo::Sa2co), Row::Taught];

    pub fn name(self) -> &'static str {
        match self {
            Row::Uncontrolled => "uncontrolled",
            Row::Optimization => "optimization",
            Row::Mpc => "mpc",
            Row::Rl(a) => a.name(),
            Row::Taught => "taught",
        }
    }
}

impl FromStr for Row {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Row::ALL.iter().copied().find(|r| r.name() == s).ok_or_else(|| format!("unknown algorithm '{s}' ({})", Row::ALL.iter().map(|r| r.name()).collect::<Vec<_>>().join(", ")))
    }
}

impl std::fmt::Display for Row {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// So that `--algo` lists and checks the rows.
impl clap::ValueEnum for Row {
    fn value_variants<'a>() -> &'a [Self] {
        Row::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// Hybrid guard: the exact power flow judges proposals whose predicted voltages come within this
/// much of a limit: a fifth of the ±0.05 p.u. band, about 2.5 times the network's test-period RMSE.
pub const DEFAULT_EXACT_BAND_PU: f64 = 0.01;

#[derive(clap::Args, Clone)]
pub struct EvalArgs {
    /// Scenario file (TOML), e.g. scenarios/ieee33.toml.
    #[arg(long)]
    pub scenario: PathBuf,
    #[command(flatten)]
    pub stress: sa2co_core::StressArgs,
    #[arg(long)]
    pub algo: Row,
    /// A run folder of `sa2co train` (its policy/ and, for SA2CO, security/), or of `sa2co teach`
    /// for taught. Default for sa2co: the model shipped for the scenario,
    /// `models/<scenario file stem>-sa2co`. (`--checkpoint`, its former name, still works.)
    #[arg(long, alias = "checkpoint", value_name = "DIR")]
    pub run_folder: Option<PathBuf>,
    /// train, validation or test.
    #[arg(long, default_value = "test")]
    pub period: PeriodName,
    /// The guard of a policy row (a learner or mpc): `--guard exact|network|DIR` (`network`: the
    /// security network of the run folder), `--exact-band`, `--guard-mode`, `--fallback`.
    /// Table III's rows name theirs (`sa2co reproduce`).
    #[command(flatten)]
    pub guard: GuardFlags,
    /// The trained actor's weights: f32, or int8 (as `--agent int8:FOLDER` runs it).
    #[arg(long, default_value = "f32")]
    pub actor: Precision,
    /// Write the report as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    pub json: Option<sa2co_store::JsonOut>,
    /// Write every hour (price, load, renewables, powers, SoE, high-risk voltages) as CSV to FILE.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
}

/// One row's result over the period; names as in `sa2co run`'s summary where they mean the same.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    pub scenario: String,
    pub algo: Row,
    pub period: String,
    /// The stress on the period's series (`--load-scale`, `--renewable-scale`).
    #[serde(default)]
    pub stress: sa2co_sim::scenario::Stress,
    pub checkpoint: Option<String>,
    /// The actor's weights (RL rows): f32 or int8.
    #[serde(default)]
    pub actor: Option<String>,
    /// What the guard ran (none for uncontrolled and optimization, which no guard stands behind).
    pub guard: Option<GuardConfig>,
    pub hours: usize,
    /// By the replay's exact AC power flow and eq. 1.
    pub cost_per_day: f64,
    pub uncontrolled_cost_per_day: f64,
    pub improvement_pct: f64,
    /// Executed hours with a bus outside the limits, and bus-hours outside.
    pub unsafe_executed: usize,
    pub violations: usize,
    /// Depth of those violations: Σ over hours and buses of (V_min − |V|)⁺ and (|V| − V_max)⁺, p.u.·h.
    #[serde(default)]
    pub below_vmin_puh: f64,
    #[serde(default)]
    pub above_vmax_puh: f64,
    /// The same three for the uncontrolled feeder over the period.
    #[serde(default)]
    pub uncontrolled_unsafe_hours: usize,
    #[serde(default)]
    pub uncontrolled_violations: usize,
    #[serde(default)]
    pub uncontrolled_depth_puh: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    /// Proposals the guard did not pass (any reason but the reserve), and where the executed commands came from.
    pub unsafe_proposals: usize,
    /// Proposals refused because they would discharge into the reserve for the hours ahead.
    #[serde(default)]
    pub reserve_refusals: usize,
    pub agent_commands: usize,
    pub overrides: usize,
    pub holds: usize,
    /// Hours with no safe command in which the optimiser's least-violation command did less harm than the hold.
    #[serde(default)]
    pub least_violation: usize,
    /// Hours in which the optimiser found no command inside the limits (for mpc: hours whose
    /// 24-hour problem, forecast hours included, had no AC-verified schedule, or which the
    /// solver could not solve: those hours the ESS idle).
    pub infeasible: usize,
    /// mpc: the hours whose 24-hour problem the solver could not solve, by step, with its error
    /// (counted in `infeasible` too).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub solver_failures: Vec<SolverFailure>,
    /// Exact AC power flows the guard ran (assessment, verification, the fallback's checks).
    pub exact_checks: usize,
    /// Proposals the network passed and the verification replaced, and proposals it flagged that
    /// the exact power flow finds safe (verified and hybrid modes).
    #[serde(default)]
    pub false_negatives_caught: usize,
    #[serde(default)]
    pub false_positives: usize,
    /// Per decision (observation to command: actor, assessment, optimiser when it runs), µs;
    /// for optimization, per day-ahead solve (24 hours at once).
    pub decision_us_p50: Option<f64>,
    pub decision_us_p99: Option<f64>,
    pub decision_us_max: Option<f64>,
    pub wall_s: f64,
}

/// One executed hour, from the replay.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TraceRow {
    pub hour: usize,
    pub time: String,
    pub price: f64,
    pub load_mw: f64,
    pub wt_mw: f64,
    pub pv_mw: f64,
    pub source: String,
    pub cost_gbp: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    pub violations: usize,
    pub p_ess_mw: Vec<f64>,
    /// After the hour.
    pub soe: Vec<f64>,
    /// |V| of the high-risk buses ([`sa2co_guard::risk::high_risk_buses`] order).
    pub vm_risk: Vec<f64>,
}

/// One hour a solve failed in.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolverFailure {
    pub step: u64,
    pub error: String,
}

/// How a row decided: its commands, their sources, and its decision times.
#[derive(Default)]
struct Decided {
    commands: Vec<Vec<f64>>,
    sources: Vec<Option<Source>>,
    unsafe_proposals: usize,
    reserve_refusals: usize,
    infeasible: usize,
    solver_failures: Vec<SolverFailure>,
    record: sa2co_guard::Record,
    decision_ns: Vec<f64>,
}

/// The run folder's policy, or the shipped model for SA2CO.
pub fn checkpoint_dir(a: &EvalArgs) -> Result<Option<PathBuf>> {
    let dir = match (&a.run_folder, a.algo) {
        (c, Row::Uncontrolled | Row::Optimization | Row::Mpc) => {
            ensure!(c.is_none(), "--run-folder: {} has nothing trained to load", a.algo);
            return Ok(None);
        }
        (Some(d), _) => d.clone(),
        (None, Row::Rl(Algo::Sa2co)) => shipped_model(&a.scenario).root().to_owned(),
        (None, Row::Taught) => bail!("--algo taught: give the run folder of `sa2co teach` with --run-folder DIR"),
        (None, _) => bail!("--algo {}: give the run folder of `sa2co train --algo {}` with --run-folder DIR", a.algo, a.algo),
    };
    let policy = RunFolder::new(&dir).policy();
    ensure!(policy.exists(), "{}: no trained policy in it ({})", dir.display(), policy.meta().display());
    Ok(Some(dir))
}

pub fn evaluate(a: &EvalArgs, sc: &Scenario) -> Result<(EvalReport, Vec<TraceRow>)> {
    let ck = checkpoint_dir(a)?;
    let t0 = Instant::now();
    let guard = match a.algo {
        Row::Uncontrolled | Row::Optimization => {
            ensure!(a.guard == GuardFlags::default(), "--algo {}: no guard stands behind it; --guard, --exact-band, --guard-mode and --fallback go with a policy", a.algo);
            None
        }
        _ => Some(a.guard.config(ck.as_ref().map(|d| RunFolder::new(d).security().dir().to_owned()).as_deref()).map_err(anyhow::Error::msg)?),
    };
    let d = match (a.algo, &ck) {
        (Row::Uncontrolled, _) => idle(sc, a.period)?,
        (Row::Optimization, _) => optimization(sc, a.period)?,
        (Row::Mpc, _) => {
            let g = guard.as_ref().expect("a policy row has a guard");
            let mut mpc = MpcPolicy::new(Mpc::for_scenario(sc)?);
            let mut opt = LocalSolver::with_fallback(sc, g.fallback).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
            let d = decide_all(Guard::configured(sc, a.period, g)?, &mut mpc, &mut opt)?;
            let solver_failures: Vec<SolverFailure> = mpc.failures.into_iter().map(|(step, error)| SolverFailure { step, error }).collect();
            Decided { infeasible: mpc.not_optimal + solver_failures.len(), solver_failures, ..d }
        }
        (Row::Rl(_) | Row::Taught, Some(dir)) => {
            let g = guard.as_ref().expect("a policy row has a guard");
            let policy = Trained::load(RunFolder::new(dir).policy().dir(), a.actor)?;
            let mut opt = LocalSolver::with_fallback(sc, g.fallback).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
            decide_all(Guard::configured(sc, a.period, g)?, &mut { policy }, &mut opt)?
        }
        (Row::Rl(_) | Row::Taught, None) => unreachable!("checkpoint_dir gives every policy row a folder"),
    };
    let (sum, trace) = replay(sc, a.period, &d)?;
    let mut idle_env = Env::new(sc, a.period)?;
    let zero = vec![0.0; sc.ess.len()];
    let unc = rollout(&mut idle_env, |_| zero.clone())?;
    let count = |s: Source| d.sources.iter().filter(|x| **x == Some(s)).count();
    let mut ns = d.decision_ns.clone();
    ns.sort_by(f64::total_cmp);
    let pct = |q: f64| (!ns.is_empty()).then(|| ns[((q * (ns.len() - 1) as f64).round() as usize).min(ns.len() - 1)] / 1e3);
    let report = EvalReport {
        scenario: sc.name.clone(),
        algo: a.algo,
        period: a.period.to_string(),
        stress: sc.stress,
        actor: ck.as_ref().map(|_| a.actor.to_string()),
        checkpoint: ck.as_deref().map(sa2co_store::shown),
        guard,
        hours: sum.steps,
        cost_per_day: sum.cost_per_day_gbp,
        uncontrolled_cost_per_day: unc.cost_per_day_gbp,
        improvement_pct: 100.0 * (unc.cost_per_day_gbp - sum.cost_per_day_gbp) / unc.cost_per_day_gbp.abs(),
        unsafe_executed: sum.hours_outside_limits,
        violations: sum.violations,
        below_vmin_puh: sum.below_puh,
        above_vmax_puh: sum.above_puh,
        uncontrolled_unsafe_hours: unc.hours_outside_limits,
        uncontrolled_violations: unc.violations,
        uncontrolled_depth_puh: unc.below_puh + unc.above_puh,
        min_vm_pu: sum.min_vm_pu,
        max_vm_pu: sum.max_vm_pu,
        unsafe_proposals: d.unsafe_proposals,
        reserve_refusals: d.reserve_refusals,
        agent_commands: count(Source::Agent),
        overrides: count(Source::Optimiser),
        holds: count(Source::Hold),
        least_violation: count(Source::LeastViolation),
        infeasible: d.infeasible,
        solver_failures: d.solver_failures.clone(),
        exact_checks: d.record.exact_checks as usize,
        false_negatives_caught: d.record.false_negatives_caught as usize,
        false_positives: d.record.false_positives as usize,
        decision_us_p50: pct(0.5),
        decision_us_p99: pct(0.99),
        decision_us_max: pct(1.0),
        wall_s: t0.elapsed().as_secs_f64(),
    };
    Ok((report, trace))
}

fn idle(sc: &Scenario, period: PeriodName) -> Result<Decided> {
    let hours = Env::new(sc, period)?.hours();
    Ok(Decided { commands: vec![vec![0.0; sc.ess.len()]; hours], sources: vec![None; hours], ..Decided::default() })
}

fn optimization(sc: &Scenario, period: PeriodName) -> Result<Decided> {
    let mut env = Env::new(sc, period)?;
    let run = perfect_foresight(&mut env, |_, _| {})?;
    let commands: Vec<Vec<f64>> = run.days.iter().flat_map(|d| d.p_ess_mw.iter().cloned()).collect();
    let infeasible = run.days.iter().filter(|d| !d.status.is_safe()).map(|d| d.p_ess_mw.len()).sum();
    let decision_ns = run.days.iter().map(|d| d.solve_ms * 1e6).collect();
    Ok(Decided { sources: vec![None; commands.len()], commands, infeasible, decision_ns, ..Decided::default() })
}

/// A policy behind the guard: SAC, CSAC and MPC unguarded (the replay counts what they break),
/// ACPF-SAC and SA2CO assessed, verified and replaced by the switching rule.
fn decide_all(mut guard: Guard, policy: &mut dyn Policy, opt: &mut dyn Optimiser) -> Result<Decided> {
    let layout = guard.replica().env().layout();
    let (mut obs, mut p) = (Vec::new(), vec![0.0; guard.replica().scenario().ess.len()]);
    let mut d = Decided::default();
    while !guard.replica().env().done() {
        guard.replica().env().observe(&mut obs);
        let t = Instant::now();
        policy.act(&Observation { step: guard.replica().env().hour() as u64, obs: &obs, layout }, &mut p);
        let proposed_ns = t.elapsed().as_nanos() as u64;
        let Transition { decision, outcome: r, decide_ns, .. } = guard.step(Some(&p), opt)?;
        d.decision_ns.push((proposed_ns + decide_ns) as f64);
        d.unsafe_proposals += usize::from(match decision.reason {
            Reason::None => r.violations > 0,
            reason => !matches!(reason, Reason::Safe | Reason::Reserve),
        });
        d.reserve_refusals += usize::from(decision.reason == Reason::Reserve);
        d.infeasible += usize::from(matches!(decision.source, Source::Hold | Source::LeastViolation) && decision.hold_reason == Reason::SolverInfeasible);
        d.commands.push(decision.p_ess_mw);
        d.sources.push(Some(decision.source));
    }
    d.record = *guard.record();
    Ok(d)
}

/// Executes the commands through a fresh environment: the ground truth of every row.
fn replay(sc: &Scenario, period: PeriodName, d: &Decided) -> Result<(RunSummary, Vec<TraceRow>)> {
    let mut env = Env::new(sc, period)?;
    let layout = env.layout();
    let risk = sa2co_guard::risk::high_risk_buses(sc)?;
    let start = sc.period(period)?.start();
    let mut sum = RunSummary::new();
    let mut trace = Vec::with_capacity(d.commands.len());
    let mut obs = Vec::new();
    ensure!(d.commands.len() == env.hours(), "{} commands for a {}-hour period", d.commands.len(), env.hours());
    for (p, src) in d.commands.iter().zip(&d.sources) {
        env.observe(&mut obs);
        let price = env.price();
        let r = env.step(p).with_context(|| format!("replaying hour {}", env.hour()))?;
        sum.record(&r);
        trace.push(TraceRow {
            hour: r.hour,
            time: (start + chrono::Duration::hours(r.hour as i64)).format("%Y-%m-%dT%H:%MZ").to_string(),
            price,
            load_mw: obs[layout.load()].iter().sum(),
            wt_mw: obs[layout.wt()].iter().sum(),
            pv_mw: obs[layout.pv()].iter().sum(),
            source: src.map_or("-", |s| s.name()).to_string(),
            cost_gbp: r.cost_gbp,
            min_vm_pu: r.min_vm_pu,
            max_vm_pu: r.max_vm_pu,
            violations: r.violations,
            p_ess_mw: p.clone(),
            soe: env.soe().to_vec(),
            vm_risk: risk.iter().map(|&i| env.voltages()[i]).collect(),
        });
    }
    Ok((sum, trace))
}

/// The trace as CSV, one column per ESS power, SoE and high-risk bus.
pub fn write_trace(path: &Path, sc: &Scenario, trace: &[TraceRow]) -> Result<()> {
    let risk = sa2co_guard::risk::high_risk_buses(sc)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> =
        ["hour", "time", "price_gbp_per_mwh", "load_mw", "wt_mw", "pv_mw", "source", "cost_gbp", "min_vm_pu", "max_vm_pu", "violations"].map(String::from).to_vec();
    head.extend(sc.ess.iter().map(|e| format!("p_mw_{}", e.name)));
    head.extend(sc.ess.iter().map(|e| format!("soe_{}", e.name)));
    head.extend(risk.iter().map(|&i| format!("vm_bus{}", sc.network.buses[i].id)));
    w.write_record(&head)?;
    for r in trace {
        let mut rec = vec![r.hour.to_string(), r.time.clone()];
        rec.extend([r.price, r.load_mw, r.wt_mw, r.pv_mw].map(|x| x.to_string()));
        rec.push(r.source.clone());
        rec.extend([r.cost_gbp, r.min_vm_pu, r.max_vm_pu].map(|x| x.to_string()));
        rec.push(r.violations.to_string());
        rec.extend(r.p_ess_mw.iter().chain(&r.soe).chain(&r.vm_risk).map(|x| x.to_string()));
        w.write_record(&rec)?;
    }
    atomic::write_bytes(path, &w.into_inner()?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every learner is a row, every row's name parses back to it, and clap offers exactly these.
    #[test]
    fn every_algorithm_is_a_row_by_its_name() {
        use clap::ValueEnum;
        for &a in Algo::ALL {
            assert!(Row::ALL.contains(&Row::Rl(a)), "{a} is not a row");
        }
        assert_eq!(Row::ALL.len(), 4 + Algo::ALL.len());
        for &r in Row::ALL {
            assert_eq!(r.name().parse::<Row>(), Ok(r));
            assert_eq!(<Row as ValueEnum>::from_str(r.name(), false), Ok(r));
        }
        assert!("sarsa".parse::<Row>().unwrap_err().contains("uncontrolled, optimization, mpc"));
    }
}
