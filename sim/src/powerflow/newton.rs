//! Polar Newton–Raphson on the bus admittance matrix, following MATPOWER's `newtonpf`: angles are
//! unknown at PV and PQ buses, magnitudes at PQ buses; reference buses hold both. Several
//! reference buses (islands each with its own, or several sources on one island) are solved in
//! one system.
//!
//! Sparse throughout: Y in compressed rows, the Jacobian's pattern and each Y entry's place in it
//! fixed at construction, and faer's sparse LU with its symbolic analysis done once; an
//! iteration costs O(non-zeros), not O(buses³). Measured faster than the former dense solver
//! even on case33bw (47 µs against 176 µs a solve), so there is no dense path.
//!
//! Start: MATPOWER's, the case's Vm∠Va at every bus (generator set-points at sources). Where
//! Newton fails from it (a file without angles below a 150° transformer shift), [`Start::Auto`]
//! starts again from a DC power flow that carries the transformers' phase shifts from the
//! reference buses (pandapower's `init="dc"`) and says so in [`Solution::start_note`].
//!
//! Convergence is relative to the case. A case with a near-zero impedance (case16am has a
//! 1e-8 Ω branch, |Y| ≈ 1e9 p.u.) cannot compute its mismatch to better than the round-off of
//! the sums in Y·V, which is ≈ ε·Σ|Y_ij|·|V_j|; an absolute 1e-9 p.u. test then never passes
//! although the state has stopped moving. So Newton stops when the mismatch is below
//! [`TOLERANCE_PU`], or when the last step moved no voltage by more than [`STEP_TOL`] and the
//! mismatch is within [`ROUNDOFF_FACTOR`] round-offs of the case's largest admittance row sum.
//! Anything else after the iteration limit is an error, never an answer.

use super::lu::{compress, SparseLu};
use super::{Injections, PowerFlowSolver, Solution, NEWTON_MAX_IT, TOLERANCE_PU};
use crate::error::{Result, SimError};
use crate::network::{BusKind, Network};
use crate::ybus::{ybus_sparse, SparseYbus};
use num_complex::Complex64;

/// A step below this (p.u. of |V|, radians of angle) leaves |V| unchanged at 1e-6 p.u. by orders.
pub const STEP_TOL: f64 = 1e-11;
/// How many machine epsilons of Σ|Y_ij| the mismatch may keep once the state stops moving.
pub const ROUNDOFF_FACTOR: f64 = 1e3;

const NONE: usize = usize::MAX;

