//! Real hosts: `sa2co node` on the other host starts the processes a launcher assigns to it,
//! and `sa2co remote-exec` is the launcher's local stand-in for each of them.
//!
//! The launcher starts every remote process (agent, guard, solver, the far tunnel) as a local
//! child `sa2co remote-exec --connect NODE -- EXE ARGS…`, which asks the node over Zenoh to
//! start `EXE ARGS…`, forwards SIGTERM/SIGINT to it, and ends as it ends: the same exit code,
//! or the same signal raised on itself. So the launcher's supervision (waitpid, kill, restart)
//! works on remote processes unchanged: a kill -9 on the node ends the stand-in by signal 9.
//! A node kills the processes of a stand-in that has gone (its liveliness token is dropped).
//! Both ends authenticate with Zenoh's user and password.
//!
//! A program named without a folder (`sa2co-agent`, `sa2co` for the far tunnel) is the node's
//! own sa2co's, found as the node finds it (beside its `sa2co`, or a link to it): the two hosts
//! need the same release, not the same checkout at the same path. A path runs as it is.

use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

const EXEC: &str = "sa2co/node/exec";
const SIGNAL: &str = "sa2co/node/signal";
const EXIT: &str = "sa2co/node/exit";
const OWNER: &str = "sa2co/node/owner";
/// How long a stand-in waits for a lost link to come back before it gives up.
const LINK_GRACE: Duration = Duration::from_secs(5);

#[derive(Serialize, Deserialize)]
struct ExecRequest {
    argv: Vec<String>,
    /// The stand-in's liveliness key: when it goes, the process is killed.
    owner: String,
}

#[derive(Serialize, Deserialize)]
struct Exited {
    pid: u32,
    code: Option<i32>,
    signal: Option<i32>,
}

fn config(listen: &[String], connect: &[String], password_file: &Option<PathBuf>) -> Result<zenoh::Config> {
    let o = crate::Options {
        run: sa2co_ipc::RunId(0),
        allow: vec![],
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        password_file: password_file.clone(),
        stats: None,
        iox_prefix: None,
        discover_ms: 10,
        delay: None,
    };
    crate::zenoh_config(&o)
}

fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    Ok(stop)
}

/// `sa2co node --listen ENDPOINT --password-file FILE`: serves launchers until SIGTERM/SIGINT.
/// `own` finds the node's own program of a name (`sa2co`, `sa2co-agent`, …).
pub fn serve(listen: Vec<String>, password_file: PathBuf, own: &dyn Fn(&str) -> Result<PathBuf>) -> Result<()> {
    let stop = stop_flag()?;
    let session = zenoh::open(config(&listen, &[], &Some(password_file))?).wait().map_err(|e| anyhow!("opening the Zenoh session on {listen:?}: {e}"))?;
    let exec = session.declare_queryable(EXEC).wait().map_err(|e| anyhow!("{e}"))?;
    let signal = session.declare_queryable(SIGNAL).wait().map_err(|e| anyhow!("{e}"))?;
    let owners = session.liveliness().declare_subscriber(format!("{OWNER}/**")).wait().map_err(|e| anyhow!("{e}"))?;
    eprintln!("sa2co node: listening on {}", listen.join(" "));
    let mut children: BTreeMap<u32, (Child, String)> = BTreeMap::new();
    while !stop.load(Ordering::Relaxed) {
        let mut idle = true;
        while let Ok(Some(q)) = exec.try_recv() {
            idle = false;
            let reply = match q.payload().map(|p| serde_json::from_slice::<ExecRequest>(&p.to_bytes())) {
                Some(Ok(r)) if !r.argv.is_empty() => match spawn(&r.argv, own) {
                    Ok((c, program)) => {
                        let pid = c.id();
                        eprintln!("sa2co node: started pid {pid}: {} {}", program.display(), r.argv[1..].join(" "));
                        children.insert(pid, (c, r.owner));
                        Ok(pid.to_string())
                    }
                    Err(e) => Err(format!("{e:#}")),
                },
                _ => Err("expected {argv, owner}".to_string()),
            };
            let _ = match reply {
                Ok(pid) => q.reply(EXEC, pid).wait(),
                Err(e) => q.reply_err(e).wait(),
            };
        }
        while let Ok(Some(q)) = signal.try_recv() {
            idle = false;
            let req: Option<(u32, i32)> = q.payload().and_then(|p| serde_json::from_slice(&p.to_bytes()).ok());
            let ok = match req {
                // Only the node's own children.
                // SAFETY: a signal to our own unreaped child.
                Some((pid, sig)) if children.contains_key(&pid) => (unsafe { libc::kill(pid as libc::pid_t, sig) }) == 0,
                _ => false,
            };
            let _ = q.reply(SIGNAL, if ok { "ok" } else { "refused" }).wait();
        }
        while let Ok(Some(s)) = owners.try_recv() {
            if s.kind() == zenoh::sample::SampleKind::Delete {
                let gone = s.key_expr().as_str().to_string();
                for (pid, (_, owner)) in &children {
                    if *owner == gone {
                        eprintln!("sa2co node: the launcher of pid {pid} is gone; killing it");
                        // SAFETY: our own unreaped child.
                        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGKILL) };
                    }
                }
            }
        }
        let mut ended = Vec::new();
        for (pid, (c, _)) in children.iter_mut() {
            if let Ok(Some(st)) = c.try_wait() {
                let e = Exited { pid: *pid, code: st.code(), signal: st.signal() };
                let _ = session.put(format!("{EXIT}/{pid}"), serde_json::to_vec(&e).expect("serialises")).wait();
                ended.push(*pid);
            }
        }
        for pid in ended {
            children.remove(&pid);
        }
        if idle {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    for (pid, (c, _)) in children.iter_mut() {
        // SAFETY: our own child.
        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
        let _ = c.wait();
    }
    Ok(())
}

