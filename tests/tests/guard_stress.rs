//! Safe for any agent: the proposals that break a feeder, through the four processes, against
//! the shipped security network. The independent judge is a fresh environment's exact AC power
//! flow replaying what the simulator executed.

use sa2co_e2e::*;
use std::process::Command;

fn shipped_security() -> String {
    scenario_path().parent().unwrap().join("../models/ieee33-sa2co/security").to_str().unwrap().to_string()
}

/// The whole test period (140 days): the network's false negatives for these policies lie in a
/// few evenings of it.
#[test]
fn the_default_guard_executes_nothing_unsafe_for_any_stress_policy() {
    let security = shipped_security();
    let mut caught = 0;
    for policy in ["max-charge", "max-discharge", "extremes:1"] {
        let f = run(&["--agent", policy, "--guard", &security]);
        let s = &f.summary;
        assert_eq!(s["steps"], 3360, "{}", f.stderr);
        assert_eq!(s["guard_mode"], "verified");
        assert_eq!(replay(&f.trace, true), 0, "{policy}: the replay's exact power flow finds an unsafe executed hour");
        assert_eq!(s["unsafe_executed"], 0, "{policy}");
        let record = &s["assessor"];
        assert!(record["exact_checks"].as_u64().unwrap() >= 3360, "{policy}: every command the network passes is verified: {record}");
        caught += record["false_negatives_caught"].as_u64().unwrap();
    }
    assert!(caught > 0, "the network lets some of these proposals through, and the verification catches them");
}

/// In the paper's mode the network alone decides, so what it lets through is executed: the run's
/// unsafe hours are exactly the false negatives `sa2co guard-eval` predicts for the same
/// proposals on the same trajectory.
#[test]
fn the_papers_guard_executes_exactly_the_false_negatives_guard_eval_predicts() {
    let security = shipped_security();
    let mut executed = 0;
    for policy in ["max-charge", "max-discharge", "extremes:1"] {
        let f = run(&["--agent", policy, "--guard", &security, "--guard-mode", "paper"]);
        assert_eq!(f.summary["guard_mode"], "paper");
        let unsafe_hours = replay(&f.trace, false);
        assert_eq!(f.summary["unsafe_executed"], unsafe_hours);
        let o = Command::new(bin("sa2co"))
            .args(["guard-eval", "--random", "0", "--follow", "paper", "--json", "-", "--agent", policy, "--model", &security, "--scenario"])
            .arg(scenario_path())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["agent_false_negatives"], unsafe_hours, "{policy}: {r}");
        executed += unsafe_hours;
    }
    assert!(executed > 0, "the network lets some unsafe proposals through, or the equalities above could not fail");
}
