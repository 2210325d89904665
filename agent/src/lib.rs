//! sa2co-agent: what proposes ESS powers. SAC with prioritised replay ([`sac`], [`replay`]).

pub mod optim;
pub mod policy;
pub mod security;
pub mod train;
pub mod process;
pub mod replay;
pub mod sac;

/// Maps an action in [−1, 1] onto an ESS's power bounds [lo, hi] of eq. 5–6 (MW), affinely:
/// −1 → lo, +1 → hi. Every action is then a feasible power, whatever the SoE, and the bounds
/// are part of the observation so the agent can tell where zero lies.
/// A non-finite action stays non-finite, so the guard refuses it instead of it being hidden here.
pub fn action_to_power(a: f64, lo: f64, hi: f64) -> f64 {
    lo + 0.5 * (a.clamp(-1.0, 1.0) + 1.0) * (hi - lo)
}

/// The inverse map, for storing a command that was not the agent's own.
pub fn power_to_action(p: f64, lo: f64, hi: f64) -> f64 {
    if hi - lo < 1e-12 {
        0.0
    } else {
        (2.0 * (p - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
    }
}
