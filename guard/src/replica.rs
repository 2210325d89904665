//! The guard's copy of the grid, and the exact AC power-flow check of a command on it.

use sa2co_core::{Reason, Reserve};
use sa2co_sim::env::StepResult;
use sa2co_sim::ess::DT_H;
use sa2co_sim::scenario::{Limits, Violation};
use sa2co_sim::{Env, PeriodName, Result, Scenario, SimError};

/// One exact AC power flow of a command at the present hour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Check {
    /// [`Reason::Safe`], [`Reason::VoltageLimits`], [`Reason::PowerFlowFailed`], or why the
    /// command was not admissible ([`Reason::NotFinite`], [`Reason::OutOfBounds`]; no power flow then).
    pub reason: Reason,
    /// Buses outside the limits and how far (every bus, by an unknown amount, when the command is
    /// not admissible or its power flow fails: [`Violation::unknown`]).
    pub violation: Violation,
    /// Whether a power flow was run.
    pub ran: bool,
}

impl Check {
    pub fn safe(&self) -> bool {
        self.reason == Reason::Safe
    }
}

/// A replica of the simulator's environment, stepped with the executed commands. Both are
/// deterministic, so the replica is the grid; [`Replica::sync`] checks that against every state
/// the simulator publishes.
pub struct Replica<'a> {
    env: Env<'a>,
    sc: &'a Scenario,
    period: PeriodName,
    limits: Limits,
    obs: Vec<f64>,
    /// The last executed command that kept every bus inside the limits.
    last_safe: Option<Vec<f64>>,
    reserve: Reserve,
    /// For each hour of the day, the share of every ESS's full discharge that the idle feeder
    /// needed to reach V_min the last time that hour went by (0: it was inside).
    need: [f64; 24],
}

impl<'a> Replica<'a> {
    pub fn new(sc: &'a Scenario, period: PeriodName) -> Result<Self> {
        Ok(Replica { env: Env::new(sc, period)?, sc, period, limits: sc.limits, obs: Vec::new(), last_safe: None, reserve: Reserve::Off, need: [0.0; 24] })
    }

    /// With `reserve`, [`bounds`](Self::bounds) hold energy back for the hours ahead.
    pub fn with_reserve(mut self, reserve: Reserve) -> Self {
        self.reserve = reserve;
        self
    }

