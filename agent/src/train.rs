//! Training in one process (Algorithm 1 for SA2CO, and the SAC and ACPF-SAC baselines).
//!
//! Each step: the agent proposes; the assessor judges (SA2CO: the exact AC power flow while the
//! security network trains, the network once it is frozen; ACPF-SAC: always the exact power
//! flow; SAC: nothing); an unsafe proposal is replaced by the optimiser's command (or the hold
//! command); the grid executes; every executed command is checked by the exact power flow.
//!
//! What the replay stores: the agent's own proposal `a_t` (not the executed command), with
//! r_t = −(cost of the executed command / C_W + δ_t), where δ_t = penalty × the number of buses
//! the *proposal* puts outside the limits, as judged by the assessor in use (exact count from the
//! power flow; from the network, the high-risk buses predicted within the margin of a limit).
//! If δ counted only the executed command, which the guard has already made safe, the agent
//! would never learn that its proposal was unsafe. Plain SAC, unguarded, is penalised for the
//! violations of what it executed, which is its proposal.
//!
//! Every episode reseeds libtorch and the sampler from (seed, episode), and checkpoints are
//! taken at episode ends with the whole training state, so `--resume` repeats an uninterrupted
//! run exactly.

use crate::replay::{Batch, PrioritizedReplay};
use crate::sac::{Sac, SacConfig, UpdateStats};
use crate::security::{SecurityConfig, SecurityTrainer};
use crate::{action_to_power, power_to_action};
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sa2co_guard::security_net::SecurityNet;
use sa2co_guard::{Guard, LocalSolver};
use sa2co_ipc::{Reason, Source};
use sa2co_sim::atomic;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{PeriodName, Scenario};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    Sa2co,
    AcpfSac,
    Sac,
}

impl std::str::FromStr for Algo {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sa2co" => Ok(Algo::Sa2co),
            "acpf-sac" => Ok(Algo::AcpfSac),
            "sac" => Ok(Algo::Sac),
            _ => Err(format!("unknown algorithm '{s}' (sa2co, acpf-sac, sac)")),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub scenario: PathBuf,
    pub algo: Algo,
    pub episodes: usize,
    pub seed: u64,
    pub checkpoint_every: usize,
    pub sac: SacConfig,
    pub security: SecurityConfig,
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub episode: usize,
    pub reward: f64,
    pub cost_per_day: f64,
    /// Proposals the assessor judged unsafe (or, for SAC, proposals that broke a limit).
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
}

/// Where training stands, written with every checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Progress {
    episodes_done: usize,
    env_steps: u64,
    frozen_at_step: Option<u64>,
}

pub struct Trainer<'a> {
    pub cfg: TrainConfig,
    sc: &'a Scenario,
    out: PathBuf,
    sac: Sac,
    replay: PrioritizedReplay,
    security: Option<SecurityTrainer>,
    frozen: Option<SecurityNet>,
    device: tch::Device,
    progress: Progress,
    pub metrics: Vec<EpisodeMetrics>,
}

impl<'a> Trainer<'a> {
    /// A new run in `out`, or the continuation of the one there when `resume`. SAC's networks
    /// live on `device`; the security network is small enough to stay on the CPU.
    pub fn new(sc: &'a Scenario, cfg: TrainConfig, out: &Path, resume: bool, device: tch::Device) -> Result<Self> {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let env = sa2co_sim::Env::new(sc, PeriodName::Train)?;
        let (obs_dim, act_dim) = (env.layout().len(), sc.ess.len());
        let risk = sa2co_guard::risk::high_risk_buses(sc)?;
        let risk_id = risk.iter().map(|&i| sc.network.buses[i].id).collect();
        // The initial weights come from libtorch's generator: seed it, so a run depends on its seed alone.
        tch::manual_seed(cfg.seed as i64);
        let security = (cfg.algo == Algo::Sa2co).then(|| SecurityTrainer::new(sc.network.n_bus(), risk, risk_id, cfg.security));
        let mut t = Trainer {
            sac: Sac::new(obs_dim, act_dim, cfg.sac, device)?,
            device,
            replay: PrioritizedReplay::new(cfg.sac.buffer, obs_dim, act_dim, cfg.sac.per_alpha),
            cfg,
            sc,
            out: out.to_owned(),
            security,
            frozen: None,
            progress: Progress { episodes_done: 0, env_steps: 0, frozen_at_step: None },
            metrics: Vec::new(),
        };
        if resume {
            t.restore().with_context(|| format!("resuming from {}", out.display()))?;
        } else {
            atomic::write_bytes(&out.join("config.json"), serde_json::to_string_pretty(&t.cfg)?.as_bytes())?;
        }
        Ok(t)
    }

    fn ckpt(&self) -> PathBuf {
        self.out.join("checkpoint")
    }

    pub fn episodes_done(&self) -> usize {
        self.progress.episodes_done
    }

