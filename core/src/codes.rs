//! Every code that travels as an integer, as a checked enum: a value read from shared memory is
//! turned into one with `from_code`, which refuses a discriminant it does not know (`None`, or
//! [`UnknownCode`] through `TryFrom`), so a bad or hostile sender can never make an enum out of
//! a bit pattern. The headers keep plain integers for the same reason.

use std::fmt;

/// A code that no variant of the enum it was read as carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCode {
    pub what: &'static str,
    pub value: u32,
}

impl fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown {} {}", self.what, self.value)
    }
}

impl std::error::Error for UnknownCode {}

/// A wire enum: its variants with their codes and names, `from_code`, `name`, `FromStr`,
/// clap's `ValueEnum` and `TryFrom<u32>`.
macro_rules! wire_enum {
    ($(#[$m:meta])* $name:ident, $what:literal { $($(#[$vm:meta])* $v:ident = $code:literal => $label:literal,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vm])* $v = $code,)*
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$v,)*];

            /// The variant with this code, if there is one.
            pub fn from_code(v: u32) -> Option<Self> {
                match v {
                    $($code => Some($name::$v),)*
                    _ => None,
                }
            }

            pub fn code(self) -> u32 {
                self as u32
            }

            pub fn name(self) -> &'static str {
                match self {
                    $($name::$v => $label,)*
                }
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            /// By [`name`](Self::name).
            fn from_str(s: &str) -> Result<Self, String> {
                Self::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| {
                    let names: Vec<&str> = Self::ALL.iter().map(|v| v.name()).collect();
                    format!("unknown {} '{s}' ({})", $what, names.join(", "))
                })
            }
        }

        /// So that a flag lists and checks the names.
        impl clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(self.name()))
            }
        }

        impl TryFrom<u32> for $name {
            type Error = UnknownCode;
            fn try_from(v: u32) -> Result<Self, UnknownCode> {
                Self::from_code(v).ok_or(UnknownCode { what: $what, value: v })
            }
        }
    };
}

wire_enum! {
    /// Who made the executed command.
    Source, "command source" {
        Agent = 0 => "agent",
        Optimiser = 1 => "optimiser",
        Hold = 2 => "hold",
        /// No safe command existed: the optimiser's least-violation command, executed because it
        /// put the grid less far outside its limits than the hold would have.
        LeastViolation = 3 => "least_violation",
    }
}

wire_enum! {
    /// Why a command is what it is. The command header's `reason`
    /// says why the agent's proposal was not executed (or [`Reason::Safe`] when it was);
    /// `hold_reason` why the optimiser's answer was not either, for the hold and least-violation commands.
    Reason, "reason" {
        None = 0 => "none",
        /// The guard's assessment found every bus inside the limits.
        Safe = 1 => "safe",
        NotFinite = 2 => "not_finite",
        /// Outside the SoE-dependent power bounds of eq. 5–6, or the wrong number of ESS.
        OutOfBounds = 3 => "out_of_bounds",
        /// The assessment put a bus outside the voltage limits: the exact AC power flow, or, with
        /// `sa2co-guard --security`, the security network's prediction (within its margin).
        VoltageLimits = 4 => "voltage_limits",
        /// The exact AC power flow did not converge.
        PowerFlowFailed = 5 => "power_flow_failed",
        /// No proposal for this step before the agent deadline.
        AgentLate = 6 => "agent_late",
        /// No solver process is serving this run.
        SolverUnavailable = 7 => "solver_unavailable",
        /// No answer before the solver deadline.
        SolverLate = 8 => "solver_late",
        /// The solver found no command inside the limits.
        SolverInfeasible = 9 => "solver_infeasible",
        /// The solver reported an error.
        SolverFailed = 10 => "solver_failed",
        /// It would discharge an ESS into the energy the guard holds for the hours ahead
        /// ([`Reserve`](crate::Reserve)).
        Reserve = 11 => "reserve",
    }
}

wire_enum! {
    /// What the exact AC power flow said of the agent's proposal, set against the assessor's
    /// verdict: the assessor's record. The guard verifies every command it sends with the exact
    /// power flow (but in the paper's mode), so a proposal the security network passes wrongly is
    /// caught there.
    ExactCheck, "exact check" {
        /// No exact check of the proposal: the paper's mode (the network alone), or no admissible proposal.
        None = 0 => "none",
        /// The exact power flow was the assessor (exact mode, a hybrid guard near a limit, SA2CO while its network learns).
        Judged = 1 => "judged",
        /// The network's verdict and the exact power flow agree.
        Agreed = 2 => "agreed",
        /// The network passed the proposal, the exact power flow found it unsafe: the verification replaced it.
        FalseNegative = 3 => "false_negative",
        /// The network flagged the proposal, the exact power flow found it safe: an override it would not have made.
        FalsePositive = 4 => "false_positive",
    }
}

