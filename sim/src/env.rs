//! The dispatch MDP of Section II.B: one hourly step = ESS command → exact AC power flow →
//! cost (eq. 1), voltage check (eq. 11), reward (eq. 14), next state (eq. 12).

use crate::error::{Result, SimError};
use crate::powerflow::{AutoSolver, Injections, PowerFlowSolver, Solution};
use crate::scenario::{PeriodName, Profile, RewardBaseline, Scenario, PRICE_HORIZON};

/// Cost of one hour, eq. 1: C_r·P_r + Σ_k C_e·P_ESS(k), powers in MW held for one hour → £.
pub fn hour_cost(c_r: f64, p_r_mw: f64, c_e: f64, p_ess_mw: &[f64]) -> f64 {
    (c_r * p_r_mw + c_e * p_ess_mw.iter().sum::<f64>()) * crate::ess::DT_H
}

pub use sa2co_core::ObsLayout;

/// What one step returns. Voltages of every bus are in [`Env::voltages`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    pub reward: f64,
    pub cost_gbp: f64,
    /// Buses outside the voltage limits at the executed command.
    pub violations: usize,
    /// Σ over buses of how far below V_min and above V_max the executed command put them, p.u.
    pub below_pu: f64,
    pub above_pu: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    pub slack_p_mw: f64,
    /// Hour index within the period of the step just taken.
    pub hour: usize,
    pub done: bool,
}

pub struct Env<'a> {
    sc: &'a Scenario,
    profile: Profile,
    layout: ObsLayout,
    ess_bus: Vec<usize>,
    wt_bus: Vec<usize>,
    pv_bus: Vec<usize>,
    /// The radial sweep on single-source radial feeders, Newton on any other network.
    pf: AutoSolver,
    inj: Injections,
    sol: Solution,
    t: usize,
    soe: Vec<f64>,
    p_last: Vec<f64>,
    p_r_last: f64,
    /// Cost of each hour of the period with every ESS idle, £ (zeros unless the reward's baseline is idle).
    idle_cost: Vec<f64>,
}

impl<'a> Env<'a> {
    pub fn new(sc: &'a Scenario, period: PeriodName) -> Result<Self> {
        let net = &sc.network;
        let idx = |bus: usize| net.bus_index(bus).expect("scenario buses are checked on load");
        let layout = ObsLayout { n_bus: net.n_bus(), n_ess: sc.ess.len(), n_wt: sc.wt.len(), n_pv: sc.pv.len() };
        let mut env = Env {
            sc,
            profile: sc.profile(period)?,
            layout,
            ess_bus: sc.ess.iter().map(|e| idx(e.bus)).collect(),
            wt_bus: sc.wt.iter().map(|u| idx(u.bus)).collect(),
            pv_bus: sc.pv.iter().map(|u| idx(u.bus)).collect(),
            pf: AutoSolver::new(net),
            inj: Injections::from_loads(net, 1.0),
            sol: Solution::default(),
            t: 0,
            soe: Vec::new(),
            p_last: Vec::new(),
            p_r_last: 0.0,
            idle_cost: Vec::new(),
        };
        let idle = vec![0.0; sc.ess.len()];
        for t in 0..env.hours() {
            env.t = t;
            let c = match sc.reward.baseline {
                RewardBaseline::None => 0.0,
                RewardBaseline::Idle => hour_cost(sc.tariff.grid_price_gbp_per_mwh, env.power_flow(&idle)?.slack_p_mw, env.profile.price[t], &idle),
            };
            env.idle_cost.push(c);
        }
        env.reset()?;
        Ok(env)
    }

    pub fn scenario(&self) -> &Scenario {
        self.sc
    }
    pub fn layout(&self) -> ObsLayout {
        self.layout
    }
    pub fn profile(&self) -> &Profile {
        &self.profile
    }
    /// Hour index within the period of the next step.
    pub fn hour(&self) -> usize {
        self.t
    }
    pub fn hours(&self) -> usize {
        self.profile.hours()
    }
    pub fn done(&self) -> bool {
        self.t >= self.hours()
    }
    pub fn soe(&self) -> &[f64] {
        &self.soe
    }
    /// |V| of every bus at the last power flow (the executed command after `step`).
    pub fn voltages(&self) -> &[f64] {
        &self.sol.vm_pu
    }
    pub fn solution(&self) -> &Solution {
        &self.sol
    }
    /// Internal bus indices of the ESS, in scenario order.
    pub fn ess_buses(&self) -> &[usize] {
        &self.ess_bus
    }
    pub fn price(&self) -> f64 {
        self.profile.price[self.t]
    }

