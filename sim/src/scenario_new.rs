//! A scenario for any feeder (`sa2co scenario new`): devices placed, sized and the load scaled by
//! the rules the shipped scenarios state, written as a commented TOML the user can edit.
//!
//! * Placement (`zh118.toml`'s rule): base-case AC power flow at the case's nominal loads, buses
//!   sorted by |V| (lowest first), a bus taken when it is at least `min_distance` branches from
//!   every bus already taken; ESS first, then WT, then PV. Sources (reference and PV buses) are
//!   never taken.
//! * Sizes: `ieee33.toml`'s shares of its feeder's annual peak (0.75 × 3.715 MW): ESS 550 kW in
//!   all (4 h of storage), WT 800 kW, PV 500 kW; split evenly, rounded to 10 kW.
//! * `load_scale`: the largest multiple of 0.05 (≤ 1) at which the idle feeder, with its WT and
//!   PV, stays inside the limits in every hour of the training period (never the test period),
//!   unless the request sets it (a feeder that no scale keeps inside, loaded at noon beyond its
//!   limits and pushed above them by its PV at night's low load, say).
//! * Tariff: the mean GB day-ahead price over the training period, as `ieee33.toml` chose it;
//!   `cost_scale_gbp` in proportion to the peak, 100 £ at ieee33's.

use crate::env::{rollout, Env};
use crate::error::{Result, SimError};
use crate::network::Network;
use crate::powerflow::{self, Injections, Method};
use crate::scenario::{Peaks, PeriodName, Scenario};
use crate::timeseries::{Column, GbSeries};
use std::collections::VecDeque;
use std::fmt::Write;

/// ieee33's peak (MW) and its devices' totals (kW), the proportions every new scenario keeps.
const IEEE33_PEAK_MW: f64 = 0.75 * 3.715;
const IEEE33_ESS_KW: f64 = 550.0;
const IEEE33_WT_KW: f64 = 800.0;
const IEEE33_PV_KW: f64 = 500.0;
const ESS_HOURS: f64 = 4.0;
const IEEE33_COST_SCALE_GBP: f64 = 100.0;
/// The shipped scenarios' periods and limits.
const TRAIN: (&str, &str) = ("2019-09-21", "2019-10-10");
const TEST: (&str, &str) = ("2020-04-13", "2020-08-30");
/// Held out: the 20 days before training.
const VALIDATION: (&str, &str) = ("2019-09-01", "2019-09-20");
const VMIN: f64 = 0.95;
const VMAX: f64 = 1.05;

/// What the user asks for.
#[derive(Debug, Clone)]
pub struct Request {
    pub name: String,
    /// The network and series paths as the TOML will write them (relative to the TOML's folder).
    pub network_path: String,
    pub series_path: String,
    pub n_ess: usize,
    pub n_wt: usize,
    pub n_pv: usize,
    /// Fewest branches between two devices.
    pub min_distance: usize,
    /// The load scale, instead of the search for the largest that keeps the idle feeder inside.
    pub load_scale: Option<f64>,
}

/// A device: external bus number, rating (kW) and, for an ESS, energy (kWh).
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    pub bus: usize,
    pub base_vm: f64,
    pub kw: f64,
    pub kwh: f64,
}

/// The designed scenario; [`Draft::toml`] writes it.
#[derive(Debug, Clone)]
pub struct Draft {
    pub req: Request,
    pub case_file: String,
    pub nominal_mw: f64,
    pub base_min_vm: (usize, f64),
    pub load_scale: f64,
    /// The series' largest values, stated in `[scaling]` as the scenario's peaks.
    pub peaks: Peaks,
    pub grid_price: f64,
    pub cost_scale: f64,
    pub ess: Vec<Placed>,
    pub wt: Vec<Placed>,
    pub pv: Vec<Placed>,
    /// Idle feeder over the training period at the chosen scale: (min, max) |V|, and the hours
    /// with a bus outside the limits (0 unless the request set the scale).
    pub idle_train_vm: (f64, f64),
    pub idle_train_unsafe_hours: usize,
    /// What `[guard]` says: `None` lets the guard take every bus the stress test breaks.
    pub high_risk_count: Option<usize>,
    /// The comment above `[guard]`.
    pub guard_note: String,
}

