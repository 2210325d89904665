//! Several hosts (`sa2co run --netns-demo ROLES`): the named roles run on a second "host" — a
//! network namespace of their own, joined to the simulator's by a veth pair, with an iceoryx2
//! domain of their own (their /dev/shm and /tmp/iceoryx2 are bind-mounted from a per-run
//! folder, so they share no memory with the launcher's host) — and the run's services cross
//! between the two through `sa2co tunnel` (iceoryx2 0.10's link tunnel over Zenoh), one on
//! each side, authenticated by a password made for the run.
//!
//! Every process of the second host is still a child of the launcher (`ip netns exec` execs
//! it), so supervision sees a remote kill -9 by `waitpid` and restarts the process there, and
//! the deadlines judge a late remote agent or solver exactly as on one host. Everything made
//! here (namespaces, veth, folders, tunnels) is removed when [`Hosts`] is dropped, on every path.

use super::procs;
use super::record::StepRec;
use anyhow::{bail, ensure, Context, Result};
use sa2co_ipc::args::TunnelArgs;
use sa2co_ipc::{Reason, Role, RunId, Source};
use sa2co_link::{Remote, Stats};
use serde::Serialize;
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long both tunnels may take to connect and bridge every service of the run.
const SETUP_TIMEOUT: Duration = Duration::from_secs(20);
/// The Zenoh port the second host's tunnel listens on.
const PORT: u16 = 7447;

/// `--netem DELAY_MS[,JITTER_MS[,LOSS_PCT]]`: what `tc netem` adds on both ends of the veth;
/// `--link-delay DELAY_MS[,JITTER_MS]`: the same delay from the tunnels' delay line instead.
/// The units may be written (`10ms,2ms`, `1%`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Netem {
    pub delay_ms: f64,
    pub jitter_ms: f64,
    pub loss_pct: f64,
}

impl std::str::FromStr for Netem {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let units = ["ms", "ms", "%"];
        let v: Vec<f64> = s
            .split(',')
            .enumerate()
            .map(|(i, x)| {
                let x = x.trim();
                x.strip_suffix(units.get(i).copied().unwrap_or(""))
                    .unwrap_or(x)
                    .trim()
                    .parse::<f64>()
                    .map_err(|_| format!("'{s}': expected DELAY_MS[,JITTER_MS[,LOSS_PCT]], e.g. 10ms,2ms"))
            })
            .collect::<Result<_, _>>()?;
        ensure_ok(!v.is_empty() && v.len() <= 3 && v.iter().all(|x| x.is_finite() && *x >= 0.0), format!("'{s}': expected up to three non-negative numbers"))?;
        Ok(Netem { delay_ms: v[0], jitter_ms: v.get(1).copied().unwrap_or(0.0), loss_pct: v.get(2).copied().unwrap_or(0.0) })
    }
}

impl Netem {
    /// `--link-delay`: a delay and a jitter, no loss (the tunnel's channel is reliable).
    pub fn parse_link_delay(s: &str) -> Result<Netem, String> {
        let n: Netem = s.parse()?;
        ensure_ok(n.loss_pct == 0.0, format!("'{s}': the tunnel's delay line delays frames, it cannot lose them: expected DELAY_MS[,JITTER_MS]"))?;
        Ok(n)
    }

    /// What each tunnel's delay line holds a frame for.
    fn line(&self) -> (u64, u64) {
        ((self.delay_ms * 1e3).round() as u64, (self.jitter_ms * 1e3).round() as u64)
    }
}

/// How the WAN is emulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wan {
    /// `tc netem` on both ends of the veth.
    Netem(Netem),
    /// The tunnels' delay line (`--link-delay`, or `--netem` on a kernel without sch_netem).
    Line(Netem),
}

fn fmt_netem(n: &Netem) -> String {
    format!("{},{},{}", n.delay_ms, n.jitter_ms, n.loss_pct)
}

fn ensure_ok(ok: bool, msg: String) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(msg)
    }
}

/// What `--netns-demo` or `--remote` asks for.
#[derive(Debug, Clone)]
pub struct Plan {
    pub remote: Remote,
    pub place: Where,
    /// `--link-delay`: both tunnels delay every frame they send.
    pub link_delay: Option<Netem>,
}

