//! The agent process of the co-simulation, on the agent SDK ([`sa2co_ipc::agent`]): reads each
//! grid state, proposes with a [`Policy`] (or, while training, a learner: `sa2co train --cosim`), wakes the guard.
//! It keeps no state between steps besides the policy's own, so it can be killed or swapped at
//! any moment; the guard covers the steps it misses.

use crate::policy::{Observation, Policy};
use sa2co_ipc::agent::AgentSession;
use sa2co_ipc::args::AgentArgs;
use sa2co_ipc::service::Error;

#[cfg(feature = "train")]
mod learning;
#[cfg(feature = "train")]
pub use learning::serve_learning;

fn open(a: AgentArgs) -> sa2co_ipc::agent::AgentSessionBuilder {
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
/// `sa2co-agent-learn`), so it refers to nothing of libtorch's.
pub fn main() -> anyhow::Result<()> {
    let a: sa2co_ipc::args::PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent", "Proposes ESS powers for each grid state of a co-simulated run");
    if let Some(dir) = &a.learn {
        anyhow::bail!("--learn {}: sa2co-agent serves a policy; the learning agent is sa2co-agent-learn (cargo's `train` feature)", dir.display());
    }
    let spec: crate::policy::Spec = a.policy.parse().map_err(|e| anyhow::anyhow!("--policy {}: {e}", a.policy))?;
    serve(a.agent, spec.build()?.as_mut())?;
    Ok(())
}

/// The `sa2co-agent-learn` process of `sa2co train --cosim`: learns (SAC with prioritised
/// replay, libtorch) from the run's transitions while it proposes.
#[cfg(feature = "train")]
pub fn main_learning() -> anyhow::Result<()> {
    let a: sa2co_ipc::args::PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent-learn", "Learns while proposing ESS powers in a co-simulated training run");
    let Some(dir) = &a.learn else { anyhow::bail!("sa2co-agent-learn needs --learn DIR (the training run's folder); a trained policy is served by sa2co-agent") };
    // One thread: as fast as two for these sizes, and the other core serves the other processes.
    tch::set_num_threads(1);
    serve_learning(a.agent, dir, a.first_episode, a.resume_from.as_deref())?;
    Ok(())
}
