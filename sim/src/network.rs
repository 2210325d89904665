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
    /// External (MATPOWER) bus number, 1-based in both shipped cases.
    pub id: usize,
    pub kind: BusKind,
    pub pd_mw: f64,
    pub qd_mvar: f64,
    /// Shunt conductance/susceptance in MW/MVAr consumed/injected at 1 p.u.
    pub gs_mw: f64,
    pub bs_mvar: f64,
    pub base_kv: f64,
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
    /// Buses in breadth-first order from the slack (order[0] is the slack).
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
    pub slack: usize,
    /// Slack voltage magnitude set point (p.u.), from the generator at the slack bus.
    pub slack_vm: f64,
    /// Unit conversions applied while reading the case.
    pub conversions: Vec<String>,
    /// Present when the in-service branches form a tree.
    pub radial: Option<Radial>,
    index: HashMap<usize, usize>,
}

impl Network {
    pub fn from_file(path: &Path) -> Result<Self> {
        Self::from_case(&MatpowerCase::from_file(path)?)
    }

    pub fn from_case(case: &MatpowerCase) -> Result<Self> {
        let cerr = |line: usize, msg: String| SimError::Case { file: case.file.clone(), line, msg };
        let mut buses = Vec::with_capacity(case.bus.len());
        let mut index = HashMap::new();
        for row in &case.bus {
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
            buses.push(Bus { id, kind, pd_mw: v[bcol::PD], qd_mvar: v[bcol::QD], gs_mw: v[bcol::GS], bs_mvar: v[bcol::BS], base_kv });
        }
        let slacks: Vec<usize> = (0..buses.len()).filter(|&i| buses[i].kind == BusKind::Slack).collect();
        let slack = match slacks.as_slice() {
            [s] => *s,
            [] => return Err(cerr(case.bus[0].line, "no slack bus (type 3)".into())),
            _ => {
                let ids: Vec<usize> = slacks.iter().map(|&i| buses[i].id).collect();
                return Err(cerr(case.bus[slacks[1]].line, format!("more than one slack bus: {ids:?}")));
            }
        };
        if buses.iter().any(|b| b.kind == BusKind::Pv) {
            // The feeders here have one source; PV buses would need Q limits and a PV-bus sweep.
            let b = buses.iter().find(|b| b.kind == BusKind::Pv).unwrap();
            return Err(SimError::Network { file: case.file.clone(), msg: format!("bus {} is a PV bus; only radial feeders with a single slack source are supported", b.id) });
        }
        let mut slack_vm = case.bus.iter().find(|r| r.values[bcol::BUS_I] as usize == buses[slack].id).map(|r| r.values[bcol::VM]).unwrap_or(1.0);
        for row in &case.gen {
            let v = &row.values;
            let bus = v[gc::GEN_BUS] as usize;
            let Some(&i) = index.get(&bus) else {
                return Err(cerr(row.line, format!("generator at unknown bus {bus}")));
            };
            if v[gc::GEN_STATUS] > 0.0 {
                if i != slack {
                    return Err(SimError::Network {
                        file: case.file.clone(),
                        msg: format!("in-service generator at bus {bus}, which is not the slack; only the substation source is supported"),
                    });
                }
                // Pg and Qg at the slack are outputs of the power flow; only Vg is an input.
                slack_vm = v[gc::VG];
            }
        }
        if !(slack_vm > 0.5 && slack_vm < 1.5) {
            return Err(SimError::Network { file: case.file.clone(), msg: format!("slack voltage set point {slack_vm} p.u. is not plausible") });
        }
        let mut branches = Vec::with_capacity(case.branch.len());
        for row in &case.branch {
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
            if r < 0.0 || (r == 0.0 && x == 0.0) {
                return Err(cerr(row.line, format!("branch {}-{} has impedance r={r}, x={x}; r must be >= 0 and |z| > 0", buses[from].id, buses[to].id)));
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
            slack,
            slack_vm,
            conversions: case.conversions.clone(),
            radial: None,
            index,
        };
        net.radial = net.build_radial();
        if !net.connected() {
            return Err(SimError::Network { file: case.file.clone(), msg: "in-service branches do not connect every bus to the slack".into() });
        }
        Ok(net)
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

    fn connected(&self) -> bool {
        let adj = self.neighbours();
        let mut seen = vec![false; self.n_bus()];
        let mut stack = vec![self.slack];
        seen[self.slack] = true;
        while let Some(i) = stack.pop() {
            for &(j, _) in &adj[i] {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        seen.iter().all(|&s| s)
    }

    fn build_radial(&self) -> Option<Radial> {
        let n = self.n_bus();
        let in_service = self.branches.iter().filter(|b| b.in_service).count();
        if in_service != n - 1 {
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
