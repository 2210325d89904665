//! The assessor: the verdict on an agent's proposal before the switching rule. The exact AC power
//! flow, SA2CO's frozen security-assessment network (optionally with the exact power flow near the
//! limits), or, while SA2CO trains, a [`Learner`]: the exact power flow teaching that network
//! until it freezes. The learner is written on the training side (`sa2co-agent`), so this crate
//! and the guard binary do not link libtorch.

use crate::replica::{Check, Replica};
use crate::security_net::SecurityNet;
use anyhow::{Context, Result};
use sa2co_core::{AssessorConfig, Reason};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::scenario::Limits;
use sa2co_sim::Scenario;
use sa2co_store::{atomic, Checkpoint, RunFolder};
use std::path::Path;

/// The assessor's verdict on one proposal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Assessment {
    /// [`Reason::Safe`] passes the proposal; anything else sends the step to the fallback.
    pub reason: Reason,
    /// Buses outside the limits by this assessor (δ's count in the training reward): exact from
    /// the power flow, the high-risk buses predicted within the margin of a limit from the
    /// network, every bus for a proposal that is not admissible or whose power flow fails.
    pub flagged: usize,
    /// The verdict is the exact power flow's own (so verifying it again would repeat it).
    pub exact: bool,
}

/// An assessor that learns while it judges: SA2CO's security network in training (Algorithm 1
/// lines 8–13). Every verdict is the exact power flow's; once the network is good enough it is
/// handed over with [`take_frozen`](Learner::take_frozen) and the guard judges with it.
pub trait Learner: Send {
    /// The exact verdict on `p`, and whatever the learner learns from it.
    fn judge(&mut self, replica: &mut Replica, p: &[f64]) -> Check;
    /// The network, once, at the step it froze.
    fn take_frozen(&mut self) -> Option<SecurityNet>;
    /// At the end of a training run that ended before the network converged: freezes it as it
    /// stands, so the run still yields a deployable SA2CO; `None` when it has seen too little to
    /// be calibrated at all.
    fn freeze_unconverged(&self, limits: &Limits) -> Result<Option<SecurityNet>>;
    /// Proposals judged so far.
    fn steps(&self) -> u64;
    /// Running RMSE of its predictions (p.u.), once it has trained.
    fn running_rmse(&self) -> Option<f64>;
    /// Reseeds what it draws from (seed, episode), so a resumed run repeats an uninterrupted one.
    fn begin_episode(&mut self, episode: u64);
    /// Its state, into a checkpoint folder.
    fn save_state(&self, ck: &Checkpoint) -> Result<()>;
    /// Back to where [`save_state`](Learner::save_state) left it, `steps` judged.
    fn restore_state(&mut self, steps: u64, ck: &Checkpoint) -> Result<()>;
}

/// Where a learning assessor stands, kept in its checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearningProgress {
    pub steps: u64,
    pub frozen_at_step: Option<u64>,
}

pub enum Assessor {
    Exact,
    /// With `exact_band`, a proposal whose predicted voltages come within that many p.u. of a
    /// limit is judged by the exact power flow instead (the network's errors matter only there).
    /// `frozen_at_step`: the training step at which it froze, when it froze in this run.
    Network {
        net: Box<SecurityNet>,
        inj: Injections,
        pred: Vec<f64>,
        exact_band: Option<f64>,
        frozen_at_step: Option<u64>,
    },
    Learning(Box<dyn Learner>),
}

impl Assessor {
    /// The network frozen in `dir` (`security.json`, `security.safetensors`) for this scenario's
    /// network, or the exact power flow without one.
    pub fn load(security: Option<&Path>, sc: &Scenario) -> anyhow::Result<Self> {
        let Some(dir) = security else { return Ok(Assessor::Exact) };
        Self::network(SecurityNet::load(dir)?, sc, None).map_err(|e| anyhow::anyhow!("the security network in {}: {e}", dir.display()))
    }

    /// The assessor a configuration names, its network loaded and checked against this scenario.
    pub fn from_config(c: &AssessorConfig, sc: &Scenario) -> anyhow::Result<Self> {
        let net = Self::load(c.dir(), sc)?;
        net.with_exact_band(c.band_pu())
    }

    /// The hybrid guard: with a network, proposals predicted within `band` p.u. of a limit go to
    /// the exact power flow (`None`: the network alone). Refused without a network to hybridise.
    pub fn with_exact_band(mut self, band: Option<f64>) -> anyhow::Result<Self> {
        let Some(b) = band else { return Ok(self) };
        anyhow::ensure!(b.is_finite() && b >= 0.0, "the exact-check band must be a non-negative number of p.u., got {b}");
        match &mut self {
            Assessor::Network { exact_band, .. } => *exact_band = Some(b),
            _ => anyhow::bail!("an exact-check band needs a security network to go with (the exact power flow already checks everything)"),
        }
        Ok(self)
    }

