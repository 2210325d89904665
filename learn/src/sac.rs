//! Soft Actor-Critic (Haarnoja et al. 2018) with twin critics, target networks, automatic
//! entropy temperature and a tanh-squashed Gaussian actor; prioritised replay supplies the
//! batches and receives the new TD errors. Hyper-parameters default to the paper's Table II.
//!
//! Observations are normalised by running mean and variance (updated by the training loop,
//! stored in checkpoints); actions live in [−1, 1]^K and are mapped onto ESS powers by
//! [`sa2co_agent::action_to_power`].

use crate::optim::AdamW;
use crate::replay::{Batch, PrioritizedReplay};
use crate::sac_backward::{Hand, Inputs};
use sa2co_agent::features::ObsNorm;
use sa2co_agent::policy::PolicyMeta;
use sa2co_agent::train::{SacConfig, UpdateStats};
use sa2co_nn::mlp::Mlp;
use sa2co_store::{atomic, PolicyFolder};
use std::path::Path;
use tch::{nn, Device, Kind, Tensor};

/// Makes `mlp`'s three linear layers (l1, l2, l3: input → hidden → hidden → output, ReLU
/// between) as variables of a var store; [`crate::sac_backward`] runs them.
fn mlp(p: nn::Path, input: i64, hidden: i64, output: i64) {
    for (name, i, o) in [("l1", input, hidden), ("l2", hidden, hidden), ("l3", hidden, output)] {
        let _ = nn::linear(&p / name, i, o, Default::default());
    }
}

/// The networks live in libtorch var stores (their initialisation, checkpoints and GEMMs); the
/// losses and their gradients are written out in `sac_backward.rs`, which this drives.
pub struct Sac {
    pub cfg: SacConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    actor_vs: nn::VarStore,
    critic_vs: nn::VarStore,
    target_vs: nn::VarStore,
    alpha_vs: nn::VarStore,
    log_alpha: Tensor,
    actor_opt: AdamW,
    critic_opt: AdamW,
    alpha_opt: AdamW,
    target_entropy: f64,
    hand: Hand,
    pub norm: ObsNorm,
    pub updates: u64,
    /// A fine-tuning's frozen reference actor ([`start_from`](Self::start_from)), not saved with
    /// the rest: a resumed run sets it again from the same folder.
    reference_vs: Option<nn::VarStore>,
    /// The pull towards the reference in the actor's loss (0: none), and whether an update moves
    /// the actor and the temperature at all (not while a fine-tuning's critics catch up).
    pub pull: f64,
    pub moves_actor: bool,
}

