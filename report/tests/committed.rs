//! The committed docs and results agree with what the renderer makes of them today.

use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// What lies between the markers of README.md and docs/src is what the committed JSON renders:
/// a result changed without regenerating the docs fails here.
#[test]
fn marked_regions_are_what_the_results_render() {
    let root = root();
    let stale = sa2co_report::update_all(&root, false).unwrap();
    assert!(stale.is_empty(), "stale report regions in {stale:?}: run `sa2co report`");
}

/// The README has its headline, and the book its result tables, as markers (not as copies).
#[test]
fn the_headline_and_the_results_chapter_are_marked() {
    let root = root();
    let readme = fs::read_to_string(root.join("README.md")).unwrap();
    assert!(readme.lines().any(|l| l.trim() == "<!-- report:headline -->"), "README.md has no headline marker");
    let results = fs::read_to_string(root.join("docs/src/results.md")).unwrap();
    for dir in ["results/ieee33", "results/ieee33-paper", "results/zh118"] {
        let marker = format!("<!-- report:table3 {dir} -->");
        assert!(results.lines().any(|l| l.trim() == marker), "docs/src/results.md has no `{marker}`");
    }
}

/// The renderer's Table III is `sa2co reproduce`'s own table3.md (and ablations.md), byte for
/// byte, for every committed results folder: the JSON and the markdown beside it say the same.
#[test]
fn the_renderer_writes_what_reproduce_wrote() {
    let root = root();
    let mut checked = 0;
    for dir in ["results/ieee33", "results/ieee33-paper", "results/zh118", "results/ieee33/paper-settings", "results/ieee33/paper-settings-100ep"] {
        for (json, md, exact) in [("table3.json", "table3.md", false), ("ablations.json", "ablations.md", true)] {
            let rows = sa2co_report::read_rows(&root.join(dir).join(json)).unwrap();
            let want = fs::read_to_string(root.join(dir).join(md)).unwrap();
            assert_eq!(sa2co_report::table_markdown(&rows, exact), want, "{dir}/{md}");
            checked += 1;
        }
    }
    assert_eq!(checked, 10);
}

/// No committed result names a place on one machine.
#[test]
fn results_hold_no_absolute_paths() {
    let found = sa2co_report::absolute_paths(&root()).unwrap();
    assert!(found.is_empty(), "{} absolute paths under results/, e.g. {:?}", found.len(), &found[..found.len().min(5)]);
}
