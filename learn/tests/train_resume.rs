//! `--resume` continues a run exactly: one run of 3 episodes against the same run stopped after 2
//! (as a kill after that checkpoint would leave it) and resumed from its checkpoint (a second process would see only the run folder; so does the
//! second `Trainer` here). Small networks keep it quick; the code path is the full SA2CO loop
//! (exact power-flow judge, security-network training, optimiser overrides), and CSAC's (whose
//! multiplier must come back from the checkpoint too), and a fine-tuning of a taught actor (whose
//! frozen reference must come back too).

use sa2co_agent::train::SacConfig;
use sa2co_agent::train::SecurityConfig;
use sa2co_agent::train::{Algo, CsacConfig, EpisodeMetrics, FineTune, TrainConfig};
use sa2co_learn::sac::Sac;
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
        fine_tune: None,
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
    let sc_path = sa2co_sim::data_dir().join("../scenarios/ieee33.toml");
    resumes_exactly(config(&sc_path, Algo::Sa2co, 3));
    resumes_exactly(config(&sc_path, Algo::Csac, 3));
    let tmp = tempfile::tempdir().unwrap();
    let taught = taught_actor(&sc_path, tmp.path());
    resumes_exactly(TrainConfig { fine_tune: Some(FineTune { policy: taught, critic_updates: 300, pull: 0.5, pull_final: 0.2 }), ..config(&sc_path, Algo::AcpfSac, 3) });
    critics_learn_alone_first(&sc_path);
}

/// An actor of the runs' sizes in a policy folder, standing in for a taught one, with an
/// observation normalisation of its own (from other observations than the runs'), under `dir`.
fn taught_actor(sc_path: &Path, dir: &Path) -> std::path::PathBuf {
    let sc = Scenario::load(sc_path).unwrap();
    let env = sa2co_sim::Env::new(&sc, sa2co_sim::PeriodName::Test).unwrap();
    tch::manual_seed(99);
    let mut sac = Sac::new(env.layout().len(), sc.ess.len(), config(sc_path, Algo::AcpfSac, 1).sac).unwrap();
    let mut rng = 0.3f64;
    for _ in 0..50 {
        let obs: Vec<f64> = (0..sac.obs_dim)
            .map(|i| {
                rng = (rng * 3.7 + 0.11 * i as f64).fract();
                rng * 10.0
            })
            .collect();
        sac.norm.update(&obs);
    }
    let policy = dir.join("taught");
    sac.save_policy(&policy).unwrap();
    policy
}

/// While only the critics learn, the actor and the normalisation a run saves are the taught
/// ones, bit for bit, although the run explores with that actor and learns.
fn critics_learn_alone_first(sc_path: &Path) {
    let sc = Scenario::load(sc_path).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let taught = taught_actor(sc_path, tmp.path());
    let cfg = TrainConfig { fine_tune: Some(FineTune { policy: taught.clone(), critic_updates: u64::MAX, pull: 0.5, pull_final: 0.2 }), ..config(sc_path, Algo::AcpfSac, 2) };
    let out = tmp.path().join("run");
    let mut t = Trainer::new(&sc, cfg, &out, false).unwrap();
    t.run(|_| ControlFlow::Continue(())).unwrap();
    assert!(t.metrics.last().unwrap().critic_loss > 0.0, "the critics learned");
    let (a, b) = (Sac::load(&taught).unwrap(), Sac::load(&out.join("policy")).unwrap());
    assert!(b.updates > 0);
    assert!(std::fs::read(taught.join("actor.safetensors")).unwrap() == std::fs::read(out.join("policy/actor.safetensors")).unwrap(), "the actor moved");
    assert_eq!(a.norm, b.norm, "the normalisation moved");
}

fn resumes_exactly(cfg: TrainConfig) {
    tch::set_num_threads(1);
    let sc = Scenario::load(&cfg.scenario).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let (whole, parts) = (tmp.path().join("whole"), tmp.path().join("parts"));

    let mut t = Trainer::new(&sc, cfg.clone(), &whole, false).unwrap();
    t.run(|_| ControlFlow::Continue(())).unwrap();
    let reference: Vec<String> = t.metrics.iter().map(deterministic).collect();

    let mut t = Trainer::new(&sc, cfg.clone(), &parts, false).unwrap();
    t.run(|m| if m.episode == 2 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }).unwrap();
    drop(t);
    assert!(!parts.join("policy").exists(), "the stopped run did not finish");
    let mut t = Trainer::new(&sc, cfg, &parts, true).unwrap();
    assert_eq!(t.episodes_done(), 2);
    t.run(|_| ControlFlow::Continue(())).unwrap();
    let resumed: Vec<String> = t.metrics.iter().map(deterministic).collect();

    assert_eq!(resumed, reference);
    for f in ["policy/actor.safetensors", "checkpoint/replay.safetensors", "checkpoint/sac/train_state.safetensors"] {
        assert!(std::fs::read(whole.join(f)).unwrap() == std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
}
