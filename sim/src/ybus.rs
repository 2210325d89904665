//! The bus admittance matrix (MATPOWER's `makeYbus`): dense for small studies and tests, sparse
//! (compressed rows) for the Newton solver, whose cost must follow the number of branches.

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

/// Y in compressed sparse rows, columns sorted within a row, the diagonal always stored (the
/// Jacobian needs it even where it sums to zero). The pattern is symmetric.
#[derive(Debug, Clone)]
pub struct SparseYbus {
    pub n: usize,
    pub row_ptr: Vec<usize>,
    pub col: Vec<usize>,
    pub val: Vec<Complex64>,
}

impl SparseYbus {
    /// The entries of row `i`: (column, admittance).
    pub fn row(&self, i: usize) -> impl Iterator<Item = (usize, Complex64)> + '_ {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        self.col[r.clone()].iter().copied().zip(self.val[r].iter().copied())
    }

    /// I = Y·V.
    pub fn mul_into(&self, v: &[Complex64], out: &mut [Complex64]) {
        for (i, o) in out.iter_mut().enumerate().take(self.n) {
            let mut s = Complex64::new(0.0, 0.0);
            for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                s += self.val[k] * v[self.col[k]];
            }
            *o = s;
        }
    }

    /// The entry at (i, j), zero where none is stored.
    pub fn get(&self, i: usize, j: usize) -> Complex64 {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        match self.col[r.clone()].binary_search(&j) {
            Ok(k) => self.val[r.start + k],
            Err(_) => Complex64::new(0.0, 0.0),
        }
    }
}

/// The same matrix as [`ybus`], in O(buses + branches) memory.
pub fn ybus_sparse(net: &Network) -> SparseYbus {
    let n = net.n_bus();
    let mut trip: Vec<(usize, usize, Complex64)> = (0..n).map(|i| (i, i, Complex64::new(net.buses[i].gs_mw, net.buses[i].bs_mvar) / net.base_mva)).collect();
    for br in net.branches.iter().filter(|b| b.in_service) {
        let (yff, yft, ytf, ytt) = branch_admittance(br);
        trip.extend([(br.from, br.from, yff), (br.from, br.to, yft), (br.to, br.from, ytf), (br.to, br.to, ytt)]);
    }
    trip.sort_by_key(|&(i, j, _)| (i, j));
    let mut row_ptr = vec![0; n + 1];
    let (mut col, mut val): (Vec<usize>, Vec<Complex64>) = (Vec::with_capacity(trip.len()), Vec::with_capacity(trip.len()));
    let mut last = (usize::MAX, usize::MAX);
    for (i, j, y) in trip {
        if (i, j) == last {
            *val.last_mut().unwrap() += y;
        } else {
            col.push(j);
            val.push(y);
            row_ptr[i + 1] = col.len();
            last = (i, j);
        }
    }
    for i in 0..n {
        row_ptr[i + 1] = row_ptr[i + 1].max(row_ptr[i]);
    }
    SparseYbus { n, row_ptr, col, val }
}
