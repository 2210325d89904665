//! sa2co-solver: the optimisation component of SA2CO (Section III.D).
//!
//! * [`SafeDispatch`]: one hour, eq. 26 subject to eq. 2–11, or the safe command closest to the
//!   agent's proposal; the guard and in-process training call it every step.
//! * [`DayAhead`]: the perfect-foresight "Optimization" baseline, one convex problem per day.
//! * [`mpc::Mpc`]: model-predictive control, a rolling 24-hour [`DayAhead`] on forecasts, run
//!   hour by hour from the observation stream alone.
//! * [`opf::single_period_opf`]: the report behind `sa2co opf`.
//! * [`period::perfect_foresight`]: the day-ahead baseline over a whole period, executed
//!   through the environment (`sa2co opt`).
//!
//! Power flow is the Baran–Wu DistFlow model with its second-order-cone relaxation, the upper
//! voltage limit applied to the lossless voltage so reverse flows cannot make the relaxation
//! invent losses (the `distflow` module documents the equations), written directly in
//! clarabel's conic form. Every problem is its model and objective; one driver (`driver`) solves
//! each: every command is checked with the exact AC power flow of `sa2co-sim`, and reported safe
//! ([`Status::Optimal`]) only when that check puts every voltage inside the limits. Where it does
//! not, the limits of the offending buses are moved in by the violation plus
//! [`VOLTAGE_MARGIN_PU`] and the model is solved again, up to [`MAX_ROUNDS`] times.
//!
//! Relaxation gap: the largest cone slack max_ij (v_i·l_ij − P_ij² − Q_ij²) in p.u.² of the
//! system base, zero when the relaxation is exact; the resulting voltage error against the AC
//! power flow, max_i |√v_i − |V_i||, is reported beside it.

mod ac;
mod conic;
pub mod dayahead;
pub mod dispatch;
mod distflow;
mod driver;
pub mod error;
pub mod mpc;
pub mod opf;
pub mod period;
#[cfg(feature = "process")]
pub mod process;

pub use ac::{MAX_ROUNDS, VOLTAGE_MARGIN_PU};
pub use dayahead::{DayAhead, DayInput, DaySchedule, HourCheck};
pub use dispatch::{Dispatch, HourInput, Objective, SafeDispatch, Status};
pub use error::{Result, SolverError};
