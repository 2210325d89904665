//! One error type for everything the simulator can refuse, each variant naming what is wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{file}:{line}: {msg}")]
    Case { file: String, line: usize, msg: String },
    #[error("network {file}: {msg}")]
    Network { file: String, msg: String },
    #[error("scenario {file}: {msg}")]
    Scenario { file: String, msg: String },
    #[error("time series {file}: {msg}")]
    Series { file: String, msg: String },
    /// The OS's reason is in the message, and not also a source, so a chain says it once.
    #[error("cannot read {path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("{method} power flow did not converge: mismatch {mismatch:.3e} p.u. after {iterations} iterations")]
    NotConverged { method: &'static str, iterations: usize, mismatch: f64 },
    #[error("{method} power flow: {msg}")]
    PowerFlow { method: &'static str, msg: String },
    #[error("invalid action: {0}")]
    Action(String),
}

pub type Result<T, E = SimError> = std::result::Result<T, E>;

pub(crate) fn read_file(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|err| SimError::Io { path: path.to_owned(), err })
}
