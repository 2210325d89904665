//! The switching rule: assess by exact AC power flow, fall back to the optimiser, then to hold.

use sa2co_ipc::{Reason, Source};
use sa2co_sim::env::StepResult;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::scenario::Limits;
use sa2co_sim::{Env, PeriodName, Result, Scenario, SimError};
use sa2co_solver::{HourInput, Objective, SafeDispatch};

/// One hour's optimisation input, built from the guard's replica of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveInput {
    /// Net base injections, ESS excluded, by internal bus index.
    pub injections: Injections,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Price at the ESS buses and grid price, £/MWh.
    pub c_e: f64,
    pub c_r: f64,
    /// The agent's proposal when it is finite and has one power per ESS: what
    /// [`Fallback::Project`] keeps close to.
    pub proposal: Option<Vec<f64>>,
}

/// What the optimiser minimises when it replaces an unsafe proposal (eq. 26 is `Cost`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fallback {
    /// Eq. 26: the cheapest safe command of the hour.
    #[default]
    Cost,
    /// The safe command closest to the agent's proposal (least squares in MW); the cost
    /// objective when there is no usable proposal (late, or not finite).
    Project,
}

impl std::str::FromStr for Fallback {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "cost" => Ok(Fallback::Cost),
            "project" => Ok(Fallback::Project),
            _ => Err(format!("unknown fallback objective '{s}' (cost, project)")),
        }
    }
}

/// Whatever makes a safe command when the agent's is not: the solver process, or the solver
/// library called directly.
pub trait Optimiser {
    /// A command for the hour, or why there is none.
    fn solve(&mut self, input: &SolveInput) -> std::result::Result<Vec<f64>, Reason>;
}

/// The single-step DistFlow SOCP (eq. 26) in this process.
pub struct LocalSolver {
    sd: SafeDispatch,
    fallback: Fallback,
}

impl LocalSolver {
    pub fn new(sc: &Scenario) -> std::result::Result<Self, sa2co_solver::SolverError> {
        Self::with_fallback(sc, Fallback::Cost)
    }

    pub fn with_fallback(sc: &Scenario, fallback: Fallback) -> std::result::Result<Self, sa2co_solver::SolverError> {
        let buses: Vec<usize> = sc.ess.iter().map(|e| e.bus).collect();
        Ok(LocalSolver { sd: SafeDispatch::new(&sc.network, &buses, sc.limits.vmin_pu, sc.limits.vmax_pu)?, fallback })
    }
}

impl Optimiser for LocalSolver {
    fn solve(&mut self, i: &SolveInput) -> std::result::Result<Vec<f64>, Reason> {
        let hour = HourInput { injections: &i.injections, ess_lo_mw: &i.lo, ess_hi_mw: &i.hi, c_e: i.c_e, c_r: i.c_r };
        let objective = match (self.fallback, &i.proposal) {
            (Fallback::Project, Some(proposal)) => Objective::Project { proposal },
            _ => Objective::Cost,
        };
        match self.sd.solve(&hour, objective) {
            Ok(d) if d.status.is_safe() => Ok(d.p_ess_mw),
            Ok(_) => Err(Reason::SolverInfeasible),
            Err(_) => Err(Reason::SolverFailed),
        }
    }
}

/// The command for one step and its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub p_ess_mw: Vec<f64>,
    pub source: Source,
    /// Why the agent's proposal was ([`Reason::Safe`]) or was not executed.
    pub reason: Reason,
    /// For [`Source::Hold`]: why the optimiser's command was not executed.
    pub hold_reason: Reason,
}

/// The guard's view of the grid: a replica of the simulator's environment, stepped with the
/// executed commands. Both are deterministic, so the replica is the grid; [`Guard::verify`]
/// checks that against every state the simulator publishes.
pub struct Guard<'a> {
    env: Env<'a>,
    limits: Limits,
    obs: Vec<f64>,
    /// The last executed command that kept every bus inside the limits.
    last_safe: Option<Vec<f64>>,
}

impl<'a> Guard<'a> {
    pub fn new(sc: &'a Scenario, period: PeriodName) -> Result<Self> {
        Ok(Guard { env: Env::new(sc, period)?, limits: sc.limits, obs: Vec::new(), last_safe: None })
    }

