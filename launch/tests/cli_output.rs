//! What every subcommand prints, as a user reads it: `--json` takes a FILE (or `-`) everywhere,
//! and an error names the OS's reason once, however many layers added their context.

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn sa2co(args: &[&str]) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    Command::new(env!("CARGO_BIN_EXE_sa2co")).args(args).current_dir(root).env("RUST_BACKTRACE", "0").output().unwrap()
}

#[test]
fn json_takes_a_file_or_dash_in_every_subcommand() {
    for cmd in ["pf", "opf", "uncontrolled", "stress", "opt", "guard-eval", "run", "profile", "soak", "eval"] {
        let out = sa2co(&[cmd, "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        let line = help.lines().find(|l| l.trim_start().starts_with("--json")).unwrap_or_else(|| panic!("`sa2co {cmd} --help` lists no --json:\n{help}"));
        assert!(line.contains("--json <FILE>"), "sa2co {cmd}: {line}");
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pf.json");
    let to_file = sa2co(&["pf", "data/networks/case33bw.m", "--json", file.to_str().unwrap()]);
    assert!(to_file.status.success(), "{}", String::from_utf8_lossy(&to_file.stderr));
    let text = String::from_utf8_lossy(&to_file.stdout);
    assert!(text.contains("min |V|") && serde_json::from_str::<Value>(&text).is_err(), "with a FILE the text stays on stdout: {text}");
    let written: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    let piped = sa2co(&["pf", "data/networks/case33bw.m", "--json", "-"]);
    let piped: Value = serde_json::from_slice(&piped.stdout).expect("`--json -`: stdout is the JSON alone");
    // The same report both ways, but for the solve time.
    let strip = |mut v: Value| {
        v.as_object_mut().unwrap().remove("solve_us");
        v
    };
    assert_eq!(strip(written), strip(piped));
    // case33bw's published losses (Baran & Wu 1989): 202.7 kW at the base load.
    let loss = serde_json::from_slice::<Value>(&sa2co(&["pf", "data/networks/case33bw.m", "--json", "-"]).stdout).unwrap()["loss_kw"].as_f64().unwrap();
    assert!((loss - 202.7).abs() < 0.5, "losses {loss} kW");
}

/// The OS's reason, e.g. "No such file or directory (os error 2)", appears once in what the
/// failing command prints, and the file is named.
#[test]
fn errors_name_the_file_and_the_os_reason_once() {
    let dir = tempfile::tempdir().unwrap();
    let nowhere = dir.path().join("no/such/folder/out.json");
    let nowhere = nowhere.to_str().unwrap();
    for (args, names) in [
        (vec!["pf", "missing-case.m"], "missing-case.m"),
        (vec!["uncontrolled", "--scenario", "missing-scenario.toml"], "missing-scenario.toml"),
        (vec!["eval", "--scenario", "missing-scenario.toml", "--algo", "uncontrolled"], "missing-scenario.toml"),
        (vec!["run", "--scenario", "missing-scenario.toml"], "missing-scenario.toml"),
        (vec!["scenario", "new", "--network", "missing-feeder.dss", "--out", nowhere], "missing-feeder.dss"),
        (vec!["pf", "data/networks/case33bw.m", "--json", nowhere], "no/such/folder"),
    ] {
        let out = sa2co(&args);
        assert!(!out.status.success(), "sa2co {args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(names), "sa2co {args:?} does not name {names}: {err}");
        assert_eq!(err.matches("(os error").count(), 1, "sa2co {args:?}: the OS's reason once:\n{err}");
    }
}
