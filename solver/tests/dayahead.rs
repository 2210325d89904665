//! The perfect-foresight day-ahead baseline against schedules built another way (idle, a greedy
//! price rule), all costed by eq. 1 with Newton–Raphson power flows, and against the ESS model
//! of eq. 2–6 applied hour by hour.

mod common;

use common::*;
use sa2co_sim::ess::EssParams;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Network;
use sa2co_solver::{DayAhead, DayInput, DaySchedule, Status};

const C_R: f64 = 50.0;

/// A GB-like day: cheap at night, an evening peak in both price and load.
fn day(net: &Network) -> (Vec<Injections>, Vec<f64>) {
    let bump = |t: usize, at: f64, w: f64| (-((t as f64 - at) / w).powi(2)).exp();
    let price = (0..24).map(|t| 40.0 + 90.0 * bump(t, 18.0, 3.0) - 15.0 * bump(t, 4.0, 3.0)).collect();
    let inj = (0..24).map(|t| Injections::from_loads(net, 0.35 + 0.25 * bump(t, 18.0, 4.0))).collect();
    (inj, price)
}

/// Eq. 1 with Newton–Raphson slack powers, and the worst voltage violation over the day.
fn cost_and_violation(net: &Network, inj: &[Injections], ess: &[EssParams], c_e: &[f64], p: &[Vec<f64>]) -> (f64, f64) {
    (0..inj.len()).fold((0.0, 0.0), |(c, v), t| {
        let s = ac(net, &inj[t], ess, &p[t]);
        (c + C_R * s.slack_p_mw + c_e[t] * p[t].iter().sum::<f64>(), v.max(violation(&s)))
    })
}

/// Charge as hard as eq. 5–6 allow in the `n` cheapest hours, discharge in the `n` dearest.
fn greedy(ess: &[EssParams], c_e: &[f64], soe0: &[f64], n: usize) -> Vec<Vec<f64>> {
    let mut order: Vec<usize> = (0..c_e.len()).collect();
    order.sort_by(|&a, &b| c_e[a].total_cmp(&c_e[b]));
    let mut soe = soe0.to_vec();
    (0..c_e.len())
        .map(|t| {
            let rank = order.iter().position(|&h| h == t).unwrap();
            ess.iter()
                .zip(soe.iter_mut())
                .map(|(e, s)| {
                    let (lo, hi) = e.bounds(*s);
                    let p = if rank < n {
                        hi
                    } else if rank >= c_e.len() - n {
                        lo
                    } else {
                        0.0
                    };
                    *s = e.next_soe(*s, p);
                    p
                })
                .collect()
        })
        .collect()
}

/// Eq. 2–6 hold hour by hour and every hour passes a Newton–Raphson AC check.
fn assert_physical(net: &Network, inj: &[Injections], ess: &[EssParams], soe0: &[f64], d: &DaySchedule) {
    assert_eq!(d.soe[0], soe0);
    assert_eq!(d.hours.len(), 24);
    assert_eq!(d.soe_end(), &d.soe[24][..]);
    assert!(d.clamped_mw < 1e-6, "clamp {}", d.clamped_mw);
    for (t, hour) in d.hours.iter().enumerate() {
        for (k, e) in ess.iter().enumerate() {
            let (p, s) = (d.p_ess_mw[t][k], d.soe[t][k]);
            let (lo, hi) = e.bounds(s);
            // Exactly: the environment refuses anything beyond eq. 5–6 by more than 1e-9 MW.
            assert!(p >= lo && p <= hi, "hour {t} {}: {p} MW outside [{lo}, {hi}] at SoE {s}", e.name);
            assert!((d.soe[t + 1][k] - e.next_soe(s, p)).abs() < 1e-12);
            assert!((e.soe_min..=e.soe_max).contains(&d.soe[t + 1][k]));
        }
        let s = ac(net, &inj[t], ess, &d.p_ess_mw[t]);
        assert_eq!(violation(&s), 0.0, "hour {t}");
        assert!((s.slack_p_mw - hour.slack_p_mw).abs() < 1e-7);
        assert_eq!(hour.worst_violation_pu, 0.0);
    }
}

#[test]
fn day_ahead_beats_idle_and_greedy_and_keeps_every_limit() {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    let (inj, c_e) = day(&net);
    let soe0 = vec![0.1; 4];
    let mut da = DayAhead::new(&net, &ess, VMIN, VMAX, 24).unwrap();
    let d = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: &soe0 }).unwrap();
    assert_eq!(d.status, Status::Optimal);
    assert_eq!(d.simultaneous, 0);
    assert_physical(&net, &inj, &ess, &soe0, &d);
    let (cost, _) = cost_and_violation(&net, &inj, &ess, &c_e, &d.p_ess_mw);
    assert!((cost - d.cost).abs() < 1e-6, "{cost} vs reported {}", d.cost);
    assert!((d.objective - d.cost).abs() < 1e-4, "model {} vs AC {}", d.objective, d.cost);

    let (idle, _) = cost_and_violation(&net, &inj, &ess, &c_e, &vec![vec![0.0; 4]; 24]);
    assert!(cost < idle - 1.0, "day-ahead {cost} vs idle {idle}");
    let mut compared = 0;
    for n in 2..=8 {
        let g = greedy(&ess, &c_e, &soe0, n);
        let (gc, gv) = cost_and_violation(&net, &inj, &ess, &c_e, &g);
        if gv == 0.0 {
            assert!(cost <= gc + 1e-6, "day-ahead {cost} vs greedy({n}) {gc}");
            compared += 1;
        }
    }
    assert!(compared >= 3, "only {compared} greedy schedules were safe");

    // The next day starts where this one ended.
    let d2 = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: d.soe_end() }).unwrap();
    assert_eq!(d2.status, Status::Optimal);
    assert_physical(&net, &inj, &ess, d.soe_end(), &d2);
}

