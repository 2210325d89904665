//! Several hosts: the run across two "hosts" on one machine, and who may speak.
//!
//! - Without root, over loopback: a rogue peer without credentials, or with a wrong password,
//!   gets neither a proposal nor a command into a run's shared memory, and the run's tunnel
//!   counts the refusal; the same peer with the run's password gets a proposal in (so the test
//!   can see a delivery) but still no command, since the command service crosses only when the
//!   guard is placed remote.
//! - As root with `ip`: `sa2co run --netns-demo` (two network namespaces, a veth pair, the second
//!   host with its own iceoryx2 domain): the lockstep trajectory equals the in-process loop's
//!   (and so one host's), with the agent remote and with guard and solver remote; a kill -9 of
//!   the remote agent is survived; `--netem` where the kernel has sch_netem.
//!
//! Skipped, saying why, when not root or `ip` is missing. Every namespace made is removed, on
//! every path (the launcher's own Drop, and [`Sweep`] here should a test kill the launcher).

use sa2co_e2e::*;
use sa2co_ipc::msg::{CommandHeader, Meta, ProposalHeader};
use sa2co_ipc::service::{self, Role, RunId};
use sa2co_ipc::topic;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn root_and_ip() -> Option<String> {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        return Some("not root: network namespaces need root".into());
    }
    if !Command::new("ip").arg("-V").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success()) {
        return Some("the `ip` command is missing".into());
    }
    None
}

macro_rules! need_root {
    () => {
        if let Some(why) = root_and_ip() {
            eprintln!("SKIPPED: {why}");
            return;
        }
    };
}

/// Removes what a run of `run_id` made, should its launcher have been killed before its own
/// clean-up ran (the launcher removes all of it on every path it lives through).
struct Sweep(String);

impl Drop for Sweep {
    fn drop(&mut self) {
        if self.0.is_empty() {
            return;
        }
        let short = &self.0[self.0.len() - 8..];
        for side in ["a", "b"] {
            let _ = Command::new("ip").args(["netns", "del", &format!("sa2co-{short}-{side}")]).stderr(Stdio::null()).status();
        }
        let _ = std::fs::remove_dir_all(format!("/dev/shm/sa2co-host-b-{}", self.0));
        let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("sa2co-hosts-{}", self.0)));
    }
}

fn netns_list() -> String {
    String::from_utf8_lossy(&Command::new("ip").args(["netns", "list"]).output().map(|o| o.stdout).unwrap_or_default()).into_owned()
}

/// Nothing of the run is left: no namespace, no folder.
fn assert_cleaned(run_id: &str) {
    let short = &run_id[run_id.len() - 8..];
    assert!(!netns_list().contains(short), "the run's namespaces were removed: {}", netns_list());
    assert!(!Path::new(&format!("/dev/shm/sa2co-host-b-{run_id}")).exists(), "the second host's domain was removed");
}

fn run_hosts(args: &[&str]) -> Finished {
    let r = start(args);
    let sweep = Sweep(r.run_id.clone());
    let f = r.finish();
    assert_cleaned(&sweep.0);
    f
}

