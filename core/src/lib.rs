//! sa2co-core: the domain vocabulary that the grid simulator, the guard, the learners and the
//! wire protocol share, without any of their machinery: the learners ([`algo`]), where a command came from and why
//! ([`codes`]), what an observation holds ([`obs`]), how the guard is configured ([`guard`]), the
//! data periods ([`period`]) and the stress flags every command takes ([`stress`]).

#[macro_use]
pub mod choice;
pub mod algo;
pub mod codes;
pub mod guard;
pub mod obs;
pub mod period;
pub mod stress;

pub use algo::Algo;
pub use codes::{ExactCheck, Fallback, LifeKind, Reason, Role, SolveStatus, Source, UnknownCode};
pub use guard::{AssessorConfig, GuardConfig, Mode, Reserve, AGENT_DEADLINE_US, SOLVER_DEADLINE_US};
pub use obs::{ObsLayout, PRICE_HORIZON};
pub use period::PeriodName;
pub use stress::StressArgs;
