//! sa2co-sim: the grid side of SA2CO.
//!
//! MATPOWER cases ([`matpower`], [`network`]), scenarios ([`scenario`]), the GB hourly series
//! ([`timeseries`]), the ESS model ([`ess`]), the exact AC power flow ([`powerflow`]) and the
//! dispatch MDP of Section II.B ([`mod@env`]). Everything else in the workspace calls these; none of
//! the models is re-derived elsewhere.

pub mod env;
pub mod error;
pub mod ess;
pub mod matpower;
pub mod network;
pub mod powerflow;
#[cfg(feature = "process")]
pub mod process;
pub mod scenario;
pub mod scenario_new;
pub mod timeseries;
pub mod ybus;

pub use env::Env;
pub use error::{Result, SimError};
pub use network::Network;
pub use scenario::{Period, PeriodName, Scenario};

/// The workspace's `data/` folder (networks and time series), found from this crate's location
/// at build time so tests and binaries run from any working directory.
pub fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data")
}
