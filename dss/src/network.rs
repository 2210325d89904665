//! The feeder as a nodal network: per-element primitive admittance matrices
//! (built as OpenDSS builds them), the sparse system matrix, the fixed-point
//! power flow and the static regulator control loop.

use crate::model::{Conn, Line, Load, Transformer};
use crate::script::{Circuit, ControlMode, Kind};
use crate::sparse::SparseLu;
use crate::DssError;
use nalgebra::DMatrix;
use num_complex::Complex64 as C;
use std::collections::HashMap;
use std::path::Path;

const CZERO: C = C::new(0.0, 0.0);

/// Inverse of a row-major n×n complex matrix.
pub fn invert(m: &[C], n: usize) -> Option<Vec<C>> {
    let a = DMatrix::from_row_slice(n, n, m);
    let inv = a.try_inverse()?;
    let mut out = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            out.push(inv[(i, j)]);
        }
    }
    if out.iter().all(|x| x.re.is_finite() && x.im.is_finite()) {
        Some(out)
    } else {
        None
    }
}

#[derive(Debug, Clone)]
pub struct Bus {
    pub name: String,
    /// (node number, global node index) in order of first reference
    pub nodes: Vec<(u32, usize)>,
    /// Line-to-neutral base, kV (0 when no voltage bases are set).
    pub kv_base: f64,
}

/// How an element enters the zero-load solve used for voltage bases.
#[derive(Debug, Clone)]
enum ZeroLoad {
    Same,
    Series(Vec<C>),
    Skip,
}

#[derive(Debug, Clone)]
struct Elem {
    kind: Kind,
    name: String,
    /// Global node of each conductor; `ground` for node 0.
    nodes: Vec<usize>,
    y: Vec<C>,
    zero_load: ZeroLoad,
}

#[derive(Debug, Clone)]
struct LoadModel {
    /// (node a, node b) per phase: the load is connected from a to b.
    phases: Vec<(usize, usize)>,
    neutral: Option<(usize, C)>,
    model: u8,
    yeq: C,
    yeq105: C,
    yeq105i: C,
    wnom: f64,
    varnom: f64,
    vbase: f64,
    vlow: f64,
    v95: f64,
    v105: f64,
    ilow: C,
    m95: C,
    m95i: C,
    cvrw: f64,
    cvrv: f64,
}

impl LoadModel {
    #[inline]
    fn current(&self, v: C) -> C {
        let vmag = v.norm();
        if self.model == 2 {
            return self.yeq * v;
        }
        if vmag <= self.vlow {
            return self.yeq * v;
        }
        if vmag <= self.v95 {
            let m = if self.model == 5 { self.m95i } else { self.m95 };
            return (self.ilow + m * (vmag - self.vlow)) / vmag * v;
        }
        if vmag > self.v105 {
            return if self.model == 5 { self.yeq105i * v } else { self.yeq105 * v };
        }
        match self.model {
            5 => (C::new(self.wnom, self.varnom) / (v / vmag * self.vbase)).conj(),
            4 => {
                let vr = vmag / self.vbase;
                let wf = if self.cvrw != 1.0 { vr.powf(self.cvrw) } else { vr };
                let mut cur = if wf > 0.0 { (C::new(self.wnom * wf, 0.0) / v).conj() } else { CZERO };
                cur += if self.cvrv == 2.0 { C::new(0.0, self.yeq.im) * v } else { (C::new(0.0, self.varnom * vr.powf(self.cvrv)) / v).conj() };
                cur
            }
            _ => (C::new(self.wnom, self.varnom) / v).conj(),
        }
    }
}

#[derive(Debug, Clone)]
struct Regulator {
    transformer: usize,
    elem: usize,
    winding: usize,
    tap_winding: usize,
    vreg: f64,
    band: f64,
    ptratio: f64,
    ctprim: f64,
    z_ldc: C,
    delay: f64,
    max_tap_change: usize,
    ptphase: usize,
    armed: bool,
    pending: f64,
}

/// Options of one solve; `Feeder::options` starts from the script's `Set`s.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    /// Convergence: max over nodes of the change of |V| between iterations, p.u.
    pub tolerance: f64,
    pub max_iterations: usize,
    pub min_iterations: usize,
    /// Run the regulator controls (OpenDSS's static control mode).
    pub controls: bool,
    pub max_control_iter: usize,
}

/// A solved state.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Node voltages (volts, to ground), in `Feeder::node_names` order.
    pub voltages: Vec<C>,
    pub iterations: usize,
    pub control_iterations: usize,
}

/// A feeder ready to solve: topology, admittances, loads and regulators.
#[derive(Debug, Clone)]
pub struct Feeder {
    pub circuit: Circuit,
    pub buses: Vec<Bus>,
    node_names: Vec<String>,
    node_bus: Vec<usize>,
    n: usize,
    elems: Vec<Elem>,
    source_inj: Vec<(usize, C)>,
    loads: Vec<LoadModel>,
    regs: Vec<Regulator>,
    /// Transformer index -> element index.
    xf_elem: Vec<usize>,
    lu: SparseLu,
    slots: Vec<Vec<usize>>,
    vbase: Vec<f64>,
    v: Vec<C>,
    inj: Vec<C>,
    prev: Vec<f64>,
    pub options: SolveOptions,
}

