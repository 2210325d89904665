//! `sa2co run`, `sa2co swap`, `sa2co profile`, `sa2co soak`: the co-simulation of four processes
//! over iceoryx2. This file reads the arguments and prints; the work is in the modules, one job
//! each, none importing this one:
//!
//! - [`spec`]: what runs as the agent and what judges it, and the model shipped for a scenario;
//! - [`procs`]: the child processes (found, pinned, stopped in order);
//! - [`services`]: the run's shared memory, held by the launcher, and the start-up handshake;
//! - [`run_loop`]: the run loop (telemetry, swaps, supervision);
//! - [`supervise`]: restarting what dies or hangs; [`mod@swap`]: replacing the agent;
//! - [`record`]: what is kept of each step, and latencies; [`summary`]: the run's summary;
//! - [`baseline`]: the idle grid and the in-process loop; [`mod@soak`]: memory and latency drift;
//!   [`chaos`]: faults at random steps of a soak;
//! - `learn`: `sa2co train --cosim` (with the `train` feature).

mod baseline;
mod chaos;
pub mod hosts;
#[cfg(feature = "train")]
pub mod learn;
mod procs;
mod record;
mod run_loop;
mod services;
mod soak;
mod spec;
mod summary;
mod supervise;
mod swap;

use anyhow::{ensure, Context, Result};
#[cfg(feature = "hosts")]
pub use procs::own_program;
use procs::Cores;
pub use procs::{be, started_as};
use run_loop::{execute, Plan};
use sa2co_core::guard::GuardFlags;
use sa2co_core::AssessorConfig;
use sa2co_guard::Assessor;
use sa2co_ipc::{RunId, StressArgs};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::JsonOut;
use spec::{policy_network, shipped_agent, AgentSpec};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use summary::Summary;

/// Lockstep deadlines ([`sa2co_core::AGENT_DEADLINE_US`]), ms.
const LOCKSTEP_AGENT_DEADLINE_MS: f64 = sa2co_core::AGENT_DEADLINE_US as f64 / 1e3;
const LOCKSTEP_SOLVER_DEADLINE_MS: f64 = sa2co_core::SOLVER_DEADLINE_US as f64 / 1e3;
/// Real-time deadlines as fractions of the step period.
const REALTIME_AGENT_FRACTION: f64 = 0.4;
const REALTIME_SOLVER_FRACTION: f64 = 0.8;

/// Deadlines from each state's send time, µs, for the guard.
fn deadlines(a: &RunArgs) -> Result<(u64, u64)> {
    let (agent, solver) = match a.realtime {
        Some(p) => (p as f64 * REALTIME_AGENT_FRACTION, p as f64 * REALTIME_SOLVER_FRACTION),
        None => (LOCKSTEP_AGENT_DEADLINE_MS, LOCKSTEP_SOLVER_DEADLINE_MS),
    };
    let (agent, solver) = (a.agent_deadline_ms.unwrap_or(agent), a.solver_deadline_ms.unwrap_or(solver));
    ensure!(agent > 0.0 && agent < solver, "deadlines must satisfy 0 < agent ({agent} ms) < solver ({solver} ms)");
    if let Some(p) = a.realtime {
        ensure!(p > 0, "--realtime must be a positive number of milliseconds");
        ensure!(solver < p as f64, "the solver deadline ({solver} ms) must end before the next step ({p} ms)");
    }
    Ok(((agent * 1e3) as u64, (solver * 1e3) as u64))
}

