//! `sa2co teach`: the actor learns from the MPC teacher (DAgger on the training days, see
//! [`sa2co_agent::teacher`]), into a run folder whose policy `sa2co eval` and `sa2co run` take.

use anyhow::{Context, Result};
use sa2co_agent::teacher::{imitate, TeacherConfig};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::{atomic, RunFolder};
use sa2co_study::sac_flags::LearnerArgs;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct TeachArgs {
    #[arg(long)]
    scenario: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run folder: config.json, rounds.json and policy/.
    #[arg(long)]
    out: PathBuf,
    /// DAgger rounds after the teacher's own.
    #[arg(long, default_value_t = TeacherConfig::default().rounds)]
    rounds: usize,
    /// Situations (the training period stressed, a random initial SoE) rolled out per round.
    #[arg(long, default_value_t = TeacherConfig::default().situations)]
    situations: usize,
    /// Passes over the labels after each round.
    #[arg(long, default_value_t = TeacherConfig::default().epochs)]
    epochs: usize,
    /// The actor's learning rate.
    #[arg(long, default_value_t = TeacherConfig::default().lr)]
    lr: f64,
    /// Load multipliers of the situations, drawn from [LO, HI].
    #[arg(long, num_args = 2, value_names = ["LO", "HI"], default_values_t = [TeacherConfig::default().load_scale.0, TeacherConfig::default().load_scale.1])]
    load_range: Vec<f64>,
    /// Wind and solar multipliers of the situations, drawn from [LO, HI].
    #[arg(long, num_args = 2, value_names = ["LO", "HI"], default_values_t = [TeacherConfig::default().renewable_scale.0, TeacherConfig::default().renewable_scale.1])]
    renewable_range: Vec<f64>,
    /// Threads that roll out and label at once.
    #[arg(long, default_value_t = TeacherConfig::default().threads)]
    threads: usize,
    #[command(flatten)]
    learner: LearnerArgs,
}

/// What `config.json` of a taught run holds.
#[derive(Serialize)]
struct TeachConfig<'a> {
    scenario: &'a std::path::Path,
    seed: u64,
    teacher: TeacherConfig,
    sac: sa2co_agent::train::SacConfig,
}

pub fn teach(a: TeachArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let range = |v: &[f64], flag: &str| -> Result<(f64, f64)> {
        anyhow::ensure!(v[0].is_finite() && v[1].is_finite() && 0.0 <= v[0] && v[0] <= v[1], "{flag} {} {}: expected 0 ≤ LO ≤ HI", v[0], v[1]);
        Ok((v[0], v[1]))
    };
    let cfg = TeacherConfig {
        rounds: a.rounds,
        situations: a.situations,
        epochs: a.epochs,
        lr: a.lr,
        load_scale: range(&a.load_range, "--load-range")?,
        renewable_scale: range(&a.renewable_range, "--renewable-range")?,
        threads: a.threads.max(1),
        ..TeacherConfig::default()
    };
    let sac_cfg = a.learner.sac(Env::new(&sc, PeriodName::Train)?.layout())?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let run = RunFolder::new(&a.out);
    let config = TeachConfig { scenario: &a.scenario, seed: a.seed, teacher: cfg, sac: sac_cfg };
    atomic::write_bytes(&run.config(), serde_json::to_string_pretty(&config)?.as_bytes())?;
    tch::set_num_threads(1);
    let (sac, rounds) = imitate(&sc, sac_cfg, &cfg, a.seed, |r| {
        eprintln!(
            "round {}: {} labels ({} unlabelled), {} unsafe hours executed; fit MSE {:.4}; labelling {:.1} s, fitting {:.1} s",
            r.round, r.labels, r.unlabelled, r.unsafe_executed, r.fit_mse, r.label_s, r.fit_s
        )
    })?;
    sac.save_policy(run.policy().dir())?;
    atomic::write_bytes(&a.out.join("rounds.json"), serde_json::to_string_pretty(&rounds)?.as_bytes())?;
    println!("{}: the taught policy is in {}", sc.name, run.policy().dir().display());
    Ok(())
}
