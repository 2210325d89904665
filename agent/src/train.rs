//! What a training run is set up with and what it records: the algorithms' settings
//! (`config.json`), `metrics.csv`, and the progress written with each checkpoint. Deployment
//! and the study read these without libtorch; the learning itself is `sa2co-learn`'s (its trainer).

use anyhow::{Context, Result};
pub use sa2co_core::Algo;
use sa2co_core::{AssessorConfig, GuardConfig, Reason, Reserve, Source};
use sa2co_store::{atomic, Checkpoint, RunFolder};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub scenario: PathBuf,
    pub algo: Algo,
    pub episodes: usize,
    pub seed: u64,
    pub checkpoint_every: usize,
    pub sac: SacConfig,
    pub security: SecurityConfig,
    /// CSAC's constraint and multiplier (kept for every algorithm, used by CSAC alone).
    #[serde(default)]
    pub csac: CsacConfig,
    /// Starting from a taught actor instead of a random one (`sa2co train --from-taught`).
    #[serde(default)]
    pub fine_tune: Option<FineTune>,
}

/// SAC improving on an actor that imitated MPC (`sa2co teach`). The actor and its observation
/// normalisation start as the taught ones, the normalisation stays fixed (the actor was fitted
/// on it), the critics learn alone for `critic_updates` updates while the taught actor explores,
/// and then the actor's loss keeps a pull towards the taught actor's action, TD3+BC-style
/// (Fujimoto and Gu 2021): weight `pull` relative to the batch's mean |Q|, decayed linearly over
/// the run to `pull × pull_final`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTune {
    /// The taught run's policy folder.
    pub policy: PathBuf,
    pub critic_updates: u64,
    pub pull: f64,
    pub pull_final: f64,
}

impl FineTune {
    /// The pull after `frac` of the run's steps (0 while only the critics learn).
    pub fn pull_at(&self, frac: f64) -> f64 {
        self.pull * (1.0 - (1.0 - self.pull_final) * frac.clamp(0.0, 1.0))
    }
}

/// CSAC's constraint: the expected constraint cost of an episode, Σ_t c_t over its 480 hours with
/// c_t the buses outside the limits, at most `cost_limit`. After each episode the policy acted in
/// (not the uniform-random warm-up, whose violations say nothing of the policy)
/// λ ← max(0, λ + `lambda_lr` × (episode cost − `cost_limit`)). λ starts at `lambda_init`, the
/// per-bus penalty SAC and SA2CO use (eq. 14's δ), so CSAC begins as SAC does and differs only in
/// that its price of a violation adapts. The limit is a small budget rather than zero, since with
/// zero λ can only rise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CsacConfig {
    pub cost_limit: f64,
    pub lambda_lr: f64,
    pub lambda_init: f64,
}

impl Default for CsacConfig {
    fn default() -> Self {
        CsacConfig { cost_limit: 2.0, lambda_lr: 0.02, lambda_init: 1.0 }
    }
}

