//! Fault injection: kill -9, and SIGSTOP (a hang), each of agent, guard and solver in the middle
//! of a run. The launcher detects it, restarts the process and the run completes; each test
//! prints the detection and recovery times it measured (`--nocapture` shows them).

use sa2co_e2e::*;
use serde_json::Value;
use std::time::Duration;

/// Five days, hourly, one step per 50 ms: 6 s, long enough for a restarted agent to load.
const STEPS: usize = 120;
const PERIOD_MS: &str = "50";
/// About 10 steps in.
const ACT_AFTER: Duration = Duration::from_millis(500);

fn test_agent() -> &'static str {
    env!("CARGO_BIN_EXE_sa2co-test-agent")
}

enum Fault {
    Kill,
    Stop,
}

/// Runs with `agent` (and `env`), injects `fault` into `role` mid-run, and checks the run
/// completed with one restart of that role. Returns the summary and the restart record.
fn inject(role: &str, fault: Fault, agent: &str, env: &[(&str, &str)]) -> (Finished, Value) {
    let mut r = start_env(&["--days", "5", "--realtime", PERIOD_MS, "--agent", agent], env);
    r.wait_started();
    std::thread::sleep(ACT_AFTER);
    let at = sa2co_ipc::now_ns();
    let pid = r.pids[role];
    let what = match fault {
        Fault::Kill => {
            kill9(pid);
            "kill -9"
        }
        Fault::Stop => {
            sigstop(pid);
            "SIGSTOP"
        }
    };
    let f = r.finish();
    let s = &f.summary;
    assert_eq!(s["steps"], STEPS, "the run completed: {}", f.stderr);
    let (a, o, h) = commands(s);
    assert_eq!(a + o + h, STEPS as u64);
    assert_eq!(s["refused_commands"], 0, "the simulator was offered no unassessed command");
    assert_eq!(f.trace.len(), STEPS);
    assert_replays(&f.trace);
    let restarts = s["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "one restart: {s}");
    let x = restarts[0].clone();
    assert_eq!(x["role"], role);
    assert_eq!(x["pid"], pid);
    let cause = x["cause"].as_str().unwrap();
    match fault {
        Fault::Kill => assert_eq!(cause, "exited (signal 9)"),
        Fault::Stop => assert!(cause.starts_with("hung: "), "{cause}"),
    }
    assert!(x["replacement_pid"].as_u64().is_some_and(|p| p != u64::from(pid)), "{x}");
    let detected = (x["detected_ns"].as_u64().unwrap().saturating_sub(at)) as f64 / 1e6;
    let ready = x["ready_ms"].as_f64().expect("the replacement became ready");
    let at_step = x["at_step"].as_u64().unwrap() as usize;
    assert!(at_step > 3, "{x}");
    // A solver nobody asks serves no step, before its fault or after.
    let served = match (x["recovery_ms"].as_f64(), x["recovered_at_step"].as_u64()) {
        (Some(recovery), Some(back)) => {
            assert!(back < STEPS as u64 && back as usize >= at_step && ready <= recovery, "{x}");
            format!("serving again after {recovery:.1} ms (step {at_step} -> {back})")
        }
        _ => {
            assert!(role == "solver" && f.trace.iter().all(|r| r["source"] == "agent"), "the replacement served a step: {x}");
            "not asked again".into()
        }
    };
    println!("FAULT {what} {role}: detected after {detected:.1} ms ({cause}), replacement ready after {ready:.1} ms, {served}");
    (f, x)
}

#[test]
fn a_killed_agent_is_restarted() {
    let (f, x) = inject("agent", Fault::Kill, "rule", &[]);
    let back = x["recovered_at_step"].as_u64().unwrap() as usize;
    assert_eq!(f.trace[back]["generation"], "1", "the restarted agent is the next generation");
    assert_agent_serves(&f.trace, back, Some("1"));
}

#[test]
fn a_hung_agent_is_killed_and_restarted() {
    let (f, x) = inject("agent", Fault::Stop, "rule", &[]);
    let (at, back) = (x["at_step"].as_u64().unwrap() as usize, x["recovered_at_step"].as_u64().unwrap() as usize);
    // The hang is found by the deadline: the steps in between fell back because the agent was late.
    assert!(f.trace[at - 3..at].iter().all(|r| r["reason"] == "agent_late"), "the steps that told");
    assert_agent_serves(&f.trace, back, Some("1"));
}

/// While there is no guard the simulator pauses: no step is executed without an assessed
/// command. The replacement takes over from the state in hand.
fn guard_recovered(f: &Finished, x: &Value) {
    let back = x["recovered_at_step"].as_u64().unwrap() as usize;
    // The replacement is the summary's (`inject` checks its pid and steps); here, what it did.
    // The step taken over had its proposal sent to the guard that died: it falls back.
    assert_eq!(f.trace[back]["reason"], "agent_late", "{:?}", f.trace[back]);
    // The agent's proposals are judged again after the takeover.
    assert_agent_serves(&f.trace, back + 1, None);
}

#[test]
fn a_killed_guard_is_restarted_and_the_simulator_waits_for_it() {
    let (f, x) = inject("guard", Fault::Kill, "rule", &[]);
    guard_recovered(&f, &x);
}

#[test]
fn a_hung_guard_is_killed_and_restarted() {
    let (f, x) = inject("guard", Fault::Stop, "rule", &[]);
    guard_recovered(&f, &x);
}

/// An agent whose every proposal is NaN sends every step to the solver.
fn solver_recovered(f: &Finished, x: &Value) {
    let (at, back) = (x["at_step"].as_u64().unwrap() as usize, x["recovered_at_step"].as_u64().unwrap() as usize);
    assert!(f.trace[..at].iter().filter(|r| r["source"] == "optimiser").count() > 0);
    // Between the death and the first answer the launcher counts as the replacement's, a step is
    // held for want of the solver, or was answered: by the solver just before it died, or by the
    // replacement before the launcher read that it was ready (both when the machine is loaded,
    // which can also leave no step in between).
    let solver_missing = |r: &Row| ["solver_unavailable", "solver_late", "solver_failed"].contains(&r["hold_reason"].as_str());
    let between = &f.trace[at..back];
    assert!(between.iter().all(|r| r["source"] == "optimiser" || (r["source"] == "hold" && solver_missing(r))), "without a solver the guard holds: {between:?}");
    assert!(f.trace[back..].iter().all(|r| r["source"] != "hold" || r["hold_reason"] == "solver_infeasible"), "the restarted solver answers again");
    assert!(f.trace.iter().all(|r| r["reason"] == "not_finite"));
}

#[test]
fn a_killed_solver_is_restarted() {
    let (f, x) = inject("solver", Fault::Kill, test_agent(), &[("SA2CO_TEST_AGENT", "nan")]);
    solver_recovered(&f, &x);
}

#[test]
fn a_hung_solver_is_killed_and_restarted() {
    let (f, x) = inject("solver", Fault::Stop, test_agent(), &[("SA2CO_TEST_AGENT", "nan")]);
    solver_recovered(&f, &x);
    let at = x["at_step"].as_u64().unwrap() as usize;
    assert!(f.trace[at - 2..at].iter().all(|r| r["hold_reason"] == "solver_late"), "the deadlines that told");
}

/// A solver stopped while every proposal is safe is never asked, so no deadline can tell: its
/// process state does, and it is replaced before it is needed.
#[test]
fn a_solver_stopped_while_nobody_asks_it_is_found_by_its_state() {
    let (f, x) = inject("solver", Fault::Stop, "rule", &[]);
    let cause = x["cause"].as_str().unwrap();
    assert!(cause.contains("its process state"), "{cause}");
    assert!(f.trace.iter().all(|r| r["source"] == "agent"), "the rule's proposals were all safe: the solver was never asked");
}

/// The simulator is the grid and is not restarted: a hung one ends the run with an error naming
/// it, in real time (it stops between steps) and in lockstep (while the guard answers it).
#[test]
fn a_hung_simulator_ends_the_run_naming_it() {
    for mode in [&["--realtime", PERIOD_MS, "--days", "100"][..], &["--repeat", "--steps", "100000"][..]] {
        let mut r = start(&[&["--agent", "rule"][..], mode].concat());
        r.wait_started();
        std::thread::sleep(ACT_AFTER);
        sigstop(r.pids["sim"]);
        let stderr = r.fail();
        assert!(stderr.contains("the simulator") && stderr.contains("it is not restarted"), "{mode:?}: {stderr}");
        println!("{mode:?}: {}", stderr.lines().find(|l| l.contains("it is not restarted")).unwrap_or_default());
    }
}
