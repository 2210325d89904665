//! Training (Algorithm 1 for SA2CO, and the SAC, ACPF-SAC and CSAC baselines), in one process here.
//!
//! Each step: the agent proposes; the assessor judges (SA2CO: the exact AC power flow while the
//! security network trains, the network once it is frozen; ACPF-SAC: always the exact power
//! flow; SAC and CSAC: nothing); an unsafe proposal is replaced by the optimiser's command (or
//! the hold command); the grid executes; every executed command is checked by the exact power flow.
//!
//! CSAC treats the voltage limits as a constraint instead of a fixed penalty (a constrained MDP,
//! SAC-Lagrangian): its reward is eq. 14's cost term alone, its constraint cost c_t the number of
//! buses the executed command puts outside the limits (the exact power flow), and the critics learn
//! r − λ·c with a multiplier λ raised by dual ascent on each episode's measured cost ([`CsacConfig`]).
//!
//! What the replay stores: the agent's own proposal `a_t` (not the executed command), with
//! the reward of eq. 14 for the executed command's cost ([`sa2co_sim::Env::reward`], measured
//! from the idle feeder's cost when the scenario says so), where δ_t = penalty × the number of buses
//! the *proposal* puts outside the limits, as judged by the assessor in use (exact count from the
//! power flow; from the network, the high-risk buses predicted within the margin of a limit).
//! If δ counted only the executed command, which the guard has already made safe, the agent
//! would never learn that its proposal was unsafe. Plain SAC, unguarded, is penalised for the
//! violations of what it executed, which is its proposal.
//!
//! The agent's side is a [`Learner`], the assessor's an [`Assessor`] (for SA2CO the
//! [`Learning`] one): the co-simulation (`sa2co train --cosim`) runs the same two in the agent
//! and guard processes, with the same seeds, so both give the same run.
//!
//! Every episode reseeds libtorch and the samplers from (seed, episode), and checkpoints are
//! taken at episode ends with the whole training state, so `--resume` repeats an uninterrupted
//! run exactly.

use crate::learning::Learning;
use crate::replay::{Batch, PrioritizedReplay};
use crate::sac::{Sac, SacConfig, UpdateStats};
use crate::security::SecurityConfig;
use crate::{action_to_power, power_to_action};
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
pub use sa2co_core::Algo;
use sa2co_core::{AssessorConfig, Fallback, GuardConfig, Reason, Source};
use sa2co_guard::assess::{restore_assessor, save_assessor};
use sa2co_guard::{Assessor, Guard, LocalSolver, Transition};
use sa2co_sim::{PeriodName, Scenario};
use sa2co_store::{atomic, Checkpoint, RunFolder};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// algorithm's training mode, with the cost fallback. [`assessor`](Self::assessor) makes it.
    pub fn training_guard(&self, out: &Path) -> GuardConfig {
        let assessor = match self.algo {
            Algo::Sa2co => AssessorConfig::Network { dir: RunFolder::new(out).security().dir().to_owned() },
            Algo::AcpfSac | Algo::Sac | Algo::Csac => AssessorConfig::Exact,
        };
        GuardConfig { assessor, mode: self.algo.training_mode(), fallback: Fallback::Cost }
    }

    /// What judges proposals while this algorithm trains; SA2CO's network freezes into `out/security/`.
    pub fn assessor(&self, sc: &Scenario, out: &Path) -> Result<Assessor> {
        Ok(match self.algo {
            Algo::Sa2co => Assessor::Learning(Box::new(Learning::new(sc, self.security, RunFolder::new(out).security().dir(), self.seed)?)),
            Algo::AcpfSac | Algo::Sac | Algo::Csac => Assessor::Exact,
        })
    }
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

/// CSAC's multiplier and the constraint cost of the episode under way.
#[derive(Debug, Clone, Copy)]
struct Lagrange {
    cfg: CsacConfig,
    lambda: f64,
    episode_cost: f64,
    episode_steps: u64,
}

/// The agent's side of training: SAC, its replay, and its random streams.
pub struct Learner {
    pub sac: Sac,
    replay: PrioritizedReplay,
    cfg: SacConfig,
    seed: u64,
    rng: ChaCha8Rng,
    pub env_steps: u64,
    total_steps: u64,
    batch: Batch,
    pub last: UpdateStats,
    lagrange: Option<Lagrange>,
}

