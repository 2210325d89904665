//! Sparse LU (faer) on a fixed pattern: the symbolic analysis (fill-reducing ordering,
//! elimination structure) once per network, the numeric factorisation in reused storage at every
//! Newton iteration.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

pub(crate) struct SparseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: Result<SymbolicLu<usize>, String>,
    numeric: NumericLu<usize, f64>,
    mem: MemBuffer,
}

impl SparseLu {
    /// `col_ptr`/`row_idx`: the matrix's pattern in compressed columns, rows sorted.
    pub(crate) fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Self {
        let symbolic = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_lu(symbolic, Default::default()).map_err(|e| format!("symbolic LU analysis failed: {e:?}"));
        let req = match &symbolic {
            Ok(s) => s.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()).or(s.solve_in_place_scratch::<f64>(1, Par::Seq)),
            Err(_) => faer::dyn_stack::StackReq::empty(),
        };
        SparseLu { n, col_ptr, row_idx, symbolic, numeric: NumericLu::new(), mem: MemBuffer::new(req) }
    }

    pub(crate) fn pattern(&self) -> (&[usize], &[usize]) {
        (&self.col_ptr, &self.row_idx)
    }

    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Factorises the matrix with these values (in pattern order) and overwrites `rhs` with the
    /// solution. An error when a pivot is zero or the solution is not finite.
    pub(crate) fn solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), String> {
        let symbolic = self.symbolic.as_ref().map_err(|e| e.clone())?;
        let pattern = SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(pattern, values);
        let stack = MemStack::new(&mut self.mem);
        let lu = symbolic.factorize_numeric_lu(&mut self.numeric, a, Par::Seq, stack, Default::default()).map_err(|e| format!("singular matrix ({e:?})"))?;
        let stack = MemStack::new(&mut self.mem);
        lu.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(rhs, self.n, 1), Par::Seq, stack);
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
