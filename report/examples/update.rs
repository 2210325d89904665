//! Rewrites every report-marked region of README.md and docs/src/**/*.md from the committed
//! results: `cargo run -p sa2co-report --example update` (`-- --check` only reports stale files
//! and exits 1 when there are any).

use std::path::Path;

fn main() -> anyhow::Result<()> {
    let check = std::env::args().any(|a| a == "--check");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let stale = sa2co_report::update_all(&root, !check)?;
    for f in &stale {
        let f = f.strip_prefix(&root).unwrap_or(f);
        println!("{} {}", if check { "stale:" } else { "rewrote" }, f.display());
    }
    if stale.is_empty() {
        println!("every marked region is up to date");
    } else if check {
        std::process::exit(1);
    }
    Ok(())
}
