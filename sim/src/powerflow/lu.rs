//! Sparse LU (faer) on a fixed pattern. The symbolic analysis, an approximate-minimum-degree
//! ordering of the (structurally symmetric) pattern, is done once per network; each Newton
//! iteration runs faer's left-looking simplicial LU (Gilbert–Peierls with partial pivoting, as
//! KLU) in reused storage.
//!
//! Why not faer's `SymbolicLu`: its COLAMD column ordering ignores the symmetric structure, and
//! on lv_schutterwald's Jacobian it left ~3× the flops of AMD (measured, 2 ms vs 0.6 ms an
//! iteration).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::lu::simplicial::{factorize_simplicial_numeric_lu, factorize_simplicial_numeric_lu_scratch, solve_in_place_scratch, SimplicialLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

pub(crate) struct SparseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Fill-reducing column order (AMD) and its inverse; an error if the analysis failed.
    col_perm: Result<(Vec<usize>, Vec<usize>), String>,
    row_perm: Vec<usize>,
    row_perm_inv: Vec<usize>,
    lu: SimplicialLu<usize, f64>,
    factored: bool,
    mem: MemBuffer,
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
        let req = StackReq::any_of(&[factorize_simplicial_numeric_lu_scratch::<usize, f64>(n, n), solve_in_place_scratch::<usize, f64>(n, 1, Par::Seq)]);
        SparseLu { n, col_ptr, row_idx, col_perm, row_perm: vec![0; n], row_perm_inv: vec![0; n], lu: SimplicialLu::new(), factored: false, mem: MemBuffer::new(req) }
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

    /// Numeric factorisation, kept for [`Self::solve_factored`].
    pub(crate) fn factor(&mut self, values: &[f64]) -> Result<(), String> {
        self.factored = false;
        let (fwd, inv) = self.col_perm.as_ref().map_err(|e| e.clone())?;
        let col_perm = PermRef::new_checked(fwd, inv, self.n);
        let pattern = SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(pattern, values);
        factorize_simplicial_numeric_lu(&mut self.row_perm, &mut self.row_perm_inv, &mut self.lu, a, col_perm, MemStack::new(&mut self.mem))
            .map_err(|e| format!("singular matrix ({e:?})"))?;
        self.factored = true;
        Ok(())
    }

    pub(crate) fn is_factored(&self) -> bool {
        self.factored
    }

    /// Solves with the last factorisation.
    pub(crate) fn solve_factored(&mut self, rhs: &mut [f64]) -> Result<(), String> {
        let (fwd, inv) = self.col_perm.as_ref().map_err(|e| e.clone())?;
        if !self.factored {
            return Err("no factorisation".into());
        }
        let col_perm = PermRef::new_checked(fwd, inv, self.n);
        let row_perm = PermRef::new_checked(&self.row_perm, &self.row_perm_inv, self.n);
        self.lu.solve_in_place_with_conj(row_perm, col_perm, Conj::No, MatMut::from_column_major_slice_mut(rhs, self.n, 1), Par::Seq, MemStack::new(&mut self.mem));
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
