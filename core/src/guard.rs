//! How the guard is configured: one type that `sa2co run`, `eval`, `reproduce`, `train`, the guard
//! process and Python all parse, pass on and print, so a setting cannot change on its way to
//! the process that enforces it.

use crate::codes::Fallback;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A co-simulation's lockstep deadlines from each state's send time, µs: generous, since each
/// step waits anyway; they bound the stall when the agent (then the optimiser decides) or the
/// solver (then least harm or hold) is gone.
pub const AGENT_DEADLINE_US: u64 = 200_000;
pub const SOLVER_DEADLINE_US: u64 = 1_000_000;

choice! {
    /// How much the guard trusts its assessor.
    #[derive(Default)]
    pub enum Mode, "guard mode" {
        /// The default: the assessor decides, and the exact AC power flow checks every command
        /// before it is sent; a command it finds unsafe is replaced (optimiser, least harm, hold).
        /// Safe for any agent, not only the one the security network was trained beside.
        #[default]
        Verified => "verified",
        /// The paper's SA2CO: the assessor alone decides whether the proposal goes through. For
        /// Table III's SA2CO row, its ablations and training as the paper trains; the network's
        /// false negatives are executed.
        Paper => "paper",
        /// The paper's unguarded baselines (SAC, CSAC): the proposal is executed as it is.
        Unguarded => "unguarded",
    }
}

impl Mode {
    /// Its code on the wire (the guard process's ready message reports the mode it runs).
    pub fn code(self) -> u32 {
        self as u32
    }

    pub fn from_code(c: u32) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.code() == c)
    }
}

choice! {
    /// What the guard holds back for the hours ahead.
    #[derive(Default)]
    pub enum Reserve, "reserve" {
        /// Energy for the hours in which the idle feeder was short of voltage at the same hour the
        /// day before (a persistence forecast, as MPC's): a command that would discharge into it is
        /// refused, so that when no command is safe there is energy to do the least harm with.
        #[default]
        Persistence => "persistence",
        /// Nothing held back: the paper's guard, and training's.
        Off => "none",
    }
}

/// What judges a proposal.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum AssessorConfig {
    /// The exact AC power flow.
    #[default]
    Exact,
    /// SA2CO's frozen security-assessment network in `dir` (`security.json`, `security.safetensors`).
    Network { dir: PathBuf },
    /// The network, and the exact power flow for the proposals it predicts within `band_pu` of a limit.
    Hybrid { dir: PathBuf, band_pu: f64 },
}

impl AssessorConfig {
    /// The security network's folder, when there is one.
    pub fn dir(&self) -> Option<&Path> {
        match self {
            AssessorConfig::Exact => None,
            AssessorConfig::Network { dir } | AssessorConfig::Hybrid { dir, .. } => Some(dir),
        }
    }

    pub fn band_pu(&self) -> Option<f64> {
        match self {
            AssessorConfig::Hybrid { band_pu, .. } => Some(*band_pu),
            _ => None,
        }
    }

    /// "exact", "network" or "hybrid".
    pub fn kind(&self) -> &'static str {
        match self {
            AssessorConfig::Exact => "exact",
            AssessorConfig::Network { .. } => "network",
            AssessorConfig::Hybrid { .. } => "hybrid",
        }
    }
}

/// The guard's whole configuration: assessor × mode × fallback objective × reserve.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GuardConfig {
    pub assessor: AssessorConfig,
    pub mode: Mode,
    pub fallback: Fallback,
    /// Configurations written before there was a reserve read as the default.
    #[serde(default)]
    pub reserve: Reserve,
}

/// The safe command closest to the proposal: it keeps what the agent meant for the hours ahead
/// (a charge it is saving, a reserve it keeps), where eq. 26's cheapest command of this one hour
/// spends the stored energy now. The paper's SA2CO and training keep eq. 26 ([`GuardConfig::paper`]).
// `wire_enum!` makes the enum and derives no `Default`, so the default is written here.
#[allow(clippy::derivable_impls)]
impl Default for Fallback {
    fn default() -> Self {
        Fallback::Project
    }
}

impl GuardConfig {
    /// The configuration of the paper's SA2CO (Table III): its frozen network in `dir`, alone.
    pub fn paper(dir: PathBuf) -> Self {
        GuardConfig { assessor: AssessorConfig::Network { dir }, mode: Mode::Paper, fallback: Fallback::Cost, reserve: Reserve::Off }
    }

    /// No guard: the unguarded baselines' way.
    pub fn unguarded() -> Self {
        GuardConfig { mode: Mode::Unguarded, ..GuardConfig::default() }
    }

    /// One line, as reports print it, e.g. `verified, exact, project` or `paper, network DIR, cost,
    /// no reserve` (the reserve is named only when it is not the default).
    pub fn describe(&self) -> String {
        let assessor = match &self.assessor {
            AssessorConfig::Exact => "exact".to_string(),
            AssessorConfig::Network { dir } => format!("network {}", dir.display()),
            AssessorConfig::Hybrid { dir, band_pu } => format!("hybrid {} within {band_pu} p.u.", dir.display()),
        };
        let reserve = if self.reserve == Reserve::Off && self.mode != Mode::Unguarded { ", no reserve" } else { "" };
        format!("{}, {assessor}, {}{reserve}", self.mode, self.fallback.name())
    }
}

