//! What a run is set against, computed in the launcher's own process: the same steps with every
//! ESS idle, and the same dispatch loop through function calls (`--profile`).

use super::record::{in_process_record, Hops, Latency};
use anyhow::Result;
use sa2co_agent::policy::{Observation, Spec};
use sa2co_guard::in_process;
use sa2co_guard::{Assessor, Guard, LocalSolver, Mode};
use sa2co_sim::env::RunSummary;
use sa2co_sim::{Env, PeriodName, Scenario};
use std::collections::BTreeMap;

/// The same steps with every ESS idle, in this process.
pub fn uncontrolled(sc: &Scenario, period: PeriodName, steps: usize) -> Result<RunSummary> {
    let mut env = Env::new(sc, period)?;
    let idle = vec![0.0; sc.ess.len()];
    let mut s = RunSummary::new();
    for _ in 0..steps {
        if env.done() {
            env.rewind();
        }
        s.record(&env.step(&idle)?);
    }
    Ok(s)
}

/// The dispatch loop through function calls, timed at the points where the processes send.
pub fn in_process(sc: &Scenario, period: PeriodName, steps: usize, spec: &Spec, assessor: Assessor, mode: Mode) -> Result<BTreeMap<&'static str, Latency>> {
    let mut policy = spec.build()?;
    let layout = Env::new(sc, period)?.layout();
    let mut opt = LocalSolver::new(sc)?;
    let mut hops = Hops::default();
    let mut guard = Guard::new(sc, period, assessor, mode)?;
    in_process::run(&mut guard, steps, &mut opt, &mut |step, obs, out| policy.act(&Observation { step, obs, layout }, out), &mut |s| in_process_record(&mut hops, &s.stamps))?;
    Ok(hops.latencies())
}
