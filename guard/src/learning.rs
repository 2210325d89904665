//! SA2CO's assessor while it trains. The in-process trainer (`sa2co_agent::train`) and the guard
//! process of `sa2co train --cosim` both use it, so both train the same network the same way.

use crate::replica::{Check, Replica};
use crate::security::{SecurityConfig, SecurityTrainer};
use crate::security_net::SecurityNet;
use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sa2co_core::Reason;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Scenario;
use sa2co_store::Checkpoint;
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
    pub steps: u64,
    /// Set once, when the network freezes; [`Assessor::assess`] then turns into [`Assessor::Network`].
    frozen: Option<SecurityNet>,
}

/// The held-out check is a pass over thousands of samples: every 4 simulated days is enough.
pub const FREEZE_CHECK_STEPS: u64 = 96;

/// Where a learning assessor stands, kept in its checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearningProgress {
    pub steps: u64,
    pub frozen_at_step: Option<u64>,
}

impl Learning {
    /// A fresh network for the scenario's high-risk buses; its weights come from libtorch's
    /// generator, seeded here from `seed` alone, so it is the same whatever runs beside it.
    pub fn new(sc: &Scenario, cfg: SecurityConfig, dir: &Path, seed: u64) -> anyhow::Result<Self> {
        let risk = crate::risk::high_risk_buses(sc)?;
        let risk_id = risk.iter().map(|&i| sc.network.buses[i].id).collect();
        tch::manual_seed(seed.wrapping_mul(7_919) as i64);
        let trainer = SecurityTrainer::new(sc.network.n_bus(), risk, risk_id, cfg);
        Ok(Learning { trainer, dir: dir.to_owned(), seed, rng: ChaCha8Rng::seed_from_u64(seed), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, steps: 0, frozen: None })
    }

    /// Reseeds the minibatch sampler from (seed, episode), so a resumed run repeats an uninterrupted one.
    pub fn begin_episode(&mut self, episode: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_mul(2_000_003).wrapping_add(episode));
    }

    pub fn running_rmse(&self) -> Option<f64> {
        self.trainer.running_rmse()
    }

    /// Exact assessment and, when the power flow has voltages to teach, one training step.
    pub(crate) fn judge(&mut self, replica: &mut Replica, p: &[f64]) -> Check {
        let at = self.steps;
        self.steps += 1;
        let c = replica.check(p);
        if matches!(c.reason, Reason::Safe | Reason::VoltageLimits) {
            replica.env().injections_into(p, &mut self.inj);
            self.trainer.observe(&self.inj, &replica.env().solution().vm_pu);
            self.trainer.train_step(&mut self.rng);
            if at % FREEZE_CHECK_STEPS == 0 && self.trainer.converged() {
                let limits = replica.env().scenario().limits;
                self.frozen = Some(self.trainer.save_frozen(&self.dir, &limits).expect("writing the frozen security network"));
            }
        }
        c
    }

    /// At the end of a training run that ended before the network converged: freezes it as it
    /// stands (its held-out RMSE and margin go into `security.json` as always), so the run still
    /// yields a deployable SA2CO; `None` when it has seen too little to be calibrated at all.
    pub fn freeze_unconverged(&self, limits: &sa2co_sim::scenario::Limits) -> Result<Option<SecurityNet>> {
        if self.trainer.holdout_errors().is_none() {
            return Ok(None);
        }
        Ok(Some(self.trainer.save_frozen(&self.dir, limits)?))
    }

    pub(crate) fn take_frozen(&mut self) -> Option<SecurityNet> {
        self.frozen.take()
    }

    /// The trainer's state, into a checkpoint folder.
    pub(crate) fn save_state(&self, ck: &Checkpoint) -> Result<()> {
        self.trainer.save_state(&ck.security_trainer())
    }

    /// Back to where [`save_state`](Self::save_state) left it, `steps` judged.
    pub(crate) fn restore_state(&mut self, steps: u64, ck: &Checkpoint) -> Result<()> {
        self.steps = steps;
        self.trainer.load_state(&ck.security_trainer())
    }
}
