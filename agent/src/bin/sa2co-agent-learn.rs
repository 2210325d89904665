//! `sa2co-agent-learn`: the agent process of `sa2co train --cosim`, which learns (SAC with
//! prioritised replay, libtorch) from the transitions of the run while it proposes.

use sa2co_ipc::args::PolicyAgentArgs;

fn main() -> anyhow::Result<()> {
    let a: PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent-learn", "Learns while proposing ESS powers in a co-simulated training run");
    let Some(dir) = &a.learn else { anyhow::bail!("sa2co-agent-learn needs --learn DIR (the training run's folder); a trained policy is served by sa2co-agent") };
    // One thread: as fast as two for these sizes, and the other core serves the other processes.
    tch::set_num_threads(1);
    sa2co_agent::process::serve_learning(a.agent, dir, a.first_episode, a.resume_from.as_deref())?;
    Ok(())
}
