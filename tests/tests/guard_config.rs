//! One guard configuration: every value `sa2co run` is given reaches the guard process (which
//! reports what it runs when it is ready; the launcher refuses a run whose guard runs anything
//! else) and comes back in the summary; and `run` and `eval` given no guard flags run the same one.

use sa2co_e2e::*;
use serde_json::{json, Value};
use std::process::Command;

fn shipped_security() -> String {
    let p = scenario_path().parent().unwrap().join("../models/ieee33-sa2co/security");
    std::path::absolute(p).unwrap().to_str().unwrap().to_string()
}

/// `sa2co run` of one day of the price rule with these guard flags: the summary's guard.
fn guard_of_run(flags: &[&str]) -> Value {
    let f = run(&[&["--days", "1", "--agent", "rule"], flags].concat());
    f.summary["guard"].clone()
}

#[test]
fn every_guard_configuration_reaches_the_guard_process_and_the_summary() {
    let net = shipped_security();
    let cases: Vec<(Vec<&str>, Value)> = vec![
        (vec![], json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "cost"})),
        (vec!["--guard-mode", "paper"], json!({"assessor": {"kind": "exact"}, "mode": "paper", "fallback": "cost"})),
        (vec!["--guard-mode", "unguarded"], json!({"assessor": {"kind": "exact"}, "mode": "unguarded", "fallback": "cost"})),
        (vec!["--fallback", "project"], json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "project"})),
        (vec!["--guard", &net], json!({"assessor": {"kind": "network", "dir": net}, "mode": "verified", "fallback": "cost"})),
        (vec!["--guard", &net, "--guard-mode", "paper"], json!({"assessor": {"kind": "network", "dir": net}, "mode": "paper", "fallback": "cost"})),
        (vec!["--guard", &net, "--exact-band", "0.01"], json!({"assessor": {"kind": "hybrid", "dir": net, "band_pu": 0.01}, "mode": "verified", "fallback": "cost"})),
    ];
    for (flags, want) in cases {
        assert_eq!(guard_of_run(&flags), want, "sa2co run {flags:?}");
    }
}

/// With no guard flags, the co-simulation and the evaluation run the same guard: verified, exact, cost.
#[test]
fn run_and_eval_have_one_default_guard() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("eval.json");
    let o = Command::new(bin("sa2co")).args(["eval", "--algo", "sa2co", "--period", "validation", "--scenario"]).arg(scenario_path()).arg("--json").arg(&j).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval: Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let run = guard_of_run(&[]);
    assert_eq!(eval["guard"], run);
    assert_eq!(run, json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "cost"}));
}
