//! Several hosts: iceoryx2 0.10's link tunnel (`iceoryx2-link`, `iceoryx2-link-tunnel`) over its
//! Zenoh carrier (`iceoryx2-integrations-zenoh-link-carrier`), driven by `sa2co tunnel` ([`main`]),
//! one process per host.
//!
//! - **What crosses**: only the run's services that [`allowed`] names (an allow-list of exact
//!   service names under `sa2co/<run>/`); the command service only when the guard is placed on
//!   the other host; the solver's requests and answers (a publish–subscribe pair, since the 0.10
//!   tunnel carries no request–response) only when the solver is apart from the guard. `swap`
//!   (request–response, the launcher's) never crosses.
//! - **Who may speak**: every peer authenticates with Zenoh's user and password (the dictionary
//!   file both sides share); a handshake that fails it is refused by Zenoh and counted here
//!   ([`refusals`]), from Zenoh's own report of the failure.
//! - **Latency**: the tunnel spawns no threads; [`drive`] wakes on the carrier's reactive wake
//!   (a Zenoh sample arrived) and on the run's own wake events (a local process sent something),
//!   and discovers every [`Options::discover_ms`] until set-up, then checks its peers every
//!   [`PEER_CHECK`] and discovers every [`SETTLED_DISCOVERY`]. No polling interval sits in the data path. The
//!   wake events themselves are rung on each host by its tunnel, after it published what the
//!   peer sent, not bridged (a bridged wake could overtake its sample).
//! - **What it moved**: per service and direction, messages and bytes ([`Stats`]), from a
//!   wrapper around the carrier's channels.
//! - **A slow link without netem** ([`Options::delay`]): the same wrapper can hold every frame
//!   this side sends for a delay with jitter ([`Delay`]), a WAN stand-in for kernels without
//!   `sch_netem`.
//!
//! The tunnel itself, and `sa2co node`, are built with the `carrier` feature, which brings in
//! Zenoh (most of the workspace's dependencies). Without it the crate is what a launcher needs to
//! plan a run across hosts: the placement ([`Remote`]), what crosses ([`allowed`]), the tunnel's
//! statistics ([`Stats`]) and the run's password file.

#[cfg(feature = "carrier")]
pub mod node;
#[cfg(feature = "carrier")]
mod tunnel;
#[cfg(feature = "carrier")]
pub use tunnel::*;

use anyhow::{Context, Result};
use sa2co_ipc::service::Role;
use sa2co_ipc::topic;
use sa2co_ipc::Topic;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The user every sa2co peer presents; the password is the run's (or the node's) secret.
pub const USER: &str = "sa2co";

/// Where each role runs: `true` for the other host (the one that is not the simulator's).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Remote {
    pub agent: bool,
    pub guard: bool,
    pub solver: bool,
}

impl Remote {
    /// `agent,solver`: the roles placed on the other host.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut r = Remote::default();
        for item in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            match item {
                "agent" => r.agent = true,
                "guard" => r.guard = true,
                "solver" => r.solver = true,
                "sim" => return Err("the simulator is the grid: it stays on the launcher's host; place agent, guard or solver".into()),
                x => return Err(format!("'{x}': the roles that can be placed on another host are agent, guard and solver")),
            }
        }
        if r == Remote::default() {
            return Err("name at least one role (agent, guard, solver)".into());
        }
        Ok(r)
    }

    pub fn roles(&self) -> Vec<&'static str> {
        [(self.agent, "agent"), (self.guard, "guard"), (self.solver, "solver")].into_iter().filter(|x| x.0).map(|x| x.1).collect()
    }

    pub fn is_remote(&self, role: Role) -> bool {
        match role {
            Role::Agent => self.agent,
            Role::Guard => self.guard,
            Role::Solver => self.solver,
            _ => false,
        }
    }
}

/// The run's services the tunnel carries for a placement, as leaves under `sa2co/<run>/`.
/// Telemetry (simulator → launcher) and the launcher's swap service stay on the simulator's
/// host; the solver's requests cross only when it is apart from the guard; the command service crosses only when the guard was placed remote.
pub fn allowed(remote: Remote) -> Vec<String> {
    let mut leaves = vec!["lifecycle".to_string()];
    if remote.agent || remote.guard {
        leaves.push(topic::State::NAME.into());
    }
    if remote.agent != remote.guard {
        leaves.push(topic::Proposal::NAME.into());
        leaves.push("wake/guard".into());
    }
    if remote.agent {
        leaves.push(topic::Transition::NAME.into());
        leaves.push("wake/agent".into());
    }
    if remote.guard {
        leaves.push(topic::Command::NAME.into());
        leaves.push("wake/sim".into());
        if !remote.agent {
            leaves.push("wake/agent".into());
        }
    }
    if remote.solver != remote.guard {
        leaves.push(topic::SolveRequest::NAME.into());
        leaves.push(topic::SolveResponse::NAME.into());
        leaves.push("wake/solver".into());
        leaves.push("wake/guard".into());
    }
    leaves.sort();
    leaves.dedup();
    leaves
}

