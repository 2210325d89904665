//! `sa2co reproduce` and `sa2co eval` as a user runs them. The tables are recomputed here from
//! the per-run reports (mean, sample std, improvement over uncontrolled), and each trace is checked
//! against the physics it claims: the SoE follows eq. 2 from the executed powers, and the cost and
//! unsafe hours add up to the report's. Small networks and two episodes keep it quick; the code
//! path is the full one (train as child processes, score all six rows and the ablations, draw).

use sa2co_e2e::bin;
use sa2co_sim::Scenario;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scenario() -> PathBuf {
    sa2co_sim::data_dir().join("../scenarios/ieee33.toml")
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn reproduce(runs: &Path, out: &Path) -> std::process::Output {
    reproduce_with(runs, out, &["--seeds", "2"])
}

/// The small reproduction with `flags` (the seeds among them).
fn reproduce_with(runs: &Path, out: &Path, flags: &[&str]) -> std::process::Output {
    let o = Command::new(bin("sa2co"))
        .arg("reproduce")
        .args(flags)
        .args(["--episodes", "2", "--hidden", "32", "--warmup", "200", "--taught-seeds", "1", "--teach-rounds", "0", "--teach-situations", "1", "--scenario"])
        .arg(scenario())
        .arg("--runs")
        .arg(runs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "sa2co reproduce failed:\n{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// Checks a trace (CSV of `sa2co eval --trace`) against eq. 2 and the report that came with it.
fn check_trace(path: &Path, report: &Value, sc: &Scenario) {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let head: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap_or_else(|| panic!("{}: no column {name}", path.display()));
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    let f = |r: &csv::StringRecord, c: usize| r[c].parse::<f64>().unwrap();
    assert_eq!(rows.len(), report["hours"].as_u64().unwrap() as usize);
    let mut soe: Vec<f64> = sc.ess.iter().map(|e| e.soe_init).collect();
    let (mut cost, mut unsafe_hours) = (0.0, 0);
    for r in &rows {
        for (k, e) in sc.ess.iter().enumerate() {
            let p = f(r, col(&format!("p_mw_{}", e.name)));
            assert!(p.abs() <= e.p_max_mw + 1e-9, "{}: {p} MW beyond the rating of {}", path.display(), e.name);
            // Eq. 2 with Δt = 1 h, written out here.
            let delta = if p >= 0.0 { e.eta_ch * p } else { p / e.eta_dis };
            soe[k] = (soe[k] + delta / e.e_mwh).clamp(e.soe_min, e.soe_max);
            let got = f(r, col(&format!("soe_{}", e.name)));
            assert!((got - soe[k]).abs() < 1e-9, "{} hour {}: SoE of {} is {got}, eq. 2 gives {}", path.display(), &r[0], e.name, soe[k]);
        }
        cost += f(r, col("cost_gbp"));
        let v = f(r, col("violations"));
        unsafe_hours += usize::from(v > 0.0);
        let (lo, hi) = (f(r, col("min_vm_pu")), f(r, col("max_vm_pu")));
        assert_eq!(v > 0.0, lo < sc.limits.vmin_pu || hi > sc.limits.vmax_pu, "{} hour {}: violations {v} but |V| in {lo} .. {hi}", path.display(), &r[0]);
    }
    let per_day = cost / (rows.len() as f64 / 24.0);
    assert!((per_day - report["cost_per_day"].as_f64().unwrap()).abs() < 1e-6, "{}: trace costs {per_day} £/day, report {}", path.display(), report["cost_per_day"]);
    assert_eq!(unsafe_hours, report["unsafe_executed"].as_u64().unwrap() as usize);
}

#[test]
fn reproduce_writes_table3_from_its_runs_and_reuses_them() {
    let tmp = tempfile::tempdir().unwrap();
    let (runs, out) = (tmp.path().join("runs"), tmp.path().join("results"));
    let first = reproduce(&runs, &out);
    assert!(String::from_utf8_lossy(&first.stderr).contains("8 training runs of 2 episodes"));
    assert!(String::from_utf8_lossy(&first.stderr).contains("1 taught runs"));
    let sc = Scenario::load(&scenario()).unwrap();

    let table = json(&out.join("table3.json"));
    let rows = table.as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["algorithm"].as_str().unwrap()).collect();
    for want in ["Uncontrolled", "Optimization (perfect foresight)", "MPC (persistence forecasts)", "SAC", "ACPF-SAC", "CSAC", "SA2CO"] {
        assert!(names.contains(&want), "Table III lacks {want}: {names:?}");
    }
    let uncontrolled = json(&out.join("eval/uncontrolled.json"));
    let u = uncontrolled["cost_per_day"].as_f64().unwrap();
    for (name, prefix) in [("SAC", "sac"), ("ACPF-SAC", "acpf-sac"), ("CSAC", "csac"), ("SA2CO", "sa2co")] {
        let row = rows.iter().find(|r| r["algorithm"] == name).unwrap();
        let reports: Vec<Value> = (0..2).map(|s| json(&out.join(format!("eval/{prefix}-s{s}.json")))).collect();
        let c: Vec<f64> = reports.iter().map(|r| r["cost_per_day"].as_f64().unwrap()).collect();
        let mean = (c[0] + c[1]) / 2.0;
        let std = ((c[0] - mean).powi(2) + (c[1] - mean).powi(2)).sqrt(); // sample std of two: n − 1 = 1
        assert!((row["cost_per_day"]["mean"].as_f64().unwrap() - mean).abs() < 1e-9, "{name}: mean cost");
        assert!((row["cost_per_day"]["std"].as_f64().unwrap() - std).abs() < 1e-9, "{name}: std of cost");
        let imp = (100.0 * (u - c[0]) / u + 100.0 * (u - c[1]) / u) / 2.0;
        assert!((row["improvement_pct"]["mean"].as_f64().unwrap() - imp).abs() < 1e-9, "{name}: improvement");
        assert_eq!(row["episodes"], 2);
        for r in &reports {
            // Guarded rows execute an unsafe command only in an hour with no safe one (a hold).
            if matches!(prefix, "acpf-sac" | "sa2co") {
                assert!(r["unsafe_executed"].as_u64() <= r["infeasible"].as_u64(), "{name}: {r}");
            } else {
                assert_eq!(r["overrides"], 0, "{name} is executed as it is");
            }
        }
        check_trace(&runs.join(format!("trace-{prefix}-s0.csv")), &reports[0], &sc);
    }
    // The taught row: its one seed's report, behind the exact verified guard, and the minutes its
    // rounds took.
    let taught = rows.iter().find(|r| r["algorithm"] == "SA2CO + MPC teacher (DAgger)").expect("a taught row");
    let t = json(&out.join("eval/taught-s0.json"));
    assert_eq!(taught["cost_per_day"]["mean"], t["cost_per_day"]);
    assert_eq!((&t["guard"]["mode"], &t["guard"]["assessor"]["kind"]), (&serde_json::json!("verified"), &serde_json::json!("exact")));
    assert!(t["unsafe_executed"].as_u64() <= t["infeasible"].as_u64(), "{t}");
    let rounds = json(&runs.join("taught-s0/rounds.json"));
    let minutes: f64 = rounds.as_array().unwrap().iter().map(|r| r["label_s"].as_f64().unwrap() + r["fit_s"].as_f64().unwrap()).sum::<f64>() / 60.0;
    assert!((taught["training_min"]["mean"].as_f64().unwrap() - minutes).abs() < 1e-9);
    assert_eq!(json(&out.join("eval/taught-s0-validation.json"))["period"], "validation");
    check_trace(&runs.join("trace-uncontrolled.csv"), &uncontrolled, &sc);
    check_trace(&runs.join("trace-optimization.csv"), &json(&out.join("eval/optimization.json")), &sc);
    // Perfect foresight over the same days can only beat doing nothing.
    assert!(json(&out.join("eval/optimization.json"))["cost_per_day"].as_f64().unwrap() < u);

    // The exact guard passes exactly the proposals the exact power flow finds safe: nothing unsafe
    // is executed, and the hybrid guard, where it looked, judged the same way.
    let abl = json(&out.join("ablations.json"));
    assert_eq!(abl.as_array().unwrap().len(), 5);
    for s in 0..2 {
        // The verified guard checks every command it sends: unsafe only where nothing safe exists.
        let verified = json(&out.join(format!("eval/sa2co-s{s}-verified.json")));
        assert!(verified["unsafe_executed"].as_u64() <= verified["infeasible"].as_u64(), "{verified}");
        assert!(verified["exact_checks"].as_u64().unwrap() >= verified["hours"].as_u64().unwrap());
        let exact = json(&out.join(format!("eval/sa2co-s{s}-exact.json")));
        let hybrid = json(&out.join(format!("eval/sa2co-s{s}-hybrid.json")));
        assert!(exact["unsafe_executed"].as_u64() <= exact["infeasible"].as_u64());
        assert!(hybrid["exact_checks"].as_u64().unwrap() > 0);
        assert_eq!(json(&out.join(format!("eval/sa2co-s{s}-project.json")))["guard"]["fallback"], "project");
    }

    for stem in ["fig4_reward", "fig5_dispatch_days", "fig6_voltages", "fig7_unsafe_training"] {
        let png = std::fs::read(out.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png is a PNG");
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{stem}.svg is whole");
    }
    let manifest = json(&out.join("manifest.json"));
    assert!(manifest["command"].as_str().unwrap().contains("reproduce"));
    assert_eq!(manifest["episodes"], 2);
    // The commit the binary was built from, as git itself tells it for this checkout.
    let head = Command::new("git").args(["rev-parse", "HEAD"]).current_dir(env!("CARGO_MANIFEST_DIR")).output().ok().filter(|o| o.status.success());
    if let Some(head) = head {
        assert_eq!(manifest["build_revision"].as_str().unwrap(), String::from_utf8_lossy(&head.stdout).trim());
    }
    let md = std::fs::read_to_string(out.join("table3.md")).unwrap();
    assert!(md.lines().count() >= 8 && md.contains("| SA2CO | 2 × 2 ep |"), "{md}");

    // Again: the complete runs are reused, not retrained, and give the same table.
    let mtime = |p: PathBuf| std::fs::metadata(p).unwrap().modified().unwrap();
    let before = mtime(runs.join("sa2co-s1/metrics.csv"));
    let second = reproduce(&runs, &out);
    assert!(!String::from_utf8_lossy(&second.stderr).contains("training runs"), "{}", String::from_utf8_lossy(&second.stderr));
    assert!(!String::from_utf8_lossy(&second.stderr).contains("taught runs"), "{}", String::from_utf8_lossy(&second.stderr));
    assert_eq!(mtime(runs.join("sa2co-s1/metrics.csv")), before);
    let again = json(&out.join("table3.json"));
    for (a, b) in rows.iter().zip(again.as_array().unwrap()) {
        assert_eq!(a["cost_per_day"], b["cost_per_day"], "{}", a["algorithm"]);
    }

    // Merging the taught row alone into the table: the other rows, the ablations and the
    // figures stay as they are, the taught row is scored again to the same value, and the
    // manifest records the call.
    let (abl_before, fig_before) = (mtime(out.join("ablations.json")), mtime(out.join("fig4_reward.png")));
    let merge = reproduce_with(&runs, &out, &["--seeds", "0", "--merge"]);
    assert!(!String::from_utf8_lossy(&merge.stderr).contains("uncontrolled:"), "a merge scores no baseline: {}", String::from_utf8_lossy(&merge.stderr));
    let merged = json(&out.join("table3.json"));
    let merged = merged.as_array().unwrap();
    assert_eq!(merged.len(), rows.len());
    for (a, b) in rows.iter().zip(merged) {
        assert_eq!((&a["algorithm"], &a["cost_per_day"], &a["runs"]), (&b["algorithm"], &b["cost_per_day"], &b["runs"]));
    }
    assert_eq!((mtime(out.join("ablations.json")), mtime(out.join("fig4_reward.png"))), (abl_before, fig_before));
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["merges"].as_array().unwrap().len(), 1);
    assert_eq!(manifest["taught_best_seed_on_validation"], 0);
    assert_eq!(manifest["episodes"], 2, "the reproduction's own record is kept");
}

/// The acceptance of the evaluation: the shipped SA2CO model, its frozen network judging,
/// executes no unsafe command over the whole test period by the exact AC power flow (checked
/// again here from the trace).
#[test]
fn shipped_sa2co_executes_nothing_unsafe_over_the_test_period() {
    let tmp = tempfile::tempdir().unwrap();
    let (j, t) = (tmp.path().join("r.json"), tmp.path().join("t.csv"));
    let o = Command::new(bin("sa2co"))
        .args(["eval", "--algo", "sa2co", "--guard", "network", "--scenario"])
        .arg(scenario())
        .arg("--json")
        .arg(&j)
        .arg("--trace")
        .arg(&t)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&j);
    assert_eq!(r["hours"], 3360);
    assert_eq!(r["unsafe_executed"], 0, "{r}");
    assert_eq!((&r["guard"]["mode"], &r["guard"]["assessor"]["kind"]), (&serde_json::json!("verified"), &serde_json::json!("network")));
    check_trace(&t, &r, &Scenario::load(&scenario()).unwrap());
}

#[test]
fn eval_refuses_what_it_cannot_score() {
    let run = |args: &[&str]| {
        let o = Command::new(bin("sa2co")).arg("eval").arg("--scenario").arg(scenario()).args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    assert!(run(&["--algo", "sac"]).contains("--run-folder DIR"));
    assert!(run(&["--algo", "csac", "--checkpoint", "/nonexistent/run"]).contains("/nonexistent/run"));
    assert!(run(&["--algo", "uncontrolled", "--checkpoint", "/tmp"]).contains("nothing trained"));
    assert!(run(&["--algo", "ppo"]).contains("invalid value 'ppo' for '--algo"));
    assert!(run(&["--algo", "sa2co", "--guard-mode", "maybe"]).contains("invalid value 'maybe' for '--guard-mode"));
    assert!(run(&["--algo", "uncontrolled", "--guard-mode", "paper"]).contains("no guard stands behind it"));
    assert!(run(&["--algo", "sa2co", "--exact-band", "0.01"]).contains("--exact-band needs a security network"));
    let o = Command::new(bin("sa2co")).args(["train", "--algo", "optimization", "--scenario"]).arg(scenario()).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("nothing to train"));
}

/// The hybrid guard through the four processes (`sa2co run --exact-band`) decides as the
/// in-process evaluation's hybrid guard does: same cost and the same sources, hour for hour in sum.
#[test]
fn hybrid_guard_through_the_processes_equals_eval() {
    let tmp = tempfile::tempdir().unwrap();
    let (run_json, eval_json) = (tmp.path().join("run.json"), tmp.path().join("eval.json"));
    let o = Command::new(bin("sa2co")).args(["run", "--guard", "network", "--exact-band", "0.01", "--scenario"]).arg(scenario()).arg("--json").arg(&run_json).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(bin("sa2co"))
        .args(["eval", "--algo", "sa2co", "--guard", "network", "--exact-band", "0.01", "--scenario"])
        .arg(scenario())
        .arg("--json")
        .arg(&eval_json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (r, e) = (json(&run_json), json(&eval_json));
    assert!((r["cost_per_day"].as_f64().unwrap() - e["cost_per_day"].as_f64().unwrap()).abs() < 1e-9, "run {} vs eval {}", r["cost_per_day"], e["cost_per_day"]);
    assert_eq!(r["commands"]["agent"], e["agent_commands"]);
    assert_eq!(r["commands"]["optimiser"], e["overrides"]);
    assert_eq!(r["unsafe_executed"], e["unsafe_executed"]);
}
