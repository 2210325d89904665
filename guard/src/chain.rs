//! The dispatch loop through function calls: the co-simulation's twin in one process. Same
//! environment, same guard, same assessor, same optimiser; the processes add only the transport.

use crate::assess::{Decision, Guard, Optimiser};
pub use crate::learning::Learning;
use crate::security_net::SecurityNet;
use sa2co_ipc::{now_ns, Reason};
use sa2co_sim::env::StepResult;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, PeriodName, Result, Scenario};
use std::path::Path;

/// What judges the agent's proposal before the switching rule ([`Guard::decide_with`]): the
/// exact AC power flow, SA2CO's frozen security-assessment network, or, while SA2CO trains, the
/// exact power flow teaching that network until it freezes ([`Learning`]). The optimiser's answer
/// and the hold command are always checked by the exact power flow. The guard process and
/// in-process runs share this, so both give the same verdicts.
pub enum Assessor {
    Exact,
    /// With `exact_band`, a proposal whose predicted voltages come within that many p.u. of a
    /// limit is judged by the exact power flow instead (the network's errors matter only there);
    /// `exact_checks` counts those.
    Network {
        net: Box<SecurityNet>,
        inj: Injections,
        pred: Vec<f64>,
        exact_band: Option<f64>,
        exact_checks: u64,
    },
    Learning(Box<Learning>),
}

impl Assessor {
    /// The network frozen in `dir` (`security.json`, `security.safetensors`) for this scenario's
    /// network, or the exact power flow without one.
    pub fn load(security: Option<&Path>, sc: &Scenario) -> anyhow::Result<Self> {
        let Some(dir) = security else { return Ok(Assessor::Exact) };
        Ok(Self::network(SecurityNet::load(dir)?, sc).map_err(|e| anyhow::anyhow!("the security network in {}: {e}", dir.display()))?)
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

    pub(crate) fn network(net: SecurityNet, sc: &Scenario) -> anyhow::Result<Self> {
        let n_bus = sc.network.n_bus();
        let (inputs, worst) = (net.meta.in_mean.len(), net.meta.risk_bus.iter().max());
        anyhow::ensure!(
            inputs == 2 * n_bus && worst.is_none_or(|&b| b < n_bus),
            "it reads {inputs} inputs and watches bus index {worst:?}; {} has {n_bus} buses ({} inputs): it was trained on another network",
            sc.name,
            2 * n_bus
        );
        Ok(Assessor::Network { net: Box::new(net), inj: Injections { p_mw: Vec::new(), q_mvar: Vec::new() }, pred: Vec::new(), exact_band: None, exact_checks: 0 })
    }

    /// The verdict on a proposal for the present hour, and how many buses it puts outside the
    /// limits by this assessor (δ's count in the training reward): exact from the power flow,
    /// the high-risk buses predicted within the margin of a limit from the network, every bus
    /// for a proposal that is not admissible or whose power flow fails. The network sees only
    /// admissible proposals (finite, within bounds), as in training: it was never taught anything else.
    pub fn judge(&mut self, guard: &mut Guard, p: &[f64]) -> (Reason, usize) {
        if let Assessor::Learning(l) = self {
            let v = l.judge(guard, p);
            if let Some(net) = l.take_frozen() {
                *self = Assessor::network(net, guard.env().scenario()).expect("a network trained on this scenario fits it");
            }
            return v;
        }
        let Assessor::Network { net, inj, pred, exact_band, exact_checks } = self else { return guard.check_counted(p) };
        match guard.admissible(p) {
            Reason::Safe => {
                guard.env().injections_into(p, inj);
                let limits = guard.env().scenario().limits;
                let v = net.assess(inj, &limits, pred);
                let closest = (v.min_pred_pu - limits.vmin_pu).min(limits.vmax_pu - v.max_pred_pu);
                if exact_band.is_some_and(|band| !(closest >= band)) {
                    *exact_checks += 1;
                    return guard.check_counted(p);
                }
                (if v.safe { Reason::Safe } else { Reason::VoltageLimits }, v.flagged)
            }
            r => (r, guard.env().scenario().network.n_bus()),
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// With a band wider than any voltage can lie from a limit, the hybrid guard judges every
    /// proposal by the exact power flow, so its verdicts and counts are the exact assessor's.
    #[test]
    fn a_wide_hybrid_band_is_the_exact_power_flow() {
        let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
        let dir = sa2co_sim::data_dir().join("../models/ieee33-sa2co/security");
        let mut hybrid = Assessor::load(Some(&dir), &sc).unwrap().with_exact_band(Some(1.0)).unwrap();
        let mut exact = Assessor::Exact;
        let mut guard = Guard::new(&sc, PeriodName::Train).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut judged, mut unsafe_seen) = (0, 0);
        for _ in 0..120 {
            let bounds = guard.env().bounds();
            for _ in 0..4 {
                let p: Vec<f64> = bounds.iter().map(|&(lo, hi)| if rng.gen_bool(0.3) { hi } else { rng.gen_range(lo..=hi) }).collect();
                let v = exact.judge(&mut guard, &p);
                assert_eq!(hybrid.judge(&mut guard, &p), v);
                judged += 1;
                unsafe_seen += usize::from(v.0 != Reason::Safe);
            }
            guard.commit(&vec![0.0; bounds.len()]).unwrap();
        }
        assert!(unsafe_seen > 0, "the draws include unsafe proposals");
        let Assessor::Network { exact_checks, .. } = hybrid else { unreachable!() };
        assert_eq!(exact_checks, judged);
    }
}