fn parse_bus(spec: &str, nconds: usize, nphases: usize) -> Result<(String, Vec<u32>), String> {
    let mut parts = spec.split('.');
    let name = parts.next().unwrap_or("").trim().to_ascii_lowercase();
    if name.is_empty() {
        return Err(format!("empty bus name in '{spec}'"));
    }
    let mut nodes: Vec<u32> = (0..nconds).map(|i| if i < nphases { i as u32 + 1 } else { 0 }).collect();
    let given: Vec<&str> = parts.collect();
    if given.len() > nconds {
        return Err(format!("bus '{spec}' names {} nodes for {nconds} conductors", given.len()));
    }
    for (i, g) in given.iter().enumerate() {
        let k: u32 = g.trim().parse().map_err(|_| format!("bus '{spec}': node '{g}' is not a node number"))?;
        if k > 1000 {
            return Err(format!("bus '{spec}': node {k} is out of range"));
        }
        nodes[i] = k;
    }
    for i in 0..nodes.len() {
        for j in 0..i {
            if nodes[i] != 0 && nodes[i] == nodes[j] {
                return Err(format!("bus '{spec}': node {} is connected to two conductors", nodes[i]));
            }
        }
    }
    Ok((name, nodes))
}

fn strip_nodes(spec: &str, n: usize) -> String {
    let base = spec.split('.').next().unwrap_or("");
    let mut s = base.to_string();
    for _ in 0..n {
        s.push_str(".0");
    }
    s
}

fn line_yprim(l: &Line, with_shunt: bool) -> Result<Vec<C>, String> {
    let n = l.nphases;
    let lm = l.length_multiplier();
    let z: Vec<C> = l.z.iter().map(|x| x * lm).collect();
    let zinv = invert(&z, n).ok_or("series impedance matrix is singular")?;
    let m = 2 * n;
    let mut y = vec![CZERO; m * m];
    for i in 0..n {
        for j in 0..n {
            let v = zinv[i * n + j];
            y[i * m + j] += v;
            y[(i + n) * m + j + n] += v;
            y[i * m + j + n] -= v;
            y[(i + n) * m + j] -= v;
            if with_shunt {
                let s = C::new(0.0, l.yc[i * n + j].im * lm / 2.0);
                y[i * m + j] += s;
                y[(i + n) * m + j + n] += s;
            }
        }
    }
    Ok(y)
}

/// Transformer primitive Y, following OpenDSS's `CalcY_Terminal` and `CalcYPrim`.
fn transformer_yprim(t: &Transformer) -> Result<Vec<C>, String> {
    let nw = t.windings.len();
    let np = t.nphases;
    let nc = np + 1;
    let vabase = t.windings[0].kva * 1000.0;
    if vabase <= 0.0 {
        return Err("kVA must be positive".into());
    }
    for (i, w) in t.windings.iter().enumerate() {
        if w.kv <= 0.0 {
            return Err(format!("winding {} kV must be positive", i + 1));
        }
    }
    let zbase = 1.0 / (vabase / np as f64);
    let m1 = nw - 1;
    let mut zb = vec![CZERO; m1 * m1];
    for i in 0..m1 {
        zb[i * m1 + i] = C::new(t.windings[0].rpu + t.windings[i + 1].rpu, t.xsc[i]) * zbase;
    }
    let mut k = nw - 1;
    for i in 0..m1 {
        for j in i + 1..m1 {
            let v = (zb[i * m1 + i] + zb[j * m1 + j] - C::new(t.windings[i + 1].rpu + t.windings[j + 1].rpu, t.xsc[k]) * zbase) * 0.5;
            zb[i * m1 + j] = v;
            zb[j * m1 + i] = v;
            k += 1;
        }
    }
    let zbi = invert(&zb, m1).ok_or("short-circuit impedance matrix is singular")?;
    // Y_1volt = A^T ZB^-1 A with A = [-1 | I]
    let a = |r: usize, c: usize| -> f64 {
        if c == 0 {
            -1.0
        } else if c == r + 1 {
            1.0
        } else {
            0.0
        }
    };
    let mut y1 = vec![CZERO; nw * nw];
    for i in 0..nw {
        for j in 0..nw {
            let mut s = CZERO;
            for p in 0..m1 {
                for q in 0..m1 {
                    let f = a(p, i) * a(q, j);
                    if f != 0.0 {
                        s += zbi[p * m1 + q] * f;
                    }
                }
            }
            y1[i * nw + j] = s;
        }
    }
    let mut y1nl = vec![CZERO; nw * nw];
    y1nl[nw + 1] += C::new(t.pct_noloadloss / 100.0 / zbase, -t.pct_imag / 100.0 / zbase);
    let vb: Vec<f64> = (0..nw).map(|i| t.vbase(i)).collect();
    let c: Vec<f64> = (0..2 * nw)
        .map(|p| {
            let w = &t.windings[p / 2];
            let tap = if w.tap == 0.0 { 0.0001 } else { w.tap };
            let s = 1.0 / (vb[p / 2] * tap);
            if p % 2 == 0 {
                s
            } else {
                -s
            }
        })
        .collect();
    let n2 = 2 * nw;
    let mut yt = vec![CZERO; n2 * n2];
    for p in 0..n2 {
        for q in 0..n2 {
            yt[p * n2 + q] = (y1[(p / 2) * nw + q / 2] + y1nl[(p / 2) * nw + q / 2]) * (c[p] * c[q]);
        }
    }
    let yppm: Vec<f64> = (0..nw).map(|i| -t.ppm / (vb[i] * vb[i] / (vabase / np as f64)) / 2.0).collect();
    if t.ppm != 0.0 {
        for i in 0..nw {
            for p in 2 * i..2 * i + 2 {
                yt[p * n2 + p] += C::new(0.0, yppm[i]);
            }
        }
    }
    // TermRef
    let mut term = Vec::with_capacity(n2 * np);
    if np == 1 {
        for j in 0..nw {
            term.push(j * nc);
            term.push(j * nc + nc - 1);
        }
    } else {
        for i in 1..=np {
            for j in 0..nw {
                term.push(j * nc + i - 1);
                match t.windings[j].conn {
                    Conn::Wye => term.push(j * nc + nc - 1),
                    Conn::Delta => term.push(j * nc + t.rotate(i) - 1),
                }
            }
        }
    }
    let m = nw * nc;
    let mut y = vec![CZERO; m * m];
    for i in 0..n2 {
        for j in 0..=i {
            let v = yt[i * n2 + j];
            for k in 0..np {
                let (a, b) = (term[i + k * n2], term[j + k * n2]);
                y[a * m + b] += v;
                if a != b {
                    y[b * m + a] += v;
                }
            }
        }
    }
    for (i, w) in t.windings.iter().enumerate() {
        if w.conn == Conn::Wye {
            let j = i * nc + nc - 1;
            if w.rneut >= 0.0 {
                let v = if w.rneut == 0.0 && w.xneut == 0.0 { C::new(1e6, 0.0) } else { C::new(w.rneut, w.xneut).inv() };
                y[j * m + j] += v;
            } else if t.ppm != 0.0 {
                y[j * m + j] += C::new(0.0, yppm[i]);
            }
        }
    }
    Ok(y)
}

