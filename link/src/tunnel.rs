//! The tunnel: iceoryx2's link over the Zenoh carrier, counted, optionally delayed, and driven
//! without threads of its own in the data path.

use crate::Stats;
use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use iceoryx2_bb_elementary::generation::Generation;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::service_description::ServiceDescriptor;
use iceoryx2_link_backend::{Reactive, WakeHandle};
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame, Offer};
use iceoryx2_link_tunnel::Tunnel;
use sa2co_ipc::service::{self, Ipc, Role, RunId};
use sa2co_ipc::topic;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How one `sa2co tunnel` runs.
#[derive(Debug, Clone)]
pub struct Options {
    pub run: RunId,
    /// Leaves under `sa2co/<run>/` to carry (exact names; nothing else crosses).
    pub allow: Vec<String>,
    /// Zenoh endpoints to listen on / to connect to, e.g. `tcp/10.77.0.2:7447`.
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// The password file: one line `user:password`, the dictionary Zenoh checks peers against
    /// and the credentials this side presents. `None`: no authentication (tests of the refusal).
    pub password_file: Option<PathBuf>,
    /// Where the tunnel writes its [`Stats`] (atomically, on every change of state and at exit).
    pub stats: Option<PathBuf>,
    /// iceoryx2 prefix of the local domain (default: iceoryx2's, `iox2_`).
    pub iox_prefix: Option<String>,
    /// Discovery interval until the run's services are bridged both ways, ms (then
    /// [`SETTLED_DISCOVERY`]).
    pub discover_ms: u64,
    /// Hold every frame this side sends for a delay with jitter (`None`: send at once).
    pub delay: Option<Delay>,
}

/// A delay line on the frames a tunnel sends: each goes to Zenoh `delay` ± `jitter` (uniform)
/// after the relay handed it over, in the order handed over across every channel (a TCP stream
/// keeps its order too, and a notification must not overtake its sample). With one on each
/// end, every direction is delayed as `tc netem delay D J` on both ends of a link delays it.
/// Only the run's frames are delayed: Zenoh's own handshakes and keep-alives are not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delay {
    pub delay: Duration,
    pub jitter: Duration,
}

type Deferred = Box<dyn FnOnce() + Send>;

/// The sending side of a delay line; its thread sends each frame when it is due.
struct DelayLine {
    delay: Delay,
    state: Mutex<(Instant, rand::rngs::StdRng, std::sync::mpsc::Sender<(Instant, Deferred)>)>,
}

impl DelayLine {
    fn start(delay: Delay) -> Result<DelayLine> {
        use rand::SeedableRng;
        let (tx, rx) = std::sync::mpsc::channel::<(Instant, Deferred)>();
        std::thread::Builder::new().name("sa2co-delay".into()).spawn(move || {
            // Due times never decrease, so the first in is the first due.
            while let Ok((due, send)) = rx.recv() {
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
                send();
            }
        })?;
        Ok(DelayLine { delay, state: Mutex::new((Instant::now(), rand::rngs::StdRng::from_entropy(), tx)) })
    }

    /// Runs `send` `delay` ± `jitter` from now, and never before what was deferred earlier.
    fn defer(&self, send: Deferred) {
        use rand::Rng;
        let mut st = self.state.lock().expect("not poisoned");
        let (d, j) = (self.delay.delay.as_secs_f64(), self.delay.jitter.as_secs_f64());
        let held = if j > 0.0 { (d + st.1.gen_range(-j..=j)).max(0.0) } else { d };
        let due = (Instant::now() + Duration::from_secs_f64(held)).max(st.0);
        st.0 = due;
        let _ = st.2.send((due, send));
    }
}

#[derive(Default)]
struct Counter {
    msgs: AtomicU64,
    bytes: AtomicU64,
}