impl Learner {
    /// Initial weights come from libtorch's generator, seeded here from `seed` alone. `csac`:
    /// learn r − λ·c with a multiplier (CSAC), else the reward alone.
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, seed: u64, total_steps: u64, csac: Option<CsacConfig>) -> Result<Self> {
        tch::manual_seed(seed as i64);
        Ok(Learner {
            sac: Sac::new(obs_dim, act_dim, cfg)?,
            replay: PrioritizedReplay::new(cfg.buffer, obs_dim, act_dim, cfg.per_alpha),
            cfg,
            seed,
            rng: ChaCha8Rng::seed_from_u64(seed),
            env_steps: 0,
            total_steps,
            batch: Batch::default(),
            last: UpdateStats::default(),
            lagrange: csac.map(|cfg| Lagrange { cfg, lambda: cfg.lambda_init, episode_cost: 0.0, episode_steps: 0 }),
        })
    }

    /// Reseeds libtorch (the policy's draws) and the sampler from (seed, episode).
    pub fn begin_episode(&mut self, episode: u64) {
        tch::manual_seed((self.seed.wrapping_mul(10_007) + episode) as i64);
        self.rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_mul(1_000_003).wrapping_add(episode));
    }

    /// An exploring action in [−1, 1]^K for a raw observation (uniform during the warm-up).
    pub fn propose(&mut self, obs: &[f64]) -> Vec<f64> {
        self.sac.norm.update(obs);
        if (self.env_steps as usize) < self.cfg.warmup {
            (0..self.sac.act_dim).map(|_| self.rng.gen_range(-1.0..1.0)).collect()
        } else {
            self.sac.act(obs, false)
        }
    }

    /// What the replay stores for a guarded step: the proposal itself, so the agent learns what
    /// its own action did; a non-finite proposal as the executed command instead.
    pub fn stored_action(a: &[f64], executed: &[f64], bounds: &[(f64, f64)]) -> Vec<f64> {
        a.iter().zip(executed).zip(bounds).map(|((&x, &pe), &(lo, hi))| if x.is_finite() { x } else { power_to_action(pe, lo, hi) }).collect()
    }

    /// Stores a transition (with its constraint cost, 0 but for CSAC) and takes one SAC update
    /// once the replay holds enough; the end of an episode moves CSAC's multiplier.
    pub fn learn(&mut self, obs: &[f64], action: &[f64], reward: f64, cost: f64, next_obs: &[f64], done: bool) {
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        self.replay.push(&f(obs), &f(action), reward as f32, cost as f32, &f(next_obs), done);
        self.env_steps += 1;
        if self.replay.len() >= self.cfg.warmup.max(self.cfg.batch) {
            let frac = self.env_steps as f64 / self.total_steps as f64;
            let beta = self.cfg.per_beta0 + (1.0 - self.cfg.per_beta0) * frac.min(1.0);
            let penalty = self.lambda();
            self.last = self.sac.train_step(&mut self.replay, beta, penalty, &mut self.rng, &mut self.batch);
        }
        if let Some(l) = &mut self.lagrange {
            l.episode_cost += cost;
            l.episode_steps += 1;
            if done {
                if self.env_steps - l.episode_steps >= self.cfg.warmup as u64 {
                    l.lambda = (l.lambda + l.cfg.lambda_lr * (l.episode_cost - l.cfg.cost_limit)).max(0.0);
                }
                (l.episode_cost, l.episode_steps) = (0.0, 0);
            }
        }
    }

    /// CSAC's multiplier λ (0 for the other algorithms).
    pub fn lambda(&self) -> f64 {
        self.lagrange.map_or(0.0, |l| l.lambda)
    }

    /// The learner's part of a checkpoint.
    pub fn save(&self, ck: &Checkpoint) -> Result<()> {
        self.sac.save(ck.sac().dir())?;
        self.replay.save(&ck.replay())
    }

    /// Checkpoints are taken at episode ends, so CSAC's episode cost starts again from 0.
    pub fn restore(&mut self, ck: &Checkpoint, progress: &Progress) -> Result<()> {
        self.sac = Sac::load(ck.sac().dir())?;
        self.replay = PrioritizedReplay::load(&ck.replay())?;
        self.env_steps = progress.env_steps;
        if let Some(l) = &mut self.lagrange {
            l.lambda = progress.lambda.with_context(|| format!("{}: a CSAC checkpoint without its multiplier", ck.dir().display()))?;
            (l.episode_cost, l.episode_steps) = (0.0, 0);
        }
        Ok(())
    }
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

