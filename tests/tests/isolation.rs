//! Isolation: a run refuses to be attached to by another user, and what a crashed run left in
//! shared memory is removed when the next one starts.

use sa2co_e2e::*;
use sa2co_ipc::service::{self, Role, RunId};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

/// Any sa2co command that starts removes the stale resources it finds, so the two tests take
/// turns: the other's `sa2co swap` would otherwise clean up the crashed run before `next` does.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

#[test]
fn swap_refuses_a_run_of_another_user() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // A fake run: its services, created here, then given to another user.
    let run = RunId::fresh();
    let node = service::node(Role::Launcher, run).unwrap();
    let swap = service::open_swap(&node, run).unwrap();
    let _server = swap.server_builder().create().unwrap();
    let files = service::services_of(run).unwrap();
    assert_eq!(files.len(), 1);
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: cannot give the run to another user; the refusal is not exercised here");
        return;
    }
    let c = std::ffi::CString::new(files[0].1.to_str().unwrap()).unwrap();
    // SAFETY: a valid C string; root may chown.
    assert_eq!(unsafe { libc::chown(c.as_ptr(), 4242, 4242) }, 0);
    let out = Command::new(bin("sa2co")).args(["swap", "--run", &run.to_string(), "--agent", "rule", "--timeout-s", "5"]).output().unwrap();
    // SAFETY: as above; back to root so the service is removed with this process's node.
    assert_eq!(unsafe { libc::chown(c.as_ptr(), 0, 0) }, 0);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains(&format!("run {run} belongs to user 4242")) && err.contains("refusing to attach"), "{err}");
}

#[test]
fn a_crashed_run_leaves_nothing_for_the_next() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut r = start(&["--days", "5", "--realtime", "50", "--agent", "rule"]);
    r.wait_started();
    std::thread::sleep(Duration::from_millis(300));
    let crashed: RunId = r.run_id.parse().unwrap();
    let before = service::services_of(crashed).unwrap();
    assert!(before.len() >= 10, "the run's services: {before:?}");
    // Every process at once, the launcher last (its children would get SIGTERM if it went first).
    for role in ["sim", "agent", "guard", "solver"] {
        kill9(r.pids[role]);
    }
    kill9(r.child.id());
    r.child.wait().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(service::dead_nodes().unwrap() >= 5, "the five processes' nodes are dead, not removed");
    assert_eq!(service::services_of(crashed).unwrap().len(), before.len(), "the crashed run's services are still there");

    let next = run(&["--steps", "2", "--agent", "rule"]);
    assert_eq!(next.summary["steps"], 2);
    assert!(next.stderr.contains("sa2co: removed the stale iceoryx2 resources of"), "{}", next.stderr);
    assert!(service::services_of(crashed).unwrap().is_empty(), "the crashed run's services are gone: {:?}", service::services_of(crashed).unwrap());
    for (_, file) in &before {
        assert!(!file.exists(), "{} is gone", file.display());
    }
}
