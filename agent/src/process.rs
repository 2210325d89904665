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
