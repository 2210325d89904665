//! `sa2co` alone in a folder, as `cargo install --path launch` leaves it: a run starts each of
//! its four processes as a link to that one binary, and gives the in-process loop's trajectory.

use sa2co_e2e::*;
use serde_json::Value;
use std::process::Command;

#[test]
fn sa2co_installed_alone_runs_the_four_processes_itself() {
    let dir = tempfile::tempdir().unwrap();
    let alone = dir.path().join("sa2co");
    std::fs::copy(bin("sa2co"), &alone).unwrap();
    let trace = dir.path().join("trace.csv");
    let out = Command::new(&alone).args(["run", "--days", "2", "--agent", "rule", "--json", "-", "--scenario"]).arg(scenario_path()).arg("--trace").arg(&trace).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((s["steps"].as_u64(), s["refused_commands"].as_u64()), (Some(48), Some(0)), "{s}");
    assert_same(&read_trace(&trace), &in_process("rule", 48, None));
    // The processes were this binary, through links of their names.
    // SAFETY: getuid has no arguments and cannot fail.
    let links = std::env::temp_dir().join(format!("sa2co-{}", unsafe { libc::getuid() }));
    let to_alone: Vec<String> = std::fs::read_dir(&links)
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| std::fs::read_link(p).ok().as_deref() == Some(alone.as_path()))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for name in ["sa2co-sim", "sa2co-agent", "sa2co-guard", "sa2co-solver"] {
        assert!(to_alone.iter().any(|n| n == name), "{name}: no link to {} among {to_alone:?}", alone.display());
    }
    // Nothing else of the folder was needed: it still holds only the binary.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "the binary and the trace");
}
