//! `sa2co train --cosim` is the same training as in one process: the four processes, run with the
//! same seed, give the same metrics and byte-identical checkpoints and policy; and a run stopped
//! in one mode resumes in the other to the same end.

use sa2co_agent::train::SacConfig;
use sa2co_agent::train::SecurityConfig;
use sa2co_agent::train::{Algo, TrainConfig};
use sa2co_e2e::*;
use sa2co_learn::trainer::Trainer;
use sa2co_sim::Scenario;
use std::ops::ControlFlow;
use std::path::Path;
use std::process::Command;

const EPISODES: usize = 2;

/// What `sa2co train --hidden 32 --warmup 200 --checkpoint-every 1` configures.
fn config() -> TrainConfig {
    TrainConfig {
        scenario: scenario_path(),
        algo: Algo::Sa2co,
        episodes: EPISODES,
        seed: 0,
        checkpoint_every: 1,
        sac: SacConfig { hidden: 32, warmup: 200, ..SacConfig::default() },
        security: SecurityConfig::default(),
        csac: Default::default(),
        fine_tune: None,
    }
}

fn train_cli(out: &Path, extra: &[&str]) {
    let o = Command::new(bin("sa2co"))
        .args(["train", "--hidden", "32", "--warmup", "200", "--checkpoint-every", "1", "--episodes", &EPISODES.to_string(), "--scenario"])
        .arg(scenario_path())
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("running sa2co train");
    assert!(o.status.success(), "sa2co train {extra:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

/// metrics.csv without the wall-clock columns, header included.
fn metrics(dir: &Path) -> Vec<String> {
    let mut rdr = csv::Reader::from_path(dir.join("metrics.csv")).unwrap();
    let head = rdr.headers().unwrap().clone();
    let keep: Vec<usize> = (0..head.len()).filter(|&i| !matches!(&head[i], "steps_per_s" | "wall_s")).collect();
    let row = |r: &csv::StringRecord| keep.iter().map(|&i| r[i].to_string()).collect::<Vec<_>>().join(",");
    std::iter::once(row(&head)).chain(rdr.records().map(|r| row(&r.unwrap()))).collect()
}

fn same_files(a: &Path, b: &Path) {
    for f in
        ["policy/actor.safetensors", "checkpoint/replay.safetensors", "checkpoint/sac/train_state.safetensors", "checkpoint/security_state.safetensors", "checkpoint/guard.json"]
    {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} differs between {} and {}", a.display(), b.display());
    }
}

#[test]
fn cosim_training_equals_in_process_training_and_resumes_across_modes() {
    let tmp = tempfile::tempdir().unwrap();
    let (inproc, cosim, mixed) = (tmp.path().join("inproc"), tmp.path().join("cosim"), tmp.path().join("mixed"));
    train_cli(&inproc, &[]);
    train_cli(&cosim, &["--cosim"]);
    let reference = metrics(&inproc);
    assert_eq!(reference.len(), EPISODES + 1, "a header and one row per episode");
    assert_eq!(metrics(&cosim), reference);
    same_files(&inproc, &cosim);

    // Stopped in one process after the first episode (as a Ctrl-C there leaves it), resumed through the processes.
    tch::set_num_threads(1);
    let sc = Scenario::load(&scenario_path()).unwrap();
    let mut t = Trainer::new(&sc, config(), &mixed, false).unwrap();
    t.run(|_| ControlFlow::Break(())).unwrap();
    drop(t);
    assert!(!mixed.join("policy").exists());
    train_cli(&mixed, &["--cosim", "--resume"]);
    assert_eq!(metrics(&mixed), reference);
    same_files(&inproc, &mixed);
}