/// OpenDSS's handling of open conductors: Kron-reduce them out, leave 1e-12.
fn open_conductors(y: &mut [C], m: usize, open: &[usize]) {
    let eps = C::new(1e-12, 0.0);
    let mut gone = vec![false; m];
    for &e in open {
        let mut ynn = y[e * m + e];
        if ynn.norm() == 0.0 {
            ynn.re = 1e-12;
        }
        gone[e] = true;
        for ii in 0..m {
            if gone[ii] {
                continue;
            }
            let yin = y[ii * m + e];
            for jj in ii..m {
                if gone[jj] {
                    continue;
                }
                let v = y[ii * m + jj] - yin * y[e * m + jj] / ynn;
                y[ii * m + jj] = v;
                y[jj * m + ii] = v;
            }
        }
        for k in 0..m {
            y[e * m + k] = CZERO;
            y[k * m + e] = CZERO;
        }
        y[e * m + e] = eps;
    }
    if !open.is_empty() {
        for ii in 0..m {
            if !gone[ii] {
                y[ii * m + ii] += eps;
            }
        }
    }
}

impl Feeder {
    pub fn from_file(path: impl AsRef<Path>) -> Result<Feeder, DssError> {
        Feeder::new(Circuit::from_file(path)?)
    }

    /// Builds the network from a parsed circuit.
    pub fn new(mut circuit: Circuit) -> Result<Feeder, DssError> {
        for l in &mut circuit.lines {
            l.finish();
        }
        let defined_at = circuit.defined_at.clone();
        let merr = |name: &str, e: String| match defined_at.get(&name.to_ascii_lowercase()) {
            Some((file, line)) => DssError::Input { file: file.clone(), line: *line, msg: format!("{name} (defined here): {e}") },
            None => DssError::Model(format!("{name}: {e}")),
        };
        let mut buses: Vec<Bus> = Vec::new();
        let mut bus_index: HashMap<String, usize> = HashMap::new();
        let mut node_names: Vec<String> = Vec::new();
        let mut node_bus: Vec<usize> = Vec::new();
        let mut node_map: HashMap<(usize, u32), usize> = HashMap::new();
        // Conductors of every element as (bus, node) pairs, resolved later to indices.
        let mut raw: Vec<(Kind, usize, String, Vec<(usize, u32)>)> = Vec::new();
        let mut add = |spec: &str, nconds: usize, nphases: usize, owner: &str| -> Result<Vec<(usize, u32)>, DssError> {
            let (name, nodes) = parse_bus(spec, nconds, nphases).map_err(|e| merr(owner, e))?;
            let b = *bus_index.entry(name.clone()).or_insert_with(|| {
                buses.push(Bus { name: name.clone(), nodes: vec![], kv_base: 0.0 });
                buses.len() - 1
            });
            Ok(nodes
                .into_iter()
                .map(|k| {
                    if k != 0 && !node_map.contains_key(&(b, k)) {
                        let idx = node_names.len();
                        node_map.insert((b, k), idx);
                        node_names.push(format!("{}.{}", buses[b].name, k));
                        node_bus.push(b);
                        buses[b].nodes.push((k, idx));
                    }
                    (b, k)
                })
                .collect())
        };
        let src = &circuit.source;
        let sname = "Vsource.source".to_string();
        let np = src.phases;
        let mut conds = add(&src.bus1, np, np, &sname)?;
        let bus2 = src.bus2.clone().unwrap_or_else(|| strip_nodes(&src.bus1, np));
        conds.extend(add(&bus2, np, np, &sname)?);
        raw.push((Kind::Vsource, 0, sname, conds));
        for &(kind, i) in &circuit.order {
            match kind {
                Kind::Line => {
                    let l = &circuit.lines[i];
                    let name = format!("Line.{}", l.name);
                    if l.bus1.is_empty() || l.bus2.is_empty() {
                        return Err(merr(&name, "bus1 and bus2 are required".into()));
                    }
                    if !l.enabled {
                        continue;
                    }
                    let mut c = add(&l.bus1, l.nphases, l.nphases, &name)?;
                    c.extend(add(&l.bus2, l.nphases, l.nphases, &name)?);
                    raw.push((kind, i, name, c));
                }
                Kind::Load => {
                    let l = &circuit.loads[i];
                    let name = format!("Load.{}", l.name);
                    if l.bus1.is_empty() {
                        return Err(merr(&name, "bus1 is required".into()));
                    }
                    if !l.enabled {
                        continue;
                    }
                    let c = add(&l.bus1, l.nconds(), l.nphases, &name)?;
                    raw.push((kind, i, name, c));
                }
                Kind::Transformer => {
                    let t = &circuit.transformers[i];
                    let name = format!("Transformer.{}", t.name);
                    let nc = t.nphases + 1;
                    let mut c = Vec::new();
                    for (k, w) in t.windings.iter().enumerate() {
                        if w.bus.is_empty() {
                            return Err(merr(&name, format!("winding {} has no bus", k + 1)));
                        }
                        c.extend(add(&w.bus, nc, t.nphases, &name)?);
                    }
                    if t.enabled {
                        raw.push((kind, i, name, c));
                    }
                }
                Kind::Capacitor => {
                    let cp = &circuit.capacitors[i];
                    let name = format!("Capacitor.{}", cp.name);
                    if cp.bus1.is_empty() {
                        return Err(merr(&name, "bus1 is required".into()));
                    }
                    if !cp.enabled {
                        continue;
                    }
                    let c = match cp.conn {
                        Conn::Wye => {
                            let mut c = add(&cp.bus1, cp.nphases, cp.nphases, &name)?;
                            let b2 = cp.bus2.clone().unwrap_or_else(|| strip_nodes(&cp.bus1, cp.nphases));
                            c.extend(add(&b2, cp.nphases, cp.nphases, &name)?);
                            c
                        }
                        Conn::Delta => {
                            let nc = if cp.nphases <= 2 { cp.nphases + 1 } else { cp.nphases };
                            add(&cp.bus1, nc, cp.nphases, &name)?
                        }
                    };
                    raw.push((kind, i, name, c));
                }
                _ => {}
            }
        }
        let n = node_names.len();
        let ground = n;
        let resolve = |c: &[(usize, u32)]| -> Vec<usize> { c.iter().map(|&(b, k)| if k == 0 { ground } else { node_map[&(b, k)] }).collect() };
        let mut elems = Vec::new();
        let mut loads = Vec::new();
        let mut source_inj = Vec::new();
        let mut xf_elem = vec![usize::MAX; circuit.transformers.len()];
        let mut line_elem = vec![usize::MAX; circuit.lines.len()];
        for (kind, i, name, conds) in &raw {
            let nodes = resolve(conds);
            let (y, zl) = match kind {
                Kind::Vsource => {
                    let s = &circuit.source;
                    let np = s.phases;
                    let z = s.z_matrix().map_err(|e| merr(name, e))?;
                    let zi = invert(&z, np).ok_or_else(|| merr(name, "impedance matrix is singular".into()))?;
                    let m = 2 * np;
                    let mut y = vec![CZERO; m * m];
                    for a in 0..np {
                        for b in 0..np {
                            let v = zi[a * np + b];
                            y[a * m + b] = v;
                            y[(a + np) * m + b + np] = v;
                            y[a * m + b + np] = -v;
                            y[(a + np) * m + b] = -v;
                        }
                    }
                    let e = s.emf();
                    for a in 0..m {
                        let mut s = CZERO;
                        for b in 0..np {
                            s += y[a * m + b] * e[b];
                        }
                        if nodes[a] != ground {
                            source_inj.push((nodes[a], s));
                        }
                    }
                    (y, ZeroLoad::Same)
                }
                Kind::Line => {
                    let l = &circuit.lines[*i];
                    let y = line_yprim(l, true).map_err(|e| merr(name, e))?;
                    let ys = line_yprim(l, false).map_err(|e| merr(name, e))?;
                    line_elem[*i] = elems.len();
                    (y, ZeroLoad::Series(ys))
                }
                Kind::Transformer => {
                    let t = &circuit.transformers[*i];
                    let y = transformer_yprim(t).map_err(|e| merr(name, e))?;
                    xf_elem[*i] = elems.len();
                    (y, ZeroLoad::Same)
                }
                Kind::Capacitor => {
                    let cp = &circuit.capacitors[*i];
                    let yp = cp.y_phase();
                    let m = nodes.len();
                    let mut y = vec![CZERO; m * m];
                    match cp.conn {
                        Conn::Wye => {
                            let np = cp.nphases;
                            for a in 0..np {
                                y[a * m + a] += yp;
                                y[(a + np) * m + a + np] += yp;
                                y[a * m + a + np] -= yp;
                                y[(a + np) * m + a] -= yp;
                            }
                        }
                        Conn::Delta => {
                            for a in 0..cp.nphases {
                                let b = if a + 1 >= m { 0 } else { a + 1 };
                                y[a * m + a] += yp;
                                y[b * m + b] += yp;
                                y[a * m + b] -= yp;
                                y[b * m + a] -= yp;
                            }
                        }
                    }
                    (y, ZeroLoad::Skip)
                }
                Kind::Load => {
                    let l: &Load = &circuit.loads[*i];
                    let m = nodes.len();
                    let vbase = l.vbase();
                    let nph = l.nphases as f64;
                    let wnom = 1000.0 * l.kw / nph;
                    let varnom = 1000.0 * l.kvar_base() / nph;
                    let yeq = C::new(wnom, -varnom) / (vbase * vbase);
                    let yeq95 = if l.vminpu != 0.0 { yeq / (l.vminpu * l.vminpu) } else { CZERO };
                    let yeq105 = if l.vmaxpu != 0.0 { yeq / (l.vmaxpu * l.vmaxpu) } else { yeq };
                    let yeq105i = if l.vmaxpu != 0.0 { yeq / l.vmaxpu } else { yeq };
                    let (vlow, v95, v105) = (l.vlowpu * vbase, l.vminpu * vbase, l.vmaxpu * vbase);
                    let ilow = yeq * vlow;
                    let i95 = yeq95 * v95;
                    let m95 = (i95 - ilow) / (v95 - vlow);
                    let m95i = (yeq * vbase - ilow) / (v95 - vlow);
                    let mut y = vec![CZERO; m * m];
                    let mut phases = Vec::new();
                    let mut neutral = None;
                    match l.conn {
                        Conn::Wye => {
                            let nc = m - 1;
                            for a in 0..l.nphases {
                                y[a * m + a] = yeq;
                                y[nc * m + nc] += yeq;
                                y[a * m + nc] = -yeq;
                                y[nc * m + a] = -yeq;
                                phases.push((nodes[a], nodes[nc]));
                            }
                            let yneut = if l.rneut < 0.0 {
                                CZERO
                            } else if l.rneut == 0.0 && l.xneut == 0.0 {
                                C::new(1e6, 0.0)
                            } else {
                                C::new(l.rneut, l.xneut).inv()
                            };
                            y[nc * m + nc] += yneut;
                            if l.rneut < 0.0 {
                                let extra = y[nc * m + nc] * 1e-6;
                                y[nc * m + nc] += extra;
                            }
                            if nodes[nc] != ground {
                                let d = y[nc * m + nc] - yeq * nph;
                                neutral = Some((nodes[nc], d));
                            }
                        }
                        Conn::Delta => {
                            for a in 0..l.nphases {
                                let b = if a + 1 >= m { 0 } else { a + 1 };
                                y[a * m + a] += yeq;
                                y[b * m + b] += yeq;
                                y[a * m + b] -= yeq;
                                y[b * m + a] -= yeq;
                                phases.push((nodes[a], nodes[b]));
                            }
                        }
                    }
                    loads.push(LoadModel {
                        phases,
                        neutral,
                        model: l.model,
                        yeq,
                        yeq105,
                        yeq105i,
                        wnom,
                        varnom,
                        vbase,
                        vlow,
                        v95,
                        v105,
                        ilow,
                        m95,
                        m95i,
                        cvrw: l.cvrwatts,
                        cvrv: l.cvrvars,
                    });
                    (y, ZeroLoad::Skip)
                }
                _ => unreachable!(),
            };
            elems.push(Elem { kind: *kind, name: name.clone(), nodes, y, zero_load: zl });
        }
        for o in &circuit.openings {
            let e = match o.kind {
                Kind::Line => line_elem[o.index],
                _ => xf_elem[o.index],
            };
            if e == usize::MAX {
                continue;
            }
            let m = elems[e].nodes.len();
            let nterm = if o.kind == Kind::Line { 2 } else { circuit.transformers[o.index].windings.len() };
            let nc = m / nterm;
            let base = (o.terminal - 1) * nc;
            let open: Vec<usize> = match o.conductor {
                Some(c) if c >= 1 && c <= nc => vec![base + c - 1],
                Some(c) => {
                    let name = elems[e].name.clone();
                    return Err(merr(&name, format!("Open: conductor {c} > {nc}")));
                }
                None => (base..base + nc).collect(),
            };
            let el = &mut elems[e];
            open_conductors(&mut el.y, m, &open);
            if let ZeroLoad::Series(ys) = &mut el.zero_load {
                open_conductors(ys, m, &open);
            }
        }
        let mut regs = Vec::new();
        for r in &circuit.regcontrols {
            let name = format!("RegControl.{}", r.name);
            if !r.enabled {
                continue;
            }
            let t = circuit.lookup(Kind::Transformer, &r.transformer).ok_or_else(|| merr(&name, format!("transformer '{}' is not defined", r.transformer)))?;
            let tr = &circuit.transformers[t];
            if r.winding > tr.windings.len() || r.tap_winding > tr.windings.len() {
                return Err(merr(&name, format!("winding {} does not exist on Transformer.{}", r.winding, tr.name)));
            }
            if r.ptphase > tr.nphases {
                return Err(merr(&name, format!("PTphase {} > phases {}", r.ptphase, tr.nphases)));
            }
            if r.ptratio <= 0.0 || r.ctprim <= 0.0 {
                return Err(merr(&name, "PTratio and CTprim must be positive".into()));
            }
            regs.push(Regulator {
                transformer: t,
                elem: xf_elem[t],
                winding: r.winding,
                tap_winding: r.tap_winding,
                vreg: r.vreg,
                band: r.band,
                ptratio: r.ptratio,
                ctprim: r.ctprim,
                z_ldc: C::new(r.r, r.x),
                delay: r.delay,
                max_tap_change: r.max_tap_change,
                ptphase: r.ptphase,
                armed: false,
                pending: 0.0,
            });
        }
        // Pattern of the system matrix.
        let mut edges = Vec::new();
        for e in &elems {
            for &a in &e.nodes {
                for &b in &e.nodes {
                    if a != ground && b != ground && a != b {
                        edges.push((a, b));
                    }
                }
            }
        }
        if n == 0 {
            return Err(DssError::Model("the circuit has no nodes".into()));
        }
        let lu = SparseLu::symbolic(n, &edges);
        let slots = elems
            .iter()
            .map(|e| {
                let m = e.nodes.len();
                let mut s = vec![usize::MAX; m * m];
                for a in 0..m {
                    for b in 0..m {
                        if e.nodes[a] != ground && e.nodes[b] != ground {
                            s[a * m + b] = lu.slot(e.nodes[a], e.nodes[b]);
                        }
                    }
                }
                s
            })
            .collect();
        let options = SolveOptions {
            tolerance: circuit.tolerance,
            max_iterations: circuit.max_iterations,
            min_iterations: 2,
            controls: circuit.control_mode == ControlMode::Static,
            max_control_iter: circuit.max_control_iter,
        };
        let mut f = Feeder {
            circuit,
            buses,
            node_names,
            node_bus,
            n,
            elems,
            source_inj,
            loads,
            regs,
            xf_elem,
            lu,
            slots,
            vbase: vec![0.0; n],
            v: vec![CZERO; n + 1],
            inj: vec![CZERO; n + 1],
            prev: Vec::with_capacity(n),
            options,
        };
        f.zero_load()?;
        f.factor()?;
        Ok(f)
    }

