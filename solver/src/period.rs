//! The perfect-foresight baseline over a whole period (`sa2co opt`): one [`DayAhead`] solve per
//! day, each day's schedule then executed hour by hour through the environment, so its cost and
//! its voltages are measured by the same exact AC power flow and eq. 1 as every other policy's.
//!
//! SoE carries over from day to day: each day starts from the environment's SoE after the
//! previous day (the scenario's initial SoE on day 1). The schedule's own SoE (eq. 2 on its net
//! powers) is the same arithmetic, and its powers lie inside eq. 5–6 at that SoE exactly (see
//! [`DaySchedule::clamped_mw`]), so the environment executes them without clipping or refusal.

use crate::dayahead::{DayAhead, DayInput, DaySchedule};
use crate::driver::Status;
use crate::error::{Result, SolverError};
use sa2co_sim::env::RunSummary;
use sa2co_sim::Env;
use serde::Serialize;
use std::time::Duration;

const HOURS_PER_DAY: usize = 24;

/// One day of the period.
#[derive(Debug, Clone, Serialize)]
pub struct DayRecord {
    /// Infeasible: the least-violation schedule was executed.
    pub status: Status,
    /// Eq. 1 over the day as the environment measured it, £.
    pub cost_gbp: f64,
    /// The same day with every ESS idle, £.
    pub uncontrolled_cost_gbp: f64,
    /// Hours of the day with a bus outside the limits, by the environment's power flow.
    pub unsafe_hours: usize,
    pub solve_ms: f64,
    /// Model solves (AC tightening, mode fixing) and interior-point iterations over them.
    pub rounds: usize,
    pub iterations: u32,
    pub relaxation_gap: f64,
    pub clamped_mw: f64,
    pub soe_end: Vec<f64>,
    /// The executed ESS powers, `p_ess_mw[hour][k]`, MW, charging positive.
    #[serde(skip)]
    pub p_ess_mw: Vec<Vec<f64>>,
}

/// A whole period: the executed schedules and, on the same environment, the idle feeder.
#[derive(Debug, Clone)]
pub struct PeriodRun {
    pub executed: RunSummary,
    pub uncontrolled: RunSummary,
    pub days: Vec<DayRecord>,
}

impl PeriodRun {
    pub fn solve_time_total(&self) -> Duration {
        Duration::from_secs_f64(self.days.iter().map(|d| d.solve_ms).sum::<f64>() / 1e3)
    }

    /// Median of the per-day solve times, ms.
    pub fn solve_ms_median(&self) -> f64 {
        let mut t: Vec<f64> = self.days.iter().map(|d| d.solve_ms).collect();
        t.sort_by(f64::total_cmp);
        match t.len() {
            0 => 0.0,
            n if n % 2 == 1 => t[n / 2],
            n => 0.5 * (t[n / 2 - 1] + t[n / 2]),
        }
    }
}

/// Runs the baseline over the environment's whole period, from reset. `on_day` sees each day's
/// index and record as it completes (progress reporting).
pub fn perfect_foresight(env: &mut Env, mut on_day: impl FnMut(usize, &DayRecord)) -> Result<PeriodRun> {
    let env_err = SolverError::Environment;
    let hours = env.hours();
    if !hours.is_multiple_of(HOURS_PER_DAY) {
        return Err(SolverError::Input(format!("the period has {hours} hours, not a whole number of days")));
    }
    // The idle pass is both the uncontrolled baseline and the perfect forecast: each hour's
    // loads, renewables and price, read from the environment itself.
    let (mut inj, mut price, mut idle_cost) = (Vec::with_capacity(hours), Vec::with_capacity(hours), Vec::with_capacity(hours));
    let idle = vec![0.0; env.scenario().ess.len()];
    let mut uncontrolled = RunSummary::new();
    env.reset().map_err(env_err)?;
    while !env.done() {
        inj.push(env.base_injections());
        price.push(env.price());
        let r = env.step(&idle).map_err(env_err)?;
        idle_cost.push(r.cost_gbp);
        uncontrolled.record(&r);
    }

    let sc = env.scenario();
    let mut da = DayAhead::new(&sc.network, &sc.ess, sc.limits.vmin_pu, sc.limits.vmax_pu, HOURS_PER_DAY)?;
    let c_r = sc.tariff.grid_price_gbp_per_mwh;
    env.reset().map_err(env_err)?;
    let mut executed = RunSummary::new();
    let mut days = Vec::with_capacity(hours / HOURS_PER_DAY);
    for d in 0..hours / HOURS_PER_DAY {
        let h = d * HOURS_PER_DAY..(d + 1) * HOURS_PER_DAY;
        let soe_init = env.soe().to_vec();
        let s: DaySchedule = da.solve_day(&DayInput { injections: &inj[h.clone()], c_e: &price[h.clone()], c_r, soe_init: &soe_init })?;
        let (mut cost, mut unsafe_hours) = (0.0, 0);
        for p in &s.p_ess_mw {
            let r = env.step(p).map_err(env_err)?;
            cost += r.cost_gbp;
            unsafe_hours += usize::from(r.violations > 0);
            executed.record(&r);
        }
        let rec = DayRecord {
            status: s.status,
            cost_gbp: cost,
            uncontrolled_cost_gbp: idle_cost[h].iter().sum(),
            unsafe_hours,
            solve_ms: s.solve_time.as_secs_f64() * 1e3,
            rounds: s.rounds,
            iterations: s.iterations,
            relaxation_gap: s.relaxation_gap,
            clamped_mw: s.clamped_mw,
            soe_end: env.soe().to_vec(),
            p_ess_mw: s.p_ess_mw,
        };
        on_day(d, &rec);
        days.push(rec);
    }
    Ok(PeriodRun { executed, uncontrolled, days })
}
