//! `sa2co-agent`: one agent process of a co-simulated run (started by `sa2co run` and `sa2co swap`).

use clap::Parser;
use sa2co_agent::policy::Spec;
use sa2co_agent::process::{serve, serve_learning, AgentArgs};
use sa2co_ipc::RunId;
use std::path::PathBuf;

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
    /// Training (`sa2co train --cosim`): learn with SAC in the run folder DIR (its config.json)
    /// instead of acting with --policy.
    #[arg(long, value_name = "DIR")]
    learn: Option<PathBuf>,
    /// Training: episodes already done (a resumed run).
    #[arg(long, default_value_t = 0)]
    first_episode: u64,
    /// Training: the checkpoint folder to resume the learner from.
    #[arg(long, value_name = "CKDIR", requires = "learn")]
    resume_from: Option<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let args = AgentArgs { run: a.run, generation: a.generation, spin: a.spin };
    match &a.learn {
        Some(dir) => {
            // One thread: as fast as two for these sizes, and the other core serves the other processes.
            tch::set_num_threads(1);
            serve_learning(args, dir, a.first_episode, a.resume_from.as_deref())?;
        }
        None => {
            serve(args, a.policy.build()?.as_mut())?;
        }
    }
    Ok(())
}
