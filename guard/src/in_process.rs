//! The dispatch loop through function calls: the co-simulation's twin in one process. Same
//! environment, same guard, same optimiser; the processes add only the transport.

use crate::fallback::Optimiser;
use crate::rule::{Decision, Guard};
use sa2co_ipc::now_ns;
use sa2co_sim::env::StepResult;
use sa2co_sim::{Env, Result};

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

/// Runs `steps` hours from where `guard`'s replica stands (a new guard: the start of its period).
/// `propose(step, obs, out)` is the agent.
pub fn run(guard: &mut Guard, steps: usize, opt: &mut dyn Optimiser, propose: &mut dyn FnMut(u64, &[f64], &mut [f64]), on_step: &mut dyn FnMut(&ChainStep)) -> Result<()> {
    let sc = guard.replica().scenario();
    let mut env = Env::new(sc, guard.replica().period())?;
    let mut obs = Vec::new();
    let mut p = vec![0.0; sc.ess.len()];
    for step in 0..steps as u64 {
        env.observe(&mut obs);
        let observed = now_ns();
        guard.replica_mut().sync(&obs)?;
        propose(step, &obs, &mut p);
        let proposed = now_ns();
        let (mut decided, mut executed, mut result) = (0, 0, None);
        let t = guard.step_then(Some(&p), opt, |d| {
            decided = now_ns();
            result = Some(env.step(&d.p_ess_mw)?);
            executed = now_ns();
            Ok::<_, sa2co_sim::SimError>(())
        })?;
        let result = result.expect("the command was executed");
        let stamps = Stamps { observed, proposed, decided, executed };
        on_step(&ChainStep { step, decision: &t.decision, result: &result, soe: env.soe(), stamps });
    }
    Ok(())
}
