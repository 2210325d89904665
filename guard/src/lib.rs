//! sa2co-guard: owns safety. Every command that reaches the grid is decided by [`Guard::decide`]
//! (the one guarded step, in [`rule`]): the agent's proposal when the assessor passes it (and, in
//! the default [`Mode::Verified`], the exact AC power flow confirms it), else the optimiser's
//! command when the exact power flow finds it safe, else whichever of the optimiser's
//! least-violation command and the hold does less harm, each with where it came from and why.
//!
//! - [`replica`]: the guard's copy of the grid and the exact power-flow check of a command;
//! - [`assess`]: the assessor (exact power flow, security network, hybrid, or a [`Learner`]
//!   written on the training side: this crate does not link libtorch);
//! - [`fallback`]: the optimiser and its objective;
//! - [`rule`]: the switching rule and the assessor's record;
//! - [`in_process`]: the dispatch loop in one process; [`net_vs_exact`]: the frozen network scored
//!   against the exact power flow (`sa2co guard-eval`); [`process`]: the guard process of a co-simulation.

pub mod assess;
pub mod fallback;
pub mod in_process;
pub mod net_vs_exact;
#[cfg(feature = "process")]
pub mod process;
pub mod replica;
pub mod risk;
pub mod rule;
pub mod security_net;

pub use assess::{Assessment, Assessor, Learner};
pub use fallback::{Answer, Fallback, LocalSolver, Optimiser, SolveInput};
pub use replica::{Check, Replica};
pub use rule::{Decision, Guard, Mode, Record, Transition};
pub use sa2co_core::{AssessorConfig, GuardConfig};
