//! A feeder the optimiser cannot model (case16ci: three sources, so no single-source DistFlow)
//! still runs through the four processes: the solver process stays up without serving, the
//! guard finds nobody to ask and holds, and the supervisor does not take that for a hang.

use sa2co_e2e::*;
use std::process::Command;

#[test]
fn a_feeder_without_an_optimiser_runs_and_holds_where_it_must() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("case16ci.toml");
    let network = sa2co_sim::data_dir().join("networks/case16ci.m");
    let out = Command::new(bin("sa2co"))
        .args(["scenario", "new", "--ess", "2", "--wt", "1", "--pv", "1", "--min-distance", "1", "--network"])
        .arg(&network)
        .arg("--out")
        .arg(&sc)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Every proposal refused (NaN), so every step needs the fallback.
    let s = report_of(
        Command::new(bin("sa2co"))
            .env("SA2CO_TEST_AGENT", "nan")
            .args(["run", "--days", "1", "--guard", "exact", "--agent"])
            .arg(env!("CARGO_BIN_EXE_sa2co-test-agent"))
            .arg("--scenario")
            .arg(&sc),
    );
    assert_eq!(s["steps"], 24, "{s}");
    assert_eq!(commands(&s), (0, 0, 24), "every step held: {s}");
    assert_eq!(s["restarts"].as_array().map(Vec::len), Some(0), "a solver that serves nothing is not hung: {s}");
    // The idle feeder is inside the limits (the scenario's load scale says so), and so is every hold.
    assert_eq!(s["unsafe_executed"], 0, "{s}");
}
