//! Sparse LU (faer) on a fixed pattern. The symbolic analysis, an approximate-minimum-degree
//! ordering of the (structurally symmetric) pattern, is done once per network. The first
//! factorisation runs faer's left-looking simplicial LU (Gilbert–Peierls with partial pivoting,
//! as KLU); later ones are refactorisations, as KLU's `klu_refactor`: the same pivot order and
//! the same patterns of L and U, only the values computed again, with no depth-first search and
//! no pivot search. A pivot that has become small (below [`REFACTOR_PIVOT_TOLERANCE`] of its
//! column) sends that factorisation back to faer's, with pivoting.
//!
//! Why not faer's `SymbolicLu`: its COLAMD column ordering ignores the symmetric structure, and
//! on lv_schutterwald's Jacobian it left ~3× the flops of AMD (measured, 2 ms vs 0.6 ms an
//! iteration).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::lu::simplicial::{factorize_simplicial_numeric_lu, factorize_simplicial_numeric_lu_scratch, SimplicialLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};

/// A refactorisation keeps the old pivot order while each pivot is at least this fraction of the
/// largest entry it would have been chosen among (threshold partial pivoting).
pub(crate) const REFACTOR_PIVOT_TOLERANCE: f64 = 1e-3;

pub(crate) struct SparseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Fill-reducing column order (AMD) and its inverse; an error if the analysis failed.
    col_perm: Result<(Vec<usize>, Vec<usize>), String>,
    row_perm: Vec<usize>,
    row_perm_inv: Vec<usize>,
    lu: SimplicialLu<usize, f64>,
    /// The factors in pivot order, the refactorisation's and the solves' own copy: L unit lower
    /// (its unit diagonal first in each column), U upper (its diagonal last, the others in an
    /// order that respects L's dependencies).
    l: Factor,
    u: Factor,
    /// Dense work column, zero between uses.
    work: Vec<f64>,
    factored: bool,
    /// Factorisations by faer (with pivoting) and refactorisations, for the tests to tell them apart.
    pub(crate) counts: (usize, usize),
    mem: MemBuffer,
}

#[derive(Default)]
struct Factor {
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    val: Vec<f64>,
}

impl Factor {
    fn copy_from(&mut self, m: faer::sparse::SparseColMatRef<'_, usize, f64>) {
        let (sym, val) = (m.symbolic(), m.val());
        self.col_ptr.clear();
        self.col_ptr.extend_from_slice(sym.col_ptr());
        self.row_idx.clear();
        self.row_idx.extend_from_slice(sym.row_idx());
        self.val.clear();
        self.val.extend_from_slice(val);
    }

    fn col(&self, j: usize) -> std::ops::Range<usize> {
        self.col_ptr[j]..self.col_ptr[j + 1]
    }
}