    /// Node names `bus.node`, in the order voltages are returned.
    pub fn node_names(&self) -> &[String] {
        &self.node_names
    }

    /// Line-to-neutral base voltage of each node (volts; 0 without voltage bases).
    pub fn node_vbase(&self) -> &[f64] {
        &self.vbase
    }

    pub fn bus_of_node(&self, node: usize) -> &Bus {
        &self.buses[self.node_bus[node]]
    }

    fn assemble(&self, zero_load: bool) -> Vec<C> {
        let mut vals = vec![CZERO; self.lu.nnz()];
        for (e, s) in self.elems.iter().zip(&self.slots) {
            let y = match (&e.zero_load, zero_load) {
                (_, false) | (ZeroLoad::Same, true) => &e.y,
                (ZeroLoad::Series(ys), true) => ys,
                (ZeroLoad::Skip, true) => continue,
            };
            for (k, &slot) in s.iter().enumerate() {
                if slot != usize::MAX {
                    vals[slot] += y[k];
                }
            }
        }
        vals
    }

    fn factor(&mut self) -> Result<(), DssError> {
        let vals = self.assemble(false);
        self.lu.factor(&vals).map_err(|node| DssError::Model(format!("the admittance matrix is singular at node {} (isolated?)", self.node_names[node])))
    }