impl Counter {
    fn add(&self, bytes: usize) {
        self.msgs.fetch_add(1, Ordering::Relaxed);
        self.bytes.fetch_add(bytes as u64, Ordering::Relaxed);
    }
    fn get(&self) -> (u64, u64) {
        (self.msgs.load(Ordering::Relaxed), self.bytes.load(Ordering::Relaxed))
    }
}

#[derive(Default)]
struct Counts(Mutex<BTreeMap<String, Arc<(Counter, Counter)>>>);

impl Counts {
    /// Messages sent to and received from the peer so far, all services (one pass, one lock).
    fn messages(&self) -> (u64, u64) {
        self.0.lock().expect("not poisoned").values().fold((0, 0), |(out, inn), c| (out + c.0.get().0, inn + c.1.get().0))
    }

    fn channel(&self, name: &str) -> Arc<(Counter, Counter)> {
        self.0.lock().expect("not poisoned").entry(name.to_string()).or_default().clone()
    }
}

/// The Zenoh carrier, its channels counted per service and direction (and delayed, given a
/// [`DelayLine`]).
struct Counted<C> {
    inner: C,
    counts: Arc<Counts>,
    /// The services the peers offer, as last listed.
    offered: Arc<Mutex<std::collections::BTreeSet<String>>>,
    delay: Option<Arc<DelayLine>>,
}

struct CountedChannel<H> {
    /// Shared with the delay line's thread, which sends the frames it held.
    inner: Arc<Mutex<H>>,
    count: Arc<(Counter, Counter)>,
    delay: Option<Arc<DelayLine>>,
}

impl<H: Channel + Send + 'static> Channel for CountedChannel<H> {
    type Error = H::Error;
    fn send(&mut self, frame: Frame<'_>) -> Result<(), Self::Error> {
        let n = frame.header.len() + frame.payload.len();
        let Some(line) = &self.delay else {
            self.inner.lock().expect("not poisoned").send(frame)?;
            self.count.0.add(n);
            return Ok(());
        };
        let (inner, count) = (self.inner.clone(), self.count.clone());
        let (header, payload) = (frame.header.to_vec(), frame.payload.to_vec());
        line.defer(Box::new(move || {
            if inner.lock().expect("not poisoned").send(Frame { header: &header, payload: &payload }).is_ok() {
                count.0.add(n);
            }
        }));
        Ok(())
    }
    fn receive<R>(&mut self, on_frame: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, Self::Error> {
        let count = &self.count;
        self.inner.lock().expect("not poisoned").receive(|bytes| {
            count.1.add(bytes.len());
            on_frame(bytes)
        })
    }
}

impl<C: Carrier> Carrier for Counted<C>
where
    C::Channel: Send + 'static,
{
    type AnnouncementError = C::AnnouncementError;
    type ListError = C::ListError;
    type ChannelError = C::ChannelError;
    type Channel = CountedChannel<C::Channel>;
    fn announce(&mut self, announcement: Announcement) -> Result<(), Self::AnnouncementError> {
        self.inner.announce(announcement)
    }
    fn generation(&self) -> Generation {
        self.inner.generation()
    }
    fn offers(&self, callback: &mut dyn FnMut(Offer)) -> Result<(), Self::ListError> {
        let mut seen = std::collections::BTreeSet::new();
        let r = self.inner.offers(&mut |offer: Offer| {
            seen.insert(offer.descriptor.name.as_str().to_string());
            callback(offer)
        });
        *self.offered.lock().expect("not poisoned") = seen;
        r
    }
    fn open_channel(&mut self, descriptor: &ServiceDescriptor) -> Result<Self::Channel, Self::ChannelError> {
        let inner = self.inner.open_channel(descriptor)?;
        let name = descriptor.name.as_str();
        Ok(CountedChannel { inner: Arc::new(Mutex::new(inner)), count: self.counts.channel(name), delay: self.delay.clone() })
    }
}

impl<C: Reactive> Reactive for Counted<C> {
    fn attach(&mut self, wake: WakeHandle) {
        self.inner.attach(wake)
    }
}

