//! sa2co-agent: what proposes ESS powers, as deployed. The policies ([`policy`]) run in plain
//! Rust, and the agent process ([`process`]) serves them; nothing here links libtorch, so a
//! served agent is a small process that dies and restarts fast. Learning them is `sa2co-learn`'s.

pub mod features;
pub mod policy;
#[cfg(feature = "process")]
pub mod process;
pub mod train;

use sa2co_guard::{Guard, Transition};

/// Maps an action in [−1, 1] onto an ESS's power bounds [lo, hi] of eq. 5–6 (MW), affinely:
/// −1 → lo, +1 → hi. Every action is then a feasible power, whatever the SoE, and the bounds
/// are part of the observation so the agent can tell where zero lies.
/// A non-finite action stays non-finite, so the guard refuses it instead of it being hidden here.
pub fn action_to_power(a: f64, lo: f64, hi: f64) -> f64 {
    // The affine map can land an ulp outside [lo, hi] at a = ±1, and the grid takes the bounds
    // exactly: clamp once more (NaN stays NaN: f64::clamp passes it through).
    (lo + 0.5 * (a.clamp(-1.0, 1.0) + 1.0) * (hi - lo)).clamp(lo, hi)
}

/// The inverse map, for storing a command that was not the agent's own.
pub fn power_to_action(p: f64, lo: f64, hi: f64) -> f64 {
    if hi - lo < 1e-12 {
        0.0
    } else {
        (2.0 * (p - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
    }
}

/// One step of a learner, after its action: the action `a` in [−1, 1]^K mapped onto the present
/// bounds ([`action_to_power`], into `p`), then [`Guard::step`]. The trainer and the Python
/// environment (`python/`) both step this way.
pub fn guarded_step(guard: &mut Guard, opt: &mut dyn sa2co_guard::Optimiser, a: &[f64], bounds: &[(f64, f64)], p: &mut Vec<f64>) -> anyhow::Result<Transition> {
    p.clear();
    p.extend(a.iter().zip(bounds).map(|(&x, &(lo, hi))| action_to_power(x, lo, hi)));
    Ok(guard.step(Some(p), opt)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_map_inside_the_bounds_exactly() {
        let mut bad = 0;
        for i in 0..10_000 {
            // Bounds of the kind eq. 5-6 produce: arbitrary decimals around zero.
            let (lo, hi) = (-0.1 - 1e-4 * f64::from(i).sqrt(), 0.15 * (1.0 - 1e-5 * f64::from(i)));
            for a in [-1.0, -0.3, 0.0, 0.7, 1.0, 2.0, -5.0] {
                let p = action_to_power(a, lo, hi);
                bad += usize::from(!(lo..=hi).contains(&p));
            }
        }
        assert_eq!(bad, 0);
        assert!(action_to_power(f64::NAN, -0.1, 0.1).is_nan());
    }
}
