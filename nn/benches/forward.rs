//! One forward pass of the two deployed networks on every kernel this CPU has, side by side: the
//! SAC actor (80 → 512 → 512 → 8, ieee33) and the security network (66 → 128 → 128 → 12).
//! Random weights of the shipped shapes: the time does not depend on their values. The int8 rows
//! run every layer on the int8 kernel named.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use sa2co_nn::kernel::Kernel;
use sa2co_nn::mlp::{Mlp, Precision};
use sa2co_nn::quant::IntKernel;

fn network(sizes: &[usize]) -> Mlp {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut t = Vec::new();
    for (k, w) in sizes.windows(2).enumerate() {
        let s = (1.0 / w[0] as f32).sqrt();
        t.push((format!("l{}.weight", k + 1), vec![w[1], w[0]], (0..w[0] * w[1]).map(|_| rng.gen_range(-s..s)).collect()));
        t.push((format!("l{}.bias", k + 1), vec![w[1]], vec![0.0; w[1]]));
    }
    Mlp::from_tensors("", sizes.len() - 1, &t).unwrap()
}

fn forward(c: &mut Criterion) {
    for (name, sizes) in [("actor_80_512_512_8", [80, 512, 512, 8]), ("security_66_128_128_12", [66, 128, 128, 12])] {
        let x: Vec<f32> = (0..sizes[0]).map(|i| (i as f32 * 0.37).sin()).collect();
        for kernel in Kernel::available() {
            let mut net = network(&sizes).with_kernel(kernel);
            c.bench_function(&format!("mlp/{name}/{}", kernel.name()), |b| b.iter(|| net.forward(x.iter().copied())[0]));
        }
        for kernel in IntKernel::available() {
            let mut net = network(&sizes).with_precision(Precision::Int8).with_int_kernel(kernel);
            c.bench_function(&format!("mlp/{name}/{}", kernel.name()), |b| b.iter(|| net.forward(x.iter().copied())[0]));
        }
    }
}

criterion_group!(benches, forward);
criterion_main!(benches);
