//! The one solve loop every problem here shares (the single hour, the perfect-foresight day, MPC's
//! rolling day): model solve → exact AC check of its answer → limits of the offending buses
//! tightened → solve again, up to [`MAX_ROUNDS`] tightenings; and, when the model admits no
//! command inside the limits, its least-violation form. A problem is only its model and
//! objective ([`Problem`]), as PowerModels.jl's `prob/` builds on its `form/`; the loop, the
//! per-hour limit bands and the verdict ([`Status`]) live here, once.

use crate::ac::{AcCheck, MAX_ROUNDS, VOLTAGE_MARGIN_PU};
use crate::distflow::Feeder;
use crate::error::{Result, SolverError};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::scenario::Limits;

/// The verdict on a returned command or schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// Optimal for the model, and the AC power flow puts every voltage inside the limits.
    Optimal,
    /// The model (with any tightened limits) admits no command inside the limits; the one
    /// returned minimises the worst violation. `worst_violation_pu` is its worst AC violation.
    Infeasible { worst_violation_pu: f64 },
    /// The model had solutions but the AC check rejected each of them within the rounds allowed;
    /// the returned command is the one with the smallest AC violation.
    Unverified { worst_violation_pu: f64 },
}

impl Status {
    /// Only an AC-verified command may be executed as safe.
    pub fn is_safe(&self) -> bool {
        matches!(self, Status::Optimal)
    }

    /// "optimal", "infeasible" or "unverified": the name reports and records use.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Optimal => "optimal",
            Status::Infeasible { .. } => "infeasible",
            Status::Unverified { .. } => "unverified",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Records hold the verdict by its [`name`](Status::name).
impl serde::Serialize for Status {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// The model's per-bus |V| limits of each hour (moved inward by AC checks) and the loss
/// correction δ of its upper-voltage rows (see `distflow`).
pub(crate) struct Bands {
    pub lo: Vec<Vec<f64>>,
    pub hi: Vec<Vec<f64>>,
    pub delta: Vec<Vec<f64>>,
}

impl Bands {
    pub fn new(hours: usize, n_bus: usize) -> Self {
        Bands { lo: vec![vec![0.0; n_bus]; hours], hi: vec![vec![0.0; n_bus]; hours], delta: vec![Vec::new(); hours] }
    }

    /// Hour `t` back to the limits less the margin, with δ from the idle AC point of `inj`.
    pub fn reset(&mut self, t: usize, f: &Feeder, ac: &mut AcCheck, inj: &Injections, limits: &Limits) -> Result<()> {
        let idle = ac.run(inj, &[], &[])?;
        self.delta[t] = f.loss_correction(inj, &idle.vm_pu);
        self.lo[t].fill(limits.vmin_pu + VOLTAGE_MARGIN_PU);
        self.hi[t].fill(limits.vmax_pu - VOLTAGE_MARGIN_PU);
        Ok(())
    }

    /// Moves hour `t`'s limits inward, bus by bus, by the AC violation `vm_pu` shows plus the margin.
    pub fn tighten(&mut self, t: usize, vm_pu: &[f64], limits: &Limits) {
        for (i, &v) in vm_pu.iter().enumerate() {
            if v < limits.vmin_pu {
                self.lo[t][i] += limits.vmin_pu - v + VOLTAGE_MARGIN_PU;
            }
            if v > limits.vmax_pu {
                self.hi[t][i] -= v - limits.vmax_pu + VOLTAGE_MARGIN_PU;
            }
        }
    }
}

/// A model and objective the loop can drive.
pub(crate) trait Problem {
    /// A model answer after its AC check.
    type Candidate;
    /// Names the problem in errors.
    const WHAT: &'static str;
    /// One model solve with the present bands (the least-violation form when `penalised`) and
    /// the AC check of its answer: None when the model is infeasible; with the interior-point
    /// iterations it took.
    fn solve(&mut self, penalised: bool) -> Result<(Option<Self::Candidate>, u32)>;
    /// Worst AC violation of a candidate over its hours, p.u. (0 = safe).
    fn worst(&self, c: &Self::Candidate) -> f64;
    /// Tightens the bands where the candidate's AC voltages break the limits.
    fn tighten(&mut self, c: &Self::Candidate);
    /// After a solve that found a candidate: whether the problem changed its model and the
    /// candidate does not count until it is solved again (the day-ahead's mode fixing). Must
    /// end: return true only finitely often.
    fn revise(&mut self, _penalised: bool) -> bool {
        false
    }
    /// Before the least-violation solves: undo what `revise` fixed for the plain model.
    fn restart(&mut self) {}
}

/// What the loop returns: the candidate, its verdict, model solves and iterations over them.
pub(crate) struct Driven<C> {
    pub candidate: C,
    pub status: Status,
    pub rounds: usize,
    pub iterations: u32,
}

/// Runs the loop on a problem whose bands are reset.
pub(crate) fn drive<P: Problem>(p: &mut P) -> Result<Driven<P::Candidate>> {
    let (mut rounds, mut iterations, mut tightenings) = (0, 0, 0);
    let mut best: Option<(P::Candidate, f64)> = None;
    loop {
        let (cand, its) = p.solve(false)?;
        rounds += 1;
        iterations += its;
        let Some(cand) = cand else { break };
        if p.revise(false) {
            continue;
        }
        let worst = p.worst(&cand);
        if worst == 0.0 {
            return Ok(Driven { candidate: cand, status: Status::Optimal, rounds, iterations });
        }
        p.tighten(&cand);
        if best.as_ref().is_none_or(|(_, w)| worst < *w) {
            best = Some((cand, worst));
        }
        tightenings += 1;
        if tightenings == MAX_ROUNDS {
            let (candidate, worst) = best.expect("set above");
            return Ok(Driven { candidate, status: Status::Unverified { worst_violation_pu: worst }, rounds, iterations });
        }
    }
    p.restart();
    loop {
        let (cand, its) = p.solve(true)?;
        rounds += 1;
        iterations += its;
        let cand = cand.ok_or(SolverError::Solver { what: P::WHAT, status: "PrimalInfeasible in the least-violation form (the ESS limits admit no point at all)".into() })?;
        if !p.revise(true) {
            let status = Status::Infeasible { worst_violation_pu: p.worst(&cand) };
            return Ok(Driven { candidate: cand, status, rounds, iterations });
        }
    }
}
