//! Per-solve timings for scripts/bench-anchors.py, inside one process (no start-up counted):
//! `cargo bench -p sa2co-sim --bench anchors -- [--export DIR] CASE.m...`. One JSON line per case.
//! With `--export DIR` it also writes each case as evaluated (units converted) to DIR/NAME.json
//! ({baseMVA, bus, gen, branch}), so other tools can solve the very same network. The series
//! is [`SERIES_HOURS`] hours of the case's loads (P and Q) scaled by [`series_factor`], each hour
//! from the previous hour's solution, the first from the DC start.

use sa2co_sim::matpower::{MatpowerCase, Row};
use sa2co_sim::powerflow::{AutoSolver, Injections, NewtonOptions, NewtonRaphson, PowerFlowSolver, Solution, Start};
use sa2co_sim::Network;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const SERIES_HOURS: usize = 96;

/// A daily load shape between 0.6 and 1.0 of the case's loads (scripts/bench-anchors.py uses the same).
pub fn series_factor(hour: usize) -> f64 {
    0.6 + 0.4 * (0.5 - 0.5 * (2.0 * std::f64::consts::PI * hour as f64 / 24.0).cos())
}

/// Median of the per-call time, µs, over repeats filling about `budget`.
fn time(budget: Duration, mut f: impl FnMut()) -> f64 {
    f();
    let t0 = Instant::now();
    f();
    let once = t0.elapsed().max(Duration::from_nanos(50));
    let inner = ((Duration::from_micros(200).as_secs_f64() / once.as_secs_f64()).ceil() as usize).max(1);
    let rounds = ((budget.as_secs_f64() / (once.as_secs_f64() * inner as f64)) as usize).clamp(5, 2000);
    let mut v: Vec<f64> = (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..inner {
                f();
            }
            t.elapsed().as_secs_f64() * 1e6 / inner as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn rows_json(rows: &[Row]) -> String {
    let r: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "[{}]",
                r.values
                    .iter()
                    .map(|x| if x.is_finite() {
                        format!("{x:e}")
                    } else if x.is_nan() {
                        "0".into()
                    } else if *x > 0.0 {
                        "1e10".into()
                    } else {
                        "-1e10".into()
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    format!("[{}]", r.join(","))
}

fn main() {
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    let (mut export, mut files) = (None, Vec::new());
    while let Some(a) = args.next() {
        if a == "--export" {
            export = args.next().map(PathBuf::from);
        } else if !a.starts_with("--") {
            files.push(PathBuf::from(a));
        }
    }
    let budget = Duration::from_millis(300);
    for f in files {
        let case = MatpowerCase::from_file(&f).unwrap_or_else(|e| panic!("{e}"));
        let name = f.file_stem().unwrap().to_string_lossy().into_owned();
        if let Some(dir) = &export {
            let json = format!("{{\"baseMVA\":{},\"bus\":{},\"gen\":{},\"branch\":{}}}", case.base_mva, rows_json(&case.bus), rows_json(&case.gen), rows_json(&case.branch));
            std::fs::write(dir.join(format!("{name}.json")), json).unwrap();
        }
        let net = Network::from_case(&case).unwrap_or_else(|e| panic!("{e}"));
        let inj = Injections::from_loads(&net, 1.0);
        let mut out = Solution::default();
        let mut auto = AutoSolver::new(&net);
        let auto_us = time(budget, || auto.solve_into(&inj, &mut out).unwrap());
        let method = auto.method().name();
        let mut dc = NewtonRaphson::with_options(&net, NewtonOptions { start: Start::Dc, ..Default::default() });
        let dc_us = time(budget, || dc.solve_into(&inj, &mut out).unwrap());
        let dc_it = out.iterations;
        let prev = out.clone();
        let warm_us = time(budget, || dc.solve_from(&inj, &prev, &mut out).unwrap());
        let warm_it = out.iterations;
        let mut def = NewtonRaphson::new(&net);
        let default_us = time(budget, || def.solve_into(&inj, &mut out).unwrap());
        let setup_us = time(budget, || drop(std::hint::black_box(NewtonRaphson::new(&net))));
        let hours: Vec<Injections> = (0..SERIES_HOURS).map(|h| Injections::from_loads(&net, series_factor(h))).collect();
        let series_us = time(budget, || drop(std::hint::black_box(dc.solve_series(&hours).unwrap()))) / SERIES_HOURS as f64;
        let series_iterations: usize = dc.solve_series(&hours).unwrap().iter().map(|s| s.iterations).sum();
        println!(
            "{{\"case\":\"{name}\",\"buses\":{},\"auto_method\":\"{method}\",\"auto_us\":{auto_us:.3},\"newton_default_us\":{default_us:.3},\"newton_default_start\":\"{}\",\"newton_dc_us\":{dc_us:.3},\"newton_dc_iterations\":{dc_it},\"newton_warm_us\":{warm_us:.3},\"newton_warm_iterations\":{warm_it},\"newton_setup_us\":{setup_us:.3},\"series_us_per_hour\":{series_us:.3},\"series_iterations\":{series_iterations},\"jacobian_nnz\":{}}}",
            net.n_bus(),
            out.start,
            dc.jacobian_nnz()
        );
    }
}
