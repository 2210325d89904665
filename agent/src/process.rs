//! The agent process of the co-simulation: reads each grid state, proposes with a [`Policy`]
//! (or, while training, a [`Learner`]), wakes the guard. It keeps no state between steps besides the policy's own, so it can be
//! killed or swapped at any moment; the guard covers the steps it misses.

use crate::action_to_power;
use crate::policy::{Observation, Policy};
use crate::train::{Learner, Progress, TrainConfig, POLICY};
use anyhow::Context;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use sa2co_ipc::msg::{Lifecycle, ProposalHeader, StateHeader, TransitionHeader, LIFE_CHECKPOINT, LIFE_CHECKPOINTED, LIFE_EPISODE, LIFE_READY};
use sa2co_ipc::service::{self, open_topic, Error, Ipc, LifecycleFactory, Role, RunId, TopicFactory};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown};
use sa2co_ipc::{now_ns, topic, Meta, Trace};
use sa2co_sim::env::ObsLayout;
use sa2co_sim::scenario::PRICE_HORIZON;
use sa2co_sim::{Env, PeriodName, Scenario};
use std::path::Path;

/// How an agent process is started; `sa2co swap` passes the same to any agent binary.
#[derive(Debug, Clone, Copy)]
pub struct AgentArgs {
    pub run: RunId,
    pub generation: u32,
    pub spin: bool,
}

/// One received state, copied out of shared memory.
struct Received {
    header: StateHeader,
    recv_ns: u64,
    obs: Vec<f64>,
}

/// The ports every agent process opens.
struct Ports {
    run: RunId,
    generation: u32,
    stop: Shutdown,
    node: iceoryx2::node::Node<Ipc>,
    sub: Subscriber<Ipc, [f64], StateHeader>,
    proposals: TopicFactory<ProposalHeader>,
    // Sized by the first state (the ESS count is the network's), since publishers do not grow.
    publisher: Option<Publisher<Ipc, [f64], ProposalHeader>>,
    inbox: Inbox,
    guard: Doorbell,
    life: LifecycleFactory,
    life_pub: Publisher<Ipc, Lifecycle, ()>,
}

impl Ports {
    fn open(a: AgentArgs) -> Result<Self, Error> {
        let stop = Shutdown::install()?;
        let node = service::node(Role::Agent, a.run)?;
        let states = open_topic::<topic::State>(&node, a.run)?;
        let sub = states.subscriber_builder().create().map_err(service::context("subscribing to the state"))?;
        let proposals = open_topic::<topic::Proposal>(&node, a.run)?;
        let inbox = Inbox::new(&service::open_wake(&node, a.run, Role::Agent)?, a.spin)?;
        let guard = Doorbell::new(&service::open_wake(&node, a.run, Role::Guard)?, a.spin)?;
        let life = service::open_lifecycle(&node, a.run)?;
        let life_pub = life.publisher_builder().create().map_err(service::context("creating the lifecycle publisher"))?;
        Ok(Ports { run: a.run, generation: a.generation, stop, node, sub, proposals, publisher: None, inbox, guard, life, life_pub })
    }

    /// Tells the launcher this process listens (open every port first: nothing sent before is seen).
    fn ready(&self) -> Result<(), Error> {
        self.tell(Lifecycle::new(self.run.0, 0, LIFE_READY, Role::Agent, self.generation))
    }

    fn tell(&self, m: Lifecycle) -> Result<(), Error> {
        self.life_pub.send_copy(m).map(|_| ()).map_err(service::context("sending a lifecycle message"))
    }

    /// Sends the proposal for the state in `r` and wakes the guard.
    fn propose(&mut self, r: &Received, p: &[f64]) -> Result<(), Error> {
        let h = r.header;
        let trace = Trace { state_sent_ns: h.meta.sent_ns, agent_recv_ns: r.recv_ns, ..Default::default() };
        let header = ProposalHeader { meta: Meta::new(self.run.0, h.meta.step), generation: self.generation, _reserved: 0, trace };
        if self.publisher.is_none() {
            self.publisher = Some(service::publisher::<topic::Proposal>(&self.proposals, p.len())?);
        }
        service::send(self.publisher.as_ref().expect("created above"), header, &[p])?;
        self.guard.ring()
    }
}