wire_enum! {
    /// What the optimiser minimises when it replaces an unsafe proposal (the solve request's
    /// `objective` on the wire).
    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(rename_all = "kebab-case")]
    Fallback, "fallback objective" {
        /// Eq. 26: the cheapest safe command of the hour.
        Cost = 0 => "cost",
        /// The safe command closest to the proposal carried in the request's slice.
        Project = 1 => "project",
    }
}

wire_enum! {
    /// The solver's verdict on its answer (the solve response's `status`).
    SolveStatus, "solve status" {
        /// Optimal and inside the limits by the solver's AC check.
        Optimal = 0 => "optimal",
        /// No command inside the limits exists; the slice holds the least-violating one.
        Infeasible = 1 => "infeasible",
        /// The solver's AC check rejected its own answers.
        Unverified = 2 => "unverified",
        /// The solver failed; the slice is empty.
        Failed = 3 => "failed",
    }
}

wire_enum! {
    /// The lifecycle message's `kind`: start-up, checkpoint and shut-down handshakes.
    LifeKind, "lifecycle kind" {
        /// The process has opened its services and waits for the first message.
        Ready = 0 => "ready",
        /// From the launcher to the simulator: every process is ready, begin.
        Start = 1 => "start",
        /// Training, launcher → agent and guard: write your part of the checkpoint after `episode`
        /// episodes (in `generation`), whose last step is `meta.step`, into the run folder's
        /// `checkpoint.tmp/`.
        Checkpoint = 2 => "checkpoint",
        /// Training, agent or guard → launcher: my part of the checkpoint is written.
        Checkpointed = 3 => "checkpointed",
        /// Training, launcher → simulator: the checkpoint is in place, go on with the next episode.
        Continue = 4 => "continue",
        /// Training, agent or guard → launcher, after each episode (number in `generation`, from 1):
        /// the agent's `[α, critic loss]`, the guard's `[security RMSE (NaN before it trains), frozen 0/1]`.
        Episode = 5 => "episode",
    }
}

wire_enum! {
    /// The processes of a run. Each has one wake-up event service that its peers notify.
    Role, "role" {
        Sim = 0 => "sim",
        Agent = 1 => "agent",
        Guard = 2 => "guard",
        Solver = 3 => "solver",
        Launcher = 4 => "launcher",
    }
}

impl Source {
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::from_code(v.into())
    }
}

impl Reason {
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::from_code(v.into())
    }
}

impl ExactCheck {
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::from_code(v.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Codes are the declared discriminants (what an outside implementation reads in the docs),
    /// each names itself once, and anything past the last is refused with its value.
    #[test]
    fn codes_round_trip_and_unknown_ones_are_refused() {
        fn check<E: Copy + PartialEq + std::fmt::Debug + TryFrom<u32, Error = UnknownCode> + std::str::FromStr<Err = String>>(
            all: &[E],
            code: fn(E) -> u32,
            name: fn(E) -> &'static str,
        ) {
            for (i, &e) in all.iter().enumerate() {
                assert_eq!(code(e), i as u32, "{e:?}: the codes run 0, 1, 2, … in declaration order");
                assert_eq!(E::try_from(code(e)), Ok(e));
                assert_eq!(name(e).parse::<E>(), Ok(e));
            }
            let names: std::collections::BTreeSet<_> = all.iter().map(|&e| name(e)).collect();
            assert_eq!(names.len(), all.len());
            let e = E::try_from(all.len() as u32).unwrap_err();
            assert_eq!(e.value, all.len() as u32);
            assert!(e.to_string().starts_with("unknown "), "{e}");
            assert!(E::try_from(u32::MAX).is_err());
        }
        check(Source::ALL, Source::code, Source::name);
        check(Reason::ALL, Reason::code, Reason::name);
        check(ExactCheck::ALL, ExactCheck::code, ExactCheck::name);
        check(Fallback::ALL, Fallback::code, Fallback::name);
        check(SolveStatus::ALL, SolveStatus::code, SolveStatus::name);
        check(LifeKind::ALL, LifeKind::code, LifeKind::name);
        check(Role::ALL, Role::code, Role::name);
        assert_eq!(Reason::from_u8(200), None);
        assert_eq!(Source::from_u8(2), Some(Source::Hold));
        assert_eq!(LifeKind::try_from(9).unwrap_err().to_string(), "unknown lifecycle kind 9");
        assert_eq!("nearest".parse::<Fallback>().unwrap_err(), "unknown fallback objective 'nearest' (cost, project)");
        // The v3 protocol's codes, as outside implementations have them.
        assert_eq!((Reason::AgentLate.code(), Reason::SolverFailed.code(), Source::Hold.code()), (6, 10, 2));
        assert_eq!((LifeKind::Episode.code(), SolveStatus::Failed.code(), Fallback::Project.code(), Role::Launcher.code()), (5, 3, 1, 4));
    }
}
