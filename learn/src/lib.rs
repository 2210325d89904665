//! sa2co-learn: learning the dispatch agents that `sa2co-agent` serves. SAC with prioritised
//! replay ([`sac`], [`replay`], [`trainer`]), the security network's training ([`security`],
//! [`learning`]), the MPC teacher ([`teacher`]), and the two learning processes of a
//! co-simulated training run ([`process`]). It links libtorch; deployment needs none of it.

pub mod learning;
pub mod optim;
pub mod process;
pub mod replay;
pub mod sac;
mod sac_backward;
pub mod security;
pub mod teacher;
pub mod trainer;

/// libtorch's generator is global: the tests that seed it or draw from it take turns.
#[cfg(test)]
pub(crate) static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());