    pub fn env(&self) -> &Env<'a> {
        &self.env
    }

    pub fn scenario(&self) -> &'a Scenario {
        self.sc
    }

    pub fn period(&self) -> PeriodName {
        self.period
    }

    /// Back to the first hour of the period with the scenario's initial SoE (a new episode).
    pub fn restart(&mut self) -> Result<()> {
        *self = Replica::new(self.sc, self.period)?.with_reserve(self.reserve);
        Ok(())
    }

    /// Takes over the grid from a state published mid-run (a restarted guard): SoE and last
    /// command from the observation, then [`sync`](Self::sync) checks the rest. The last safe
    /// command of the guard that died is not known, so hold falls back to zero power, nor are the
    /// hours it saw, so the reserve starts empty.
    pub fn resume(&mut self, hour: usize, obs: &[f64]) -> Result<()> {
        self.env.resume_from(hour, obs)?;
        self.sync(obs)
    }

    /// Loops the replica over the period as the simulator does with `--repeat`.
    pub fn rewind(&mut self) {
        self.env.rewind();
    }

    /// Refuses to go on when the simulator's observation is not the replica's: a command assessed
    /// on another grid state would not be assessed at all.
    pub fn sync(&mut self, obs: &[f64]) -> Result<()> {
        self.env.observe(&mut self.obs);
        if obs.len() != self.obs.len() {
            return Err(SimError::Action(format!("the simulator's observation has {} values, the guard's replica {}", obs.len(), self.obs.len())));
        }
        if let Some(i) = obs.iter().zip(&self.obs).position(|(a, b)| a.to_bits() != b.to_bits()) {
            return Err(SimError::Action(format!(
                "the guard's replica diverged from the simulator at hour {}: observation[{i}] is {} there, {} here",
                self.env.hour(),
                obs[i],
                self.obs[i]
            )));
        }
        Ok(())
    }

    /// The ESS power bounds the guard allows this hour, MW: eq. 5–6's at the present SoE, with,
    /// under [`Reserve::Persistence`], discharge limited so that each ESS keeps, above its
    /// SoE_min, the energy to discharge at the share of full power that the idle feeder needed,
    /// when they last went by, in the hours of the next run of short hours within a day (the rest
    /// of the present run, if this hour is in one; this hour's own need is not held, as it is now
    /// that the energy is for). Energy for a later run can be charged in the hours between.
    pub fn bounds(&self) -> Vec<(f64, f64)> {
        let mut b = self.env.bounds();
        let ahead = if self.reserve == Reserve::Persistence { self.need_ahead() } else { 0.0 };
        if ahead > 0.0 {
            for ((lo, _), (e, &soe)) in b.iter_mut().zip(self.sc.ess.iter().zip(self.env.soe())) {
                let floor = (e.soe_min + ahead * e.p_max_mw * DT_H / (e.eta_dis * e.e_mwh)).min(e.soe_max);
                *lo = lo.max(((floor - soe) * e.e_mwh * e.eta_dis / DT_H).min(0.0));
            }
        }
        b
    }

    /// Whether the reserve narrows this hour's bounds.
    pub fn reserve_binds(&self) -> bool {
        self.reserve == Reserve::Persistence && self.bounds() != self.env.bounds()
    }

    /// Whether an admissible proposal would discharge into the reserve: refused before any
    /// assessment, as it would spend what the hours ahead are forecast to need.
    pub fn spends_reserve(&self, p: &[f64]) -> bool {
        self.reserve == Reserve::Persistence && self.admissible(p).is_ok() && p.iter().zip(self.bounds()).any(|(&x, (lo, _))| x < lo)
    }

    /// The checks that come before any voltage assessment: one finite power per ESS, inside its
    /// bounds. The bounds are taken exactly (no tolerance), so whatever passes the simulator accepts.
    pub fn admissible(&self, p: &[f64]) -> std::result::Result<(), Reason> {
        let bounds = self.env.bounds();
        if p.len() != bounds.len() {
            return Err(Reason::OutOfBounds);
        }
        if p.iter().any(|x| !x.is_finite()) {
            return Err(Reason::NotFinite);
        }
        if p.iter().zip(&bounds).any(|(&x, &(lo, hi))| x < lo || x > hi) {
            return Err(Reason::OutOfBounds);
        }
        Ok(())
    }

    /// The exact AC power flow of `p` at the present hour.
    pub fn check(&mut self, p: &[f64]) -> Check {
        let n_bus = self.env.scenario().network.n_bus();
        if let Err(reason) = self.admissible(p) {
            return Check { reason, violation: Violation::unknown(n_bus), ran: false };
        }
        match self.env.power_flow(p) {
            Ok(s) => {
                let violation = self.limits.violation(&s.vm_pu);
                let reason = if violation.buses == 0 { Reason::Safe } else { Reason::VoltageLimits };
                Check { reason, violation, ran: true }
            }
            Err(_) => Check { reason: Reason::PowerFlowFailed, violation: Violation::unknown(n_bus), ran: true },
        }
    }

    /// Zero power: feasible at any SoE and the uncontrolled feeder. When even that breaks a limit
    /// this hour, the last safe command if it is still within bounds and safe. With its check;
    /// `checks` counts the power flows run.
    pub fn hold(&mut self, checks: &mut u32) -> (Vec<f64>, Check) {
        let zero = vec![0.0; self.env.ess_buses().len()];
        *checks += 1;
        let c = self.check(&zero);
        if !c.safe() {
            if let Some(last) = self.last_safe.clone() {
                *checks += 1;
                let cl = self.check(&last);
                if cl.safe() {
                    return (last, cl);
                }
            }
        }
        (zero, c)
    }

    /// Steps the replica with the command the simulator is executing (first noting, for the
    /// reserve, what the idle feeder needs this hour).
    pub fn commit(&mut self, p: &[f64]) -> Result<StepResult> {
        if self.reserve == Reserve::Persistence {
            self.need[self.env.hour() % 24] = self.idle_need();
        }
        let r = self.env.step(p)?;
        if r.violations == 0 {
            self.last_safe = Some(p.to_vec());
        }
        Ok(r)
    }

    /// Σ of the needs of the next run of short hours after this one, in hours of full discharge.
    fn need_ahead(&self) -> f64 {
        let t = self.env.hour();
        let upcoming = (1..24).map(|h| self.need[(t + h) % 24]);
        let in_run = self.need[t % 24] > 0.0;
        // Skip to the run (unless this hour is in one), then sum it to its end.
        upcoming.skip_while(|&n| !in_run && n == 0.0).take_while(|&n| n > 0.0).sum()
    }

    /// The share of full discharge (every ESS at its rated power, whatever its SoE) that lifts
    /// the idle feeder's lowest voltage to V_min this hour, interpolated between the two exact
    /// power flows: 0 when the idle feeder is inside, 1 when full discharge is not enough or a
    /// power flow fails.
    fn idle_need(&mut self) -> f64 {
        let vmin = self.limits.vmin_pu;
        let mut shortfall = |p: &[f64]| self.env.power_flow(p).ok().map(|s| vmin - s.vm_pu.iter().copied().fold(f64::INFINITY, f64::min));
        let idle = match shortfall(&vec![0.0; self.sc.ess.len()]) {
            Some(x) if x <= 0.0 => return 0.0,
            Some(x) => x,
            None => return 1.0,
        };
        let full: Vec<f64> = self.sc.ess.iter().map(|e| -e.p_max_mw).collect();
        match shortfall(&full) {
            Some(x) if x < idle => (idle / (idle - x)).min(1.0),
            _ => 1.0,
        }
    }
}
