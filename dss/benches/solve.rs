//! Warm and cold unbalanced power-flow solves of IEEE 123 with the regulator
//! taps fixed at OpenDSS's solution (controls off), as the reference script
//! times OpenDSS's `Solution.Solve()`.

use criterion::{criterion_group, criterion_main, Criterion};
use sa2co_dss::Feeder;

fn feeder() -> Feeder {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/feeders/opendss/");
    let mut f = Feeder::from_file(format!("{root}123Bus/IEEE123Master.dss")).unwrap();
    f.solve().unwrap();
    f.options.controls = false;
    f
}

fn bench(c: &mut Criterion) {
    let mut f = feeder();
    let opt = f.options.clone();
    c.bench_function("ieee123_solve_warm", |b| b.iter(|| f.solve_with(&opt, &[]).unwrap()));
    let mut f = feeder();
    c.bench_function("ieee123_solve_cold", |b| {
        b.iter(|| {
            f.reset_voltages().unwrap();
            f.solve_with(&opt, &[]).unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
