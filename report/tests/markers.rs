//! The marker rewriting on made-up files.

use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn a_region_is_rewritten_and_the_rest_kept() {
    let root = root();
    let text = "# Title\n\nbefore\n<!-- report:table3 results/zh118 -->\nold table\n<!-- /report -->\nafter\n";
    let out = sa2co_report::rewrite(text, "t.md", &root).unwrap();
    let table = fs::read_to_string(root.join("results/zh118/table3.md")).unwrap();
    assert_eq!(out, format!("# Title\n\nbefore\n<!-- report:table3 results/zh118 -->\n{table}<!-- /report -->\nafter\n"));
    assert_eq!(sa2co_report::rewrite(&out, "t.md", &root).unwrap(), out, "rewriting twice changes nothing");
}

#[test]
fn update_markers_reports_and_fixes_a_stale_file() {
    let root = root();
    let file = std::env::temp_dir().join(format!("sa2co-report-{}.md", std::process::id()));
    fs::write(&file, "x\n<!-- report:headline -->\n| stale |\n<!-- /report -->\n").unwrap();
    assert!(sa2co_report::update_markers(&file, &root, false).unwrap(), "a stale region is reported");
    assert!(fs::read_to_string(&file).unwrap().contains("| stale |"), "without write the file is kept");
    assert!(sa2co_report::update_markers(&file, &root, true).unwrap());
    assert!(!sa2co_report::update_markers(&file, &root, false).unwrap(), "after writing it is up to date");
    let text = fs::read_to_string(&file).unwrap();
    assert!(text.contains("| SA2CO |") && text.contains("| MPC (persistence forecasts) |"), "{text}");
    fs::remove_file(&file).unwrap();
}

#[test]
fn broken_markers_are_errors() {
    let root = root();
    for (text, says) in [
        ("<!-- report:headline -->\nno end\n", "never closed"),
        ("<!-- /report -->\n", "without a report marker"),
        ("<!-- report:headline -->\n<!-- report:headline -->\n<!-- /report -->\n", "inside the one opened at line 1"),
        ("<!-- report:nonsense -->\n<!-- /report -->\n", "unknown kind"),
        ("<!-- report:table3 -->\n<!-- /report -->\n", "needs a results folder"),
        ("<!-- report:table3 results/nowhere -->\n<!-- /report -->\n", "results/nowhere"),
    ] {
        let err = format!("{:#}", sa2co_report::rewrite(text, "t.md", &root).unwrap_err());
        assert!(err.contains(says), "{text:?}: {err}");
    }
}

#[test]
fn the_headline_has_every_table3_row_with_decision_times() {
    let root = root();
    let h = sa2co_report::headline(&root).unwrap();
    let rows = sa2co_report::read_rows(&root.join("results/ieee33/table3.json")).unwrap();
    assert_eq!(h.lines().count(), rows.len() + 2);
    let mpc = h.lines().find(|l| l.starts_with("| MPC")).unwrap();
    assert!(mpc.contains(" ms / ") && mpc.ends_with("| 27.34 |"), "{mpc}");
    let sa2co = h.lines().find(|l| l.starts_with("| SA2CO |")).unwrap();
    assert!(sa2co.contains(" µs / "), "{sa2co}");
    // The share of MPC's saving and the decision-time ratio, recomputed from the table's JSON.
    let table: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.join("results/ieee33/table3.json")).unwrap()).unwrap();
    let row = |name: &str| table.as_array().unwrap().iter().find(|r| r["algorithm"].as_str().unwrap().starts_with(name)).unwrap().clone();
    let (m, a) = (row("MPC"), row("SA2CO"));
    let f = |r: &serde_json::Value, k: &str| r[k]["mean"].as_f64().unwrap();
    let cells: Vec<&str> = sa2co.split('|').map(str::trim).collect();
    assert_eq!(cells[5], format!("{:.0}", 100.0 * f(&a, "improvement_pct") / f(&m, "improvement_pct")), "{sa2co}");
    assert_eq!(cells[8], format!("{:.0}×", f(&m, "decision_us_p50") / f(&a, "decision_us_p50")), "{sa2co}");
    let mpc_cells: Vec<&str> = mpc.split('|').map(str::trim).collect();
    assert_eq!((mpc_cells[5], mpc_cells[8]), ("100", "1×"));
}

#[test]
fn absolute_is_what_names_one_machine() {
    for s in ["/work/main/scenarios/ieee33.toml", "~/sa2co-runs/x", "./bin --runs /root/sa2co-runs/x", "a /work/ b"] {
        assert!(sa2co_report::is_absolute(s), "{s}");
    }
    for s in ["scenarios/ieee33.toml", "results/ieee33/tuned/runs/sac-s0", "./sa2co-bin7 reproduce", "mean ± std"] {
        assert!(!sa2co_report::is_absolute(s), "{s}");
    }
}