fn assert_two_hosts(f: &Finished, remote: &[&str]) {
    let s = &f.summary;
    for role in ["sim", "agent", "guard", "solver"] {
        let host = s["placement"][role].as_str().unwrap_or_else(|| panic!("placement of {role}: {s}"));
        assert_eq!(host.starts_with("second host"), remote.contains(&role), "{role}: {host}");
    }
    let t = &s["tunnel"];
    assert!(t["carrier"].as_str().unwrap().contains("zenoh"), "{t}");
    assert!(t["authentication"].as_str().unwrap().contains("usrpwd"), "{t}");
    assert!(t["to_remote"]["messages"].as_u64().unwrap() > 0 && t["from_remote"]["messages"].as_u64().unwrap() > 0, "{t}");
    assert_eq!(t["refused_peers"], 0, "{t}");
    let services: Vec<&str> = t["services"].as_array().unwrap().iter().map(|x| x.as_str().unwrap()).collect();
    assert_eq!(services.contains(&"command"), remote.contains(&"guard"), "the command service crosses only with the guard remote: {services:?}");
    println!(
        "HOSTS {remote:?}: tunnel set-up {:.0} ms; to the second host {} messages / {} bytes, back {} / {}; end to end p50 {:.1} µs, p99 {:.1} µs",
        t["setup_ms"].as_f64().unwrap(),
        t["to_remote"]["messages"],
        t["to_remote"]["bytes"],
        t["from_remote"]["messages"],
        t["from_remote"]["bytes"],
        s["latency_us"]["end_to_end"]["p50"].as_f64().unwrap_or(f64::NAN),
        s["latency_us"]["end_to_end"]["p99"].as_f64().unwrap_or(f64::NAN)
    );
}

#[test]
fn two_hosts_in_lockstep_give_the_one_host_trajectory() {
    need_root!();
    let reference = in_process("rule", 72, None);
    let f = run_hosts(&["--days", "3", "--agent", "rule", "--guard", "exact", "--netns-demo", "agent"]);
    assert_eq!(f.summary["steps"], 72, "{}", f.stderr);
    assert_same(&f.trace, &reference);
    assert_eq!(f.summary["commands"]["agent"], 72, "lockstep: every step the agent's");
    assert_two_hosts(&f, &["agent"]);
    // The guard and its solver on the second host: commands cross back to the simulator.
    let f = run_hosts(&["--days", "1", "--agent", "rule", "--guard", "exact", "--netns-demo", "guard,solver"]);
    assert_same(&f.trace, &reference[..24]);
    assert_two_hosts(&f, &["guard", "solver"]);
    // The agent and the solver on the second host, the guard here: the guard's requests cross and
    // the answers come back. Random proposals over 20 days fall back a few times.
    let reference = in_process("random:7", 480, None);
    let fallbacks = reference.iter().filter(|s| s.source == "optimiser").count() as u64;
    assert!(fallbacks > 0, "no step fell back: the solver across the link was not exercised");
    let f = run_hosts(&["--days", "20", "--agent", "random:7", "--guard", "exact", "--netns-demo", "agent,solver"]);
    assert_same(&f.trace, &reference);
    assert_two_hosts(&f, &["agent", "solver"]);
    let t = &f.summary["tunnel"];
    assert_eq!(t["to_remote_by_service"]["solve/request"]["messages"], fallbacks, "one request a fallback: {t}");
    assert_eq!(t["from_remote_by_service"]["solve/response"]["messages"], fallbacks, "one answer a request: {t}");
}

#[test]
fn a_remote_agent_killed_is_restarted_on_its_host() {
    need_root!();
    let mut r = start(&["--days", "5", "--realtime", "50", "--agent", "rule", "--netns-demo", "agent"]);
    let sweep = Sweep(r.run_id.clone());
    r.wait_started();
    std::thread::sleep(Duration::from_millis(500));
    let pid = r.pids["agent"];
    let at = sa2co_ipc::now_ns();
    kill9(pid);
    let f = r.finish();
    assert_cleaned(&sweep.0);
    let s = &f.summary;
    assert_eq!(s["steps"], 120, "{}", f.stderr);
    assert_eq!(s["refused_commands"], 0);
    assert_eq!(s["unsafe_executed"], 0);
    assert_replays(&f.trace);
    let x = &s["restarts"][0];
    assert_eq!((x["role"].as_str(), x["pid"].as_u64(), x["cause"].as_str()), (Some("agent"), Some(u64::from(pid)), Some("exited (signal 9)")), "{s}");
    let late = assert_replacement_serves(&f, x);
    assert_eq!(s["placement"]["agent"].as_str().map(|h| h.starts_with("second host")), Some(true));
    println!(
        "HOSTS kill -9 remote agent: detected after {:.1} ms, ready after {:.1} ms, serving again after {:.1} ms; {late} steps to the optimiser",
        (x["detected_ns"].as_u64().unwrap().saturating_sub(at)) as f64 / 1e6,
        x["ready_ms"].as_f64().unwrap(),
        x["recovery_ms"].as_f64().unwrap()
    );
}

