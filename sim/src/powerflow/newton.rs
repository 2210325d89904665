//! Polar Newton–Raphson on the bus admittance matrix, following PYPOWER's `newtonpf`.

use super::{Injections, PowerFlowSolver, Solution, NEWTON_MAX_IT, TOLERANCE_PU};
use crate::error::{Result, SimError};
use crate::network::{BusKind, Network};
use crate::ybus::ybus;
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;

pub struct NewtonRaphson<'a> {
    net: &'a Network,
    y: DMatrix<Complex64>,
    /// Non-slack buses: every bus is PQ in the supported feeders.
    pq: Vec<usize>,
}

impl<'a> NewtonRaphson<'a> {
    pub fn new(net: &'a Network) -> Self {
        let pq = (0..net.n_bus()).filter(|&i| net.buses[i].kind != BusKind::Slack).collect();
        NewtonRaphson { net, y: ybus(net), pq }
    }

    fn mismatch(&self, v: &DVector<Complex64>, sbus: &[Complex64]) -> (DVector<Complex64>, f64) {
        let ibus = &self.y * v;
        let mut worst: f64 = 0.0;
        for &i in &self.pq {
            let d = v[i] * ibus[i].conj() - sbus[i];
            worst = worst.max(d.re.abs()).max(d.im.abs());
        }
        (ibus, worst)
    }
}

impl PowerFlowSolver for NewtonRaphson<'_> {
    fn solve_into(&mut self, inj: &Injections, out: &mut Solution) -> Result<()> {
        let net = self.net;
        let n = net.n_bus();
        let base = net.base_mva;
        let sbus: Vec<Complex64> = (0..n).map(|i| Complex64::new(inj.p_mw[i], inj.q_mvar[i]) / base).collect();
        let mut v = DVector::from_element(n, Complex64::new(1.0, 0.0));
        v[net.slack] = Complex64::new(net.slack_vm, 0.0);
        let npq = self.pq.len();
        let mut pos = vec![usize::MAX; n];
        for (k, &i) in self.pq.iter().enumerate() {
            pos[i] = k;
        }
        let (mut ibus, mut worst) = self.mismatch(&v, &sbus);
        let mut it = 0;
        while worst >= TOLERANCE_PU {
            if it == NEWTON_MAX_IT || !worst.is_finite() {
                return Err(SimError::NotConverged { method: "newton", iterations: it, mismatch: worst });
            }
            it += 1;
            // dS/dVa = j diag(V) conj(diag(I) - Y diag(V)); dS/dVm = diag(V) conj(Y diag(V/|V|)) + conj(diag(I)) diag(V/|V|)
            let mut jac = DMatrix::<f64>::zeros(2 * npq, 2 * npq);
            let mut rhs = DVector::<f64>::zeros(2 * npq);
            for (r, &i) in self.pq.iter().enumerate() {
                let d = v[i] * ibus[i].conj() - sbus[i];
                rhs[r] = -d.re;
                rhs[npq + r] = -d.im;
                for j in 0..n {
                    let (c, yij) = (pos[j], self.y[(i, j)]);
                    if c == usize::MAX || (i != j && yij == Complex64::new(0.0, 0.0)) {
                        continue;
                    }
                    let vn = v[j] / v[j].norm();
                    let mut dva = Complex64::i() * v[i] * (-(yij * v[j])).conj();
                    let mut dvm = v[i] * (yij * vn).conj();
                    if i == j {
                        dva += Complex64::i() * v[i] * ibus[i].conj();
                        dvm += ibus[i].conj() * vn;
                    }
                    jac[(r, c)] = dva.re;
                    jac[(r, npq + c)] = dvm.re;
                    jac[(npq + r, c)] = dva.im;
                    jac[(npq + r, npq + c)] = dvm.im;
                }
            }
            let dx = jac.lu().solve(&rhs).ok_or(SimError::PowerFlow { method: "newton", msg: "singular Jacobian".into() })?;
            for (k, &i) in self.pq.iter().enumerate() {
                let vm = v[i].norm() + dx[npq + k];
                let va = v[i].arg() + dx[k];
                v[i] = Complex64::from_polar(vm, va);
            }
            (ibus, worst) = self.mismatch(&v, &sbus);
        }
        out.vm_pu.clear();
        out.va_rad.clear();
        out.vm_pu.extend(v.iter().map(|x| x.norm()));
        out.va_rad.extend(v.iter().map(|x| x.arg()));
        out.iterations = it;
        out.mismatch_pu = worst;
        let s = net.slack;
        let s_slack = v[s] * ibus[s].conj() - sbus[s];
        out.slack_p_mw = s_slack.re * base;
        out.slack_q_mvar = s_slack.im * base;
        out.loss_mw = net
            .branches
            .iter()
            .filter(|b| b.in_service)
            .map(|br| {
                let tap = Complex64::from_polar(br.tap, br.shift_rad);
                let i_series = (v[br.from] / tap - v[br.to]) / br.z();
                br.r_pu * i_series.norm_sqr()
            })
            .sum::<f64>()
            * base;
        Ok(())
    }
}
