//! `--fallback project` through the four processes: the guard process asks the solver process
//! for the safe command closest to the agent's proposal, carrying the objective and the
//! proposal on the wire, and the run is `sa2co eval --fallback project`'s, bit for bit.

use sa2co_e2e::*;
use std::process::Command;

/// `sa2co eval --algo sa2co` with the shipped model over the test period: its per-hour trace.
fn eval(fallback: &str) -> Vec<Row> {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let trace = dir.path().join("trace.csv");
    let out = Command::new(bin("sa2co"))
        .args(["eval", "--algo", "sa2co", "--guard", "network", "--fallback", fallback, "--scenario"])
        .arg(scenario_path())
        .arg("--trace")
        .arg(&trace)
        .output()
        .expect("running sa2co eval");
    assert!(out.status.success(), "sa2co eval failed: {}", String::from_utf8_lossy(&out.stderr));
    read_trace(&trace)
}

/// The powers of ESS 1..=n in a row, under `sa2co run`'s (`p_ess_mw_k`) or `eval`'s (`p_mw_<name>`) names.
fn powers(r: &Row, prefix: &str) -> Vec<u64> {
    let mut cols: Vec<&String> = r.keys().filter(|k| k.starts_with(prefix)).collect();
    cols.sort();
    cols.iter().map(|k| num(r, k).to_bits()).collect()
}

#[test]
fn the_processes_project_as_eval_does() {
    let project = eval("project");
    let cost = eval("cost");
    // The two objectives must part somewhere, or this test could not tell them apart.
    let parted = project.iter().zip(&cost).position(|(p, c)| powers(p, "p_mw_") != powers(c, "p_mw_"));
    assert!(parted.is_some_and(|i| project[i]["source"] == "optimiser"), "cost and project fallbacks give the same trajectory");

    // The shipped model and its frozen security network; the whole test period.
    let f = run(&["--guard", "network", "--fallback", "project"]);
    assert_eq!(f.trace.len(), project.len(), "{}", f.stderr);
    let optimiser = f.trace.iter().filter(|r| r["source"] == "optimiser").count();
    assert!(optimiser > 0, "no step fell back: the objective was not exercised");
    for (i, (r, e)) in f.trace.iter().zip(&project).enumerate() {
        assert_eq!(r["source"], e["source"], "hour {i}: provenance");
        assert_eq!(powers(r, "p_ess_mw_"), powers(e, "p_mw_"), "hour {i}: ESS powers");
        assert_eq!(num(r, "cost_gbp").to_bits(), num(e, "cost_gbp").to_bits(), "hour {i}: cost");
    }
}
