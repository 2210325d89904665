//! The dispatch loop through function calls: the co-simulation's twin in one process. Same
//! environment, same guard, same assessor, same optimiser; the processes add only the transport.

use crate::assess::{Decision, Guard, Optimiser};
use crate::security_net::SecurityNet;
use sa2co_ipc::{now_ns, Reason};
use sa2co_sim::env::StepResult;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, PeriodName, Result, Scenario};
use std::path::Path;

/// What judges the agent's proposal before the switching rule ([`Guard::decide_with`]): the
/// exact AC power flow, or SA2CO's frozen security-assessment network. The optimiser's answer
/// and the hold command are always checked by the exact power flow. The guard process and
/// [`run`] share this, so both give the same verdicts.
pub enum Assessor {
    Exact,
    Network { net: Box<SecurityNet>, inj: Injections, pred: Vec<f64> },
}

impl Assessor {
    /// The network frozen in `dir` (`security.json`, `security.safetensors`) for this scenario's
    /// network, or the exact power flow without one.
    pub fn load(security: Option<&Path>, sc: &Scenario) -> anyhow::Result<Self> {
        let Some(dir) = security else { return Ok(Assessor::Exact) };
        let net = SecurityNet::load(dir)?;
        let n_bus = sc.network.n_bus();
        let (inputs, worst) = (net.meta.in_mean.len(), net.meta.risk_bus.iter().max());
        anyhow::ensure!(
            inputs == 2 * n_bus && worst.is_none_or(|&b| b < n_bus),
            "the security network in {} reads {inputs} inputs and watches bus index {worst:?}; {} has {n_bus} buses ({} inputs): it was trained on another network",
            dir.display(),
            sc.name,
            2 * n_bus
        );
        Ok(Assessor::Network { net: Box::new(net), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, pred: Vec::new() })
    }

    /// The verdict on a proposal for the present hour. The network sees only admissible
    /// proposals (finite, within bounds), as in training: it was never taught anything else.
    pub fn assess(&mut self, guard: &mut Guard, p: &[f64]) -> Reason {
        let Assessor::Network { net, inj, pred } = self else { return guard.check(p) };
        match guard.admissible(p) {
            Reason::Safe => {
                guard.env().injections_into(p, inj);
                if net.assess(inj, &guard.env().scenario().limits, pred).safe {
                    Reason::Safe
                } else {
                    Reason::VoltageLimits
                }
            }
            r => r,
        }
    }

    /// [`Guard::decide`] with this assessor's verdict. `proposal` is `None` when the agent missed its deadline.
    pub fn decide(&mut self, guard: &mut Guard, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Decision {
        let reason = proposal.map_or(Reason::AgentLate, |p| self.assess(guard, p));
        guard.decide_with(proposal, reason, opt)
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
