//! The agent SDK: open a run as an agent, wait for each new grid state, propose ESS powers.
//!
//! ```no_run
//! use sa2co_ipc::agent::AgentSession;
//! use sa2co_ipc::args::AgentArgs;
//!
//! let a = AgentArgs::from_env(); // --run HEX --generation N [--spin], as `sa2co run` passes them
//! let mut session = AgentSession::builder(a.run).generation(a.generation).spin(a.spin).open()?;
//! while let Some(state) = session.next_state()? {
//!     let idle = vec![0.0; state.layout.n_ess];
//!     session.propose(&state, &idle)?;
//! }
//! # Ok::<(), sa2co_ipc::Error>(())
//! ```
//!
//! The session keeps nothing between steps but the last step it handed over: an agent can be
//! killed or swapped at any moment, and the guard covers the steps it misses. `next_state`
//! returns `None` once SIGTERM or SIGINT arrives (how the launcher stops an agent).

use crate::codes::{LifeKind, Role};
use crate::msg::{Lifecycle, ProposalHeader, StateHeader, TransitionHeader};
use crate::obs::ObsLayout;
use crate::service::{self, context, Error, Ipc, TopicFactory};
use crate::wait::{Doorbell, Inbox, Shutdown};
use crate::{now_ns, topic, Meta, RunId, Trace};
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;

/// How to open a run as an agent; [`AgentSessionBuilder::open`] opens it.
#[derive(Debug, Clone, Copy)]
pub struct AgentSessionBuilder {
    run: RunId,
    generation: u32,
    spin: bool,
    learning: bool,
}

impl AgentSessionBuilder {
    /// 0 for the run's first agent, +1 per swap: once a newer generation has proposed, the
    /// guard ignores older ones.
    pub fn generation(mut self, g: u32) -> Self {
        self.generation = g;
        self
    }

    /// Poll instead of blocking on events (the run's `--spin`; every process of a run must agree).
    pub fn spin(mut self, spin: bool) -> Self {
        self.spin = spin;
        self
    }

    /// Also receive each step's transition and the launcher's lifecycle requests ([`Side`]),
    /// for an agent that learns while it runs.
    pub fn learning(mut self) -> Self {
        self.learning = true;
        self
    }

    /// Opens every port, then tells the launcher this agent is ready (what is sent before a
    /// port opens is not seen, so readiness comes last).
    pub fn open(self) -> Result<AgentSession, Error> {
        let stop = Shutdown::install()?;
        let node = service::node(Role::Agent, self.run)?;
        let states = service::open_topic::<topic::State>(&node, self.run)?.subscriber_builder().create().map_err(context("subscribing to the state"))?;
        let proposals = service::open_topic::<topic::Proposal>(&node, self.run)?;
        let inbox = Inbox::new(&service::open_wake(&node, self.run, Role::Agent)?, self.spin)?;
        let guard = Doorbell::new(&service::open_wake(&node, self.run, Role::Guard)?, self.spin)?;
        let life = service::open_lifecycle(&node, self.run)?;
        let life_pub = life.publisher_builder().create().map_err(context("creating the lifecycle publisher"))?;
        let (life_sub, transitions) = if self.learning {
            let t = service::open_topic::<topic::Transition>(&node, self.run)?;
            (
                Some(life.subscriber_builder().create().map_err(context("subscribing to the lifecycle"))?),
                Some(t.subscriber_builder().create().map_err(context("subscribing to transitions"))?),
            )
        } else {
            (None, None)
        };
        let side = Side { run: self.run, life_pub, life_sub, transitions };
        side.tell(Lifecycle::new(self.run.0, 0, LifeKind::Ready, Role::Agent, self.generation))?;
        Ok(AgentSession { run: self.run, generation: self.generation, stop, _node: node, states, proposals, publisher: None, inbox, guard, side, last: None })
    }
}

