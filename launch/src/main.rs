//! `sa2co`: the command line. Each subcommand is a thin layer over the library crates.

mod args;
mod cosim;
mod eval;
mod grid;
mod guard_eval;
mod opt;
mod scenario_new;
#[cfg(feature = "train")]
mod teach;
#[cfg(feature = "train")]
mod train;
#[cfg(not(feature = "train"))]
mod untrained;
#[cfg(not(feature = "train"))]
use untrained as teach;
#[cfg(not(feature = "train"))]
use untrained as train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "sa2co", version, about = "Safe, economical real-time ESS dispatch in distribution networks (SA2CO)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// `sa2co report`: the generated tables of README.md and docs/.
#[derive(clap::Args)]
struct ReportArgs {
    /// Only list the stale files, and fail when there are any.
    #[arg(long)]
    check: bool,
    /// The repository's root.
    #[arg(long, default_value = ".")]
    root: std::path::PathBuf,
}

#[derive(Subcommand)]
enum Cmd {
    /// AC power flow of a MATPOWER case, like MATPOWER's runpf.
    Pf(grid::PfArgs),
    /// A whole period with every ESS idle: cost per day, voltage range, hours outside limits.
    Uncontrolled(grid::UncontrolledArgs),
    /// Days on which charging every ESS at full power at one hour breaks a voltage limit.
    Stress(grid::StressArgs),
    /// Single-period OPF of a MATPOWER case: ESS powers that keep every voltage inside limits.
    Opf(opt::OpfArgs),
    /// Perfect-foresight day-ahead optimisation of every day of a period, executed exactly.
    Opt(opt::OptArgs),
    /// Co-simulation: sim, agent, guard and solver as four processes over iceoryx2.
    Run(cosim::RunArgs),
    /// Replace the agent of a running co-simulation; the others keep going.
    Swap(cosim::SwapArgs),
    /// `run` with per-hop latency beside the same loop in one process.
    Profile(cosim::RunArgs),
    /// A long lockstep run (the period looped): resident sets and latency drift.
    Soak(cosim::SoakArgs),
    /// Train an agent in one process (SA2CO: Algorithm 1). Needs the `train` feature (libtorch).
    Train(train::TrainArgs),
    /// Teach the actor from the MPC teacher (DAgger on the training days), then score it with `eval`. Needs the `train` feature.
    Teach(teach::TeachArgs),
    /// One row of Table III over a period: cost, safety by the exact AC power flow, decision time.
    Eval(sa2co_study::eval::EvalArgs),
    /// Table III, its ablations and the figures: trains every algorithm per seed, scores each over the test period.
    Reproduce(sa2co_study::reproduce::ReproduceArgs),
    /// Score a frozen security network against the exact AC power flow (RMSE, false negatives/positives).
    GuardEval(guard_eval::GuardEvalArgs),
    /// One host's end of a run's tunnel to another host (iceoryx2's link tunnel over Zenoh);
    /// `sa2co run --netns-demo` starts one on each side.
    Tunnel(sa2co_ipc::args::TunnelArgs),
    /// Serve launchers on other hosts: start the processes a run places here (`sa2co run --remote ROLES@ENDPOINT`).
    Node(sa2co_ipc::args::NodeArgs),
    /// The launcher's stand-in for a process on another host's `sa2co node` (started by `sa2co run --remote`).
    #[command(hide = true)]
    RemoteExec(sa2co_ipc::args::RemoteExecArgs),
    /// Rewrite the result tables of README.md and docs/ from results/ (`--check`: fail if any is stale).
    Report(ReportArgs),
    /// Scenarios: `new` writes one for any MATPOWER feeder.
    #[command(subcommand)]
    Scenario(scenario_new::ScenarioCmd),
}

fn main() -> anyhow::Result<()> {
    // Installed alone, this binary is also each process of a run, started through a link of its
    // name (`cosim::procs::sibling`).
    if let Some(process) = cosim::started_as() {
        return cosim::be(process);
    }
    match Cli::parse().cmd {
        Cmd::Pf(a) => grid::pf(a),
        Cmd::Uncontrolled(a) => grid::uncontrolled(a),
        Cmd::Stress(a) => grid::stress(a),
        Cmd::Opf(a) => opt::opf(a),
        Cmd::Opt(a) => opt::opt(a),
        Cmd::Run(a) => cosim::run(a),
        Cmd::Swap(a) => cosim::swap(a),
        Cmd::Profile(a) => cosim::profile(a),
        Cmd::Soak(a) => cosim::soak(a),
        Cmd::Train(a) => train::train(a),
        Cmd::Teach(a) => teach::teach(a),
        Cmd::GuardEval(a) => guard_eval::guard_eval(a),
        Cmd::Eval(a) => eval::eval(a),
        Cmd::Reproduce(a) => sa2co_study::reproduce::reproduce(a),
        Cmd::Report(a) => {
            let stale = sa2co_report::report(&a.root, a.check)?;
            anyhow::ensure!(!a.check || stale.is_empty(), "{} stale: `sa2co report` rewrites them", stale.len());
            Ok(())
        }
        Cmd::Scenario(c) => scenario_new::run(c),
        #[cfg(feature = "hosts")]
        Cmd::Tunnel(a) => sa2co_link::main(a),
        #[cfg(feature = "hosts")]
        Cmd::Node(a) => sa2co_link::node::serve(a.listen, a.password_file, &cosim::own_program),
        #[cfg(feature = "hosts")]
        Cmd::RemoteExec(a) => sa2co_link::node::remote_exec(a.connect, a.password_file, a.argv),
        #[cfg(not(feature = "hosts"))]
        Cmd::Tunnel(_) | Cmd::Node(_) | Cmd::RemoteExec(_) => Err(cosim::hosts::needs_carrier()),
    }
}
