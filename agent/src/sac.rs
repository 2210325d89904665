//! Soft Actor-Critic (Haarnoja et al. 2018) with twin critics, target networks, automatic
//! entropy temperature and a tanh-squashed Gaussian actor; prioritised replay supplies the
//! batches and receives the new TD errors. Hyper-parameters default to the paper's Table II.
//!
//! Observations are normalised by running mean and variance (updated by the training loop,
//! stored in checkpoints); actions live in [−1, 1]^K and are mapped onto ESS powers by
//! [`crate::action_to_power`].

use crate::optim::AdamW;
use crate::replay::{Batch, PrioritizedReplay};
use crate::sac_backward::{Hand, Inputs};
use sa2co_nn::mlp::Mlp;
use sa2co_store::{atomic, PolicyFolder};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{nn, nn::Module, Device, Kind, Tensor};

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
    /// to their own window ([`ObsNorm`]); `None`: as they are (the paper).
    #[serde(default)]
    pub relative_prices: Option<usize>,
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
        }
    }
}

/// What the networks see of an observation: running mean and variance (Welford), so inputs reach
/// them near unit scale, after, when `relative_prices` says where they start, the look-ahead
/// prices as z-scores within their own window, (C_e(t+h) − mean) / (std + 1 £/MWh). That is what
/// a price rule looks at, and it does not move when a whole season's prices are higher or lower
/// than the training days' (the test period's are). One place for both, so training, the
/// replay's batches and the deployed actor see the same inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    #[serde(default)]
    pub relative_prices: Option<usize>,
}

impl ObsNorm {
    pub fn new(dim: usize, relative_prices: Option<usize>) -> Self {
        ObsNorm { count: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim], relative_prices }
    }

    /// The observation with its prices made relative (a copy only when they are).
    fn features<'a>(&self, x: &'a [f64]) -> std::borrow::Cow<'a, [f64]> {
        let Some(at) = self.relative_prices else { return x.into() };
        let mut f = x.to_vec();
        let w = &mut f[at..at + sa2co_sim::scenario::PRICE_HORIZON];
        let n = w.len() as f64;
        let mean = w.iter().sum::<f64>() / n;
        let std = (w.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n).sqrt();
        for p in w.iter_mut() {
            *p = (*p - mean) / (std + 1.0);
        }
        f.into()
    }

    pub fn update(&mut self, x: &[f64]) {
        let x = self.features(x);
        self.count += 1.0;
        for ((m, s), &v) in self.mean.iter_mut().zip(&mut self.m2).zip(x.iter()) {
            let d = v - *m;
            *m += d / self.count;
            *s += d * (v - *m);
        }
    }

    /// Normalised copy, clipped to ±10 standard deviations; features that never varied pass through centred.
    pub fn apply(&self, x: &[f64], out: &mut Vec<f32>) {
        out.clear();
        let x = self.features(x);
        for ((&v, &m), &s) in x.iter().zip(&self.mean).zip(&self.m2) {
            let var = if self.count > 1.0 { s / (self.count - 1.0) } else { 0.0 };
            let sd = if var > 1e-12 { var.sqrt() } else { 1.0 };
            out.push((((v - m) / sd).clamp(-10.0, 10.0)) as f32);
        }
    }
}

const LOG_STD_MIN: f64 = crate::sac_backward::LOG_STD_MIN as f64;
const LOG_STD_MAX: f64 = crate::sac_backward::LOG_STD_MAX as f64;

