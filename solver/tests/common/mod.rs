//! Shared fixtures: the shipped feeders, the paper's ESS on ieee33, the scenario's ESS on
//! case118zh, and an AC check by Newton–Raphson, a different method from the solver's own sweep.

#![allow(dead_code)] // each test binary uses its own subset

use sa2co_sim::ess::EssParams;
use sa2co_sim::powerflow::{Injections, NewtonRaphson, PowerFlowSolver, Solution};
use sa2co_sim::{data_dir, Network};

pub const VMIN: f64 = 0.95;
pub const VMAX: f64 = 1.05;

pub fn net(name: &str) -> Network {
    Network::from_file(&data_dir().join("networks").join(name)).unwrap()
}

/// Table I of the paper: buses 16/20/24/31, 150/100/100/200 kW, 600/400/400/600 kWh.
pub fn ieee33_ess() -> Vec<EssParams> {
    [(16, 0.15, 0.6), (20, 0.1, 0.4), (24, 0.1, 0.4), (31, 0.2, 0.6)].iter().enumerate().map(|(k, &(bus, p, e))| ess(k, bus, p, e)).collect()
}

/// scenarios/zh118.toml: 9 × 400 kW / 1600 kWh at the weakest buses of case118zh.
pub fn zh118_ess() -> Vec<EssParams> {
    [77, 74, 71, 111, 113, 54, 51, 108, 48].iter().enumerate().map(|(k, &bus)| ess(k, bus, 0.4, 1.6)).collect()
}

fn ess(k: usize, bus: usize, p_max_mw: f64, e_mwh: f64) -> EssParams {
    EssParams { name: format!("ESS{}", k + 1), bus, p_max_mw, e_mwh, soe_min: 0.1, soe_max: 0.9, soe_init: 0.1, eta_ch: 0.95, eta_dis: 0.95 }
}

pub fn buses(ess: &[EssParams]) -> Vec<usize> {
    ess.iter().map(|e| e.bus).collect()
}

/// Newton–Raphson power flow with ESS charging `p_mw[k]` at each ESS bus.
pub fn ac(net: &Network, base: &Injections, ess: &[EssParams], p_mw: &[f64]) -> Solution {
    let mut inj = base.clone();
    for (e, &p) in ess.iter().zip(p_mw) {
        inj.add(net.bus_index(e.bus).unwrap(), -p, 0.0);
    }
    NewtonRaphson::new(net).solve(&inj).unwrap()
}

/// Largest distance outside [VMIN, VMAX] (0 inside), computed here from the voltages.
pub fn violation(s: &Solution) -> f64 {
    s.vm_pu.iter().map(|&v| (VMIN - v).max(v - VMAX).max(0.0)).fold(0.0, f64::max)
}

/// Every combination of the ESS at their lower or upper bound.
pub fn corners(lo: &[f64], hi: &[f64]) -> Vec<Vec<f64>> {
    (0..1usize << lo.len()).map(|mask| (0..lo.len()).map(|k| if mask >> k & 1 == 1 { hi[k] } else { lo[k] }).collect()).collect()
}