/// Serves until SIGTERM/SIGINT; returns the number of proposals sent.
pub fn serve(a: AgentArgs, policy: &mut dyn Policy) -> Result<u64, Error> {
    let mut ports = Ports::open(a)?;
    ports.ready()?;
    let mut last: Option<u64> = None;
    let mut out = Vec::new();
    let mut sent = 0;
    loop {
        let after = last;
        let Some(r) = ports.inbox.until(None, &ports.stop, || newest_state(&ports.sub, a.run, after))? else { break };
        let layout = layout_of(&r.header, r.obs.len())?;
        out.resize(layout.n_ess, 0.0);
        policy.act(&Observation { step: r.header.meta.step, obs: &r.obs[..layout.len()], layout }, &mut out);
        ports.propose(&r, &out)?;
        last = Some(r.header.meta.step);
        sent += 1;
    }
    Ok(sent)
}

/// A proposal waiting for its transition.
struct Pending {
    step: u64,
    obs: Vec<f64>,
    action: Vec<f64>,
    bounds: Vec<(f64, f64)>,
}

/// Training (`sa2co train --cosim`): proposes with a [`Learner`] for each state, learns from each
/// step's transition before proposing the next (as in-process training does), reports every
/// episode's end, and answers the launcher's checkpoint requests with the learner's part (and
/// the policy after the last episode). Returns the number of transitions learned.
pub fn serve_learning(a: AgentArgs, dir: &Path, first_episode: u64, resume_from: Option<&Path>) -> anyhow::Result<u64> {
    let cfg = TrainConfig::load(dir)?;
    let sc = Scenario::load(&cfg.scenario).with_context(|| format!("loading scenario {}", cfg.scenario.display()))?;
    let env = Env::new(&sc, PeriodName::Train)?;
    let (layout, hours) = (env.layout(), env.hours() as u64);
    anyhow::ensure!(!cfg.algo.unguarded(), "{}: {:?} executes its own proposals; the co-simulation trains the guarded algorithms", dir.display(), cfg.algo);
    let mut learner = Learner::new(layout.len(), layout.n_ess, cfg.sac, cfg.seed, cfg.episodes as u64 * hours, tch::Device::Cpu, None)?;
    if let Some(ck) = resume_from {
        learner.restore(ck, &Progress { episodes_done: first_episode as usize, env_steps: first_episode * hours, lambda: None })?;
    }
    let mut ports = Ports::open(a)?;
    let transitions = open_topic::<topic::Transition>(&ports.node, a.run)?;
    let tr_sub = transitions.subscriber_builder().create().map_err(service::context("subscribing to transitions"))?;
    let life_sub = ports.life.subscriber_builder().create().map_err(service::context("subscribing to the lifecycle"))?;
    ports.ready()?;
    let mut pending: Option<Pending> = None;
    let mut learned = 0;
    let mut last: Option<u64> = None;
    let mut out = vec![0.0; layout.n_ess];
    loop {
        let after = last;
        let got = ports.inbox.until(None, &ports.stop, || {
            learn_arrived(&tr_sub, &ports, &mut pending, &mut learner, &mut learned, first_episode, hours)?;
            while let Some(m) = life_sub.receive().map_err(service::context("receiving lifecycle messages"))? {
                if m.meta.is_for(a.run.0) && m.kind == LIFE_CHECKPOINT {
                    if pending.is_some() {
                        return Err(Error(format!("checkpoint after step {} requested before its transition arrived", m.meta.step)));
                    }
                    let save = || -> anyhow::Result<()> {
                        learner.save(&dir.join("checkpoint.tmp"))?;
                        if m.generation as usize == cfg.episodes {
                            learner.sac.save_policy(&dir.join(POLICY))?;
                        }
                        Ok(())
                    };
                    save().map_err(|e| Error(format!("writing the agent's checkpoint: {e:#}")))?;
                    ports.tell(Lifecycle::new(a.run.0, m.meta.step, LIFE_CHECKPOINTED, Role::Agent, m.generation))?;
                }
            }
            newest_state(&ports.sub, a.run, after)
        })?;
        let Some(r) = got else { break };
        // The simulator sends a step's transition before the next state: it is here by now.
        learn_arrived(&tr_sub, &ports, &mut pending, &mut learner, &mut learned, first_episode, hours)?;
        if let Some(p) = &pending {
            return Err(Error(format!("the state of step {} came, the transition of step {} did not", r.header.meta.step, p.step)).into());
        }
        let t = r.header.meta.step;
        if t % hours == 0 {
            learner.begin_episode(first_episode + t / hours);
        }
        let obs = &r.obs[..layout.len()];
        let bounds: Vec<(f64, f64)> = obs[layout.p_min()].iter().zip(&obs[layout.p_max()]).map(|(&lo, &hi)| (lo, hi)).collect();
        let action = learner.propose(obs);
        for (k, p) in out.iter_mut().enumerate() {
            *p = action_to_power(action[k], bounds[k].0, bounds[k].1);
        }
        ports.propose(&r, &out)?;
        pending = Some(Pending { step: t, obs: obs.to_vec(), action, bounds });
        last = Some(t);
    }
    Ok(learned)
}

