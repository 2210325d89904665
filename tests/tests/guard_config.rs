//! One guard configuration: every value `sa2co run` is given reaches the guard process (which
//! reports what it runs when it is ready; the launcher refuses a run whose guard runs anything
//! else) and comes back in the summary; and `run`, `eval` and `train` given no guard flags report the same one.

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
        (vec![], json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "project", "reserve": "persistence"})),
        (vec!["--guard-mode", "paper"], json!({"assessor": {"kind": "exact"}, "mode": "paper", "fallback": "project", "reserve": "persistence"})),
        (vec!["--guard-mode", "unguarded"], json!({"assessor": {"kind": "exact"}, "mode": "unguarded", "fallback": "project", "reserve": "persistence"})),
        (vec!["--fallback", "cost"], json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "cost", "reserve": "persistence"})),
        (vec!["--guard", &net], json!({"assessor": {"kind": "network", "dir": net}, "mode": "verified", "fallback": "project", "reserve": "persistence"})),
        (
            vec!["--guard", &net, "--guard-mode", "paper", "--fallback", "cost", "--reserve", "none"],
            json!({"assessor": {"kind": "network", "dir": net}, "mode": "paper", "fallback": "cost", "reserve": "none"}),
        ),
        (vec!["--reserve", "none"], json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "project", "reserve": "none"})),
        (
            vec!["--guard", &net, "--exact-band", "0.01"],
            json!({"assessor": {"kind": "hybrid", "dir": net, "band_pu": 0.01}, "mode": "verified", "fallback": "project", "reserve": "persistence"}),
        ),
    ];
    for (flags, want) in cases {
        assert_eq!(guard_of_run(&flags), want, "sa2co run {flags:?}");
    }
}

/// `sa2co train --episodes 1` of `algo`: its run folder's guard.json.
fn guard_of_training(algo: &str, dir: &std::path::Path) -> Value {
    let o = Command::new(bin("sa2co")).args(["train", "--algo", algo, "--episodes", "1", "--scenario"]).arg(scenario_path()).arg("--out").arg(dir).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(dir.join("guard.json")).unwrap()).unwrap()
}

/// With no guard flags, the co-simulation, the evaluation and what training says its policy
/// deploys with are the same guard: verified, exact, project, with the reserve. Training itself
/// names the paper's configuration: the exact power flow alone deciding for ACPF-SAC, nothing for
/// SAC, eq. 26 replacing what is refused, and no reserve.
#[test]
fn run_eval_and_train_have_one_default_guard() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("eval.json");
    let o = Command::new(bin("sa2co")).args(["eval", "--algo", "sa2co", "--period", "validation", "--scenario"]).arg(scenario_path()).arg("--json").arg(&j).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval: Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let run = guard_of_run(&[]);
    assert_eq!(eval["guard"], run);
    assert_eq!(run, json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "project", "reserve": "persistence"}));
    for (algo, mode) in [("acpf-sac", "paper"), ("sac", "unguarded")] {
        let g = guard_of_training(algo, &dir.path().join(algo));
        assert_eq!(g["deployment"], run, "train --algo {algo}");
        assert_eq!(g["training"], json!({"assessor": {"kind": "exact"}, "mode": mode, "fallback": "cost", "reserve": "none"}), "train --algo {algo}");
    }
}
