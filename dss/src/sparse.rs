//! Sparse complex LU for the nodal admittance matrix: minimum-degree ordering
//! on the (structurally symmetric) pattern, a symbolic pass that records the
//! elimination as a flat list of operations, and a numeric pass that replays
//! it. Feeders are nearly radial, so fill-in is small and a refactorisation
//! after a tap change costs about as much as one solve.

use num_complex::Complex64 as C;
use std::collections::BTreeSet;

#[derive(Debug, Clone)]
pub struct SparseLu {
    n: usize,
    /// new index -> original index
    perm: Vec<usize>,
    /// original index -> new index
    iperm: Vec<usize>,
    row_start: Vec<usize>,
    diag: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<C>,
    /// (target, l, u): vals[target] -= vals[l] * vals[u]
    updates: Vec<(u32, u32, u32)>,
    /// per pivot k: range into `divs` of positions a_ik to divide by a_kk
    div_ranges: Vec<(u32, u32)>,
    divs: Vec<u32>,
    upd_ranges: Vec<(u32, u32)>,
    work: Vec<C>,
}

impl SparseLu {
    /// Pattern from the list of off-diagonal (i, j) pairs, i != j.
    pub fn symbolic(n: usize, edges: &[(usize, usize)]) -> SparseLu {
        let mut adj: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); n];
        for &(i, j) in edges {
            if i != j {
                adj[i].insert(j);
                adj[j].insert(i);
            }
        }
        // Minimum degree on the elimination graph.
        let mut eliminated = vec![false; n];
        let mut perm = Vec::with_capacity(n);
        let mut structs: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut g = adj.clone();
        for _ in 0..n {
            let v = (0..n).filter(|&v| !eliminated[v]).min_by_key(|&v| (g[v].len(), v)).unwrap();
            let nb: Vec<usize> = g[v].iter().copied().collect();
            for &a in &nb {
                g[a].remove(&v);
                for &b in &nb {
                    if a != b {
                        g[a].insert(b);
                    }
                }
            }
            structs[v] = nb;
            g[v].clear();
            eliminated[v] = true;
            perm.push(v);
        }
        let mut iperm = vec![0; n];
        for (k, &v) in perm.iter().enumerate() {
            iperm[v] = k;
        }
        // Filled pattern in new numbering: row k holds struct(k) in both triangles.
        let mut rows: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); n];
        for k in 0..n {
            rows[k].insert(k);
            for &u in &structs[perm[k]] {
                let j = iperm[u];
                rows[k].insert(j);
                rows[j].insert(k);
            }
        }
        let mut row_start = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut diag = vec![0; n];
        for (k, r) in rows.iter().enumerate() {
            row_start.push(cols.len());
            for &j in r {
                if j == k {
                    diag[k] = cols.len();
                }
                cols.push(j);
            }
        }
        row_start.push(cols.len());
        let pos = |i: usize, j: usize, cols: &[usize], row_start: &[usize]| -> usize {
            let r = &cols[row_start[i]..row_start[i + 1]];
            row_start[i] + r.binary_search(&j).expect("filled pattern")
        };
        let mut updates = Vec::new();
        let mut div_ranges = Vec::with_capacity(n);
        let mut divs = Vec::new();
        let mut upd_ranges = Vec::with_capacity(n);
        for k in 0..n {
            let upper: Vec<usize> = cols[diag[k] + 1..row_start[k + 1]].to_vec();
            let d0 = divs.len() as u32;
            for &i in &upper {
                divs.push(pos(i, k, &cols, &row_start) as u32);
            }
            div_ranges.push((d0, divs.len() as u32));
            let u0 = updates.len() as u32;
            for &i in &upper {
                let l = pos(i, k, &cols, &row_start) as u32;
                for &j in &upper {
                    let t = pos(i, j, &cols, &row_start) as u32;
                    let u = pos(k, j, &cols, &row_start) as u32;
                    updates.push((t, l, u));
                }
            }
            upd_ranges.push((u0, updates.len() as u32));
        }
        let nnz = cols.len();
        SparseLu { n, perm, iperm, row_start, diag, cols, vals: vec![C::new(0.0, 0.0); nnz], updates, div_ranges, divs, upd_ranges, work: vec![C::new(0.0, 0.0); n] }
    }

    pub fn n(&self) -> usize {
        self.n
    }

    pub fn nnz(&self) -> usize {
        self.cols.len()
    }

    /// Storage slot of original entry (i, j); must be in the pattern.
    pub fn slot(&self, i: usize, j: usize) -> usize {
        let (a, b) = (self.iperm[i], self.iperm[j]);
        let r = &self.cols[self.row_start[a]..self.row_start[a + 1]];
        self.row_start[a] + r.binary_search(&b).expect("entry outside the pattern")
    }

    /// Factorises values given per slot (as `slot` numbers them).
    pub fn factor(&mut self, values: &[C]) -> Result<(), usize> {
        self.vals.copy_from_slice(values);
        for k in 0..self.n {
            let pivot = self.vals[self.diag[k]];
            if !(pivot.norm() > 1e-300) || !pivot.re.is_finite() {
                return Err(self.perm[k]);
            }
            let inv = 1.0 / pivot;
            let (d0, d1) = self.div_ranges[k];
            for &p in &self.divs[d0 as usize..d1 as usize] {
                self.vals[p as usize] *= inv;
            }
            let (u0, u1) = self.upd_ranges[k];
            for &(t, l, u) in &self.updates[u0 as usize..u1 as usize] {
                let d = self.vals[l as usize] * self.vals[u as usize];
                self.vals[t as usize] -= d;
            }
        }
        Ok(())
    }

    /// Solves A x = b in place (original numbering).
    pub fn solve(&mut self, b: &mut [C]) {
        let n = self.n;
        let y = &mut self.work;
        for k in 0..n {
            y[k] = b[self.perm[k]];
        }
        for i in 0..n {
            let mut s = y[i];
            for p in self.row_start[i]..self.diag[i] {
                s -= self.vals[p] * y[self.cols[p]];
            }
            y[i] = s;
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for p in self.diag[i] + 1..self.row_start[i + 1] {
                s -= self.vals[p] * y[self.cols[p]];
            }
            y[i] = s / self.vals[self.diag[i]];
        }
        for k in 0..n {
            b[self.perm[k]] = y[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_small_unsymmetric_system() {
        // 4x4 with a loop so that fill-in happens.
        let n = 4;
        let a = [
            [C::new(4.0, 1.0), C::new(-1.0, 0.0), C::new(0.0, 0.0), C::new(-1.0, 0.5)],
            [C::new(-1.0, 0.2), C::new(5.0, -1.0), C::new(-2.0, 0.0), C::new(0.0, 0.0)],
            [C::new(0.0, 0.0), C::new(-2.0, 0.1), C::new(6.0, 2.0), C::new(-1.0, 0.0)],
            [C::new(-1.0, 0.0), C::new(0.0, 0.0), C::new(-1.5, 0.0), C::new(3.0, 0.0)],
        ];
        let mut edges = vec![];
        for i in 0..n {
            for j in 0..n {
                if i != j && a[i][j].norm() > 0.0 {
                    edges.push((i, j));
                }
            }
        }
        let mut lu = SparseLu::symbolic(n, &edges);
        let mut v = vec![C::new(0.0, 0.0); lu.nnz()];
        for i in 0..n {
            for j in 0..n {
                if a[i][j].norm() > 0.0 || i == j {
                    v[lu.slot(i, j)] += a[i][j];
                }
            }
        }
        lu.factor(&v).unwrap();
        let x_true = [C::new(1.0, 2.0), C::new(-0.5, 0.0), C::new(0.25, -1.0), C::new(3.0, 0.0)];
        let mut b: Vec<C> = (0..n).map(|i| (0..n).map(|j| a[i][j] * x_true[j]).sum()).collect();
        lu.solve(&mut b);
        for i in 0..n {
            assert!((b[i] - x_true[i]).norm() < 1e-12, "{i}: {} vs {}", b[i], x_true[i]);
        }
    }
}
