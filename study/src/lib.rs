//! sa2co-study: what the paper measures, as library code the `sa2co` command line calls.
//!
//! [`eval`] scores one Table III row over a period (every row's commands replayed through a
//! fresh environment, whose exact AC power flow is the one ground truth); [`reproduce`] trains
//! every algorithm per seed and writes Table III, the ablations and the [`figures`].
//! Nothing here speaks to other processes.

pub mod eval;
#[cfg(feature = "figures")]
pub mod figures;
pub mod reproduce;
pub mod sac_flags;
