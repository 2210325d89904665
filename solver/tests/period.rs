//! The perfect-foresight baseline over a real period (ieee33, training period: 20 GB days),
//! checked against the environment on its own: the idle baseline against `rollout`, the executed
//! commands replayed through a fresh environment, each one inside eq. 5–6 exactly.

use sa2co_sim::env::rollout;
use sa2co_sim::{data_dir, Env, PeriodName, Scenario};
use sa2co_solver::period::perfect_foresight;

#[test]
fn ieee33_training_period_executes_safely_and_beats_idle_every_day() {
    let sc = Scenario::load(&data_dir().join("../scenarios/ieee33.toml")).unwrap();
    let mut env = Env::new(&sc, PeriodName::Train).unwrap();
    let mut seen = 0;
    let run = perfect_foresight(&mut env, |d, _| {
        assert_eq!(d, seen);
        seen += 1;
    })
    .unwrap();
    assert_eq!(run.days.len(), 20);
    assert_eq!(seen, 20);

    let mut fresh = Env::new(&sc, PeriodName::Train).unwrap();
    let idle = vec![0.0; sc.ess.len()];
    assert_eq!(run.uncontrolled, rollout(&mut fresh, |_| idle.clone()).unwrap());
    // Premise: the idle feeder breaks V_min in some hours, so safety is not free.
    assert!(run.uncontrolled.hours_outside_limits > 0);

    assert_eq!(run.executed.steps, 480);
    assert_eq!(run.executed.hours_outside_limits, 0);
    assert!(run.executed.min_vm_pu >= sc.limits.vmin_pu && run.executed.max_vm_pu <= sc.limits.vmax_pu);
    for (d, day) in run.days.iter().enumerate() {
        assert_eq!(day.status, sa2co_solver::Status::Optimal, "day {d}");
        assert_eq!(day.unsafe_hours, 0);
        assert!(day.clamped_mw < 1e-6, "day {d}: clamp {}", day.clamped_mw);
        assert!(day.relaxation_gap < 1e-6, "day {d}: gap {}", day.relaxation_gap);
        assert_eq!(day.p_ess_mw.len(), 24);
    }
    // Idle is a feasible schedule of every day whose idle hours are safe, from any SoE.
    let idle_hours_unsafe: Vec<usize> = {
        fresh.reset().unwrap();
        (0..20).map(|_| (0..24).filter(|_| fresh.step(&idle).unwrap().violations > 0).count()).collect()
    };
    for (d, day) in run.days.iter().enumerate().filter(|(d, _)| idle_hours_unsafe[*d] == 0) {
        assert!(day.cost_gbp <= day.uncontrolled_cost_gbp + 1e-6, "day {d}: {} vs idle {}", day.cost_gbp, day.uncontrolled_cost_gbp);
    }
    assert!(run.executed.cost_per_day_gbp < run.uncontrolled.cost_per_day_gbp);

    // Replay: day 1 from the scenario's SoE, each next day from where the last one ended, every
    // command inside the bounds at the replayed SoE without any tolerance.
    fresh.reset().unwrap();
    let mut total = 0.0;
    for day in &run.days {
        for p in &day.p_ess_mw {
            for (k, (lo, hi)) in fresh.bounds().into_iter().enumerate() {
                assert!(lo <= p[k] && p[k] <= hi, "{} MW outside [{lo}, {hi}]", p[k]);
            }
            total += fresh.step(p).unwrap().cost_gbp;
        }
        assert_eq!(fresh.soe(), &day.soe_end[..]);
    }
    assert!((total - run.executed.total_cost_gbp).abs() < 1e-9 * total.abs());
}