impl Sac {
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig) -> Result<Self, tch::TchError> {
        let (o, a, h) = (obs_dim as i64, act_dim as i64, cfg.hidden);
        let actor_vs = nn::VarStore::new(Device::Cpu);
        mlp(actor_vs.root() / "actor", o, h, 2 * a);
        let critic_vs = nn::VarStore::new(Device::Cpu);
        mlp(critic_vs.root() / "q1", o + a, h, 1);
        mlp(critic_vs.root() / "q2", o + a, h, 1);
        let mut target_vs = nn::VarStore::new(Device::Cpu);
        mlp(target_vs.root() / "q1", o + a, h, 1);
        mlp(target_vs.root() / "q2", o + a, h, 1);
        target_vs.copy(&critic_vs)?;
        target_vs.freeze();
        let alpha_vs = nn::VarStore::new(Device::Cpu);
        let log_alpha = alpha_vs.root().var("log_alpha", &[1], nn::Init::Const(cfg.alpha_init.ln()));
        let hand = Self::hand(&actor_vs, &critic_vs, &target_vs, &alpha_vs, &log_alpha);
        Ok(Sac {
            cfg,
            obs_dim,
            act_dim,
            actor_opt: AdamW::new(&actor_vs, cfg.lr_actor, cfg.weight_decay),
            critic_opt: AdamW::new(&critic_vs, cfg.lr_critic, cfg.weight_decay),
            alpha_opt: AdamW::new(&alpha_vs, cfg.lr_actor, 0.0),
            actor_vs,
            critic_vs,
            target_vs,
            alpha_vs,
            log_alpha,
            target_entropy: -(act_dim as f64),
            hand,
            norm: ObsNorm::new(obs_dim, cfg.relative_prices, cfg.effective_prices),
            updates: 0,
            reference_vs: None,
            pull: 0.0,
            moves_actor: true,
        })
    }

    /// Starts from the actor of a policy folder (a taught one: `sa2co teach`) and its
    /// observation normalisation, which it was fitted on; the folder's actor also becomes the
    /// frozen reference that [`pull`](Self::pull) goes towards.
    pub fn start_from(&mut self, policy: &Path) -> anyhow::Result<()> {
        let taught = Sac::load(policy)?;
        anyhow::ensure!(
            (taught.obs_dim, taught.act_dim, taught.cfg.hidden, taught.cfg.relative_prices, taught.cfg.effective_prices)
                == (self.obs_dim, self.act_dim, self.cfg.hidden, self.cfg.relative_prices, self.cfg.effective_prices),
            "{}: an actor of {} observations, {} ESS, {} hidden, relative prices {:?}, effective prices {:?}; this run's has {}, {}, {}, {:?}, {:?}",
            policy.display(),
            taught.obs_dim,
            taught.act_dim,
            taught.cfg.hidden,
            taught.cfg.relative_prices,
            taught.cfg.effective_prices,
            self.obs_dim,
            self.act_dim,
            self.cfg.hidden,
            self.cfg.relative_prices,
            self.cfg.effective_prices
        );
        let from = taught.actor_vs.variables();
        tch::no_grad(|| {
            for (k, mut t) in self.actor_vs.variables() {
                t.copy_(&from[&k]);
            }
        });
        self.norm = taught.norm;
        self.use_reference(taught.actor_vs);
        Ok(())
    }

    /// The frozen reference actor, from a policy folder (a resumed fine-tuning sets it again).
    pub fn set_reference(&mut self, policy: &Path) -> anyhow::Result<()> {
        self.use_reference(Sac::load(policy)?.actor_vs);
        Ok(())
    }

    fn use_reference(&mut self, mut actor: nn::VarStore) {
        actor.freeze();
        self.hand.set_reference(&actor.variables());
        self.reference_vs = Some(actor);
    }

    /// The update's handles on the var stores' tensors and gradients. The backward pass writes
    /// into the gradients; a backward pass of zero makes them (zeros, contiguous, libtorch's own).
    fn hand(actor: &nn::VarStore, critic: &nn::VarStore, target: &nn::VarStore, alpha: &nn::VarStore, log_alpha: &Tensor) -> Hand {
        for p in [critic, actor, alpha].into_iter().flat_map(|vs| vs.trainable_variables()) {
            if !p.grad().defined() {
                (p.sum(Kind::Float) * 0.0).backward();
            }
        }
        Hand::new(&actor.variables(), &critic.variables(), &target.variables(), log_alpha)
    }

    /// Action for a raw observation: a draw from the policy, or its mean when `deterministic`.
    pub fn act(&mut self, obs: &[f64], deterministic: bool) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.obs_dim);
        self.norm.apply(obs, &mut x);
        self.hand.act(&x, deterministic).into_iter().map(f64::from).collect()
    }

    /// The actor as a plain-Rust network (how deployment runs it, see [`sa2co_nn::mlp`]):
    /// its first `act_dim` outputs are the Gaussian's mean, whose tanh is the deterministic action.
    pub fn actor_mlp(&self) -> anyhow::Result<Mlp> {
        let mut named = Vec::new();
        for (name, t) in self.actor_vs.variables() {
            let shape = t.size().iter().map(|&d| d as usize).collect();
            let values = Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1))?;
            named.push((name, shape, values));
        }
        Mlp::from_tensors("actor.", 3, &named)
    }

    /// The actor as it stands, as the policy deployment runs (f32).
    pub fn policy(&self) -> anyhow::Result<sa2co_agent::policy::Trained> {
        Ok(sa2co_agent::policy::Trained::new(self.actor_mlp()?, self.norm.clone()))
    }

    /// One step of behaviour cloning: the actor's mean action, tanh(μ(s)), towards `target` in
    /// [−1, 1] (rows of `act_dim`), mean squared error, for observations already normalised.
    pub fn imitate(&mut self, obs: &[f32], target: &[f32]) {
        self.hand.imitation(obs, target, true);
        self.actor_opt.step_keep_grads();
    }

    /// The mean squared error of [`imitate`](Self::imitate)'s loss over all of `obs`.
    pub fn imitation_mse(&mut self, obs: &[f32], target: &[f32]) -> f64 {
        // In slices, so that the buffers stay the size of a batch.
        const ROWS: usize = 1024;
        let sum: f64 = obs.chunks(ROWS * self.obs_dim).zip(target.chunks(ROWS * self.act_dim)).map(|(x, y)| self.hand.imitation(x, y, false)).sum();
        sum / target.len() as f64
    }

    /// One gradient step on critics, actor and temperature from a prioritised batch (observations
    /// already normalised), on the reward r − λ·c (λ = `penalty`, 0 but for CSAC). Returns the
    /// per-item TD errors for the new priorities.
    ///
    /// Critics: ½·(mean(w·(Q1 − y)²) + mean(w·(Q2 − y)²)), y = r + γ·(1 − done)·(min(Q1′, Q2′)(s′,
    /// a′) − α·log π(a′|s′)), a′ ~ π(s′), then the targets' Polyak step in the same pass. Actor,
    /// through the critics as they are now: mean(w·(α·log π − min(Q1, Q2)(s, a_π))), a_π ~ π(s).
    /// Temperature: −mean(log α·(log π + target entropy)) with log π held.
    pub fn update(&mut self, b: &Batch, penalty: f64) -> (UpdateStats, Vec<f32>) {
        let alpha = self.log_alpha.exp().double_value(&[0]) as f32;
        let scale = self.cfg.reward_scale as f32;
        // (r − λ·c)·scale, rounded in f32 as libtorch's tensor ops round it.
        let rew: Vec<f32> =
            b.rew.iter().zip(&b.cost).map(|(&r, &c)| if penalty == 0.0 { r } else { r - penalty as f32 * c }).map(|r| if scale == 1.0 { r } else { r * scale }).collect();
        let inputs = Inputs { obs: &b.obs, act: &b.act, next: &b.next_obs, rew: &rew, done: &b.done, w: &b.weight };
        let (critic_loss, td) = self.hand.critic_grads(&inputs, self.cfg.gamma as f32, alpha);
        self.critic_opt.step_keep_grads_polyak(&self.target_vs.variables(), self.cfg.tau);
        let (mut actor_loss, mut entropy) = (0.0, 0.0);
        if self.moves_actor {
            (actor_loss, entropy) = self.hand.actor_grads(&inputs, alpha, self.target_entropy as f32, self.pull as f32);
            self.actor_opt.step_keep_grads();
            self.alpha_opt.step_keep_grads();
        }
        self.updates += 1;
        (UpdateStats { critic_loss, actor_loss, alpha: f64::from(alpha), entropy }, td)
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
        let meta = PolicyMeta { obs_dim: self.obs_dim, act_dim: self.act_dim, cfg: self.cfg, norm: self.norm.clone(), updates: self.updates };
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
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let files = PolicyFolder::new(dir);
        let meta = PolicyMeta::load(&files)?;
        let mut sac = Sac::new(meta.obs_dim, meta.act_dim, meta.cfg)?;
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
        // `VarStore::load` may give a variable new storage (`set_data`): fresh handles.
        sac.hand = Self::hand(&sac.actor_vs, &sac.critic_vs, &sac.target_vs, &sac.alpha_vs, &sac.log_alpha);
        Ok(sac)
    }
}

