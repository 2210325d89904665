//! Reading what arrives from shared memory: a header's counts are checked against the slice
//! it came with before anything is cut out of it, so a bad or hostile sender gets an error
//! naming what does not add up, never a panic in the receiver. The fuzz target
//! `fuzz/fuzz_targets/messages.rs` feeds these arbitrary headers and slices.

use crate::codes::Fallback;
use crate::msg::{SolveRequestHeader, StateHeader, TransitionHeader};
use crate::obs::{ObsLayout, PRICE_HORIZON};

/// The layout a state message declares, checked against what it carries (obs + 2 bounds
/// per ESS) and against this build's price horizon.
pub fn state_layout(h: &StateHeader, len: usize) -> Result<ObsLayout, String> {
    let layout = ObsLayout { n_bus: h.n_bus as usize, n_ess: h.n_ess as usize, n_wt: h.n_wt as usize, n_pv: h.n_pv as usize };
    if h.price_horizon as usize != PRICE_HORIZON || h.n_obs as usize != layout.len() || Some(len) != layout.len().checked_add(2 * layout.n_ess) {
        return Err(format!(
            "state of step {}: declares {} observations with {} buses, {} ESS, {} WT, {} PV and a {}-h price horizon, carries {} values; this build expects a {PRICE_HORIZON}-h horizon and obs + 2 bounds per ESS",
            h.meta.step, h.n_obs, h.n_bus, h.n_ess, h.n_wt, h.n_pv, h.price_horizon, len
        ));
    }
    Ok(layout)
}

/// The observation of a state message: its first `n_obs` values, followed by `P_min` and
/// `P_max` of each of its `n_ess` storage units.
pub fn state_obs<'a>(h: &StateHeader, v: &'a [f64]) -> Result<&'a [f64], String> {
    let want = (h.n_obs as usize).checked_add(2 * h.n_ess as usize).filter(|&n| n == v.len());
    match want {
        Some(_) => Ok(&v[..h.n_obs as usize]),
        None => Err(format!("state of step {}: {} values, but it declares {} observations and {} ESS (obs + 2 bounds each)", h.meta.step, v.len(), h.n_obs, h.n_ess)),
    }
}

/// `(obs, executed action, next obs)` of a transition.
pub type TransitionParts<'a> = (&'a [f64], &'a [f64], &'a [f64]);

/// A transition's parts, cut out of its slice by its header.
pub fn transition<'a>(h: &TransitionHeader, v: &'a [f64]) -> Result<TransitionParts<'a>, String> {
    let (n_obs, n_ess) = (h.n_obs as usize, h.n_ess as usize);
    if n_obs.checked_mul(2).and_then(|n| n.checked_add(n_ess)) != Some(v.len()) {
        return Err(format!("transition of step {}: {} values for {n_obs} observations and {n_ess} ESS (expected obs + action + next obs)", h.meta.step, v.len()));
    }
    let (obs, rest) = v.split_at(n_obs);
    let (action, next) = rest.split_at(n_ess);
    Ok((obs, action, next))
}

/// One hour of a solver request, cut out of its slice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveHour<'a> {
    pub p_mw: &'a [f64],
    pub q_mvar: &'a [f64],
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    /// With [`Fallback::Project`]: the proposal to project.
    pub proposal: Option<&'a [f64]>,
}

/// Splits a solver request's slice by its header, naming what does not add up.
pub fn solve_request<'a>(h: &SolveRequestHeader, v: &'a [f64]) -> Result<SolveHour<'a>, String> {
    let (nb, ne) = (h.n_bus as usize, h.n_ess as usize);
    let project = h.objective().map_err(|e| e.to_string())? == Fallback::Project;
    let want = 2 * nb + (2 + usize::from(project)) * ne;
    if v.len() != want {
        return Err(format!("{} values for {nb} buses and {ne} ESS, expected {want}", v.len()));
    }
    let (p_mw, rest) = v.split_at(nb);
    let (q_mvar, rest) = rest.split_at(nb);
    let (lo, rest) = rest.split_at(ne);
    let (hi, proposal) = rest.split_at(ne);
    Ok(SolveHour { p_mw, q_mvar, lo, hi, proposal: project.then_some(proposal) })
}

#[cfg(test)]
mod tests {
    /// A 33-bus feeder with 4 ESS, 2 WT and 2 PV declares 78 observations and carries 86 values.
    #[test]
    fn a_state_declares_its_layout() {
        let l = ObsLayout { n_bus: 33, n_ess: 4, n_wt: 2, n_pv: 2 };
        let h = StateHeader { n_obs: 78, n_bus: 33, n_ess: 4, n_wt: 2, n_pv: 2, price_horizon: 24, ..Default::default() };
        assert_eq!(state_layout(&h, 86), Ok(l));
        assert!(state_layout(&h, 85).unwrap_err().contains("carries 85 values"));
        assert!(state_layout(&StateHeader { price_horizon: 12, ..h }, 86).unwrap_err().contains("12-h price horizon"));
        assert!(state_layout(&StateHeader { n_ess: u32::MAX, ..h }, 86).is_err());
    }

    use super::*;

    #[test]
    fn a_state_that_claims_more_than_it_carries_is_refused() {
        let h = StateHeader { n_obs: 3, n_ess: 1, ..Default::default() };
        assert_eq!(state_obs(&h, &[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap(), &[1.0, 2.0, 3.0]);
        let e = state_obs(&StateHeader { n_obs: 40, ..h }, &[0.0; 5]).unwrap_err();
        assert!(e.contains("5 values") && e.contains("40 observations"), "{e}");
        assert!(state_obs(&StateHeader { n_obs: u32::MAX, n_ess: u32::MAX, ..h }, &[0.0; 5]).is_err());
    }

    #[test]
    fn a_transition_is_split_or_named() {
        let h = TransitionHeader { n_obs: 2, n_ess: 1, ..Default::default() };
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(transition(&h, &v).unwrap(), (&v[..2], &v[2..3], &v[3..]));
        assert!(transition(&h, &v[..4]).unwrap_err().contains("4 values for 2 observations and 1 ESS"));
        assert!(transition(&TransitionHeader { n_obs: u32::MAX, n_ess: u32::MAX, ..h }, &v).is_err());
    }

    #[test]
    fn a_solver_request_is_split_or_named() {
        let h = SolveRequestHeader { n_bus: 2, n_ess: 1, objective: Fallback::Project.code(), ..Default::default() };
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let s = solve_request(&h, &v).unwrap();
        assert_eq!((s.p_mw, s.q_mvar, s.lo, s.hi, s.proposal), (&v[..2], &v[2..4], &v[4..5], &v[5..6], Some(&v[6..])));
        assert!(solve_request(&SolveRequestHeader { objective: Fallback::Cost.code(), ..h }, &v).unwrap_err().contains("expected 6"));
        assert!(solve_request(&SolveRequestHeader { objective: 9, ..h }, &v).unwrap_err().contains("unknown fallback objective 9"));
    }
}
