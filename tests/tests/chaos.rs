//! Chaos soak: a long lockstep run while a seeded schedule sends kill -9 and SIGSTOP to the agent,
//! the guard and the solver (`sa2co soak --chaos SEED`). Nothing unassessed may be executed, no
//! step lost, and the trajectory must replay exactly through a fresh environment. The full
//! 100,000 steps with 120 faults is `cargo test --release -p sa2co-e2e --test chaos -- --ignored
//! --nocapture`; a shorter one runs with the suite.

use sa2co_e2e::*;
use serde_json::Value;
use std::process::Command;

/// `sa2co soak --chaos SEED` for `steps` with `faults`; checks the run and returns its summary.
/// The agent proposes NaN every hour (`sa2co-test-agent`), so every step needs the optimiser: a
/// stopped solver is found at once (with a real agent, at its next request).
fn chaos(steps: usize, faults: usize, seed: u64) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.csv");
    let s = report_of(
        Command::new(bin("sa2co"))
            .env("SA2CO_TEST_AGENT", "nan")
            .args(["soak", "--agent", env!("CARGO_BIN_EXE_sa2co-test-agent"), "--steps", &steps.to_string(), "--window", &(steps / 10).to_string()])
            .args(["--chaos", &seed.to_string(), "--faults", &faults.to_string(), "--scenario"])
            .arg(scenario_path())
            .arg("--trace")
            .arg(&trace),
    );

    // No step lost: every planned step executed, once, in order.
    assert_eq!(s["steps"], steps, "{s}");
    let rows = read_trace(&trace);
    assert_eq!(rows.len(), steps);
    assert!(rows.iter().enumerate().all(|(i, r)| r["step"] == i.to_string()), "the trace's steps are 0, 1, 2, … with none missing");
    // Nothing unassessed: the simulator was offered none, and every executed command replays.
    assert_eq!(s["refused_commands"], 0);
    let (a, o, h) = commands(&s);
    let lv = s["commands"]["least_violation"].as_u64().unwrap();
    assert_eq!(a + o + h + lv, steps as u64, "every step served by the agent, the optimiser, least harm or a hold");
    assert_replays(&rows);

    // Every fault sent was seen, by its signal, and recovered from.
    let c = &s["chaos"];
    assert_eq!(c["sent"], faults, "{c}");
    let sent = c["faults"].as_array().unwrap();
    let restarts = s["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), faults, "one restart per fault");
    for (x, r) in sent.iter().zip(restarts) {
        assert_eq!((&x["role"], &x["pid"]), (&r["role"], &r["pid"]), "faults and restarts in the same order: {x} {r}");
        let cause = x["cause"].as_str().unwrap_or_else(|| panic!("not detected: {x}"));
        match x["signal"].as_str().unwrap() {
            "kill" => assert_eq!(cause, "exited (signal 9)", "{x}"),
            _ => assert!(cause.starts_with("hung: "), "{x}"),
        }
        assert!(x["ready_ms"].as_f64().is_some(), "the replacement became ready: {x}");
        // A guard's replacement executes the next step; a solver's answers it. (This agent's
        // proposals are never executed, so its replacement is only ever ready.)
        assert!(x["role"] == "agent" || x["recovered_at_step"].as_u64().is_some(), "the replacement served: {x}");
    }
    assert!(rows.iter().all(|r| r["source"] != "agent" && ["not_finite", "agent_late"].contains(&r["reason"].as_str())), "every proposal judged, none executed");
    // Memory stays flat: the simulator lives through the run; each replacement is as small as
    // the process it replaced. (The launcher keeps every step's record, so it grows.)
    let rss = s["soak"]["rss"].as_array().unwrap();
    let (first, last) = (&rss[0], &rss[rss.len() - 1]);
    for role in ["sim", "agent", "guard", "solver"] {
        let (a, b) = (first["kb"][role].as_u64().unwrap(), last["kb"][role].as_u64().unwrap());
        assert!(b <= a + 4096, "{role}: resident set grew from {a} kB to {b} kB");
    }
    s
}

#[test]
fn faults_at_random_steps_lose_no_step_and_execute_nothing_unassessed() {
    let s = chaos(10_000, 12, 1);
    // Seed 1's twelve faults reach every role.
    let roles: std::collections::BTreeSet<&str> = s["chaos"]["faults"].as_array().unwrap().iter().map(|x| x["role"].as_str().unwrap()).collect();
    assert_eq!(roles.len(), 3, "{roles:?}");
}

#[test]
#[ignore = "the full chaos soak: 100,000 steps, 120 faults, about five minutes"]
fn the_full_chaos_soak() {
    chaos(100_000, 120, 7);
}
