//! The security network learns the exact power flow: trained on power flows of the proposals
//! [`judge`] draws (both extremes and uniform ones)
//! over the training period until it freezes, its voltages on fresh power flows (new draws, never
//! seen in training) stay within the freeze threshold, and it lets no unsafe one of them pass.

use rand::{Rng, SeedableRng};
use sa2co_agent::train::SecurityConfig;
use sa2co_guard::net_vs_exact::judge;
use sa2co_learn::security::SecurityTrainer;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{Env, PeriodName, Scenario};

/// p.u.; a tenth of the default, which takes a full training run to reach.
const THRESHOLD: f64 = 3e-3;

#[test]
fn frozen_network_predicts_fresh_power_flows_within_its_threshold() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
    let risk = sa2co_guard::risk::high_risk_buses(&sc).unwrap();
    let ids = risk.iter().map(|&i| sc.network.buses[i].id).collect();
    let cfg = SecurityConfig { freeze_rmse_pu: THRESHOLD, ..SecurityConfig::default() };
    let mut sec = SecurityTrainer::new(sc.network.n_bus(), risk, ids, cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut inj = Injections { p_mw: Vec::new(), q_mvar: Vec::new() };
    let mut passes = 0;
    'train: while passes < 20 {
        passes += 1;
        let mut env = Env::new(&sc, PeriodName::Train).unwrap();
        while !env.done() {
            // What the judge draws: both extremes and uniform proposals.
            let b = env.bounds();
            let mut props: Vec<Vec<f64>> = vec![b.iter().map(|x| x.1).collect(), b.iter().map(|x| x.0).collect()];
            props.extend((0..4).map(|_| b.iter().map(|&(lo, hi)| rng.gen_range(lo..=hi)).collect()));
            for p in props {
                let vm = env.power_flow(&p).unwrap().vm_pu.clone();
                env.injections_into(&p, &mut inj);
                sec.observe(&inj, &vm);
                sec.train_step(&mut rng);
                sec.train_step(&mut rng);
            }
            if env.hour().is_multiple_of(48) && sec.converged() {
                break 'train;
            }
            env.step(&vec![0.0; sc.ess.len()]).unwrap();
        }
    }
    assert!(sec.converged(), "did not reach {THRESHOLD} p.u. in {passes} passes");
    let mut net = sec.freeze(&sc.limits).unwrap();
    let r = judge(&sc, PeriodName::Train, &mut net, None, 4, 99, None).unwrap();
    assert!(r.rmse_pu < THRESHOLD, "RMSE on fresh power flows {:.2e} p.u. ≥ {THRESHOLD}", r.rmse_pu);
    assert!(r.unsafe_exact > 0, "the fresh proposals include unsafe ones");
    assert_eq!(r.false_negatives, 0, "{r:?}");
}
