//! `sa2co teach`: the actor learns from the MPC teacher (DAgger on the training days, see
//! [`sa2co_learn::teacher`]), into a run folder whose policy `sa2co eval` and `sa2co run` take.

use anyhow::{Context, Result};
use sa2co_learn::teacher::{imitate, LabelStore, TeacherConfig};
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
    /// Run folder: config.json, labels/ (each round's), rounds.json and policy/.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out: the rounds labelled before are read from labels/, not labelled
    /// again, and fitted again (the same actor as a run never stopped). Settings as before;
    /// --rounds may grow and --threads change.
    #[arg(long)]
    resume: bool,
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
    /// Energy-price multipliers of the situations (the grid tariff kept), drawn from [LO, HI].
    #[arg(long, num_args = 2, value_names = ["LO", "HI"], default_values_t = [TeacherConfig::default().price_scale.0, TeacherConfig::default().price_scale.1])]
    price_range: Vec<f64>,
    /// Draw each situation's days (the first situation's excepted) from every day between the
    /// training period's start and two days before the test period's, not only the training
    /// period: the seasons a dispatcher deployed at the test period's start has seen.
    #[arg(long)]
    history: bool,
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
        price_scale: range(&a.price_range, "--price-range")?,
        history: a.history,
        threads: a.threads.max(1),
        ..TeacherConfig::default()
    };
    if cfg.history {
        let pool = sa2co_learn::teacher::history(&sc)?;
        eprintln!("{}: situations draw {} days at a time from {} .. {}", sc.name, sc.train.days(), pool.first, pool.last);
    }
    let sac_cfg = a.learner.sac(Env::new(&sc, PeriodName::Train)?.layout(), sc.tariff.grid_price_gbp_per_mwh)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let run = RunFolder::new(&a.out);
    let config = TeachConfig { scenario: &a.scenario, seed: a.seed, teacher: cfg, sac: sac_cfg };
    let labels_dir = a.out.join("labels");
    if a.resume {
        // The labels are only of the same run: what the rounds and threads do not change must match
        // (both sides parsed from text, so that numbers compare as the file holds them).
        let file = run.config();
        let read = |text: &[u8]| -> Result<serde_json::Value> {
            let mut v: serde_json::Value = serde_json::from_slice(text).with_context(|| format!("--resume: {}", file.display()))?;
            v["teacher"]["rounds"] = 0.into();
            v["teacher"]["threads"] = 0.into();
            Ok(v)
        };
        let before = read(&std::fs::read(&file).with_context(|| format!("--resume: reading {}", file.display()))?)?;
        anyhow::ensure!(
            before == read(serde_json::to_string(&config)?.as_bytes())?,
            "--resume: {} was written with other settings; give the same ones (only --rounds and --threads may change)",
            file.display()
        );
    } else {
        anyhow::ensure!(!labels_dir.exists(), "{} holds the labels of an earlier run: continue it with --resume, or give another --out", labels_dir.display());
    }
    atomic::write_bytes(&run.config(), serde_json::to_string_pretty(&config)?.as_bytes())?;
    let store = LabelStore::open(&labels_dir)?;
    tch::set_num_threads(1);
    let (sac, rounds) = imitate(&sc, sac_cfg, &cfg, a.seed, Some(&store), |r| {
        let labelling = format!("labelling {:.1} s{}", r.label_s, if r.stored { " (read back)" } else { "" });
        eprintln!(
            "round {}: {} labels ({} unlabelled), {} unsafe hours executed; fit MSE {:.4}; {labelling}, fitting {:.1} s",
            r.round, r.labels, r.unlabelled, r.unsafe_executed, r.fit_mse, r.fit_s
        )
    })?;
    sac.save_policy(run.policy().dir())?;
    atomic::write_bytes(&a.out.join("rounds.json"), serde_json::to_string_pretty(&rounds)?.as_bytes())?;
    println!("{}: the taught policy is in {}", sc.name, run.policy().dir().display());
    Ok(())
}