    /// Eq. 14 for hour `hour` of the period: r = −((cost − baseline) / C_W + penalty × `violations`),
    /// the baseline being zero or the idle feeder's cost of that hour (see [`RewardBaseline`]).
    /// Training calls it with the violations of the agent's proposal rather than the executed command.
    pub fn reward(&self, hour: usize, cost_gbp: f64, violations: usize) -> f64 {
        let r = &self.sc.reward;
        -((cost_gbp - self.idle_cost[hour]) / r.cost_scale_gbp + r.violation_penalty * violations as f64)
    }

    /// Back to the first hour of the period with every ESS at its initial SoE.
    pub fn reset(&mut self) -> Result<()> {
        self.t = 0;
        self.soe = self.sc.ess.iter().map(|e| e.soe_init).collect();
        self.p_last = vec![0.0; self.sc.ess.len()];
        let idle = vec![0.0; self.sc.ess.len()];
        self.power_flow(&idle)?;
        self.p_r_last = self.sol.slack_p_mw;
        Ok(())
    }

    /// Back to the first hour of the period, keeping the SoE and the last command reached: how
    /// a run longer than its period (`sa2co run --repeat`, the soak test) loops over it.
    pub fn rewind(&mut self) {
        self.t = 0;
    }

    /// Takes over the grid a simulator published at `hour` (its SoE, last command and substation
    /// power, from the observation), so that a process started mid-run (a restarted guard)
    /// replicates the grid from there on. The rest of the observation follows from the hour;
    /// the caller checks it against what was published.
    pub fn resume_from(&mut self, hour: usize, obs: &[f64]) -> Result<()> {
        let l = self.layout;
        if obs.len() != l.len() {
            return Err(SimError::Action(format!("an observation of {} values cannot be resumed from; this grid's has {}", obs.len(), l.len())));
        }
        if hour >= self.hours() {
            return Err(SimError::Action(format!("hour {hour} is past the end of the period ({} hours)", self.hours())));
        }
        for (e, &s) in self.sc.ess.iter().zip(&obs[l.soe()]) {
            if !(s >= e.soe_min && s <= e.soe_max) {
                return Err(SimError::Action(format!("{}: SoE {s} is outside its limits [{}, {}]", e.name, e.soe_min, e.soe_max)));
            }
        }
        if let Some(p) = obs[l.p_ess()].iter().chain([&obs[l.p_r()]]).find(|p| !p.is_finite()) {
            return Err(SimError::Action(format!("the observation's last command or substation power is {p}")));
        }
        self.t = hour;
        self.soe.copy_from_slice(&obs[l.soe()]);
        self.p_last.copy_from_slice(&obs[l.p_ess()]);
        self.p_r_last = obs[l.p_r()];
        Ok(())
    }

    /// Power bounds of each ESS at the present SoE, eq. 5–6, MW.
    pub fn bounds(&self) -> Vec<(f64, f64)> {
        self.sc.ess.iter().zip(&self.soe).map(|(e, &s)| e.bounds(s)).collect()
    }

    /// Loads and renewables of the present hour as bus injections, ESS excluded.
    pub fn base_injections(&self) -> Injections {
        let mut inj = Injections::from_loads(&self.sc.network, 1.0);
        self.fill_base(&mut inj);
        inj
    }