    pub fn env(&self) -> &Env<'a> {
        &self.env
    }

    /// Takes over the grid from a state published mid-run (a restarted guard): SoE and last
    /// command from the observation, then [`verify`](Self::verify) checks the rest. The last
    /// safe command of the guard that died is not known, so hold falls back to zero power.
    pub fn resume(&mut self, hour: usize, obs: &[f64]) -> Result<()> {
        self.env.resume_from(hour, obs)?;
        self.verify(obs)
    }

    /// Loops the replica over the period as the simulator does with `--repeat`.
    pub fn rewind(&mut self) {
        self.env.rewind();
    }

    /// Refuses to go on when the simulator's observation is not the replica's: a command assessed
    /// on another grid state would not be assessed at all.
    pub fn verify(&mut self, obs: &[f64]) -> Result<()> {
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

    /// Assesses a command for the present hour. The bounds are taken exactly (no tolerance), so
    /// whatever passes here the simulator accepts.
    pub fn check(&mut self, p: &[f64]) -> Reason {
        match self.admissible(p) {
            Reason::Safe => {}
            r => return r,
        }
        match self.env.power_flow(p) {
            Ok(s) if self.limits.violations(&s.vm_pu) == 0 => Reason::Safe,
            Ok(_) => Reason::VoltageLimits,
            Err(_) => Reason::PowerFlowFailed,
        }
    }

    /// [`check`](Self::check), with the number of buses outside the limits (every bus when the
    /// command is not admissible or its power flow fails).
    pub fn check_counted(&mut self, p: &[f64]) -> (Reason, usize) {
        let r = self.check(p);
        let n_bus = self.env.scenario().network.n_bus();
        match r {
            Reason::Safe | Reason::VoltageLimits => (r, self.limits.violations(&self.env.solution().vm_pu)),
            _ => (r, n_bus),
        }
    }

    /// The checks that come before any voltage assessment: one finite power per ESS, inside
    /// its bounds. `Safe` means the command may go on to be assessed.
    pub fn admissible(&self, p: &[f64]) -> Reason {
        let bounds = self.env.bounds();
        if p.len() != bounds.len() {
            return Reason::OutOfBounds;
        }
        if p.iter().any(|x| !x.is_finite()) {
            return Reason::NotFinite;
        }
        if p.iter().zip(&bounds).any(|(&x, &(lo, hi))| x < lo || x > hi) {
            return Reason::OutOfBounds;
        }
        Reason::Safe
    }

    pub fn solve_input(&self) -> SolveInput {
        let (lo, hi) = self.env.bounds().into_iter().unzip();
        SolveInput { injections: self.env.base_injections(), lo, hi, c_e: self.env.price(), c_r: self.env.scenario().tariff.grid_price_gbp_per_mwh, proposal: None }
    }

    /// The switching rule. `proposal` is `None` when the agent missed its deadline.
    pub fn decide(&mut self, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Decision {
        let reason = proposal.map_or(Reason::AgentLate, |p| self.check(p));
        self.decide_with(proposal, reason, opt)
    }

    /// The switching rule with the verdict on the proposal already reached (by [`check`](Self::check)
    /// or by the security-assessment network): `Safe` executes it, anything else falls back.
    pub fn decide_with(&mut self, proposal: Option<&[f64]>, reason: Reason, opt: &mut dyn Optimiser) -> Decision {
        if let (Reason::Safe, Some(p)) = (reason, proposal) {
            return Decision { p_ess_mw: p.to_vec(), source: Source::Agent, reason, hold_reason: Reason::None };
        }
        let mut input = self.solve_input();
        input.proposal = proposal.filter(|p| p.len() == input.lo.len() && p.iter().all(|x| x.is_finite())).map(<[f64]>::to_vec);
        let hold_reason = match opt.solve(&input) {
            Ok(mut p) => {
                // The solver works to its own tolerance; the grid takes the bounds exactly.
                for (x, (lo, hi)) in p.iter_mut().zip(input.lo.iter().zip(&input.hi)) {
                    *x = x.clamp(*lo, *hi);
                }
                match self.check(&p) {
                    Reason::Safe => return Decision { p_ess_mw: p, source: Source::Optimiser, reason, hold_reason: Reason::None },
                    r => r,
                }
            }
            Err(r) => r,
        };
        Decision { p_ess_mw: self.hold(), source: Source::Hold, reason, hold_reason }
    }

    /// Zero power: feasible at any SoE and the uncontrolled feeder. When even that breaks a limit
    /// this hour, the last safe command if it is still within bounds and safe.
    fn hold(&mut self) -> Vec<f64> {
        let zero = vec![0.0; self.env.ess_buses().len()];
        if self.check(&zero) != Reason::Safe {
            if let Some(last) = self.last_safe.clone() {
                if self.check(&last) == Reason::Safe {
                    return last;
                }
            }
        }
        zero
    }

    /// Steps the replica with the command the simulator is executing.
    pub fn commit(&mut self, p: &[f64]) -> Result<StepResult> {
        let r = self.env.step(p)?;
        if r.violations == 0 {
            self.last_safe = Some(p.to_vec());
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> Scenario {
        Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap()
    }

    struct Fixed(std::result::Result<Vec<f64>, Reason>);
    impl Optimiser for Fixed {
        fn solve(&mut self, _: &SolveInput) -> std::result::Result<Vec<f64>, Reason> {
            self.0.clone()
        }
    }

    #[test]
    fn safe_proposals_pass_and_bad_ones_fall_back_with_their_reason() {
        let sc = scenario();
        let mut g = Guard::new(&sc, PeriodName::Test).unwrap();
        let n = sc.ess.len();
        let mut none = Fixed(Err(Reason::SolverUnavailable));
        let idle = vec![0.0; n];
        let d = g.decide(Some(&idle), &mut none);
        assert_eq!((d.source, d.reason), (Source::Agent, Reason::Safe));

        let mut nan = idle.clone();
        nan[0] = f64::NAN;
        let d = g.decide(Some(&nan), &mut none);
        assert_eq!((d.source, d.reason, d.hold_reason), (Source::Hold, Reason::NotFinite, Reason::SolverUnavailable));
        assert_eq!(d.p_ess_mw, idle);

        // SoE starts at its minimum: no discharge is possible.
        let mut deep = idle.clone();
        deep[0] = -0.01;
        assert_eq!(g.check(&deep), Reason::OutOfBounds);
        assert_eq!(g.check(&idle[..1]), Reason::OutOfBounds);

        let d = g.decide(None, &mut Fixed(Ok(vec![1e-12; n])));
        assert_eq!((d.source, d.reason), (Source::Optimiser, Reason::AgentLate));
        // An optimiser answer outside the bounds is clamped into them, then checked.
        let d = g.decide(None, &mut Fixed(Ok(vec![-1.0; n])));
        assert_eq!((d.source, d.p_ess_mw), (Source::Optimiser, idle.clone()));
    }

    /// At the first hour where charging every ESS at full power breaks V_min (an evening of the
    /// training period), both fallbacks give a safe command, and `project`'s is the closer one to
    /// the proposal (it minimises exactly that distance), while `cost`'s is the cheaper one.
    #[test]
    fn project_fallback_stays_closest_to_the_proposal() {
        let sc = scenario();
        let mut g = Guard::new(&sc, PeriodName::Train).unwrap();
        let idle = vec![0.0; sc.ess.len()];
        let full = |g: &Guard| -> Vec<f64> { g.env().bounds().iter().map(|b| b.1).collect() };
        while g.check(&full(&g)) == Reason::Safe {
            g.commit(&idle).unwrap();
        }
        let full = full(&g);
        let mut cost = LocalSolver::with_fallback(&sc, Fallback::Cost).unwrap();
        let mut project = LocalSolver::with_fallback(&sc, Fallback::Project).unwrap();
        let dc = g.decide_with(Some(&full), Reason::VoltageLimits, &mut cost);
        let dp = g.decide_with(Some(&full), Reason::VoltageLimits, &mut project);
        assert_eq!((dc.source, dp.source), (Source::Optimiser, Source::Optimiser));
        let dist = |p: &[f64]| p.iter().zip(&full).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        assert!(dist(&dp.p_ess_mw) <= dist(&dc.p_ess_mw) + 1e-9, "project {:?} vs cost {:?}", dp.p_ess_mw, dc.p_ess_mw);
        assert!(dist(&dp.p_ess_mw) > 0.0);
        let mut hour_cost = |p: &[f64]| {
            assert_eq!(g.check(p), Reason::Safe, "{p:?} is safe by the exact power flow");
            sa2co_sim::env::hour_cost(sc.tariff.grid_price_gbp_per_mwh, g.env().solution().slack_p_mw, g.env().price(), p)
        };
        let (c_cost, c_project) = (hour_cost(&dc.p_ess_mw), hour_cost(&dp.p_ess_mw));
        assert!(c_cost <= c_project + 1e-6, "cost fallback {c_cost} £ vs project {c_project} £");
    }

    #[test]
    fn the_replica_refuses_a_diverged_grid() {
        let sc = scenario();
        let mut g = Guard::new(&sc, PeriodName::Test).unwrap();
        let mut obs = g.env().observation();
        g.verify(&obs).unwrap();
        obs[3] += 1e-12;
        assert!(g.verify(&obs).unwrap_err().to_string().contains("diverged"));
    }
}
