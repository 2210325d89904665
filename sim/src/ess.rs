//! Energy-storage model, eq. 2–6 of the paper. Positive power = charging, hourly steps.
//!
//! Eq. 5 as printed bounds discharge with η^ch; physically the energy drawn from the store when
//! delivering |P| for Δt is |P|·Δt/η^dis, so the deepest discharge that keeps SoE ≥ SoE_min is
//! (SoE − SoE_min)·E·η^dis/Δt. We use η^dis there (it is the same number when η^ch = η^dis, as in
//! the paper's case study).

use serde::{Deserialize, Serialize};

/// Hours per dispatch interval.
pub const DT_H: f64 = 1.0;

/// Ratings and limits of one ESS (MW, MWh, fractions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EssParams {
    pub name: String,
    /// External bus number.
    pub bus: usize,
    pub p_max_mw: f64,
    pub e_mwh: f64,
    pub soe_min: f64,
    pub soe_max: f64,
    pub soe_init: f64,
    pub eta_ch: f64,
    pub eta_dis: f64,
}

impl EssParams {
    /// Power bounds at this SoE, eq. 5–6 (with η^dis in eq. 5).
    pub fn bounds(&self, soe: f64) -> (f64, f64) {
        let lo = (-self.p_max_mw).max((self.soe_min - soe) * self.e_mwh * self.eta_dis / DT_H);
        let hi = self.p_max_mw.min((self.soe_max - soe) * self.e_mwh / (self.eta_ch * DT_H));
        // At a limit the two expressions can cross by rounding; the feasible set is then {0}.
        (lo.min(0.0), hi.max(0.0))
    }

    /// SoE after applying `p_mw` for one interval, eq. 2. The caller keeps `p_mw` within
    /// [`bounds`](Self::bounds); the result is clamped only against rounding.
    pub fn next_soe(&self, soe: f64, p_mw: f64) -> f64 {
        let delta = if p_mw >= 0.0 { self.eta_ch * p_mw * DT_H } else { p_mw * DT_H / self.eta_dis };
        (soe + delta / self.e_mwh).clamp(self.soe_min, self.soe_max)
    }

    /// Checks the parameters, naming the first one that is out of range.
    pub fn validate(&self) -> Result<(), String> {
        let n = &self.name;
        let pos = |v: f64, what: &str| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{n}: {what} must be positive, got {v}")) };
        pos(self.p_max_mw, "power rating")?;
        pos(self.e_mwh, "energy capacity")?;
        for (v, what) in [(self.eta_ch, "eta_ch"), (self.eta_dis, "eta_dis")] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(format!("{n}: {what} must be in (0, 1], got {v}"));
            }
        }
        if !(0.0 <= self.soe_min && self.soe_min < self.soe_max && self.soe_max <= 1.0) {
            return Err(format!("{n}: SoE limits must satisfy 0 <= soe_min < soe_max <= 1, got soe_min={} soe_max={}", self.soe_min, self.soe_max));
        }
        if !(self.soe_min..=self.soe_max).contains(&self.soe_init) {
            return Err(format!("{n}: soe_init={} is outside [soe_min, soe_max] = [{}, {}]", self.soe_init, self.soe_min, self.soe_max));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ess() -> EssParams {
        EssParams { name: "ESS1".into(), bus: 16, p_max_mw: 0.15, e_mwh: 0.6, soe_min: 0.1, soe_max: 0.9, soe_init: 0.1, eta_ch: 0.95, eta_dis: 0.9 }
    }

    #[test]
    fn full_discharge_bound_lands_exactly_on_soe_min() {
        let e = ess();
        let soe = 0.2;
        let (lo, _) = e.bounds(soe);
        // 0.1 × 0.6 MWh stored above the floor delivers 0.06 × 0.9 = 0.054 MW for one hour.
        assert!((lo + 0.054).abs() < 1e-12);
        assert!((e.next_soe(soe, lo) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn full_charge_bound_lands_exactly_on_soe_max() {
        let e = ess();
        let soe = 0.85;
        let (_, hi) = e.bounds(soe);
        assert!((hi - 0.05 * 0.6 / 0.95).abs() < 1e-12);
        assert!((e.next_soe(soe, hi) - 0.9).abs() < 1e-12);
        assert_eq!(e.bounds(0.5), (-0.15, 0.15));
    }

    #[test]
    fn round_trip_loses_both_efficiencies() {
        let e = ess();
        let up = e.next_soe(0.5, 0.1);
        let back = e.next_soe(up, -0.1 * 0.95 * 0.9);
        assert!((back - 0.5).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_bad_field() {
        let mut e = ess();
        e.soe_min = 0.95;
        assert!(e.validate().unwrap_err().contains("SoE limits"));
        let mut e = ess();
        e.p_max_mw = -1.0;
        assert!(e.validate().unwrap_err().contains("power rating"));
    }
}
