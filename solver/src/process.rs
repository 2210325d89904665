//! The optimisation process of a co-simulated run, `sa2co-solver` (started by `sa2co run`).
//!
//! Stateless: each request (a publish–subscribe pair, so a tunnel can carry it) carries one hour (base injections, ESS bounds,
//! prices), the answer is [`SafeDispatch::solve`]'s command with its status. The guard
//! checks the answer again with its own exact power flow before anything is executed.

use crate::{HourInput, Objective, SafeDispatch, Status};
use anyhow::{Context, Result};
use sa2co_ipc::args::SolverArgs;
use sa2co_ipc::msg::*;
use sa2co_ipc::service::{self, Role};
use sa2co_ipc::wait::{Doorbell, Inbox, Shutdown};
use sa2co_ipc::{now_ns, topic, LifeKind, Meta, SolveStatus, Trace};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Scenario;

/// One request's hour: base injections, ESS lower and upper bounds, and the proposal to project.
type RequestHour<'a> = (Injections, &'a [f64], &'a [f64], Option<&'a [f64]>);

fn hour_of<'a>(h: &SolveRequestHeader, v: &'a [f64]) -> Result<RequestHour<'a>, String> {
    let s = sa2co_ipc::decode::solve_request(h, v)?;
    Ok((Injections { p_mw: s.p_mw.to_vec(), q_mvar: s.q_mvar.to_vec() }, s.lo, s.hi, s.proposal))
}

/// The process's entry point: its arguments from the command line.
pub fn main() -> Result<()> {
    let a: SolverArgs = sa2co_ipc::args::from_env("sa2co-solver", "Serves the single-step safe dispatch of a co-simulated run");
    let stop = Shutdown::install()?;
    let sc = Scenario::load_with(&a.scenario, &a.stress).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let buses: Vec<usize> = sc.ess.iter().map(|e| e.bus).collect();
    let node = service::node(Role::Solver, a.run)?;
    let requests = service::open_topic::<topic::SolveRequest>(&node, a.run)?;
    // A feeder DistFlow cannot model (meshed, or several sources): the process stays, as the run
    // expects, but does not subscribe, so the guard finds nobody to ask and holds
    // (`solver_unavailable`) instead of waiting for answers.
    let serving = match SafeDispatch::new(&sc.network, &buses, sc.limits.vmin_pu, sc.limits.vmax_pu) {
        Ok(sd) => Some((sd, requests.subscriber_builder().create().map_err(service::context("subscribing to solver requests"))?)),
        Err(e) => {
            eprintln!("sa2co-solver: {e:#}; it serves no requests (the guard holds where a proposal is unsafe)");
            None
        }
    };
    let answers = service::open_topic::<topic::SolveResponse>(&node, a.run)?;
    let answer_pub = service::publisher::<topic::SolveResponse>(&answers, sc.ess.len())?;
    let inbox = Inbox::new(&service::open_wake(&node, a.run, Role::Solver)?, a.spin)?;
    let guard = Doorbell::new(&service::open_wake(&node, a.run, Role::Guard)?, a.spin)?;
    let life = service::open_lifecycle(&node, a.run)?;
    let life_pub = life.publisher_builder().create().map_err(service::context("creating the lifecycle publisher"))?;
    let ready = Lifecycle::new(a.run.0, 0, LifeKind::Ready, Role::Solver, 0);
    life_pub.send_copy(ready).map_err(service::context("announcing readiness"))?;
    let Some((mut sd, request_sub)) = serving else {
        while inbox.until(None, &stop, || Ok::<_, sa2co_ipc::Error>(None::<()>))?.is_some() {}
        return Ok(());
    };

    while let Some(req) = inbox.until(None, &stop, || request_sub.receive().map_err(service::context("receiving a request")))? {
        let recv = now_ns();
        let h = *req.user_header();
        if !h.meta.is_for(a.run.0) {
            continue;
        }
        let started = std::time::Instant::now();
        let (status, worst, p) = match hour_of(&h, req.payload()) {
            Err(msg) => {
                eprintln!("sa2co-solver: step {}: bad request: {msg}", h.meta.step);
                (SolveStatus::Failed, 0.0, Vec::new())
            }
            Ok((inj, lo, hi, proposal)) => {
                let hour = HourInput { injections: &inj, ess_lo_mw: lo, ess_hi_mw: hi, c_e: h.c_e, c_r: h.c_r };
                let objective = proposal.map_or(Objective::Cost, |proposal| Objective::Project { proposal });
                match sd.solve(&hour, objective) {
                    Ok(d) => match d.status {
                        Status::Optimal => (SolveStatus::Optimal, 0.0, d.p_ess_mw),
                        Status::Infeasible { worst_violation_pu } => (SolveStatus::Infeasible, worst_violation_pu, d.p_ess_mw),
                        Status::Unverified { worst_violation_pu } => (SolveStatus::Unverified, worst_violation_pu, d.p_ess_mw),
                    },
                    Err(e) => {
                        eprintln!("sa2co-solver: step {}: {e}", h.meta.step);
                        (SolveStatus::Failed, 0.0, Vec::new())
                    }
                }
            }
        };
        let trace = Trace { solver_sent_ns: h.meta.sent_ns, solver_recv_ns: recv, ..h.trace };
        let header = SolveResponseHeader {
            meta: Meta::new(a.run.0, h.meta.step),
            status: status.code(),
            _reserved: 0,
            worst_violation_pu: worst,
            solve_ns: started.elapsed().as_nanos() as u64,
            trace,
        };
        // `send` stamps the send time last, as every message is: the guard's trace takes it as the reply time.
        if let Err(e) = service::send(&answer_pub, header, &[&p]) {
            eprintln!("sa2co-solver: step {}: the answer was not sent: {e}", h.meta.step);
        }
        guard.ring()?;
    }
    Ok(())
}