impl TrainConfig {
    /// `config.json` of a run folder.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = RunFolder::new(dir).config();
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// The guard this algorithm trains under, as the paper trains it (Algorithm 1): SA2CO's
    /// network (learning, then frozen into `out/security/`) or the exact power flow, in the
    /// algorithm's training mode, with the cost fallback. `sa2co-learn`'s `training_assessor` makes it.
    pub fn training_guard(&self, out: &Path) -> GuardConfig {
        let assessor = match self.algo {
            Algo::Sa2co => AssessorConfig::Network { dir: RunFolder::new(out).security().dir().to_owned() },
            Algo::AcpfSac | Algo::Sac | Algo::Csac => AssessorConfig::Exact,
        };
        GuardConfig { assessor, mode: self.algo.training_mode(), fallback: self.algo.training_fallback(), reserve: Reserve::Off }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SacConfig {
    pub hidden: i64,
    pub gamma: f64,
    pub lr_actor: f64,
    pub lr_critic: f64,
    pub tau: f64,
    pub batch: usize,
    pub buffer: usize,
    /// Decoupled weight decay (AdamW) on actor and critics.
    pub weight_decay: f64,
    /// PER exponent α and the initial IS exponent β (annealed to 1 over training).
    pub per_alpha: f64,
    pub per_beta0: f64,
    /// Uniform-random steps before the first update.
    pub warmup: usize,
    /// The critics learn `reward_scale` × eq. 14's reward. With C_W = 100 GBP an hour's cost
    /// signal is about 0.05, small beside the entropy bonus the temperature starts from: scaling
    /// it is the usual remedy (Haarnoja et al. 2018, §5). 1 is the paper's setting.
    #[serde(default = "one")]
    pub reward_scale: f64,
    /// The entropy temperature α before its first update (the paper's setting: 1).
    #[serde(default = "one")]
    pub alpha_init: f64,
    /// Where the look-ahead prices start in the observation, when the networks see them relative
    /// to their own window ([`crate::features::ObsNorm`]); `None`: as they are (the paper).
    #[serde(default)]
    pub relative_prices: Option<usize>,
    /// With `relative_prices`: the grid tariff C_r (£/MWh), when the networks see the window as
    /// effective prices against its mean rather than as z-scores ([`crate::features::ObsNorm`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_prices: Option<f64>,
}

/// Configurations written before a setting existed held its paper value.
fn one() -> f64 {
    1.0
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: 512,
            gamma: 0.99,
            lr_actor: 2e-4,
            lr_critic: 2e-4,
            tau: 1e-2,
            batch: 64,
            buffer: 200_000,
            weight_decay: 1e-2,
            per_alpha: 0.6,
            per_beta0: 0.4,
            warmup: 1_000,
            reward_scale: 1.0,
            alpha_init: 1.0,
            relative_prices: None,
            effective_prices: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SecurityConfig {
    pub hidden: i64,
    pub lr: f64,
    pub batch: usize,
    pub freeze_rmse_pu: f64,
    /// Samples before the first update (the input scaler is fitted on them).
    pub warmup: usize,
    /// Updates averaged for the running training RMSE.
    pub window: usize,
    pub buffer: usize,
}

impl Default for SecurityConfig {
    fn default() -> Self {
        SecurityConfig { hidden: 128, lr: 2e-4, batch: 64, freeze_rmse_pu: 1e-3, warmup: 512, window: 480, buffer: 100_000 }
    }
}

/// What one update reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    pub entropy: f64,
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub episode: usize,
    pub reward: f64,
    pub cost_per_day: f64,
    /// Proposals the assessor judged unsafe (none for SAC and CSAC, which nothing assesses:
    /// their unsafe proposals are their unsafe executed commands).
    pub unsafe_proposals: usize,
    /// Steps executed with the optimiser's command.
    pub overrides: usize,
    pub holds: usize,
    /// Steps where the optimiser found no command inside the limits.
    pub infeasible: usize,
    /// Executed commands that put a bus outside the limits, by the exact power flow.
    pub unsafe_executed: usize,
    /// Running RMSE of the security network (p.u.); empty before it trains.
    pub guard_rmse: Option<f64>,
    pub guard_frozen: bool,
    pub alpha: f64,
    pub critic_loss: f64,
    pub steps_per_s: f64,
    pub wall_s: f64,
    /// CSAC's multiplier after the episode (0 for the other algorithms).
    #[serde(default)]
    pub lambda: f64,
}

impl EpisodeMetrics {
    pub fn new(episode: usize) -> Self {
        EpisodeMetrics {
            episode,
            reward: 0.0,
            cost_per_day: 0.0,
            unsafe_proposals: 0,
            overrides: 0,
            holds: 0,
            infeasible: 0,
            unsafe_executed: 0,
            guard_rmse: None,
            guard_frozen: false,
            alpha: 0.0,
            critic_loss: 0.0,
            steps_per_s: 0.0,
            wall_s: 0.0,
            lambda: 0.0,
        }
    }

    /// Counts one executed step: its reward, cost, and where its command came from.
    pub fn record(&mut self, reward: f64, cost_gbp: f64, reason: Reason, source: Source, hold_reason: Reason, violations: usize) {
        self.reward += reward;
        self.cost_per_day += cost_gbp;
        // Unguarded commands are not assessed (`Reason::None`): their unsafe ones count as executed.
        self.unsafe_proposals += usize::from(!matches!(reason, Reason::Safe | Reason::None));
        match source {
            Source::Agent => {}
            Source::Optimiser => self.overrides += 1,
            Source::Hold | Source::LeastViolation => {
                self.holds += 1;
                self.infeasible += usize::from(hold_reason == Reason::SolverInfeasible);
            }
        }
        self.unsafe_executed += usize::from(violations > 0);
    }

    /// Closes the episode: the summed cost becomes £/day; the security network's (RMSE, frozen),
    /// the learner's last update and the timing.
    pub fn finish(&mut self, hours: usize, security: (Option<f64>, bool), last: &UpdateStats, wall_s: f64) {
        self.cost_per_day /= hours as f64 / 24.0;
        (self.guard_rmse, self.guard_frozen) = security;
        self.alpha = last.alpha;
        self.critic_loss = last.critic_loss;
        self.wall_s = wall_s;
        self.steps_per_s = hours as f64 / wall_s;
    }
}

/// Where training stands, written with every checkpoint.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Progress {
    pub episodes_done: usize,
    pub env_steps: u64,
    /// CSAC's multiplier at the checkpoint.
    #[serde(default)]
    pub lambda: Option<f64>,
}

/// Writes a checkpoint through `write`, with the run's progress, and swaps it in whole
/// ([`RunFolder::swap_in_checkpoint`]).
pub fn swap_in_checkpoint(out: &Path, progress: &Progress, write: impl FnOnce(&Checkpoint) -> Result<()>) -> Result<()> {
    RunFolder::new(out).swap_in_checkpoint(|ck| {
        write(ck)?;
        atomic::write_bytes(&ck.progress(), serde_json::to_string_pretty(progress)?.as_bytes())?;
        Ok(())
    })
}

/// The checkpoint to resume from and its progress.
pub fn latest_checkpoint(out: &Path) -> Result<(Checkpoint, Progress)> {
    let ck = RunFolder::new(out).latest_checkpoint()?;
    let path = ck.progress();
    let progress = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("no checkpoint: {}", path.display()))?)?;
    Ok((ck, progress))
}

/// `metrics.csv`, written whole and atomically.
pub fn write_metrics(out: &Path, metrics: &[EpisodeMetrics]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for m in metrics {
        w.serialize(m)?;
    }
    atomic::write_bytes(&RunFolder::new(out).metrics(), &w.into_inner()?)?;
    Ok(())
}

/// The first `episodes` rows of a run's `metrics.csv`.
pub fn read_metrics(out: &Path, episodes: usize) -> Result<Vec<EpisodeMetrics>> {
    let path = RunFolder::new(out).metrics();
    let mut rdr = csv::Reader::from_path(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut m = rdr.deserialize().collect::<Result<Vec<EpisodeMetrics>, _>>().with_context(|| format!("parsing {}", path.display()))?;
    m.truncate(episodes);
    Ok(m)
}
