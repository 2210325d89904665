//! Scenarios: a network, its devices, limits, tariffs and data periods, read from TOML.
//!
//! Paths inside a scenario are relative to the scenario file. Device ratings are written in kW
//! and kWh (as in the paper's Table I) and held in MW and MWh.

use crate::error::{read_file, Result, SimError};
use crate::ess::EssParams;
use crate::network::Network;
use crate::timeseries::{day_start, Column, GbSeries, Window};
use chrono::{DateTime, NaiveDate, Utc};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Hours of price look-ahead in the observation (eq. 12: the present price and 23 more); a wire constant.
pub use sa2co_core::PRICE_HORIZON;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    network: PathBuf,
    series: PathBuf,
    limits: Limits,
    scaling: Scaling,
    tariff: Tariff,
    reward: RewardParams,
    periods: Periods,
    ess_defaults: EssDefaults,
    ess: Vec<EssEntry>,
    #[serde(default)]
    guard: GuardParams,
    #[serde(default)]
    wt: Vec<UnitEntry>,
    #[serde(default)]
    pv: Vec<UnitEntry>,
}

/// Voltage limits of eq. 11, p.u., on every bus except the slack.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub vmin_pu: f64,
    pub vmax_pu: f64,
}

impl Limits {
    /// Number of buses outside [vmin, vmax]: the frequency δ of eq. 14 counts these.
    pub fn violations(&self, vm: &[f64]) -> usize {
        vm.iter().filter(|&&v| v < self.vmin_pu || v > self.vmax_pu).count()
    }

    /// Largest distance outside the limits, p.u. (0 when inside).
    pub fn worst_violation(&self, vm: &[f64]) -> f64 {
        self.violation(vm).worst_pu
    }

    /// How far `vm` lies outside the limits: the count, the largest distance and the depth below
    /// and above.
    pub fn violation(&self, vm: &[f64]) -> Violation {
        let mut v = Violation::default();
        for &x in vm {
            let (below, above) = ((self.vmin_pu - x).max(0.0), (x - self.vmax_pu).max(0.0));
            v.buses += usize::from(below > 0.0 || above > 0.0);
            v.worst_pu = v.worst_pu.max(below).max(above);
            v.below_pu += below;
            v.above_pu += above;
        }
        v
    }
}

/// How far one voltage profile lies outside the limits.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Violation {
    /// Buses outside the limits.
    pub buses: usize,
    /// Largest distance of a bus outside the limits, p.u.
    pub worst_pu: f64,
    /// Σ over buses of (V_min − |V|)⁺ and of (|V| − V_max)⁺, p.u.
    pub below_pu: f64,
    pub above_pu: f64,
}

impl Violation {
    /// Every bus outside by an unknown amount: a power flow that failed, or a command that was not run.
    pub fn unknown(n_bus: usize) -> Self {
        Violation { buses: n_bus, worst_pu: f64::INFINITY, below_pu: f64::INFINITY, above_pu: f64::INFINITY }
    }

    pub fn total_pu(&self) -> f64 {
        self.below_pu + self.above_pu
    }

    /// Least harm: the smaller largest violation, then the smaller total.
    pub fn less_harm_than(&self, other: &Violation) -> bool {
        (self.worst_pu, self.total_pu()) < (other.worst_pu, other.total_pu())
    }
}

/// How the GB shapes become bus powers. `peak` is the scenario's stated [`Peaks`], or, without
/// them, the column's maximum over the whole series file.
///
/// bus load(t) = nominal Pd, Qd × load_scale × load_mw(t) / peak(load_mw);
/// WT(t) = rating × wind_mw(t) / peak(wind_mw); PV(t) = rating × solar_mw(t) / peak(solar_mw);
/// WT and PV at unity power factor; C_e(t) = price_scale × GB day-ahead price(t).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scaling {
    pub load_scale: f64,
    /// Multiplies the day-ahead price series (1 when absent): the one price factor a
    /// calibrated scenario fits (`scenarios/ieee33-paper.toml`).
    #[serde(default = "unit_scale")]
    pub price_scale: f64,
    /// The GB outputs that stand for a unit's rating (and the feeder's peak load). Stated, they
    /// are constants of the scenario: no value of the series after the training period changes
    /// what a learner sees in training.
    #[serde(default)]
    pub peaks: Option<Peaks>,
}

/// The GB series' values that map to a rating, MW.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Peaks {
    pub load_mw: f64,
    pub wind_mw: f64,
    pub solar_mw: f64,
}