/// Where the second host is.
#[derive(Debug, Clone)]
pub enum Where {
    /// A network namespace on this machine (`--netns-demo`).
    Netns { netem: Option<Netem> },
    /// Another machine running `sa2co node --listen ENDPOINT` (`--remote ROLES@ENDPOINT`), with
    /// the same password file, the same sa2co release, and the files the remote processes read
    /// (scenario, network, series, policy) at the same paths.
    Node { endpoint: String, password_file: PathBuf },
}

/// `ROLES@ENDPOINT`, e.g. `agent@tcp/192.0.2.7:7447`.
pub fn parse_remote(s: &str) -> Result<(Remote, String), String> {
    let (roles, endpoint) = s.split_once('@').ok_or_else(|| format!("'{s}': expected ROLES@ENDPOINT, e.g. agent@tcp/192.0.2.7:7447"))?;
    let remote = Remote::parse(roles)?;
    tunnel_endpoint(endpoint)?;
    Ok((remote, endpoint.to_string()))
}

/// The run's tunnel listens on the node's port + 1.
fn tunnel_endpoint(node: &str) -> Result<String, String> {
    let (head, port) = node.rsplit_once(':').ok_or_else(|| format!("'{node}': expected PROTO/HOST:PORT"))?;
    let port: u16 = port.parse().map_err(|_| format!("'{node}': the port must be a number"))?;
    ensure_ok(head.starts_with("tcp/") && port < u16::MAX, format!("'{node}': expected tcp/HOST:PORT"))?;
    Ok(format!("{head}:{}", port + 1))
}

/// A run across hosts, `sa2co tunnel` or `sa2co node` in a build without the Zenoh carrier.
pub fn needs_carrier() -> anyhow::Error {
    anyhow::anyhow!(
        "several hosts need the Zenoh carrier, and this sa2co was built without it. `scripts/sa2co` \
         builds it for `tunnel`, `node` and `run --netns-demo`/`--remote`; by hand: `cargo build --release \
         --features hosts`"
    )
}

/// Why this machine cannot run the demo, if it cannot: it needs root and `ip`.
pub fn unavailable() -> Option<String> {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        return Some("network namespaces need root".into());
    }
    match Command::new("ip").arg("-V").stdout(Stdio::null()).stderr(Stdio::null()).status() {
        Ok(s) if s.success() => None,
        _ => Some("the `ip` command (iproute2) is missing".into()),
    }
}

/// The two hosts of a run, and everything made for them.
pub struct Hosts {
    run: RunId,
    remote: Remote,
    /// `netns NAME` or `node ENDPOINT`.
    where_: String,
    /// The two namespaces (`--netns-demo`).
    ns: Option<[String; 2]>,
    addr: [String; 2],
    /// Per-run folder on the launcher's host: password file, tunnel statistics.
    dir: PathBuf,
    /// The second host's shared memory and iceoryx2 root, bind-mounted over its /dev/shm and /tmp/iceoryx2.
    domain: Option<PathBuf>,
    tunnels: Vec<Child>,
    stats: [PathBuf; 2],
    wan: Option<Wan>,
    setup_ms: f64,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip").args(args).stdin(Stdio::null()).output().with_context(|| format!("running ip {}", args.join(" ")))?;
    ensure!(out.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    Ok(())
}

fn netns_exec(ns: &str, args: &[&str]) -> Result<()> {
    let mut v = vec!["netns", "exec", ns];
    v.extend_from_slice(args);
    ip(&v)
}

impl Hosts {
    /// Makes the namespaces and the veth, starts both tunnels and waits until they have
    /// connected and bridged every service of the run; from then on the remote roles are started
    /// on the second host by [`procs::spawn`].
    pub fn start(plan: &Plan, run: RunId, tunnel_exe: &Path) -> Result<Hosts> {
        match &plan.place {
            Where::Netns { netem } => Self::start_netns(plan.remote, *netem, plan.link_delay, run, tunnel_exe),
            Where::Node { endpoint, password_file } => Self::start_node(plan.remote, endpoint, password_file, plan.link_delay, run, tunnel_exe),
        }
    }

