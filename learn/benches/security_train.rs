//! One training step of the security network (batch 64, libtorch, one thread), which a training
//! step of SA2CO takes until the network freezes.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use sa2co_agent::train::SecurityConfig;
use sa2co_learn::security::SecurityTrainer;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::Scenario;

fn train_step(c: &mut Criterion) {
    let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
    // Labels need not be power flows for timing: random injections, |V| near 1.
    tch::set_num_threads(1);
    let n_bus = sc.network.n_bus();
    let risk = sa2co_guard::risk::high_risk_buses(&sc).unwrap();
    let mut trainer = SecurityTrainer::new(n_bus, risk.clone(), risk.iter().map(|b| b + 1).collect(), SecurityConfig::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for _ in 0..2000 {
        let inj = Injections { p_mw: (0..n_bus).map(|_| rng.gen_range(0.0..0.2)).collect(), q_mvar: (0..n_bus).map(|_| rng.gen_range(0.0..0.1)).collect() };
        let vm: Vec<f64> = (0..n_bus).map(|_| rng.gen_range(0.92..1.0)).collect();
        trainer.observe(&inj, &vm);
    }
    c.bench_function("agent/security_net_train_step_b64", |b| b.iter(|| trainer.train_step(&mut rng)));
}

criterion_group!(benches, train_step);
criterion_main!(benches);