/// What a tunnel did, written to [`Options::stats`].
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Stats {
    pub carrier: String,
    pub zenoh: String,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub authentication: String,
    /// The delay line on sent frames, if any ([`Options::delay`]).
    pub delay: Option<String>,
    /// Full service names the allow-list admits.
    pub allowed: Vec<String>,
    /// Services with an open channel (bridged), by name.
    pub bridged: Vec<String>,
    /// Zenoh peers connected now.
    pub peers: usize,
    /// Process start → the first peer connected, and every allowed service bridged here and
    /// offered by the peer (so both ends' channels exist), ms.
    pub setup_ms: Option<f64>,
    /// Per service: (messages, bytes) sent to the peer and received from it.
    pub out: BTreeMap<String, (u64, u64)>,
    #[serde(rename = "in")]
    pub inbound: BTreeMap<String, (u64, u64)>,
    /// Handshakes Zenoh refused for failed authentication, and the last reason it gave.
    pub refused_peers: u64,
    pub refused_reason: Option<String>,
    /// Times the peer was lost after it had connected.
    pub disconnects: u64,
    /// Times a settled tunnel found its peers changed (lost, or back under a new id).
    pub peer_changes: u64,
    pub wakeups: u64,
    /// Discovery passes, and the longest: nothing propagates during one.
    pub discoveries: u64,
    pub discover_ms_max: f64,
    /// Propagations that moved frames although no wake came (found when the wait timed out,
    /// at the next discovery or peer check): a missed wake-up costs up to that wait.
    pub moved_without_wake: u64,
    /// Propagation or discovery errors the link reported (it stays usable).
    pub errors: u64,
    pub last_error: Option<String>,
    pub finished: bool,
}

impl Stats {
    pub fn ready(&self) -> bool {
        self.setup_ms.is_some()
    }
    pub fn totals(&self) -> ((u64, u64), (u64, u64)) {
        let sum = |m: &BTreeMap<String, (u64, u64)>| m.values().fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        (sum(&self.out), sum(&self.inbound))
    }
    pub fn read(path: &std::path::Path) -> Option<Stats> {
        serde_json::from_slice(&std::fs::read(path).ok()?).ok()
    }
}

// ---------------------------------------------------------------- counting carrier

/// Writes a fresh password file (mode 0600): `sa2co:<32 hex digits from /dev/urandom>`.
pub fn write_password_file(path: &std::path::Path) -> Result<()> {
    use std::io::{Read, Write};
    use std::os::unix::fs::OpenOptionsExt;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).open(path).with_context(|| format!("creating {}", path.display()))?;
    writeln!(f, "{USER}:{hex}")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placements_and_what_crosses() {
        let s = Remote::parse("agent,solver").unwrap();
        let al = allowed(s);
        assert!(al.contains(&"solve/request".to_string()) && al.contains(&"solve/response".to_string()) && al.contains(&"wake/solver".to_string()), "{al:?}");
        assert!(!allowed(Remote::parse("guard,solver").unwrap()).iter().any(|x| x.starts_with("solve/")), "solver beside the guard: its requests stay on their host");
        assert!(Remote::parse("sim").unwrap_err().contains("grid"));
        assert!(Remote::parse("gpu").is_err());
        let a = Remote::parse("agent").unwrap();
        let al = allowed(a);
        assert!(!al.contains(&"command".to_string()), "the command service never crosses unless the guard is remote: {al:?}");
        assert!(al.contains(&"state".to_string()) && al.contains(&"proposal".to_string()));
        let g = Remote::parse("guard,solver").unwrap();
        assert!(allowed(g).contains(&"command".to_string()));
        let all = Remote::parse("agent,guard,solver").unwrap();
        assert!(!allowed(all).contains(&"proposal".to_string()), "agent and guard together: proposals stay on their host");
        for r in [a, g, all, s] {
            let al = allowed(r);
            assert!(!al.iter().any(|x| x == "telemetry" || x == "swap"), "{al:?}");
        }
    }
}