    pub(crate) fn network(net: SecurityNet, sc: &Scenario, frozen_at_step: Option<u64>) -> anyhow::Result<Self> {
        let n_bus = sc.network.n_bus();
        let (inputs, worst) = (net.meta.in_mean.len(), net.meta.risk_bus.iter().max());
        anyhow::ensure!(
            inputs == 2 * n_bus && worst.is_none_or(|&b| b < n_bus),
            "it reads {inputs} inputs and watches bus index {worst:?}; {} has {n_bus} buses ({} inputs): it was trained on another network",
            sc.name,
            2 * n_bus
        );
        Ok(Assessor::Network { net: Box::new(net), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, pred: Vec::new(), exact_band: None, frozen_at_step })
    }

    /// The verdict on a proposal for the present hour. The network sees only admissible proposals
    /// (finite, within bounds), as in training: it was never taught anything else.
    pub fn assess(&mut self, replica: &mut Replica, p: &[f64]) -> Assessment {
        let exact = |c: Check| Assessment { reason: c.reason, flagged: c.violation.buses, exact: c.ran };
        match self {
            Assessor::Exact => exact(replica.check(p)),
            Assessor::Learning(l) => {
                let c = l.judge(replica, p);
                if let Some(net) = l.take_frozen() {
                    let at = l.steps() - 1;
                    *self = Assessor::network(net, replica.env().scenario(), Some(at)).expect("a network trained on this scenario fits it");
                }
                exact(c)
            }
            Assessor::Network { net, inj, pred, exact_band, .. } => {
                if let Err(reason) = replica.admissible(p) {
                    return Assessment { reason, flagged: replica.env().scenario().network.n_bus(), exact: false };
                }
                replica.env().injections_into(p, inj);
                let limits = replica.env().scenario().limits;
                let v = net.assess(inj, &limits, pred);
                let closest = (v.min_pred_pu - limits.vmin_pu).min(limits.vmax_pu - v.max_pred_pu);
                if exact_band.is_some_and(|band| !(closest >= band)) {
                    return exact(replica.check(p));
                }
                Assessment { reason: if v.safe { Reason::Safe } else { Reason::VoltageLimits }, flagged: v.flagged, exact: false }
            }
        }
    }

    /// (RMSE in p.u., frozen) of SA2CO's security network: running while it trains, held-out once frozen.
    pub fn security_state(&self) -> (Option<f64>, bool) {
        match self {
            Assessor::Learning(l) => (l.running_rmse(), false),
            Assessor::Network { net, .. } => (Some(net.meta.rmse_pu), true),
            Assessor::Exact => (None, false),
        }
    }

    /// The training step at which SA2CO's network froze in this run.
    pub fn frozen_at_step(&self) -> Option<u64> {
        match self {
            Assessor::Network { frozen_at_step, .. } => *frozen_at_step,
            _ => None,
        }
    }

    pub fn is_network(&self) -> bool {
        matches!(self, Assessor::Network { .. })
    }
}

/// The assessor's part of a checkpoint: where a learning assessor stands and its trainer's state.
pub fn save_assessor(a: &Assessor, ck: &Checkpoint) -> Result<()> {
    let frozen_at_step = a.frozen_at_step();
    let steps = match a {
        Assessor::Learning(l) => {
            l.save_state(ck)?;
            l.steps()
        }
        _ => 0,
    };
    atomic::write_bytes(&ck.guard(), serde_json::to_string_pretty(&LearningProgress { steps, frozen_at_step })?.as_bytes())?;
    Ok(())
}

/// Restores what [`save_assessor`] wrote; a network frozen before the checkpoint is loaded from `out/security/`.
pub fn restore_assessor(a: &mut Assessor, sc: &Scenario, out: &RunFolder, ck: &Checkpoint) -> Result<()> {
    let path = ck.guard();
    let p: LearningProgress = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)?;
    if p.frozen_at_step.is_some() {
        let net = out.security();
        let dir = net.dir();
        *a = Assessor::network(SecurityNet::load(dir)?, sc, p.frozen_at_step).with_context(|| format!("the security network in {}", dir.display()))?;
    } else if let Assessor::Learning(l) = a {
        l.restore_state(p.steps, ck)?;
    }
    Ok(())
}
