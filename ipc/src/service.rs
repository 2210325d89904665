//! Service names and quality of service, in one place so every process opens every service with
//! the same settings (iceoryx2 checks them when a second process opens a service).

pub use crate::codes::Role;
use crate::msg::*;
pub use crate::run::RunId;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};
use std::fmt::{self, Debug, Display};

/// The iceoryx2 service flavour: shared memory between processes.
pub type Ipc = iceoryx2::service::ipc::Service;
pub type TopicFactory<H> = publish_subscribe::PortFactory<Ipc, [f64], H>;
pub type EventFactory = event::PortFactory<Ipc>;
pub type LifecycleFactory = publish_subscribe::PortFactory<Ipc, Lifecycle, ()>;
pub type SwapFactory = request_response::PortFactory<Ipc, SwapRequest, (), SwapResponse, ()>;

/// Room for every process of a run plus a few overlapping agents during swaps and tools.
const MAX_NODES: usize = 16;
/// Agents that may be connected at once: the old and the new during a swap, with margin.
const MAX_AGENTS: usize = 4;
/// Room for a host's tunnel (`sa2co-tunnel`, several hosts): it holds one publisher and one
/// subscriber on every service it carries, and a notifier and a listener on each wake event.
const LINK_PORTS: usize = 1;

/// What went wrong, with the service or port it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error(pub String);

impl Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

/// Wraps an iceoryx2 error with what was being done.
pub fn context<E: Debug>(what: impl Display) -> impl FnOnce(E) -> Error {
    move |e| Error(format!("{what}: {e:?}"))
}

impl RunId {
    pub fn service_name(&self, leaf: &str) -> Result<ServiceName, Error> {
        let s = format!("sa2co/{self}/{leaf}");
        ServiceName::new(&s).map_err(context(format!("service name '{s}'")))
    }
}

/// A node for one process of a run. Signals are left to [`crate::wait::Shutdown`], so that
/// every process shuts down through the same flag whether it links iceoryx2's handler or not.
pub fn node(role: Role, run: RunId) -> Result<Node<Ipc>, Error> {
    quiet();
    let name = format!("sa2co-{}-{run}", role.name());
    let name = NodeName::new(&name).map_err(context(format!("node name '{name}'")))?;
    NodeBuilder::new().name(&name).signal_handling_mode(SignalHandlingMode::Disabled).create::<Ipc>().map_err(context(format!("creating the iceoryx2 node of the {}", role.name())))
}

/// iceoryx2 warns on every start that it found no config file; IOX2_LOG_LEVEL still overrides.
fn quiet() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// A publish–subscribe service of `[f64]` slices behind a header, and its quality of service.
pub trait Topic {
    type Header: Debug + Default + Copy + ZeroCopySend + HasMeta;
    const NAME: &'static str;
    /// Subscriber buffer, messages.
    const BUFFER: usize;
    /// Messages a late subscriber receives on connecting.
    const HISTORY: usize;
    /// Whether a full buffer drops its oldest message (latest-wins) instead of holding the sender.
    const SAFE_OVERFLOW: bool;
    const MAX_PUBLISHERS: usize;
    const MAX_SUBSCRIBERS: usize;
}

/// Grid state, latest-wins; history 1 so an agent joining mid-run sees the present step.
pub struct State;
impl Topic for State {
    type Header = StateHeader;
    const NAME: &'static str = "state";
    const BUFFER: usize = 2;
    const HISTORY: usize = 1;
    const SAFE_OVERFLOW: bool = true;
    const MAX_PUBLISHERS: usize = 1 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = MAX_AGENTS + 4 + LINK_PORTS;
}

/// Agent proposals; stale ones may be dropped (the guard uses only the present step's).
pub struct Proposal;
impl Topic for Proposal {
    type Header = ProposalHeader;
    const NAME: &'static str = "proposal";
    const BUFFER: usize = 8;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = true;
    const MAX_PUBLISHERS: usize = MAX_AGENTS + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = 2 + LINK_PORTS;
}

/// Assessed commands: never dropped.
pub struct Command;
impl Topic for Command {
    type Header = CommandHeader;
    const NAME: &'static str = "command";
    const BUFFER: usize = 4;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = false;
    const MAX_PUBLISHERS: usize = 1 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = 2 + LINK_PORTS;
}

