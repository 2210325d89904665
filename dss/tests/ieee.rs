//! IEEE 13, 34 and 123 node feeders against the committed OpenDSS references
//! (scripts/opendss-reference.py): per-node |V| within 1e-4 p.u., angle within
//! 0.01°, total losses within 0.1 %, and the regulator control loop landing on
//! OpenDSS's taps.

use num_complex::Complex64 as C;
use sa2co_dss::{Feeder, SolveOptions};
use std::collections::HashMap;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/feeders/opendss/");

struct Reference {
    nodes: Vec<(String, f64, f64, f64, f64)>,
    losses_kw: f64,
    losses_kvar: f64,
    taps: Vec<(String, usize, f64, i64)>,
}

fn reference(key: &str) -> Reference {
    let mut r = csv::Reader::from_path(format!("{ROOT}reference/{key}.csv")).unwrap();
    let nodes = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            let f = |i: usize| rec[i].parse::<f64>().unwrap();
            (rec[0].to_string(), f(1), f(2), f(3), f(4))
        })
        .collect();
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(format!("{ROOT}reference/{key}.json")).unwrap()).unwrap();
    let taps = meta["taps"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v["winding"].as_u64().unwrap() as usize, v["tap_pu"].as_f64().unwrap(), v["tap_position"].as_i64().unwrap()))
        .collect();
    Reference { nodes, losses_kw: meta["losses_kw"].as_f64().unwrap(), losses_kvar: meta["losses_kvar"].as_f64().unwrap(), taps }
}

fn tight() -> SolveOptions {
    SolveOptions { tolerance: 1e-12, max_iterations: 500, min_iterations: 2, controls: false, max_control_iter: 1 }
}

fn check_fixed_taps(key: &str, master: &str) {
    let r = reference(key);
    let mut f = Feeder::from_file(format!("{ROOT}{master}")).unwrap();
    for (t, w, tap, _) in &r.taps {
        f.set_tap(t, *w, *tap).unwrap();
    }
    let sol = f.solve_with(&tight(), &[]).unwrap();
    let index: HashMap<&str, usize> = f.node_names().iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
    assert_eq!(index.len(), r.nodes.len(), "{key}: node count");
    let (mut worst_v, mut worst_a) = (0.0f64, 0.0f64);
    for (name, vmag, vang, _pu, kvb) in &r.nodes {
        let i = *index.get(name.as_str()).unwrap_or_else(|| panic!("{key}: node {name} missing"));
        let base = f.node_vbase()[i];
        assert!((base - kvb * 1000.0).abs() <= 1e-9 * base, "{key} {name}: voltage base {base} vs {}", kvb * 1000.0);
        let v: C = sol.voltages[i];
        let dv = (v.norm() - vmag).abs() / base;
        let mut da = (v.arg().to_degrees() - vang).abs();
        if da > 180.0 {
            da = 360.0 - da;
        }
        worst_v = worst_v.max(dv);
        worst_a = worst_a.max(da);
        assert!(dv <= 1e-4, "{key} {name}: |V| {} vs OpenDSS {vmag} ({dv:e} p.u.)", v.norm());
        assert!(da <= 0.01, "{key} {name}: angle {} vs OpenDSS {vang} ({da} deg)", v.arg().to_degrees());
    }
    let losses = f.losses();
    let (p, q) = (losses.re / 1e3, losses.im / 1e3);
    println!("{key}: worst |V| {worst_v:e} p.u., worst angle {worst_a:e} deg, losses {p} kW / OpenDSS {} kW, {q} kvar / {} kvar", r.losses_kw, r.losses_kvar);
    assert!((p - r.losses_kw).abs() <= 1e-3 * r.losses_kw.abs(), "{key}: losses {p} kW vs OpenDSS {}", r.losses_kw);
    assert!((q - r.losses_kvar).abs() <= 1e-3 * r.losses_kvar.abs(), "{key}: losses {q} kvar vs OpenDSS {}", r.losses_kvar);
}

fn check_control_loop(key: &str, master: &str) {
    let r = reference(key);
    let mut f = Feeder::from_file(format!("{ROOT}{master}")).unwrap();
    let sol = f.solve().unwrap();
    let ours: HashMap<String, (f64, i32)> = f.regulator_taps().into_iter().map(|(n, t, p)| (n, (t, p))).collect();
    println!("{key}: {} control iterations, taps {ours:?}", sol.control_iterations);
    for (t, _, tap, pos) in &r.taps {
        let (our_tap, our_pos) = ours[t];
        assert_eq!(our_pos as i64, *pos, "{key}: Transformer.{t} tap position {our_pos} vs OpenDSS {pos}");
        assert!((our_tap - tap).abs() < 1e-12, "{key}: Transformer.{t} tap {our_tap} vs OpenDSS {tap}");
    }
}

#[test]
fn ieee13_matches_opendss() {
    check_fixed_taps("ieee13", "13Bus/IEEE13Nodeckt.dss");
}

#[test]
fn ieee34_matches_opendss() {
    check_fixed_taps("ieee34", "34Bus/ieee34Mod1.dss");
}

#[test]
fn ieee123_matches_opendss() {
    check_fixed_taps("ieee123", "123Bus/IEEE123Master.dss");
}

#[test]
fn ieee13_regulators_reach_opendss_taps() {
    check_control_loop("ieee13", "13Bus/IEEE13Nodeckt.dss");
}

#[test]
fn ieee34_regulators_reach_opendss_taps() {
    check_control_loop("ieee34", "34Bus/ieee34Mod1.dss");
}

#[test]
fn ieee123_regulators_reach_opendss_taps() {
    check_control_loop("ieee123", "123Bus/IEEE123Master.dss");
}

/// The injection interface a dispatch environment will use: generation equal
/// to a constant-PQ load at its node must give the state with that load off.
#[test]
fn injections_cancel_a_constant_power_load() {
    let dir = format!("{ROOT}13Bus");
    let text = std::fs::read_to_string(format!("{dir}/IEEE13Nodeckt.dss")).unwrap();
    let mut with_load = Feeder::new(sa2co_dss::Circuit::from_str(&text, "IEEE13Nodeckt.dss", &dir).unwrap()).unwrap();
    let off = format!("{text}\nEdit Load.634a kW=0 kvar=0\n");
    let mut without = Feeder::new(sa2co_dss::Circuit::from_str(&off, "IEEE13Nodeckt.dss", &dir).unwrap()).unwrap();
    let k = with_load.node_names().iter().position(|n| n == "634.1").unwrap();
    let mut s = vec![C::new(0.0, 0.0); with_load.node_names().len()];
    s[k] = C::new(160e3, 110e3);
    let a = with_load.solve_with(&tight(), &s).unwrap();
    let b = without.solve_with(&tight(), &[]).unwrap();
    let plain = with_load.solve_with(&tight(), &[]).unwrap();
    let base = with_load.node_vbase();
    let worst = |x: &[C], y: &[C]| x.iter().zip(y).zip(base).map(|((p, q), vb)| (p - q).norm() / vb).fold(0.0, f64::max);
    assert!(worst(&a.voltages, &b.voltages) < 1e-9, "injection did not cancel the load");
    assert!(worst(&plain.voltages, &b.voltages) > 1e-3, "the load makes no difference (test would not fail)");
}
