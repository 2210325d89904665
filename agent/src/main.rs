//! `sa2co-agent`: one agent process of a co-simulated run (started by `sa2co run` and `sa2co swap`).

use clap::Parser;
use sa2co_agent::policy::Spec;
use sa2co_agent::process::{serve, AgentArgs};
use sa2co_ipc::RunId;

#[derive(Parser)]
#[command(name = "sa2co-agent", about = "Proposes ESS powers for each grid state of a co-simulated run")]
struct Args {
    /// Run id (16 hex digits).
    #[arg(long)]
    run: RunId,
    /// 0 for the run's first agent, +1 per swap.
    #[arg(long, default_value_t = 0)]
    generation: u32,
    /// idle, rule[:MARGIN_GBP_PER_MWH] or random[:SEED].
    #[arg(long, default_value = "rule")]
    policy: Spec,
    /// Poll instead of blocking on events.
    #[arg(long)]
    spin: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut policy = a.policy.build()?;
    serve(AgentArgs { run: a.run, generation: a.generation, spin: a.spin }, policy.as_mut())?;
    Ok(())
}
