//! Backward/forward current sweep for radial feeders: O(buses) per iteration, no matrices.
//!
//! Each iteration takes the bus currents at the present voltages, sums them up the tree
//! (backward), and drops the voltages down it (forward). KCL and KVL then hold exactly, so the
//! only residual is S − V·conj(I) at each bus: that is the power mismatch we test.

use super::{Injections, PowerFlowSolver, Solution, SWEEP_MAX_IT, TOLERANCE_PU};

/// The sweep converges linearly, so a state at mismatch 1e-9 can still be ~1e-9 p.u. away in
/// voltage; one decade more (one or two cheap iterations) makes it agree with Newton's
/// quadratically converged answer to 1e-9 p.u. as well.
const SWEEP_TOLERANCE_PU: f64 = TOLERANCE_PU / 10.0;
use crate::error::{Result, SimError};
use crate::network::Network;
use num_complex::Complex64;

pub struct RadialSweep {
    slack: usize,
    /// Slack voltage: set-point and reference angle.
    v_slack: Complex64,
    base: f64,
    /// Non-slack buses in breadth-first order, and each one's parent.
    order: Vec<usize>,
    parent: Vec<usize>,
    /// Series impedance of the branch to the parent, p.u.
    z: Vec<Complex64>,
    /// Shunt admittance at each bus: bus shunt plus half the charging of adjacent lines.
    ysh: Vec<Complex64>,
    v: Vec<Complex64>,
    i_inj: Vec<Complex64>,
    j: Vec<Complex64>,
    s: Vec<Complex64>,
}

impl RadialSweep {
    pub fn new(net: &Network) -> Result<Self> {
        let rad = net.require_radial().map_err(|e| SimError::PowerFlow { method: "sweep", msg: e.to_string() })?;
        let n = net.n_bus();
        let mut z = vec![Complex64::new(0.0, 0.0); n];
        let mut ysh: Vec<Complex64> = net.buses.iter().map(|b| Complex64::new(b.gs_mw, b.bs_mvar) / net.base_mva).collect();
        for (i, &k) in rad.parent_branch.iter().enumerate() {
            if k == usize::MAX {
                continue;
            }
            let br = &net.branches[k];
            if br.tap != 1.0 || br.shift_rad != 0.0 {
                return Err(SimError::PowerFlow { method: "sweep", msg: "branches with transformers (tap or shift) are not supported; use the Newton solver".into() });
            }
            z[i] = br.z();
            let half = Complex64::new(0.0, br.b_pu / 2.0);
            ysh[br.from] += half;
            ysh[br.to] += half;
        }
        Ok(RadialSweep {
            slack: net.slack,
            v_slack: Complex64::from_polar(net.slack_vm, net.buses[net.slack].va_rad),
            base: net.base_mva,
            order: rad.order[1..].to_vec(),
            parent: rad.parent.clone(),
            z,
            ysh,
            v: vec![Complex64::new(0.0, 0.0); n],
            i_inj: vec![Complex64::new(0.0, 0.0); n],
            j: vec![Complex64::new(0.0, 0.0); n],
            s: vec![Complex64::new(0.0, 0.0); n],
        })
    }

    /// Largest |ΔP|, |ΔQ| at the current voltages for the currents last swept.
    fn mismatch(&self) -> f64 {
        let mut worst: f64 = 0.0;
        for &i in &self.order {
            let d = self.s[i] - self.ysh[i].conj() * self.v[i].norm_sqr() - self.v[i] * self.i_inj[i].conj();
            worst = worst.max(d.re.abs()).max(d.im.abs());
        }
        worst
    }
}

impl RadialSweep {
    /// Sweeps starting from `prev`'s voltages (the previous hour of a series, say).
    pub fn solve_from(&mut self, inj: &Injections, prev: &Solution, out: &mut Solution) -> Result<()> {
        if prev.vm_pu.len() != self.v.len() || prev.va_rad.len() != self.v.len() {
            return Err(SimError::PowerFlow { method: "sweep", msg: format!("warm start has {} buses, the network {}", prev.vm_pu.len(), self.v.len()) });
        }
        for i in 0..self.v.len() {
            self.s[i] = Complex64::new(inj.p_mw[i], inj.q_mvar[i]) / self.base;
            self.v[i] = Complex64::from_polar(prev.vm_pu[i], prev.va_rad[i]);
        }
        self.v[self.slack] = self.v_slack;
        self.sweep(out, "previous solution")
    }
}

impl PowerFlowSolver for RadialSweep {
    fn solve_into(&mut self, inj: &Injections, out: &mut Solution) -> Result<()> {
        let v0 = self.v_slack;
        for i in 0..self.v.len() {
            self.s[i] = Complex64::new(inj.p_mw[i], inj.q_mvar[i]) / self.base;
            self.v[i] = v0;
        }
        self.sweep(out, "slack")
    }
}

impl RadialSweep {
    fn sweep(&mut self, out: &mut Solution, start: &'static str) -> Result<()> {
        let v0 = self.v_slack;
        let mut it = 0;
        let worst = loop {
            if it == SWEEP_MAX_IT {
                return Err(SimError::NotConverged { method: "sweep", iterations: it, mismatch: self.mismatch() });
            }
            it += 1;
            for &i in &self.order {
                self.i_inj[i] = (self.s[i] / self.v[i]).conj() - self.ysh[i] * self.v[i];
                self.j[i] = -self.i_inj[i];
            }
            self.j[self.slack] = Complex64::new(0.0, 0.0);
            for &i in self.order.iter().rev() {
                let ji = self.j[i];
                self.j[self.parent[i]] += ji;
            }
            for &i in &self.order {
                self.v[i] = self.v[self.parent[i]] - self.z[i] * self.j[i];
            }
            let worst = self.mismatch();
            if !worst.is_finite() || worst > 1e6 {
                return Err(SimError::NotConverged { method: "sweep", iterations: it, mismatch: worst });
            }
            if worst < SWEEP_TOLERANCE_PU {
                break worst;
            }
        };
        out.vm_pu.clear();
        out.va_rad.clear();
        out.vm_pu.extend(self.v.iter().map(|x| x.norm()));
        out.va_rad.extend(self.v.iter().map(|x| x.arg()));
        out.iterations = it;
        out.mismatch_pu = worst;
        out.start = start;
        out.start_note = None;
        let s = self.slack;
        // j[slack] now holds the current leaving the substation into the feeder.
        let s_slack = v0 * self.j[s].conj() + self.ysh[s].conj() * v0.norm_sqr() - self.s[s];
        out.slack_p_mw = s_slack.re * self.base;
        out.slack_q_mvar = s_slack.im * self.base;
        out.source_q_mvar.clear();
        out.source_q_mvar.push(out.slack_q_mvar);
        out.loss_mw = self.order.iter().map(|&i| self.z[i].re * self.j[i].norm_sqr()).sum::<f64>() * self.base;
        Ok(())
    }
}
