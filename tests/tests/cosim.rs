//! The co-simulation's acceptance tests: four processes over iceoryx2, against the same loop
//! through function calls, and with its agent killed or swapped mid-run.

use sa2co_e2e::*;
use std::time::Duration;

/// Three days, hourly.
const STEPS: usize = 72;
/// Real-time runs take one step per this many ms, so a test can act mid-run: 3.6 s in all.
const PERIOD_MS: &str = "50";
/// How long after the start a test acts: about 10 steps in.
const ACT_AFTER: Duration = Duration::from_millis(500);

/// What every run must show: all steps executed, each with a provenance, nothing refused.
fn assert_complete(f: &Finished) {
    let s = &f.summary;
    assert_eq!(s["steps"], STEPS, "{}", f.stderr);
    let (a, o, h) = commands(s);
    assert_eq!(a + o + h, STEPS as u64, "every step has one command");
    assert_eq!(s["refused_commands"], 0, "the simulator was offered no unassessed command");
    assert_eq!(f.trace.len(), STEPS);
    for (i, r) in f.trace.iter().enumerate() {
        assert_eq!(r["step"], i.to_string());
        assert!(["agent", "optimiser", "hold"].contains(&r["source"].as_str()), "step {i}: source {}", r["source"]);
    }
}

#[test]
fn lockstep_runs_match_the_in_process_loop_for_every_policy() {
    for policy in ["idle", "rule", "random:7"] {
        let f = run(&["--days", "3", "--agent", policy]);
        assert_complete(&f);
        let reference = in_process(policy, STEPS, None);
        assert_same(&f.trace, &reference);
        let cost: f64 = reference.iter().map(|s| s.cost_gbp).sum();
        let per_day = f.summary["cost_per_day"].as_f64().unwrap();
        assert!((per_day - cost / 3.0).abs() < 1e-9 * cost.abs(), "{policy}: {per_day} vs {}", cost / 3.0);
        let unsafe_steps = reference.iter().filter(|s| s.violations > 0).count();
        assert_eq!(f.summary["unsafe_executed"], unsafe_steps, "{policy}");
        assert_eq!(f.summary["agent"], policy);
    }
}

#[test]
fn killing_the_agent_leaves_the_run_to_the_fallback() {
    // Without the supervisor (tests/tests/faults.rs has the restarts).
    let mut r = start(&["--days", "3", "--realtime", PERIOD_MS, "--agent", "rule", "--no-restart"]);
    r.wait_started();
    std::thread::sleep(ACT_AFTER);
    kill9(r.pids["agent"]);
    let f = r.finish();
    assert_complete(&f);
    let s = &f.summary;
    let exits = s["agent_exits"].as_array().unwrap();
    assert_eq!(exits.len(), 1, "{s}");
    assert_eq!(exits[0]["status"], "signal 9");
    let killed_at = exits[0]["after_step"].as_u64().unwrap() as usize;
    assert!(killed_at > 5 && killed_at < STEPS - 5, "killed mid-run, at step {killed_at}");
    let (_, o, h) = commands(s);
    assert!(o + h > 0, "the fallback covered the steps after the kill");
    assert_eq!(s["fallback_reasons"]["agent_late"].as_u64().unwrap(), o + h);
    // From shortly after the kill, no step is the agent's.
    assert!(f.trace[killed_at + 1..].iter().all(|r| r["source"] != "agent"), "no agent after the kill");
}