/// The guard's flags, the same in every command and in the guard process.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct GuardFlags {
    /// What judges the agent's proposals: `exact` (the AC power flow), `network` (the frozen
    /// security network that came with the policy) or a security-network folder DIR.
    #[arg(long = "guard", value_name = "exact|network|DIR", default_value = "exact")]
    pub assessor: String,
    /// With a network: proposals it predicts within PU of a limit are judged by the exact AC power
    /// flow instead (the hybrid guard; `sa2co reproduce`'s ablation uses 0.01).
    #[arg(long, value_name = "PU")]
    pub exact_band: Option<f64>,
    /// verified: the exact AC power flow checks every command before it is sent, whatever judged
    /// the proposal (safe for any agent); paper: the assessor alone, as in the paper; unguarded:
    /// proposals executed as they are.
    #[arg(long, value_enum, default_value_t = Mode::Verified)]
    pub guard_mode: Mode,
    /// What the optimiser minimises when it replaces a proposal: project (the safe command
    /// closest to the proposal) or cost (eq. 26, the cheapest safe command of the hour, as the
    /// paper's SA2CO).
    #[arg(long, default_value = Fallback::default().name())]
    pub fallback: Fallback,
    /// persistence: energy is held for the hours in which the idle feeder was short of voltage
    /// the day before, so that least harm has some to spend; none: nothing held (the paper's guard).
    #[arg(long, value_enum, default_value_t = Reserve::default())]
    pub reserve: Reserve,
}

impl Default for GuardFlags {
    fn default() -> Self {
        GuardFlags::from_config(&GuardConfig::default())
    }
}

impl GuardFlags {
    /// The configuration these flags ask for. `network` is `policy_network`, the network that
    /// came with the policy (none: refused, naming the flag).
    pub fn config(&self, policy_network: Option<&Path>) -> Result<GuardConfig, String> {
        let dir = match self.assessor.as_str() {
            "exact" => None,
            "network" => Some(policy_network.ok_or("--guard network: this policy came with no frozen security network; give its folder, or --guard exact")?.to_path_buf()),
            d => Some(PathBuf::from(d)),
        };
        let assessor = match (dir, self.exact_band) {
            (None, None) => AssessorConfig::Exact,
            (None, Some(_)) => return Err("--exact-band needs a security network to go with (--guard network or DIR); the exact power flow already checks everything".into()),
            (Some(dir), None) => AssessorConfig::Network { dir },
            (Some(dir), Some(b)) if b.is_finite() && b >= 0.0 => AssessorConfig::Hybrid { dir, band_pu: b },
            (Some(_), Some(b)) => return Err(format!("--exact-band must be a non-negative number of p.u., got {b}")),
        };
        Ok(GuardConfig { assessor, mode: self.guard_mode, fallback: self.fallback, reserve: self.reserve })
    }

    /// The flags that give `c` to another process.
    pub fn from_config(c: &GuardConfig) -> Self {
        GuardFlags {
            assessor: c.assessor.dir().map_or("exact".to_string(), |d| d.display().to_string()),
            exact_band: c.assessor.band_pu(),
            guard_mode: c.mode,
            fallback: c.fallback,
            reserve: c.reserve,
        }
    }

    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec!["--guard".to_string(), self.assessor.clone()];
        if let Some(b) = self.exact_band {
            v.extend(["--exact-band".to_string(), format!("{b:?}")]);
        }
        v.extend(["--guard-mode".to_string(), self.guard_mode.name().to_string(), "--fallback".to_string(), self.fallback.name().to_string()]);
        v.extend(["--reserve".to_string(), self.reserve.name().to_string()]);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        g: GuardFlags,
    }

    fn parse(args: &[String]) -> Result<GuardFlags, clap::Error> {
        Cli::try_parse_from(std::iter::once("x".to_string()).chain(args.iter().cloned())).map(|c| c.g)
    }

    /// No flags: verified with the exact check, project fallback; every configuration goes through
    /// the flags another process is given and back unchanged, unguarded included.
    #[test]
    fn every_configuration_round_trips_through_the_flags() {
        assert_eq!(parse(&[]).unwrap().config(None).unwrap(), GuardConfig::default());
        assert_eq!(GuardConfig::default(), GuardConfig { assessor: AssessorConfig::Exact, mode: Mode::Verified, fallback: Fallback::Project, reserve: Reserve::Persistence });
        let dir = PathBuf::from("/m/a b/security");
        let assessors = [AssessorConfig::Exact, AssessorConfig::Network { dir: dir.clone() }, AssessorConfig::Hybrid { dir: dir.clone(), band_pu: 0.1 + 0.2 }];
        for assessor in &assessors {
            for &mode in Mode::ALL {
                for fallback in Fallback::ALL.iter().copied() {
                    for &reserve in Reserve::ALL {
                        let c = GuardConfig { assessor: assessor.clone(), mode, fallback, reserve };
                        let back = parse(&GuardFlags::from_config(&c).to_args()).unwrap().config(None).unwrap();
                        assert_eq!(back, c);
                        let json: GuardConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
                        assert_eq!(json, c);
                    }
                }
            }
        }
        let before: GuardConfig = serde_json::from_str(r#"{"assessor":{"kind":"exact"},"mode":"verified","fallback":"project"}"#).unwrap();
        assert_eq!(before.reserve, Reserve::Persistence, "a configuration from before the reserve reads as the default");
        let net = parse(&["--guard".into(), "network".into()]).unwrap();
        assert_eq!(net.config(Some(&dir)).unwrap().assessor, AssessorConfig::Network { dir: dir.clone() });
        assert!(net.config(None).unwrap_err().contains("--guard network"));
        let band = parse(&["--exact-band".into(), "0.01".into()]).unwrap();
        assert!(band.config(None).unwrap_err().contains("--exact-band needs a security network"));
        assert!(parse(&["--guard-mode".into(), "trusting".into()]).is_err());
        let e = parse(&["--fallback".into(), "nearest".into()]).unwrap_err().to_string();
        assert!(e.contains("'nearest'") && e.contains("[possible values: cost, project]"), "{e}");
    }
}