/// Transitions for learning agents; a slow learner loses old ones rather than stalling the grid.
pub struct Transition;
impl Topic for Transition {
    type Header = TransitionHeader;
    const NAME: &'static str = "transition";
    const BUFFER: usize = 256;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = true;
    const MAX_PUBLISHERS: usize = 1 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = MAX_AGENTS + 2 + LINK_PORTS;
}

/// Per-step results for the launcher: never dropped (the summary counts every step); the
/// launcher drains it without being woken, so its buffer covers a few ms of fast lockstep.
pub struct Telemetry;
impl Topic for Telemetry {
    type Header = TelemetryHeader;
    const NAME: &'static str = "telemetry";
    const BUFFER: usize = 4096;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = false;
    const MAX_PUBLISHERS: usize = 1 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = 2 + LINK_PORTS;
}

/// The guard's requests to the solver, at most one a step. Publish–subscribe, not
/// request–response, so that the tunnel between hosts can carry it (iceoryx2 0.10's link
/// carries publish–subscribe and events only) and the solver can run apart from the guard. A
/// stale request may be dropped: the guard waits only for the answer to its present one.
pub struct SolveRequest;
impl Topic for SolveRequest {
    type Header = SolveRequestHeader;
    const NAME: &'static str = "solve/request";
    const BUFFER: usize = 2;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = true;
    /// The guard and a replacement taking over from it.
    const MAX_PUBLISHERS: usize = 2 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = 2 + LINK_PORTS;
}

/// The solver's answers; each names the request it answers by that request's send stamp
/// (`trace.solver_sent_ns`), so the guard never takes a late answer to an earlier request.
pub struct SolveResponse;
impl Topic for SolveResponse {
    type Header = SolveResponseHeader;
    const NAME: &'static str = "solve/response";
    const BUFFER: usize = 2;
    const HISTORY: usize = 0;
    const SAFE_OVERFLOW: bool = true;
    const MAX_PUBLISHERS: usize = 2 + LINK_PORTS;
    const MAX_SUBSCRIBERS: usize = 2 + LINK_PORTS;
}

/// Access to the [`Meta`] every header starts with.
pub trait HasMeta {
    fn meta_mut(&mut self) -> &mut Meta;
}

macro_rules! has_meta {
    ($($t:ty),*) => {$(impl HasMeta for $t { fn meta_mut(&mut self) -> &mut Meta { &mut self.meta } })*};
}
has_meta!(StateHeader, ProposalHeader, CommandHeader, TransitionHeader, TelemetryHeader, SolveRequestHeader, SolveResponseHeader);

