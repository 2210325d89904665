//! A run's shared memory and start-up: the launcher creates every service of the run and holds
//! it to the end (so agents can come and go), waits until each process is ready, then starts
//! the simulator.

use super::procs::{describe, Procs};
use anyhow::{bail, Result};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use sa2co_ipc::msg::*;
use sa2co_ipc::service::{self, open_topic, Ipc};
use sa2co_ipc::wait::Doorbell;
use sa2co_ipc::{topic, LifeKind, Role, RunId};
use std::time::{Duration, Instant};

/// Start-up allowance per process (an agent linking libtorch loads for a while).
pub const READY_TIMEOUT: Duration = Duration::from_secs(60);
/// How often the launcher drains telemetry and checks its processes.
pub const POLL: Duration = Duration::from_millis(1);

/// Every service of a run, created by the launcher and held until it ends.
pub struct Held {
    pub state: service::TopicFactory<StateHeader>,
    pub proposal: service::TopicFactory<ProposalHeader>,
    _command: service::TopicFactory<CommandHeader>,
    _transition: service::TopicFactory<TransitionHeader>,
    pub telemetry: service::TopicFactory<TelemetryHeader>,
    pub sim_wake: service::EventFactory,
    /// Rung by the training launcher (`learn`), which steps the agent and the guard itself.
    #[cfg_attr(not(feature = "train"), allow(dead_code))]
    pub agent_wake: service::EventFactory,
    #[cfg_attr(not(feature = "train"), allow(dead_code))]
    pub guard_wake: service::EventFactory,
    _solver_wake: service::EventFactory,
    pub lifecycle: service::LifecycleFactory,
    _solve_request: service::TopicFactory<SolveRequestHeader>,
    _solve_response: service::TopicFactory<SolveResponseHeader>,
    pub swap: service::SwapFactory,
}

impl Held {
    /// The launcher's own ports: telemetry in, lifecycle in and out.
    pub fn launcher_ports(&self) -> Result<(TelemetrySub, LifeSub, LifePub)> {
        Ok((
            self.telemetry.subscriber_builder().create().map_err(service::context("subscribing to telemetry"))?,
            self.lifecycle.subscriber_builder().create().map_err(service::context("subscribing to the lifecycle"))?,
            self.lifecycle.publisher_builder().create().map_err(service::context("creating the lifecycle publisher"))?,
        ))
    }

    pub fn open(node: &Node<Ipc>, run: RunId) -> Result<Self> {
        Ok(Held {
            state: open_topic::<topic::State>(node, run)?,
            proposal: open_topic::<topic::Proposal>(node, run)?,
            _command: open_topic::<topic::Command>(node, run)?,
            _transition: open_topic::<topic::Transition>(node, run)?,
            telemetry: open_topic::<topic::Telemetry>(node, run)?,
            sim_wake: service::open_wake(node, run, Role::Sim)?,
            agent_wake: service::open_wake(node, run, Role::Agent)?,
            guard_wake: service::open_wake(node, run, Role::Guard)?,
            _solver_wake: service::open_wake(node, run, Role::Solver)?,
            lifecycle: service::open_lifecycle(node, run)?,
            _solve_request: open_topic::<topic::SolveRequest>(node, run)?,
            _solve_response: open_topic::<topic::SolveResponse>(node, run)?,
            swap: service::open_swap(node, run)?,
        })
    }
}

/// A fresh run's launcher node, after cleaning up what runs that died left behind.
pub fn launcher_node(run: RunId) -> Result<Node<Ipc>> {
    let dead = service::dead_nodes()?;
    let node = service::node(Role::Launcher, run)?;
    // Creating the node has cleaned up after the dead ones already, unless iceoryx2 is configured
    // not to; what is left is counted again, so the message says only what was done.
    service::cleanup_dead_nodes(&node);
    let left = service::dead_nodes()?;
    let removed = dead.saturating_sub(left);
    if removed > 0 {
        eprintln!("sa2co: removed the stale iceoryx2 resources of {removed} processes that did not end cleanly");
    }
    if left > 0 {
        eprintln!("sa2co: {left} processes that did not end cleanly left iceoryx2 resources that could not be removed (another user's, or still held)");
    }
    Ok(node)
}

pub type LifeSub = iceoryx2::port::subscriber::Subscriber<Ipc, Lifecycle, ()>;
pub type LifePub = iceoryx2::port::publisher::Publisher<Ipc, Lifecycle, ()>;
pub type TelemetrySub = iceoryx2::port::subscriber::Subscriber<Ipc, [f64], TelemetryHeader>;

/// Waits until each of the four processes says it is ready, telling `on_ready` of each.
pub fn wait_ready(life_sub: &LifeSub, procs: &mut Procs, run: RunId, mut on_ready: impl FnMut(Role, &Lifecycle)) -> Result<()> {
    let t0 = Instant::now();
    let mut ready: Vec<Role> = Vec::new();
    while ready.len() < 4 {
        while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
            if let (true, Ok(r)) = (m.is(run.0, LifeKind::Ready), m.role()) {
                on_ready(r, &m);
                if !ready.contains(&r) {
                    ready.push(r);
                }
            }
        }
        for p in &mut procs.0 {
            if let Some(s) = p.child.try_wait()? {
                bail!("{} exited while starting: {}", p.label(), describe(s));
            }
        }
        if t0.elapsed() > READY_TIMEOUT {
            let missing: Vec<&str> = [Role::Sim, Role::Solver, Role::Guard, Role::Agent].into_iter().filter(|r| !ready.contains(r)).map(Role::name).collect();
            bail!("not ready after {READY_TIMEOUT:?}: {}", missing.join(", "));
        }
        std::thread::sleep(POLL);
    }
    Ok(())
}

/// Tells the simulator to begin.
pub fn start(telemetry: &TelemetrySub, life_pub: &LifePub, sim_bell: &Doorbell, run: RunId) -> Result<()> {
    // Connect to the simulator's telemetry publisher before it sends anything: once a publisher
    // is gone, its samples reach only the subscribers that had connected to it, and a short
    // lockstep run can start and end between two polls of a loaded launcher.
    telemetry.update_connections().map_err(service::context("connecting to the simulator's telemetry"))?;
    life_pub.send_copy(Lifecycle::new(run.0, 0, LifeKind::Start, Role::Launcher, 0)).map_err(service::context("sending start"))?;
    sim_bell.ring()?;
    Ok(())
}