/// libtorch's autograd on the same losses, written as tensor expressions: the oracle the
/// hand-written backward is tested against. Nothing outside the tests runs it.
#[cfg(test)]
mod autograd {
    use super::*;
    use std::collections::HashMap;

    pub(super) fn forward(vars: &HashMap<String, Tensor>, prefix: &str, x: &Tensor) -> Tensor {
        let layer = |x: &Tensor, k: u8| x.linear(&vars[&format!("{prefix}.l{k}.weight")], Some(&vars[&format!("{prefix}.l{k}.bias")]));
        layer(&layer(&layer(x, 1).relu(), 2).relu(), 3)
    }

    pub(super) fn rows(v: &[f32], cols: usize) -> Tensor {
        Tensor::from_slice(v).view([(v.len() / cols) as i64, cols as i64])
    }

    /// Squashed Gaussian draw: (action in [−1, 1], log-probability with the tanh correction).
    fn sample(sac: &Sac, obs: &Tensor) -> (Tensor, Tensor) {
        let out = forward(&sac.actor_vs.variables(), "actor", obs);
        let parts = out.chunk(2, -1);
        let mean = &parts[0];
        let log_std = parts[1].clamp(f64::from(crate::sac_backward::LOG_STD_MIN), f64::from(crate::sac_backward::LOG_STD_MAX));
        let std = log_std.exp();
        let eps = mean.randn_like();
        let a = (mean + &std * &eps).tanh();
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let gauss: Tensor = eps.square() * -0.5 - &log_std - half_log_2pi;
        let squash: Tensor = (a.square() * -1.0 + 1.0 + 1e-6).log();
        let sum = |t: Tensor| t.sum_dim_intlist(-1, true, Kind::Float);
        (a, sum(gauss) - sum(squash))
    }

