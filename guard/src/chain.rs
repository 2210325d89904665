//! The dispatch loop through function calls: the co-simulation's twin in one process. Same
//! environment, same guard, same assessor, same optimiser; the processes add only the transport.

use crate::assess::{Decision, Guard, Optimiser};
use crate::security::{SecurityConfig, SecurityTrainer};
use crate::security_net::SecurityNet;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sa2co_ipc::{now_ns, Reason};
use sa2co_sim::env::StepResult;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, PeriodName, Result, Scenario};
use std::path::{Path, PathBuf};

/// What judges the agent's proposal before the switching rule ([`Guard::decide_with`]): the
/// exact AC power flow, SA2CO's frozen security-assessment network, or, while SA2CO trains, the
/// exact power flow teaching that network until it freezes ([`Learning`]). The optimiser's answer
/// and the hold command are always checked by the exact power flow. The guard process and
/// in-process runs share this, so both give the same verdicts.
pub enum Assessor {
    Exact,
    Network { net: Box<SecurityNet>, inj: Injections, pred: Vec<f64> },
    Learning(Box<Learning>),
}

impl Assessor {
    /// The network frozen in `dir` (`security.json`, `security.safetensors`) for this scenario's
    /// network, or the exact power flow without one.
    pub fn load(security: Option<&Path>, sc: &Scenario) -> anyhow::Result<Self> {
        let Some(dir) = security else { return Ok(Assessor::Exact) };
        Ok(Self::network(SecurityNet::load(dir)?, sc).map_err(|e| anyhow::anyhow!("the security network in {}: {e}", dir.display()))?)
    }

    fn network(net: SecurityNet, sc: &Scenario) -> anyhow::Result<Self> {
        let n_bus = sc.network.n_bus();
        let (inputs, worst) = (net.meta.in_mean.len(), net.meta.risk_bus.iter().max());
        anyhow::ensure!(
            inputs == 2 * n_bus && worst.is_none_or(|&b| b < n_bus),
            "it reads {inputs} inputs and watches bus index {worst:?}; {} has {n_bus} buses ({} inputs): it was trained on another network",
            sc.name,
            2 * n_bus
        );
        Ok(Assessor::Network { net: Box::new(net), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, pred: Vec::new() })
    }

    /// The verdict on a proposal for the present hour, and how many buses it puts outside the
    /// limits by this assessor (δ's count in the training reward): exact from the power flow,
    /// the high-risk buses predicted within the margin of a limit from the network, every bus
    /// for a proposal that is not admissible or whose power flow fails. The network sees only
    /// admissible proposals (finite, within bounds), as in training: it was never taught anything else.
    pub fn judge(&mut self, guard: &mut Guard, p: &[f64]) -> (Reason, usize) {
        if let Assessor::Learning(l) = self {
            let v = l.step(guard, p);
            if let Some(net) = l.frozen.take() {
                *self = Assessor::network(net, guard.env().scenario()).expect("a network trained on this scenario fits it");
            }
            return v;
        }
        let Assessor::Network { net, inj, pred } = self else { return guard.check_counted(p) };
        match guard.admissible(p) {
            Reason::Safe => {
                guard.env().injections_into(p, inj);
                let v = net.assess(inj, &guard.env().scenario().limits, pred);
                (if v.safe { Reason::Safe } else { Reason::VoltageLimits }, v.flagged)
            }
            r => (r, guard.env().scenario().network.n_bus()),
        }
    }

    /// [`judge`](Self::judge)'s verdict alone.
    pub fn assess(&mut self, guard: &mut Guard, p: &[f64]) -> Reason {
        self.judge(guard, p).0
    }

    /// [`Guard::decide`] with this assessor's verdict. `proposal` is `None` when the agent missed its deadline.
    pub fn decide(&mut self, guard: &mut Guard, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Decision {
        let reason = proposal.map_or(Reason::AgentLate, |p| self.assess(guard, p));
        guard.decide_with(proposal, reason, opt)
    }
}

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
    /// Set once, when the network freezes; [`Assessor::judge`] then turns into [`Assessor::Network`].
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
    fn step(&mut self, guard: &mut Guard, p: &[f64]) -> (Reason, usize) {
        let at = self.steps;
        self.steps += 1;
        let (verdict, bad) = guard.check_counted(p);
        if matches!(verdict, Reason::Safe | Reason::VoltageLimits) {
            guard.env().injections_into(p, &mut self.inj);
            self.trainer.observe(&self.inj, &guard.env().solution().vm_pu);
            self.trainer.train_step(&mut self.rng);
            if at % FREEZE_CHECK_STEPS == 0 && self.trainer.converged() {
                let limits = guard.env().scenario().limits;
                self.frozen = Some(self.trainer.save_frozen(&self.dir, &limits).expect("writing the frozen security network"));
            }
        }
        (verdict, bad)
    }

    pub fn save_state(&self, path: &Path) -> anyhow::Result<()> {
        self.trainer.save_state(path)
    }

    pub fn load_state(&mut self, path: &Path, steps: u64) -> anyhow::Result<()> {
        self.steps = steps;
        self.trainer.load_state(path)
    }
}

/// CLOCK_MONOTONIC, ns, at the points of a step where the co-simulation sends a message:
/// observation ready (state), proposal made (proposal), command decided (command), executed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stamps {
    pub observed: u64,
    pub proposed: u64,
    pub decided: u64,
    pub executed: u64,
}

/// What one step did.
pub struct ChainStep<'s> {
    pub step: u64,
    pub decision: &'s Decision,
    pub result: &'s StepResult,
    /// SoE of each ESS after the step.
    pub soe: &'s [f64],
    pub stamps: Stamps,
}

/// Runs `steps` hours from the start of the period. `propose(step, obs, out)` is the agent.
pub fn run(
    sc: &Scenario,
    period: PeriodName,
    steps: usize,
    assessor: &mut Assessor,
    opt: &mut dyn Optimiser,
    propose: &mut dyn FnMut(u64, &[f64], &mut [f64]),
    on_step: &mut dyn FnMut(&ChainStep),
) -> Result<()> {
    let mut env = Env::new(sc, period)?;
    let mut guard = Guard::new(sc, period)?;
    let mut obs = Vec::new();
    let mut p = vec![0.0; sc.ess.len()];
    for step in 0..steps as u64 {
        env.observe(&mut obs);
        let observed = now_ns();
        guard.verify(&obs)?;
        propose(step, &obs, &mut p);
        let proposed = now_ns();
        let decision = assessor.decide(&mut guard, Some(&p), opt);
        let decided = now_ns();
        let result = env.step(&decision.p_ess_mw)?;
        guard.commit(&decision.p_ess_mw)?;
        let stamps = Stamps { observed, proposed, decided, executed: now_ns() };
        on_step(&ChainStep { step, decision: &decision, result: &result, soe: env.soe(), stamps });
    }
    Ok(())
}
