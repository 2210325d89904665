//! Payload headers. Every topic carries `[f64]` data behind one of these `#[repr(C)]` headers;
//! the slice layout of each is written on its header. Enumerations travel as plain integers
//! (a bad discriminant read from shared memory must be an error, not undefined behaviour): each
//! header has a method that reads its code as the checked enum of [`crate::codes`].
//!
//! Without the `transport` feature these are plain `#[repr(C)]` structs (for code that builds or
//! reads messages without linking iceoryx2); with it they are iceoryx2 payload types.
//!
//! The type names carry the protocol version (`sa2co.v3.*`), so an old and a new build cannot
//! open each other's services; [`Meta::protocol`] repeats it for outside implementations.

use crate::codes::{Fallback, LifeKind, Role, SolveStatus, UnknownCode};
#[cfg(feature = "transport")]
use iceoryx2::prelude::ZeroCopySend;

/// Bumped, together with the `sa2co.vN` type names, on any change of a header or slice layout.
pub const PROTOCOL_VERSION: u32 = 3;

/// What every message starts with.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.Meta"))]
pub struct Meta {
    pub protocol: u32,
    pub sender_pid: u32,
    pub run_id: u64,
    /// Dispatch step index within the run, from 0.
    pub step: u64,
    /// CLOCK_MONOTONIC at send, ns.
    pub sent_ns: u64,
}

impl Meta {
    pub fn new(run_id: u64, step: u64) -> Self {
        // getpid is a system call; messages are made on the hot path.
        static PID: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
        Meta { protocol: PROTOCOL_VERSION, sender_pid: *PID.get_or_init(std::process::id), run_id, step, sent_ns: crate::now_ns() }
    }

    /// Whether the message belongs to this run and speaks this protocol.
    pub fn is_for(&self, run_id: u64) -> bool {
        self.protocol == PROTOCOL_VERSION && self.run_id == run_id
    }
}

/// CLOCK_MONOTONIC stamps of one step as it travels the chain, ns; 0 = did not happen.
/// Each process copies the trace it received and fills its own fields.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.Trace"))]
pub struct Trace {
    pub state_sent_ns: u64,
    pub agent_recv_ns: u64,
    pub proposal_sent_ns: u64,
    pub guard_recv_ns: u64,
    pub solver_sent_ns: u64,
    pub solver_recv_ns: u64,
    pub solver_reply_ns: u64,
    pub guard_reply_ns: u64,
    pub command_sent_ns: u64,
    pub sim_recv_ns: u64,
}

impl Trace {
    /// `to − from` in ns when both happened.
    pub fn span(from: u64, to: u64) -> Option<u64> {
        (from != 0 && to >= from).then(|| to - from)
    }
}

/// Grid state at the start of a step, from the simulator.
///
/// Slice: `[obs (n_obs) | P_min (n_ess) | P_max (n_ess)]`, MW and £/MWh. `obs` is eq. 12 in
/// sa2co-sim's `ObsLayout` order: `[P_L per bus | P_r | P_ESS last | SoE | P_min | P_max |
/// C_e(t..t+price_horizon−1) | P_WT | P_PV]`; the bounds are repeated after it so an agent
/// needs no layout to stay inside them.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.StateHeader"))]
pub struct StateHeader {
    pub meta: Meta,
    /// Hour index within the period.
    pub hour: u64,
    /// Steps in this run.
    pub steps: u64,
    pub n_obs: u32,
    pub n_bus: u32,
    pub n_ess: u32,
    pub n_wt: u32,
    pub n_pv: u32,
    pub price_horizon: u32,
}

/// An agent's ESS powers for one step. Slice: `[P_ESS (n_ess)]`, MW, + = charging.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.ProposalHeader"))]
pub struct ProposalHeader {
    pub meta: Meta,
    /// Which agent process: 0 for the first, +1 per swap.
    pub generation: u32,
    pub _reserved: u32,
    pub trace: Trace,
}