impl Draft {
    /// Places and sizes the devices and chooses `load_scale` (see the module's rules).
    pub fn design(req: Request, net: &Network, series: &GbSeries) -> Result<Self> {
        let nerr = |msg: String| SimError::Network { file: net.file.clone(), msg };
        let counts = [req.n_ess, req.n_wt, req.n_pv];
        if req.n_ess == 0 {
            return Err(nerr("a scenario needs at least one ESS (--ess)".into()));
        }
        let base = powerflow::run(net, &Injections::from_loads(net, 1.0), Method::Auto)?;
        let buses = place(net, &base.vm_pu, counts.iter().sum(), req.min_distance).map_err(nerr)?;
        let nominal_mw = net.total_load_mw();
        let (imin, vmin) = base.min_vm();
        let mut draft = Draft {
            case_file: net.file.clone(),
            nominal_mw,
            base_min_vm: (net.buses[imin].id, vmin),
            load_scale: 0.0,
            peaks: Peaks { load_mw: series.peak(Column::Load), wind_mw: series.peak(Column::Wind), solar_mw: series.peak(Column::Solar) },
            grid_price: 0.0,
            cost_scale: 0.0,
            ess: Vec::new(),
            wt: Vec::new(),
            pv: Vec::new(),
            idle_train_vm: (0.0, 0.0),
            idle_train_unsafe_hours: 0,
            high_risk_count: None,
            guard_note: String::new(),
            req,
        };
        let at = |k: usize| (net.buses[buses[k]].id, base.vm_pu[buses[k]]);
        let given = draft.req.load_scale;
        if let Some(x) = given {
            if !(x > 0.0 && x.is_finite()) {
                return Err(nerr(format!("--load-scale {x}: expected a positive number")));
            }
        }
        let scales: Vec<f64> = match given {
            Some(x) => vec![x],
            None => (1..=20).rev().map(|step| step as f64 * 0.05).collect(),
        };
        for scale in scales {
            draft.size(scale, &at);
            let sc = draft.scenario(net, series)?;
            let mut env = Env::new(&sc, PeriodName::Train)?;
            let idle = vec![0.0; sc.ess.len()];
            let sum = rollout(&mut env, |_| idle.clone())?;
            if sum.violations == 0 || given.is_some() {
                draft.idle_train_vm = (sum.min_vm_pu, sum.max_vm_pu);
                draft.idle_train_unsafe_hours = sum.hours_outside_limits;
                let p = sc.profile(PeriodName::Train)?;
                draft.grid_price = (p.price[..p.hours()].iter().sum::<f64>() / p.hours() as f64 * 100.0).round() / 100.0;
                return Ok(draft);
            }
        }
        Err(nerr(format!(
            "no load_scale in 0.05..1 keeps the idle feeder inside {VMIN}..{VMAX} p.u. over the training period; give one (--load-scale X), or edit the devices or limits by hand"
        )))
    }

    /// The comment on `load_scale`: how it was chosen and where the idle feeder is at it.
    fn scale_note(&self) -> String {
        let (lo, hi) = self.idle_train_vm;
        match self.req.load_scale {
            None => {
                format!("# load_scale: the largest multiple of 0.05 at which the idle feeder stays inside the limits in\n# every training hour ({lo:.4} .. {hi:.4} p.u. there).\n")
            }
            Some(_) => format!(
                "# load_scale: as given (--load-scale); the idle feeder is at {lo:.4} .. {hi:.4} p.u. over the training\n# period, outside the limits in {} of its hours.\n",
                self.idle_train_unsafe_hours
            ),
        }
    }

    fn size(&mut self, scale: f64, at: &impl Fn(usize) -> (usize, f64)) {
        let peak = scale * self.nominal_mw;
        let share = |total_kw: f64, n: usize| (total_kw * peak / IEEE33_PEAK_MW / n.max(1) as f64 / 10.0).round().max(1.0) * 10.0;
        let (ess_kw, wt_kw, pv_kw) = (share(IEEE33_ESS_KW, self.req.n_ess), share(IEEE33_WT_KW, self.req.n_wt), share(IEEE33_PV_KW, self.req.n_pv));
        let unit = |k: usize, kw: f64, kwh: f64| {
            let (bus, base_vm) = at(k);
            Placed { bus, base_vm, kw, kwh }
        };
        let (ne, nw) = (self.req.n_ess, self.req.n_wt);
        self.ess = (0..ne).map(|k| unit(k, ess_kw, ess_kw * ESS_HOURS)).collect();
        self.wt = (ne..ne + nw).map(|k| unit(k, wt_kw, 0.0)).collect();
        self.pv = (ne + nw..ne + nw + self.req.n_pv).map(|k| unit(k, pv_kw, 0.0)).collect();
        self.load_scale = scale;
        self.cost_scale = (IEEE33_COST_SCALE_GBP * peak / IEEE33_PEAK_MW / 10.0).round().max(1.0) * 10.0;
    }

