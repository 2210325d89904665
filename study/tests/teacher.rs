//! The teacher the actor imitates is the MPC that `sa2co eval --algo mpc` scores.

use sa2co_agent::action_to_power;
use sa2co_agent::policy::Precision;
use sa2co_agent::teacher::rollout;
use sa2co_core::guard::GuardFlags;
use sa2co_core::Mode;
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_study::eval::{evaluate, EvalArgs, Row};

/// Over the training period of ieee33, the teacher's label in each state of its own rollout is,
/// mapped back to MW, the command MPC's row executes in that hour, for every hour up to the first
/// one the guard changed (the rollout is guarded, the MPC row is not); the guard leaves most of
/// the period to MPC, so the comparison covers most of it.
#[test]
fn the_teachers_labels_are_mpcs_commands() {
    let file = sa2co_sim::data_dir().join("../scenarios/ieee33.toml");
    let sc = Scenario::load(&file).unwrap();
    let args = EvalArgs {
        scenario: file.clone(),
        stress: Default::default(),
        algo: Row::Mpc,
        checkpoint: None,
        period: PeriodName::Train,
        guard: GuardFlags { guard_mode: Mode::Unguarded, ..GuardFlags::default() },
        actor: Precision::F32,
        json: None,
        trace: None,
    };
    let (_, trace) = evaluate(&args, &sc).unwrap();
    let labels = rollout(&sc, None).unwrap();
    assert_eq!(labels.unlabelled, 0);
    assert_eq!(labels.obs.len(), trace.len());
    let layout = Env::new(&sc, PeriodName::Train).unwrap().layout();
    let soe = |o: &[f64]| o[layout.soe()].to_vec();
    let mut same = 0;
    for (i, ((obs, a), row)) in labels.obs.iter().zip(&labels.action).zip(&trace).enumerate() {
        // The rollout left MPC's trajectory where the guard changed a command.
        if i > 0 && soe(obs) != trace[i - 1].soe {
            break;
        }
        let (lo, hi) = (&obs[layout.p_min()], &obs[layout.p_max()]);
        let p: Vec<f64> = a.iter().enumerate().map(|(k, &x)| action_to_power(x, lo[k], hi[k])).collect();
        for (x, y) in p.iter().zip(&row.p_ess_mw) {
            assert!((x - y).abs() < 1e-9, "hour {}: label {p:?} MW, MPC executed {:?} MW", row.hour, row.p_ess_mw);
        }
        same += 1;
    }
    assert!(same >= trace.len() / 2, "the two trajectories agree for {same} of {} hours", trace.len());
}
