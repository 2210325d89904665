//! The observation layout (eq. 12 plus the RE outputs of Section V): what every agent needs to
//! read a state message's slice. The simulator builds its observations by it.

/// Hours of prices in each observation (the present one and the next 23).
pub const PRICE_HORIZON: usize = 24;

/// Where each part of the observation vector sits (eq. 12 plus the RE outputs of Section V).
///
/// `[P_L(i) per bus | P_r | P_ESS(k) last executed | SoE(k) | P_min(k) | P_max(k) |
///   C_e(t..t+23) | P_WT(w) | P_PV(m)]`, powers in MW, prices in £/MWh.
/// P_r and P_ESS are those of the previous hour's executed command (at reset: the idle feeder's
/// P_r at the first hour, and zero ESS power).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsLayout {
    pub n_bus: usize,
    pub n_ess: usize,
    pub n_wt: usize,
    pub n_pv: usize,
}

impl ObsLayout {
    pub fn load(&self) -> std::ops::Range<usize> {
        0..self.n_bus
    }
    pub fn p_r(&self) -> usize {
        self.n_bus
    }
    pub fn p_ess(&self) -> std::ops::Range<usize> {
        let s = self.n_bus + 1;
        s..s + self.n_ess
    }
    pub fn soe(&self) -> std::ops::Range<usize> {
        let s = self.p_ess().end;
        s..s + self.n_ess
    }
    pub fn p_min(&self) -> std::ops::Range<usize> {
        let s = self.soe().end;
        s..s + self.n_ess
    }
    pub fn p_max(&self) -> std::ops::Range<usize> {
        let s = self.p_min().end;
        s..s + self.n_ess
    }
    pub fn prices(&self) -> std::ops::Range<usize> {
        let s = self.p_max().end;
        s..s + PRICE_HORIZON
    }
    pub fn wt(&self) -> std::ops::Range<usize> {
        let s = self.prices().end;
        s..s + self.n_wt
    }
    pub fn pv(&self) -> std::ops::Range<usize> {
        let s = self.wt().end;
        s..s + self.n_pv
    }
    pub fn len(&self) -> usize {
        self.pv().end
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 33-bus feeder with 4 ESS, 2 WT and 2 PV: 33 loads, P_r, 4 × (P_ESS, SoE, P_min, P_max),
    /// 24 prices, 2 + 2 RE outputs = 33 + 1 + 16 + 24 + 4 = 78 values, the parts in eq. 12's order.
    #[test]
    fn the_layout_follows_eq_12() {
        let l = ObsLayout { n_bus: 33, n_ess: 4, n_wt: 2, n_pv: 2 };
        assert_eq!(l.len(), 78);
        assert_eq!((l.p_r(), l.p_ess(), l.soe(), l.p_min(), l.p_max()), (33, 34..38, 38..42, 42..46, 46..50));
        assert_eq!((l.prices(), l.wt(), l.pv()), (50..74, 74..76, 76..78));
    }
}