    /// Zero-load solution: sets voltage bases (as CalcVoltageBases) and the start point.
    fn zero_load(&mut self) -> Result<(), DssError> {
        let vals = self.assemble(true);
        let mut lu = self.lu.clone();
        lu.factor(&vals).map_err(|node| DssError::Model(format!("zero-load admittance matrix is singular at node {}", self.node_names[node])))?;
        let mut b = vec![CZERO; self.n];
        for &(k, s) in &self.source_inj {
            b[k] += s;
        }
        lu.solve(&mut b);
        self.v[..self.n].copy_from_slice(&b);
        if !self.circuit.voltage_bases.is_empty() {
            for bus in &mut self.buses {
                let Some(&(_, first)) = bus.nodes.first() else { continue };
                let kv = b[first].norm() * 0.001732;
                let mut best = 0.0;
                let mut diff = f64::INFINITY;
                for &t in &self.circuit.voltage_bases {
                    let d = (1.0 - kv / t).abs();
                    if d < diff {
                        diff = d;
                        best = t;
                    }
                }
                bus.kv_base = best / 3f64.sqrt();
            }
            for k in 0..self.n {
                self.vbase[k] = self.buses[self.node_bus[k]].kv_base * 1000.0;
            }
        }
        Ok(())
    }

    /// Present tap (p.u.) of each regulated transformer winding, by transformer name.
    pub fn regulator_taps(&self) -> Vec<(String, f64, i32)> {
        self.regs
            .iter()
            .map(|r| {
                let t = &self.circuit.transformers[r.transformer];
                let w = &t.windings[r.tap_winding - 1];
                let pos = ((w.tap - 1.0) / w.tap_increment()).round() as i32;
                (t.name.clone(), w.tap, pos)
            })
            .collect()
    }

