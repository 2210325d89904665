//! The MDP against the data file read independently, closed forms and the power balance.

use sa2co_sim::env::{hour_cost, rollout};
use sa2co_sim::scenario::RewardBaseline;
use sa2co_sim::{data_dir, Env, PeriodName, Scenario};
use std::path::PathBuf;

fn scenario_path(name: &str) -> PathBuf {
    data_dir().join("../scenarios").join(name)
}

fn ieee33() -> Scenario {
    Scenario::load(&scenario_path("ieee33.toml")).unwrap()
}

/// The CSV read by hand: (timestamp, price, load, wind, solar) per line.
fn raw_rows() -> Vec<(String, Vec<Option<f64>>)> {
    let text = std::fs::read_to_string(data_dir().join("gb_2019_2020_hourly.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_owned(), f[1..].iter().map(|x| x.parse().ok()).collect())
        })
        .collect()
}

#[test]
fn periods_have_the_papers_lengths() {
    let sc = ieee33();
    assert_eq!(Env::new(&sc, PeriodName::Train).unwrap().hours(), 480); // one episode of Table II
    assert_eq!(Env::new(&sc, PeriodName::Test).unwrap().hours(), 3360);
}

#[test]
fn observation_matches_the_csv_scaled_by_the_stated_rule() {
    let sc = ieee33();
    let rows = raw_rows();
    let peak = |c: usize| rows.iter().filter_map(|r| r.1[c]).fold(f64::MIN, f64::max);
    let first = rows.iter().position(|r| r.0 == "2020-04-13T00:00:00Z").unwrap();
    let mut env = Env::new(&sc, PeriodName::Test).unwrap();
    let l = env.layout();
    let idle = vec![0.0; 4];
    for t in 0..30 {
        let obs = env.observation();
        let row = &rows[first + t].1;
        let load_factor = sc.scaling.load_scale * row[1].unwrap() / peak(1);
        let bus18 = 17;
        assert!((obs[l.load().start + bus18] - 0.090 * load_factor).abs() < 1e-12, "hour {t}");
        for h in 0..24 {
            assert_eq!(obs[l.prices().start + h], rows[first + t + h].1[0].unwrap());
        }
        assert!((obs[l.wt().start + 1] - 0.4 * row[2].unwrap() / peak(2)).abs() < 1e-12);
        assert!((obs[l.pv().start + 2] - 0.2 * row[3].unwrap() / peak(3)).abs() < 1e-12);
        env.step(&idle).unwrap();
    }
}

#[test]
fn every_step_balances_power_and_prices_it_by_eq1() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    for t in 0..48 {
        // Charge in the night, discharge in the evening, within bounds.
        let b = env.bounds();
        let a: Vec<f64> = b
            .iter()
            .map(|&(lo, hi)| {
                if t % 24 < 6 {
                    hi
                } else if t % 24 >= 17 {
                    lo
                } else {
                    0.0
                }
            })
            .collect();
        let inj = env.base_injections();
        let net_base: f64 = inj.p_mw.iter().sum();
        let price = env.price();
        let s = env.step(&a).unwrap();
        let loss = env.solution().loss_mw;
        // Substation supplies loads − RE + ESS charging + losses.
        assert!((s.slack_p_mw - (-net_base + a.iter().sum::<f64>() + loss)).abs() < 1e-7);
        assert!((s.cost_gbp - (35.65 * s.slack_p_mw + price * a.iter().sum::<f64>())).abs() < 1e-9);
        assert_eq!(hour_cost(35.65, s.slack_p_mw, price, &a), s.cost_gbp);
    }
}

#[test]
fn soe_follows_the_closed_form_and_stops_at_its_limit() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Test).unwrap();
    let e = &sc.ess[0]; // 150 kW / 600 kWh from SoE 0.1
    let mut soe = Vec::new();
    for _ in 0..6 {
        let mut a = vec![0.0; 4];
        a[0] = env.bounds()[0].1;
        env.step(&a).unwrap();
        soe.push(env.soe()[0]);
    }
    // 0.15 MW x 0.95 / 0.6 MWh = 0.2375 per hour: 0.3375, 0.575, 0.8125, then capped at 0.9.
    let expect = [0.3375, 0.575, 0.8125, 0.9, 0.9, 0.9];
    for (s, x) in soe.iter().zip(expect) {
        assert!((s - x).abs() < 1e-12, "{soe:?}");
    }
    assert_eq!(env.bounds()[0].1, 0.0);
    assert!((env.bounds()[0].0 + e.p_max_mw).abs() < 1e-15);
}

