//! One error type for everything the optimisation component refuses, each variant naming what
//! is wrong. Infeasible hours are not errors: they come back as a [`Status`](crate::Status).

use sa2co_sim::SimError;

#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    #[error("network {name}: {msg}")]
    Network { name: String, msg: String },
    #[error("ESS {which}: {msg}")]
    Ess { which: String, msg: String },
    #[error("input: {0}")]
    Input(String),
    #[error("clarabel rejected the {what} problem: {msg}")]
    Setup { what: &'static str, msg: String },
    #[error("clarabel stopped on the {what} problem with status {status}")]
    Solver { what: &'static str, status: String },
    /// Its message carries the simulator's, so it is not also a source (a chain says it once).
    #[error("AC check: {0}")]
    PowerFlow(SimError),
    /// The environment refused a step or its power flow failed while executing a schedule.
    #[error("environment: {0}")]
    Environment(SimError),
}

impl From<SimError> for SolverError {
    fn from(e: SimError) -> Self {
        SolverError::PowerFlow(e)
    }
}

pub type Result<T, E = SolverError> = std::result::Result<T, E>;