    /// Sets a winding tap (p.u.) and refactorises.
    pub fn set_tap(&mut self, transformer: &str, winding: usize, tap: f64) -> Result<(), DssError> {
        let t = self.circuit.lookup(Kind::Transformer, transformer).ok_or_else(|| DssError::Model(format!("Transformer.{transformer} is not defined")))?;
        let tr = &mut self.circuit.transformers[t];
        if winding == 0 || winding > tr.windings.len() {
            return Err(DssError::Model(format!("Transformer.{transformer} has no winding {winding}")));
        }
        tr.windings[winding - 1].tap = tap;
        self.rebuild_transformer(t)?;
        self.factor()
    }

    fn rebuild_transformer(&mut self, t: usize) -> Result<(), DssError> {
        let e = self.xf_elem[t];
        if e == usize::MAX {
            return Ok(());
        }
        let name = self.elems[e].name.clone();
        let mut y = transformer_yprim(&self.circuit.transformers[t]).map_err(|m| DssError::Model(format!("{name}: {m}")))?;
        let m = self.elems[e].nodes.len();
        let nw = self.circuit.transformers[t].windings.len();
        let nc = m / nw;
        for o in &self.circuit.openings {
            if o.kind == Kind::Transformer && o.index == t {
                let base = (o.terminal - 1) * nc;
                let open: Vec<usize> = match o.conductor {
                    Some(c) => vec![base + c - 1],
                    None => (base..base + nc).collect(),
                };
                open_conductors(&mut y, m, &open);
            }
        }
        self.elems[e].y = y;
        Ok(())
    }