    /// `--remote ROLES@ENDPOINT`: the far tunnel and the remote roles are started on the node
    /// through `sa2co remote-exec`, each a local child standing in for the remote process.
    fn start_node(remote: Remote, endpoint: &str, password_file: &Path, link_delay: Option<Netem>, run: RunId, exe: &Path) -> Result<Hosts> {
        let t0 = Instant::now();
        let id = format!("{run}");
        let far = tunnel_endpoint(endpoint).map_err(anyhow::Error::msg)?;
        let mut h = Hosts {
            run,
            remote,
            where_: format!("node {endpoint}"),
            ns: None,
            addr: [String::new(), far.clone()],
            dir: std::env::temp_dir().join(format!("sa2co-hosts-{id}")),
            domain: None,
            tunnels: Vec::new(),
            stats: [PathBuf::new(), PathBuf::new()],
            wan: link_delay.map(Wan::Line),
            setup_ms: 0.0,
        };
        std::fs::create_dir_all(&h.dir)?;
        h.stats = [h.dir.join("tunnel-a.json"), PathBuf::new()];
        let password_file = std::path::absolute(password_file)?;
        let allow = sa2co_link::allowed(remote);
        let line = h.line();
        let mut prefix = vec![exe.display().to_string(), "remote-exec".to_string()];
        prefix.extend(sa2co_ipc::args::RemoteExecArgs::prefix(&[endpoint.to_string()], &password_file));
        let b = TunnelArgs { listen: vec![far.clone()], password_file: Some(password_file.clone()), ..line(TunnelArgs::new(run, allow.clone())) };
        let mut cmd = Command::new(&prefix[0]);
        // The node's own sa2co (`own_program`).
        cmd.args(&prefix[1..]).arg("sa2co").arg("tunnel").args(b.to_args());
        h.tunnels.push(spawn_child(cmd).context("starting the node's tunnel")?);
        let a = TunnelArgs { connect: vec![far.clone()], password_file: Some(password_file), stats: Some(h.stats[0].clone()), ..line(TunnelArgs::new(run, allow)) };
        let mut cmd = Command::new(exe);
        cmd.arg("tunnel").args(a.to_args());
        h.tunnels.push(spawn_child(cmd).context("starting this host's tunnel")?);
        h.wait_up(t0, 1)?;
        let roles: Vec<Role> = [Role::Agent, Role::Guard, Role::Solver].into_iter().filter(|r| remote.is_remote(*r)).collect();
        procs::place_elsewhere(procs::Elsewhere { roles, prefix, by_name: true });
        eprintln!("sa2co run {run}: {} on the node {endpoint}; tunnel over Zenoh {far} up after {:.0} ms", remote.roles().join(", "), h.setup_ms);
        Ok(h)
    }

