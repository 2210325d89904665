//! sa2co-ipc: the wire protocol of the co-simulation, and nothing else.
//!
//! Four processes talk over iceoryx2 (`=0.10.0`: the version and the payload type names are
//! checked in shared memory, so every process must link this crate's types):
//!
//! ```text
//! sim ──State(t)──► agent ──Proposal(t)──► guard ──SolveRequest──► solver
//!  ▲                  (wake/agent)          │ ◄──SolveResponse──────┘
//!  └──────────Command(t), provenance────────┘
//! sim ──Transition(t)──► learners    sim ──Telemetry(t)──► launcher
//! ```
//!
//! Every service lives under `sa2co/<run id>/` ([`RunId`]), so two runs on one machine never mix.
//! Data travels as `[f64]` slices sized by the network, each with a `#[repr(C)]` user header
//! ([`msg`]) that has its own type name (`sa2co.vN.*`, N = [`msg::PROTOCOL_VERSION`]) and starts with [`msg::Meta`]: protocol
//! version, run id, step index and the CLOCK_MONOTONIC send time. A [`msg::Trace`] of
//! timestamps rides along the chain so each hop's latency is measured directly. Every code in
//! a header (source, reason, objective, solve status, lifecycle kind, role) is read back as a
//! checked enum of [`codes`].
//!
//! Features: without `transport` (on by default) the crate is the plain wire types — [`msg`],
//! [`codes`], [`ObsLayout`], [`decode`] — and links no iceoryx2; the libraries (sim, solver,
//! guard, agent) use it so. `transport` adds the services ([`service`]), waiting ([`wait`]),
//! the agent SDK ([`agent`]) and every process's typed arguments ([`args`]).
//!
//! An outside agent needs only this crate: [`agent::AgentSession`] opens a run as an agent,
//! hands over each new state and sends the proposals; [`args::AgentArgs`] is the command line
//! `sa2co run --agent BINARY` and `sa2co swap` give it. See `examples/agent.rs`.

pub mod decode;
pub mod msg;
pub mod run;
/// The shared vocabulary ([`sa2co_core`]), under the paths the wire has always used.
pub use sa2co_core::{codes, obs, stress};

#[cfg(feature = "transport")]
pub mod agent;
#[cfg(feature = "transport")]
pub mod args;
#[cfg(feature = "transport")]
pub mod service;
#[cfg(feature = "transport")]
pub mod wait;

pub use codes::{ExactCheck, Fallback, LifeKind, Reason, Role, SolveStatus, Source, UnknownCode};
pub use msg::{Meta, Trace, PROTOCOL_VERSION};
pub use obs::{ObsLayout, PRICE_HORIZON};
pub use run::RunId;
#[cfg(feature = "transport")]
pub use service::{open_topic, Error, Ipc, Topic};
pub use stress::StressArgs;

/// Topics (publish–subscribe services) with their header type and quality of service.
#[cfg(feature = "transport")]
pub mod topic {
    pub use crate::service::{Command, Proposal, SolveRequest, SolveResponse, State, Telemetry, Transition};
}

/// CLOCK_MONOTONIC now, ns. The clock is system-wide, so stamps from different processes compare.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