// ---------------------------------------------------------------- refused handshakes

static REFUSED: AtomicU64 = AtomicU64::new(0);
static REFUSED_REASON: Mutex<Option<String>> = Mutex::new(None);

/// Handshakes refused for authentication so far, and Zenoh's last reason.
pub fn refusals() -> (u64, Option<String>) {
    (REFUSED.load(Ordering::Relaxed), REFUSED_REASON.lock().expect("not poisoned").clone())
}

/// Zenoh reports a failed handshake as a debug event of its establishment module, naming the
/// authentication extension that refused it; this layer sees those events only.
struct RefusalLayer;

const ESTABLISHMENT: &str = "zenoh_transport::unicast::establishment";

struct Message(String);
impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for RefusalLayer {
    fn register_callsite(&self, meta: &'static tracing::Metadata<'static>) -> tracing::subscriber::Interest {
        if meta.is_event() && meta.target().starts_with(ESTABLISHMENT) {
            tracing::subscriber::Interest::always()
        } else {
            tracing::subscriber::Interest::never()
        }
    }
    fn enabled(&self, meta: &tracing::Metadata<'_>, _: tracing_subscriber::layer::Context<'_, S>) -> bool {
        meta.target().starts_with(ESTABLISHMENT)
    }
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        // Only the accepting side's verdicts on a peer's credentials: the same module also
        // reports steps of handshakes that then succeed.
        let refused = ["Invalid user", "Invalid password", "Expected extension"].iter().any(|x| m.0.contains(x));
        if m.0.contains("UsrPwd") && refused && meta_is_accept(event) {
            REFUSED.fetch_add(1, Ordering::Relaxed);
            *REFUSED_REASON.lock().expect("not poisoned") = Some(m.0);
        }
    }
}

fn meta_is_accept(event: &tracing::Event<'_>) -> bool {
    event.metadata().target().contains("accept") || event.metadata().module_path().is_some_and(|m| m.contains("accept"))
}

fn install_refusal_layer() {
    use tracing_subscriber::layer::SubscriberExt;
    let _ = tracing::subscriber::set_global_default(tracing_subscriber::registry().with(RefusalLayer));
}

// ---------------------------------------------------------------- Zenoh configuration

/// A peer-mode Zenoh session that talks only to the endpoints given: no multicast scouting, no
/// gossip, user and password authentication when a password file is given.
pub fn zenoh_config(o: &Options) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let json = |v: &Vec<String>| serde_json::to_string(v).expect("strings serialise");
    let set = |c: &mut zenoh::Config, key: &str, value: &str| c.insert_json5(key, value).map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"));
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "listen/endpoints", &json(&o.listen))?;
    set(&mut c, "connect/endpoints", &json(&o.connect))?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    // Reconnect quickly when the link comes back, and keep trying (the run's deadlines cover the gap).
    set(&mut c, "connect/retry", r#"{"period_init_ms": 20, "period_max_ms": 500, "period_increase_factor": 2.0}"#)?;
    set(&mut c, "connect/exit_on_failure", "false")?;
    // Zenoh's low-latency transport writes each frame from the sending thread instead of handing
    // it to a transmit task: one wake-up fewer a crossing (lockstep end to end, agent remote, p50:
    // median of six runs 232 → 199 µs, README "Several hosts"). It needs QoS off on both ends.
    set(&mut c, "transport/unicast/lowlatency", "true")?;
    set(&mut c, "transport/unicast/qos/enabled", "false")?;
    set(&mut c, "listen/exit_on_failure", "true")?;
    // `SA2CO_ZENOH='KEY=JSON5;KEY=JSON5'`: Zenoh settings over these (e.g. TLS between real
    // hosts, or `transport/unicast/lowlatency=false;transport/unicast/qos/enabled=true`), applied to every session sa2co opens.
    if let Ok(extra) = std::env::var("SA2CO_ZENOH") {
        for item in extra.split(';').map(str::trim).filter(|x| !x.is_empty()) {
            let (key, value) = item.split_once('=').ok_or_else(|| anyhow!("SA2CO_ZENOH: '{item}': expected KEY=JSON5, e.g. transport/unicast/lowlatency=false"))?;
            set(&mut c, key.trim(), value.trim()).context("SA2CO_ZENOH")?;
        }
    }
    if let Some(file) = &o.password_file {
        let text = std::fs::read_to_string(file).with_context(|| format!("reading the password file {}", file.display()))?;
        let line = text.lines().next().unwrap_or_default();
        let (user, password) = line.split_once(':').ok_or_else(|| anyhow!("{}: expected one line user:password", file.display()))?;
        set(&mut c, "transport/auth/usrpwd/user", &serde_json::to_string(user)?)?;
        set(&mut c, "transport/auth/usrpwd/password", &serde_json::to_string(password)?)?;
        set(&mut c, "transport/auth/usrpwd/dictionary_file", &serde_json::to_string(&file.display().to_string())?)?;
    }
    Ok(c)
}