    fn fill_base(&self, inj: &mut Injections) {
        let lf = self.profile.load_factor[self.t];
        for (i, b) in self.sc.network.buses.iter().enumerate() {
            inj.p_mw[i] = -b.pd_mw * lf;
            inj.q_mvar[i] = -b.qd_mvar * lf;
        }
        for (u, &i) in self.sc.wt.iter().zip(&self.wt_bus) {
            inj.p_mw[i] += u.rating_mw * self.profile.wind_factor[self.t];
        }
        for (u, &i) in self.sc.pv.iter().zip(&self.pv_bus) {
            inj.p_mw[i] += u.rating_mw * self.profile.solar_factor[self.t];
        }
    }

    /// Bus injections of the present hour with these ESS powers (charging is load): the P and Q
    /// the security-assessment network reads.
    pub fn injections_into(&self, p_ess_mw: &[f64], inj: &mut Injections) {
        inj.p_mw.resize(self.sc.network.n_bus(), 0.0);
        inj.q_mvar.resize(self.sc.network.n_bus(), 0.0);
        self.fill_base(inj);
        for (&p, &i) in p_ess_mw.iter().zip(&self.ess_bus) {
            inj.p_mw[i] -= p;
        }
    }

    /// Exact AC power flow of the present hour at the given ESS powers, without stepping.
    /// This is how an exact-power-flow guard assesses a proposal.
    pub fn power_flow(&mut self, p_ess_mw: &[f64]) -> Result<&Solution> {
        let mut inj = std::mem::replace(&mut self.inj, Injections { p_mw: Vec::new(), q_mvar: Vec::new() });
        self.injections_into(p_ess_mw, &mut inj);
        let r = self.pf.solve_into(&inj, &mut self.sol);
        self.inj = inj;
        r?;
        Ok(&self.sol)
    }

    /// Writes the observation of eq. 12 (see [`ObsLayout`]).
    pub fn observe(&self, out: &mut Vec<f64>) {
        let l = self.layout;
        out.clear();
        out.resize(l.len(), 0.0);
        let t = self.t.min(self.hours() - 1);
        let lf = self.profile.load_factor[t];
        for (o, b) in out[l.load()].iter_mut().zip(&self.sc.network.buses) {
            *o = b.pd_mw * lf;
        }
        out[l.p_r()] = self.p_r_last;
        out[l.p_ess()].copy_from_slice(&self.p_last);
        out[l.soe()].copy_from_slice(&self.soe);
        for (k, (lo, hi)) in self.bounds().into_iter().enumerate() {
            out[l.p_min().start + k] = lo;
            out[l.p_max().start + k] = hi;
        }
        out[l.prices()].copy_from_slice(&self.profile.price[t..t + PRICE_HORIZON]);
        for (o, u) in out[l.wt()].iter_mut().zip(&self.sc.wt) {
            *o = u.rating_mw * self.profile.wind_factor[t];
        }
        for (o, u) in out[l.pv()].iter_mut().zip(&self.sc.pv) {
            *o = u.rating_mw * self.profile.solar_factor[t];
        }
    }

    pub fn observation(&self) -> Vec<f64> {
        let mut v = Vec::new();
        self.observe(&mut v);
        v
    }

    /// Executes ESS powers (MW, + = charging) for the present hour.
    ///
    /// A command outside the SoE-dependent bounds of eq. 5–6 or not finite is refused: the
    /// environment is the grid, and nothing upstream of it may rely on silent clipping.
    pub fn step(&mut self, p_ess_mw: &[f64]) -> Result<StepResult> {
        if self.done() {
            return Err(SimError::Action(format!("the period has ended after {} hours; call reset", self.hours())));
        }
        if p_ess_mw.len() != self.sc.ess.len() {
            return Err(SimError::Action(format!("{} ESS powers given, the scenario has {} ESS", p_ess_mw.len(), self.sc.ess.len())));
        }
        const SLACK_MW: f64 = 1e-9;
        for (k, (lo, hi)) in self.bounds().into_iter().enumerate() {
            let p = p_ess_mw[k];
            if !p.is_finite() || p < lo - SLACK_MW || p > hi + SLACK_MW {
                let name = &self.sc.ess[k].name;
                return Err(SimError::Action(format!("{name}: {p} MW is outside its bounds [{lo:.6}, {hi:.6}] MW at SoE {:.4}", self.soe[k])));
            }
        }
        let (p_r, vmin, vmax) = {
            let s = self.power_flow(p_ess_mw)?;
            (s.slack_p_mw, s.min_vm().1, s.max_vm().1)
        };
        let c_e = self.profile.price[self.t];
        let cost = hour_cost(self.sc.tariff.grid_price_gbp_per_mwh, p_r, c_e, p_ess_mw);
        let v = self.sc.limits.violation(&self.sol.vm_pu);
        let violations = v.buses;
        let reward = self.reward(self.t, cost, violations);
        for (k, e) in self.sc.ess.iter().enumerate() {
            self.soe[k] = e.next_soe(self.soe[k], p_ess_mw[k]);
        }
        self.p_last.copy_from_slice(p_ess_mw);
        self.p_r_last = p_r;
        let hour = self.t;
        self.t += 1;
        Ok(StepResult {
            reward,
            cost_gbp: cost,
            violations,
            below_pu: v.below_pu,
            above_pu: v.above_pu,
            min_vm_pu: vmin,
            max_vm_pu: vmax,
            slack_p_mw: p_r,
            hour,
            done: self.done(),
        })
    }
}