/// Starts `argv` (its program resolved, [`serve`]); returns the child and the program.
fn spawn(argv: &[String], own: &dyn Fn(&str) -> Result<PathBuf>) -> Result<(Child, PathBuf)> {
    let program = if argv[0].contains('/') { PathBuf::from(&argv[0]) } else { own(&argv[0])? };
    let mut cmd = Command::new(&program);
    cmd.args(&argv[1..]).stdin(Stdio::null()).process_group(0);
    // SAFETY: prctl is async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Ok((cmd.spawn().with_context(|| format!("starting {}", program.display()))?, program))
}

/// `sa2co remote-exec --connect NODE --password-file FILE -- EXE ARGS…`: runs EXE on the node
/// and ends as it ends.
pub fn remote_exec(connect: Vec<String>, password_file: PathBuf, argv: Vec<String>) -> Result<()> {
    let stop = stop_flag()?;
    let session = zenoh::open(config(&[], &connect, &Some(password_file))?).wait().map_err(|e| anyhow!("connecting to the node {connect:?}: {e}"))?;
    let t0 = Instant::now();
    while session.info().peers_zid().wait().count() == 0 {
        if t0.elapsed() > Duration::from_secs(10) {
            bail!("the node at {} did not answer within 10 s (is `sa2co node` running there, with the same password file?)", connect.join(" "));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let exits = session.declare_subscriber(format!("{EXIT}/*")).wait().map_err(|e| anyhow!("{e}"))?;
    let owner = format!("{OWNER}/{}", session.zid());
    let _token = session.liveliness().declare_token(owner.clone()).wait().map_err(|e| anyhow!("{e}"))?;
    let req = serde_json::to_vec(&ExecRequest { argv: argv.clone(), owner })?;
    let replies = session.get(EXEC).payload(req).timeout(Duration::from_secs(10)).wait().map_err(|e| anyhow!("{e}"))?;
    let reply = replies.recv().map_err(|_| anyhow!("the node at {} did not answer the request to start {}", connect.join(" "), argv[0]))?;
    let pid: u32 = match reply.result() {
        Ok(s) => String::from_utf8_lossy(&s.payload().to_bytes()).parse().map_err(|e| anyhow!("the node's answer: {e}"))?,
        Err(e) => bail!("the node refused to start {}: {}", argv[0], String::from_utf8_lossy(&e.payload().to_bytes())),
    };
    eprintln!("sa2co remote-exec: {} runs as pid {pid} on the node {}", argv[0], connect.join(" "));
    let mut forwarded = false;
    let mut alone_since: Option<Instant> = None;
    loop {
        if stop.load(Ordering::Relaxed) && !forwarded {
            forwarded = true;
            let _ = session.get(SIGNAL).payload(serde_json::to_vec(&(pid, libc::SIGTERM))?).timeout(Duration::from_secs(2)).wait();
        }
        match exits.recv_timeout(Duration::from_millis(20)) {
            Ok(Some(s)) if s.key_expr().as_str() == format!("{EXIT}/{pid}") => {
                let e: Exited = serde_json::from_slice(&s.payload().to_bytes())?;
                drop(session);
                if let Some(sig) = e.signal {
                    // End as it ended: by the same signal.
                    // SAFETY: resets a handler and raises a signal on this process.
                    unsafe {
                        libc::signal(sig, libc::SIG_DFL);
                        libc::raise(sig);
                    }
                }
                std::process::exit(e.code.unwrap_or(1));
            }
            _ => {}
        }
        // A link that drops for a moment comes back (Zenoh reconnects); one gone for good is an
        // error that names it, and the launcher's supervision takes it from there.
        if session.info().peers_zid().wait().count() == 0 {
            let since = *alone_since.get_or_insert_with(Instant::now);
            if since.elapsed() > LINK_GRACE {
                bail!("lost the link to the node at {} for {LINK_GRACE:?} while pid {pid} ({}) ran there", connect.join(" "), argv[0]);
            }
        } else {
            alone_since = None;
        }
    }
}
