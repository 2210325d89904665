//! The frozen security network as a judge, scored against the exact AC power flow over a period:
//! how far its voltages are off (RMSE) and how often its verdict differs from the power flow's
//! (false negatives: unsafe proposals it would pass; false positives: safe ones it would send to
//! the optimiser).
//!
//! Each hour it judges the agent's proposal (when one is given), the two extremes (every ESS at
//! its charge bound, every ESS at its discharge bound: the proposals most likely to break a
//! limit) and `random_per_hour` proposals drawn uniformly within the bounds. The grid then moves
//! on with the agent's proposal if the power flow finds it safe, else with zero power; or, given
//! a guard to follow, with what that guard decides for the agent's proposal (the paper's guard
//! executes its network's false negatives, so their count predicts that run's unsafe hours).

use crate::fallback::Optimiser;
use crate::rule::Guard;
use crate::security_net::SecurityNet;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, PeriodName, Result, Scenario};
use serde::Serialize;

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct JudgeReport {
    pub proposals: usize,
    /// Proposals the exact power flow puts outside the limits.
    pub unsafe_exact: usize,
    pub false_negatives: usize,
    pub false_positives: usize,
    /// The agent's proposals alone (the first candidate of each hour).
    pub agent_unsafe_exact: usize,
    pub agent_false_negatives: usize,
    /// FN / unsafe and FP / safe.
    pub fn_rate: f64,
    pub fp_rate: f64,
    /// Over every (proposal, high-risk bus), p.u.
    pub rmse_pu: f64,
    pub max_abs_error_pu: f64,
    pub margin_pu: f64,
}

/// Scores `net` over the whole `period`. `agent` writes the agent's proposal for the present
/// state (MW), or is `None` to judge only the extremes and the random draws.
pub fn judge(
    sc: &Scenario,
    period: PeriodName,
    net: &mut SecurityNet,
    mut agent: Option<&mut dyn FnMut(&Env, &mut [f64])>,
    random_per_hour: usize,
    seed: u64,
    mut follow: Option<(&mut Guard, &mut dyn Optimiser)>,
) -> Result<JudgeReport> {
    let mut env = Env::new(sc, period)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = sc.ess.len();
    let mut inj = Injections { p_mw: Vec::new(), q_mvar: Vec::new() };
    let (mut pred, mut cands) = (Vec::new(), Vec::new());
    let mut r = JudgeReport { margin_pu: net.meta.margin_pu, ..Default::default() };
    let mut sq = 0.0;
    let mut count = 0usize;
    while !env.done() {
        let bounds = env.bounds();
        cands.clear();
        if let Some(a) = agent.as_mut() {
            let mut p = vec![0.0; n];
            a(&env, &mut p);
            cands.push(p);
        }
        cands.push(bounds.iter().map(|b| b.1).collect());
        cands.push(bounds.iter().map(|b| b.0).collect());
        for _ in 0..random_per_hour {
            cands.push(bounds.iter().map(|&(lo, hi)| rng.gen_range(lo..=hi)).collect());
        }
        let mut next = vec![0.0; n];
        for (i, p) in cands.iter().enumerate() {
            let exact_safe = sc.limits.violations(&env.power_flow(p)?.vm_pu) == 0;
            let vm = &env.solution().vm_pu;
            env.injections_into(p, &mut inj);
            let v = net.assess(&inj, &sc.limits, &mut pred);
            for (&bus, &y) in net.meta.risk_bus.iter().zip(&pred) {
                let e = y - vm[bus];
                sq += e * e;
                count += 1;
                r.max_abs_error_pu = r.max_abs_error_pu.max(e.abs());
            }
            r.proposals += 1;
            r.unsafe_exact += usize::from(!exact_safe);
            r.false_negatives += usize::from(!exact_safe && v.safe);
            r.false_positives += usize::from(exact_safe && !v.safe);
            if i == 0 && agent.is_some() {
                r.agent_unsafe_exact += usize::from(!exact_safe);
                r.agent_false_negatives += usize::from(!exact_safe && v.safe);
                if exact_safe {
                    next.clone_from(p);
                }
            }
        }
        if let (Some((guard, opt)), true) = (follow.as_mut(), agent.is_some()) {
            next = guard.step(Some(&cands[0]), *opt)?.decision.p_ess_mw;
        }
        env.step(&next)?;
    }
    r.rmse_pu = (sq / count.max(1) as f64).sqrt();
    r.fn_rate = r.false_negatives as f64 / r.unsafe_exact.max(1) as f64;
    r.fp_rate = r.false_positives as f64 / (r.proposals - r.unsafe_exact).max(1) as f64;
    Ok(r)
}