/// [`CommandHeader::assessed`] of a command the guard assessed; the simulator executes nothing else.
pub const ASSESSED: u32 = 0x5a2c_0a55;
/// [`CommandHeader::generation`] when no agent proposal was used.
pub const NO_GENERATION: u32 = u32::MAX;

/// The command to execute, from the guard. Slice: `[P_ESS (n_ess)]`, MW.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.CommandHeader"))]
pub struct CommandHeader {
    pub meta: Meta,
    /// [`ASSESSED`] when the guard assessed this command (the agent's by its assessor, the
    /// optimiser's and the hold by the exact AC power flow).
    pub assessed: u32,
    /// Generation of the agent whose proposal was assessed, or [`NO_GENERATION`].
    pub generation: u32,
    /// [`Source`](crate::codes::Source).
    pub source: u8,
    /// [`Reason`](crate::codes::Reason): why the agent's proposal was or was not executed.
    pub reason: u8,
    /// [`Reason`](crate::codes::Reason): for a hold command, why the optimiser's answer was not executed.
    pub hold_reason: u8,
    /// [`ExactCheck`](crate::codes::ExactCheck): the assessor's verdict on the proposal against the exact power flow.
    pub exact_check: u8,
    /// Buses the assessor found (or, with the network, predicted) outside the limits for the
    /// agent's proposal: δ's count in the training reward (every bus for an inadmissible proposal).
    pub flagged: u32,
    /// Exact AC power flows the guard ran to decide this step (assessment, verification, the
    /// optimiser's and the hold command's checks).
    pub exact_checks: u32,
    pub _reserved: u32,
    pub trace: Trace,
}

/// For learning agents, after each step. Slice: `[obs (n_obs) | action (n_ess) | next obs (n_obs)]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.TransitionHeader"))]
pub struct TransitionHeader {
    pub meta: Meta,
    /// Eq. 14 with δ counting the buses flagged for the agent's proposal ([`CommandHeader::flagged`]),
    /// not those of the executed command: what a guarded learner must be taught.
    pub reward: f64,
    pub cost_gbp: f64,
    pub n_obs: u32,
    pub n_ess: u32,
    /// 1 on the last step of an episode (the end of the period).
    pub done: u32,
    /// [`Source`](crate::codes::Source) of the executed action.
    pub source: u32,
    pub flagged: u32,
    pub _reserved: u32,
}

/// What one executed step did, from the simulator. Slice: `[P_ESS executed (n_ess) | SoE after (n_ess)]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.TelemetryHeader"))]
pub struct TelemetryHeader {
    pub meta: Meta,
    pub hour: u64,
    pub cost_gbp: f64,
    pub reward: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    pub slack_p_mw: f64,
    /// Σ over buses of how far below V_min and above V_max the executed command put them, p.u.
    pub below_pu: f64,
    pub above_pu: f64,
    /// Buses outside the limits at the executed command (exact AC power flow).
    pub violations: u32,
    /// As in the executed [`CommandHeader`].
    pub generation: u32,
    pub source: u8,
    pub reason: u8,
    pub hold_reason: u8,
    pub exact_check: u8,
    /// 1 on the run's last step.
    pub done: u32,
    /// As in the executed [`CommandHeader`].
    pub flagged: u32,
    pub exact_checks: u32,
    pub _reserved: u32,
    /// Messages on the command topic the simulator refused while waiting for this step's
    /// (not marked assessed, another run, another step or the wrong length).
    pub refused: u32,
    pub trace: Trace,
}

/// Guard → solver: one hour's optimisation. Slice: `[P_inj (n_bus) | Q_inj (n_bus) | P_min (n_ess) |
/// P_max (n_ess) | proposal (n_ess, only with [`Fallback::Project`])]`: net base injections
/// (generation − load) by internal bus index, ESS excluded, MW and Mvar.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.SolveRequestHeader"))]
pub struct SolveRequestHeader {
    pub meta: Meta,
    /// Price at the ESS buses and grid price, £/MWh.
    pub c_e: f64,
    pub c_r: f64,
    /// [`Fallback`].
    pub objective: u32,
    pub n_bus: u32,
    pub n_ess: u32,
    pub _reserved: u32,
    pub trace: Trace,
}