#[test]
fn swapping_the_agent_mid_run_loses_no_step() {
    let mut r = start(&["--days", "3", "--realtime", PERIOD_MS, "--agent", "rule"]);
    r.wait_started();
    std::thread::sleep(ACT_AFTER);
    // An agent binary given by path: what an outside agent would be.
    let agent = bin("sa2co-agent");
    let said = swap(&r.run_id, agent.to_str().unwrap());
    assert!(said.contains("generation 1"), "{said}");
    let f = r.finish();
    assert_complete(&f);
    let sw = &f.summary["swaps"].as_array().unwrap()[0];
    let first_new = sw["first_step_of_new_agent"].as_u64().expect("the new agent took over") as usize;
    let requested = sw["requested_at_step"].as_u64().unwrap() as usize;
    assert!(requested > 5 && requested < STEPS - 5, "swapped mid-run, at step {requested}");
    assert!(first_new >= requested);
    for (i, r) in f.trace.iter().enumerate().filter(|(_, r)| r["source"] == "agent") {
        if i < requested {
            assert_eq!(r["generation"], "0", "step {i}: before the swap");
        }
        if i >= first_new {
            assert_eq!(r["generation"], "1", "step {i}: the old agent is gone");
        }
    }
    let fallback = sw["fallback_steps"].as_u64().unwrap() as usize;
    let counted = f.trace[requested..first_new].iter().filter(|r| r["source"] != "agent").count();
    assert_eq!(fallback, counted);
    assert!(f.summary["agent_exits"].as_array().unwrap().iter().all(|x| x["status"] == "exit code 0"), "the old agent left cleanly");
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let a = start(&["--days", "3", "--agent", "rule"]);
    let b = start(&["--days", "3", "--agent", "random:11"]);
    assert_ne!(a.run_id, b.run_id);
    let (fa, fb) = (a.finish(), b.finish());
    assert_complete(&fa);
    assert_complete(&fb);
    assert_same(&fa.trace, &in_process("rule", STEPS, None));
    assert_same(&fb.trace, &in_process("random:11", STEPS, None));
}

#[test]
fn a_checkpoint_runs_with_the_security_network_beside_it() {
    // What `sa2co train --out DIR` leaves: DIR/policy and DIR/security.
    let dir = tempfile::tempdir().unwrap();
    let (policy, security) = (dir.path().join("policy"), dir.path().join("security"));
    write_untrained_policy(&policy);
    let mut load = idle_net_load_mw(STEPS);
    load.sort_by(f64::total_cmp);
    write_load_threshold_network(&security, load[STEPS / 2]);

    let f = run(&["--days", "3", "--agent", policy.to_str().unwrap(), "--guard", "network"]);
    assert_complete(&f);
    let s = &f.summary;
    assert_eq!(s["guard"]["assessor"]["dir"], security.to_str().unwrap(), "--guard network is the network beside the policy");
    assert_eq!((&s["guard"]["assessor"]["kind"], &s["guard"]["mode"]), (&serde_json::json!("network"), &serde_json::json!("verified")));
    assert_same(&f.trace, &in_process(policy.to_str().unwrap(), STEPS, Some(&security)));
    // (An untrained actor saturates; a few of its proposals are refused as out of bounds before
    // the network sees them.)
    let (agent, _, _) = commands(s);
    assert!(agent > 0 && s["fallback_reasons"]["voltage_limits"].as_u64().unwrap() > 0, "the network passed some proposals and flagged others: {s}");
    assert!(s["fallback_reasons"].get("agent_late").is_none(), "{s}");

    // No guard flags: the exact power flow, verified, whatever came with the policy.
    let exact = run(&["--days", "3", "--agent", policy.to_str().unwrap()]);
    assert_eq!(exact.summary["guard"], serde_json::json!({"assessor": {"kind": "exact"}, "mode": "verified", "fallback": "project", "reserve": "persistence"}));
    assert_same(&exact.trace, &in_process(policy.to_str().unwrap(), STEPS, None));
}

#[test]
fn a_run_that_ends_before_the_launcher_looks_loses_no_step() {
    // Two lockstep steps take well under the launcher's poll interval: the simulator has exited
    // before its telemetry is first read. (A third of such runs lost every step when publishers
    // could grow their memory: see sa2co_ipc::service::publisher.)
    for _ in 0..10 {
        let f = run(&["--steps", "2", "--agent", "rule"]);
        assert_eq!(f.summary["steps"], 2, "{}", f.stderr);
        assert_same(&f.trace, &in_process("rule", 2, None));
    }
}