    /// Waits until the first `n` tunnels say they are up (this host's alone suffices: it is up
    /// once the peer offers every service, which the peer does only once its channels exist).
    fn wait_up(&mut self, t0: Instant, n: usize) -> Result<()> {
        loop {
            let ready = self.stats[..n].iter().map(|p| Stats::read(p)).filter(|s| s.as_ref().is_some_and(Stats::ready)).count();
            if ready == n {
                break;
            }
            for (i, t) in self.tunnels.iter_mut().enumerate() {
                if let Some(s) = t.try_wait()? {
                    bail!("the tunnel of the {} host exited while connecting to {}: {}", ["second", "launcher's"][i], self.addr[1], procs::describe(s));
                }
            }
            if t0.elapsed() > SETUP_TIMEOUT {
                bail!("the tunnel to {} ({}) was not up after {SETUP_TIMEOUT:?}", self.where_, self.addr[1]);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        self.setup_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(())
    }

    fn start_netns(remote: Remote, netem: Option<Netem>, link_delay: Option<Netem>, run: RunId, tunnel_exe: &Path) -> Result<Hosts> {
        if let Some(why) = unavailable() {
            bail!("--netns-demo: {why}");
        }
        let t0 = Instant::now();
        let id = format!("{run}");
        let short = &id[id.len() - 8..];
        let (x, y) = ((run.0 >> 8) as u8, (run.0 as u8) & 0x3f);
        let ns = [format!("sa2co-{short}-a"), format!("sa2co-{short}-b")];
        let mut h = Hosts {
            run,
            remote,
            where_: format!("netns {}", ns[1]),
            ns: Some(ns.clone()),
            addr: [format!("10.77.{x}.{}", 4 * y + 1), format!("10.77.{x}.{}", 4 * y + 2)],
            dir: std::env::temp_dir().join(format!("sa2co-hosts-{id}")),
            domain: Some(PathBuf::from(format!("/dev/shm/sa2co-host-b-{id}"))),
            tunnels: Vec::new(),
            stats: [PathBuf::new(), PathBuf::new()],
            wan: link_delay.map(Wan::Line),
            setup_ms: 0.0,
        };
        let domain = h.domain.clone().expect("set above");
        // From here on, Drop removes whatever was made.
        std::fs::create_dir_all(&h.dir)?;
        for d in ["shm", "iox"] {
            std::fs::create_dir_all(domain.join(d))?;
        }
        std::fs::create_dir_all("/tmp/iceoryx2").context("creating /tmp/iceoryx2 (the mount point of the second host's iceoryx2 root)")?;
        for n in &ns {
            ip(&["netns", "add", n])?;
        }
        let veth = [format!("s2c{short}a"), format!("s2c{short}b")];
        ip(&["link", "add", &veth[0], "netns", &ns[0], "type", "veth", "peer", "name", &veth[1], "netns", &ns[1]])?;
        for i in 0..2 {
            netns_exec(&ns[i], &["ip", "addr", "add", &format!("{}/30", h.addr[i]), "dev", &veth[i]])?;
            netns_exec(&ns[i], &["ip", "link", "set", &veth[i], "up"])?;
            netns_exec(&ns[i], &["ip", "link", "set", "lo", "up"])?;
        }
        if let Some(n) = netem {
            h.wan = Some(Wan::Netem(n));
            for i in 0..2 {
                let (d, j, l) = (format!("{}ms", n.delay_ms), format!("{}ms", n.jitter_ms), format!("{}%", n.loss_pct));
                let out = Command::new("ip")
                    .args(["netns", "exec", &ns[i], "tc", "qdisc", "add", "dev", &veth[i], "root", "netem", "delay", &d, &j, "loss", &l])
                    .stdin(Stdio::null())
                    .output()
                    .context("running tc")?;
                let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
                if out.status.success() {
                    continue;
                }
                ensure!(i == 0 && err.contains("qdisc kind is unknown"), "--netem: tc qdisc add dev {} root netem delay {d} {j} loss {l}: {err}", veth[i]);
                ensure!(
                    n.loss_pct == 0.0,
                    "--netem {}: this kernel has no tc netem (tc: {err}), and the tunnels' delay line, which stands in for it, cannot lose frames: drop the loss",
                    fmt_netem(&n)
                );
                eprintln!(
                    "sa2co run {run}: WARNING: this kernel has no tc netem (tc: {err}). --netem {} is emulated by the tunnels' delay line instead (as --link-delay): each tunnel sends every frame of the run {} ms ± {} ms late; Zenoh's own handshakes and keep-alives are not delayed.",
                    fmt_netem(&n),
                    n.delay_ms,
                    n.jitter_ms
                );
                h.wan = Some(Wan::Line(n));
                break;
            }
        }
        let line = h.line();
        let password = h.dir.join("password");
        sa2co_link::write_password_file(&password)?;
        h.stats = [h.dir.join("tunnel-a.json"), h.dir.join("tunnel-b.json")];
        let allow = sa2co_link::allowed(remote);
        let endpoint = format!("tcp/{}:{PORT}", h.addr[1]);
        let b = TunnelArgs { listen: vec![endpoint.clone()], password_file: Some(password.clone()), stats: Some(h.stats[1].clone()), ..line(TunnelArgs::new(run, allow.clone())) };
        let mut cmd = h.host_b_command();
        cmd.arg(tunnel_exe).arg("tunnel").args(b.to_args());
        h.tunnels.push(spawn_child(cmd).context("starting the second host's tunnel")?);
        let a = TunnelArgs { connect: vec![endpoint], password_file: Some(password), stats: Some(h.stats[0].clone()), ..line(TunnelArgs::new(run, allow)) };
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &ns[0]]).arg(tunnel_exe).arg("tunnel").args(a.to_args());
        h.tunnels.push(spawn_child(cmd).context("starting this host's tunnel")?);
        h.wait_up(t0, 2)?;
        let roles: Vec<Role> = [Role::Agent, Role::Guard, Role::Solver].into_iter().filter(|r| remote.is_remote(*r)).collect();
        procs::place_elsewhere(procs::Elsewhere { roles, prefix: h.host_b_prefix(), by_name: false });
        eprintln!(
            "sa2co run {run}: {} on the second host (netns {}, {}); tunnel over Zenoh tcp/{}:{PORT} up after {:.0} ms",
            remote.roles().join(", "),
            ns[1],
            h.addr[1],
            h.addr[1],
            h.setup_ms
        );
        Ok(h)
    }