#[derive(clap::Args, Clone)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/ieee33.toml.
    #[arg(long)]
    scenario: PathBuf,
    #[command(flatten)]
    stress: StressArgs,
    /// train, validation or test.
    #[arg(long, default_value = "test")]
    period: PeriodName,
    /// A policy (`idle`, `rule[:MARGIN]`, `random[:SEED]`), a trained policy folder (`sa2co train`'s
    /// `<out>/policy`), an agent binary speaking sa2co-ipc, or python:FILE.py (a Python agent, the
    /// `sa2co` package's `sa2co.agent`). Default: the trained SA2CO policy
    /// shipped for the scenario (`models/<scenario file stem>-sa2co/policy`), else `rule`.
    #[arg(long)]
    agent: Option<AgentSpec>,
    /// The guard: `--guard exact|network|DIR` (`network`: the frozen security network beside a
    /// trained policy folder, or the shipped model's), `--exact-band`, `--guard-mode`, `--fallback`.
    #[command(flatten)]
    guard: GuardFlags,
    /// Pin processes to cores, e.g. sim=0,agent=0,guard=0,solver=1, or `unpinned`. Default: sim,
    /// agent and guard on the launcher's core, the solver on another (the placement measured
    /// fastest for the sequential chain); with --spin, unpinned.
    #[arg(long)]
    cores: Option<Cores>,
    /// Real time: one step every PERIOD_MS milliseconds (default: lockstep, as fast as possible).
    #[arg(long, value_name = "PERIOD_MS")]
    realtime: Option<u64>,
    /// Run the first N days of the period (default: all of it).
    #[arg(long, conflicts_with = "steps")]
    days: Option<usize>,
    /// Run the first N hours of the period.
    #[arg(long)]
    steps: Option<usize>,
    /// Poll instead of blocking on events: the latency floor, at the cost of a busy core per process.
    #[arg(long)]
    spin: bool,
    /// No proposal this long after the state → the solver (default 200 ms, real time 40 % of the period).
    #[arg(long)]
    agent_deadline_ms: Option<f64>,
    /// No solver answer this long after the state → hold (default 1000 ms, real time 80 % of the period).
    #[arg(long)]
    solver_deadline_ms: Option<f64>,
    /// Write the summary as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    json: Option<JsonOut>,
    /// Write every step (provenance, cost, powers, SoE) as CSV to FILE.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Print the per-hop latency table beside the same loop run in one process.
    #[arg(long)]
    profile: bool,
    /// Do not restart an agent, guard or solver that dies or hangs (see `supervise`): the guard's
    /// fallback covers a lost agent or solver, and a lost guard ends the run.
    #[arg(long)]
    no_restart: bool,
    /// Loop over the period (SoE carried on) so that --steps may exceed it: the soak test.
    #[arg(long)]
    repeat: bool,
    /// Several hosts on one machine: run ROLES (any of agent, guard, solver; e.g. `agent,solver`)
    /// on a second host, a network namespace with its
    /// own iceoryx2 domain joined to this one by a veth pair, the run's services carried by
    /// iceoryx2's link tunnel over Zenoh. Needs root and `ip`; everything made is removed at the end.
    #[arg(long, value_name = "ROLES", value_parser = |s: &str| sa2co_link::Remote::parse(s))]
    netns_demo: Option<sa2co_link::Remote>,
    /// With --netns-demo: `tc netem` on the veth, both ways. On a kernel without sch_netem a
    /// delay without loss is emulated by the tunnels' delay line instead (as --link-delay), and
    /// the run says so.
    #[arg(long, value_name = "DELAY_MS[,JITTER_MS[,LOSS_PCT]]", requires = "netns_demo", conflicts_with = "link_delay")]
    netem: Option<hosts::Netem>,
    /// With --netns-demo or --remote: each host's tunnel sends every frame of the run this late
    /// (uniform jitter ±JITTER), e.g. `10ms,2ms`: a WAN stand-in that needs no netem.
    #[arg(long, value_name = "DELAY_MS[,JITTER_MS]", value_parser = hosts::Netem::parse_link_delay)]
    link_delay: Option<hosts::Netem>,
    /// Several machines: run ROLES on the host whose `sa2co node --listen ENDPOINT` serves there,
    /// e.g. `agent@tcp/192.0.2.7:7447` (the run's tunnel uses the next port). That host needs the
    /// same checkout at the same path and the same --password-file.
    #[arg(long, value_name = "ROLES@ENDPOINT", value_parser = hosts::parse_remote, conflicts_with = "netns_demo", requires = "password_file")]
    remote: Option<(sa2co_link::Remote, String)>,
    /// With --remote: the `user:password` file both hosts hold (`sa2co node` was started with it).
    #[arg(long, value_name = "FILE")]
    password_file: Option<PathBuf>,
    /// `sa2co soak`: (latency window, resident set samples).
    #[arg(skip)]
    soak: Option<(usize, usize)>,
    /// `sa2co soak --chaos`.
    #[arg(skip)]
    chaos: Option<chaos::Plan>,
}

#[derive(clap::Args)]
pub struct SwapArgs {
    /// The run id `sa2co run` printed.
    #[arg(long)]
    run: RunId,
    /// A policy (`idle`, `rule[:MARGIN]`, `random[:SEED]`), a trained policy folder, an agent binary speaking sa2co-ipc, or python:FILE.py.
    #[arg(long)]
    agent: AgentSpec,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 60)]
    timeout_s: u64,
}

fn planned_steps(a: &RunArgs, sc: &Scenario) -> Result<usize> {
    let hours = Env::new(sc, a.period)?.hours();
    let n = match (a.days, a.steps) {
        (Some(d), _) => d * 24,
        (_, Some(s)) => s,
        _ => hours,
    };
    ensure!(n > 0 && (n <= hours || a.repeat), "{n} steps requested; the {} period of {} has {hours} hours ({} days; --repeat loops over it)", a.period, sc.name, hours / 24);
    Ok(n)
}

