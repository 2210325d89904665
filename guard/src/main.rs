//! `sa2co-guard`: the guard process of a co-simulated run (started by `sa2co run`).

use anyhow::Context;
use clap::Parser;
use sa2co_guard::chain::Assessor;
use sa2co_guard::process::{serve, GuardArgs};
use sa2co_ipc::RunId;
use sa2co_sim::{PeriodName, Scenario};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "sa2co-guard", about = "Assesses every proposal of a co-simulated run, with the exact AC power flow or a frozen security network")]
struct Args {
    #[arg(long)]
    run: RunId,
    #[arg(long)]
    scenario: PathBuf,
    #[arg(long, default_value = "test")]
    period: PeriodName,
    /// From each state's send time; no proposal by then → the solver.
    #[arg(long, default_value_t = 200_000)]
    agent_deadline_us: u64,
    /// From each state's send time; no solver answer by then → hold.
    #[arg(long, default_value_t = 1_000_000)]
    solver_deadline_us: u64,
    /// Judge proposals with the frozen security-assessment network in DIR (security.json,
    /// security.safetensors, as `sa2co train` writes into <out>/security/) instead of the exact
    /// AC power flow; the optimiser's commands are still checked exactly.
    #[arg(long, value_name = "DIR")]
    security: Option<PathBuf>,
    #[arg(long)]
    spin: bool,
    /// Take over a run in progress from the first state received (the supervisor restarts a
    /// guard that died this way).
    #[arg(long)]
    resume: bool,
    /// The simulator loops over the period (`sa2co-sim --repeat`).
    #[arg(long)]
    repeat: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(a.agent_deadline_us < a.solver_deadline_us, "--agent-deadline-us ({}) must be below --solver-deadline-us ({})", a.agent_deadline_us, a.solver_deadline_us);
    let sc = Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let assessor = Assessor::load(a.security.as_deref(), &sc).context("--security")?;
    let args = GuardArgs {
        run: a.run,
        period: a.period,
        agent_deadline: Duration::from_micros(a.agent_deadline_us),
        solver_deadline: Duration::from_micros(a.solver_deadline_us),
        spin: a.spin,
        resume: a.resume,
        repeat: a.repeat,
    };
    serve(args, &sc, assessor)?;
    Ok(())
}