    /// d loss / d (every trainable tensor of the stores), by store/name.
    fn grads(loss: &Tensor, stores: &[(&str, &nn::VarStore)]) -> Vec<(String, Tensor)> {
        let mut named: Vec<(String, Tensor)> = stores.iter().flat_map(|(prefix, vs)| vs.variables().into_iter().map(move |(k, t)| (format!("{prefix}/{k}"), t))).collect();
        named.sort_by(|x, y| x.0.cmp(&y.0));
        let g = Tensor::run_backward(&[loss], &named.iter().map(|(_, t)| t).collect::<Vec<_>>(), false, false);
        named.into_iter().zip(g).map(|((k, _), g)| (k, g)).collect()
    }

    /// The critics' loss, its gradients and the TD errors Q1 − y.
    pub(super) fn critic_grads(sac: &Sac, b: &Batch, penalty: f64, alpha: f64) -> (f64, Vec<f32>, Vec<(String, Tensor)>) {
        let (obs, act, next) = (rows(&b.obs, sac.obs_dim), rows(&b.act, sac.act_dim), rows(&b.next_obs, sac.obs_dim));
        let rew = rows(&b.rew, 1) - penalty * rows(&b.cost, 1);
        let rew = if sac.cfg.reward_scale == 1.0 { rew } else { rew * sac.cfg.reward_scale };
        let (done, w) = (rows(&b.done, 1), rows(&b.weight, 1));
        let target = tch::no_grad(|| {
            let (a2, logp2) = sample(sac, &next);
            let x2 = Tensor::cat(&[&next, &a2], -1);
            let t = sac.target_vs.variables();
            let qt = forward(&t, "q1", &x2).min_other(&forward(&t, "q2", &x2)) - alpha * logp2;
            &rew + sac.cfg.gamma * (1.0 - &done) * qt
        });
        let c = sac.critic_vs.variables();
        let x = Tensor::cat(&[&obs, &act], -1);
        let (q1, q2) = (forward(&c, "q1", &x), forward(&c, "q2", &x));
        let td = Vec::<f32>::try_from((&q1 - &target).detach().view([-1])).unwrap();
        let loss: Tensor = 0.5 * ((&w * (&q1 - &target).square()).mean(Kind::Float) + (&w * (&q2 - &target).square()).mean(Kind::Float));
        (loss.double_value(&[]), td, grads(&loss, &[("critic", &sac.critic_vs)]))
    }

    /// The actor's loss, the entropy estimate −mean(log π), and the actor's and log α's gradients;
    /// with `pull`, the loss has pull·mean|Q|·mean((tanh μ − tanh μ_ref)²) as well (|Q| held).
    pub(super) fn actor_grads(sac: &Sac, b: &Batch, alpha: f64, pull: f64) -> (f64, f64, Vec<(String, Tensor)>) {
        let (obs, w) = (rows(&b.obs, sac.obs_dim), rows(&b.weight, 1));
        let (a_pi, logp) = sample(sac, &obs);
        let c = sac.critic_vs.variables();
        let x = Tensor::cat(&[&obs, &a_pi], -1);
        let q_pi = forward(&c, "q1", &x).min_other(&forward(&c, "q2", &x));
        let mut actor_loss: Tensor = (&w * (alpha * &logp - &q_pi)).mean(Kind::Float);
        if pull > 0.0 {
            let mean = |vars: &HashMap<String, Tensor>| forward(vars, "actor", &obs).chunk(2, -1)[0].tanh();
            let reference = tch::no_grad(|| mean(&sac.reference_vs.as_ref().expect("a reference actor").variables()));
            let m = q_pi.abs().mean(Kind::Float).detach();
            actor_loss += pull * m * (mean(&sac.actor_vs.variables()) - reference).square().mean(Kind::Float);
        }
        let alpha_loss = -(&sac.log_alpha * (logp.detach() + sac.target_entropy)).mean(Kind::Float);
        let mut g = grads(&actor_loss, &[("actor", &sac.actor_vs)]);
        g.extend(grads(&alpha_loss, &[("alpha", &sac.alpha_vs)]));
        (actor_loss.double_value(&[]), -logp.mean(Kind::Float).double_value(&[]), g)
    }

