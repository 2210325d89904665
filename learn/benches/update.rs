//! One SAC update (batch 64, two hidden layers of 512, the ieee33 observation size) and one
//! policy inference, on one libtorch thread. `scripts/bench-sac.sh` runs the same update in
//! PyTorch beside it.
//!
//! The update is timed twice: wall clock, and the CPU time of the benchmarking thread, which
//! leaves out the time other jobs held the core (this machine is shared; the PyTorch twin
//! reports both too).

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use sa2co_agent::policy::{Precision, Trained};
use sa2co_agent::train::SacConfig;
use sa2co_learn::replay::{Batch, PrioritizedReplay};
use sa2co_learn::sac::Sac;

/// ieee33: 33 bus loads + P_r + 4 × (P, SoE, P_min, P_max) + 24 prices + 3 WT + 3 PV.
const OBS: usize = 80;
const ACT: usize = 4;

fn setup() -> (Sac, PrioritizedReplay) {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let sac = Sac::new(OBS, ACT, SacConfig::default()).unwrap();
    let mut replay = PrioritizedReplay::new(10_000, OBS, ACT, 0.6);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..OBS).map(|_| rng.gen()).collect();
        let a: Vec<f32> = (0..ACT).map(|_| rng.gen_range(-1.0..1.0)).collect();
        replay.push(&o, &a, rng.gen(), 0.0, &o, false);
    }
    (sac, replay)
}

/// CPU time of the calling thread (CLOCK_THREAD_CPUTIME_ID), in nanoseconds as criterion's wall clock.
struct ThreadCpu(WallTime);

impl Measurement for ThreadCpu {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid clock id and a valid pointer.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
    }
    fn end(&self, start: u64) -> u64 {
        self.start() - start
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.0.formatter()
    }
}

fn update(c: &mut Criterion) {
    let (mut sac, mut replay) = setup();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut batch = Batch::default();
    let mut cpu = Criterion::default().sample_size(30).with_measurement(ThreadCpu(WallTime)).configure_from_args();
    c.bench_function("sac_update/b64_h512", |b| b.iter(|| sac.train_step(&mut replay, 0.4, 0.0, &mut rng, &mut batch)));
    cpu.bench_function("sac_update_cpu_time/b64_h512", |b| b.iter(|| sac.train_step(&mut replay, 0.4, 0.0, &mut rng, &mut batch)));
    let obs = vec![0.5; OBS];
    c.bench_function("sac_act/h512", |b| b.iter(|| sac.act(&obs, true)));
    // What deployment runs: the same actor in plain Rust (sa2co_nn::mlp), normalisation included.
    let dir = tempfile::tempdir().unwrap();
    sac.save_policy(dir.path()).unwrap();
    let mut a = vec![0.0; ACT];
    for (suffix, precision) in [("", Precision::F32), ("_int8", Precision::Int8)] {
        let mut plain = Trained::load(dir.path(), precision).unwrap();
        c.bench_function(&format!("sac_act_plain{suffix}/h512"), |b| b.iter(|| plain.mean_action(&obs, &mut a)));
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = update
}
criterion_main!(benches);
