//! `sa2co-test-agent`: an outside agent (it links only sa2co-ipc) that misbehaves on purpose,
//! for the end-to-end tests of bad input. Started by `sa2co run --agent PATH` with
//! `--run HEX --generation N [--spin]`; what it does wrong comes from `SA2CO_TEST_AGENT`:
//!
//! - `nan`, `inf`: ESS 1's power is NaN / +inf (the others idle);
//! - `range`: ESS 1 charges 1000 MW, far outside its bounds;
//! - `short`, `long`: one ESS power too few / too many;
//! - `foreign-run`: proposals stamped with another run's id;
//! - `protocol`: proposals stamped with the next protocol version.

use sa2co_ipc::msg::{Lifecycle, ProposalHeader, LIFE_READY};
use sa2co_ipc::service::{self, open_topic, Role, RunId};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown};
use sa2co_ipc::{topic, Meta, Trace, PROTOCOL_VERSION};

fn main() -> Result<(), String> {
    let mode = std::env::var("SA2CO_TEST_AGENT").map_err(|_| "SA2CO_TEST_AGENT is not set (nan, inf, range, short, long, foreign-run, protocol)".to_string())?;
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).ok_or_else(|| format!("{flag} is required"));
    let run: RunId = value("--run")?.parse()?;
    let generation: u32 = value("--generation")?.parse().map_err(|_| "--generation: not a number".to_string())?;
    let spin = args.iter().any(|a| a == "--spin");
    let e = |x: service::Error| x.to_string();
    let stop = Shutdown::install().map_err(e)?;
    let node = service::node(Role::Agent, run).map_err(e)?;
    let states = open_topic::<topic::State>(&node, run).map_err(e)?;
    let sub = states.subscriber_builder().create().map_err(|x| format!("{x:?}"))?;
    let proposals = open_topic::<topic::Proposal>(&node, run).map_err(e)?;
    let inbox = Inbox::new(&service::open_wake(&node, run, Role::Agent).map_err(e)?, spin).map_err(e)?;
    let guard = Doorbell::new(&service::open_wake(&node, run, Role::Guard).map_err(e)?, spin).map_err(e)?;
    let life = service::open_lifecycle(&node, run).map_err(e)?;
    let life_pub = life.publisher_builder().create().map_err(|x| format!("{x:?}"))?;
    life_pub.send_copy(Lifecycle::new(run.0, 0, LIFE_READY, Role::Agent, generation)).map_err(|x| format!("{x:?}"))?;
    let mut publisher = None;
    let mut last = None;
    loop {
        let newest = inbox
            .until(None, &stop, || {
                let mut newest = None;
                while let Some(s) = sub.receive().map_err(service::context("receiving a state"))? {
                    let h = *s.user_header();
                    if h.meta.is_for(run.0) && last.is_none_or(|l| h.meta.step > l) {
                        newest = Some(h);
                    }
                }
                Ok(newest)
            })
            .map_err(e)?;
        let Some(h) = newest else { return Ok(()) };
        let n = h.n_ess as usize;
        let mut p = vec![0.0; n];
        let mut meta = Meta::new(run.0, h.meta.step);
        match mode.as_str() {
            "nan" => p[0] = f64::NAN,
            "inf" => p[0] = f64::INFINITY,
            "range" => p[0] = 1000.0,
            "short" => p.truncate(n - 1),
            "long" => p.push(0.0),
            "foreign-run" => meta.run_id ^= 1,
            "protocol" => meta.protocol = PROTOCOL_VERSION + 1,
            m => return Err(format!("SA2CO_TEST_AGENT={m}: not a mode")),
        }
        let header = ProposalHeader { meta, generation, _reserved: 0, trace: Trace { state_sent_ns: h.meta.sent_ns, ..Default::default() } };
        if publisher.is_none() {
            publisher = Some(service::publisher::<topic::Proposal>(&proposals, n + 1).map_err(e)?);
        }
        service::send(publisher.as_ref().expect("created above"), header, &[&p]).map_err(e)?;
        guard.ring().map_err(e)?;
        last = Some(h.meta.step);
    }
}