/// One grid state, copied out of shared memory.
#[derive(Debug, Clone)]
pub struct StateView {
    /// Dispatch step within the run, from 0.
    pub step: u64,
    /// Hour index within the period.
    pub hour: u64,
    /// Steps in this run.
    pub steps: u64,
    pub layout: ObsLayout,
    /// When this process took it off the topic, CLOCK_MONOTONIC ns.
    pub received_ns: u64,
    header: StateHeader,
    /// `[obs | P_min | P_max]`.
    values: Vec<f64>,
}

impl StateView {
    /// Eq. 12 in [`ObsLayout`] order.
    pub fn observation(&self) -> &[f64] {
        &self.values[..self.layout.len()]
    }
    /// The lowest power each ESS may take this hour, MW (eq. 5–6).
    pub fn p_min(&self) -> &[f64] {
        let n = self.layout.len();
        &self.values[n..n + self.layout.n_ess]
    }
    /// The highest power each ESS may take this hour, MW.
    pub fn p_max(&self) -> &[f64] {
        &self.values[self.layout.len() + self.layout.n_ess..]
    }
    /// `(P_min, P_max)` per ESS.
    pub fn bounds(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.p_min().iter().copied().zip(self.p_max().iter().copied())
    }
    pub fn header(&self) -> &StateHeader {
        &self.header
    }
}

/// One step's transition, for a learning agent.
#[derive(Debug, Clone)]
pub struct TransitionView {
    pub header: TransitionHeader,
    pub obs: Vec<f64>,
    /// The executed ESS powers, MW.
    pub action: Vec<f64>,
    pub next_obs: Vec<f64>,
}

/// The ports beside the state and proposal topics: the lifecycle, and for a learning agent the
/// transitions. Borrowed apart from the session, so [`AgentSession::next_state_while`] can
/// serve them while it waits.
pub struct Side {
    run: RunId,
    life_pub: Publisher<Ipc, Lifecycle, ()>,
    life_sub: Option<Subscriber<Ipc, Lifecycle, ()>>,
    transitions: Option<Subscriber<Ipc, [f64], TransitionHeader>>,
}

impl Side {
    /// Sends a lifecycle message to the launcher.
    pub fn tell(&self, m: Lifecycle) -> Result<(), Error> {
        self.life_pub.send_copy(m).map(|_| ()).map_err(context("sending a lifecycle message"))
    }

    /// The next lifecycle message of this run (opened with [`AgentSessionBuilder::learning`]).
    pub fn lifecycle(&self) -> Result<Option<Lifecycle>, Error> {
        let sub = self.life_sub.as_ref().ok_or_else(|| Error("the session was opened without .learning(): no lifecycle subscriber".into()))?;
        while let Some(m) = sub.receive().map_err(context("receiving lifecycle messages"))? {
            if m.meta.is_for(self.run.0) {
                return Ok(Some(*m));
            }
        }
        Ok(None)
    }

    /// The next transition of this run, its slice checked against its header (opened with
    /// [`AgentSessionBuilder::learning`]).
    pub fn transition(&self) -> Result<Option<TransitionView>, Error> {
        let sub = self.transitions.as_ref().ok_or_else(|| Error("the session was opened without .learning(): no transition subscriber".into()))?;
        while let Some(s) = sub.receive().map_err(context("receiving a transition"))? {
            let h = *s.user_header();
            if !h.meta.is_for(self.run.0) {
                continue;
            }
            let (obs, action, next) = crate::decode::transition(&h, s.payload()).map_err(Error)?;
            return Ok(Some(TransitionView { header: h, obs: obs.to_vec(), action: action.to_vec(), next_obs: next.to_vec() }));
        }
        Ok(None)
    }
}

type ProposalPublisher = Publisher<Ipc, [f64], ProposalHeader>;