    /// The scenario this draft describes, read back through the same parser a file goes through.
    pub fn scenario(&self, net: &Network, series: &GbSeries) -> Result<Scenario> {
        Scenario::parse(&self.toml(), &format!("{}.toml", self.req.name), |_, _| Ok((net.clone(), series.clone())))
    }

    /// The commented TOML.
    pub fn toml(&self) -> String {
        let r = &self.req;
        let list = |v: &[Placed]| v.iter().map(|p| format!("{} ({:.4})", p.bus, p.base_vm)).collect::<Vec<_>>().join(", ");
        let mut s = String::new();
        let _ = write!(
            s,
            "# Generated by `sa2co scenario new --network {case} --ess {ne} --wt {nw} --pv {np}`; edit freely.\n\
             #\n\
             # Devices sit where the feeder is weakest (the rule of zh118.toml): the AC power flow of the case at\n\
             # its nominal loads (min |V| {vmin:.4} p.u. at bus {vbus}), buses sorted by |V|, a bus taken when it is at\n\
             # least {d} branches from every bus already taken; ESS first, then WT, then PV. Base-case |V|:\n\
             # ESS {ess}\n\
             # WT {wt}\n\
             # PV {pv}\n\
             # Sizes keep ieee33.toml's shares of its annual peak (ESS 550 kW with 4 h of storage, WT 800 kW,\n\
             # PV 500 kW at a 2.786 MW peak), here of {peak:.3} MW (load_scale x {nom:.3} MW nominal), split evenly.\n\
             name = \"{name}\"\n\
             network = \"{net}\"\n\
             series = \"{series}\"\n\n\
             # bus load(t) = nominal Pd, Qd x load_scale x load_mw(t) / peak(load_mw);\n\
             # WT(t) = rating x wind_mw(t) / peak(wind_mw); PV(t) = rating x solar_mw(t) / peak(solar_mw).\n\
             {scale_note}\
             [scaling]\n\
             load_scale = {scale}\n\
             # The series' largest values stand for a unit's full output and the feeder's peak load, stated\n\
             # once so that they are constants of the scenario.\n\
             peaks = {{ load_mw = {lp:?}, wind_mw = {wp:?}, solar_mw = {sp:?} }}\n\n\
             # Eq. 11 on every bus but the slack.\n\
             [limits]\n\
             vmin_pu = {VMIN}\n\
             vmax_pu = {VMAX}\n\n\
             # C_r of eq. 1: the mean GB day-ahead price over the training period.\n\
             [tariff]\n\
             grid_price_gbp_per_mwh = {price}\n\n\
             # Eq. 14 (see ieee33.toml); C_W in proportion to the peak, 100 GBP at ieee33's.\n\
             [reward]\n\
             cost_scale_gbp = {cost:.1}\n\
             violation_penalty = 1.0\n\
             baseline = \"idle\"\n\n\
             {guard_note}\
             [guard]\n\
             {guard}\n\
             [periods.train]\n\
             start = \"{t0}\"\n\
             end = \"{t1}\"\n\n\
             [periods.test]\n\
             start = \"{s0}\"\n\
             end = \"{s1}\"\n\n\
             [periods.validation]\n\
             start = \"{v0}\"\n\
             end = \"{v1}\"\n\n\
             [ess_defaults]\n\
             soe_min = 0.1\n\
             soe_max = 0.9\n\
             soe_init = 0.1\n\
             eta_ch = 0.95\n\
             eta_dis = 0.95\n",
            case = self.case_file,
            ne = r.n_ess,
            nw = r.n_wt,
            np = r.n_pv,
            vmin = self.base_min_vm.1,
            vbus = self.base_min_vm.0,
            d = r.min_distance,
            ess = list(&self.ess),
            wt = list(&self.wt),
            pv = list(&self.pv),
            peak = self.load_scale * self.nominal_mw,
            nom = self.nominal_mw,
            name = r.name,
            net = r.network_path,
            series = r.series_path,
            scale_note = self.scale_note(),
            // A searched scale is a multiple of 0.05; a given one is written as it was given.
            scale = if self.req.load_scale.is_some() { format!("{}", self.load_scale) } else { format!("{:.2}", self.load_scale) },
            lp = self.peaks.load_mw,
            wp = self.peaks.wind_mw,
            sp = self.peaks.solar_mw,
            price = self.grid_price,
            cost = self.cost_scale,
            guard_note = self.guard_note,
            guard = self.high_risk_count.map(|k| format!("high_risk_buses = {k}\n")).unwrap_or_default(),
            t0 = TRAIN.0,
            t1 = TRAIN.1,
            s0 = TEST.0,
            s1 = TEST.1,
            v0 = VALIDATION.0,
            v1 = VALIDATION.1,
        );
        for (k, e) in self.ess.iter().enumerate() {
            let _ = write!(s, "\n[[ess]]\nname = \"ESS{}\"\nbus = {}\np_max_kw = {}\ne_kwh = {}\n", k + 1, e.bus, e.kw, e.kwh);
        }
        for (what, tag, list) in [("wt", "WT", &self.wt), ("pv", "PV", &self.pv)] {
            for (k, u) in list.iter().enumerate() {
                let _ = write!(s, "\n[[{what}]]\nname = \"{tag}{}\"\nbus = {}\nrating_kw = {}\n", k + 1, u.bus, u.kw);
            }
        }
        s
    }
}

