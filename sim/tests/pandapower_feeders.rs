//! Feeders exported from pandapower (scripts/export-pandapower.py) against pandapower's own power
//! flow: |V| to 1e-6 p.u. and angles to 1e-4° at every bus. The files start flat, so the 150°
//! transformer shifts, the three-winding star leg with r < 0 and the 14 islands of
//! lv_schutterwald must all be handled by the reader and the solver, not by the file.

use sa2co_sim::powerflow::{self, Injections, Method, NewtonOptions, NewtonRaphson, PowerFlowSolver, Start};
use sa2co_sim::{data_dir, Network};

const FEEDERS: [&str; 5] = ["cigre_mv_der", "cigre_lv", "mv_oberrhein", "lv_schutterwald", "trafo3w"];

fn net(name: &str) -> Network {
    Network::from_file(&data_dir().join(format!("networks/pandapower/{name}.m"))).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// (bus number, |V| p.u., angle deg) as pandapower's runpp found them.
fn reference(name: &str) -> Vec<(usize, f64, f64)> {
    let text = std::fs::read_to_string(data_dir().join(format!("networks/pandapower/{name}.csv"))).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect()
}

fn assert_matches(name: &str, net: &Network, vm: &[f64], va: &[f64], what: &str) {
    let refs = reference(name);
    assert!(refs.len() > 10, "{name}: {} reference buses", refs.len());
    for (id, rvm, rva) in refs {
        let i = net.bus_index(id).unwrap_or_else(|| panic!("{name}: bus {id} missing"));
        assert!((vm[i] - rvm).abs() < 1e-6, "{name} {what} bus {id}: |V| {} vs pandapower {rvm}", vm[i]);
        assert!((va[i].to_degrees() - rva).abs() < 1e-4, "{name} {what} bus {id}: angle {} vs pandapower {rva}", va[i].to_degrees());
    }
}

#[test]
fn every_exported_feeder_matches_pandapower() {
    for name in FEEDERS {
        let net = net(name);
        let inj = Injections::from_loads(&net, 1.0);
        for method in [Method::Newton, Method::Auto] {
            let (s, _) = powerflow::run_with(&net, &inj, method).unwrap_or_else(|e| panic!("{name} {method:?}: {e}"));
            assert_matches(name, &net, &s.vm_pu, &s.va_rad, method.name());
        }
    }
}

#[test]
fn flat_files_below_150_degree_shifts_need_the_dc_start() {
    // From the file's flat voltages Newton fails below a 150° shift; Auto says so and starts
    // again from DC. Asked for the DC start directly it needs no fallback.
    for name in ["mv_oberrhein", "lv_schutterwald", "trafo3w"] {
        let net = net(name);
        let inj = Injections::from_loads(&net, 1.0);
        let only_case = NewtonRaphson::with_options(&net, NewtonOptions { start: Start::Case, ..Default::default() }).solve(&inj);
        assert!(only_case.is_err(), "{name}: Newton from the flat file converged");
        let s = NewtonRaphson::new(&net).solve(&inj).unwrap();
        assert_eq!(s.start, "dc", "{name}");
        assert!(s.start_note.as_deref().unwrap_or("").contains("DC start"), "{name}: {:?}", s.start_note);
        let dc = NewtonRaphson::with_options(&net, NewtonOptions { start: Start::Dc, ..Default::default() }).solve(&inj).unwrap();
        assert!(dc.start_note.is_none() && dc.iterations < 10, "{name}: {} iterations", dc.iterations);
        assert_matches(name, &net, &dc.vm_pu, &dc.va_rad, "dc start");
    }
}

#[test]
fn the_iteration_limit_is_an_option() {
    let net = net("lv_schutterwald");
    let inj = Injections::from_loads(&net, 1.0);
    let s = NewtonRaphson::with_options(&net, NewtonOptions { start: Start::Dc, max_iter: 20 }).solve(&inj).unwrap();
    assert!(s.iterations >= 2);
    let short = NewtonRaphson::with_options(&net, NewtonOptions { start: Start::Dc, max_iter: s.iterations - 1 }).solve(&inj);
    assert!(short.unwrap_err().to_string().contains("did not converge"));
}

#[test]
fn a_three_winding_star_leg_with_negative_resistance_is_read() {
    let net = net("trafo3w");
    assert!(net.branches.iter().any(|b| b.r_pu < 0.0), "the export should carry the r < 0 leg");
}

#[test]
fn a_series_warm_starts_and_matches_independent_solves() {
    // 24 hours of scaled loads on two networks: Newton (islands, transformers) and the sweep.
    for (name, dir) in [("lv_schutterwald", "networks/pandapower"), ("case33bw", "networks")] {
        let net = Network::from_file(&data_dir().join(format!("{dir}/{name}.m"))).unwrap();
        let injs: Vec<Injections> = (0..24).map(|h| Injections::from_loads(&net, 0.6 + 0.4 * ((h as f64) * std::f64::consts::PI / 12.0).sin().abs())).collect();
        let (series, method) = powerflow::run_series(&net, &injs, Method::Auto, NewtonOptions::default()).unwrap();
        assert_eq!(series.len(), 24);
        assert_eq!(method, if name == "case33bw" { Method::Sweep } else { Method::Newton });
        for (h, (s, inj)) in series.iter().zip(&injs).enumerate() {
            if h > 0 {
                assert_eq!(s.start, "previous solution", "{name} hour {h}");
            }
            let cold = powerflow::run(&net, inj, Method::Newton).unwrap();
            for i in 0..net.n_bus() {
                assert!((s.vm_pu[i] - cold.vm_pu[i]).abs() < 1e-8 && (s.va_rad[i] - cold.va_rad[i]).abs() < 1e-8, "{name} hour {h} bus {i}");
            }
        }
        // Warm starts save iterations on Newton's side.
        if method == Method::Newton {
            let cold_it = NewtonRaphson::new(&net).solve(&injs[5]).unwrap().iterations;
            assert!(series[5].iterations < cold_it, "{} vs {cold_it}", series[5].iterations);
        }
    }
}