// ---------------------------------------------------------------- the tunnel

/// The run's services, opened with the run's own settings before the link mirrors anything,
/// so that a mirror never creates one with iceoryx2's defaults.
struct Held {
    _topics: Vec<Box<dyn std::any::Any>>,
    wakes: Vec<service::EventFactory>,
}

fn hold(node: &Node<Ipc>, run: RunId) -> Result<Held> {
    let e = |x: service::Error| anyhow!(x.0);
    let topics: Vec<Box<dyn std::any::Any>> = vec![
        Box::new(service::open_topic::<topic::State>(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::Proposal>(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::Command>(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::Transition>(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::Telemetry>(node, run).map_err(e)?),
        Box::new(service::open_lifecycle(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::SolveRequest>(node, run).map_err(e)?),
        Box::new(service::open_topic::<topic::SolveResponse>(node, run).map_err(e)?),
    ];
    let wakes = [Role::Sim, Role::Agent, Role::Guard, Role::Solver].into_iter().map(|r| service::open_wake(node, run, r).map_err(e)).collect::<Result<Vec<_>>>()?;
    Ok(Held { _topics: topics, wakes })
}

fn iox_config(prefix: Option<&str>) -> Result<iceoryx2::config::Config> {
    let mut cfg = iceoryx2::config::Config::global_config().clone();
    if let Some(p) = prefix {
        cfg.global.prefix = FileName::new(p.as_bytes()).map_err(|e| anyhow!("iceoryx2 prefix '{p}': {e:?}"))?;
    }
    Ok(cfg)
}

/// A node of the local domain (`prefix`: another domain on the same machine, for tests).
pub fn domain_node(prefix: Option<&str>, name: &str) -> Result<Node<Ipc>> {
    set_log_level_from_env_or(LogLevel::Error);
    let cfg = iox_config(prefix)?;
    let name = NodeName::new(name).map_err(|e| anyhow!("node name {name}: {e:?}"))?;
    NodeBuilder::new().config(&cfg).name(&name).signal_handling_mode(SignalHandlingMode::Disabled).create::<Ipc>().map_err(|e| anyhow!("creating the tunnel's node: {e:?}"))
}

/// Discovery interval once the run's services are bridged both ways. A discovery pass lists every
/// local service from the file system (iceoryx2's `Service::list`, milliseconds on a loaded
/// machine) and nothing propagates meanwhile. The run creates all its services before the tunnel
/// starts and the tunnel holds them, so once settled only the peers can change, which
/// [`PEER_CHECK`] watches; this slow pass is a safety net.
pub const SETTLED_DISCOVERY: Duration = Duration::from_secs(5);

/// How often a settled tunnel compares its peers with those it settled with (Zenoh's own table,
/// microseconds). A peer lost, or one back under a new id (its tunnel restarted), makes discovery
/// fast again until the run's services are bridged both ways once more.
pub const PEER_CHECK: Duration = Duration::from_millis(250);

/// A run's wake event (`sa2co/<run>/wake/<role>`), as opposed to a topic.
fn is_wake(name: &str) -> bool {
    name.rsplit('/').nth(1) == Some("wake")
}

impl Stats {
    /// What a tunnel with these options reports before it has moved anything.
    fn of(o: &Options, allowed: Vec<String>) -> Stats {
        Stats {
            carrier: "zenoh (iceoryx2-integrations-zenoh-link-carrier 0.10.0)".into(),
            zenoh: "1.10, peer mode".into(),
            listen: o.listen.clone(),
            connect: o.connect.clone(),
            authentication: if o.password_file.is_some() { "zenoh usrpwd".into() } else { "none".into() },
            delay: o.delay.map(|d| format!("every frame sent {:?} ± {:?} late (a delay line in the tunnel, not netem)", d.delay, d.jitter)),
            allowed,
            ..Stats::default()
        }
    }

    /// Records what this side bridges; whether every topic is bridged here and offered by a peer.
    fn bridged_both_ways(&mut self, counts: &Counts, offered: &Mutex<std::collections::BTreeSet<String>>, topics: &[String], peers: &[zenoh::session::ZenohId]) -> bool {
        self.bridged = counts.0.lock().expect("not poisoned").keys().cloned().collect();
        let theirs = offered.lock().expect("not poisoned").clone();
        !peers.is_empty() && topics.iter().all(|n| self.bridged.contains(n) && theirs.contains(n))
    }

    /// Rings the local wakes: the peer's samples were just published here.
    fn ring(&mut self, doorbells: &[iceoryx2::port::notifier::Notifier<Ipc>]) {
        for d in doorbells {
            if let Err(e) = d.notify() {
                self.error(format!("ringing a wake: {e:?}"));
            }
        }
    }

    /// An error the link reported; it stays usable.
    fn error(&mut self, what: String) {
        self.errors += 1;
        self.last_error = Some(what);
    }

    /// The session's peers now, into `peers`; counts a disconnect when the last one went.
    /// Whether they changed.
    fn check_peers(&mut self, session: &zenoh::Session, peers: &mut Vec<zenoh::session::ZenohId>) -> bool {
        let mut now: Vec<_> = session.info().peers_zid().wait().collect();
        now.sort_unstable();
        if !peers.is_empty() && now.is_empty() {
            self.disconnects += 1;
        }
        self.peers = now.len();
        let changed = *peers != now;
        *peers = now;
        changed
    }
}

fn write_stats(path: &Option<PathBuf>, s: &Stats) {
    if let Some(p) = path {
        let tmp = p.with_extension("tmp");
        if std::fs::write(&tmp, serde_json::to_vec_pretty(s).expect("stats serialise")).is_ok() {
            let _ = std::fs::rename(&tmp, p);
        }
    }
}

/// Whether a descriptor became readable before `timeout`.
fn wait_fds(fds: &[i32], timeout: Duration) -> bool {
    let mut pfds: Vec<libc::pollfd> = fds.iter().map(|&fd| libc::pollfd { fd, events: libc::POLLIN, revents: 0 }).collect();
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: valid pollfds and timeout; no signal mask change.
    unsafe { libc::ppoll(pfds.as_mut_ptr(), pfds.len() as libc::nfds_t, &ts, std::ptr::null()) > 0 }
}

/// Runs the tunnel until `stop` is set: opens the run's services in the local domain, the
/// Zenoh session, and the link restricted to the allow-list; then wakes on the carrier and
/// on the run's wake events, propagating each time, and discovers every `discover_ms` until the
/// run's services are bridged both ways ([`SETTLED_DISCOVERY`] and [`PEER_CHECK`] after).
pub fn drive(o: &Options, stop: &AtomicBool) -> Result<Stats> {
    let t0 = Instant::now();
    install_refusal_layer();
    let names: Vec<String> = o.allow.iter().map(|leaf| format!("sa2co/{}/{leaf}", o.run)).collect();
    let holder = domain_node(o.iox_prefix.as_deref(), &format!("sa2co-tunnel-held-{}", o.run))?;
    let held = hold(&holder, o.run)?;
    // The wake events of the allow-list; the others would wake the tunnel for nothing.
    let wakes = || held.wakes.iter().filter(|w| names.iter().any(|n| n == w.name().as_str()));
    // Woken by them: a local process published what crosses, then rang one.
    let listeners = wakes().map(|w| w.listener_builder().create().map_err(|e| anyhow!("a listener on a wake event: {e:?}"))).collect::<Result<Vec<_>>>()?;
    let node = domain_node(o.iox_prefix.as_deref(), &format!("sa2co-tunnel-{}", o.run))?;
    let session = zenoh::open(zenoh_config(o)?).wait().map_err(|e| anyhow!("opening the Zenoh session (listen {:?}, connect {:?}): {e}", o.listen, o.connect))?;
    let counts = Arc::new(Counts::default());
    let offered = Arc::new(Mutex::new(std::collections::BTreeSet::new()));
    let carrier = ZenohCarrier::open(session.clone()).map_err(|e| anyhow!("the Zenoh carrier: {e}"))?;
    let iox = iox_config(o.iox_prefix.as_deref())?;
    // The wake events are rung, not bridged. Zenoh carries each service on a channel of its
    // own, so a bridged wake can land before the sample it announces: the process it wakes finds
    // nothing, sleeps on, and the sample waits for some later wake (measured: most steps waited
    // for the 10 ms discovery tick). Instead the tunnel rings the run's wakes on this host after
    // each pass that published what the peer sent; a process with nothing new just waits again.
    let topics: Vec<String> = names.iter().filter(|n| !is_wake(n)).cloned().collect();
    let doorbells = wakes().map(|w| w.notifier_builder().create().map_err(|e| anyhow!("a notifier on a wake event: {e:?}"))).collect::<Result<Vec<_>>>()?;
    let admitted = topics.clone();
    let line = o.delay.map(DelayLine::start).transpose()?.map(Arc::new);
    let mut link = Link::new(node, Tunnel::new(Counted { inner: carrier, counts: counts.clone(), offered: offered.clone(), delay: line }, &iox))
        .with_filter(move |n: &ServiceName| admitted.iter().any(|a| a == n.as_str()));
    let wake = link.listener().map_err(|e| anyhow!("the link's wake: {e}"))?;
    // SAFETY: the descriptors belong to listeners that outlive the loop.
    let fds: Vec<i32> = unsafe { std::iter::once(wake.file_descriptor().native_handle()).chain(listeners.iter().map(|l| l.file_descriptor().native_handle())).collect() };
    let mut s = Stats::of(o, names.clone());
    let discover = Duration::from_millis(o.discover_ms.max(1));
    let mut last_discover = Instant::now() - discover;
    let mut last_write = Instant::now();
    let mut last_peer_check = Instant::now();
    let mut peers: Vec<zenoh::session::ZenohId> = Vec::new();
    let check_peers = |s: &mut Stats, peers: &mut Vec<zenoh::session::ZenohId>| s.check_peers(&session, peers);
    let (mut woken, mut moved, mut received, mut settled) = (false, 0, 0, false);
    let period = |settled: bool| if settled { SETTLED_DISCOVERY } else { discover };
    // (A delay line's thread sends at its own times, which would count here.)
    let line_off = o.delay.is_none();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if settled && now.duration_since(last_peer_check) >= PEER_CHECK {
            last_peer_check = now;
            if check_peers(&mut s, &mut peers) {
                settled = false;
                s.peer_changes += 1;
            }
        }
        if now.duration_since(last_discover) >= period(settled) {
            last_discover = now;
            if let Err(e) = link.discover() {
                s.error(format!("discovery: {e}"));
            }
            s.discoveries += 1;
            s.discover_ms_max = s.discover_ms_max.max(now.elapsed().as_secs_f64() * 1e3);
            check_peers(&mut s, &mut peers);
            settled = s.bridged_both_ways(&counts, &offered, &topics, &peers);
            if s.setup_ms.is_none() && settled {
                s.setup_ms = Some(t0.elapsed().as_secs_f64() * 1e3);
                write_stats(&o.stats, &s);
            }
        }
        if let Err(e) = link.propagate() {
            s.error(format!("propagation: {e}"));
        }
        let (sent, now_received) = counts.messages();
        s.moved_without_wake += u64::from(!woken && sent + now_received != moved && line_off);
        moved = sent + now_received;
        if now_received != received {
            s.ring(&doorbells);
        }
        received = now_received;
        if last_write.elapsed() > Duration::from_millis(200) {
            last_write = Instant::now();
            fill(&mut s, &counts);
            write_stats(&o.stats, &s);
        }
        // Sleep only after a pass that found no notification pending: iceoryx2's listener can be
        // left marked notified with nothing to read on its descriptor (a notification that
        // raced the previous drain), and a later notification then writes nothing, so a ppoll
        // entered without this check would sleep through it until the discovery tick.
        let pending = wake.try_wait(|_| {}).unwrap_or(0) + listeners.iter().map(|l| l.try_wait(|_| {}).unwrap_or(0)).sum::<u64>();
        woken = pending > 0;
        if !woken {
            let peer_check = if settled { PEER_CHECK.saturating_sub(last_peer_check.elapsed()) } else { Duration::MAX };
            woken = wait_fds(&fds, period(settled).saturating_sub(last_discover.elapsed()).min(peer_check).max(Duration::from_micros(100)));
            s.wakeups += 1;
        }
    }
    let _ = link.propagate();
    fill(&mut s, &counts);
    s.finished = true;
    write_stats(&o.stats, &s);
    drop(link);
    drop(held);
    let _ = session.close().wait();
    Ok(s)
}

/// `sa2co tunnel`: one host's end of a run's tunnel, until SIGTERM or SIGINT.
pub fn main(a: sa2co_ipc::args::TunnelArgs) -> Result<()> {
    anyhow::ensure!(a.password_file.is_some() || a.insecure, "a tunnel authenticates its peers: give --password-file (or --insecure, to test that such a peer is refused)");
    anyhow::ensure!(!a.listen.is_empty() || !a.connect.is_empty(), "give --listen or --connect");
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let o = Options {
        run: a.run,
        allow: a.allow,
        listen: a.listen,
        connect: a.connect,
        password_file: a.password_file,
        stats: a.stats,
        iox_prefix: a.iox_prefix,
        discover_ms: a.discover_ms,
        delay: (a.delay_us > 0 || a.jitter_us > 0).then(|| Delay { delay: Duration::from_micros(a.delay_us), jitter: Duration::from_micros(a.jitter_us) }),
    };
    let s = drive(&o, &stop)?;
    let ((om, ob), (im, ib)) = s.totals();
    eprintln!("sa2co tunnel {}: out {om} messages / {ob} bytes, in {im} / {ib}; refused peers {}", o.run, s.refused_peers);
    Ok(())
}

fn fill(s: &mut Stats, counts: &Counts) {
    let m = counts.0.lock().expect("not poisoned");
    s.out = m.iter().map(|(k, v)| (k.clone(), v.0.get())).collect();
    s.inbound = m.iter().map(|(k, v)| (k.clone(), v.1.get())).collect();
    let (n, reason) = refusals();
    s.refused_peers = n;
    s.refused_reason = reason;
}