sa2co_core::choice! {
    /// Where Newton starts.
    #[derive(Default)]
    pub enum Start, "start" {
        /// MATPOWER's: the case's Vm∠Va at every bus, generator set-points at PV and reference buses.
        Case => "case" | "file",
        /// Angles of a DC power flow through the transformers' phase shifts, the case's magnitudes.
        Dc => "dc",
        /// The case's start; where Newton fails from it, the DC start.
        #[default]
        Auto => "auto",
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NewtonOptions {
    /// Iterations allowed from each start.
    pub max_iter: usize,
    pub start: Start,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions { max_iter: NEWTON_MAX_IT, start: Start::Auto }
    }
}

/// A branch's series element for its losses, r·|(V_from / tap − V_to) / z|², the divisions done once.
struct Series {
    from: usize,
    to: usize,
    inv_tap: Complex64,
    r: f64,
    y: Complex64,
}

/// The reduced DC system B'·θ = P − P_shift − G_sh over non-reference buses (MATPOWER's makeBdc).
struct DcStart {
    /// Position of each bus in the reduced system (NONE at reference buses).
    pos: Vec<usize>,
    values: Vec<f64>,
    /// −P_shift − G_sh − B'_ref·θ_ref per reduced row.
    constant: Vec<f64>,
    lu: SparseLu,
}

pub struct NewtonRaphson {
    y: SparseYbus,
    base: f64,
    file: String,
    /// The case's voltages: set-points and file angles at sources, file Vm∠Va elsewhere.
    v_case: Vec<Complex64>,
    refs: Vec<usize>,
    /// Sources in `Network::sources` order.
    sources: Vec<usize>,
    /// Unknown angles (PV and PQ buses) and magnitudes (PQ buses), and each bus's place in them.
    pvpq: Vec<usize>,
    apos: Vec<usize>,
    mpos: Vec<usize>,
    series: Vec<Series>,
    /// Mismatch accepted at round-off: ROUNDOFF_FACTOR · ε · max_i Σ_j |Y_ij|.
    roundoff_floor: f64,
    opts: NewtonOptions,
    /// For each stored Y entry, where its ∂P/∂θ, ∂P/∂|V|, ∂Q/∂θ, ∂Q/∂|V| go in `jval`.
    jpos: Vec<[usize; 4]>,
    jval: Vec<f64>,
    lu: SparseLu,
    /// Built on first use: most solves never need it.
    dc: Option<DcStart>,
    dc_branches: Vec<(usize, usize, f64, f64)>,
    gs_pu: Vec<f64>,
    /// Where Auto's case start failed on an earlier solve: later ones start from DC directly.
    case_start_failed: Option<String>,
    v: Vec<Complex64>,
    /// |V|, angle and V/|V| of `v`, kept beside it (no atan2 or hypot per Jacobian entry).
    vm: Vec<f64>,
    va: Vec<f64>,
    vn: Vec<Complex64>,
    ibus: Vec<Complex64>,
    sbus: Vec<Complex64>,
    rhs: Vec<f64>,
}

impl NewtonRaphson {
    pub fn new(net: &Network) -> Self {
        Self::with_options(net, NewtonOptions::default())
    }

    pub fn with_options(net: &Network, opts: NewtonOptions) -> Self {
        let n = net.n_bus();
        let y = ybus_sparse(net);
        let row_sum = (0..n).map(|i| y.row(i).map(|(_, x)| x.norm()).sum::<f64>()).fold(0.0, f64::max);
        let v_case: Vec<Complex64> = net.buses.iter().map(|b| Complex64::from_polar(b.vm_pu, b.va_rad)).collect();
        let pvpq: Vec<usize> = (0..n).filter(|&i| net.buses[i].kind != BusKind::Slack).collect();
        let pq: Vec<usize> = (0..n).filter(|&i| net.buses[i].kind == BusKind::Pq).collect();
        let (na, nm) = (pvpq.len(), pq.len());
        let (mut apos, mut mpos) = (vec![NONE; n], vec![NONE; n]);
        for (k, &i) in pvpq.iter().enumerate() {
            apos[i] = k;
        }
        for (k, &i) in pq.iter().enumerate() {
            mpos[i] = na + k;
        }
        // The Jacobian's pattern: each Y entry (i, j) gives up to four derivatives.
        let mut entries = Vec::with_capacity(4 * y.col.len());
        let mut owner = Vec::with_capacity(4 * y.col.len());
        for i in 0..n {
            for k in y.row_ptr[i]..y.row_ptr[i + 1] {
                let j = y.col[k];
                for (slot, (r, c)) in [(apos[i], apos[j]), (apos[i], mpos[j]), (mpos[i], apos[j]), (mpos[i], mpos[j])].into_iter().enumerate() {
                    if r != NONE && c != NONE {
                        entries.push((r, c));
                        owner.push((k, slot));
                    }
                }
            }
        }
        let dim = na + nm;
        let (col_ptr, row_idx, pos) = compress(dim, &entries);
        let mut jpos = vec![[NONE; 4]; y.col.len()];
        for (&(k, slot), &p) in owner.iter().zip(&pos) {
            jpos[k][slot] = p;
        }
        let nnz = row_idx.len();
        let series = net
            .branches
            .iter()
            .filter(|b| b.in_service)
            .map(|b| Series { from: b.from, to: b.to, inv_tap: Complex64::from_polar(b.tap, b.shift_rad).inv(), r: b.r_pu, y: b.z().inv() })
            .collect();
        let dc_branches = net
            .branches
            .iter()
            .filter(|b| b.in_service)
            .map(|b| {
                let x = if b.x_pu != 0.0 { b.x_pu } else { b.z().norm() };
                (b.from, b.to, 1.0 / (x * b.tap), b.shift_rad)
            })
            .collect();
        NewtonRaphson {
            base: net.base_mva,
            file: net.file.clone(),
            v: v_case.clone(),
            vm: vec![0.0; n],
            va: vec![0.0; n],
            vn: vec![Complex64::new(0.0, 0.0); n],
            case_start_failed: None,
            ibus: vec![Complex64::new(0.0, 0.0); n],
            sbus: vec![Complex64::new(0.0, 0.0); n],
            rhs: vec![0.0; dim],
            v_case,
            refs: net.refs.clone(),
            sources: net.sources().collect(),
            pvpq,

            apos,
            mpos,
            series,
            roundoff_floor: ROUNDOFF_FACTOR * f64::EPSILON * row_sum,
            opts,
            jpos,
            jval: vec![0.0; nnz],
            lu: SparseLu::new(dim, col_ptr, row_idx),
            dc: None,
            dc_branches,
            gs_pu: net.buses.iter().map(|b| b.gs_mw / net.base_mva).collect(),
            y,
        }
    }

    pub fn options(&self) -> NewtonOptions {
        self.opts
    }

    pub fn set_options(&mut self, opts: NewtonOptions) {
        self.opts = opts;
    }

    /// Non-zeros of the Jacobian pattern (for reports and benchmarks).
    pub fn jacobian_nnz(&self) -> usize {
        self.lu.nnz()
    }

    /// Solves starting from `prev`'s voltages (a neighbouring operating point, e.g. the previous
    /// hour): magnitudes at PQ buses, angles at PV and PQ buses. Falls back to the configured
    /// start if Newton fails from there.
    pub fn solve_from(&mut self, inj: &Injections, prev: &Solution, out: &mut Solution) -> Result<()> {
        let n = self.v.len();
        if prev.vm_pu.len() != n || prev.va_rad.len() != n {
            return Err(SimError::PowerFlow { method: "newton", msg: format!("warm start has {} buses, the network {n}", prev.vm_pu.len()) });
        }
        self.set_injections(inj);
        self.v.copy_from_slice(&self.v_case);
        for &i in &self.pvpq {
            let vm = if self.mpos[i] != NONE { prev.vm_pu[i] } else { self.v_case[i].norm() };
            self.v[i] = Complex64::from_polar(vm, prev.va_rad[i]);
        }
        self.iterate_from_present(out)
    }

    /// Newton from the voltages in hand (a warm start), the configured start when it fails.
    fn iterate_from_present(&mut self, out: &mut Solution) -> Result<()> {
        match self.iterate(self.opts.max_iter) {
            Ok((it, worst)) => {
                self.write(out, it, worst, "previous solution", None);
                Ok(())
            }
            Err(e) => {
                let note = format!("Newton from the previous solution failed ({e})");
                self.solve_configured(out, Some(note))
            }
        }
    }

    /// Solves each injection in turn, each from the previous solution (the first from the
    /// configured start): one network over many hours, the pattern and its analysis reused.
    /// The previous solution is the solver's own voltages, so no hour converts from polar form.
    pub fn solve_series(&mut self, injs: &[Injections]) -> Result<Vec<Solution>> {
        let mut out: Vec<Solution> = Vec::with_capacity(injs.len());
        for (h, inj) in injs.iter().enumerate() {
            let mut s = Solution::default();
            let r = if h == 0 {
                self.solve_into(inj, &mut s)
            } else {
                self.set_injections(inj);
                self.iterate_from_present(&mut s)
            };
            r.map_err(|e| SimError::PowerFlow { method: "newton", msg: format!("step {h} of the series: {e}") })?;
            out.push(s);
        }
        Ok(out)
    }

    fn set_injections(&mut self, inj: &Injections) {
        for (i, s) in self.sbus.iter_mut().enumerate() {
            *s = Complex64::new(inj.p_mw[i], inj.q_mvar[i]) / self.base;
        }
    }

    /// From the configured start, `note` saying what came before (a failed warm start).
    fn solve_configured(&mut self, out: &mut Solution, note: Option<String>) -> Result<()> {
        let max = self.opts.max_iter;
        let attempt = |this: &mut Self, start: Start| -> Result<(usize, f64)> {
            match start {
                Start::Dc => this.dc_start()?,
                _ => this.v.copy_from_slice(&this.v_case),
            }
            this.iterate(max)
        };
        match self.opts.start {
            Start::Case | Start::Dc => {
                let start = self.opts.start;
                let (it, worst) = attempt(self, start)?;
                self.write(out, it, worst, start.name(), note);
                Ok(())
            }
            Start::Auto => {
                if let Some(why) = self.case_start_failed.clone() {
                    let (it, worst) = attempt(self, Start::Dc)?;
                    let why = format!("{why} (on an earlier solve)");
                    self.write(out, it, worst, "dc", Some(note.map_or(why.clone(), |n| format!("{n}; {why}"))));
                    return Ok(());
                }
                match attempt(self, Start::Case) {
                    Ok((it, worst)) => {
                        self.write(out, it, worst, "case", note);
                        Ok(())
                    }
                    Err(first) => {
                        let why = format!("Newton from the case's voltages failed ({first}); solved from a DC start through the transformer phase shifts");
                        let (it, worst) = attempt(self, Start::Dc)
                            .map_err(|e| SimError::PowerFlow { method: "newton", msg: format!("from the case's voltages: {first}; from a DC start: {e}") })?;
                        self.case_start_failed = Some(why.clone());
                        self.write(out, it, worst, "dc", Some(note.map_or(why.clone(), |n| format!("{n}; {why}"))));
                        Ok(())
                    }
                }
            }
        }
    }

    /// Sets `v` to the case's magnitudes at the angles of the DC power flow.
    fn dc_start(&mut self) -> Result<()> {
        if self.dc.is_none() {
            self.dc = Some(self.build_dc());
        }
        let dc = self.dc.as_mut().unwrap();
        let mut rhs = dc.constant.clone();
        for (i, &p) in dc.pos.iter().enumerate() {
            if p != NONE {
                rhs[p] += self.sbus[i].re;
            }
        }
        if !dc.lu.is_factored() {
            dc.lu.factor(&dc.values).map_err(|e| SimError::PowerFlow { method: "newton", msg: format!("DC start of {}: {e} (an island without a reference bus?)", self.file) })?;
        }
        dc.lu
            .solve_factored(&mut rhs)
            .map_err(|e| SimError::PowerFlow { method: "newton", msg: format!("DC start of {}: {e} (an island without a reference bus?)", self.file) })?;
        for (i, &p) in dc.pos.iter().enumerate() {
            let theta = if p == NONE { self.v_case[i].arg() } else { rhs[p] };
            self.v[i] = Complex64::from_polar(self.v_case[i].norm(), theta);
        }
        Ok(())
    }

    fn build_dc(&self) -> DcStart {
        let n = self.v.len();
        let mut pos = vec![NONE; n];
        let mut m = 0;
        for (i, p) in pos.iter_mut().enumerate() {
            if !self.refs.contains(&i) {
                *p = m;
                m += 1;
            }
        }
        let mut constant = vec![0.0; m];
        for i in 0..n {
            if pos[i] != NONE {
                constant[pos[i]] -= self.gs_pu[i];
            }
        }
        let mut entries: Vec<(usize, usize)> = (0..m).map(|i| (i, i)).collect();
        let mut vals: Vec<f64> = vec![0.0; m];
        let mut add = |i: usize, j: usize, b: f64, constant: &mut Vec<f64>| match (pos[i], pos[j]) {
            (NONE, _) => {}
            (pi, NONE) => constant[pi] -= b * self.v_case[j].arg(),
            (pi, pj) => {
                entries.push((pi, pj));
                vals.push(b);
            }
        };
        for &(f, t, b, shift) in &self.dc_branches {
            add(f, f, b, &mut constant);
            add(t, t, b, &mut constant);
            add(f, t, -b, &mut constant);
            add(t, f, -b, &mut constant);
            // The shift's injection b·φ at the from bus, −b·φ at the to bus, moved to the right.
            if pos[f] != NONE {
                constant[pos[f]] += b * shift;
            }
            if pos[t] != NONE {
                constant[pos[t]] -= b * shift;
            }
        }
        let (col_ptr, row_idx, p) = compress(m, &entries);
        let mut values = vec![0.0; row_idx.len()];
        for (k, &q) in p.iter().enumerate() {
            values[q] += vals[k];
        }
        DcStart { pos, values, constant, lu: SparseLu::new(m, col_ptr, row_idx) }
    }

    /// Bus currents into `ibus` and the largest |ΔP| (PV, PQ buses) or |ΔQ| (PQ buses).
    fn mismatch(&mut self) -> f64 {
        self.y.mul_into(&self.v, &mut self.ibus);
        let mut worst: f64 = 0.0;
        for &i in &self.pvpq {
            let d = self.v[i] * self.ibus[i].conj() - self.sbus[i];
            worst = worst.max(d.re.abs());
            if self.mpos[i] != NONE {
                worst = worst.max(d.im.abs());
            }
        }
        if worst.is_nan() {
            f64::INFINITY
        } else {
            worst
        }
    }

    /// Newton from the present `v`: (iterations, final mismatch) or why it failed.
    fn iterate(&mut self, max_iter: usize) -> Result<(usize, f64)> {
        // (|V| by the square root of |V|², not `norm`'s overflow-safe hypot: voltages are near 1 p.u.)
        for (i, v) in self.v.iter().enumerate() {
            self.vm[i] = v.norm_sqr().sqrt();
            self.vn[i] = v / self.vm[i];
        }
        let mut worst = self.mismatch();
        let (mut it, mut step) = (0, f64::INFINITY);
        while !(worst < TOLERANCE_PU || (step < STEP_TOL && worst < self.roundoff_floor)) {
            if it == max_iter || !worst.is_finite() {
                return Err(SimError::NotConverged { method: "newton", iterations: it, mismatch: worst });
            }
            // The angles are needed only to be updated: a start that is already a solution
            // (the previous hour's, unchanged) costs no arctangent.
            if it == 0 {
                for &i in &self.pvpq {
                    self.va[i] = self.v[i].arg();
                }
            }
            it += 1;
            self.jacobian();
            self.lu.solve(&self.jval, &mut self.rhs).map_err(|e| SimError::PowerFlow { method: "newton", msg: format!("Jacobian: {e}") })?;
            step = self.rhs.iter().fold(0.0, |m, x| m.max(x.abs()));
            for &i in &self.pvpq {
                if self.mpos[i] != NONE {
                    self.vm[i] += self.rhs[self.mpos[i]];
                }
                self.va[i] += self.rhs[self.apos[i]];
                let (sin, cos) = self.va[i].sin_cos();
                self.vn[i] = Complex64::new(cos, sin);
                self.v[i] = self.vn[i] * self.vm[i];
            }
            worst = self.mismatch();
        }
        Ok((it, worst))
    }

    /// Jacobian values and the right-hand side −(ΔP, ΔQ) at the present `v` and `ibus`.
    /// dS/dθ = j diag(V) conj(diag(I) − Y diag(V)); dS/d|V| = diag(V) conj(Y diag(V/|V|)) + conj(diag(I)) diag(V/|V|).
    fn jacobian(&mut self) {
        let n = self.v.len();
        for i in 0..n {
            let (ra, rm) = (self.apos[i], self.mpos[i]);
            if ra == NONE {
                continue;
            }
            let vi = self.v[i];
            let ii = self.ibus[i];
            let d = vi * ii.conj() - self.sbus[i];
            self.rhs[ra] = -d.re;
            if rm != NONE {
                self.rhs[rm] = -d.im;
            }
            for k in self.y.row_ptr[i]..self.y.row_ptr[i + 1] {
                let j = self.y.col[k];
                let yv = self.y.val[k] * self.v[j];
                let vn = self.vn[j];
                let mut dva = Complex64::i() * vi * (-yv).conj();
                let mut dvm = vi * (self.y.val[k] * vn).conj();
                if i == j {
                    dva += Complex64::i() * vi * ii.conj();
                    dvm += ii.conj() * vn;
                }
                let p = &self.jpos[k];
                for (slot, x) in [dva.re, dvm.re, dva.im, dvm.im].into_iter().enumerate() {
                    if p[slot] != NONE {
                        self.jval[p[slot]] = x;
                    }
                }
            }
        }
    }

    /// The solution [`Self::iterate`] left: its magnitudes, and its angles where it updated them
    /// (after an iteration, at PV and PQ buses), the others by the arctangent.
    fn write(&self, out: &mut Solution, it: usize, worst: f64, start: &'static str, note: Option<String>) {
        let v = &self.v;
        out.vm_pu.clear();
        out.va_rad.clear();
        out.vm_pu.extend_from_slice(&self.vm);
        if it > 0 {
            out.va_rad.extend_from_slice(&self.va);
            for &i in &self.refs {
                out.va_rad[i] = v[i].arg();
            }
        } else {
            out.va_rad.extend(v.iter().map(|x| x.arg()));
        }
        out.iterations = it;
        out.mismatch_pu = worst;
        out.start = start;
        out.start_note = note;
        // A source's output is what its bus injects beyond the injections given.
        let output = |i: usize| (v[i] * self.ibus[i].conj() - self.sbus[i]) * self.base;
        let slack: Complex64 = self.refs.iter().map(|&i| output(i)).sum();
        out.slack_p_mw = slack.re;
        out.slack_q_mvar = slack.im;
        out.source_q_mvar.clear();
        out.source_q_mvar.extend(self.sources.iter().map(|&i| output(i).im));
        out.loss_mw = self.series.iter().map(|b| b.r * ((v[b.from] * b.inv_tap - v[b.to]) * b.y).norm_sqr()).sum::<f64>() * self.base;
    }
}

impl PowerFlowSolver for NewtonRaphson {
    fn solve_into(&mut self, inj: &Injections, out: &mut Solution) -> Result<()> {
        self.set_injections(inj);
        self.solve_configured(out, None)
    }
}
