//! SAC with prioritised replay on a storage task whose optimum is known by hand.
//!
//! One lossless ESS (1 MWh, 0.5 MW, SoE 0..1, empty at the start) faces the price cycle
//! [10, 10, 50, 50] £/MWh over a 4-hour episode. Buying is only worth it to sell later, so the
//! optimum charges 0.5 MW in hours 0–1 (SoE 0 → 1) and discharges 0.5 MW in hours 2–3:
//! profit 2·0.5·50 − 2·0.5·10 = £40 per episode. Nothing else earns as much: each MWh sold at 50
//! must first be bought at 10, and at most 1 MWh fits.

use rand::SeedableRng;
use sa2co_agent::action_to_power;
use sa2co_agent::policy::{Precision, Trained};
use sa2co_agent::train::SacConfig;
use sa2co_learn::replay::{Batch, PrioritizedReplay};
use sa2co_learn::sac::Sac;
use sa2co_sim::ess::EssParams;

const PRICE: [f64; 4] = [10.0, 10.0, 50.0, 50.0];

/// libtorch's generator is global: the tests here take turns, so each one's seed gives its stream.
static TORCH: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn torch_alone() -> std::sync::MutexGuard<'static, ()> {
    TORCH.lock().unwrap_or_else(|e| e.into_inner())
}
const OPTIMUM: f64 = 40.0;

fn ess() -> EssParams {
    EssParams { name: "toy".into(), bus: 2, p_max_mw: 0.5, e_mwh: 1.0, soe_min: 0.0, soe_max: 1.0, soe_init: 0.0, eta_ch: 1.0, eta_dis: 1.0 }
}

fn obs(t: usize, soe: f64) -> Vec<f64> {
    let mut o = vec![0.0; 5];
    o[t] = 1.0;
    o[4] = soe;
    o
}

/// Plays one episode; returns (profit £, transitions).
fn episode(sac: &mut Sac, deterministic: bool) -> (f64, Vec<(Vec<f64>, f64, f64, Vec<f64>, bool)>) {
    let e = ess();
    let mut soe = e.soe_init;
    let mut profit = 0.0;
    let mut tr = Vec::new();
    for t in 0..4 {
        let o = obs(t, soe);
        let a = sac.act(&o, deterministic)[0];
        let (lo, hi) = e.bounds(soe);
        let p = action_to_power(a, lo, hi);
        profit -= PRICE[t] * p;
        soe = e.next_soe(soe, p);
        let next = if t < 3 { obs(t + 1, soe) } else { obs(0, soe) };
        tr.push((o, a, -PRICE[t] * p / 10.0, next, t == 3));
    }
    (profit, tr)
}

#[test]
fn sac_per_reaches_the_hand_optimum_within_10_percent() {
    let _alone = torch_alone();
    tch::manual_seed(3);
    tch::set_num_threads(1);
    let cfg = SacConfig { hidden: 64, batch: 64, warmup: 256, lr_actor: 1e-3, lr_critic: 1e-3, gamma: 0.99, weight_decay: 0.0, ..SacConfig::default() };
    let mut sac = Sac::new(5, 1, cfg).unwrap();
    let mut replay = PrioritizedReplay::new(20_000, 5, 1, cfg.per_alpha);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut batch = Batch::default();
    let episodes = 1500;
    for ep in 0..episodes {
        let (_, tr) = episode(&mut sac, false);
        for (o, a, r, n, d) in tr {
            sac.norm.update(&o);
            let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            replay.push(&f(&o), &[a as f32], r as f32, 0.0, &f(&n), d);
            if replay.len() >= cfg.warmup {
                let beta = cfg.per_beta0 + (1.0 - cfg.per_beta0) * ep as f64 / episodes as f64;
                sac.train_step(&mut replay, beta, 0.0, &mut rng, &mut batch);
            }
        }
    }
    let (profit, _) = episode(&mut sac, true);
    assert!(profit >= 0.9 * OPTIMUM, "greedy policy earns £{profit:.2}, the optimum is £{OPTIMUM}");
    assert!(profit <= OPTIMUM + 1e-9, "nothing can beat the optimum: £{profit}");
}

#[test]
fn checkpoint_round_trip_gives_the_same_policy() {
    let _alone = torch_alone();
    tch::manual_seed(5);
    let mut sac = Sac::new(5, 1, SacConfig { hidden: 32, ..SacConfig::default() }).unwrap();
    let dir = tempfile::tempdir().unwrap();
    sac.save(dir.path()).unwrap();
    let mut back = Sac::load(dir.path()).unwrap();
    for t in 0..4 {
        assert_eq!(sac.act(&obs(t, 0.3), true), back.act(&obs(t, 0.3), true));
    }
}

#[test]
fn the_plain_rust_actor_acts_as_libtorch_does() {
    let _alone = torch_alone();
    tch::manual_seed(9);
    let mut sac = Sac::new(5, 2, SacConfig::default()).unwrap();
    for t in 0..4 {
        sac.norm.update(&obs(t, 0.1 * t as f64));
    }
    let dir = tempfile::tempdir().unwrap();
    sac.save_policy(dir.path()).unwrap();
    let mut plain = Trained::load(dir.path(), Precision::F32).unwrap();
    let mut a = [0.0; 2];
    for t in 0..4 {
        for soe in [0.0, 0.45, 1.0] {
            let o = obs(t, soe);
            plain.mean_action(&o, &mut a);
            let want = sac.act(&o, true);
            for k in 0..2 {
                assert!((a[k] - want[k]).abs() < 1e-5, "t {t} SoE {soe}: plain {a:?}, libtorch {want:?}");
            }
        }
    }
}
