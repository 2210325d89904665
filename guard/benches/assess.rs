//! The two ways the guard can judge one ieee33 proposal, side by side: the security network
//! (66 inputs, two hidden layers of 128, the 12 high-risk buses; random weights of the shipped
//! shape: inference time does not depend on their values) and the exact AC power flow. The
//! network's training step is benchmarked on the training side (`sa2co-agent`, security_train).

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use sa2co_guard::security_net::{SecurityMeta, SecurityNet};
use sa2co_guard::Replica;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{PeriodName, Scenario};

const HIDDEN: usize = 128;

fn network(n_in: usize, risk: Vec<usize>) -> SecurityNet {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut dense = |name: &str, n_out: usize, n_in: usize| {
        let s = (1.0 / n_in as f32).sqrt();
        vec![(format!("{name}.weight"), vec![n_out, n_in], (0..n_out * n_in).map(|_| rng.gen_range(-s..s)).collect()), (format!("{name}.bias"), vec![n_out], vec![0.0; n_out])]
    };
    let mut t = dense("l1", HIDDEN, n_in);
    t.extend(dense("l2", HIDDEN, HIDDEN));
    t.extend(dense("l3", risk.len(), HIDDEN));
    let meta = SecurityMeta {
        risk_bus_id: risk.iter().map(|b| b + 1).collect(),
        risk_bus: risk,
        in_mean: vec![0.0; n_in],
        in_std: vec![1.0; n_in],
        out_scale: 0.05,
        margin_pu: 0.005,
        rmse_pu: 0.0,
        layers: 3,
    };
    SecurityNet::from_tensors(meta, &t).unwrap()
}

fn assess(c: &mut Criterion) {
    let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
    let mut guard = Replica::new(&sc, PeriodName::Test).unwrap();
    let risk = sa2co_guard::risk::high_risk_buses(&sc).unwrap();
    let mut net = network(2 * sc.network.n_bus(), risk);
    let p: Vec<f64> = guard.env().bounds().iter().map(|b| 0.5 * b.1).collect();
    let mut inj = Injections { p_mw: Vec::new(), q_mvar: Vec::new() };
    let mut scratch = Vec::new();
    c.bench_function("guard/security_net_ieee33", |b| {
        b.iter(|| {
            guard.env().injections_into(&p, &mut inj);
            net.assess(&inj, &sc.limits, &mut scratch)
        })
    });
    c.bench_function("guard/exact_power_flow_ieee33", |b| b.iter(|| guard.check(&p)));
}

criterion_group!(benches, assess);
criterion_main!(benches);