fn unit_scale() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tariff {
    /// C_r of eq. 1: the constant price of power drawn at the grid connection, £/MWh.
    pub grid_price_gbp_per_mwh: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardParams {
    /// C_W of eq. 14, £.
    pub cost_scale_gbp: f64,
    /// δ of eq. 14 per bus outside its voltage limits.
    pub violation_penalty: f64,
    /// What the cost term of eq. 14 is measured from.
    #[serde(default)]
    pub baseline: RewardBaseline,
}

/// The cost term of the reward: eq. 14's cost itself, or its excess over the same hour with
/// every ESS idle. The idle cost depends on the hour's data alone, never on the policy, so both
/// rewards rank every policy alike (their returns differ by the same amount for all); but the
/// feeder's own cost is some 30 times what the ESS can change, and without it the critics fit
/// values near zero instead of a large exogenous term the action barely moves.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardBaseline {
    #[default]
    None,
    Idle,
}

/// How the security-assessment network picks its high-risk buses (see `sa2co_guard::risk`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuardParams {
    /// How many buses to watch; when absent, every bus that the stress test takes outside the limits.
    pub high_risk_buses: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Periods {
    train: DateRange,
    test: DateRange,
    /// Days held out of training and test, on which settings are chosen.
    validation: Option<DateRange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DateRange {
    start: String,
    end: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EssDefaults {
    soe_min: f64,
    soe_max: f64,
    soe_init: f64,
    eta_ch: f64,
    eta_dis: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EssEntry {
    name: String,
    bus: usize,
    p_max_kw: f64,
    e_kwh: f64,
    soe_min: Option<f64>,
    soe_max: Option<f64>,
    soe_init: Option<f64>,
    eta_ch: Option<f64>,
    eta_dis: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct UnitEntry {
    name: String,
    bus: usize,
    rating_kw: f64,
}

/// A wind turbine or PV plant: a rated source following the GB shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Unit {
    pub name: String,
    /// External bus number.
    pub bus: usize,
    pub rating_mw: f64,
}

pub use sa2co_core::PeriodName;

/// Whole UTC days, first and last inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Period {
    pub first: NaiveDate,
    pub last: NaiveDate,
}

impl Period {
    pub fn start(&self) -> DateTime<Utc> {
        day_start(self.first)
    }
    pub fn days(&self) -> usize {
        (self.last - self.first).num_days() as usize + 1
    }
    pub fn hours(&self) -> usize {
        24 * self.days()
    }
}

#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: String,
    pub name: String,
    pub network: Network,
    pub series: GbSeries,
    pub limits: Limits,
    pub scaling: Scaling,
    pub tariff: Tariff,
    pub reward: RewardParams,
    pub guard: GuardParams,
    pub train: Period,
    pub test: Period,
    pub validation: Option<Period>,
    pub ess: Vec<EssParams>,
    pub wt: Vec<Unit>,
    pub pv: Vec<Unit>,
    /// Multipliers on the series of every period, 1 unless a command asks for a stress.
    pub stress: Stress,
}

/// A seasonal stress: every hour's load and renewable output multiplied, after the scenario's
/// own scaling (so a stressed series is the original times the factor, bit for bit).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, Deserialize)]
pub struct Stress {
    pub load: f64,
    pub renewable: f64,
}

impl Default for Stress {
    fn default() -> Self {
        Stress { load: 1.0, renewable: 1.0 }
    }
}

/// Per-hour shapes for one period, already scaled: what the environment reads each step.
#[derive(Debug, Clone)]
pub struct Profile {
    pub period: Period,
    /// Load multiplier on the case's nominal Pd/Qd, per hour (length hours + 23).
    pub load_factor: Vec<f64>,
    /// Per-unit-of-rating WT and PV output, per hour.
    pub wind_factor: Vec<f64>,
    pub solar_factor: Vec<f64>,
    /// C_e(t), £/MWh.
    pub price: Vec<f64>,
    /// Cells filled by interpolation inside this window.
    pub window: Window,
}

impl Profile {
    pub fn hours(&self) -> usize {
        self.period.hours()
    }
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Self> {
        let text = read_file(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &path.display().to_string(), |network, series| Ok((Network::from_file(&dir.join(network))?, GbSeries::from_file(&dir.join(series))?)))
    }

    /// A scenario from its TOML text (`file` names it in errors). `data(network, series)` reads
    /// the two files it names, as written (relative to the scenario file), so that a caller
    /// can keep them loaded: the fuzz target does.
    pub fn parse(text: &str, file: &str, data: impl FnOnce(&Path, &Path) -> Result<(Network, GbSeries)>) -> Result<Self> {
        let file = file.to_string();
        let err = |msg: String| SimError::Scenario { file: file.clone(), msg };
        let raw: ScenarioFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let (network, series) = data(Path::new(&raw.network), Path::new(&raw.series))?;

        let l = raw.limits;
        if !(l.vmin_pu > 0.5 && l.vmin_pu < l.vmax_pu && l.vmax_pu < 1.5) {
            return Err(err(format!("limits: need 0.5 < vmin_pu < vmax_pu < 1.5, got vmin_pu={} vmax_pu={}", l.vmin_pu, l.vmax_pu)));
        }
        let positive = |v: f64, what: &str| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(err(format!("{what} must be positive, got {v}"))) };
        positive(raw.scaling.load_scale, "scaling.load_scale")?;
        positive(raw.scaling.price_scale, "scaling.price_scale")?;
        if let Some(p) = raw.scaling.peaks {
            positive(p.load_mw, "scaling.peaks.load_mw")?;
            positive(p.wind_mw, "scaling.peaks.wind_mw")?;
            positive(p.solar_mw, "scaling.peaks.solar_mw")?;
        }
        positive(raw.reward.cost_scale_gbp, "reward.cost_scale_gbp")?;
        if !(raw.reward.violation_penalty >= 0.0) {
            return Err(err(format!("reward.violation_penalty must be >= 0, got {}", raw.reward.violation_penalty)));
        }
        if !raw.tariff.grid_price_gbp_per_mwh.is_finite() {
            return Err(err("tariff.grid_price_gbp_per_mwh must be a finite number".into()));
        }
        let check_bus = |what: &str, name: &str, bus: usize| -> Result<()> {
            match network.bus_index(bus) {
                None => Err(err(format!("{what} '{name}': bus {bus} is not in {} (buses are numbered 1..{})", network.file, network.n_bus()))),
                Some(i) if i == network.slack => Err(err(format!("{what} '{name}': bus {bus} is the slack bus"))),
                Some(_) => Ok(()),
            }
        };
        let d = &raw.ess_defaults;
        let mut ess = Vec::new();
        for e in &raw.ess {
            check_bus("ess", &e.name, e.bus)?;
            let p = EssParams {
                name: e.name.clone(),
                bus: e.bus,
                p_max_mw: e.p_max_kw / 1e3,
                e_mwh: e.e_kwh / 1e3,
                soe_min: e.soe_min.unwrap_or(d.soe_min),
                soe_max: e.soe_max.unwrap_or(d.soe_max),
                soe_init: e.soe_init.unwrap_or(d.soe_init),
                eta_ch: e.eta_ch.unwrap_or(d.eta_ch),
                eta_dis: e.eta_dis.unwrap_or(d.eta_dis),
            };
            p.validate().map_err(|m| err(format!("ess {m}")))?;
            ess.push(p);
        }
        if let Some(n) = raw.guard.high_risk_buses {
            if n == 0 || n >= network.n_bus() {
                return Err(err(format!("guard.high_risk_buses must be in 1..{}, got {n}", network.n_bus() - 1)));
            }
        }
        if ess.is_empty() {
            return Err(err("no [[ess]] entries".into()));
        }
        let units = |what: &str, list: &[UnitEntry]| -> Result<Vec<Unit>> {
            list.iter()
                .map(|u| {
                    check_bus(what, &u.name, u.bus)?;
                    positive(u.rating_kw, &format!("{what} '{}': rating_kw", u.name))?;
                    Ok(Unit { name: u.name.clone(), bus: u.bus, rating_mw: u.rating_kw / 1e3 })
                })
                .collect()
        };
        let wt = units("wt", &raw.wt)?;
        let pv = units("pv", &raw.pv)?;
        let period = |what: &str, r: &DateRange| -> Result<Period> {
            let date = |field: &str, s: &str| NaiveDate::parse_from_str(s, "%Y-%m-%d").map_err(|_| err(format!("periods.{what}.{field} = '{s}' is not a YYYY-MM-DD date")));
            let p = Period { first: date("start", &r.start)?, last: date("end", &r.end)? };
            if p.last < p.first {
                return Err(err(format!("periods.{what}: end {} is before start {}", p.last, p.first)));
            }
            Ok(p)
        };
        let train = period("train", &raw.periods.train)?;
        let test = period("test", &raw.periods.test)?;
        let validation = raw.periods.validation.as_ref().map(|r| period("validation", r)).transpose()?;
        if let Some(v) = validation {
            for (name, p) in [("train", train), ("test", test)] {
                if v.first <= p.last && p.first <= v.last {
                    return Err(err(format!(
                        "periods.validation ({} .. {}) overlaps periods.{name} ({} .. {}): held-out days must be neither trained nor tested on",
                        v.first, v.last, p.first, p.last
                    )));
                }
            }
        }
        let sc = Scenario {
            file: file.clone(),
            name: raw.name,
            network,
            series,
            limits: l,
            scaling: raw.scaling,
            tariff: raw.tariff,
            reward: raw.reward,
            guard: raw.guard,
            train,
            test,
            validation,
            ess,
            wt,
            pv,
            stress: Stress::default(),
        };
        // Refuse now, not mid-training, a period the data cannot cover.
        for which in [PeriodName::Train, PeriodName::Test].into_iter().chain(sc.validation.map(|_| PeriodName::Validation)) {
            sc.profile(which).map_err(|e| err(format!("periods.{which}: {e}")))?;
        }
        Ok(sc)
    }

    /// The scenario in `path` under a command's `--load-scale` and `--renewable-scale`.
    pub fn load_with(path: &Path, stress: &sa2co_core::StressArgs) -> Result<Self> {
        Self::load(path)?.with_stress(stress.load_scale, stress.renewable_scale)
    }

    /// The same scenario with its series stressed; factors must be finite and non-negative.
    pub fn with_stress(mut self, load: f64, renewable: f64) -> Result<Self> {
        for (flag, x) in [("--load-scale", load), ("--renewable-scale", renewable)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(SimError::Scenario { file: self.file.clone(), msg: format!("{flag} must be a finite number ≥ 0, got {x}") });
            }
        }
        self.stress = Stress { load, renewable };
        Ok(self)
    }

    pub fn period(&self, which: PeriodName) -> Result<Period> {
        match which {
            PeriodName::Train => Ok(self.train),
            PeriodName::Test => Ok(self.test),
            PeriodName::Validation => self
                .validation
                .ok_or_else(|| SimError::Scenario { file: self.file.clone(), msg: "no [periods.validation] in it (held-out days, e.g. the 20 days before training)".into() }),
        }
    }

    /// The scaled shapes of a period, with the 23-hour price look-ahead past its end.
    pub fn profile(&self, which: PeriodName) -> Result<Profile> {
        let period = self.period(which)?;
        let window = self.series.window(period.start(), period.hours() + PRICE_HORIZON - 1)?;
        let (lp, wp, sp) = match self.scaling.peaks {
            Some(p) => (p.load_mw, p.wind_mw, p.solar_mw),
            None => (self.series.peak(Column::Load), self.series.peak(Column::Wind), self.series.peak(Column::Solar)),
        };
        let s = self.scaling.load_scale;
        let Stress { load, renewable } = self.stress;
        Ok(Profile {
            period,
            load_factor: window.load.iter().map(|x| s * x / lp * load).collect(),
            wind_factor: window.wind.iter().map(|x| x / wp * renewable).collect(),
            solar_factor: window.solar.iter().map(|x| x / sp * renewable).collect(),
            price: window.price.iter().map(|p| self.scaling.price_scale * p).collect(),
            window,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stressed period's series is the unstressed one times the factor, bit for bit, in every
    /// hour; the price is untouched; a stress of 1 changes nothing; a bad factor is refused by name.
    #[test]
    fn a_stressed_series_is_the_original_times_the_factor() {
        let file = crate::data_dir().join("../scenarios/ieee33.toml");
        let base = Scenario::load(&file).unwrap();
        let (k_load, k_ren) = (1.3, 0.7);
        let stressed = Scenario::load(&file).unwrap().with_stress(k_load, k_ren).unwrap();
        for which in [PeriodName::Train, PeriodName::Test] {
            let (a, b) = (base.profile(which).unwrap(), stressed.profile(which).unwrap());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let times = |v: &[f64], k: f64| v.iter().map(|x| x * k).collect::<Vec<_>>();
            assert_eq!(bits(&b.load_factor), bits(&times(&a.load_factor, k_load)));
            assert_eq!(bits(&b.wind_factor), bits(&times(&a.wind_factor, k_ren)));
            assert_eq!(bits(&b.solar_factor), bits(&times(&a.solar_factor, k_ren)));
            assert_eq!(bits(&b.price), bits(&a.price));
            assert!(b.load_factor.iter().zip(&a.load_factor).any(|(x, y)| x != y));
            let one = Scenario::load(&file).unwrap().with_stress(1.0, 1.0).unwrap().profile(which).unwrap();
            assert_eq!(bits(&one.load_factor), bits(&a.load_factor));
        }
        for bad in [f64::NAN, -0.5, f64::INFINITY] {
            let e = Scenario::load(&file).unwrap().with_stress(bad, 1.0).unwrap_err().to_string();
            assert!(e.contains("--load-scale") && e.contains("ieee33.toml"), "{e}");
        }
    }
}