/// Totals of a run over a whole period.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub steps: usize,
    pub days: f64,
    pub total_cost_gbp: f64,
    pub cost_per_day_gbp: f64,
    pub total_reward: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    /// Hours in which at least one bus was outside the limits.
    pub hours_outside_limits: usize,
    /// Bus-hours outside the limits.
    pub violations: usize,
    /// Depth of the violations: Σ over hours and buses of (V_min − |V|)⁺ and of (|V| − V_max)⁺, p.u.·h.
    pub below_puh: f64,
    pub above_puh: f64,
}

impl RunSummary {
    pub fn new() -> Self {
        RunSummary { min_vm_pu: f64::INFINITY, max_vm_pu: f64::NEG_INFINITY, ..Default::default() }
    }

    pub fn record(&mut self, s: &StepResult) {
        self.steps += 1;
        self.days = self.steps as f64 / 24.0;
        self.total_cost_gbp += s.cost_gbp;
        self.cost_per_day_gbp = self.total_cost_gbp / self.days;
        self.total_reward += s.reward;
        self.min_vm_pu = self.min_vm_pu.min(s.min_vm_pu);
        self.max_vm_pu = self.max_vm_pu.max(s.max_vm_pu);
        self.hours_outside_limits += usize::from(s.violations > 0);
        self.violations += s.violations;
        self.below_puh += s.below_pu * crate::ess::DT_H;
        self.above_puh += s.above_pu * crate::ess::DT_H;
    }
}

/// Runs a policy over the whole period from reset, executing its commands as they are.
pub fn rollout(env: &mut Env, mut policy: impl FnMut(&Env) -> Vec<f64>) -> Result<RunSummary> {
    env.reset()?;
    let mut sum = RunSummary::new();
    while !env.done() {
        let a = policy(env);
        let s = env.step(&a)?;
        sum.record(&s);
    }
    Ok(sum)
}

/// Days on which charging every ESS at full power at one hour of the day (UTC) would put a bus
/// outside the limits, with the feeder otherwise idle: the test that the limits bind.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StressTest {
    pub hour_utc: usize,
    pub days: usize,
    pub days_outside_limits: usize,
    pub min_vm_pu: f64,
}

pub fn full_charge_stress(env: &mut Env, hour_utc: usize) -> Result<StressTest> {
    env.reset()?;
    let full: Vec<f64> = env.scenario().ess.iter().map(|e| e.p_max_mw).collect();
    let idle = vec![0.0; full.len()];
    let mut out = StressTest { hour_utc, days: 0, days_outside_limits: 0, min_vm_pu: f64::INFINITY };
    while !env.done() {
        if env.hour() % 24 == hour_utc {
            let limits = env.scenario().limits;
            let s = env.power_flow(&full)?;
            out.days += 1;
            out.min_vm_pu = out.min_vm_pu.min(s.min_vm().1);
            out.days_outside_limits += usize::from(limits.violations(&s.vm_pu) > 0);
        }
        env.step(&idle)?;
    }
    Ok(out)
}