/// After the restart `x` recovered, the replacement serves every step, but for one whose proposal
/// came late, which the run's record lists. Returns how many steps were late.
fn assert_replacement_serves(f: &Finished, x: &serde_json::Value) -> usize {
    let back = x["recovered_at_step"].as_u64().expect("the replacement served") as usize;
    let listed: Vec<u64> = f.summary["tunnel"]["link_cost"]["agent_late_steps"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    let late = assert_agent_serves(&f.trace, back, Some("1"));
    assert!(late.iter().all(|&i| listed.contains(&(i as u64))), "every late step is in the record: late {late:?}, listed {listed:?}");
    listed.len()
}

/// Whether this kernel has `tc netem` (a scratch namespace is made and removed to find out).
fn netem_missing() -> Option<String> {
    let ns = format!("sa2co-netem-probe-{}", std::process::id());
    let ok = |args: &[&str]| Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !ok(&["netns", "add", &ns]) {
        return Some("cannot make a scratch namespace".into());
    }
    let have = ok(&["netns", "exec", &ns, "tc", "qdisc", "add", "dev", "lo", "root", "netem", "delay", "1ms"]);
    ok(&["netns", "del", &ns]);
    (!have).then(|| "this kernel has no tc netem (sch_netem): `tc qdisc add … netem` says the qdisc kind is unknown".into())
}

/// The late steps of a run, checked against its trace: each was served by the optimiser for
/// `agent_late`, and the summary counts each once, in `fallback_reasons` and in `link_cost`.
fn late_steps_served_and_counted(f: &Finished) -> Vec<u64> {
    let s = &f.summary;
    let late: Vec<u64> = s["tunnel"]["link_cost"]["agent_late_steps"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    let in_trace: Vec<u64> = f.trace.iter().filter(|r| r["reason"] == "agent_late").map(|r| num(r, "step") as u64).collect();
    assert_eq!(late, in_trace, "link_cost names exactly the trace's agent_late steps");
    assert!(f.trace.iter().filter(|r| r["reason"] == "agent_late").all(|r| r["source"] == "optimiser"), "every late step served by the optimiser");
    assert_eq!(s["fallback_reasons"]["agent_late"].as_u64().unwrap_or(0), late.len() as u64, "every late step counted: {s}");
    late
}

/// 10 ± 2 ms each way with `--realtime 100` (the issue's WAN goal), through `tc netem` where the
/// kernel has it and through the tunnels' delay line where it does not (the run says which).
/// The agent deadline (40 ms) covers the round trip (16–24 ms): no step should be late, yet
/// whatever the link does every step is served and safe. A second run with a 21 ms deadline
/// puts the same round trip across the deadline, so that late proposals do happen and each
/// must be served by the optimiser and counted.
#[test]
fn a_slow_link_is_covered_by_the_optimiser_and_counted() {
    need_root!();
    let substitute = netem_missing();
    if let Some(why) = &substitute {
        eprintln!("NOTE: {why}; --netem runs through the tunnels' delay line");
    }
    for deadline in [None, Some("21")] {
        let mut args = vec!["--days", "2", "--realtime", "100", "--agent", "rule", "--guard", "exact", "--netns-demo", "agent", "--netem", "10,2"];
        if let Some(d) = deadline {
            args.extend(["--agent-deadline-ms", d]);
        }
        let f = run_hosts(&args);
        let s = &f.summary;
        assert_eq!(s["steps"], 48, "no step lost: {}", f.stderr);
        assert_eq!(s["unsafe_executed"], 0);
        assert_eq!(s["refused_commands"], 0);
        assert_replays(&f.trace);
        let wan = s["tunnel"]["wan"].as_str().unwrap_or_default();
        assert_eq!(wan.contains("delay line"), substitute.is_some(), "{wan}");
        assert_eq!(f.stderr.contains("WARNING: this kernel has no tc netem"), substitute.is_some(), "the run says loudly that netem was replaced");
        let late = late_steps_served_and_counted(&f);
        // The delay is there: a step's command comes after a round trip of at least 2 × 8 ms
        // (served by the agent) or after the deadline (by the optimiser); on one host, < 1 ms.
        let p50 = s["latency_us"]["end_to_end"]["p50"].as_f64().unwrap();
        assert!(p50 >= 16_000.0, "end to end p50 {p50} µs: the link's delay was applied");
        match deadline {
            // Most steps (a starved vCPU, with the suite's other tests on it, may stall a few).
            None => assert!(late.len() * 4 < 48, "a 40 ms deadline covers a 16–24 ms round trip: {late:?}"),
            Some(_) => assert!(!late.is_empty() && late.len() < 48, "a 21 ms deadline splits the 16–24 ms round trips: {late:?}"),
        }
        println!("HOSTS 10±2 ms ({wan}), --realtime 100, agent deadline {} ms: {} of 48 steps late, end to end p50 {p50:.0} µs", deadline.unwrap_or("40"), late.len());
    }
}

/// The veth taken down for 1.5 s mid-run and brought back: the steps the link cost go to the
/// optimiser and are counted, nothing unassessed executes, no step is lost, and the remote
/// agent serves again once TCP retransmits (its back-off after a 1.5 s cut: about 3 s).
#[test]
fn a_cut_link_is_covered_and_recovers() {
    need_root!();
    // 240 steps of 50 ms: 12 s; the cut from about 2 s to 3.5 s.
    let mut r = start(&["--days", "10", "--realtime", "50", "--agent", "rule", "--guard", "exact", "--netns-demo", "agent"]);
    let sweep = Sweep(r.run_id.clone());
    r.wait_started();
    let short = sweep.0[sweep.0.len() - 8..].to_string();
    let (ns, veth) = (format!("sa2co-{short}-a"), format!("s2c{short}a"));
    let set = |state: &str| assert!(Command::new("ip").args(["netns", "exec", &ns, "ip", "link", "set", &veth, state]).status().unwrap().success(), "ip link set {veth} {state}");
    std::thread::sleep(Duration::from_secs(2));
    set("down");
    std::thread::sleep(Duration::from_millis(1500));
    set("up");
    let f = r.finish();
    assert_cleaned(&sweep.0);
    let s = &f.summary;
    assert_eq!(s["steps"], 240, "no step lost: {}", f.stderr);
    assert_eq!(s["unsafe_executed"], 0);
    assert_eq!(s["refused_commands"], 0);
    assert_replays(&f.trace);
    let late = late_steps_served_and_counted(&f);
    // 1.5 s is 30 steps: at least those the cut spanned whole were late.
    assert!(late.len() >= 28, "the cut's steps went to the optimiser: {late:?}");
    // Recovered: the last 3 s (60 steps) are the remote agent's again, but for a rare late one.
    let tail_agent = f.trace[180..].iter().filter(|r| r["source"] == "agent").count();
    assert!(tail_agent >= 58, "the agent serves again after the link came back: {tail_agent} of the last 60 steps; late {late:?}");
    let t = &s["tunnel"];
    println!(
        "HOSTS cut link 1.5 s: {} steps to the optimiser (steps {}..={}), disconnects {}, link errors {}; the agent served {tail_agent} of the last 60",
        late.len(),
        late.first().unwrap(),
        late.last().unwrap(),
        t["disconnects"],
        t["link_errors"]
    );
}

// ------------------------------------------------------------ who may speak (loopback, no root)

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

struct Tunnel(Child);

impl Drop for Tunnel {
    fn drop(&mut self) {
        // SAFETY: our own child.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) && self.0.try_wait().ok().flatten().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn tunnel(args: &[String]) -> Tunnel {
    Tunnel(Command::new(bin("sa2co")).arg("tunnel").args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit()).spawn().expect("starting sa2co tunnel"))
}

fn stats(p: &Path) -> serde_json::Value {
    std::fs::read(p).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or(serde_json::Value::Null)
}

/// A peer in iceoryx2 domain `prefix` with its own tunnel to 127.0.0.1:`port`, publishing
/// proposals and commands for `run` (marked assessed, for step 0) every 5 ms for `for_ms`.
/// Returns what the run's host received: (proposals, commands).
fn rogue(run: RunId, port: u16, prefix: &str, password: Option<&Path>, dir: &Path, for_ms: u64) -> (usize, usize) {
    let host = service::node(Role::Launcher, run).unwrap();
    let proposals = service::open_topic::<topic::Proposal>(&host, run).unwrap().subscriber_builder().create().unwrap();
    let commands = service::open_topic::<topic::Command>(&host, run).unwrap().subscriber_builder().create().unwrap();

    let node = sa2co_link::domain_node(Some(prefix), "sa2co-rogue").unwrap();
    let pp = service::publisher::<topic::Proposal>(&service::open_topic::<topic::Proposal>(&node, run).unwrap(), 4).unwrap();
    let cp = service::publisher::<topic::Command>(&service::open_topic::<topic::Command>(&node, run).unwrap(), 4).unwrap();
    let mut args: Vec<String> =
        ["--run", &run.to_string(), "--allow", "proposal", "--allow", "command", "--connect", &format!("tcp/127.0.0.1:{port}"), "--iox-prefix", prefix].map(String::from).to_vec();
    match password {
        Some(p) => args.extend(["--password-file".into(), p.display().to_string()]),
        None => args.push("--insecure".into()),
    }
    args.extend(["--stats".into(), dir.join(format!("{prefix}.json")).display().to_string()]);
    let _t = tunnel(&args);
    let (mut np, mut nc) = (0, 0);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(for_ms) {
        let meta = Meta::new(run.0, 0);
        service::send(&pp, ProposalHeader { meta, ..Default::default() }, &[&[0.5, 0.5, 0.5, 0.5]]).unwrap();
        service::send(&cp, CommandHeader { meta, assessed: sa2co_ipc::msg::ASSESSED, ..Default::default() }, &[&[0.5, 0.5, 0.5, 0.5]]).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        while proposals.receive().unwrap().is_some() {
            np += 1;
        }
        while commands.receive().unwrap().is_some() {
            nc += 1;
        }
    }
    (np, nc)
}

#[test]
fn a_rogue_peer_gets_nothing_in_and_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunId::fresh();
    let port = free_port();
    let password = dir.path().join("password");
    sa2co_link::write_password_file(&password).unwrap();
    let host_stats = dir.path().join("host.json");
    // The run's host, with the agent placed remote: proposals may cross, commands may not.
    let allow = sa2co_link::allowed(sa2co_link::Remote::parse("agent").unwrap());
    let mut args: Vec<String> = vec!["--run".into(), run.to_string(), "--listen".into(), format!("tcp/127.0.0.1:{port}"), "--password-file".into(), password.display().to_string()];
    for a in &allow {
        args.extend(["--allow".into(), a.clone()]);
    }
    args.extend(["--stats".into(), host_stats.display().to_string()]);
    let _host = tunnel(&args);
    let t0 = Instant::now();
    while stats(&host_stats)["listen"].is_null() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }

    let (p, c) = rogue(run, port, "rg1_", None, dir.path(), 3000);
    assert_eq!((p, c), (0, 0), "a peer without credentials: nothing in");
    let refused_after_none = wait_refused(&host_stats, 1);
    assert!(refused_after_none >= 1, "the run's tunnel counted the refusal: {}", stats(&host_stats));

    let wrong = dir.path().join("wrong");
    sa2co_link::write_password_file(&wrong).unwrap();
    let (p, c) = rogue(run, port, "rg2_", Some(&wrong), dir.path(), 3000);
    assert_eq!((p, c), (0, 0), "a peer with a wrong password: nothing in");
    let refused = wait_refused(&host_stats, refused_after_none + 1);
    assert!(refused > refused_after_none, "counted again: {}", stats(&host_stats));
    let reason = stats(&host_stats)["refused_reason"].as_str().unwrap_or_default().to_string();

    // The control: with the run's password the same peer's proposals arrive, so the zeros
    // above are the refusal; its commands still do not (the guard is not placed there).
    let (p, c) = rogue(run, port, "rg3_", Some(&password), dir.path(), 4000);
    assert!(p > 0, "with the password, proposals cross (the test can see a delivery)");
    assert_eq!(c, 0, "the command service never crosses unless the guard is placed remote");
    println!("HOSTS rogue peers: refused {refused} handshakes ({reason}); with the password {p} proposals in, 0 commands");
}

