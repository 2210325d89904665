//! SA2CO's assessor while it trains. The in-process trainer ([`crate::trainer`]) and the training
//! guard process of `sa2co train --cosim` (`sa2co-guard-learn`) both use it, so both train the
//! same network the same way. It lives on the training side: the deployed guard only runs the
//! network once frozen.

use crate::security::SecurityTrainer;
use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sa2co_agent::train::SecurityConfig;
use sa2co_core::Reason;
use sa2co_guard::assess::Learner;
use sa2co_guard::security_net::SecurityNet;
use sa2co_guard::{Check, Replica};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Scenario;
use sa2co_store::Checkpoint;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// SA2CO's assessor while it trains (Algorithm 1 lines 8–13): the exact power flow judges each
/// proposal and its voltages teach the security network; once the network is good enough
/// ([`SecurityTrainer::converged`], checked every [`FREEZE_CHECK_STEPS`] steps) it is frozen into
/// `dir` and judges from then on.
pub struct Learning {
    trainer: SecurityTrainer,
    dir: PathBuf,
    seed: u64,
    rng: ChaCha8Rng,
    inj: Injections,
    /// Steps judged so far.
    steps: u64,
    /// Set once, when the network freezes; the guard's assessor then turns into its network.
    frozen: Option<SecurityNet>,
}

/// The held-out check is a pass over thousands of samples: every 4 simulated days is enough.
pub const FREEZE_CHECK_STEPS: u64 = 96;

impl Learning {
    /// A fresh network for the scenario's high-risk buses; its weights come from libtorch's
    /// generator, seeded here from `seed` alone, so it is the same whatever runs beside it.
    pub fn new(sc: &Scenario, cfg: SecurityConfig, dir: &Path, seed: u64) -> anyhow::Result<Self> {
        let risk = sa2co_guard::risk::high_risk_buses(sc)?;
        let risk_id = risk.iter().map(|&i| sc.network.buses[i].id).collect();
        tch::manual_seed(seed.wrapping_mul(7_919) as i64);
        let trainer = SecurityTrainer::new(sc.network.n_bus(), risk, risk_id, cfg);
        Ok(Learning { trainer, dir: dir.to_owned(), seed, rng: ChaCha8Rng::seed_from_u64(seed), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, steps: 0, frozen: None })
    }
}

/// The guard process's [`MakeLearner`](sa2co_guard::process::MakeLearner): a learning assessor
/// from the `security` part of a training run's config.json.
pub fn make(sc: &Scenario, security: &serde_json::Value, dir: &Path, seed: u64) -> Result<Box<dyn Learner>> {
    let cfg = SecurityConfig::deserialize(security).map_err(|e| anyhow::anyhow!("the run's security settings: {e}"))?;
    Ok(Box::new(Learning::new(sc, cfg, dir, seed)?))
}

impl Learner for Learning {
    fn begin_episode(&mut self, episode: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_mul(2_000_003).wrapping_add(episode));
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn running_rmse(&self) -> Option<f64> {
        self.trainer.running_rmse()
    }

    /// Exact assessment and, when the power flow has voltages to teach, one training step.
    fn judge(&mut self, replica: &mut Replica, p: &[f64]) -> Check {
        let at = self.steps;
        self.steps += 1;
        let c = replica.check(p);
        if matches!(c.reason, Reason::Safe | Reason::VoltageLimits) {
            replica.env().injections_into(p, &mut self.inj);
            self.trainer.observe(&self.inj, &replica.env().solution().vm_pu);
            self.trainer.train_step(&mut self.rng);
            if at.is_multiple_of(FREEZE_CHECK_STEPS) && self.trainer.converged() {
                let limits = replica.env().scenario().limits;
                self.frozen = Some(self.trainer.save_frozen(&self.dir, &limits).expect("writing the frozen security network"));
            }
        }
        c
    }

    fn freeze_unconverged(&self, limits: &sa2co_sim::scenario::Limits) -> Result<Option<SecurityNet>> {
        if self.trainer.holdout_errors().is_none() {
            return Ok(None);
        }
        Ok(Some(self.trainer.save_frozen(&self.dir, limits)?))
    }

    fn take_frozen(&mut self) -> Option<SecurityNet> {
        self.frozen.take()
    }

    fn save_state(&self, ck: &Checkpoint) -> Result<()> {
        self.trainer.save_state(&ck.security_trainer())
    }

    fn restore_state(&mut self, steps: u64, ck: &Checkpoint) -> Result<()> {
        self.steps = steps;
        self.trainer.load_state(&ck.security_trainer())
    }
}
