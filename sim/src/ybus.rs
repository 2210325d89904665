//! The bus admittance matrix (MATPOWER's `makeYbus`), dense: it serves the reference
//! Newton–Raphson solver, whose job is generality, not speed.

use crate::network::{Branch, Network};
use nalgebra::DMatrix;
use num_complex::Complex64;

/// Two-port admittances of a branch: (Yff, Yft, Ytf, Ytt), pi model with an ideal transformer at
/// the from end.
pub fn branch_admittance(br: &Branch) -> (Complex64, Complex64, Complex64, Complex64) {
    let ys = 1.0 / br.z();
    let ytt = ys + Complex64::new(0.0, br.b_pu / 2.0);
    let tap = Complex64::from_polar(br.tap, br.shift_rad);
    let yff = ytt / (br.tap * br.tap);
    let yft = -ys / tap.conj();
    let ytf = -ys / tap;
    (yff, yft, ytf, ytt)
}

pub fn ybus(net: &Network) -> DMatrix<Complex64> {
    let n = net.n_bus();
    let mut y = DMatrix::from_element(n, n, Complex64::new(0.0, 0.0));
    for br in net.branches.iter().filter(|b| b.in_service) {
        let (yff, yft, ytf, ytt) = branch_admittance(br);
        y[(br.from, br.from)] += yff;
        y[(br.from, br.to)] += yft;
        y[(br.to, br.from)] += ytf;
        y[(br.to, br.to)] += ytt;
    }
    for (i, b) in net.buses.iter().enumerate() {
        y[(i, i)] += Complex64::new(b.gs_mw, b.bs_mvar) / net.base_mva;
    }
    y
}