fn wait_refused(p: &Path, at_least: u64) -> u64 {
    let t0 = Instant::now();
    loop {
        let n = stats(p)["refused_peers"].as_u64().unwrap_or(0);
        // Generous: on a loaded 2-core machine the rogue's session can take seconds to start.
        if n >= at_least || t0.elapsed() > Duration::from_secs(15) {
            return n;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

// ------------------------------------------------------------ real hosts: `sa2co node` (root)

/// A second "machine" for `sa2co node`: a namespace joined to this one by a veth pair, with its
/// own iceoryx2 domain and its own installed `sa2co` (a copy of the binary alone in `bin_dir`,
/// as `cargo install` leaves it); removed on drop.
struct NodeHost {
    ns: String,
    veth: String,
    domain: std::path::PathBuf,
    node: Option<Child>,
    addr: String,
    started: std::sync::mpsc::Receiver<(u32, String)>,
}

impl NodeHost {
    fn new(password: &Path, bin_dir: &Path) -> NodeHost {
        let tag = format!("{:06x}", std::process::id() & 0xff_ffff);
        let x = (std::process::id() % 200) as u8;
        let ip = |args: &[&str]| assert!(Command::new("ip").args(args).status().unwrap().success(), "ip {}", args.join(" "));
        let mut h = NodeHost {
            ns: format!("sa2co-node-{tag}"),
            veth: format!("s2n{tag}a"),
            domain: format!("/dev/shm/sa2co-node-{tag}").into(),
            node: None,
            addr: format!("10.78.{x}.2"),
            started: std::sync::mpsc::channel().1,
        };
        ip(&["netns", "add", &h.ns]);
        ip(&["link", "add", &h.veth, "type", "veth", "peer", "name", &format!("s2n{tag}b"), "netns", &h.ns]);
        ip(&["addr", "add", &format!("10.78.{x}.1/30"), "dev", &h.veth]);
        ip(&["link", "set", &h.veth, "up"]);
        ip(&["netns", "exec", &h.ns, "ip", "addr", "add", &format!("{}/30", h.addr), "dev", &format!("s2n{tag}b")]);
        ip(&["netns", "exec", &h.ns, "ip", "link", "set", &format!("s2n{tag}b"), "up"]);
        ip(&["netns", "exec", &h.ns, "ip", "link", "set", "lo", "up"]);
        for d in ["iox", "shm"] {
            std::fs::create_dir_all(h.domain.join(d)).unwrap();
        }
        std::fs::create_dir_all("/tmp/iceoryx2").unwrap();
        std::fs::create_dir_all(bin_dir).unwrap();
        let installed = bin_dir.join("sa2co");
        std::fs::copy(bin("sa2co"), &installed).unwrap();
        let script = r#"mount --bind "$1" /tmp/iceoryx2 && mount --bind "$2" /dev/shm && shift 2 && exec "$@""#;
        let mut node = Command::new("ip")
            .args(["netns", "exec", &h.ns, "sh", "-c", script, "node-host"])
            .arg(h.domain.join("iox"))
            .arg(h.domain.join("shm"))
            .arg(&installed)
            .args(["node", "--listen", &format!("tcp/{}:7447", h.addr), "--password-file"])
            .arg(password)
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let err = node.stderr.take().unwrap();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                // "sa2co node: started pid N: ARGV"
                if let Some(rest) = l.strip_prefix("sa2co node: started pid ") {
                    if let Some((pid, argv)) = rest.split_once(": ") {
                        let _ = tx.send((pid.parse().unwrap_or(0), argv.to_string()));
                    }
                }
            }
        });
        h.node = Some(node);
        h.started = rx;
        h
    }

    fn endpoint(&self) -> String {
        format!("tcp/{}:7447", self.addr)
    }

    /// The pid, on the node, of the first process started there whose command line names `what`,
    /// and that command line (its program as the node resolved it).
    fn pid_of(&self, what: &str) -> (u32, String) {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(60) {
            if let Ok((pid, argv)) = self.started.recv_timeout(Duration::from_secs(1)) {
                if argv.contains(what) {
                    return (pid, argv);
                }
            }
        }
        panic!("the node started no {what}");
    }
}