#[test]
fn violations_are_counted_and_penalised() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let idle = vec![0.0; 4];
    while env.hour() != 24 + 18 {
        env.step(&idle).unwrap();
    }
    // The reward's baseline, by hand: the same hour's slack power with every ESS idle, at C_r (eq. 1 with no ESS term).
    assert_eq!(sc.reward.baseline, RewardBaseline::Idle);
    let idle_cost = sc.tariff.grid_price_gbp_per_mwh * env.power_flow(&idle).unwrap().slack_p_mw;
    let full: Vec<f64> = sc.ess.iter().map(|e| e.p_max_mw).collect();
    let s = env.step(&full).unwrap();
    let by_hand = env.voltages().iter().filter(|&&v| !(0.95..=1.05).contains(&v)).count();
    assert!(by_hand > 0, "full charge at 18:00 should break V_min on the second training day");
    assert_eq!(s.violations, by_hand);
    let expect = -((s.cost_gbp - idle_cost) / sc.reward.cost_scale_gbp + sc.reward.violation_penalty * by_hand as f64);
    assert!((s.reward - expect).abs() < 1e-12);
}

#[test]
fn against_the_idle_baseline_the_idle_feeder_earns_only_its_penalties() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let idle = vec![0.0; 4];
    let mut plain = sc.clone();
    plain.reward.baseline = RewardBaseline::None;
    let mut env_plain = Env::new(&plain, PeriodName::Train).unwrap();
    let mut offsets = Vec::new();
    while !env.done() {
        let s = env.step(&idle).unwrap();
        assert_eq!(s.reward, -(s.violations as f64) * sc.reward.violation_penalty, "hour {}", s.hour);
        offsets.push(s.reward - env_plain.step(&idle).unwrap().reward);
    }
    // For any other command the two rewards differ by the same hourly amount: the idle cost / C_W.
    let (mut a, mut b) = (Env::new(&sc, PeriodName::Train).unwrap(), Env::new(&plain, PeriodName::Train).unwrap());
    let mut rng = 7u64;
    while !a.done() {
        let p: Vec<f64> = a
            .bounds()
            .iter()
            .map(|&(lo, hi)| {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                lo + (hi - lo) * ((rng >> 11) as f64 / (1u64 << 53) as f64)
            })
            .collect();
        let (sa, sb) = (a.step(&p).unwrap(), b.step(&p).unwrap());
        assert!((sa.reward - sb.reward - offsets[sa.hour]).abs() < 1e-12, "hour {}", sa.hour);
    }
}

#[test]
fn commands_outside_bounds_or_not_finite_are_refused() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let e = env.step(&[0.0, 0.0, 0.0, -0.01]).unwrap_err().to_string(); // SoE at its minimum
    assert!(e.contains("ESS4") && e.contains("outside its bounds"), "{e}");
    assert!(env.step(&[f64::NAN, 0.0, 0.0, 0.0]).is_err());
    assert!(env.step(&[0.0, 0.0]).unwrap_err().to_string().contains("2 ESS powers"));
    assert_eq!(env.hour(), 0, "refused commands do not advance time");
}

#[test]
fn idle_rollout_costs_the_grid_tariff_times_the_energy_drawn() {
    let sc = ieee33();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let mut energy = 0.0;
    let mut env2 = Env::new(&sc, PeriodName::Train).unwrap();
    while !env2.done() {
        energy += env2.step(&[0.0; 4]).unwrap().slack_p_mw;
    }
    let sum = rollout(&mut env, |_| vec![0.0; 4]).unwrap();
    assert_eq!(sum.steps, 480);
    assert!((sum.total_cost_gbp - 35.65 * energy).abs() < 1e-6);
    assert!(sum.hours_outside_limits < 480 / 50, "uncontrolled must stay inside limits in nearly every hour");
}