    /// Per row of `states`, how many of the actions the policy draws there (after
    /// `manual_seed(seed)`) lie within 2⁻¹⁰ of ±1.
    pub(super) fn near_saturation(sac: &Sac, states: &[f32], seed: i64) -> Vec<i64> {
        tch::manual_seed(seed);
        let (a, _) = tch::no_grad(|| sample(sac, &rows(states, sac.obs_dim)));
        let near = a.abs().ge(1.0 - 2f64.powi(-10)).sum_dim_intlist(-1, false, Kind::Int64);
        Vec::<i64>::try_from(near).unwrap()
    }

    /// Behaviour cloning's loss mean((tanh(μ) − y)²) and the actor's gradients.
    pub(super) fn imitation_grads(sac: &Sac, obs: &[f32], target: &[f32]) -> (f64, Vec<(String, Tensor)>) {
        let out = forward(&sac.actor_vs.variables(), "actor", &rows(obs, sac.obs_dim));
        let loss = (out.chunk(2, -1)[0].tanh() - rows(target, sac.act_dim)).square().mean(Kind::Float);
        (loss.double_value(&[]), grads(&loss, &[("actor", &sac.actor_vs)]))
    }

    /// Writes gradients into the tensors' own (in place: the optimisers hold those).
    fn set(sac: &Sac, g: &[(String, Tensor)]) {
        let stores = [("critic/", &sac.critic_vs), ("actor/", &sac.actor_vs), ("alpha/", &sac.alpha_vs)];
        tch::no_grad(|| {
            for (name, g) in g {
                let (prefix, vs) = stores.iter().find(|(p, _)| name.starts_with(p)).unwrap();
                vs.variables()[&name[prefix.len()..]].grad().copy_(g);
            }
        });
    }

