//! `sa2co-agent`: one agent process of a co-simulated run (started by `sa2co run` and `sa2co swap`).

use sa2co_agent::policy::Spec;
use sa2co_agent::process::serve;
use sa2co_ipc::args::PolicyAgentArgs;

fn main() -> anyhow::Result<()> {
    let a: PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent", "Proposes ESS powers for each grid state of a co-simulated run");
    match &a.learn {
        #[cfg(feature = "train")]
        Some(dir) => {
            // One thread: as fast as two for these sizes, and the other core serves the other processes.
            tch::set_num_threads(1);
            sa2co_agent::process::serve_learning(a.agent, dir, a.first_episode, a.resume_from.as_deref())?;
        }
        #[cfg(not(feature = "train"))]
        Some(dir) => anyhow::bail!("--learn {}: this sa2co-agent was built without training (cargo's `train` feature)", dir.display()),
        None => {
            let spec: Spec = a.policy.parse().map_err(|e| anyhow::anyhow!("--policy {}: {e}", a.policy))?;
            serve(a.agent, spec.build()?.as_mut())?;
        }
    }
    Ok(())
}