    /// Solves with the script's options and no extra injections.
    pub fn solve(&mut self) -> Result<Solution, DssError> {
        let opt = self.options.clone();
        self.solve_with(&opt, &[])
    }

    /// Solves with extra constant-power injections `s[node]` (VA into the node
    /// from ground; positive real part = generation). Empty slice: none.
    pub fn solve_with(&mut self, opt: &SolveOptions, s: &[C]) -> Result<Solution, DssError> {
        if !s.is_empty() && s.len() != self.n {
            return Err(DssError::Model(format!("{} injections for {} nodes", s.len(), self.n)));
        }
        let mut total_iter = 0;
        let mut ci = 0;
        loop {
            ci += 1;
            total_iter += self.iterate(opt, s)?;
            if !opt.controls || self.regs.is_empty() || ci >= opt.max_control_iter {
                break;
            }
            if !self.control_step()? {
                break;
            }
        }
        Ok(Solution { voltages: self.v[..self.n].to_vec(), iterations: total_iter, control_iterations: ci })
    }

    /// Fixed-point iterations from the present voltages.
    fn iterate(&mut self, opt: &SolveOptions, s: &[C]) -> Result<usize, DssError> {
        let n = self.n;
        let mut prev = std::mem::take(&mut self.prev);
        prev.clear();
        prev.extend(self.v[..n].iter().map(|v| v.norm()));
        let mut max_change = f64::INFINITY;
        for it in 1..=opt.max_iterations.max(1) {
            let inj = &mut self.inj;
            inj.iter_mut().for_each(|x| *x = CZERO);
            for &(k, c) in &self.source_inj {
                inj[k] += c;
            }
            let v = &self.v;
            for l in &self.loads {
                if l.model == 2 {
                    continue;
                }
                for &(a, b) in &l.phases {
                    let vd = v[a] - v[b];
                    let d = l.yeq * vd - l.current(vd);
                    inj[a] += d;
                    inj[b] -= d;
                }
                if let Some((k, y)) = l.neutral {
                    inj[k] += y * v[k];
                }
            }
            for (k, sk) in s.iter().enumerate() {
                if *sk != CZERO && v[k].norm() > 0.0 {
                    inj[k] += (sk / v[k]).conj();
                }
            }
            self.lu.solve(&mut self.inj[..n]);
            std::mem::swap(&mut self.v, &mut self.inj);
            self.v[n] = CZERO;
            max_change = 0.0;
            for k in 0..n {
                let m = self.v[k].norm();
                let e = if self.vbase[k] > 0.0 {
                    (m - prev[k]).abs() / self.vbase[k]
                } else if m != 0.0 {
                    (1.0 - prev[k] / m).abs()
                } else {
                    0.0
                };
                prev[k] = m;
                if !(e <= max_change) {
                    max_change = e;
                }
            }
            if !max_change.is_finite() {
                break;
            }
            if max_change <= opt.tolerance && it >= opt.min_iterations {
                self.prev = prev;
                return Ok(it);
            }
        }
        self.prev = prev;
        Err(DssError::NotConverged { iterations: opt.max_iterations, max_change })
    }