    /// What sets each tunnel's delay line (nothing unless the WAN is emulated by it).
    fn line(&self) -> impl Fn(TunnelArgs) -> TunnelArgs {
        let (delay_us, jitter_us) = match self.wan {
            Some(Wan::Line(n)) => n.line(),
            _ => (0, 0),
        };
        move |a| TunnelArgs { delay_us, jitter_us, ..a }
    }

    /// `ip netns exec B sh -c 'bind-mount the second host's domain; exec "$@"' …`: what starts
    /// a process on the second host (its network namespace, its own iceoryx2 domain).
    fn host_b_prefix(&self) -> Vec<String> {
        let script = r#"mount --bind "$1" /tmp/iceoryx2 && mount --bind "$2" /dev/shm && shift 2 && exec "$@""#;
        let domain = self.domain.as_ref().expect("a netns host has its domain");
        let d = |x: &str| domain.join(x).display().to_string();
        let ns = &self.ns.as_ref().expect("a netns host")[1];
        ["ip", "netns", "exec", ns, "sh", "-c", script, "sa2co-host-b", &d("iox"), &d("shm")].map(String::from).to_vec()
    }

    fn host_b_command(&self) -> Command {
        let p = self.host_b_prefix();
        let mut c = Command::new(&p[0]);
        c.args(&p[1..]);
        c
    }

    /// Stops both tunnels (they write their final statistics), and reports.
    pub fn finish(mut self, steps: &[StepRec]) -> (BTreeMap<&'static str, String>, TunnelReport) {
        self.stop_tunnels();
        let a = Stats::read(&self.stats[0]).unwrap_or_default();
        let b = if self.stats[1].as_os_str().is_empty() { Stats::default() } else { Stats::read(&self.stats[1]).unwrap_or_default() };
        let placement = self.placement();
        let ((om, ob), (im, ib)) = a.totals();
        let per = |m: &BTreeMap<String, (u64, u64)>| -> BTreeMap<String, Direction> {
            m.iter().map(|(k, v)| (k.rsplit_once(&format!("{}/", self.run)).map_or(k.clone(), |x| x.1.to_string()), Direction { messages: v.0, bytes: v.1 })).collect()
        };
        let link_cost = LinkCost::of(steps, self.remote);
        let report = TunnelReport {
            carrier: a.carrier.clone(),
            authentication: format!("{} (user {}, a password made for the run)", a.authentication, sa2co_link::USER),
            listen: vec![self.addr[1].clone()].into_iter().map(|a| if a.starts_with("tcp/") { a } else { format!("tcp/{a}:{PORT}") }).collect(),
            connect: a.connect.clone(),
            wan: self.wan.map(|w| match w {
                Wan::Netem(n) => format!("tc netem on both ends of the veth: delay {} ms, jitter {} ms, loss {} %", n.delay_ms, n.jitter_ms, n.loss_pct),
                Wan::Line(n) => format!("the tunnels' delay line (not netem): every frame of the run sent {} ms ± {} ms late, each way", n.delay_ms, n.jitter_ms),
            }),
            setup_ms: self.setup_ms,
            services: a.allowed.iter().map(|n| n.rsplit_once(&format!("{}/", self.run)).map_or(n.clone(), |x| x.1.to_string())).collect(),
            to_remote: Direction { messages: om, bytes: ob },
            from_remote: Direction { messages: im, bytes: ib },
            to_remote_by_service: per(&a.out),
            from_remote_by_service: per(&a.inbound),
            refused_peers: a.refused_peers + b.refused_peers,
            disconnects: a.disconnects + b.disconnects,
            peer_changes: a.peer_changes + b.peer_changes,
            link_errors: a.errors + b.errors,
            discoveries: a.discoveries + b.discoveries,
            discovery_ms_max: a.discover_ms_max.max(b.discover_ms_max),
            moved_without_wake: a.moved_without_wake + b.moved_without_wake,
            link_cost,
        };
        (placement, report)
    }

    fn placement(&self) -> BTreeMap<&'static str, String> {
        let here = "this host (the launcher's)".to_string();
        let there = format!("second host: {} ({})", self.where_, self.addr[1]);
        [Role::Sim, Role::Agent, Role::Guard, Role::Solver].into_iter().map(|r| (r.name(), if self.remote.is_remote(r) { there.clone() } else { here.clone() })).collect()
    }

