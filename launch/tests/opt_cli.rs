//! `sa2co opf` and `sa2co opt` as a user runs them: the agreed JSON fields, refusals that name
//! what is wrong, and a whole (short) period executed through the environment.

use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

fn sa2co(args: &[&str]) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    Command::new(env!("CARGO_BIN_EXE_sa2co")).args(args).current_dir(root).env("RUST_BACKTRACE", "0").output().unwrap()
}

fn json(args: &[&str]) -> Value {
    let out = sa2co(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn keys(v: &Value) -> BTreeSet<&str> {
    v.as_object().unwrap().keys().map(|k| k.as_str()).collect()
}

#[test]
fn opf_json_has_the_agreed_fields() {
    let v = json(&["opf", "data/networks/case33bw.m", "--load-scale", "0.6", "--ess", "18=0.2", "--ess", "33=0.3", "--price", "-200", "--grid-price", "50", "--json", "-"]);
    assert_eq!(keys(&v), BTreeSet::from(["status", "objective", "ess_mw", "slack_p_mw", "buses", "relaxation_gap", "solve_ms"]));
    assert_eq!(v["status"], "optimal");
    let ess: Vec<u64> = v["ess_mw"].as_array().unwrap().iter().map(|e| e["bus"].as_u64().unwrap()).collect();
    assert_eq!(ess, [18, 33]);
    let buses = v["buses"].as_array().unwrap();
    assert_eq!(buses.len(), 33);
    assert!(buses.iter().all(|b| (0.95..=1.05).contains(&b["vm_pu"].as_f64().unwrap())));

    let over = json(&["opf", "data/networks/case33bw.m", "--ess", "18=0.2", "--json", "-"]);
    assert_eq!(over["status"], "infeasible");
}

#[test]
fn opf_refuses_bad_input_naming_it() {
    for (args, want) in [
        (vec!["--ess", "99=0.2"], "--ess 99=0.2: bus 99 is not in"),
        (vec!["--inject", "40=0.1"], "--inject 40: bus 40 is not in"),
        (vec!["--ess", "18=-1"], "PMAX must be a finite non-negative"),
        (vec!["--vmin", "1.1"], "--vmin and --vmax"),
        (vec!["--load-scale=-1"], "--load-scale must be a non-negative"),
    ] {
        let out = sa2co(&[&["opf", "data/networks/case33bw.m"][..], &args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn opt_runs_the_training_period_safely_and_beats_uncontrolled() {
    let v = json(&["opt", "--scenario", "scenarios/ieee33.toml", "--period", "train", "--json", "-"]);
    assert_eq!(v["days"], 20);
    assert_eq!(v["per_day"].as_array().unwrap().len(), 20);
    assert_eq!(v["days_optimal"], 20);
    assert_eq!(v["unsafe_hours"], 0);
    let (cost, idle) = (v["cost_per_day"].as_f64().unwrap(), v["uncontrolled_cost_per_day"].as_f64().unwrap());
    // The same idle run as `sa2co uncontrolled --period train`.
    let unc = json(&["uncontrolled", "--scenario", "scenarios/ieee33.toml", "--period", "train", "--json", "-"]);
    assert_eq!(idle, unc["cost_per_day_gbp"].as_f64().unwrap());
    assert!(cost < idle);
    assert!((v["improvement_pct"].as_f64().unwrap() - 100.0 * (idle - cost) / idle).abs() < 1e-9);
    assert!(v["min_vm_pu"].as_f64().unwrap() >= 0.95 && v["max_vm_pu"].as_f64().unwrap() <= 1.05);
    assert!(v["solve_ms_median"].as_f64().unwrap() > 0.0);
}