/// Learns from the pending proposal's transition if it has arrived; reports an episode's end.
fn learn_arrived(
    sub: &Subscriber<Ipc, [f64], TransitionHeader>,
    ports: &Ports,
    pending: &mut Option<Pending>,
    learner: &mut Learner,
    learned: &mut u64,
    first_episode: u64,
    hours: u64,
) -> Result<(), Error> {
    while let Some(s) = sub.receive().map_err(service::context("receiving a transition"))? {
        let h = *s.user_header();
        let Some(p) = pending.as_ref().filter(|p| h.meta.is_for(ports.run.0) && h.meta.step == p.step) else { continue };
        let (n_obs, n_ess) = (h.n_obs as usize, h.n_ess as usize);
        let v = s.payload();
        if v.len() != 2 * n_obs + n_ess || n_obs != p.obs.len() || n_ess != p.action.len() {
            return Err(Error(format!("transition of step {}: {} values for {n_obs} observations and {n_ess} ESS", h.meta.step, v.len())));
        }
        let stored = Learner::stored_action(&p.action, &v[n_obs..n_obs + n_ess], &p.bounds);
        learner.learn(&p.obs, &stored, h.reward, 0.0, &v[n_obs + n_ess..], h.done == 1);
        *learned += 1;
        if h.done == 1 {
            let mut m = Lifecycle::new(ports.run.0, h.meta.step, LIFE_EPISODE, Role::Agent, (first_episode + (h.meta.step + 1) / hours) as u32);
            m.value = [learner.last.alpha, learner.last.critic_loss];
            ports.tell(m)?;
        }
        *pending = None;
    }
    Ok(())
}

/// The newest state of this run after step `after`; older ones in the buffer are superseded.
fn newest_state(sub: &Subscriber<Ipc, [f64], StateHeader>, run: RunId, after: Option<u64>) -> Result<Option<Received>, Error> {
    let mut newest = None;
    while let Some(s) = sub.receive().map_err(service::context("receiving a state"))? {
        let h = *s.user_header();
        if h.meta.is_for(run.0) && after.is_none_or(|l| h.meta.step > l) {
            newest = Some(Received { header: h, recv_ns: now_ns(), obs: s.payload().to_vec() });
        }
    }
    Ok(newest)
}

/// The observation layout a state message declares, checked against its length.
fn layout_of(h: &StateHeader, len: usize) -> Result<ObsLayout, Error> {
    let layout = ObsLayout { n_bus: h.n_bus as usize, n_ess: h.n_ess as usize, n_wt: h.n_wt as usize, n_pv: h.n_pv as usize };
    if h.price_horizon as usize != PRICE_HORIZON || h.n_obs as usize != layout.len() || len != layout.len() + 2 * layout.n_ess {
        return Err(Error(format!(
            "state of step {}: declares {} observations with {} buses, {} ESS, {} WT, {} PV and a {}-h price horizon, carries {} values; this agent expects a {PRICE_HORIZON}-h horizon and obs + 2 bounds per ESS",
            h.meta.step, h.n_obs, h.n_bus, h.n_ess, h.n_wt, h.n_pv, h.price_horizon, len
        )));
    }
    Ok(layout)
}