pub fn run(a: RunArgs) -> Result<()> {
    if (a.netns_demo.is_some() || a.remote.is_some()) && !cfg!(feature = "hosts") {
        return Err(hosts::needs_carrier());
    }
    let sc = Scenario::load_with(&a.scenario, &a.stress).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let agent = &match &a.agent {
        Some(spec) => spec.clone().for_scenario(&a.scenario).map_err(anyhow::Error::msg)?,
        None => shipped_agent(&a.scenario)?,
    };
    let planned = planned_steps(&a, &sc)?;
    ensure!(
        a.stress.is_none() || !matches!(agent, AgentSpec::Policy(sa2co_agent::policy::Spec::Mpc { .. }, _)),
        "--load-scale and --renewable-scale stress the grid, and the mpc agent process would forecast from the unstressed series: score MPC under stress with `sa2co eval --algo mpc`"
    );
    if a.profile {
        ensure!(
            matches!(agent, AgentSpec::Policy(..)),
            "--profile runs the same policy in one process too, so it needs a policy name or a trained policy folder, not an agent binary"
        );
        ensure!(!a.repeat, "--profile runs the period once in one process too; it does not go with --repeat");
    }
    let mut guard = a.guard.config(policy_network(agent).as_deref()).map_err(anyhow::Error::msg)?;
    // Absolute: the processes may start elsewhere.
    if let AssessorConfig::Network { dir } | AssessorConfig::Hybrid { dir, .. } = &mut guard.assessor {
        *dir = std::path::absolute(&*dir).with_context(|| format!("--guard {}", dir.display()))?;
    }
    // Loaded here too, so that a network for another grid is refused before anything starts.
    let assessor = Assessor::from_config(&guard.assessor, &sc).context("--guard")?;
    eprintln!("sa2co: guard {}", guard.describe());
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    let (agent_deadline_us, solver_deadline_us) = deadlines(&a)?;
    let cores = a.cores.clone().unwrap_or_else(|| Cores::default_chain(a.spin));
    let plan = Plan {
        scenario: std::path::absolute(&a.scenario).with_context(|| format!("scenario {}", a.scenario.display()))?,
        stress: a.stress,
        period: a.period,
        steps: planned,
        realtime_ms: a.realtime,
        repeat: a.repeat,
        spin: a.spin,
        restart: !a.no_restart,
        cores: cores.clone(),
        agent_deadline_us,
        solver_deadline_us,
        guard: guard.clone(),
        rss_samples: a.soak.map_or(2, |s| s.1),
        hosts: match (a.netns_demo, &a.remote, &a.password_file) {
            (Some(remote), _, _) => Some(hosts::Plan { remote, place: hosts::Where::Netns { netem: a.netem }, link_delay: a.link_delay }),
            (None, Some((remote, endpoint)), Some(pw)) => {
                Some(hosts::Plan { remote: *remote, place: hosts::Where::Node { endpoint: endpoint.clone(), password_file: pw.clone() }, link_delay: a.link_delay })
            }
            _ => {
                anyhow::ensure!(a.link_delay.is_none(), "--link-delay delays the tunnel between two hosts: give --netns-demo or --remote as well");
                None
            }
        },
        chaos: a.chaos,
    };
    let out = execute(&plan, agent, &stop)?;

    let tot = summary::totals(&out.steps);
    let base = baseline::uncontrolled(&sc, a.period, out.steps.len())?;
    let (commands, fallback_reasons, hold_reasons) = summary::count(&out.steps);
    let mut swaps = out.swaps;
    for s in &mut swaps {
        s.settle(&out.steps);
    }
    let in_process_us = match (agent, a.profile) {
        (AgentSpec::Policy(spec, _), true) => Some(baseline::in_process(&sc, a.period, out.steps.len(), spec, assessor, guard.mode)?),
        _ => None,
    };
    let s = Summary {
        run_id: out.run.to_string(),
        scenario: sc.name.clone(),
        period: a.period.to_string(),
        agent: agent.shown(),
        guard_mode: guard.mode.name(),
        guard,
        mode: if a.realtime.is_some() { "realtime" } else { "lockstep" },
        realtime_ms: a.realtime,
        spin: a.spin,
        cores: cores.0.clone(),
        steps: out.steps.len(),
        steps_planned: out.planned,
        days: tot.days,
        cost_per_day: tot.cost_per_day_gbp,
        uncontrolled_cost_per_day: base.cost_per_day_gbp,
        improvement_pct: 100.0 * (base.cost_per_day_gbp - tot.cost_per_day_gbp) / base.cost_per_day_gbp.abs(),
        total_cost_gbp: tot.total_cost_gbp,
        total_reward: tot.total_reward,
        commands,
        fallback_reasons,
        hold_reasons,
        refused_commands: out.steps.iter().map(|r| u64::from(r.h.refused)).sum(),
        assessor: summary::assessor_record(&out.steps),
        unsafe_executed: tot.hours_outside_limits,
        violations: tot.violations,
        below_vmin_puh: tot.below_puh,
        above_vmax_puh: tot.above_puh,
        uncontrolled_unsafe_hours: base.hours_outside_limits,
        uncontrolled_violations: base.violations,
        uncontrolled_depth_puh: base.below_puh + base.above_puh,
        min_vm_pu: tot.min_vm_pu,
        max_vm_pu: tot.max_vm_pu,
        agent_exits: out.agent_exits,
        swaps,
        restarts: out.faults,
        soak: a.soak.and_then(|(window, _)| soak::report(&out.steps, window, out.rss.clone())),
        rss_kb: out.rss,
        latency_us: record::cosim_latency(&out.steps),
        in_process_us,
        placement: out.hosts.as_ref().map_or_else(hosts::one_host, |h| h.0.clone()),
        tunnel: out.hosts.map(|h| h.1),
        chaos: out.chaos,
        interrupted: out.interrupted,
    };
    if let Some(path) = &a.trace {
        sa2co_store::atomic::write_bytes(path, summary::trace_csv(&out.steps).as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    if !JsonOut::emit(a.json.as_ref(), &s)? {
        summary::print(&s);
        if a.profile {
            println!("{}", summary::latency_table(&s.latency_us, s.in_process_us.as_ref()));
        }
    }
    ensure!(!s.interrupted, "interrupted after {} of {} steps", s.steps, s.steps_planned);
    Ok(())
}

/// `sa2co profile`: `run --profile`.
pub fn profile(mut a: RunArgs) -> Result<()> {
    a.profile = true;
    run(a)
}

pub fn swap(a: SwapArgs) -> Result<()> {
    println!("{}", swap::request(a.run, &a.agent.name(), Duration::from_secs(a.timeout_s))?);
    Ok(())
}

#[derive(clap::Args)]
pub struct SoakArgs {
    #[arg(long)]
    scenario: PathBuf,
    /// Lockstep steps; the test period (3360 h on ieee33) is looped as often as needed.
    #[arg(long, default_value_t = 100_000)]
    steps: usize,
    /// A policy, a trained policy folder or an agent binary, as for `sa2co run`.
    #[arg(long, default_value = "rule")]
    agent: AgentSpec,
    /// Steps in each of the first and last latency windows.
    #[arg(long, default_value_t = 10_000)]
    window: usize,
    /// Resident set samples over the run (at the first step, then evenly spread).
    #[arg(long, default_value_t = 10)]
    rss_samples: usize,
    /// Faults at random steps, drawn from SEED: kill -9 or SIGSTOP to the agent, the guard or the
    /// solver, one at a time; each is reported with its detection and recovery.
    #[arg(long, value_name = "SEED")]
    chaos: Option<u64>,
    /// With --chaos: how many faults.
    #[arg(long, default_value_t = 120, requires = "chaos")]
    faults: usize,
    /// Write the run's summary, with the soak figures, as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    json: Option<JsonOut>,
    /// Write every step (provenance, cost, powers, SoE) as CSV to FILE.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
}

pub fn soak(a: SoakArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.window > 0 && 2 * a.window <= a.steps, "--window {} needs --steps of at least twice that ({} given)", a.window, a.steps);
    anyhow::ensure!(a.rss_samples >= 2, "--rss-samples must be at least 2 (the first and the last)");
    run(RunArgs {
        scenario: a.scenario,
        stress: StressArgs::default(),
        period: PeriodName::Test,
        agent: Some(a.agent),
        guard: GuardFlags::default(),
        cores: None,
        realtime: None,
        days: None,
        steps: Some(a.steps),
        spin: false,
        agent_deadline_ms: None,
        solver_deadline_ms: None,
        json: a.json,
        trace: a.trace,
        profile: false,
        no_restart: false,
        repeat: true,
        netns_demo: None,
        netem: None,
        link_delay: None,
        remote: None,
        password_file: None,
        soak: Some((a.window, a.rss_samples)),
        chaos: a.chaos.map(|seed| chaos::Plan { seed, faults: a.faults }),
    })
}
