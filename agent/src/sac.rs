//! Soft Actor-Critic (Haarnoja et al. 2018) with twin critics, target networks, automatic
//! entropy temperature and a tanh-squashed Gaussian actor; prioritised replay supplies the
//! batches and receives the new TD errors. Hyper-parameters default to the paper's Table II.
//!
//! Observations are normalised by running mean and variance (updated by the training loop,
//! stored in checkpoints); actions live in [−1, 1]^K and are mapped onto ESS powers by
//! [`crate::action_to_power`].

use crate::replay::{Batch, PrioritizedReplay};
use sa2co_nn::mlp::Mlp;
use sa2co_nn::optim::AdamW;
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

const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;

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
        Ok(Sac {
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
            norm: ObsNorm::new(obs_dim, cfg.relative_prices),
            updates: 0,
        })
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

    /// One gradient step on critics, actor and temperature from a prioritised batch (observations
    /// already normalised), on the reward r − λ·c (λ = `penalty`, 0 but for CSAC). Returns the
    /// per-item TD errors for the new priorities.
    pub fn update(&mut self, b: &Batch, penalty: f64) -> (UpdateStats, Vec<f32>) {
        let n = b.rew.len() as i64;
        let dev = self.device;
        let t = |v: &[f32], cols: usize| Tensor::from_slice(v).to_device(dev).view([n, cols as i64]);
        let obs = t(&b.obs, self.obs_dim);
        let act = t(&b.act, self.act_dim);
        let next = t(&b.next_obs, self.obs_dim);
        let rew = if penalty == 0.0 { t(&b.rew, 1) } else { t(&b.rew, 1) - penalty * t(&b.cost, 1) };
        let rew = if self.cfg.reward_scale == 1.0 { rew } else { rew * self.cfg.reward_scale };
        let done = t(&b.done, 1);
        let w = t(&b.weight, 1);
        let alpha = self.log_alpha.exp().detach();

        let target = tch::no_grad(|| {
            let (a2, logp2) = self.sample(&next);
            let x2 = Tensor::cat(&[&next, &a2], -1);
            let qt = self.q1_t.forward(&x2).min_other(&self.q2_t.forward(&x2)) - &alpha * logp2;
            &rew + self.cfg.gamma * (1.0 - &done) * qt
        });
        let x = Tensor::cat(&[&obs, &act], -1);
        let q1 = self.q1.forward(&x);
        let q2 = self.q2.forward(&x);
        let td = (&q1 - &target).detach();
        let critic_loss = 0.5 * ((&w * (&q1 - &target).square()).mean(Kind::Float) + (&w * (&q2 - &target).square()).mean(Kind::Float));
        self.critic_opt.backward_step(&critic_loss);

        // The actor's loss flows through the critics; their weight gradients would be thrown
        // away (the next critic step zeroes them), so they are not computed at all.
        self.critic_vs.freeze();
        let (a_pi, logp) = self.sample(&obs);
        let x_pi = Tensor::cat(&[&obs, &a_pi], -1);
        let q_pi = self.q1.forward(&x_pi).min_other(&self.q2.forward(&x_pi));
        let actor_loss = (&w * (&alpha * &logp - q_pi)).mean(Kind::Float);
        self.actor_opt.backward_step(&actor_loss);
        self.critic_vs.unfreeze();

        let alpha_loss = -(&self.log_alpha * (logp.detach() + self.target_entropy)).mean(Kind::Float);
        self.alpha_opt.backward_step(&alpha_loss);

        tch::no_grad(|| {
            let src = self.critic_vs.variables();
            for (name, mut dst) in self.target_vs.variables() {
                let _ = dst.lerp_(&src[&name], self.cfg.tau);
            }
        });
        self.updates += 1;
        let stats = UpdateStats {
            critic_loss: critic_loss.double_value(&[]),
            actor_loss: actor_loss.double_value(&[]),
            alpha: alpha.double_value(&[0]),
            entropy: -logp.mean(Kind::Float).double_value(&[]),
        };
        let td: Vec<f32> = Vec::<f32>::try_from(td.view([-1]).to_device(Device::Cpu)).expect("flat TD errors");
        (stats, td)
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
    use sa2co_sim::scenario::PRICE_HORIZON;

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