    fn stop_tunnels(&mut self) {
        for t in &mut self.tunnels {
            // SAFETY: our own unreaped child.
            unsafe { libc::kill(t.id() as libc::pid_t, libc::SIGTERM) };
        }
        let t0 = Instant::now();
        for t in &mut self.tunnels {
            while t0.elapsed() < Duration::from_secs(3) {
                if let Ok(Some(_)) = t.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let _ = t.kill();
            let _ = t.wait();
        }
        self.tunnels.clear();
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        procs::place_elsewhere(procs::Elsewhere::NOWHERE);
        self.stop_tunnels();
        for ns in self.ns.iter().flatten() {
            // Deleting a namespace removes its end of the veth, and so the pair.
            let _ = Command::new("ip").args(["netns", "del", ns]).stdout(Stdio::null()).stderr(Stdio::null()).status();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
        if let Some(d) = &self.domain {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// A tunnel process: its own process group, SIGTERM when the launcher dies.
fn spawn_child(mut cmd: Command) -> Result<Child> {
    cmd.stdin(Stdio::null()).process_group(0);
    // SAFETY: prctl is async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Ok(cmd.spawn()?)
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Direction {
    pub messages: u64,
    pub bytes: u64,
}

/// The summary's `tunnel`.
#[derive(Debug, Clone, Serialize)]
pub struct TunnelReport {
    pub carrier: String,
    pub authentication: String,
    /// The second host's endpoint(s), and what the simulator's host connected to.
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// How a WAN was emulated, if it was (`--netem`, `--link-delay`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wan: Option<String>,
    /// Both tunnels started → connected, every service of the run bridged both ways, ms.
    pub setup_ms: f64,
    /// The run's services the tunnel carried (the allow-list; nothing else crosses).
    pub services: Vec<String>,
    pub to_remote: Direction,
    pub from_remote: Direction,
    pub to_remote_by_service: BTreeMap<String, Direction>,
    pub from_remote_by_service: BTreeMap<String, Direction>,
    /// Zenoh handshakes refused for failed authentication, both sides.
    pub refused_peers: u64,
    pub disconnects: u64,
    /// Both tunnels: settled tunnels that found their peers changed (lost, or back under a new id).
    pub peer_changes: u64,
    pub link_errors: u64,
    /// Both tunnels: discovery passes, and the longest (ms), during which nothing propagates.
    pub discoveries: u64,
    pub discovery_ms_max: f64,
    /// Both tunnels: frames found only when the tunnel's wait timed out, no wake having
    /// announced them (each such step waited up to the timeout; 0 when every wake arrives).
    pub moved_without_wake: u64,
    pub link_cost: LinkCost,
}

/// The steps the link cost: the remote agent's proposal came too late (the optimiser served
/// the step), or the remote solver's answer did (hold).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinkCost {
    pub agent_late_steps: Vec<u64>,
    pub solver_late_steps: Vec<u64>,
}

impl LinkCost {
    pub fn of(steps: &[StepRec], remote: Remote) -> LinkCost {
        let mut c = LinkCost::default();
        for s in steps {
            if remote.agent && s.source() != Some(Source::Agent) && Reason::from_u8(s.h.reason) == Some(Reason::AgentLate) {
                c.agent_late_steps.push(s.h.meta.step);
            }
            if remote.solver && s.source() == Some(Source::Hold) && Reason::from_u8(s.h.hold_reason) == Some(Reason::SolverLate) {
                c.solver_late_steps.push(s.h.meta.step);
            }
        }
        c
    }
}

/// One host: every role on it.
pub fn one_host() -> BTreeMap<&'static str, String> {
    [Role::Sim, Role::Agent, Role::Guard, Role::Solver].into_iter().map(|r| (r.name(), "this host (the launcher's)".to_string())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn netem_parses() {
        assert_eq!("10,2".parse::<Netem>().unwrap(), Netem { delay_ms: 10.0, jitter_ms: 2.0, loss_pct: 0.0 });
        assert_eq!("5,1,0.5".parse::<Netem>().unwrap().loss_pct, 0.5);
        assert!("x".parse::<Netem>().is_err());
        assert!("-1".parse::<Netem>().is_err());
        assert_eq!("10ms,2ms".parse::<Netem>().unwrap(), "10,2".parse::<Netem>().unwrap());
        assert_eq!("5, 1ms, 0.5%".parse::<Netem>().unwrap().loss_pct, 0.5);
        assert!("10s".parse::<Netem>().is_err());
        assert_eq!(Netem::parse_link_delay("10ms,2ms").unwrap().line(), (10_000, 2_000));
        assert!(Netem::parse_link_delay("10,2,1").unwrap_err().contains("cannot lose"));
    }
}
