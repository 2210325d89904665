//! The `sa2co opf` report: its JSON shape, and its numbers against a Newton–Raphson power flow.

mod common;

use common::*;
use sa2co_sim::powerflow::{Injections, NewtonRaphson, PowerFlowSolver};
use sa2co_solver::opf::single_period_opf;
use serde_json::Value;
use std::collections::BTreeSet;

fn keys(v: &Value) -> BTreeSet<&str> {
    v.as_object().unwrap().keys().map(|k| k.as_str()).collect()
}

#[test]
fn report_has_exactly_the_agreed_fields_and_true_numbers() {
    let net = net("case33bw.m");
    let inj = Injections::from_loads(&net, 0.6);
    let ess = [(18, 0.2), (33, 0.3)];
    let (c_e, c_r) = (-200.0, 50.0);
    let r = single_period_opf(&net, &inj, &ess, c_e, c_r, VMIN, VMAX).unwrap();
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(keys(&v), BTreeSet::from(["status", "objective", "ess_mw", "slack_p_mw", "buses", "relaxation_gap", "solve_ms"]));
    assert_eq!(v["status"], "optimal");
    assert_eq!(keys(&v["ess_mw"][0]), BTreeSet::from(["bus", "p_mw"]));
    assert_eq!(keys(&v["buses"][0]), BTreeSet::from(["bus", "vm_pu"]));
    assert_eq!(r.ess_mw.iter().map(|e| e.bus).collect::<Vec<_>>(), vec![18, 33]);
    assert_eq!(r.buses.iter().map(|b| b.bus).collect::<Vec<_>>(), (1..=33).collect::<Vec<_>>());

    let mut with_ess = inj.clone();
    for e in &r.ess_mw {
        with_ess.add(net.bus_index(e.bus).unwrap(), -e.p_mw, 0.0);
        assert!(e.p_mw.abs() <= 0.3 + 1e-12);
    }
    let s = NewtonRaphson::new(&net).solve(&with_ess).unwrap();
    for (b, vm) in r.buses.iter().zip(&s.vm_pu) {
        assert!((b.vm_pu - vm).abs() < 1e-8);
        assert!((VMIN..=VMAX).contains(vm));
    }
    assert!((r.slack_p_mw - s.slack_p_mw).abs() < 1e-7);
    let total: f64 = r.ess_mw.iter().map(|e| e.p_mw).sum();
    assert!((r.objective - (c_r * s.slack_p_mw + c_e * total)).abs() < 1e-6);
    assert!(r.relaxation_gap >= 0.0 && r.relaxation_gap < 1e-6 && r.solve_ms > 0.0);
}

#[test]
fn overloaded_feeder_reports_infeasible_and_bad_ratings_are_refused() {
    let net = net("case33bw.m");
    let inj = Injections::from_loads(&net, 1.0);
    let r = single_period_opf(&net, &inj, &[(18, 0.2)], 40.0, 50.0, VMIN, VMAX).unwrap();
    assert!(matches!(r.status, sa2co_solver::Status::Infeasible { .. }), "{:?}", r.status);
    assert!((r.ess_mw[0].p_mw + 0.2).abs() < 1e-6, "least violation discharges fully: {}", r.ess_mw[0].p_mw);
    let e = single_period_opf(&net, &inj, &[(18, -0.2)], 40.0, 50.0, VMIN, VMAX).err().unwrap();
    assert!(e.to_string().contains("bus 18") && e.to_string().contains("PMAX"), "{e}");
}