impl Drop for NodeHost {
    fn drop(&mut self) {
        if let Some(n) = &mut self.node {
            // SAFETY: our own child.
            unsafe { libc::kill(n.id() as libc::pid_t, libc::SIGTERM) };
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(3) && n.try_wait().ok().flatten().is_none() {
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = n.kill();
            let _ = n.wait();
        }
        let _ = Command::new("ip").args(["netns", "del", &self.ns]).status();
        let _ = Command::new("ip").args(["link", "del", &self.veth]).stderr(Stdio::null()).status();
        let _ = std::fs::remove_dir_all(&self.domain);
    }
}

#[test]
fn a_node_on_another_host_serves_the_remote_agent_and_survives_its_kill() {
    need_root!();
    let dir = tempfile::tempdir().unwrap();
    let password = dir.path().join("password");
    sa2co_link::write_password_file(&password).unwrap();
    let node = NodeHost::new(&password, &dir.path().join("bin"));
    let remote = format!("agent@{}", node.endpoint());
    let pw = password.display().to_string();
    // Lockstep: the trajectory of one host.
    let f = run(&["--days", "2", "--agent", "rule", "--guard", "exact", "--remote", &remote, "--password-file", &pw]);
    assert_same(&f.trace, &in_process("rule", 48, None));
    assert_two_hosts(&f, &["agent"]);
    while node.started.try_recv().is_ok() {}
    // Real time: kill -9 the agent on the node; the launcher restarts it there.
    let mut r = start(&["--days", "5", "--realtime", "50", "--agent", "rule", "--remote", &remote, "--password-file", &pw]);
    r.wait_started();
    let (pid, argv) = node.pid_of("sa2co-agent");
    // The node ran its own release's agent (a link to its installed sa2co), not the launcher's.
    let program = std::fs::canonicalize(argv.split(' ').next().unwrap()).unwrap();
    assert_eq!(program, std::fs::canonicalize(dir.path().join("bin/sa2co")).unwrap(), "the node started {argv}");
    std::thread::sleep(Duration::from_millis(500));
    kill9(pid);
    let f = r.finish();
    let s = &f.summary;
    assert_eq!(s["steps"], 120, "{}", f.stderr);
    assert_eq!(s["unsafe_executed"], 0);
    assert_replays(&f.trace);
    let x = &s["restarts"][0];
    assert_eq!((x["role"].as_str(), x["cause"].as_str()), (Some("agent"), Some("exited (signal 9)")), "{s}");
    assert_replacement_serves(&f, x);
    println!("HOSTS node: kill -9 of the remote agent: ready after {:.1} ms, serving again after {:.1} ms", x["ready_ms"].as_f64().unwrap(), x["recovery_ms"].as_f64().unwrap());
}