    fn elem_currents(&self, e: usize) -> Vec<C> {
        let el = &self.elems[e];
        let m = el.nodes.len();
        (0..m).map(|a| (0..m).map(|b| el.y[a * m + b] * self.v[el.nodes[b]]).sum()).collect()
    }

    /// One OpenDSS static control step: sample every regulator, then carry out
    /// the pending tap changes with the shortest delay. Returns whether any tap moved.
    fn control_step(&mut self) -> Result<bool, DssError> {
        for r in 0..self.regs.len() {
            self.sample(r);
        }
        let tmin = self.regs.iter().filter(|r| r.armed).map(|r| r.delay).fold(f64::INFINITY, f64::min);
        if !tmin.is_finite() {
            return Ok(false);
        }
        let mut changed = vec![];
        for r in self.regs.iter_mut().filter(|r| r.armed && r.delay == tmin) {
            let t = &mut self.circuit.transformers[r.transformer];
            let w = &mut t.windings[r.tap_winding - 1];
            let inc = w.tap_increment();
            r.armed = false;
            if r.pending == 0.0 {
                continue;
            }
            let mut taps = (0.7 * r.pending.abs() / inc).trunc() as usize;
            taps = taps.max(1).min(r.max_tap_change);
            let change = if r.pending > 0.0 { taps as f64 * inc } else { -(taps as f64) * inc };
            let new = (w.tap + change).clamp(w.mintap, w.maxtap);
            r.pending = 0.0;
            if new != w.tap {
                w.tap = new;
                changed.push(r.transformer);
            }
        }
        for t in &changed {
            self.rebuild_transformer(*t)?;
        }
        self.factor()?;
        Ok(true)
    }

    fn sample(&mut self, r: usize) {
        let reg = &self.regs[r];
        if reg.max_tap_change == 0 {
            self.regs[r].pending = 0.0;
            return;
        }
        let t = &self.circuit.transformers[reg.transformer];
        let el = &self.elems[reg.elem];
        let nc = t.nphases + 1;
        let w = reg.winding - 1;
        let ph = reg.ptphase;
        let cond = |c: usize| self.v[el.nodes[w * nc + c - 1]];
        let vw = match t.windings[w].conn {
            Conn::Wye => cond(ph) - cond(nc),
            Conn::Delta => cond(ph) - cond(t.rotate(ph)),
        };
        let mut vc = vw / reg.ptratio;
        if reg.z_ldc != CZERO {
            let i = self.elem_currents(reg.elem)[w * nc + ph - 1] / reg.ctprim;
            vc += reg.z_ldc * i;
        }
        let vactual = vc.norm();
        let tw = &t.windings[reg.tap_winding - 1];
        let (tap, inc, maxtap, mintap) = (tw.tap, tw.tap_increment(), tw.maxtap, tw.mintap);
        let vbase = t.vbase(w);
        let reg = &mut self.regs[r];
        if (reg.vreg - vactual).abs() > reg.band / 2.0 {
            let boost = (reg.vreg - vactual) * reg.ptratio / vbase;
            let mut pending = (boost / inc).round() * inc;
            if reg.tap_winding != reg.winding {
                pending = -pending;
            }
            reg.pending = pending;
            if pending != 0.0 && !reg.armed && ((pending > 0.0 && tap < maxtap) || (pending < 0.0 && tap > mintap)) {
                reg.armed = true;
            }
        } else {
            reg.pending = 0.0;
            reg.armed = false;
        }
    }

    /// Total losses of lines and transformers at the present state (VA), as
    /// OpenDSS's `Circuit.Losses` (shunt capacitors excluded). Kept out of
    /// `solve` because it costs more than a warm solve.
    pub fn losses(&self) -> C {
        let mut total = CZERO;
        for el in self.elems.iter().filter(|e| matches!(e.kind, Kind::Line | Kind::Transformer)) {
            let m = el.nodes.len();
            for a in 0..m {
                let va = self.v[el.nodes[a]];
                if va == CZERO {
                    continue;
                }
                let row = &el.y[a * m..a * m + m];
                let i: C = row.iter().zip(&el.nodes).map(|(y, &b)| y * self.v[b]).sum();
                total += va * i.conj();
            }
        }
        total
    }

    /// Sets every node voltage to the zero-load solution (a cold start).
    pub fn reset_voltages(&mut self) -> Result<(), DssError> {
        self.zero_load()
    }

    /// Element names in the order they were built, with their class.
    pub fn element_names(&self) -> Vec<String> {
        self.elems.iter().map(|e| e.name.clone()).collect()
    }
}
