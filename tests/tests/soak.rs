//! Soak: long lockstep runs through the four processes, the test period looped (`--repeat`).
//! The full 100,000 steps is `cargo test --release -p sa2co-e2e --test soak -- --ignored
//! --nocapture` (or `sa2co soak`); the short one runs with the suite.

use sa2co_e2e::*;
use serde_json::Value;
use std::process::Command;

/// Ieee33's test period, hours.
const PERIOD_H: usize = 3360;

#[test]
fn a_run_longer_than_the_period_loops_over_it_exactly() {
    let f = run(&["--steps", "3400", "--repeat", "--agent", "rule"]);
    assert_eq!(f.summary["steps"], 3400, "{}", f.stderr);
    assert_eq!(f.summary["refused_commands"], 0);
    // The first pass is the in-process run; after it the hours start again, SoE carried on.
    assert_same(&f.trace[..PERIOD_H], &in_process("rule", PERIOD_H, None));
    assert_eq!(f.trace[PERIOD_H]["hour"], "0");
    assert_replays(&f.trace);
}

/// `sa2co soak` for `steps`; prints its figures and checks memory stays flat.
fn soak(steps: usize, window: usize) -> Value {
    let s = report_of(Command::new(bin("sa2co")).args(["soak", "--steps", &steps.to_string(), "--window", &window.to_string(), "--scenario"]).arg(scenario_path()));
    assert_eq!(s["steps"], steps);
    assert_eq!(s["unsafe_executed"], 0);
    assert_eq!(s["refused_commands"], 0);
    assert_eq!(s["restarts"].as_array().unwrap().len(), 0, "nothing died or hung");
    let soak = &s["soak"];
    assert_eq!(soak["first"]["count"], window);
    assert_eq!(soak["last"]["count"], window);
    let rss = soak["rss"].as_array().unwrap();
    let (first, last) = (&rss[0], &rss[rss.len() - 1]);
    assert!(last["step"].as_u64().unwrap() as usize >= steps * 9 / 10, "the last sample is near the end: {last}");
    for role in ["sim", "agent", "guard", "solver"] {
        let (a, b) = (first["kb"][role].as_u64().unwrap(), last["kb"][role].as_u64().unwrap());
        // Flat: a leak of even 100 bytes a step would add 10 MB over the full soak.
        assert!(b <= a + 4096, "{role}: resident set grew from {a} kB to {b} kB");
    }
    s
}

#[test]
fn a_short_soak_keeps_memory_flat() {
    soak(20_000, 2_000);
}

#[test]
#[ignore = "the full soak: 100,000 steps, about a minute with the build"]
fn the_full_soak_keeps_memory_flat() {
    soak(100_000, 10_000);
}