    /// [`Sac::update`] with autograd's gradients, through the same optimisers.
    pub(super) fn update(sac: &mut Sac, b: &Batch, penalty: f64) -> (UpdateStats, Vec<f32>) {
        let alpha = f64::from(sac.log_alpha.exp().double_value(&[0]) as f32);
        let (critic_loss, td, g) = critic_grads(sac, b, penalty, alpha);
        set(sac, &g);
        sac.critic_opt.step_keep_grads_polyak(&sac.target_vs.variables(), sac.cfg.tau);
        let (actor_loss, entropy, g) = actor_grads(sac, b, alpha, 0.0);
        set(sac, &g);
        sac.actor_opt.step_keep_grads();
        sac.alpha_opt.step_keep_grads();
        sac.updates += 1;
        (UpdateStats { critic_loss, actor_loss, alpha, entropy }, td)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    use crate::TORCH_RNG;

    /// How far two correct f32 evaluations of the same network's gradient may lie apart,
    /// relative to the tensor's largest element. They differ only in the order of their sums (libtorch
    /// picks its GEMM kernel by CPU and shape): a sum of m products in another order moves by at
    /// most γ_m ≈ m·u of the sum of its terms' magnitudes (Higham, *Accuracy and Stability of
    /// Numerical Algorithms*, 2nd ed., §3.1), u = 2⁻²⁴, and a gradient passes through at most six
    /// such sums one after the other (three layers forward, three back), none longer than `m`, the
    /// largest of the hidden width, the batch and the input width.
    fn tolerance(m: usize) -> f64 {
        6.0 * m as f64 * f64::from(f32::EPSILON) / 2.0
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

    /// `value` of every tensor of the named var stores, by store/name, for those under `only`.
    fn named(sac: &Sac, only: &str, value: impl Fn(&Tensor) -> Tensor) -> Vec<(String, Tensor)> {
        let stores = [("critic", &sac.critic_vs), ("target", &sac.target_vs), ("actor", &sac.actor_vs), ("alpha", &sac.alpha_vs)];
        let mut out: Vec<(String, Tensor)> = stores
            .iter()
            .flat_map(|(prefix, vs)| vs.variables().into_iter().map(move |(k, t)| (format!("{prefix}/{k}"), t)))
            .filter(|(k, _)| k.starts_with(only))
            .map(|(k, t)| (k, value(&t)))
            .collect();
        out.sort_by(|x, y| x.0.cmp(&y.0));
        out
    }

    /// The hand-written update's gradients of the stores under `only`, by name.
    fn grads(sac: &Sac, only: &str) -> Vec<(String, Tensor)> {
        named(sac, only, |t| t.grad().copy())
    }

    /// Every tensor of the state an update changes, by name.
    fn params(sac: &Sac) -> Vec<(String, Tensor)> {
        named(sac, "", |t| t.detach().copy())
    }

    /// max |got − want| / max |want| over tensors matched by name, each within `tol`; `want`
    /// must not be all zero.
    fn max_rel(want: &[(String, Tensor)], got: &[(String, Tensor)], tol: f64) -> f64 {
        assert_eq!(want.len(), got.len());
        let mut worst = 0.0f64;
        for ((name, w), (name2, g)) in want.iter().zip(got) {
            assert_eq!(name, name2);
            let scale = w.abs().max().double_value(&[]);
            assert!(scale > 0.0, "{name}: the reference gradient is zero everywhere, nothing is tested");
            let d = (g - w).abs().max().double_value(&[]) / scale;
            assert!(d.is_finite(), "{name}: {d}");
            worst = worst.max(d);
            assert!(d <= tol, "{name}: hand-written vs autograd differ by {d:e} of the gradient's scale {scale:e} (tolerance {tol:e})");
        }
        worst
    }

    fn close(x: f64, y: f64, tol: f64, what: &str) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: hand-written {x} vs autograd {y}");
    }

    /// Rescales the actor's output layer so that, on the rows of `obs`, the means lie within
    /// ±1.5 and log σ spreads over [−7, 2.5]: the clamp holds some at −5 or 2 (no gradient there)
    /// and lets the others through.
    fn spread_outputs(sac: &Sac, obs: &[f32]) {
        let k = sac.act_dim as i64;
        let vars = sac.actor_vs.variables();
        tch::no_grad(|| {
            let _ = vars["actor.l3.bias"].shallow_clone().zero_();
            let out = autograd::forward(&vars, "actor", &autograd::rows(obs, sac.obs_dim));
            for (from, top, bias) in [(0, 1.5, 0.0), (k, 4.75, -2.25)] {
                let big = out.narrow(1, from, k).abs().max().double_value(&[]);
                let _ = vars["actor.l3.weight"].narrow(0, from, k).g_mul_scalar_(top / big);
                let _ = vars["actor.l3.bias"].narrow(0, from, k).fill_(bias);
            }
        });
    }

    /// The hand-written gradients of every parameter (critics, actor, log α) and of behaviour
    /// cloning against autograd's on the same batch, weights and ε: at the deployed sizes, and
    /// at small odd ones with a penalty, a reward scale, log σ clamped in places, and the two
    /// critics equal (every min(Q1, Q2) a tie: that checks a tie's gradient is passed on once,
    /// not how it is split, which with equal critics gives the same actor gradient either way).
    #[test]
    fn hand_written_gradients_match_autograd() {
        let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
        let cases = [(80, 4, SacConfig::default(), 64, 0.0, false), (7, 3, SacConfig { hidden: 24, reward_scale: 5.0, alpha_init: 0.3, ..SacConfig::default() }, 9, 0.3, true)];
        for (obs, act, cfg, n, penalty, ties) in cases {
            let tol = tolerance((cfg.hidden as usize).max(n).max(obs + act));
            tch::manual_seed(7);
            let mut sac = Sac::new(obs, act, cfg).unwrap();
            if ties {
                let v = sac.critic_vs.variables();
                tch::no_grad(|| {
                    for (k, mut t) in v.iter().filter(|(k, _)| k.starts_with("q2.")).map(|(k, t)| (k.clone(), t.shallow_clone())) {
                        t.copy_(&v[&k.replacen("q2.", "q1.", 1)]);
                    }
                });
            }
            let mut bt = batch(n, obs, act, 3);
            spread_outputs(&sac, &bt.obs);
            // Where a drawn action is within 2⁻¹⁰ of ±1, one ulp of tanh (libm's here, libtorch's
            // there) moves 1 − a² by up to its own size, and log(1 − a² + 10⁻⁶) by up to
            // ln(1 + 2⁻²³/10⁻⁶) = 0.113: an ill-conditioned row, not a summation order. Such rows
            // (of a′ at s′, drawn with seed 11, and of a_π at s, seed 12) get weight 0, so the losses
            // and gradients compared are the well-conditioned rows'; log α's gradient, an unweighted
            // mean of log π over all rows, is allowed 0.113 per such action, over n.
            let (near_next, near_now) = (autograd::near_saturation(&sac, &bt.next_obs, 11), autograd::near_saturation(&sac, &bt.obs, 12));
            for (w, (&x, &y)) in bt.weight.iter_mut().zip(near_next.iter().zip(&near_now)) {
                if x + y > 0 {
                    *w = 0.0;
                }
            }
            let kept = bt.weight.iter().filter(|&&w| w > 0.0).count();
            assert!(kept >= n / 3, "{kept} of {n} rows are well-conditioned: too few to test");
            let ls = tch::no_grad(|| autograd::forward(&sac.actor_vs.variables(), "actor", &autograd::rows(&bt.obs, obs)).narrow(1, act as i64, act as i64));
            let held = ls.lt(f64::from(crate::sac_backward::LOG_STD_MIN)).logical_or(&ls.gt(f64::from(crate::sac_backward::LOG_STD_MAX))).sum(Kind::Int64).int64_value(&[]);
            assert!(held > 0 && held < (n * act) as i64, "{held} of {} log σ clamped", n * act);

            let alpha = sac.log_alpha.exp().double_value(&[0]) as f32;
            let rew: Vec<f32> = bt.rew.iter().zip(&bt.cost).map(|(&r, &c)| (r - penalty as f32 * c) * cfg.reward_scale as f32).collect();
            let inputs = Inputs { obs: &bt.obs, act: &bt.act, next: &bt.next_obs, rew: &rew, done: &bt.done, w: &bt.weight };
            tch::manual_seed(11);
            let (loss_a, td_a, ga) = autograd::critic_grads(&sac, &bt, penalty, f64::from(alpha));
            tch::manual_seed(11);
            let (loss_b, td_b) = sac.hand.critic_grads(&inputs, cfg.gamma as f32, alpha);
            let worst = max_rel(&ga, &grads(&sac, "critic/"), tol);
            eprintln!("obs {obs} act {act} batch {n}: critics' gradients within {worst:e} of their scale (tolerance {tol:e})");
            close(loss_b, loss_a, tol, "critic loss");
            // Per item, against the batch's largest TD error, as the gradients are against their
            // tensor's largest.
            let td = |v: &[f32]| vec![("td".to_string(), Tensor::from_slice(v))];
            let worst = max_rel(&td(&td_a), &td(&td_b), tol);
            eprintln!("obs {obs} act {act} batch {n}: TD errors within {worst:e} of their largest");

            tch::manual_seed(12);
            let (actor_a, ent_a, ga) = autograd::actor_grads(&sac, &bt, f64::from(alpha), 0.0);
            tch::manual_seed(12);
            let (actor_b, ent_b) = sac.hand.actor_grads(&inputs, alpha, sac.target_entropy as f32, 0.0);
            let (ga_actor, ga_alpha): (Vec<_>, Vec<_>) = ga.into_iter().partition(|(k, _)| k.starts_with("actor/"));
            let worst = max_rel(&ga_actor, &grads(&sac, "actor/"), tol);
            let g_alpha = ga_alpha[0].1.abs().max().double_value(&[]);
            let tol_alpha = tol + 0.113 * near_now.iter().sum::<i64>() as f64 / n as f64 / g_alpha;
            let worst_alpha = max_rel(&ga_alpha, &grads(&sac, "alpha/"), tol_alpha);
            eprintln!("obs {obs} act {act} batch {n}: actor's gradients within {worst:e} of their scale, log α's within {worst_alpha:e} (tolerance {tol_alpha:e}); {kept} of {n} rows kept");
            close(actor_b, actor_a, tol, "actor loss");
            close(ent_b, ent_a, tol + 0.113 * near_now.iter().sum::<i64>() as f64 / n as f64 / (1.0 + ent_a.abs()), "entropy");

            // With a fine-tuning's pull towards another actor (a second, independently drawn one).
            let dir = tempfile::tempdir().unwrap();
            tch::manual_seed(8);
            Sac::new(obs, act, cfg).unwrap().save_policy(dir.path()).unwrap();
            sac.set_reference(dir.path()).unwrap();
            tch::manual_seed(12);
            let (pulled_a, _, ga) = autograd::actor_grads(&sac, &bt, f64::from(alpha), 0.7);
            tch::manual_seed(12);
            let (pulled_b, _) = sac.hand.actor_grads(&inputs, alpha, sac.target_entropy as f32, 0.7);
            let ga_actor: Vec<_> = ga.into_iter().filter(|(k, _)| k.starts_with("actor/")).collect();
            let moved = max_rel(&ga_actor, &grads(&sac, "actor/"), tol);
            eprintln!("obs {obs} act {act} batch {n}: with a pull, the actor's gradients within {moved:e} of their scale");
            close(pulled_b, pulled_a, tol, "actor loss with a pull");
            assert!(pulled_a > actor_a, "the pull adds a positive term: {pulled_a} vs {actor_a}");

            let target: Vec<f32> = bt.act.iter().map(|a| 0.9 * a).collect();
            let (mse_a, ga) = autograd::imitation_grads(&sac, &bt.obs, &target);
            let sum_b = sac.hand.imitation(&bt.obs, &target, true);
            let worst = max_rel(&ga, &grads(&sac, "actor/"), tol);
            eprintln!("obs {obs} act {act} batch {n}: behaviour cloning's gradients within {worst:e} of their scale");
            close(sum_b / (n * act) as f64, mse_a, tol, "imitation loss");
            close(sac.imitation_mse(&bt.obs, &target), mse_a, tol, "imitation mse");
        }
    }

    /// Several whole updates from the same state and seed (ε drawn in the same order, so the
    /// same noise), through the same optimisers: every tensor the update changes, the
    /// statistics and the TD errors stay close to autograd's.
    #[test]
    fn hand_written_updates_track_autograd() {
        let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
        let (obs, act, n) = (80, 4, 64);
        let cfg = SacConfig { reward_scale: 10.0, alpha_init: 0.1, ..SacConfig::default() };
        let tol = tolerance((cfg.hidden as usize).max(n).max(obs + act));
        tch::manual_seed(7);
        let mut a = Sac::new(obs, act, cfg).unwrap();
        tch::manual_seed(7);
        let mut b = Sac::new(obs, act, cfg).unwrap();
        let start = params(&a);
        let batches: Vec<Batch> = (0..6).map(|k| batch(n, obs, act, 100 + k)).collect();
        tch::manual_seed(21);
        let ra: Vec<_> = batches.iter().map(|bt| autograd::update(&mut a, bt, 0.2)).collect();
        tch::manual_seed(21);
        let rb: Vec<_> = batches.iter().map(|bt| b.update(bt, 0.2)).collect();
        // Each update starts from parameters that the earlier ones moved a rounding apart:
        // the tolerance grows with the number of updates.
        for (k, ((sa, ta), (sb, tb))) in ra.iter().zip(&rb).enumerate() {
            let (what, tol) = (format!("update {k}"), tol * (k + 1) as f64);
            close(sb.critic_loss, sa.critic_loss, tol, &format!("{what}: critic loss"));
            close(sb.actor_loss, sa.actor_loss, tol, &format!("{what}: actor loss"));
            close(sb.alpha, sa.alpha, tol, &format!("{what}: α"));
            close(sb.entropy, sa.entropy, tol, &format!("{what}: entropy"));
            let scale = ta.iter().fold(0.0f32, |m, t| m.max(t.abs()));
            for (x, y) in tb.iter().zip(ta) {
                assert!((x - y).abs() <= tol as f32 * scale, "{what}: TD error hand-written {x} vs autograd {y}");
            }
        }
        // What each tensor moved, compared in norm. Adam divides a gradient by its own running
        // size, so an element whose gradient is within rounding of zero may step by ±lr either
        // way; such elements are few, and in norm they stay far below the whole tensor's move.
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
}
