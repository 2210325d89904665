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
use crate::sac::Sac;
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sa2co_agent::train::{latest_checkpoint, read_metrics, swap_in_checkpoint, write_metrics, CsacConfig, EpisodeMetrics, FineTune, Progress, SacConfig, TrainConfig, UpdateStats};
use sa2co_agent::{guarded_step, power_to_action};
use sa2co_core::Algo;
use sa2co_guard::assess::{restore_assessor, save_assessor};
use sa2co_guard::{Assessor, Guard, LocalSolver, Transition};
use sa2co_sim::{PeriodName, Scenario};
use sa2co_store::{atomic, Checkpoint, RunFolder};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    fine_tune: Option<FineTune>,
}

impl Learner {
    /// Initial weights come from libtorch's generator, seeded here from `seed` alone, or the
    /// actor from a taught one (`fine_tune`). `csac`: learn r − λ·c with a multiplier (CSAC),
    /// else the reward alone.
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, seed: u64, total_steps: u64, csac: Option<CsacConfig>, fine_tune: Option<&FineTune>) -> Result<Self> {
        tch::manual_seed(seed as i64);
        let mut sac = Sac::new(obs_dim, act_dim, cfg)?;
        if let Some(f) = fine_tune {
            sac.start_from(&f.policy).with_context(|| format!("starting from the taught actor in {}", f.policy.display()))?;
        }
        Ok(Learner {
            sac,
            replay: PrioritizedReplay::new(cfg.buffer, obs_dim, act_dim, cfg.per_alpha),
            cfg,
            seed,
            rng: ChaCha8Rng::seed_from_u64(seed),
            env_steps: 0,
            total_steps,
            batch: Batch::default(),
            last: UpdateStats::default(),
            lagrange: csac.map(|cfg| Lagrange { cfg, lambda: cfg.lambda_init, episode_cost: 0.0, episode_steps: 0 }),
            fine_tune: fine_tune.cloned(),
        })
    }

    /// Reseeds libtorch (the policy's draws) and the sampler from (seed, episode).
    pub fn begin_episode(&mut self, episode: u64) {
        tch::manual_seed((self.seed.wrapping_mul(10_007) + episode) as i64);
        self.rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_mul(1_000_003).wrapping_add(episode));
    }

    /// An exploring action in [−1, 1]^K for a raw observation (uniform during the warm-up; a
    /// taught actor explores from the start, with its normalisation fixed).
    pub fn propose(&mut self, obs: &[f64]) -> Vec<f64> {
        let taught = self.fine_tune.is_some();
        if !taught {
            self.sac.norm.update(obs);
        }
        if (self.env_steps as usize) < self.cfg.warmup && !taught {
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
            if let Some(f) = &self.fine_tune {
                self.sac.moves_actor = self.sac.updates >= f.critic_updates;
                self.sac.pull = f.pull_at(frac);
            }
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
        if let Some(f) = &self.fine_tune {
            self.sac.set_reference(&f.policy).with_context(|| format!("the taught actor in {}", f.policy.display()))?;
        }
        self.replay = PrioritizedReplay::load(&ck.replay())?;
        self.env_steps = progress.env_steps;
        if let Some(l) = &mut self.lagrange {
            l.lambda = progress.lambda.with_context(|| format!("{}: a CSAC checkpoint without its multiplier", ck.dir().display()))?;
            (l.episode_cost, l.episode_steps) = (0.0, 0);
        }
        Ok(())
    }
}

/// What judges proposals while `cfg`'s algorithm trains; SA2CO's network freezes into `out/security/`.
pub fn training_assessor(cfg: &TrainConfig, sc: &Scenario, out: &Path) -> Result<Assessor> {
    Ok(match cfg.algo {
        Algo::Sa2co => Assessor::Learning(Box::new(Learning::new(sc, cfg.security, RunFolder::new(out).security().dir(), cfg.seed)?)),
        Algo::AcpfSac | Algo::Sac | Algo::Csac => Assessor::Exact,
    })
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
        let guard = Guard::new(sc, PeriodName::Train, training_assessor(&cfg, sc, out)?, g.mode)?;
        let opt = LocalSolver::with_fallback(sc, g.fallback).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
        let csac = (cfg.algo == Algo::Csac).then_some(cfg.csac);
        let learner = Learner::new(obs_dim, act_dim, cfg.sac, cfg.seed, total_steps, csac, cfg.fine_tune.as_ref())?;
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
            if e.is_multiple_of(self.cfg.checkpoint_every) || e == self.cfg.episodes || flow.is_break() {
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
        let mut l = Learner::new(2, 1, cfg, 0, 100, Some(csac), None).unwrap();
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
        let mut sac = Learner::new(2, 1, cfg, 0, 100, None, None).unwrap();
        episode(&mut sac, &[3.0, 0.0, 4.0]);
        assert_eq!(sac.lambda(), 0.0);
    }
}
