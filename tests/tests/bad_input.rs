//! Bad input through the real processes: an outside agent (`sa2co-test-agent`) that proposes
//! NaN, inf, out-of-range powers, payloads of the wrong length, or messages stamped for another
//! run or protocol version; and bad files given to the command line, which must fail naming
//! what is wrong and write nothing.

use sa2co_e2e::*;
use std::process::Command;

const STEPS: usize = 24;

fn test_agent() -> &'static str {
    env!("CARGO_BIN_EXE_sa2co-test-agent")
}

/// The reference for an agent whose every proposal is refused: the same chain in one process
/// with a NaN proposal (with nothing usable to project, the optimiser's command does not depend
/// on what was refused).
fn refused_reference() -> Vec<Step> {
    reference_proposing(f64::NAN)
}

/// The same chain in one process, ESS 1 proposing `p1` and the others idle.
fn reference_proposing(p1: f64) -> Vec<Step> {
    in_process_with(STEPS, None, &mut |_, _, p| {
        p.fill(0.0);
        p[0] = p1;
    })
}

/// Runs the misbehaving agent in `mode` (no restarts). Its bad proposals come at once; the
/// deadline is long enough that a loaded 2-core machine still delivers them before it, so each
/// is refused for what it is, not counted late.
fn run_mode(mode: &str) -> Finished {
    start_env(&["--steps", "24", "--agent", test_agent(), "--no-restart", "--agent-deadline-ms", "250"], &[("SA2CO_TEST_AGENT", mode)]).finish()
}

#[test]
fn bad_proposals_are_refused_with_their_reason_and_the_fallback_executes() {
    let reference = refused_reference();
    assert!(reference.iter().any(|s| s.source == "optimiser"), "the reference exercises the optimiser");
    // A finite proposal outside its bounds is refused and projected onto the safe commands (the
    // default fallback), so its reference proposes the same; the others leave nothing to project.
    let projected = reference_proposing(1000.0);
    assert_ne!(
        projected.iter().map(|s| s.cost_gbp.to_bits()).collect::<Vec<_>>(),
        reference.iter().map(|s| s.cost_gbp.to_bits()).collect::<Vec<_>>(),
        "projecting differs from eq. 26"
    );
    for (mode, reason) in [("nan", "not_finite"), ("inf", "not_finite"), ("range", "out_of_bounds"), ("short", "out_of_bounds"), ("long", "out_of_bounds")] {
        let reference = if mode == "range" { &projected } else { &reference };
        let f = run_mode(mode);
        let s = &f.summary;
        assert_eq!(s["steps"], STEPS, "{mode}: {}", f.stderr);
        assert_eq!(s["fallback_reasons"][reason], STEPS, "{mode}: every proposal refused as {reason}: {s}");
        assert!(f.trace.iter().all(|r| r["reason"] == reason && r["source"] != "agent"), "{mode}");
        assert_same(&f.trace, reference);
        assert_eq!(s["refused_commands"], 0);
    }
}

#[test]
fn proposals_of_another_run_or_protocol_are_ignored_and_named() {
    let reference = refused_reference();
    let v = sa2co_ipc::PROTOCOL_VERSION;
    for (mode, said) in [("foreign-run", "it is for run ".to_string()), ("protocol", format!("it speaks protocol version {}, this guard {v}", v + 1))] {
        let f = run_mode(mode);
        let s = &f.summary;
        assert_eq!(s["steps"], STEPS, "{mode}: {}", f.stderr);
        assert_eq!(s["fallback_reasons"]["agent_late"], STEPS, "{mode}: an ignored proposal is a missing one: {s}");
        assert!(f.stderr.contains("ignored a proposal from pid") && f.stderr.contains(&said), "{mode}: {}", f.stderr);
        assert!(f.stderr.contains("(further ones are not reported)"), "{mode}: the guard says it stops reporting");
        assert_same(&f.trace, &reference);
    }
}

/// A scenario with one bad field: `sa2co run` and `sa2co train` fail naming the file and the
/// field, and write neither the summary nor the run folder.
#[test]
fn a_bad_scenario_is_named_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(scenario_path()).unwrap();
    let scenarios = scenario_path().parent().unwrap().to_path_buf();
    let cases =
        [("unknown-bus.toml", good.replacen("bus = 18", "bus = 99", 1), "99"), ("negative-rating.toml", good.replacen("rating_kw = 400", "rating_kw = -400", 1), "rating_kw")];
    for (name, text, named) in cases {
        assert_ne!(text, good, "{name}: the edit applies to the shipped scenario");
        // Beside the shipped one, so its relative data paths still resolve.
        let bad = scenarios.join(format!(".test-{}-{name}", std::process::id()));
        std::fs::write(&bad, &text).unwrap();
        let json = dir.path().join(format!("{name}.json"));
        let out = Command::new(bin("sa2co")).args(["run", "--steps", "2", "--scenario"]).arg(&bad).arg("--json").arg(&json).output().unwrap();
        let run_err = String::from_utf8_lossy(&out.stderr).to_string();
        let train_dir = dir.path().join(format!("{name}-train"));
        let train = Command::new(bin("sa2co")).args(["train", "--episodes", "1", "--scenario"]).arg(&bad).arg("--out").arg(&train_dir).output().unwrap();
        let train_err = String::from_utf8_lossy(&train.stderr).to_string();
        std::fs::remove_file(&bad).unwrap();
        for (what, ok, err) in [("run", out.status.success(), &run_err), ("train", train.status.success(), &train_err)] {
            assert!(!ok, "{what} {name} must fail");
            assert!(err.contains(bad.file_name().unwrap().to_str().unwrap()) && err.contains(named), "{what} {name}: the error names the file and {named}: {err}");
        }
        assert!(!json.exists(), "{name}: no summary written");
        assert!(!train_dir.exists(), "{name}: no run folder written");
    }
}
