//! `sa2co scenario new`'s design on case69: a scenario sa2co accepts, whose idle feeder stays
//! inside the limits over the training period, with no load to spare.

use sa2co_sim::env::{rollout, Env};
use sa2co_sim::scenario_new::{Draft, Request};
use sa2co_sim::timeseries::GbSeries;
use sa2co_sim::{data_dir, Network, PeriodName, Scenario};

fn idle_violations(sc: &Scenario) -> usize {
    let mut env = Env::new(sc, PeriodName::Train).unwrap();
    let idle = vec![0.0; sc.ess.len()];
    rollout(&mut env, |_| idle.clone()).unwrap().violations
}

/// case69 with the command's default devices (4 ESS, 3 WT, 3 PV), the scale searched or given.
fn case69(load_scale: Option<f64>) -> Request {
    Request {
        name: "case69".into(),
        network_path: "../data/networks/case69.m".into(),
        series_path: "../data/gb_2019_2020_hourly.csv".into(),
        n_ess: 4,
        n_wt: 3,
        n_pv: 3,
        min_distance: 3,
        load_scale,
    }
}

#[test]
fn case69_scenario_is_valid_and_its_load_scale_is_the_largest_safe_one() {
    let net = Network::from_file(&data_dir().join("networks/case69.m")).unwrap();
    let series = GbSeries::from_file(&data_dir().join("gb_2019_2020_hourly.csv")).unwrap();
    let draft = Draft::design(case69(None), &net, &series).unwrap();
    let sc = draft.scenario(&net, &series).unwrap();
    assert_eq!((sc.ess.len(), sc.wt.len(), sc.pv.len()), (4, 3, 3));
    // The weakest bus of case69 (65, Baran & Wu) carries the first ESS.
    assert_eq!(sc.ess[0].bus, 65);
    // Sizes from the peak: the ESS total is ieee33's 550 kW per 2.786 MW of peak, to 10 kW a unit.
    let peak = sc.scaling.load_scale * net.total_load_mw();
    let ess_total: f64 = sc.ess.iter().map(|e| e.p_max_mw).sum();
    assert!((ess_total - 0.55 * peak / 2.786).abs() <= 4.0 * 0.005, "{ess_total} MW for a {peak} MW peak");
    assert_eq!(idle_violations(&sc), 0);
    // With the same devices, one step more load breaks a limit in some training hour.
    let mut bigger = sc.clone();
    bigger.scaling.load_scale += 0.05;
    assert!(idle_violations(&bigger) > 0, "load_scale {} is not the largest", sc.scaling.load_scale);
    // The TOML on disk reads back as the same scenario.
    let text = draft.toml();
    let again = Scenario::parse(&text, "case69.toml", |_, _| Ok((net.clone(), series.clone()))).unwrap();
    assert_eq!(again.ess, sc.ess);
    // Its peaks are stated: the series' largest values, as a scenario without them would take.
    let p = again.scaling.peaks.expect("the draft states its peaks");
    assert_eq!((p.load_mw, p.wind_mw, p.solar_mw), (45429.0, 13667.0, 9605.0), "the file's maxima (data/gb_2019_2020_hourly.csv)");
}

/// A scale given is kept, whatever the idle feeder does at it, and the scenario says where the
/// feeder then is: one step past the largest safe scale, some training hour is outside.
#[test]
fn a_given_load_scale_is_kept_and_its_unsafe_hours_told() {
    let net = Network::from_file(&data_dir().join("networks/case69.m")).unwrap();
    let series = GbSeries::from_file(&data_dir().join("gb_2019_2020_hourly.csv")).unwrap();
    let req = case69;
    let found = Draft::design(req(None), &net, &series).unwrap().load_scale;
    let over = found + 0.5;
    let draft = Draft::design(req(Some(over)), &net, &series).unwrap();
    let sc = draft.scenario(&net, &series).unwrap();
    assert_eq!(sc.scaling.load_scale, over);
    assert!(draft.idle_train_unsafe_hours > 0, "at {over}, past the largest safe {found}");
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let idle = vec![0.0; sc.ess.len()];
    assert_eq!(draft.idle_train_unsafe_hours, rollout(&mut env, |_| idle.clone()).unwrap().hours_outside_limits);
    assert!(draft.toml().contains(&format!("outside the limits in {} of its hours", draft.idle_train_unsafe_hours)));
    assert!(Draft::design(req(Some(-1.0)), &net, &series).is_err());
}