/// A run, opened as one agent.
pub struct AgentSession {
    run: RunId,
    generation: u32,
    stop: Shutdown,
    _node: Node<Ipc>,
    states: Subscriber<Ipc, [f64], StateHeader>,
    proposals: TopicFactory<ProposalHeader>,
    /// Sized by the first proposal (publishers do not grow), replaced by a larger one if needed:
    /// (capacity, publisher).
    publisher: Option<(usize, ProposalPublisher)>,
    inbox: Inbox,
    guard: Doorbell,
    side: Side,
    /// The last step handed over.
    last: Option<u64>,
}

impl AgentSession {
    pub fn builder(run: RunId) -> AgentSessionBuilder {
        AgentSessionBuilder { run, generation: 0, spin: false, learning: false }
    }

    pub fn run(&self) -> RunId {
        self.run
    }

    pub fn generation(&self) -> u32 {
        self.generation
    }

    pub fn side(&self) -> &Side {
        &self.side
    }

    /// Waits for a state newer than the last one handed over (older ones in the buffer are
    /// superseded); `None` once a shutdown is requested.
    pub fn next_state(&mut self) -> Result<Option<StateView>, Error> {
        self.next_state_while(|_| Ok(()))
    }

    /// [`next_state`](Self::next_state), calling `between` with the [`Side`] ports each time
    /// the session wakes, before it looks for a state.
    pub fn next_state_while(&mut self, mut between: impl FnMut(&Side) -> Result<(), Error>) -> Result<Option<StateView>, Error> {
        let AgentSession { run, stop, states, inbox, side, last, .. } = self;
        let after = *last;
        let got = inbox.until(None, stop, || {
            between(side)?;
            newest_state(states, *run, after)
        })?;
        if let Some(s) = &got {
            *last = Some(s.step);
        }
        Ok(got)
    }

    /// The header [`propose`](Self::propose) sends for `state`.
    pub fn proposal_header(&self, state: &StateView) -> ProposalHeader {
        let trace = Trace { state_sent_ns: state.header.meta.sent_ns, agent_recv_ns: state.received_ns, ..Default::default() };
        ProposalHeader { meta: Meta::new(self.run.0, state.step), generation: self.generation, _reserved: 0, trace }
    }

    /// Proposes `powers` (MW, + = charging, one per ESS) for `state` and wakes the guard.
    pub fn propose(&mut self, state: &StateView, powers: &[f64]) -> Result<(), Error> {
        let h = self.proposal_header(state);
        self.send(h, powers)
    }

    /// Sends a proposal with the header as given (what [`propose`](Self::propose) does with
    /// [`proposal_header`](Self::proposal_header)'s) and wakes the guard: for tests that need a
    /// wrong one.
    pub fn send(&mut self, header: ProposalHeader, powers: &[f64]) -> Result<(), Error> {
        if self.publisher.as_ref().is_none_or(|(cap, _)| *cap < powers.len()) {
            self.publisher = None;
            self.publisher = Some((powers.len(), service::publisher::<topic::Proposal>(&self.proposals, powers.len())?));
        }
        let (_, p) = self.publisher.as_ref().expect("created above");
        service::send(p, header, &[powers])?;
        self.guard.ring()
    }
}

/// The newest state of this run after step `after`, with its layout checked.
fn newest_state(sub: &Subscriber<Ipc, [f64], StateHeader>, run: RunId, after: Option<u64>) -> Result<Option<StateView>, Error> {
    let mut newest = None;
    while let Some(s) = sub.receive().map_err(context("receiving a state"))? {
        let h = *s.user_header();
        if h.meta.is_for(run.0) && after.is_none_or(|l| h.meta.step > l) {
            newest = Some((h, now_ns(), s.payload().to_vec()));
        }
    }
    let Some((header, received_ns, values)) = newest else { return Ok(None) };
    let layout = crate::decode::state_layout(&header, values.len()).map_err(Error)?;
    Ok(Some(StateView { step: header.meta.step, hour: header.hour, steps: header.steps, layout, received_ns, header, values }))
}