impl SparseLu {
    /// `col_ptr`/`row_idx`: the matrix's pattern in compressed columns, rows sorted.
    pub(crate) fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Self {
        let nnz = row_idx.len();
        let col_perm = {
            let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
            let (mut fwd, mut inv) = (vec![0usize; n], vec![0usize; n]);
            let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, nnz));
            amd::order(&mut fwd, &mut inv, pattern, amd::Control::default(), MemStack::new(&mut mem)).map(|_| (fwd, inv)).map_err(|e| format!("ordering failed: {e:?}"))
        };
        // Only faer's factorisation needs scratch: the solves run on the kept factors.
        let req = factorize_simplicial_numeric_lu_scratch::<usize, f64>(n, n);
        SparseLu {
            n,
            col_ptr,
            row_idx,
            col_perm,
            row_perm: vec![0; n],
            row_perm_inv: vec![0; n],
            lu: SimplicialLu::new(),
            l: Factor::default(),
            u: Factor::default(),
            work: vec![0.0; n],
            factored: false,
            counts: (0, 0),
            mem: MemBuffer::new(req),
        }
    }

    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Factorises the matrix with these values (in pattern order) and overwrites `rhs` with the
    /// solution. An error when a pivot is zero or the solution is not finite.
    pub(crate) fn solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), String> {
        self.factor(values)?;
        self.solve_factored(rhs)
    }

    /// Numeric factorisation, kept for [`Self::solve_factored`]: a refactorisation on the last
    /// pivot order when there is one and its pivots hold, else faer's with pivoting.
    pub(crate) fn factor(&mut self, values: &[f64]) -> Result<(), String> {
        let had = self.factored;
        self.factored = false;
        if had && self.refactor(values) {
            self.counts.1 += 1;
            self.factored = true;
            return Ok(());
        }
        let (fwd, inv) = self.col_perm.as_ref().map_err(|e| e.clone())?;
        let col_perm = PermRef::new_checked(fwd, inv, self.n);
        let pattern = SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(pattern, values);
        factorize_simplicial_numeric_lu(&mut self.row_perm, &mut self.row_perm_inv, &mut self.lu, a, col_perm, MemStack::new(&mut self.mem))
            .map_err(|e| format!("singular matrix ({e:?})"))?;
        self.l.copy_from(self.lu.l_factor_unsorted());
        self.u.copy_from(self.lu.u_factor_unsorted());
        self.counts.0 += 1;
        self.factored = true;
        Ok(())
    }

    /// Left-looking LU on the kept pivot order and patterns: column j of A, in pivot order, less
    /// L(:, k)·U(k, j) for each k of U's pattern above the diagonal (in the order it was found,
    /// which respects L's dependencies), then divided by the pivot. `false`, with the work
    /// column cleared, when a pivot falls below the tolerance or is not finite.
    fn refactor(&mut self, values: &[f64]) -> bool {
        let Ok((col_perm, _)) = &self.col_perm else { return false };
        let (l, u, x) = (&mut self.l, &mut self.u, &mut self.work);
        for j in 0..self.n {
            let pj = col_perm[j];
            for p in self.col_ptr[pj]..self.col_ptr[pj + 1] {
                x[self.row_perm_inv[self.row_idx[p]]] += values[p];
            }
            let (ucol, lcol) = (u.col(j), l.col(j));
            for p in ucol.start..ucol.end - 1 {
                let k = u.row_idx[p];
                let ukj = x[k];
                u.val[p] = ukj;
                x[k] = 0.0;
                // L's first entry in a column is its unit diagonal.
                for q in l.col_ptr[k] + 1..l.col_ptr[k + 1] {
                    x[l.row_idx[q]] -= l.val[q] * ukj;
                }
            }
            let pivot = x[j];
            x[j] = 0.0;
            let largest = l.row_idx[lcol.start + 1..lcol.end].iter().fold(pivot.abs(), |m, &i| m.max(x[i].abs()));
            if !(pivot.is_finite() && pivot.abs() >= REFACTOR_PIVOT_TOLERANCE * largest && pivot != 0.0) {
                for &i in &l.row_idx[lcol.start + 1..lcol.end] {
                    x[i] = 0.0;
                }
                return false;
            }
            u.val[ucol.end - 1] = pivot;
            for q in lcol.start + 1..lcol.end {
                let i = l.row_idx[q];
                l.val[q] = x[i] / pivot;
                x[i] = 0.0;
            }
        }
        true
    }

    pub(crate) fn is_factored(&self) -> bool {
        self.factored
    }

    /// Solves with the last factorisation: rows into pivot order, L, U, columns back.
    pub(crate) fn solve_factored(&mut self, rhs: &mut [f64]) -> Result<(), String> {
        let (fwd, _) = self.col_perm.as_ref().map_err(|e| e.clone())?;
        if !self.factored {
            return Err("no factorisation".into());
        }
        let (l, u, y) = (&self.l, &self.u, &mut self.work);
        for (p, &r) in self.row_perm.iter().enumerate() {
            y[p] = rhs[r];
        }
        for k in 0..self.n {
            let yk = y[k];
            for q in l.col_ptr[k] + 1..l.col_ptr[k + 1] {
                y[l.row_idx[q]] -= l.val[q] * yk;
            }
        }
        for j in (0..self.n).rev() {
            let col = u.col(j);
            let yj = y[j] / u.val[col.end - 1];
            y[j] = yj;
            for p in col.start..col.end - 1 {
                y[u.row_idx[p]] -= u.val[p] * yj;
            }
        }
        for (j, &c) in fwd.iter().enumerate() {
            rhs[c] = y[j];
            y[j] = 0.0;
        }
        if rhs.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err("singular matrix (non-finite solution)".into())
        }
    }
}

