//! The single-period OPF behind `sa2co opf`: eq. 26 for one operating point, ESS free within
//! ±Pmax (no energy limit), every voltage checked with the exact AC power flow.

use crate::dispatch::{HourInput, Objective, SafeDispatch, Status};
use crate::error::{Result, SolverError};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Network;
use serde::Serialize;
use std::time::Instant;

#[derive(Debug, Clone, Serialize)]
pub struct OpfReport {
    /// "optimal" (AC-verified safe), "infeasible" (no safe command; the least-violation one is
    /// reported) or "unverified" (the model found commands, the AC check rejected them all).
    pub status: Status,
    /// C_R·P_slack + C_E·Σ P_ess with the AC slack power, £/h.
    pub objective: f64,
    pub ess_mw: Vec<EssPower>,
    /// Substation power from the AC power flow, MW.
    pub slack_p_mw: f64,
    /// AC voltage magnitudes, by external bus number, in case order.
    pub buses: Vec<BusVoltage>,
    /// Largest cone slack v_i·l_ij − P_ij² − Q_ij², p.u.² (0 = exact relaxation).
    pub relaxation_gap: f64,
    /// Wall time of the whole call, problem setup included, ms.
    pub solve_ms: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct EssPower {
    pub bus: usize,
    /// Charging positive.
    pub p_mw: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BusVoltage {
    pub bus: usize,
    pub vm_pu: f64,
}

/// `ess` holds (external bus, Pmax MW) pairs; prices in £/MWh, limits in p.u.
pub fn single_period_opf(net: &Network, inj: &Injections, ess: &[(usize, f64)], c_e: f64, c_r: f64, vmin: f64, vmax: f64) -> Result<OpfReport> {
    let start = Instant::now();
    if let Some(&(bus, p)) = ess.iter().find(|&&(_, p)| !(p.is_finite() && p >= 0.0)) {
        return Err(SolverError::Ess { which: format!("at bus {bus}"), msg: format!("PMAX must be a finite non-negative MW value, got {p}") });
    }
    let buses: Vec<usize> = ess.iter().map(|&(b, _)| b).collect();
    let hi: Vec<f64> = ess.iter().map(|&(_, p)| p).collect();
    let lo: Vec<f64> = hi.iter().map(|p| -p).collect();
    let mut sd = SafeDispatch::new(net, &buses, vmin, vmax)?;
    let d = sd.solve(&HourInput { injections: inj, ess_lo_mw: &lo, ess_hi_mw: &hi, c_e, c_r }, Objective::Cost)?;
    Ok(OpfReport {
        status: d.status,
        objective: d.cost_per_h,
        ess_mw: buses.iter().zip(&d.p_ess_mw).map(|(&bus, &p_mw)| EssPower { bus, p_mw }).collect(),
        slack_p_mw: d.slack_p_mw,
        buses: net.buses.iter().zip(&d.vm_pu).map(|(b, &vm_pu)| BusVoltage { bus: b.id, vm_pu }).collect(),
        relaxation_gap: d.relaxation_gap,
        solve_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}