pub fn open_topic<T: Topic>(node: &Node<Ipc>, run: RunId) -> Result<TopicFactory<T::Header>, Error> {
    let name = run.service_name(T::NAME)?;
    node.service_builder(&name)
        .publish_subscribe::<[f64]>()
        .user_header::<T::Header>()
        .enable_safe_overflow(T::SAFE_OVERFLOW)
        .history_size(T::HISTORY)
        .subscriber_max_buffer_size(T::BUFFER)
        .max_publishers(T::MAX_PUBLISHERS)
        .max_subscribers(T::MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(context(format!("opening service {name}")))
}

/// A publisher for slices of at most `max_len` values; a topic that must not lose messages
/// holds the sender until the receiver has room.
///
/// Its memory is sized once (iceoryx2's static allocation). A subscriber maps a static segment
/// when it connects, so what a publisher sent just before exiting still arrives; a segment that
/// may grow is mapped only at the first receive, and is gone if its publisher left before that
/// (the simulator's last telemetry, or a whole short run, would be lost).
pub fn publisher<T: Topic>(f: &TopicFactory<T::Header>, max_len: usize) -> Result<Publisher<Ipc, [f64], T::Header>, Error> {
    let strategy = if T::SAFE_OVERFLOW { BackpressureStrategy::DiscardData } else { BackpressureStrategy::RetryUntilDelivered };
    f.publisher_builder()
        .initial_max_slice_len(max_len.max(1))
        .allocation_strategy(AllocationStrategy::Static)
        .backpressure_strategy(strategy)
        .create()
        .map_err(context(format!("creating a publisher on {}", T::NAME)))
}

/// Sends `header` with the concatenation of `parts`, stamping the send time just before sending.
/// Returns that stamp.
pub fn send<H: Debug + Default + ZeroCopySend + HasMeta>(p: &Publisher<Ipc, [f64], H>, mut header: H, parts: &[&[f64]]) -> Result<u64, Error> {
    let len = parts.iter().map(|x| x.len()).sum();
    let mut values = parts.iter().flat_map(|x| x.iter().copied());
    let mut sample = p.loan_slice_uninit(len).map_err(context(format!("loaning {len} values")))?.write_from_fn(|_| values.next().unwrap_or(f64::NAN));
    let t = crate::now_ns();
    header.meta_mut().sent_ns = t;
    *sample.user_header_mut() = header;
    sample.send().map_err(context("sending"))?;
    Ok(t)
}

pub fn open_wake(node: &Node<Ipc>, run: RunId, role: Role) -> Result<EventFactory, Error> {
    let name = run.service_name(&format!("wake/{}", role.name()))?;
    node.service_builder(&name)
        .event()
        .max_listeners(MAX_AGENTS + 2 + 2 * LINK_PORTS)
        .max_notifiers(8 + LINK_PORTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(context(format!("opening event service {name}")))
}

/// Ready / start handshakes between the launcher and its processes.
pub fn open_lifecycle(node: &Node<Ipc>, run: RunId) -> Result<LifecycleFactory, Error> {
    let name = run.service_name("lifecycle")?;
    node.service_builder(&name)
        .publish_subscribe::<Lifecycle>()
        .enable_safe_overflow(false)
        .history_size(0)
        .subscriber_max_buffer_size(32)
        .max_publishers(MAX_NODES)
        .max_subscribers(4 + LINK_PORTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(context(format!("opening service {name}")))
}

/// `sa2co swap` asks the launcher of a run to replace its agent.
pub fn open_swap(node: &Node<Ipc>, run: RunId) -> Result<SwapFactory, Error> {
    let name = run.service_name("swap")?;
    node.service_builder(&name)
        .request_response::<SwapRequest, SwapResponse>()
        .max_active_requests_per_client(1)
        .max_servers(1)
        .max_clients(4)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(context(format!("opening service {name}")))
}

/// The nodes of processes that died without cleaning up: what they left in shared memory is
/// removed by the next node created (iceoryx2's `cleanup-dead-nodes-on-creation`, on by
/// default) or by [`cleanup_dead_nodes`], so count them before creating one.
pub fn dead_nodes() -> Result<usize, Error> {
    quiet();
    let mut n = 0;
    Node::<Ipc>::list(iceoryx2::config::Config::global_config(), |state| {
        n += usize::from(matches!(state, NodeState::Dead(_)));
        CallbackProgression::Continue
    })
    .map_err(context("listing the iceoryx2 nodes"))?;
    Ok(n)
}

/// Removes what processes that died without cleaning up left in shared memory (their nodes,
/// ports and, when nobody else holds them, their services). Returns (removed, failed).
pub fn cleanup_dead_nodes(node: &Node<Ipc>) -> (u64, u64) {
    let s = node.try_cleanup_dead_nodes();
    (s.cleanups, s.failed_cleanups)
}

/// The services of a run in shared memory: (name, static config file). iceoryx2 keeps each
/// service's static config in `<root>/services/iox2_<hash>.service`, a file of whoever created
/// the service, readable by that user alone.
pub fn services_of(run: RunId) -> Result<Vec<(String, std::path::PathBuf)>, Error> {
    quiet();
    let config = iceoryx2::config::Config::global_config();
    let g = &config.global;
    let prefix = format!("sa2co/{run}/");
    let mut found = Vec::new();
    Ipc::list(config, |d| {
        let name = d.static_details.name().as_str();
        if name.starts_with(&prefix) {
            let file = format!("{}{}{}", g.prefix, d.static_details.service_hash().as_str(), g.service.static_config_storage_suffix);
            found.push((name.to_string(), std::path::Path::new(&g.service_dir().to_string()).join(file)));
        }
        CallbackProgression::Continue
    })
    .map_err(context("listing the iceoryx2 services"))?;
    Ok(found)
}

/// Refuses to attach to a run whose shared memory another user created: its services would
/// carry that user's commands to the grid. (For a user other than root iceoryx2's own file
/// modes already refuse; root could attach anywhere, so the owner is checked.) Returns how
/// many services the run has.
pub fn check_owner(run: RunId) -> Result<usize, Error> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid cannot fail.
    let me = unsafe { libc::geteuid() };
    let services = services_of(run)?;
    for (name, file) in &services {
        let uid = std::fs::metadata(file).map_err(|e| Error(format!("run {run}: service {name}: {}: {e}", file.display())))?.uid();
        if uid != me {
            return Err(Error(format!("run {run} belongs to user {uid} (its service {name} is {}), not to this user ({me}): refusing to attach", file.display())));
        }
    }
    Ok(services.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slice_message_arrives_with_its_header() {
        let run = RunId::fresh();
        let node = node(Role::Sim, run).unwrap();
        let f = open_topic::<State>(&node, run).unwrap();
        let p = publisher::<State>(&f, 3).unwrap();
        let s = f.subscriber_builder().create().unwrap();
        let h = StateHeader { meta: Meta::new(run.0, 7), hour: 5, n_obs: 3, ..Default::default() };
        let t = send(&p, h, &[&[1.0, 2.0], &[3.0]]).unwrap();
        let got = s.receive().unwrap().expect("a message");
        assert_eq!(got.payload(), &[1.0, 2.0, 3.0]);
        assert_eq!(got.user_header().meta.step, 7);
        assert_eq!(got.user_header().meta.sent_ns, t);
        assert!(got.user_header().meta.is_for(run.0));
        assert!(!got.user_header().meta.is_for(run.0 + 1));
    }

    #[test]
    fn a_run_of_another_user_is_refused() {
        let run = RunId::fresh();
        let node = node(Role::Launcher, run).unwrap();
        let _swap = open_swap(&node, run).unwrap();
        let _state = open_topic::<State>(&node, run).unwrap();
        let services = services_of(run).unwrap();
        assert_eq!(services.len(), 2, "{services:?}");
        assert_eq!(check_owner(run).unwrap(), 2);
        assert_eq!(check_owner(RunId::fresh()).unwrap(), 0, "a run that does not exist has no services");
        // SAFETY: geteuid cannot fail.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("not root: cannot give a service file to another user; the refusal is not exercised");
            return;
        }
        let file = std::ffi::CString::new(services[0].1.to_str().unwrap()).unwrap();
        // SAFETY: a valid C string; root may chown.
        assert_eq!(unsafe { libc::chown(file.as_ptr(), 4242, 4242) }, 0);
        let e = check_owner(run).unwrap_err().0;
        assert!(e.contains("belongs to user 4242") && e.contains(&services[0].0) && e.contains("refusing to attach"), "{e}");
        // SAFETY: as above.
        assert_eq!(unsafe { libc::chown(file.as_ptr(), 0, 0) }, 0);
        assert_eq!(check_owner(run).unwrap(), 2);
    }

    #[test]
    fn two_runs_do_not_see_each_other() {
        let (a, b) = (RunId::fresh(), RunId::fresh());
        let node = node(Role::Guard, a).unwrap();
        let fa = open_topic::<Command>(&node, a).unwrap();
        let fb = open_topic::<Command>(&node, b).unwrap();
        let pa = publisher::<Command>(&fa, 2).unwrap();
        let (sa, sb) = (fa.subscriber_builder().create().unwrap(), fb.subscriber_builder().create().unwrap());
        send(&pa, CommandHeader { meta: Meta::new(a.0, 7), ..Default::default() }, &[&[0.0, 0.0]]).unwrap();
        // The positive control: run a's own subscriber gets the message, so the silence of b's is
        // the separation, not a message that never went out.
        let got = sa.receive().unwrap().expect("run a sees its own command");
        assert_eq!((got.user_header().meta.run_id, got.user_header().meta.step), (a.0, 7));
        assert!(sb.receive().unwrap().is_none());
    }
}