/// One step of a learner, after its action: the action `a` in [−1, 1]^K mapped onto the present
/// bounds ([`action_to_power`], into `p`), then [`Guard::step`]. [`Trainer`] and the Python
/// environment (`python/`) both step this way.
pub fn guarded_step(guard: &mut Guard, opt: &mut dyn sa2co_guard::Optimiser, a: &[f64], bounds: &[(f64, f64)], p: &mut Vec<f64>) -> Result<Transition> {
    p.clear();
    p.extend(a.iter().zip(bounds).map(|(&x, &(lo, hi))| action_to_power(x, lo, hi)));
    Ok(guard.step(Some(p), opt)?)
}

pub struct Trainer<'a> {
    pub cfg: TrainConfig,
    sc: &'a Scenario,
    out: PathBuf,
    learner: Learner,
    guard: Guard<'a>,
    opt: LocalSolver,
    episodes_done: usize,
    pub metrics: Vec<EpisodeMetrics>,
}

impl<'a> Trainer<'a> {
    /// A new run in `out`, or the continuation of the one there when `resume`.
    pub fn new(sc: &'a Scenario, cfg: TrainConfig, out: &Path, resume: bool) -> Result<Self> {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let env = sa2co_sim::Env::new(sc, PeriodName::Train)?;
        let (obs_dim, act_dim) = (env.layout().len(), sc.ess.len());
        let total_steps = (cfg.episodes * env.hours()) as u64;
        let g = cfg.training_guard(out);
        let guard = Guard::new(sc, PeriodName::Train, cfg.assessor(sc, out)?, g.mode)?;
        let opt = LocalSolver::with_fallback(sc, g.fallback).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
        let csac = (cfg.algo == Algo::Csac).then_some(cfg.csac);
        let learner = Learner::new(obs_dim, act_dim, cfg.sac, cfg.seed, total_steps, csac)?;
        let mut t = Trainer { learner, guard, opt, cfg, sc, out: out.to_owned(), episodes_done: 0, metrics: Vec::new() };
        if resume {
            t.restore().with_context(|| format!("resuming from {}", out.display()))?;
        } else {
            atomic::write_bytes(&RunFolder::new(out).config(), serde_json::to_string_pretty(&t.cfg)?.as_bytes())?;
        }
        Ok(t)
    }

    pub fn episodes_done(&self) -> usize {
        self.episodes_done
    }

    /// Trains until `cfg.episodes`, calling `on_episode` after each; `Break` checkpoints and
    /// stops there, so `--resume` goes on from that episode.
    pub fn run(&mut self, mut on_episode: impl FnMut(&EpisodeMetrics) -> ControlFlow<()>) -> Result<()> {
        while self.episodes_done < self.cfg.episodes {
            let m = self.episode()?;
            let flow = on_episode(&m);
            self.metrics.push(m);
            self.episodes_done += 1;
            write_metrics(&self.out, &self.metrics)?;
            let e = self.episodes_done;
            if e % self.cfg.checkpoint_every == 0 || e == self.cfg.episodes || flow.is_break() {
                let progress = Progress { episodes_done: e, env_steps: self.learner.env_steps, lambda: self.learner.lagrange.map(|l| l.lambda) };
                swap_in_checkpoint(&self.out, &progress, |ck| {
                    self.learner.save(ck)?;
                    save_assessor(self.guard.assessor(), ck)
                })?;
            }
            if flow.is_break() {
                return Ok(());
            }
        }
        self.learner.sac.save_policy(RunFolder::new(&self.out).policy().dir())?;
        if let Assessor::Learning(l) = self.guard.assessor() {
            if let Some(net) = l.freeze_unconverged(&self.sc.limits)? {
                eprintln!("the security network did not converge in {} episodes; frozen as it stands (held-out RMSE {:.1e} p.u.)", self.cfg.episodes, net.meta.rmse_pu);
            }
        }
        Ok(())
    }