/// Compressed columns from (row, column) pairs: (col_ptr, row_idx, and for each input pair its
/// position in the value array). Duplicates share a position.
pub(crate) fn compress(n: usize, entries: &[(usize, usize)]) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..entries.len()).collect();
    order.sort_by_key(|&k| (entries[k].1, entries[k].0));
    let mut col_ptr = vec![0; n + 1];
    let mut row_idx = Vec::with_capacity(entries.len());
    let mut pos = vec![0; entries.len()];
    let mut last = (usize::MAX, usize::MAX);
    for k in order {
        let (r, c) = entries[k];
        if (r, c) != last {
            row_idx.push(r);
            col_ptr[c + 1] = row_idx.len();
            last = (r, c);
        }
        pos[k] = row_idx.len() - 1;
    }
    for c in 0..n {
        col_ptr[c + 1] = col_ptr[c + 1].max(col_ptr[c]);
    }
    (col_ptr, row_idx, pos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A nonsymmetric, diagonally dominant matrix on a 2-D grid's pattern (each node coupled to
    /// its four neighbours), its values from `seed`.
    fn grid(side: usize, seed: u64) -> (usize, Vec<usize>, Vec<usize>, Vec<f64>) {
        let n = side * side;
        let mut entries = Vec::new();
        for r in 0..side {
            for c in 0..side {
                let i = r * side + c;
                entries.push((i, i));
                if c + 1 < side {
                    entries.extend([(i, i + 1), (i + 1, i)]);
                }
                if r + 1 < side {
                    entries.extend([(i, i + side), (i + side, i)]);
                }
            }
        }
        let (col_ptr, row_idx, _) = compress(n, &entries);
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut values = vec![0.0; row_idx.len()];
        for c in 0..n {
            for p in col_ptr[c]..col_ptr[c + 1] {
                values[p] = if row_idx[p] == c { 5.0 + next() } else { next() - 0.5 };
            }
        }
        (n, col_ptr, row_idx, values)
    }

    /// max |A x − b|, by the matrix itself.
    fn residual(col_ptr: &[usize], row_idx: &[usize], values: &[f64], x: &[f64], b: &[f64]) -> f64 {
        let mut ax = vec![0.0; b.len()];
        for c in 0..x.len() {
            for p in col_ptr[c]..col_ptr[c + 1] {
                ax[row_idx[p]] += values[p] * x[c];
            }
        }
        ax.iter().zip(b).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    }

    /// New values on the kept pivot order solve the new matrix: the residual is at rounding level,
    /// and a refactorisation, not a new factorisation, did it.
    #[test]
    fn a_refactorisation_solves_the_new_values() {
        let (n, col_ptr, row_idx, first) = grid(12, 1);
        let (_, _, _, second) = grid(12, 2);
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut lu = SparseLu::new(n, col_ptr.clone(), row_idx.clone());
        for (values, counts) in [(&first, (1, 0)), (&second, (1, 1))] {
            let mut x = b.clone();
            lu.solve(values, &mut x).unwrap();
            assert_eq!(lu.counts, counts);
            let r = residual(&col_ptr, &row_idx, values, &x, &b);
            assert!(r < 1e-12, "residual {r:e}");
        }
    }

    /// A pivot that vanishes under the new values is not divided by: the matrix is factorised
    /// again with pivoting and still solved.
    #[test]
    fn a_vanished_pivot_is_pivoted_again() {
        let (n, col_ptr, row_idx, first) = grid(6, 3);
        let b = vec![1.0; n];
        let mut lu = SparseLu::new(n, col_ptr.clone(), row_idx.clone());
        lu.factor(&first).unwrap();
        // The first pivot (the diagonal of the column AMD put first) becomes zero.
        let first_col = lu.col_perm.as_ref().unwrap().0[0];
        let mut weak = first.clone();
        weak[(col_ptr[first_col]..col_ptr[first_col + 1]).find(|&p| row_idx[p] == first_col).unwrap()] = 0.0;
        let mut x = b.clone();
        lu.solve(&weak, &mut x).unwrap();
        assert_eq!(lu.counts, (2, 0), "the refactorisation gave up and pivoting took over");
        let r = residual(&col_ptr, &row_idx, &weak, &x, &b);
        assert!(r < 1e-12, "residual {r:e}");
    }
}
