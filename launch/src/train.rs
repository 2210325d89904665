//! `sa2co train`: training in one process or through the four (`--cosim`), with a progress bar and a run folder.

use crate::cosim;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sa2co_agent::train::SecurityConfig;
use sa2co_agent::train::{CsacConfig, EpisodeMetrics, FineTune, TrainConfig};
use sa2co_core::GuardConfig;
use sa2co_learn::trainer::Trainer;
use sa2co_sim::Scenario;
use sa2co_study::eval::Row;
use sa2co_study::sac_flags::LearnerArgs;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args)]
pub struct TrainArgs {
    #[arg(long)]
    scenario: PathBuf,
    /// sa2co, acpf-sac, sac or csac (uncontrolled and optimization learn nothing: `sa2co eval` scores them).
    #[arg(long, default_value = "sa2co")]
    algo: Row,
    /// Episodes of the 480-hour training period (Table II: 300).
    #[arg(long, default_value_t = 300)]
    episodes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run folder (default `runs/<scenario>-<algo>-s<seed>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Episodes between checkpoints.
    #[arg(long, default_value_t = 10)]
    checkpoint_every: usize,
    #[command(flatten)]
    learner: LearnerArgs,
    /// libtorch threads (one is as fast as two for this size, and leaves a core free).
    #[arg(long, default_value_t = 1)]
    threads: i32,
    /// Train through the four processes (sim, agent, guard, solver over iceoryx2, as `sa2co run`
    /// runs them) instead of function calls; the same run folder, the same results.
    #[arg(long)]
    cosim: bool,
    /// CSAC: the constraint's budget, buses outside the limits summed over an episode.
    #[arg(long, default_value_t = CsacConfig::default().cost_limit)]
    cost_limit: f64,
    /// CSAC: the multiplier's step per unit of episode cost over the budget.
    #[arg(long, default_value_t = CsacConfig::default().lambda_lr)]
    lambda_lr: f64,
    /// Start from a taught actor (the run folder of `sa2co teach`, or its policy/): SAC improves
    /// on it, its actor's loss pulled towards the taught actor's action (TD3+BC-style).
    #[arg(long, value_name = "DIR")]
    from_taught: Option<PathBuf>,
    /// With --from-taught: updates of the critics alone before the actor moves.
    #[arg(long, default_value_t = 2000, requires = "from_taught")]
    critic_updates: u64,
    /// With --from-taught: the pull's weight, relative to the batch's mean |Q| (TD3+BC's 1/α).
    #[arg(long, default_value_t = 0.4, requires = "from_taught")]
    pull: f64,
    /// With --from-taught: the pull at the end of the run, as a fraction of --pull (linear decay).
    #[arg(long, default_value_t = 0.25, requires = "from_taught")]
    pull_final: f64,
}

pub fn train(a: TrainArgs) -> Result<()> {
    let Row::Rl(algo) = a.algo else { anyhow::bail!("--algo {}: nothing to train; `sa2co eval --algo {}` scores it", a.algo, a.algo) };
    anyhow::ensure!(a.episodes > 0 && a.checkpoint_every > 0, "--episodes and --checkpoint-every must be positive");
    anyhow::ensure!(!a.cosim || !algo.unguarded(), "--cosim trains the guarded algorithms (sa2co, acpf-sac); SAC and CSAC have no guard to run as a process");
    anyhow::ensure!(a.cost_limit >= 0.0 && a.lambda_lr >= 0.0, "--cost-limit and --lambda-lr must be non-negative");
    anyhow::ensure!(a.pull >= 0.0 && (0.0..=1.0).contains(&a.pull_final), "--pull must be non-negative and --pull-final within [0, 1]");
    let fine_tune = a.from_taught.as_ref().map(|dir| {
        // A taught run's folder holds its policy in policy/.
        let policy = sa2co_store::RunFolder::new(dir).policy().dir().to_owned();
        let policy = if policy.is_dir() { policy } else { dir.clone() };
        FineTune { policy, critic_updates: a.critic_updates, pull: a.pull, pull_final: a.pull_final }
    });
    tch::set_num_threads(a.threads);
    let sc = Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let algo_name = a.algo.to_string();
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}-s{}", sc.name, algo_name, a.seed)));
    let mut cfg = TrainConfig {
        scenario: a.scenario.clone(),
        algo,
        episodes: a.episodes,
        seed: a.seed,
        checkpoint_every: a.checkpoint_every,
        sac: a.learner.sac(sa2co_sim::Env::new(&sc, sa2co_sim::PeriodName::Train)?.layout(), sc.tariff.grid_price_gbp_per_mwh)?,
        security: SecurityConfig::default(),
        csac: CsacConfig { cost_limit: a.cost_limit, lambda_lr: a.lambda_lr, ..CsacConfig::default() },
        fine_tune,
    };
    if a.resume {
        // The run's own settings; only the number of episodes may grow.
        cfg = TrainConfig { episodes: a.episodes, ..TrainConfig::load(&out)? };
    }
    let hours = sa2co_sim::Env::new(&sc, sa2co_sim::PeriodName::Train)?.hours() as f64;
    let bar = ProgressBar::new(a.episodes as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} ep  {msg}  [{elapsed_precise} < {eta_precise}]")?);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    let on_episode = |m: &EpisodeMetrics| {
        bar.set_position(m.episode as u64);
        bar.set_message(format!(
            "reward {:.1}  cost {:.1} £/day  override {:.1}%  unsafe exec {}  guard {}  {:.0} steps/s",
            m.reward,
            m.cost_per_day,
            100.0 * m.overrides as f64 / hours,
            m.unsafe_executed,
            match (m.guard_frozen, m.guard_rmse) {
                (true, Some(r)) => format!("frozen {r:.1e}"),
                (false, Some(r)) => format!("rmse {r:.1e}"),
                _ => "-".into(),
            },
            m.steps_per_s
        ));
        if stop.load(Ordering::SeqCst) {
            bar.println("Ctrl-C: checkpointed after this episode; continue with --resume");
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    if a.cosim {
        cosim::learn::train(&cfg, &sc, &out, a.resume, on_episode)?;
    } else {
        let mut t = Trainer::new(&sc, cfg.clone(), &out, a.resume)?;
        bar.set_position(t.episodes_done() as u64);
        t.run(on_episode)?;
    }
    bar.finish();
    // What the run trained under, and what its policy is evaluated and run with by default.
    let (training, deployment) = (cfg.training_guard(&out), GuardConfig::default());
    println!("guard while training: {} (as the paper trains {}); in deployment: {}", training.describe(), cfg.algo, deployment.describe());
    let guard = serde_json::json!({ "training": training, "deployment": deployment });
    sa2co_store::atomic::write_bytes(&sa2co_store::RunFolder::new(&out).guard(), serde_json::to_string_pretty(&guard)?.as_bytes())?;
    println!("run folder: {} (metrics.csv, guard.json, policy/, security/, checkpoint/)", out.display());
    Ok(())
}
