//! The agent process of the co-simulation, on the agent SDK ([`sa2co_ipc::agent`]): reads each
//! grid state, proposes with a [`Policy`] (the learning agent of `sa2co train --cosim` is `sa2co-learn`'s), wakes the guard.
//! It keeps no state between steps besides the policy's own, so it can be killed or swapped at
//! any moment; the guard covers the steps it misses.

use crate::policy::{Observation, Policy};
use sa2co_ipc::agent::AgentSession;
use sa2co_ipc::args::AgentArgs;
use sa2co_ipc::service::Error;

/// The session of an agent process, this one's or the learning agent's (`sa2co-learn`).
pub fn open(a: AgentArgs) -> sa2co_ipc::agent::AgentSessionBuilder {
    AgentSession::builder(a.run).generation(a.generation).spin(a.spin)
}

/// Serves until SIGTERM/SIGINT; returns the number of proposals sent.
pub fn serve(a: AgentArgs, policy: &mut dyn Policy) -> Result<u64, Error> {
    let mut session = open(a).open()?;
    let mut out = Vec::new();
    let mut sent = 0;
    while let Some(s) = session.next_state()? {
        out.resize(s.layout.n_ess, 0.0);
        policy.act(&Observation { step: s.step, obs: s.observation(), layout: s.layout }, &mut out);
        session.propose(&s, &out)?;
        sent += 1;
    }
    Ok(sent)
}

/// The `sa2co-agent` process: serves the policy its arguments name. It never learns (that is
/// `sa2co-agent-learn`), and its crate links no libtorch.
pub fn main() -> anyhow::Result<()> {
    let a: sa2co_ipc::args::PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent", "Proposes ESS powers for each grid state of a co-simulated run");
    if let Some(dir) = &a.learn {
        anyhow::bail!("--learn {}: sa2co-agent serves a policy; the learning agent is sa2co-agent-learn (cargo's `train` feature)", dir.display());
    }
    let spec: crate::policy::Spec = a.policy.parse().map_err(|e| anyhow::anyhow!("--policy {}: {e}", a.policy))?;
    serve(a.agent, spec.build()?.as_mut())?;
    Ok(())
}