#[test]
fn day_ahead_charging_stops_at_the_lower_voltage_limit() {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    // One cheap hour with a heavy load: charging 1 MWh there costs C_R = 50 and saves
    // 0.95² × (100 + 50) ≈ 135 at any other hour, so every ESS wants to charge flat out at 03:00.
    // The other hours are lighter (at 0.6 the idle feeder itself sits just below 0.95).
    let inj: Vec<Injections> = (0..24).map(|t| Injections::from_loads(&net, if t == 3 { 0.6 } else { 0.4 })).collect();
    let c_e: Vec<f64> = (0..24).map(|t| if t == 3 { 0.0 } else { 100.0 }).collect();
    let full: Vec<f64> = ess.iter().map(|e| e.p_max_mw).collect();
    // Premise: flat out breaks V_min at that load.
    assert!(violation(&ac(&net, &inj[3], &ess, &full)) > 0.0);
    let soe0 = vec![0.1; 4];
    let mut da = DayAhead::new(&net, &ess, VMIN, VMAX, 24).unwrap();
    let d = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: &soe0 }).unwrap();
    assert_eq!(d.status, Status::Optimal);
    assert_physical(&net, &inj, &ess, &soe0, &d);
    let s = ac(&net, &inj[3], &ess, &d.p_ess_mw[3]);
    let (bus, v) = s.min_vm();
    assert!((VMIN..VMIN + 1e-4).contains(&v), "hour 3: binding bus {} at {v}", net.buses[bus].id);
    assert!(d.p_ess_mw[3].iter().sum::<f64>() > 0.1, "it charged {:?}", d.p_ess_mw[3]);
}

#[test]
fn negative_prices_reward_burning_energy_but_the_schedule_stays_physical() {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    let (inj, price) = day(&net);
    // C_r + C_e < 0 in most hours: absorbing energy pays, and losing it in the round trip pays too.
    let c_e: Vec<f64> = price.iter().map(|p| p - 120.0).collect();
    let soe0 = vec![0.5; 4];
    let mut da = DayAhead::new(&net, &ess, VMIN, VMAX, 24).unwrap();
    let d = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: &soe0 }).unwrap();
    assert_eq!(d.status, Status::Optimal);
    assert!(d.simultaneous > 0, "the relaxation did not charge and discharge at once");
    assert_physical(&net, &inj, &ess, &soe0, &d);
    let (cost, _) = cost_and_violation(&net, &inj, &ess, &c_e, &d.p_ess_mw);
    let (idle, _) = cost_and_violation(&net, &inj, &ess, &c_e, &vec![vec![0.0; 4]; 24]);
    assert!(cost < idle, "day-ahead {cost} vs idle {idle}");
    for n in 2..=8 {
        let g = greedy(&ess, &c_e, &soe0, n);
        let (gc, gv) = cost_and_violation(&net, &inj, &ess, &c_e, &g);
        if gv == 0.0 {
            assert!(cost <= gc + 1e-6, "day-ahead {cost} vs greedy({n}) {gc}");
        }
    }
}

#[test]
fn a_day_with_an_impossible_hour_is_infeasible_not_safe() {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    let (mut inj, c_e) = day(&net);
    // Nominal load at 18:00: no discharge lifts bus 18 to 0.95 (the single-step test shows it).
    inj[18] = Injections::from_loads(&net, 1.0);
    let soe0 = vec![0.5; 4];
    let mut da = DayAhead::new(&net, &ess, VMIN, VMAX, 24).unwrap();
    let d = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: &soe0 }).unwrap();
    let Status::Infeasible { worst_violation_pu } = d.status else { panic!("{:?}", d.status) };
    assert!(!d.status.is_safe());
    let s = ac(&net, &inj[18], &ess, &d.p_ess_mw[18]);
    assert!((violation(&s) - worst_violation_pu).abs() < 1e-7);
    // Least violation at that hour: it discharges everything it can.
    let idle = ac(&net, &inj[18], &ess, &[0.0; 4]);
    assert!(violation(&s) < violation(&idle) - 1e-3);
}

#[test]
fn bad_day_inputs_are_refused() {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    let (inj, c_e) = day(&net);
    let mut da = DayAhead::new(&net, &ess, VMIN, VMAX, 24).unwrap();
    assert!(da.solve_day(&DayInput { injections: &inj[..23], c_e: &c_e, c_r: C_R, soe_init: &[0.1; 4] }).is_err());
    let e = da.solve_day(&DayInput { injections: &inj, c_e: &c_e, c_r: C_R, soe_init: &[0.1, 0.1, 0.95, 0.1] }).err().unwrap();
    assert!(e.to_string().contains("ESS3"), "{e}");
    let mut bad = ess.clone();
    bad[1].eta_ch = 1.5;
    assert!(DayAhead::new(&net, &bad, VMIN, VMAX, 24).err().unwrap().to_string().contains("eta_ch"));
}