    fn episode(&mut self) -> Result<EpisodeMetrics> {
        let e = self.episodes_done as u64;
        self.learner.begin_episode(e);
        if let Assessor::Learning(l) = self.guard.assessor_mut() {
            l.begin_episode(e);
        }
        self.guard.replica_mut().restart()?;
        let (mut obs, mut next_obs) = (Vec::new(), Vec::new());
        let mut p = vec![0.0; self.sc.ess.len()];
        let mut m = EpisodeMetrics::new(e as usize + 1);
        let t0 = Instant::now();
        while !self.guard.replica().env().done() {
            self.guard.replica().env().observe(&mut obs);
            let bounds = self.guard.replica().env().bounds();
            let a = self.learner.propose(&obs);
            let Transition { decision: d, outcome: r, reward, .. } = guarded_step(&mut self.guard, &mut self.opt, &a, &bounds, &mut p)?;
            let env = self.guard.replica().env();
            m.record(reward, r.cost_gbp, d.reason, d.source, d.hold_reason, r.violations);
            env.observe(&mut next_obs);
            let stored = Learner::stored_action(&a, &d.p_ess_mw, &bounds);
            // CSAC learns from the cost term and its constraint; the rest from eq. 14.
            let (learned, cost) = match self.cfg.algo {
                Algo::Csac => (env.reward(r.hour, r.cost_gbp, 0), r.violations as f64),
                _ => (reward, 0.0),
            };
            self.learner.learn(&obs, &stored, learned, cost, &next_obs, r.done);
        }
        m.finish(self.guard.replica().env().hours(), self.guard.assessor().security_state(), &self.learner.last, t0.elapsed().as_secs_f64());
        m.lambda = self.learner.lambda();
        Ok(m)
    }

    fn restore(&mut self) -> Result<()> {
        let (ck, progress) = latest_checkpoint(&self.out)?;
        self.episodes_done = progress.episodes_done;
        self.learner.restore(&ck, &progress)?;
        restore_assessor(self.guard.assessor_mut(), self.sc, &RunFolder::new(&self.out), &ck)?;
        self.metrics = read_metrics(&self.out, progress.episodes_done)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The multiplier follows dual ascent on the episode's summed constraint cost, clipped at 0,
    /// stays put through the warm-up, and only CSAC's learner has one.
    #[test]
    fn lagrange_multiplier_follows_dual_ascent() {
        let _g = crate::TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
        let cfg = SacConfig { hidden: 8, warmup: 3, buffer: 100, ..SacConfig::default() };
        let csac = CsacConfig { cost_limit: 2.0, lambda_lr: 0.1, lambda_init: 1.0 };
        let mut l = Learner::new(2, 1, cfg, 0, 100, Some(csac)).unwrap();
        let episode = |l: &mut Learner, costs: &[f64]| {
            for (t, &c) in costs.iter().enumerate() {
                l.learn(&[0.0, 1.0], &[0.5], -1.0, c, &[1.0, 0.0], t + 1 == costs.len());
            }
        };
        episode(&mut l, &[9.0, 9.0, 9.0]);
        assert_eq!(l.lambda(), 1.0, "the warm-up episode does not move λ");
        episode(&mut l, &[3.0, 0.0, 4.0]);
        assert!((l.lambda() - (1.0 + 0.1 * (7.0 - 2.0))).abs() < 1e-12, "λ {}", l.lambda());
        episode(&mut l, &[0.0, 0.0, 1.0]);
        assert!((l.lambda() - (1.5 + 0.1 * (1.0 - 2.0))).abs() < 1e-12, "λ {}", l.lambda());
        for _ in 0..20 {
            episode(&mut l, &[0.0; 3]);
        }
        assert_eq!(l.lambda(), 0.0, "λ never goes below zero");
        let mut sac = Learner::new(2, 1, cfg, 0, 100, None).unwrap();
        episode(&mut sac, &[3.0, 0.0, 4.0]);
        assert_eq!(sac.lambda(), 0.0);
    }
}