/// The `count` weakest buses, each at least `min_distance` branches from the others, weakest
/// first; sources are skipped.
fn place(net: &Network, vm: &[f64], count: usize, min_distance: usize) -> std::result::Result<Vec<usize>, String> {
    let mut adj = vec![Vec::new(); net.n_bus()];
    for b in net.branches.iter().filter(|b| b.in_service) {
        adj[b.from].push(b.to);
        adj[b.to].push(b.from);
    }
    let sources: Vec<usize> = net.sources().collect();
    let mut order: Vec<usize> = (0..net.n_bus()).filter(|i| !sources.contains(i)).collect();
    order.sort_by(|&a, &b| vm[a].total_cmp(&vm[b]));
    // Hop distance to the nearest bus taken so far, updated by a BFS from each new one.
    let mut dist = vec![usize::MAX; net.n_bus()];
    let mut taken = Vec::new();
    for i in order {
        if taken.len() == count {
            break;
        }
        if dist[i] < min_distance {
            continue;
        }
        taken.push(i);
        let mut queue = VecDeque::from([(i, 0)]);
        dist[i] = 0;
        while let Some((j, d)) = queue.pop_front() {
            for &k in &adj[j] {
                if d + 1 < dist[k] {
                    dist[k] = d + 1;
                    queue.push_back((k, d + 1));
                }
            }
        }
    }
    if taken.len() < count {
        return Err(format!("only {} buses lie {min_distance} or more branches apart; ask for fewer devices or a smaller --min-distance", taken.len()));
    }
    Ok(taken)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_reproduces_zh118s_buses() {
        // zh118.toml lists the buses its rule chose by hand; the code must find the same ones.
        let net = Network::from_file(&crate::data_dir().join("networks/case118zh.m")).unwrap();
        let s = powerflow::run(&net, &Injections::from_loads(&net, 1.0), Method::Auto).unwrap();
        let ids: Vec<usize> = place(&net, &s.vm_pu, 19, 3).unwrap().iter().map(|&i| net.buses[i].id).collect();
        assert_eq!(ids, [77, 74, 71, 111, 113, 54, 51, 108, 48, 68, 34, 99, 105, 96, 95, 85, 82, 46, 89]);
    }

    #[test]
    fn too_many_devices_are_refused() {
        let net = Network::from_file(&crate::data_dir().join("networks/case4_dist.m")).unwrap();
        let vm = vec![1.0; net.n_bus()];
        let e = place(&net, &vm, 3, 3).unwrap_err();
        assert!(e.contains("only"), "{e}");
    }
}
