//! Nothing lost: a training run killed with kill -9 after its first checkpoint resumes from it
//! and ends with the metrics of an uninterrupted run, with no temporary or half-written file left.

use sa2co_e2e::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Tiny and quick (about a second an episode), checkpointing after every episode.
const TRAIN: [&str; 10] = ["--hidden", "32", "--warmup", "50", "--episodes", "5", "--checkpoint-every", "1", "--seed", "5"];
const EPISODES: u64 = 5;

fn train(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin("sa2co"));
    c.arg("train").arg("--scenario").arg(scenario_path()).args(TRAIN).arg("--out").arg(out).args(extra).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
    c
}

fn episodes_done(out: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(out.join("checkpoint/progress.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["episodes_done"].as_u64()
}

/// metrics.csv without the two timing columns (steps_per_s, wall_s), which no rerun repeats.
fn metrics(out: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..head.len()).filter(|&i| !["steps_per_s", "wall_s"].contains(&head[i])).collect();
    assert_eq!(keep.len(), head.len() - 2, "the timing columns are there: {head:?}");
    lines.map(|l| l.split(',').collect::<Vec<_>>()).map(|f| keep.iter().map(|&i| f[i].to_string()).collect()).collect()
}

/// Every file under `dir`: no temporary, and every JSON file parses.
fn assert_clean(dir: &Path) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(!name.ends_with(".tmp") && !name.starts_with(".tmp-") && !name.ends_with(".old"), "left over: {}", p.display());
        if p.is_dir() {
            assert_clean(&p);
        } else if name.ends_with(".json") {
            serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&p).unwrap()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
}

#[test]
fn a_killed_training_run_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    assert!(train(&whole, &[]).status().unwrap().success());

    let mut child = train(&cut, &[]).spawn().unwrap();
    let t0 = Instant::now();
    while episodes_done(&cut).is_none() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no first checkpoint");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be killed");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Into the second episode (an episode takes about a second; the run has five).
    std::thread::sleep(Duration::from_millis(200));
    kill9(child.id());
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run ended before it was killed");
    let kept = episodes_done(&cut).expect("the checkpoint survives the kill");
    assert!((1..EPISODES).contains(&kept), "killed mid-run, after {kept} episodes");
    // At most the episode in progress is lost: the checkpoint is of the last finished one.
    assert!(metrics(&cut).len() as u64 >= kept);

    assert!(train(&cut, &["--resume"]).status().unwrap().success());
    assert_eq!(episodes_done(&cut), Some(EPISODES));
    let (a, b) = (metrics(&whole), metrics(&cut));
    assert_eq!(a.len() as u64, EPISODES);
    assert_eq!(a, b, "the resumed run's episodes are the uninterrupted run's, exactly");
    assert_clean(&cut);
    assert_clean(&whole);
}
