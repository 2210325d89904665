//! Timing of the calls the guard, training and the baseline make: one safe-dispatch step (data
//! update, SOCP solve, AC check) on ieee33 and on case118zh, the same step with the problem
//! rebuilt from scratch for comparison, and one 24-hour day-ahead solve on ieee33.
//!
//! The steps are timed twice: wall time, and the CPU time of the benchmark thread (`*_cpu`
//! groups). This machine is shared (a training run holds one of its two cores), and CPU time is
//! what a step costs when it has a core to itself.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{criterion_group, criterion_main, Criterion};
use sa2co_sim::ess::EssParams;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{data_dir, Network};
use sa2co_solver::{DayAhead, DayInput, HourInput, Objective, SafeDispatch};
use std::hint::black_box;
use std::time::Duration;

fn net(name: &str) -> Network {
    Network::from_file(&data_dir().join("networks").join(name)).unwrap()
}

fn ess(spec: &[(usize, f64, f64)]) -> Vec<EssParams> {
    spec.iter()
        .enumerate()
        .map(|(k, &(bus, p_max_mw, e_mwh))| EssParams {
            name: format!("ESS{}", k + 1),
            bus,
            p_max_mw,
            e_mwh,
            soe_min: 0.1,
            soe_max: 0.9,
            soe_init: 0.5,
            eta_ch: 0.95,
            eta_dis: 0.95,
        })
        .collect()
}

/// Paper Table I on ieee33; scenarios/zh118.toml's nine ESS at the weakest buses of case118zh.
fn ieee33_ess() -> Vec<EssParams> {
    ess(&[(16, 0.15, 0.6), (20, 0.1, 0.4), (24, 0.1, 0.4), (31, 0.2, 0.6)])
}

fn zh118_ess() -> Vec<EssParams> {
    ess(&[77, 74, 71, 111, 113, 54, 51, 108, 48].map(|b| (b, 0.4, 1.6)))
}

/// CPU time consumed by the calling thread.
struct ThreadCpu(WallTime);

fn thread_cpu() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec it is given.
    assert_eq!(unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) }, 0);
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for ThreadCpu {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        thread_cpu()
    }
    fn end(&self, start: Duration) -> Duration {
        thread_cpu() - start
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.0.formatter()
    }
}

fn bench_step<M: Measurement>(c: &mut Criterion<M>, label: &str, net: &Network, ess: &[EssParams], load: f64, rebuilt: bool) {
    let buses: Vec<usize> = ess.iter().map(|e| e.bus).collect();
    let (lo, hi): (Vec<f64>, Vec<f64>) = ess.iter().map(|e| e.bounds(0.5)).unzip();
    let inj = Injections::from_loads(net, load);
    // Negative price: the optimum charges into the V_min limit, the harder case for the model.
    let hour = HourInput { injections: &inj, ess_lo_mw: &lo, ess_hi_mw: &hi, c_e: -200.0, c_r: 50.0 };
    let mut sd = SafeDispatch::new(net, &buses, 0.95, 1.05).unwrap();
    assert!(sd.solve(&hour, Objective::Cost).unwrap().status.is_safe());
    let mut g = c.benchmark_group(label);
    g.bench_function("cost", |b| b.iter(|| black_box(sd.solve(black_box(&hour), Objective::Cost).unwrap())));
    // An unsafe proposal (everything charging) that must be projected.
    let proposal = hi.clone();
    g.bench_function("project", |b| b.iter(|| black_box(sd.solve(black_box(&hour), Objective::Project { proposal: &proposal }).unwrap())));
    if rebuilt {
        g.bench_function("cost_rebuilt", |b| b.iter(|| black_box(SafeDispatch::new(net, &buses, 0.95, 1.05).unwrap().solve(black_box(&hour), Objective::Cost).unwrap())));
    }
    g.finish();
}

fn steps(c: &mut Criterion) {
    bench_step(c, "step_ieee33", &net("case33bw.m"), &ieee33_ess(), 0.6, true);
    bench_step(c, "step_zh118", &net("case118zh.m"), &zh118_ess(), 0.5, true);
}

fn steps_cpu(c: &mut Criterion<ThreadCpu>) {
    bench_step(c, "step_ieee33_cpu", &net("case33bw.m"), &ieee33_ess(), 0.6, false);
    bench_step(c, "step_zh118_cpu", &net("case118zh.m"), &zh118_ess(), 0.5, false);
}

fn day(c: &mut Criterion) {
    let net = net("case33bw.m");
    let ess = ieee33_ess();
    let bump = |t: usize, at: f64, w: f64| (-((t as f64 - at) / w).powi(2)).exp();
    let c_e: Vec<f64> = (0..24).map(|t| 40.0 + 90.0 * bump(t, 18.0, 3.0) - 15.0 * bump(t, 4.0, 3.0)).collect();
    let inj: Vec<Injections> = (0..24).map(|t| Injections::from_loads(&net, 0.35 + 0.25 * bump(t, 18.0, 4.0))).collect();
    let soe = vec![0.1; ess.len()];
    let input = DayInput { injections: &inj, c_e: &c_e, c_r: 50.0, soe_init: &soe };
    let mut da = DayAhead::new(&net, &ess, 0.95, 1.05, 24).unwrap();
    assert!(da.solve_day(&input).unwrap().status.is_safe());
    let mut g = c.benchmark_group("day_ieee33");
    g.sample_size(20).measurement_time(Duration::from_secs(10));
    g.bench_function("24h", |b| b.iter(|| black_box(da.solve_day(black_box(&input)).unwrap())));
    g.finish();
}

criterion_group!(benches, steps, day);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpu(WallTime));
    targets = steps_cpu
}
criterion_main!(benches, cpu);
