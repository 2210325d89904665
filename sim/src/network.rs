//! The network model in per unit: buses, branches and, for radial feeders, the tree the fast
//! power flow and the DistFlow model walk.

use crate::error::{Result, SimError};
use crate::matpower::{branch_col as bc, bus_col as bcol, gen_col as gc, MatpowerCase};
use num_complex::Complex64;
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusKind {
    Pq,
    Pv,
    Slack,
}

#[derive(Debug, Clone)]
pub struct Bus {
    /// External (MATPOWER) bus number: any positive integer, not necessarily consecutive.
    pub id: usize,
    /// The type the power flow uses: MATPOWER's `bustypes`, so a PV or reference bus without an
    /// in-service generator is PQ.
    pub kind: BusKind,
    pub pd_mw: f64,
    pub qd_mvar: f64,
    /// Shunt conductance/susceptance in MW/MVAr consumed/injected at 1 p.u.
    pub gs_mw: f64,
    pub bs_mvar: f64,
    pub base_kv: f64,
    /// Voltage set-point (generator Vg at PV and reference buses, else the case's Vm) and angle
    /// (the case's Va: the reference angle at reference buses), p.u. and radians.
    pub vm_pu: f64,
    pub va_rad: f64,
}

/// An in-service generator (out-of-service ones are dropped on reading, as MATPOWER does).
#[derive(Debug, Clone)]
pub struct Gen {
    /// Internal bus index.
    pub bus: usize,
    /// Scheduled output: P is an input at PV and PQ buses, Q only at PQ buses.
    pub pg_mw: f64,
    pub qg_mvar: f64,
    pub qmax_mvar: f64,
    pub qmin_mvar: f64,
}

/// A source bus whose reactive output is outside its generators' summed limits.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct QLimitViolation {
    pub bus: usize,
    pub q_mvar: f64,
    pub qmin_mvar: f64,
    pub qmax_mvar: f64,
}

#[derive(Debug, Clone)]
pub struct Branch {
    /// Internal bus indices (0-based).
    pub from: usize,
    pub to: usize,
    pub r_pu: f64,
    pub x_pu: f64,
    pub b_pu: f64,
    /// Off-nominal tap ratio (1.0 for a line) and phase shift in radians.
    pub tap: f64,
    pub shift_rad: f64,
    pub in_service: bool,
}

impl Branch {
    pub fn z(&self) -> Complex64 {
        Complex64::new(self.r_pu, self.x_pu)
    }
}

/// The spanning tree of a radial feeder rooted at the slack bus.
#[derive(Debug, Clone)]
pub struct Radial {
    /// Buses in breadth-first order from the slack (`order[0]` is the slack).
    pub order: Vec<usize>,
    /// Parent bus of each bus (the slack is its own parent).
    pub parent: Vec<usize>,
    /// Index into `Network::branches` of the branch joining a bus to its parent (usize::MAX at the slack).
    pub parent_branch: Vec<usize>,
    /// `true` when the branch to the parent is oriented parent → child in the case file.
    pub forward: Vec<bool>,
}

#[derive(Debug, Clone)]
pub struct Network {
    pub name: String,
    pub file: String,
    pub base_mva: f64,
    pub buses: Vec<Bus>,
    pub branches: Vec<Branch>,
    pub gens: Vec<Gen>,
    /// The first reference bus: the angle reference and, on a feeder, the substation.
    pub slack: usize,
    /// Its voltage magnitude set-point (p.u.).
    pub slack_vm: f64,
    /// Every reference bus (V and angle fixed), `slack` first, then every PV bus (|V| and P fixed).
    pub refs: Vec<usize>,
    pub pv: Vec<usize>,
    /// Unit conversions applied while reading the case.
    pub conversions: Vec<String>,
    /// Present when the in-service branches form a tree fed from one source (a single reference
    /// bus, no PV bus): what the radial sweep and the DistFlow model need.
    pub radial: Option<Radial>,
    index: HashMap<usize, usize>,
}

impl Network {
    pub fn from_file(path: &Path) -> Result<Self> {
        Self::from_case(&MatpowerCase::from_file(path)?)
    }