/// Solver → guard. Slice: `[P_ESS (n_ess)]`, MW.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.SolveResponseHeader"))]
pub struct SolveResponseHeader {
    pub meta: Meta,
    /// [`SolveStatus`].
    pub status: u32,
    pub _reserved: u32,
    pub worst_violation_pu: f64,
    pub solve_ns: u64,
    pub trace: Trace,
}

/// Start-up, checkpoint and shut-down handshakes (a fixed-size payload, no slice).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.Lifecycle"))]
pub struct Lifecycle {
    pub meta: Meta,
    /// [`LifeKind`].
    pub kind: u32,
    /// [`Role`].
    pub role: u32,
    pub generation: u32,
    pub _reserved: u32,
    pub value: [f64; 2],
}

impl Lifecycle {
    pub fn new(run_id: u64, step: u64, kind: LifeKind, role: Role, generation: u32) -> Self {
        Lifecycle { meta: Meta::new(run_id, step), kind: kind.code(), role: role.code(), generation, _reserved: 0, value: [0.0; 2] }
    }
    pub fn kind(&self) -> Result<LifeKind, UnknownCode> {
        self.kind.try_into()
    }
    pub fn role(&self) -> Result<Role, UnknownCode> {
        self.role.try_into()
    }
    /// Whether this is a message of `kind` for run `run_id`.
    pub fn is(&self, run_id: u64, kind: LifeKind) -> bool {
        self.meta.is_for(run_id) && self.kind == kind.code()
    }
}

impl SolveRequestHeader {
    pub fn objective(&self) -> Result<Fallback, UnknownCode> {
        self.objective.try_into()
    }
}

impl SolveResponseHeader {
    pub fn status(&self) -> Result<SolveStatus, UnknownCode> {
        self.status.try_into()
    }
}

/// A short UTF-8 string in a fixed buffer.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.Text"))]
pub struct Text {
    pub len: u32,
    pub bytes: [u8; Text::CAPACITY],
}

impl Text {
    pub const CAPACITY: usize = 508;

    /// Refuses strings that do not fit rather than cutting a path short.
    pub fn new(s: &str) -> Result<Self, String> {
        let b = s.as_bytes();
        if b.len() > Self::CAPACITY {
            return Err(format!("'{s}' is {} bytes, more than the {} a message holds", b.len(), Self::CAPACITY));
        }
        let mut t = Text::default();
        t.bytes[..b.len()].copy_from_slice(b);
        t.len = b.len() as u32;
        Ok(t)
    }

    pub fn as_str(&self) -> &str {
        let n = (self.len as usize).min(Self::CAPACITY);
        std::str::from_utf8(&self.bytes[..n]).unwrap_or("<not UTF-8>")
    }
}

impl Default for Text {
    fn default() -> Self {
        Text { len: 0, bytes: [0; Self::CAPACITY] }
    }
}

impl std::fmt::Debug for Text {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// `sa2co swap` → launcher: replace the agent with a policy name or an agent binary's path.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.SwapRequest"))]
pub struct SwapRequest {
    pub meta: Meta,
    pub agent: Text,
}

/// Launcher → `sa2co swap`: the outcome.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("sa2co.v3.SwapResponse"))]
pub struct SwapResponse {
    pub meta: Meta,
    /// 1 when the new agent is running and the old one was told to stop.
    pub ok: u32,
    /// The new agent's generation.
    pub generation: u32,
    /// The error, or a short description of what was done.
    pub message: Text,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_refuses_what_does_not_fit() {
        assert_eq!(Text::new("rule").unwrap().as_str(), "rule");
        assert!(Text::new(&"x".repeat(Text::CAPACITY + 1)).unwrap_err().contains("more than"));
    }

    #[cfg(feature = "transport")]
    #[test]
    fn type_names_carry_the_protocol_version() {
        // SAFETY: type_name only reads a string constant.
        let name = unsafe { <CommandHeader as ZeroCopySend>::type_name() };
        assert_eq!(name, format!("sa2co.v{PROTOCOL_VERSION}.CommandHeader"));
    }
}
