//! The agent process of the co-simulation: reads each grid state, proposes with a [`Policy`],
//! wakes the guard. It keeps no state between steps besides the policy's own, so it can be
//! killed or swapped at any moment; the guard covers the steps it misses.

use crate::policy::{Observation, Policy};
use iceoryx2::port::subscriber::Subscriber;
use sa2co_ipc::msg::{Lifecycle, ProposalHeader, StateHeader, LIFE_READY};
use sa2co_ipc::service::{self, open_topic, Error, Ipc, Role, RunId};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown};
use sa2co_ipc::{now_ns, topic, Meta, Trace};
use sa2co_sim::env::ObsLayout;
use sa2co_sim::scenario::PRICE_HORIZON;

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

/// Serves until SIGTERM/SIGINT; returns the number of proposals sent.
pub fn serve(a: AgentArgs, policy: &mut dyn Policy) -> Result<u64, Error> {
    let stop = Shutdown::install()?;
    let node = service::node(Role::Agent, a.run)?;
    let states = open_topic::<topic::State>(&node, a.run)?;
    let sub = states.subscriber_builder().create().map_err(service::context("subscribing to the state"))?;
    let proposals = open_topic::<topic::Proposal>(&node, a.run)?;
    // Sized by the first state (the ESS count is the network's), since publishers do not grow.
    let mut publisher = None;
    let inbox = Inbox::new(&service::open_wake(&node, a.run, Role::Agent)?, a.spin)?;
    let guard = Doorbell::new(&service::open_wake(&node, a.run, Role::Guard)?, a.spin)?;
    let life = service::open_lifecycle(&node, a.run)?;
    let life_pub = life.publisher_builder().create().map_err(service::context("creating the lifecycle publisher"))?;
    let ready = Lifecycle { meta: Meta::new(a.run.0, 0), kind: LIFE_READY, role: Role::Agent as u32, generation: a.generation, _reserved: 0 };
    life_pub.send_copy(ready).map_err(service::context("announcing readiness"))?;

    let mut last: Option<u64> = None;
    let mut out = Vec::new();
    let mut sent = 0;
    loop {
        let after = last;
        let Some(r) = inbox.until(None, &stop, || newest_state(&sub, a.run, after))? else { break };
        let h = r.header;
        let layout = layout_of(&h, r.obs.len())?;
        out.resize(layout.n_ess, 0.0);
        policy.act(&Observation { step: h.meta.step, obs: &r.obs[..layout.len()], layout }, &mut out);
        let trace = Trace { state_sent_ns: h.meta.sent_ns, agent_recv_ns: r.recv_ns, ..Default::default() };
        let header = ProposalHeader { meta: Meta::new(a.run.0, h.meta.step), generation: a.generation, _reserved: 0, trace };
        if publisher.is_none() {
            publisher = Some(service::publisher::<topic::Proposal>(&proposals, layout.n_ess)?);
        }
        service::send(publisher.as_ref().expect("created above"), header, &[&out])?;
        guard.ring()?;
        last = Some(h.meta.step);
        sent += 1;
    }
    Ok(sent)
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
