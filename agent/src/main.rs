//! `sa2co-agent`: one agent process of a co-simulated run (started by `sa2co run` and `sa2co swap`).
//! It serves a policy in plain Rust and never links libtorch, whatever the build's features: a
//! small process starts fast and its death is announced fast. The learning agent of
//! `sa2co train --cosim` is `sa2co-agent-learn`.

use sa2co_agent::policy::Spec;
use sa2co_agent::process::serve;
use sa2co_ipc::args::PolicyAgentArgs;

fn main() -> anyhow::Result<()> {
    let a: PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent", "Proposes ESS powers for each grid state of a co-simulated run");
    if let Some(dir) = &a.learn {
        anyhow::bail!("--learn {}: sa2co-agent serves a policy; the learning agent is sa2co-agent-learn (cargo's `train` feature)", dir.display());
    }
    let spec: Spec = a.policy.parse().map_err(|e| anyhow::anyhow!("--policy {}: {e}", a.policy))?;
    serve(a.agent, spec.build()?.as_mut())?;
    Ok(())
}