    pub fn from_case(case: &MatpowerCase) -> Result<Self> {
        let cerr = |line: usize, msg: String| SimError::Case { file: case.file.clone(), line, msg };
        let used = |row: &crate::matpower::Row, what: &str, cols: &[(usize, &str)]| -> Result<()> {
            match cols.iter().find(|(c, _)| row.values[*c].is_nan()) {
                Some((_, name)) => Err(cerr(row.line, format!("{what} column {name} is NaN; the power flow needs it"))),
                None => Ok(()),
            }
        };
        let mut buses = Vec::with_capacity(case.bus.len());
        let mut index = HashMap::new();
        for row in &case.bus {
            used(
                row,
                "bus",
                &[
                    (bcol::BUS_I, "BUS_I"),
                    (bcol::BUS_TYPE, "BUS_TYPE"),
                    (bcol::PD, "PD"),
                    (bcol::QD, "QD"),
                    (bcol::GS, "GS"),
                    (bcol::BS, "BS"),
                    (bcol::VM, "VM"),
                    (bcol::VA, "VA"),
                    (bcol::BASE_KV, "BASE_KV"),
                ],
            )?;
            let v = &row.values;
            let id = v[bcol::BUS_I];
            if id < 1.0 || id.fract() != 0.0 {
                return Err(cerr(row.line, format!("bus number {id} is not a positive integer")));
            }
            let id = id as usize;
            let kind = match v[bcol::BUS_TYPE] as i64 {
                1 => BusKind::Pq,
                2 => BusKind::Pv,
                3 => BusKind::Slack,
                4 => return Err(cerr(row.line, format!("bus {id} is isolated (type 4); remove it from the case"))),
                t => return Err(cerr(row.line, format!("bus {id} has unknown type {t}"))),
            };
            if index.insert(id, buses.len()).is_some() {
                return Err(cerr(row.line, format!("bus number {id} appears twice")));
            }
            let base_kv = v[bcol::BASE_KV];
            if !(base_kv > 0.0) {
                return Err(cerr(row.line, format!("bus {id} has baseKV {base_kv}; a positive voltage is required")));
            }
            let (vm_pu, va_rad) = (v[bcol::VM], v[bcol::VA].to_radians());
            buses.push(Bus { id, kind, pd_mw: v[bcol::PD], qd_mvar: v[bcol::QD], gs_mw: v[bcol::GS], bs_mvar: v[bcol::BS], base_kv, vm_pu, va_rad });
        }
        let mut gens = Vec::new();
        let mut has_gen = vec![false; buses.len()];
        for row in &case.gen {
            used(row, "gen", &[(gc::GEN_BUS, "GEN_BUS"), (gc::PG, "PG"), (gc::QG, "QG"), (gc::QMAX, "QMAX"), (gc::QMIN, "QMIN"), (gc::VG, "VG"), (gc::GEN_STATUS, "GEN_STATUS")])?;
            let v = &row.values;
            let bus = v[gc::GEN_BUS];
            let Some(&i) = index.get(&(bus as usize)).filter(|_| bus.fract() == 0.0) else {
                return Err(cerr(row.line, format!("generator at unknown bus {bus}")));
            };
            if v[gc::GEN_STATUS] <= 0.0 {
                continue;
            }
            let vg = v[gc::VG];
            if !(vg > 0.5 && vg < 1.5) {
                return Err(cerr(row.line, format!("generator at bus {bus}: voltage set-point Vg = {vg} p.u. is not plausible")));
            }
            // MATPOWER: the generator's Vg sets the voltage of a PV or reference bus.
            if buses[i].kind != BusKind::Pq {
                buses[i].vm_pu = vg;
            }
            has_gen[i] = true;
            gens.push(Gen { bus: i, pg_mw: v[gc::PG], qg_mvar: v[gc::QG], qmax_mvar: v[gc::QMAX], qmin_mvar: v[gc::QMIN] });
        }
        // MATPOWER's bustypes: a PV or reference bus needs an in-service generator, else it is
        // PQ; with no reference bus left, the first PV bus becomes the reference.
        for (b, &g) in buses.iter_mut().zip(&has_gen) {
            if !g {
                b.kind = BusKind::Pq;
            }
        }
        let mut refs: Vec<usize> = (0..buses.len()).filter(|&i| buses[i].kind == BusKind::Slack).collect();
        let mut pv: Vec<usize> = (0..buses.len()).filter(|&i| buses[i].kind == BusKind::Pv).collect();
        if refs.is_empty() {
            if pv.is_empty() {
                return Err(SimError::Network {
                    file: case.file.clone(),
                    msg: "no reference (type 3) or PV (type 2) bus with an in-service generator: nothing sets the voltage".into(),
                });
            }
            let first = pv.remove(0);
            buses[first].kind = BusKind::Slack;
            refs.push(first);
        }
        let slack = refs[0];
        let slack_vm = buses[slack].vm_pu;
        if let Some(b) = buses.iter().find(|b| !(b.vm_pu > 0.5 && b.vm_pu < 1.5)) {
            return Err(SimError::Network { file: case.file.clone(), msg: format!("bus {}: voltage {} p.u. is not plausible", b.id, b.vm_pu) });
        }
        let mut branches = Vec::with_capacity(case.branch.len());
        for row in &case.branch {
            used(
                row,
                "branch",
                &[
                    (bc::F_BUS, "F_BUS"),
                    (bc::T_BUS, "T_BUS"),
                    (bc::BR_R, "BR_R"),
                    (bc::BR_X, "BR_X"),
                    (bc::BR_B, "BR_B"),
                    (bc::TAP, "TAP"),
                    (bc::SHIFT, "SHIFT"),
                    (bc::BR_STATUS, "BR_STATUS"),
                ],
            )?;
            let v = &row.values;
            let end = |col: usize| -> Result<usize> {
                let id = v[col];
                index.get(&(id as usize)).copied().filter(|_| id.fract() == 0.0).ok_or_else(|| cerr(row.line, format!("branch refers to unknown bus {id}")))
            };
            let from = end(bc::F_BUS)?;
            let to = end(bc::T_BUS)?;
            if from == to {
                return Err(cerr(row.line, format!("branch connects bus {} to itself", buses[from].id)));
            }
            let (r, x) = (v[bc::BR_R], v[bc::BR_X]);
            // MATPOWER takes any finite z with |z| > 0: a three-winding transformer's star
            // equivalent can have a leg with r slightly negative.
            if !(r.is_finite() && x.is_finite()) || (r == 0.0 && x == 0.0) {
                return Err(cerr(row.line, format!("branch {}-{} has impedance r={r}, x={x}; |z| > 0 is required", buses[from].id, buses[to].id)));
            }
            let tap = if v[bc::TAP] == 0.0 { 1.0 } else { v[bc::TAP] };
            branches.push(Branch { from, to, r_pu: r, x_pu: x, b_pu: v[bc::BR_B], tap, shift_rad: v[bc::SHIFT].to_radians(), in_service: v[bc::BR_STATUS] > 0.0 });
        }
        let mut net = Network {
            name: case.name.clone(),
            file: case.file.clone(),
            base_mva: case.base_mva,
            buses,
            branches,
            gens,
            slack,
            slack_vm,
            refs,
            pv,
            conversions: case.conversions.clone(),
            radial: None,
            index,
        };
        net.radial = net.build_radial();
        if let Some(b) = net.unreached() {
            return Err(SimError::Network { file: case.file.clone(), msg: format!("bus {} is not connected to any reference or PV bus by in-service branches", net.buses[b].id) });
        }
        Ok(net)
    }