fn mlp(p: nn::Path, input: i64, hidden: i64, output: i64) -> nn::Sequential {
    nn::seq()
        .add(nn::linear(&p / "l1", input, hidden, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::linear(&p / "l2", hidden, hidden, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::linear(&p / "l3", hidden, output, Default::default()))
}

/// What one update reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    pub entropy: f64,
}

pub struct Sac {
    pub cfg: SacConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    device: Device,
    actor_vs: nn::VarStore,
    actor: nn::Sequential,
    critic_vs: nn::VarStore,
    q1: nn::Sequential,
    q2: nn::Sequential,
    target_vs: nn::VarStore,
    q1_t: nn::Sequential,
    q2_t: nn::Sequential,
    alpha_vs: nn::VarStore,
    log_alpha: Tensor,
    actor_opt: AdamW,
    critic_opt: AdamW,
    alpha_opt: AdamW,
    target_entropy: f64,
    /// The hand-written update ([`crate::hand`]), on the CPU; `None`: autograd's.
    hand: Option<Hand>,
    pub norm: ObsNorm,
    pub updates: u64,
}

impl Sac {
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, device: Device) -> Result<Self, tch::TchError> {
        let (o, a, h) = (obs_dim as i64, act_dim as i64, cfg.hidden);
        let actor_vs = nn::VarStore::new(device);
        let actor = mlp(actor_vs.root() / "actor", o, h, 2 * a);
        let critic_vs = nn::VarStore::new(device);
        let q1 = mlp(critic_vs.root() / "q1", o + a, h, 1);
        let q2 = mlp(critic_vs.root() / "q2", o + a, h, 1);
        let mut target_vs = nn::VarStore::new(device);
        let q1_t = mlp(target_vs.root() / "q1", o + a, h, 1);
        let q2_t = mlp(target_vs.root() / "q2", o + a, h, 1);
        target_vs.copy(&critic_vs)?;
        target_vs.freeze();
        let alpha_vs = nn::VarStore::new(device);
        let log_alpha = alpha_vs.root().var("log_alpha", &[1], nn::Init::Const(cfg.alpha_init.ln()));
        let actor_opt = AdamW::new(&actor_vs, cfg.lr_actor, cfg.weight_decay);
        let critic_opt = AdamW::new(&critic_vs, cfg.lr_critic, cfg.weight_decay);
        let alpha_opt = AdamW::new(&alpha_vs, cfg.lr_actor, 0.0);
        let mut sac = Sac {
            cfg,
            obs_dim,
            act_dim,
            device,
            actor_vs,
            actor,
            critic_vs,
            q1,
            q2,
            target_vs,
            q1_t,
            q2_t,
            alpha_vs,
            log_alpha,
            actor_opt,
            critic_opt,
            alpha_opt,
            target_entropy: -(act_dim as f64),
            hand: None,
            norm: ObsNorm::new(obs_dim, cfg.relative_prices),
            updates: 0,
        };
        // SA2CO_SAC_AUTOGRAD=1: the reference update on the CPU too (to compare runs).
        sac.set_autograd(device != Device::Cpu || std::env::var_os("SA2CO_SAC_AUTOGRAD").is_some_and(|v| v == "1"));
        Ok(sac)
    }

    /// Chooses libtorch's autograd for the update (any device; the reference) or, on the CPU,
    /// the hand-written one ([`crate::hand`]), the default there.
    pub fn set_autograd(&mut self, on: bool) {
        let trainable = |vs: &nn::VarStore| vs.trainable_variables();
        if on || self.device != Device::Cpu {
            if self.hand.take().is_some() {
                // What the hand-written backward left: autograd accumulates onto it.
                for mut p in [&self.critic_vs, &self.actor_vs, &self.alpha_vs].into_iter().flat_map(trainable) {
                    p.zero_grad();
                }
            }
            return;
        }
        if self.hand.is_none() {
            // The hand-written backward writes into the gradients; a backward pass of zero makes
            // them (zeros, contiguous, libtorch's own) once.
            for p in [&self.critic_vs, &self.actor_vs, &self.alpha_vs].into_iter().flat_map(trainable) {
                if !p.grad().defined() {
                    (p.sum(Kind::Float) * 0.0).backward();
                }
            }
            self.hand = Some(Hand::new(&self.actor_vs.variables(), &self.critic_vs.variables(), &self.target_vs.variables(), &self.log_alpha));
        }
    }

    /// Squashed Gaussian draw: (action in [−1, 1], log-probability with the tanh correction).
    fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let out = self.actor.forward(obs);
        let parts = out.chunk(2, -1);
        let mean = &parts[0];
        let log_std = parts[1].clamp(LOG_STD_MIN, LOG_STD_MAX);
        let std = log_std.exp();
        let eps = mean.randn_like();
        let u = mean + &std * &eps;
        let a = u.tanh();
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let gauss: Tensor = eps.square() * -0.5 - &log_std - half_log_2pi;
        let squash: Tensor = (a.square() * -1.0 + 1.0 + 1e-6).log();
        let sum = |t: Tensor| t.sum_dim_intlist(-1, true, Kind::Float);
        let log_prob = sum(gauss) - sum(squash);
        (a, log_prob)
    }

    /// Action for a raw observation: a draw from the policy, or its mean when `deterministic`.
    pub fn act(&self, obs: &[f64], deterministic: bool) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.obs_dim);
        self.norm.apply(obs, &mut x);
        tch::no_grad(|| {
            let t = Tensor::from_slice(&x).to_device(self.device).unsqueeze(0);
            let a = if deterministic { self.actor.forward(&t).chunk(2, -1)[0].tanh() } else { self.sample(&t).0 };
            Vec::<f64>::try_from(a.squeeze_dim(0).to_kind(Kind::Double).to_device(Device::Cpu)).expect("actor output is a flat vector")
        })
    }

    /// The actor as a plain-Rust network (how deployment runs it, see [`sa2co_nn::mlp`]):
    /// its first `act_dim` outputs are the Gaussian's mean, whose tanh is the deterministic action.
    pub fn actor_mlp(&self) -> anyhow::Result<Mlp> {
        let mut named = Vec::new();
        for (name, t) in self.actor_vs.variables() {
            let shape = t.size().iter().map(|&d| d as usize).collect();
            let values = Vec::<f32>::try_from(t.to_device(Device::Cpu).to_kind(Kind::Float).flatten(0, -1))?;
            named.push((name, shape, values));
        }
        Mlp::from_tensors("actor.", 3, &named)
    }

    /// One step of behaviour cloning: the actor's mean action, tanh(μ(s)), towards `target` in
    /// [−1, 1] (rows of `act_dim`), mean squared error, for observations already normalised.
    pub fn imitate(&mut self, obs: &[f32], target: &[f32]) {
        let n = (target.len() / self.act_dim) as i64;
        let x = Tensor::from_slice(obs).to_device(self.device).view([n, self.obs_dim as i64]);
        let y = Tensor::from_slice(target).to_device(self.device).view([n, self.act_dim as i64]);
        for mut p in self.actor_vs.trainable_variables() {
            p.zero_grad();
        }
        let mean = self.actor.forward(&x).chunk(2, -1)[0].tanh();
        let loss = (mean - y).square().mean(Kind::Float);
        self.actor_opt.backward_step(&loss);
    }

    /// The mean squared error of [`imitate`](Self::imitate)'s loss over all of `obs`.
    pub fn imitation_mse(&self, obs: &[f32], target: &[f32]) -> f64 {
        let n = (target.len() / self.act_dim) as i64;
        tch::no_grad(|| {
            let x = Tensor::from_slice(obs).to_device(self.device).view([n, self.obs_dim as i64]);
            let y = Tensor::from_slice(target).to_device(self.device).view([n, self.act_dim as i64]);
            (self.actor.forward(&x).chunk(2, -1)[0].tanh() - y).square().mean(Kind::Float).double_value(&[])
        })
    }

    /// One gradient step on critics, actor and temperature from a prioritised batch (observations
    /// already normalised), on the reward r − λ·c (λ = `penalty`, 0 but for CSAC). Returns the
    /// per-item TD errors for the new priorities.
    pub fn update(&mut self, b: &Batch, penalty: f64) -> (UpdateStats, Vec<f32>) {
        let alpha = self.log_alpha.exp().detach();
        let (critic_loss, td) = self.critic_grads(b, penalty, &alpha);
        let hand = self.hand.is_some();
        if hand {
            // The targets follow the critics in the same pass (the actor's step does not use them).
            self.critic_opt.step_keep_grads_polyak(&self.target_vs.variables(), self.cfg.tau);
        } else {
            self.critic_opt.step();
        }
        let (actor_loss, entropy) = self.actor_grads(b, &alpha);
        let step = |opt: &mut AdamW| if hand { opt.step_keep_grads() } else { opt.step() };
        step(&mut self.actor_opt);
        step(&mut self.alpha_opt);
        if !hand {
            tch::no_grad(|| {
                let src = self.critic_vs.variables();
                for (name, mut dst) in self.target_vs.variables() {
                    let _ = dst.lerp_(&src[&name], self.cfg.tau);
                }
            });
        }
        self.updates += 1;
        (UpdateStats { critic_loss, actor_loss, alpha: alpha.double_value(&[0]), entropy }, td)
    }

    /// The critics' gradients (left in their `grad()`): the loss ½·(mean(w·(Q1 − y)²) +
    /// mean(w·(Q2 − y)²)), y = r + γ·(1 − done)·(min(Q1′, Q2′)(s′, a′) − α·log π(a′|s′)), a′ ~ π(s′).
    /// Returns the loss and the TD errors Q1 − y.
    fn critic_grads(&mut self, b: &Batch, penalty: f64, alpha: &Tensor) -> (f64, Vec<f32>) {
        let n = b.rew.len();
        if let Some(h) = &mut self.hand {
            let scale = self.cfg.reward_scale as f32;
            // As the tensor ops below round: (r − λ·c)·scale in f32.
            let rew: Vec<f32> = if penalty == 0.0 { b.rew.clone() } else { b.rew.iter().zip(&b.cost).map(|(&r, &c)| r - penalty as f32 * c).collect() };
            let rew: Vec<f32> = if scale == 1.0 { rew } else { rew.iter().map(|r| r * scale).collect() };
            let inputs = Inputs { obs: &b.obs, act: &b.act, next: &b.next_obs, rew: &rew, done: &b.done, w: &b.weight };
            return h.critic_grads(&inputs, self.cfg.gamma as f32, alpha.double_value(&[0]) as f32);
        }
        let n = n as i64;
        let dev = self.device;
        let t = |v: &[f32], cols: usize| Tensor::from_slice(v).to_device(dev).view([n, cols as i64]);
        let obs = t(&b.obs, self.obs_dim);
        let act = t(&b.act, self.act_dim);
        let next = t(&b.next_obs, self.obs_dim);
        let rew = if penalty == 0.0 { t(&b.rew, 1) } else { t(&b.rew, 1) - penalty * t(&b.cost, 1) };
        let rew = if self.cfg.reward_scale == 1.0 { rew } else { rew * self.cfg.reward_scale };
        let done = t(&b.done, 1);
        let w = t(&b.weight, 1);
        let target = tch::no_grad(|| {
            let (a2, logp2) = self.sample(&next);
            let x2 = Tensor::cat(&[&next, &a2], -1);
            let qt = self.q1_t.forward(&x2).min_other(&self.q2_t.forward(&x2)) - alpha * logp2;
            &rew + self.cfg.gamma * (1.0 - &done) * qt
        });
        let x = Tensor::cat(&[&obs, &act], -1);
        let q1 = self.q1.forward(&x);
        let q2 = self.q2.forward(&x);
        let td = (&q1 - &target).detach();
        let critic_loss: Tensor = 0.5 * ((&w * (&q1 - &target).square()).mean(Kind::Float) + (&w * (&q2 - &target).square()).mean(Kind::Float));
        critic_loss.backward();
        let td: Vec<f32> = Vec::<f32>::try_from(td.view([-1]).to_device(Device::Cpu)).expect("flat TD errors");
        (critic_loss.double_value(&[]), td)
    }

    /// The actor's and the temperature's gradients: mean(w·(α·log π − min(Q1, Q2)(s, a_π))),
    /// a_π ~ π(s), through the critics as they are (their weights get none), and
    /// −mean(log α·(log π + target entropy)) with log π held. Returns the actor's loss and the
    /// entropy estimate −mean(log π).
    fn actor_grads(&mut self, b: &Batch, alpha: &Tensor) -> (f64, f64) {
        if let Some(h) = &mut self.hand {
            let inputs = Inputs { obs: &b.obs, act: &b.act, next: &b.next_obs, rew: &b.rew, done: &b.done, w: &b.weight };
            return h.actor_grads(&inputs, alpha.double_value(&[0]) as f32, self.target_entropy as f32);
        }
        let n = b.rew.len() as i64;
        let dev = self.device;
        let t = |v: &[f32], cols: usize| Tensor::from_slice(v).to_device(dev).view([n, cols as i64]);
        let obs = t(&b.obs, self.obs_dim);
        let w = t(&b.weight, 1);
        // The actor's loss flows through the critics; their weight gradients would be thrown
        // away (the next critic step zeroes them), so they are not computed at all.
        self.critic_vs.freeze();
        let (a_pi, logp) = self.sample(&obs);
        let x_pi = Tensor::cat(&[&obs, &a_pi], -1);
        let q_pi = self.q1.forward(&x_pi).min_other(&self.q2.forward(&x_pi));
        let actor_loss: Tensor = (&w * (alpha * &logp - q_pi)).mean(Kind::Float);
        actor_loss.backward();
        self.critic_vs.unfreeze();
        let alpha_loss = -(&self.log_alpha * (logp.detach() + self.target_entropy)).mean(Kind::Float);
        alpha_loss.backward();
        (actor_loss.double_value(&[]), -logp.mean(Kind::Float).double_value(&[]))
    }

    /// Samples a prioritised batch of raw transitions, normalises it with the present
    /// statistics, takes one update, and hands the TD errors back as new priorities.
    pub fn train_step(&mut self, replay: &mut PrioritizedReplay, beta: f64, penalty: f64, rng: &mut impl rand::Rng, batch: &mut Batch) -> UpdateStats {
        replay.sample(self.cfg.batch, beta, rng, batch);
        let mut row = Vec::with_capacity(self.obs_dim);
        let mut raw = vec![0.0f64; self.obs_dim];
        for buf in [&mut batch.obs, &mut batch.next_obs] {
            for chunk in buf.chunks_mut(self.obs_dim) {
                for (r, &x) in raw.iter_mut().zip(chunk.iter()) {
                    *r = f64::from(x);
                }
                self.norm.apply(&raw, &mut row);
                chunk.copy_from_slice(&row);
            }
        }
        let (stats, td) = self.update(batch, penalty);
        replay.update_priorities(&batch.idx, &td);
        stats
    }

    /// Writes the policy alone (the actor and its metadata, [`PolicyFolder`]): what deployment loads.
    pub fn save_policy(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir)?;
        let files = PolicyFolder::new(dir);
        atomic::write_with(&files.actor(), |tmp| self.actor_vs.save(tmp))?;
        let meta = Checkpoint { obs_dim: self.obs_dim, act_dim: self.act_dim, cfg: self.cfg, norm: self.norm.clone(), updates: self.updates };
        atomic::write_bytes(&files.meta(), serde_json::to_string_pretty(&meta)?.as_bytes())?;
        Ok(())
    }

    /// Writes everything training needs to continue exactly: policy, critics, targets,
    /// temperature and the optimisers' moments ([`PolicyFolder::train_state`]).
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        self.save_policy(dir)?;
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for (name, vs) in [("critic", &self.critic_vs), ("target", &self.target_vs), ("alpha", &self.alpha_vs)] {
            named.extend(vs.variables().into_iter().map(|(k, t)| (format!("{name}/{k}"), t)));
        }
        named.extend(self.actor_opt.state("opt_actor"));
        named.extend(self.critic_opt.state("opt_critic"));
        named.extend(self.alpha_opt.state("opt_alpha"));
        named.sort_by(|a, b| a.0.cmp(&b.0));
        atomic::write_with(&PolicyFolder::new(dir).train_state(), |tmp| Tensor::write_safetensors(&named, tmp))?;
        Ok(())
    }

    /// Loads a policy written by [`save_policy`](Self::save_policy) or [`save`](Self::save),
    /// and, when the training state is there, the rest of it.
    pub fn load(dir: &Path, device: Device) -> anyhow::Result<Self> {
        let files = PolicyFolder::new(dir);
        let path = files.meta();
        let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let meta: Checkpoint = serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let mut sac = Sac::new(meta.obs_dim, meta.act_dim, meta.cfg, device)?;
        let p = files.actor();
        sac.actor_vs.load(&p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        sac.norm = meta.norm;
        sac.updates = meta.updates;
        let p = files.train_state();
        if p.exists() {
            let saved: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?.into_iter().collect();
            tch::no_grad(|| -> anyhow::Result<()> {
                for (name, vs) in [("critic", &sac.critic_vs), ("target", &sac.target_vs), ("alpha", &sac.alpha_vs)] {
                    for (k, mut t) in vs.variables() {
                        let key = format!("{name}/{k}");
                        t.copy_(saved.get(&key).ok_or_else(|| anyhow::anyhow!("{}: lacks {key}", p.display()))?);
                    }
                }
                Ok(())
            })?;
            sac.actor_opt.restore("opt_actor", &saved)?;
            sac.critic_opt.restore("opt_critic", &saved)?;
            sac.alpha_opt.restore("opt_alpha", &saved)?;
        }
        if sac.hand.take().is_some() {
            // `VarStore::load` may give a variable new storage (`set_data`): fresh handles.
            sac.set_autograd(false);
        }
        Ok(sac)
    }
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    obs_dim: usize,
    act_dim: usize,
    cfg: SacConfig,
    norm: ObsNorm,
    updates: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use sa2co_sim::scenario::PRICE_HORIZON;

    use crate::TORCH_RNG;

    /// Two agents with the same weights: (autograd's update, the hand-written one).
    fn pair(obs: usize, act: usize, cfg: SacConfig) -> (Sac, Sac) {
        tch::manual_seed(7);
        let mut a = Sac::new(obs, act, cfg, Device::Cpu).unwrap();
        a.set_autograd(true);
        tch::manual_seed(7);
        let mut b = Sac::new(obs, act, cfg, Device::Cpu).unwrap();
        b.set_autograd(false);
        assert!(a.hand.is_none() && b.hand.is_some());
        (a, b)
    }

    fn batch(n: usize, obs: usize, act: usize, seed: u64) -> Batch {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut v = |len: usize, lo: f32, hi: f32| -> Vec<f32> { (0..len).map(|_| rng.gen_range(lo..hi)).collect() };
        let done = v(n, 0.0, 1.0).into_iter().map(|u| if u < 0.2 { 1.0 } else { 0.0 }).collect();
        Batch {
            idx: (0..n).collect(),
            obs: v(n * obs, -2.0, 2.0),
            act: v(n * act, -1.0, 1.0),
            rew: v(n, -1.0, 0.5),
            cost: v(n, 0.0, 1.0),
            next_obs: v(n * obs, -2.0, 2.0),
            done,
            weight: v(n, 0.2, 1.0),
        }
    }

    /// `value` of every tensor of the named var stores, by store/name.
    fn named(stores: &[(&str, &nn::VarStore)], value: impl Fn(&Tensor) -> Tensor) -> Vec<(String, Tensor)> {
        let mut out: Vec<(String, Tensor)> =
            stores.iter().flat_map(|(prefix, vs)| vs.variables().into_iter().map(move |(k, t)| (format!("{prefix}/{k}"), t))).map(|(k, t)| (k, value(&t))).collect();
        out.sort_by(|x, y| x.0.cmp(&y.0));
        out
    }

    /// Every trainable tensor's gradient, by name.
    fn grads(sac: &Sac) -> Vec<(String, Tensor)> {
        named(&[("critic", &sac.critic_vs), ("actor", &sac.actor_vs), ("alpha", &sac.alpha_vs)], |t| t.grad().copy())
    }

    /// Every tensor of the state an update changes, by name.
    fn params(sac: &Sac) -> Vec<(String, Tensor)> {
        named(&[("critic", &sac.critic_vs), ("target", &sac.target_vs), ("actor", &sac.actor_vs), ("alpha", &sac.alpha_vs)], |t| t.detach().copy())
    }

    /// max |got − want| / max |want|, over tensors matched by name; `want` must not be all zero.
    fn max_rel(want: &[(String, Tensor)], got: &[(String, Tensor)], only: &str) -> f64 {
        let mut worst = 0.0f64;
        for ((name, w), (name2, g)) in want.iter().zip(got) {
            assert_eq!(name, name2);
            if !name.starts_with(only) {
                continue;
            }
            let scale = w.abs().max().double_value(&[]);
            assert!(scale > 0.0, "{name}: the reference gradient is zero everywhere, nothing is tested");
            let d = (g - w).abs().max().double_value(&[]) / scale;
            assert!(d.is_finite(), "{name}: {d}");
            worst = worst.max(d);
            assert!(d <= 1e-4, "{name}: hand-written vs autograd differ by {d:e} of the gradient's scale {scale:e}");
        }
        worst
    }

    fn close(x: f64, y: f64, tol: f64, what: &str) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: hand-written {x} vs autograd {y}");
    }

    /// Spreads the actor's log σ outputs over [−9, 5], so that clamp holds some at −5 or 2 (no
    /// gradient there) and lets the others through.
    fn spread_log_std(sac: &Sac) {
        let k = sac.act_dim as i64;
        let vars = sac.actor_vs.variables();
        tch::no_grad(|| {
            let _ = vars["actor.l3.weight"].narrow(0, k, k).g_mul_scalar_(60.0);
            let _ = vars["actor.l3.bias"].narrow(0, k, k).fill_(-2.0);
        });
    }

    /// The hand-written gradients of every parameter (critics, actor, log α) against autograd's
    /// on the same batch, weights and ε: at the deployed sizes, and at small odd ones with a
    /// penalty, a reward scale, log σ clamped in places, and the two critics equal (every
    /// min(Q1, Q2) a tie: that checks a tie's gradient is passed on once, not how it is split,
    /// which with equal critics gives the same actor gradient either way).
    #[test]
    fn hand_written_gradients_match_autograd() {
        let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
        let cases = [(80, 4, SacConfig::default(), 64, 0.0, false), (7, 3, SacConfig { hidden: 24, reward_scale: 5.0, alpha_init: 0.3, ..SacConfig::default() }, 9, 0.3, true)];
        for (obs, act, cfg, n, penalty, ties) in cases {
            let (mut a, mut b) = pair(obs, act, cfg);
            for s in [&a, &b] {
                spread_log_std(s);
                if ties {
                    let v = s.critic_vs.variables();
                    tch::no_grad(|| {
                        for (k, mut t) in v.iter().filter(|(k, _)| k.starts_with("q2.")).map(|(k, t)| (k.clone(), t.shallow_clone())) {
                            t.copy_(&v[&k.replacen("q2.", "q1.", 1)]);
                        }
                    });
                }
            }
            let bt = batch(n, obs, act, 3);
            let ls = tch::no_grad(|| a.actor.forward(&Tensor::from_slice(&bt.obs).view([n as i64, obs as i64])).narrow(1, act as i64, act as i64));
            let held = ls.lt(LOG_STD_MIN).logical_or(&ls.gt(LOG_STD_MAX)).sum(Kind::Int64).int64_value(&[]);
            assert!(held > 0 && held < (n * act) as i64, "{held} of {} log σ clamped", n * act);

            let (alpha_a, alpha_b) = (a.log_alpha.exp().detach(), b.log_alpha.exp().detach());
            tch::manual_seed(11);
            let (loss_a, td_a) = a.critic_grads(&bt, penalty, &alpha_a);
            tch::manual_seed(11);
            let (loss_b, td_b) = b.critic_grads(&bt, penalty, &alpha_b);
            let worst = max_rel(&grads(&a), &grads(&b), "critic/");
            eprintln!("obs {obs} act {act} batch {n}: critics' gradients within {worst:e} of their scale");
            close(loss_b, loss_a, 1e-5, "critic loss");
            // Per item, against the batch's largest TD error, as the gradients are against their
            // tensor's largest: with log σ clamped some a′ saturate, where log(1 − a′² + ε) turns a
            // one-ulp difference in a matrix product (summed in another order, as on another CPU)
            // into 1e-5 of an item's value; a wrong term moves the items by their own size.
            let td = |v: &[f32]| vec![("td".to_string(), Tensor::from_slice(v))];
            let worst = max_rel(&td(&td_a), &td(&td_b), "td");
            eprintln!("obs {obs} act {act} batch {n}: TD errors within {worst:e} of their largest");

            a.critic_opt.step();
            b.critic_opt.step_keep_grads();
            b.critic_vs.copy(&a.critic_vs).unwrap();
            tch::manual_seed(12);
            let (actor_a, ent_a) = a.actor_grads(&bt, &alpha_a);
            tch::manual_seed(12);
            let (actor_b, ent_b) = b.actor_grads(&bt, &alpha_b);
            let (ga, gb) = (grads(&a), grads(&b));
            let worst = max_rel(&ga, &gb, "actor/").max(max_rel(&ga, &gb, "alpha/"));
            eprintln!("obs {obs} act {act} batch {n}: actor's and log α's gradients within {worst:e} of their scale");
            close(actor_b, actor_a, 1e-5, "actor loss");
            close(ent_b, ent_a, 1e-5, "entropy");
        }
    }

    /// Several whole updates from the same state and seed (ε drawn in the same order, so the
    /// same noise): every tensor the update changes, the statistics and the TD errors stay
    /// within float tolerance of autograd's.
    #[test]
    fn hand_written_updates_track_autograd() {
        let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
        let (obs, act, n) = (80, 4, 64);
        let (mut a, mut b) = pair(obs, act, SacConfig { reward_scale: 10.0, alpha_init: 0.1, ..SacConfig::default() });
        let start = params(&a);
        let batches: Vec<Batch> = (0..6).map(|k| batch(n, obs, act, 100 + k)).collect();
        tch::manual_seed(21);
        let ra: Vec<_> = batches.iter().map(|bt| a.update(bt, 0.2)).collect();
        tch::manual_seed(21);
        let rb: Vec<_> = batches.iter().map(|bt| b.update(bt, 0.2)).collect();
        for (k, ((sa, ta), (sb, tb))) in ra.iter().zip(&rb).enumerate() {
            let what = format!("update {k}");
            close(sb.critic_loss, sa.critic_loss, 1e-4, &format!("{what}: critic loss"));
            close(sb.actor_loss, sa.actor_loss, 1e-4, &format!("{what}: actor loss"));
            close(sb.alpha, sa.alpha, 1e-6, &format!("{what}: α"));
            close(sb.entropy, sa.entropy, 1e-4, &format!("{what}: entropy"));
            for (x, y) in tb.iter().zip(ta) {
                close(f64::from(*x), f64::from(*y), 1e-4, &format!("{what}: TD error"));
            }
        }
        // What each tensor moved, compared in norm: Adam's step is about ±lr wherever a
        // gradient is not tiny, so an element whose gradient is ~0 may step differently on a
        // rounding; that is rare and small beside the whole tensor's move.
        let mut worst = 0.0f64;
        for (((name, p0), (_, pa)), (_, pb)) in start.iter().zip(params(&a)).zip(params(&b)) {
            let (da, db) = (&pa - p0, &pb - p0);
            let moved = da.norm().double_value(&[]);
            assert!(moved > 0.0, "{name} did not move");
            let d = (&db - &da).norm().double_value(&[]) / moved;
            worst = worst.max(d);
            assert!(d <= 1e-3, "{name}: the hand-written updates moved it {d:e} (relative) away from autograd's");
        }
        eprintln!("after {} updates every tensor's move is within {worst:e} (relative, in norm) of autograd's", batches.len());
    }

    /// Relative prices: a window shifted by a constant looks the same to the networks, the other
    /// features are untouched, and the z-scores of a window sum to zero.
    #[test]
    fn relative_prices_do_not_see_a_shift_of_the_whole_window() {
        let at = 3;
        let dim = at + PRICE_HORIZON + 2;
        let obs = |shift: f64| -> Vec<f64> {
            let mut o = vec![0.5, -1.0, 2.0];
            o.extend((0..PRICE_HORIZON).map(|h| 30.0 + shift + 10.0 * ((h as f64) * 0.7).sin()));
            o.extend([4.0, 5.0]);
            o
        };
        let (a, b) = (obs(0.0), obs(-45.0));
        let rel = ObsNorm::new(dim, Some(at));
        let fa = rel.features(&a);
        assert_eq!(&fa[..at], &a[..at]);
        assert_eq!(&fa[at + PRICE_HORIZON..], &a[at + PRICE_HORIZON..]);
        let fb = rel.features(&b);
        for (x, y) in fa.iter().zip(fb.iter()) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        assert!(fa[at..at + PRICE_HORIZON].iter().sum::<f64>().abs() < 1e-9);
        // The cheapest hour of the window is the most negative feature.
        let cheapest = (0..PRICE_HORIZON).min_by(|&i, &j| a[at + i].total_cmp(&a[at + j])).unwrap();
        let lowest = (0..PRICE_HORIZON).min_by(|&i, &j| fa[at + i].total_cmp(&fa[at + j])).unwrap();
        assert_eq!(cheapest, lowest);
        let raw = ObsNorm::new(dim, None);
        assert_eq!(&*raw.features(&b), &b[..], "the paper's setting leaves the observation as it is");
    }
}
