//! Without cargo's `train` feature nothing in the workspace, nor the Python package's native
//! core, depends on libtorch: the main job, `eval`, `pf`, `opf`, `opt`, MPC, `scenario new` and
//! Python build from crates.io alone. With it, the learning side does (or the check proves nothing).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// The packages `cargo tree` lists for a manifest, one name per line, with the given extra args.
fn packages(manifest: &Path, extra: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "--edges", "normal,build", "--prefix", "none", "--format", "{p}", "--manifest-path"])
        .arg(manifest)
        .args(extra)
        .output()
        .expect("running cargo tree");
    assert!(out.status.success(), "cargo tree {}: {}", manifest.display(), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.split_whitespace().next().map(str::to_owned)).collect()
}

fn libtorch(pkgs: &[String]) -> BTreeSet<&str> {
    pkgs.iter().map(String::as_str).filter(|p| matches!(*p, "tch" | "torch-sys")).collect()
}

#[test]
fn only_training_links_libtorch() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("launch/ sits in the workspace");
    let lean = packages(&root.join("Cargo.toml"), &["--workspace"]);
    assert!(lean.iter().any(|p| p == "sa2co-launch") && lean.iter().any(|p| p == "clarabel"), "cargo tree listed the workspace: {lean:?}");
    assert!(libtorch(&lean).is_empty(), "the workspace without `train` depends on {:?}", libtorch(&lean));
    let python = packages(&root.join("python/Cargo.toml"), &[]);
    assert!(python.iter().any(|p| p == "pyo3"), "cargo tree listed the Python package: {python:?}");
    assert!(libtorch(&python).is_empty(), "the Python package depends on {:?}", libtorch(&python));
    let full = packages(&root.join("Cargo.toml"), &["--workspace", "--features", "train"]);
    assert_eq!(libtorch(&full).len(), 2, "with `train`, tch and torch-sys are in the tree: {:?}", libtorch(&full));
}