    /// The radial tree, or an error saying why this network has none: for the radial sweep and
    /// the DistFlow SOCP, which need a tree fed from a single source.
    pub fn require_radial(&self) -> Result<&Radial> {
        let why = if self.refs.len() > 1 {
            format!("it has {} reference buses", self.refs.len())
        } else if let Some(&b) = self.pv.first() {
            format!("it has {} PV bus(es) (first: bus {})", self.pv.len(), self.buses[b].id)
        } else {
            match &self.radial {
                Some(r) => return Ok(r),
                None => "its in-service branches are meshed (they do not form a tree)".to_owned(),
            }
        };
        Err(SimError::Network { file: self.file.clone(), msg: format!("{} is not a single-source radial feeder: {why}; only Newton-Raphson solves it", self.name) })
    }

    /// Voltage sources: every reference bus, then every PV bus (the order of
    /// [`crate::powerflow::Solution::source_q_mvar`]).
    pub fn sources(&self) -> impl Iterator<Item = usize> + '_ {
        self.refs.iter().chain(&self.pv).copied()
    }

    /// Sources whose reactive output lies outside their generators' summed [Qmin, Qmax]. MATPOWER's
    /// runpf does not enforce the limits by default either; this reports them.
    pub fn q_limit_violations(&self, source_q_mvar: &[f64]) -> Vec<QLimitViolation> {
        self.sources()
            .zip(source_q_mvar)
            .filter_map(|(b, &q)| {
                let (lo, hi) = self.gens.iter().filter(|g| g.bus == b).fold((0.0, 0.0), |(lo, hi), g| (lo + g.qmin_mvar, hi + g.qmax_mvar));
                (q < lo - 1e-9 || q > hi + 1e-9).then_some(QLimitViolation { bus: self.buses[b].id, q_mvar: q, qmin_mvar: lo, qmax_mvar: hi })
            })
            .collect()
    }

    /// Opens or closes a branch (e.g. a tie line) and recomputes the radial tree.
    pub fn set_branch_status(&mut self, branch: usize, in_service: bool) {
        self.branches[branch].in_service = in_service;
        self.radial = self.build_radial();
    }

    pub fn n_bus(&self) -> usize {
        self.buses.len()
    }

    /// Internal index of an external bus number.
    pub fn bus_index(&self, id: usize) -> Option<usize> {
        self.index.get(&id).copied()
    }

    pub fn total_load_mw(&self) -> f64 {
        self.buses.iter().map(|b| b.pd_mw).sum()
    }

    /// Adjacency over in-service branches.
    fn neighbours(&self) -> Vec<Vec<(usize, usize)>> {
        let mut adj = vec![Vec::new(); self.n_bus()];
        for (k, br) in self.branches.iter().enumerate().filter(|(_, b)| b.in_service) {
            adj[br.from].push((br.to, k));
            adj[br.to].push((br.from, k));
        }
        adj
    }

    /// A bus no source reaches over in-service branches, if any.
    fn unreached(&self) -> Option<usize> {
        let adj = self.neighbours();
        let mut seen = vec![false; self.n_bus()];
        let mut stack: Vec<usize> = self.sources().collect();
        for &s in &stack {
            seen[s] = true;
        }
        while let Some(i) = stack.pop() {
            for &(j, _) in &adj[i] {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        seen.iter().position(|&s| !s)
    }

    fn build_radial(&self) -> Option<Radial> {
        let n = self.n_bus();
        let in_service = self.branches.iter().filter(|b| b.in_service).count();
        if in_service != n - 1 || self.refs.len() != 1 || !self.pv.is_empty() {
            return None;
        }
        let adj = self.neighbours();
        let mut parent = vec![usize::MAX; n];
        let mut parent_branch = vec![usize::MAX; n];
        let mut forward = vec![true; n];
        let mut order = Vec::with_capacity(n);
        parent[self.slack] = self.slack;
        order.push(self.slack);
        let mut head = 0;
        while head < order.len() {
            let i = order[head];
            head += 1;
            for &(j, k) in &adj[i] {
                if parent[j] == usize::MAX {
                    parent[j] = i;
                    parent_branch[j] = k;
                    forward[j] = self.branches[k].from == i;
                    order.push(j);
                }
            }
        }
        (order.len() == n).then_some(Radial { order, parent, parent_branch, forward })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case33() -> Network {
        Network::from_file(&crate::data_dir().join("networks/case33bw.m")).unwrap()
    }

    #[test]
    fn case33bw_reads_as_radial_with_open_ties() {
        let net = case33();
        assert_eq!(net.n_bus(), 33);
        assert_eq!(net.branches.len(), 37);
        assert_eq!(net.branches.iter().filter(|b| !b.in_service).count(), 5);
        assert_eq!(net.base_mva, 10.0);
        assert!((net.total_load_mw() - 3.715).abs() < 1e-9);
        let r = net.radial.as_ref().expect("radial");
        assert_eq!(r.order[0], net.slack);
        assert_eq!(net.conversions.len(), 2);
    }

    #[test]
    fn case118zh_reads_with_15_open_ties() {
        let net = Network::from_file(&crate::data_dir().join("networks/case118zh.m")).unwrap();
        assert_eq!(net.n_bus(), 118);
        assert_eq!(net.branches.iter().filter(|b| !b.in_service).count(), 15);
        assert!((net.total_load_mw() - 22.7097).abs() < 1e-4); // 22,709.7 kW per the data README
        assert!(net.radial.is_some());
    }
}
