//! `--resume` continues a run exactly: one run of 3 episodes against the same run stopped after 2
//! (as a kill after that checkpoint would leave it) and resumed from its checkpoint (a second process would see only the run folder; so does the
//! second `Trainer` here). Small networks keep it quick; the code path is the full SA2CO loop
//! (exact power-flow judge, security-network training, optimiser overrides), and CSAC's (whose
//! multiplier must come back from the checkpoint too).

use sa2co_agent::train::SacConfig;
use sa2co_agent::train::SecurityConfig;
use sa2co_agent::train::{Algo, CsacConfig, EpisodeMetrics, TrainConfig};
use sa2co_learn::trainer::Trainer;
use sa2co_sim::Scenario;
use std::ops::ControlFlow;
use std::path::Path;

fn config(sc_path: &Path, algo: Algo, episodes: usize) -> TrainConfig {
    TrainConfig {
        scenario: sc_path.to_owned(),
        algo,
        episodes,
        seed: 3,
        checkpoint_every: 1,
        sac: SacConfig { hidden: 32, warmup: 200, buffer: 5_000, ..SacConfig::default() },
        security: SecurityConfig { hidden: 16, warmup: 128, ..SecurityConfig::default() },
        csac: CsacConfig::default(),
    }
}

/// Everything of an episode's metrics except the wall-clock ones.
fn deterministic(m: &EpisodeMetrics) -> String {
    let mut m = m.clone();
    m.steps_per_s = 0.0;
    m.wall_s = 0.0;
    format!("{m:?}")
}

/// One test for both: libtorch's generator is global, so two tests in parallel threads would
/// draw from each other's stream.
#[test]
fn resumed_run_equals_uninterrupted_run() {
    resumes_exactly(Algo::Sa2co);
    resumes_exactly(Algo::Csac);
}

fn resumes_exactly(algo: Algo) {
    tch::set_num_threads(1);
    let sc_path = sa2co_sim::data_dir().join("../scenarios/ieee33.toml");
    let sc = Scenario::load(&sc_path).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let (whole, parts) = (tmp.path().join("whole"), tmp.path().join("parts"));

    let mut t = Trainer::new(&sc, config(&sc_path, algo, 3), &whole, false).unwrap();
    t.run(|_| ControlFlow::Continue(())).unwrap();
    let reference: Vec<String> = t.metrics.iter().map(deterministic).collect();

    let mut t = Trainer::new(&sc, config(&sc_path, algo, 3), &parts, false).unwrap();
    t.run(|m| if m.episode == 2 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }).unwrap();
    drop(t);
    assert!(!parts.join("policy").exists(), "the stopped run did not finish");
    let mut t = Trainer::new(&sc, config(&sc_path, algo, 3), &parts, true).unwrap();
    assert_eq!(t.episodes_done(), 2);
    t.run(|_| ControlFlow::Continue(())).unwrap();
    let resumed: Vec<String> = t.metrics.iter().map(deterministic).collect();

    assert_eq!(resumed, reference);
    for f in ["policy/actor.safetensors", "checkpoint/replay.safetensors", "checkpoint/sac/train_state.safetensors"] {
        assert!(std::fs::read(whole.join(f)).unwrap() == std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
}