    /// Trains until `cfg.episodes`, calling `on_episode` after each; `Break` checkpoints and
    /// stops there, so `--resume` goes on from that episode.
    pub fn run(&mut self, mut on_episode: impl FnMut(&EpisodeMetrics) -> ControlFlow<()>) -> Result<()> {
        while self.progress.episodes_done < self.cfg.episodes {
            let m = self.episode()?;
            let flow = on_episode(&m);
            self.metrics.push(m);
            self.progress.episodes_done += 1;
            self.write_metrics()?;
            let e = self.progress.episodes_done;
            if e % self.cfg.checkpoint_every == 0 || e == self.cfg.episodes || flow.is_break() {
                self.checkpoint()?;
            }
            if flow.is_break() {
                return Ok(());
            }
        }
        self.sac.save_policy(&self.out.join("policy"))?;
        Ok(())
    }

    fn episode(&mut self) -> Result<EpisodeMetrics> {
        let e = self.progress.episodes_done as u64;
        tch::manual_seed((self.cfg.seed.wrapping_mul(10_007) + e) as i64);
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed.wrapping_mul(1_000_003).wrapping_add(e));
        let sc = self.sc;
        let mut guard = Guard::new(sc, PeriodName::Train)?;
        let mut opt = LocalSolver::new(sc).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
        let limits = sc.limits;
        let penalty = sc.reward.violation_penalty;
        let n = sc.ess.len();
        let (mut obs, mut next_obs) = (Vec::new(), Vec::new());
        let (mut a, mut p) = (vec![0.0; n], vec![0.0; n]);
        let mut inj = Injections { p_mw: Vec::new(), q_mvar: Vec::new() };
        let mut pred = Vec::new();
        let mut batch = Batch::default();
        let mut m = EpisodeMetrics {
            episode: e as usize + 1,
            reward: 0.0,
            cost_per_day: 0.0,
            unsafe_proposals: 0,
            overrides: 0,
            holds: 0,
            infeasible: 0,
            unsafe_executed: 0,
            guard_rmse: None,
            guard_frozen: self.frozen.is_some(),
            alpha: 0.0,
            critic_loss: 0.0,
            steps_per_s: 0.0,
            wall_s: 0.0,
        };
        let mut last = UpdateStats::default();
        let mut cost = 0.0;
        let t0 = Instant::now();
        let total_steps = (self.cfg.episodes * guard.env().hours()) as f64;
        while !guard.env().done() {
            guard.env().observe(&mut obs);
            self.sac.norm.update(&obs);
            let bounds = guard.env().bounds();
            if (self.progress.env_steps as usize) < self.cfg.sac.warmup {
                a.iter_mut().for_each(|x| *x = rng.gen_range(-1.0..1.0));
            } else {
                a.copy_from_slice(&self.sac.act(&obs, false));
            }
            for k in 0..n {
                p[k] = action_to_power(a[k], bounds[k].0, bounds[k].1);
            }
            // Assess the proposal: (verdict, δ's bus count).
            let (verdict, bad) = match self.cfg.algo {
                Algo::Sac => (Reason::Safe, 0),
                _ if guard.admissible(&p) != Reason::Safe => (guard.admissible(&p), sc.network.n_bus()),
                Algo::AcpfSac => self.exact(&mut guard, &p, &mut inj, &mut rng),
                Algo::Sa2co => match &mut self.frozen {
                    Some(net) => {
                        guard.env().injections_into(&p, &mut inj);
                        let v = net.assess(&inj, &limits, &mut pred);
                        (if v.safe { Reason::Safe } else { Reason::VoltageLimits }, v.flagged)
                    }
                    None => self.exact(&mut guard, &p, &mut inj, &mut rng),
                },
            };
            let d = guard.decide_with(Some(&p), verdict, &mut opt);
            m.unsafe_proposals += usize::from(verdict != Reason::Safe);
            match d.source {
                Source::Agent => {}
                Source::Optimiser => m.overrides += 1,
                Source::Hold => {
                    m.holds += 1;
                    m.infeasible += usize::from(d.hold_reason == Reason::SolverInfeasible);
                }
            }
            let r = guard.commit(&d.p_ess_mw)?;
            m.unsafe_executed += usize::from(r.violations > 0);
            cost += r.cost_gbp;
            let bad = if self.cfg.algo == Algo::Sac { r.violations } else { bad };
            let reward = -(r.cost_gbp / sc.reward.cost_scale_gbp + penalty * bad as f64);
            m.reward += reward;
            guard.env().observe(&mut next_obs);
            let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            let stored: Vec<f32> = if self.cfg.algo == Algo::Sac {
                f(&a)
            } else {
                // Store the proposal, as an action in [−1, 1] (non-finite proposals as the executed command).
                a.iter().zip(&d.p_ess_mw).zip(&bounds).map(|((&x, &pe), &(lo, hi))| if x.is_finite() { x as f32 } else { power_to_action(pe, lo, hi) as f32 }).collect()
            };
            self.replay.push(&f(&obs), &stored, reward as f32, &f(&next_obs), r.done);
            self.progress.env_steps += 1;
            if self.replay.len() >= self.cfg.sac.warmup.max(self.cfg.sac.batch) {
                let frac = self.progress.env_steps as f64 / total_steps;
                let beta = self.cfg.sac.per_beta0 + (1.0 - self.cfg.sac.per_beta0) * frac.min(1.0);
                last = self.sac.train_step(&mut self.replay, beta, &mut rng, &mut batch);
            }
        }
        if let Some(sec) = &self.security {
            m.guard_rmse = sec.running_rmse();
        }
        if let (Some(net), true) = (&self.frozen, self.security.is_none()) {
            m.guard_rmse = Some(net.meta.rmse_pu);
        }
        m.guard_frozen = self.frozen.is_some();
        let hours = guard.env().hours();
        m.cost_per_day = cost / (hours as f64 / 24.0);
        m.alpha = last.alpha;
        m.critic_loss = last.critic_loss;
        m.wall_s = t0.elapsed().as_secs_f64();
        m.steps_per_s = hours as f64 / m.wall_s;
        Ok(m)
    }

    /// Exact assessment of a proposal; while the security network is training it learns from it
    /// and is frozen as soon as it is good enough.
    fn exact(&mut self, guard: &mut Guard, p: &[f64], inj: &mut Injections, rng: &mut ChaCha8Rng) -> (Reason, usize) {
        let verdict = guard.check(p);
        let vm = &guard.env().solution().vm_pu;
        let bad = if verdict == Reason::PowerFlowFailed { vm.len() } else { self.sc.limits.violations(vm) };
        if let (Some(sec), Reason::Safe | Reason::VoltageLimits) = (&mut self.security, verdict) {
            guard.env().injections_into(p, inj);
            sec.observe(inj, &guard.env().solution().vm_pu);
            sec.train_step(rng);
            // The held-out check is a pass over thousands of samples: every 4 simulated days is enough.
            if self.progress.env_steps % 96 == 0 && sec.converged() {
                let dir = self.out.join("security");
                self.frozen = Some(sec.save_frozen(&dir, &self.sc.limits).expect("writing the frozen security network"));
                self.progress.frozen_at_step = Some(self.progress.env_steps);
                self.security = None;
            }
        }
        (verdict, bad)
    }

    fn write_metrics(&self) -> Result<()> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for m in &self.metrics {
            w.serialize(m)?;
        }
        atomic::write_bytes(&self.out.join("metrics.csv"), &w.into_inner()?)?;
        Ok(())
    }

    /// Writes the whole state into `checkpoint.tmp/`, then swaps it in for `checkpoint/`.
    fn checkpoint(&self) -> Result<()> {
        let tmp = self.out.join("checkpoint.tmp");
        let old = self.out.join("checkpoint.old");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp)?;
        self.sac.save(&tmp.join("sac"))?;
        self.replay.save(&tmp.join("replay.safetensors"))?;
        if let Some(sec) = &self.security {
            sec.save_state(&tmp.join("security_state.safetensors"))?;
        }
        atomic::write_bytes(&tmp.join("progress.json"), serde_json::to_string_pretty(&self.progress)?.as_bytes())?;
        atomic::sync_tree(&tmp)?;
        let ck = self.ckpt();
        let _ = std::fs::remove_dir_all(&old);
        if ck.exists() {
            std::fs::rename(&ck, &old)?;
        }
        std::fs::rename(&tmp, &ck)?;
        atomic::sync_dir(&self.out)?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    fn restore(&mut self) -> Result<()> {
        // What a kill during a write left: the checkpoint folder is renamed whole, files atomically.
        atomic::remove_stale(&self.out)?;
        let mut ck = self.ckpt();
        if !ck.exists() && self.out.join("checkpoint.old").exists() {
            ck = self.out.join("checkpoint.old"); // a crash between the two renames
        }
        let path = ck.join("progress.json");
        self.progress = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("no checkpoint: {}", path.display()))?)?;
        self.sac = Sac::load(&ck.join("sac"), self.device)?;
        self.replay = PrioritizedReplay::load(&ck.join("replay.safetensors"))?;
        if self.progress.frozen_at_step.is_some() {
            self.frozen = Some(SecurityNet::load(&self.out.join("security"))?);
            self.security = None;
        } else if let Some(sec) = &mut self.security {
            sec.load_state(&ck.join("security_state.safetensors"))?;
        }
        let mut rdr = csv::Reader::from_path(self.out.join("metrics.csv"))?;
        self.metrics = rdr.deserialize().collect::<Result<Vec<EpisodeMetrics>, _>>()?;
        self.metrics.truncate(self.progress.episodes_done);
        Ok(())
    }
}
