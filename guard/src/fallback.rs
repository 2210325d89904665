//! What makes a safe command when the agent's is not: the optimiser (the solver process, or the
//! solver library in this process) and the objective it minimises.

use crate::replica::Replica;
pub use sa2co_core::Fallback;
use sa2co_core::Reason;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Scenario;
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

impl SolveInput {
    /// The present hour of the replica, with the agent's proposal when it is usable.
    pub fn new(replica: &Replica, proposal: Option<&[f64]>) -> Self {
        Self::with_bounds(replica, proposal, replica.bounds())
    }

    /// The same with other ESS bounds (eq. 5–6's alone, when the reserve is to be spent).
    pub fn with_bounds(replica: &Replica, proposal: Option<&[f64]>, bounds: Vec<(f64, f64)>) -> Self {
        let env = replica.env();
        let (lo, hi): (Vec<f64>, Vec<f64>) = bounds.into_iter().unzip();
        let proposal = proposal.filter(|p| p.len() == lo.len() && p.iter().all(|x| x.is_finite())).map(<[f64]>::to_vec);
        SolveInput { injections: env.base_injections(), lo, hi, c_e: env.price(), c_r: env.scenario().tariff.grid_price_gbp_per_mwh, proposal }
    }
}

/// The solver's objective for this input under `fallback`: `Project` needs a usable proposal
/// (without one, late or not finite, the cheapest safe command: eq. 26).
pub fn objective(fallback: Fallback, i: &SolveInput) -> Objective<'_> {
    match (fallback, &i.proposal) {
        (Fallback::Project, Some(proposal)) => Objective::Project { proposal },
        _ => Objective::Cost,
    }
}

/// What the optimiser answers for one hour.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    /// A command it found inside the limits.
    Safe(Vec<f64>),
    /// No command inside the limits exists (or none it could verify, the reason says which): the
    /// one it found least violating, which the guard may execute when it does less harm than the hold.
    LeastViolation(Vec<f64>, Reason),
}

/// Whatever makes a safe command when the agent's is not: the solver process, or the solver
/// library called directly.
pub trait Optimiser {
    /// A command for the hour, or why there is none.
    fn solve(&mut self, input: &SolveInput) -> std::result::Result<Answer, Reason>;
}

/// The single-step DistFlow SOCP (eq. 26) in this process.
pub struct LocalSolver {
    sd: SafeDispatch,
    fallback: Fallback,
}

impl LocalSolver {
    /// With the default guard's fallback.
    pub fn new(sc: &Scenario) -> std::result::Result<Self, sa2co_solver::SolverError> {
        Self::with_fallback(sc, Fallback::default())
    }

    pub fn with_fallback(sc: &Scenario, fallback: Fallback) -> std::result::Result<Self, sa2co_solver::SolverError> {
        let buses: Vec<usize> = sc.ess.iter().map(|e| e.bus).collect();
        Ok(LocalSolver { sd: SafeDispatch::new(&sc.network, &buses, sc.limits.vmin_pu, sc.limits.vmax_pu)?, fallback })
    }
}

impl Optimiser for LocalSolver {
    fn solve(&mut self, i: &SolveInput) -> std::result::Result<Answer, Reason> {
        let hour = HourInput { injections: &i.injections, ess_lo_mw: &i.lo, ess_hi_mw: &i.hi, c_e: i.c_e, c_r: i.c_r };
        match self.sd.solve(&hour, objective(self.fallback, i)) {
            Ok(d) if d.status.is_safe() => Ok(Answer::Safe(d.p_ess_mw)),
            Ok(d) => Ok(Answer::LeastViolation(d.p_ess_mw, Reason::SolverInfeasible)),
            Err(_) => Err(Reason::SolverFailed),
        }
    }
}
