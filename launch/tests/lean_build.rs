//! Without cargo's `train` and `hosts` features nothing in the workspace but `sa2co-learn` (which
//! a build without `train` leaves out), nor the Python package's native core, depends on libtorch
//! or on Zenoh: the main job, `eval`, `pf`, `opf`, `opt`, MPC, `scenario new` and Python build
//! without either. The served agent, `sa2co-agent`, depends on libtorch in no build. With each
//! feature, its side does (or the check proves nothing).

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

/// What each optional feature brings in, and only it.
const HEAVY: [(&str, &[&str]); 2] = [("train", &["tch", "torch-sys"]), ("hosts", &["zenoh", "iceoryx2-integrations-zenoh-link-carrier"])];

fn heavy<'a>(pkgs: &'a [String], names: &[&str]) -> BTreeSet<&'a str> {
    pkgs.iter().map(String::as_str).filter(|p| names.contains(p)).collect()
}

#[test]
fn only_training_links_libtorch_and_only_hosts_link_zenoh() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("launch/ sits in the workspace");
    let lean = packages(&root.join("Cargo.toml"), &["--workspace", "--exclude", "sa2co-learn"]);
    let agent = packages(&root.join("Cargo.toml"), &["-p", "sa2co-agent", "--all-features"]);
    assert!(agent.iter().any(|p| p == "sa2co-nn"), "cargo tree listed the agent: {agent:?}");
    assert!(heavy(&agent, HEAVY[0].1).is_empty(), "the served agent depends on {:?}", heavy(&agent, HEAVY[0].1));
    assert!(lean.iter().any(|p| p == "sa2co-launch") && lean.iter().any(|p| p == "clarabel"), "cargo tree listed the workspace: {lean:?}");
    let python = packages(&root.join("python/Cargo.toml"), &[]);
    assert!(python.iter().any(|p| p == "pyo3"), "cargo tree listed the Python package: {python:?}");
    for (feature, names) in HEAVY {
        assert!(heavy(&lean, names).is_empty(), "the workspace without features depends on {:?}", heavy(&lean, names));
        assert!(heavy(&python, names).is_empty(), "the Python package depends on {:?}", heavy(&python, names));
        let full = packages(&root.join("Cargo.toml"), &["--workspace", "--features", feature]);
        assert_eq!(heavy(&full, names).len(), names.len(), "with `{feature}`, {names:?} are in the tree: {:?}", heavy(&full, names));
    }
}
