//! Power flow against published figures, a second method and the power balance.

use rand::{Rng, SeedableRng};
use sa2co_sim::powerflow::{self, Injections, Method, NewtonRaphson, PowerFlowSolver, RadialSweep, Solution};
use sa2co_sim::{data_dir, Network};

fn net(name: &str) -> Network {
    Network::from_file(&data_dir().join("networks").join(name)).unwrap()
}

fn both(net: &Network, inj: &Injections) -> (Solution, Solution) {
    let nr = NewtonRaphson::new(net).solve(inj).unwrap();
    let bfs = RadialSweep::new(net).unwrap().solve(inj).unwrap();
    (nr, bfs)
}

/// slack generation = loads − other generation + series losses (no shunts in these cases).
fn assert_balance(inj: &Injections, s: &Solution) {
    let net_injection: f64 = inj.p_mw.iter().sum();
    let lhs = s.slack_p_mw;
    let rhs = -net_injection + s.loss_mw;
    assert!((lhs - rhs).abs() < 1e-7, "P balance: slack {lhs} vs loads-gen+losses {rhs}");
}

#[test]
fn case33bw_base_case_matches_baran_wu() {
    let net = net("case33bw.m");
    let inj = Injections::from_loads(&net, 1.0);
    for s in [powerflow::run(&net, &inj, Method::Newton).unwrap(), powerflow::run(&net, &inj, Method::Sweep).unwrap()] {
        let (i, vmin) = s.min_vm();
        assert_eq!(net.buses[i].id, 18);
        assert!((vmin - 0.91309).abs() < 5e-6, "min |V| {vmin}");
        assert!((s.loss_mw * 1e3 - 202.68).abs() < 0.01, "losses {} kW", s.loss_mw * 1e3);
        assert!(s.mismatch_pu < 1e-9);
        assert_balance(&inj, &s);
    }
}

#[test]
fn case118zh_base_case_matches_published() {
    let net = net("case118zh.m");
    let inj = Injections::from_loads(&net, 1.0);
    let (nr, bfs) = both(&net, &inj);
    for s in [nr, bfs] {
        let (i, vmin) = s.min_vm();
        assert_eq!(net.buses[i].id, 77);
        assert!((vmin - 0.8688).abs() < 5e-5, "min |V| {vmin}");
        assert!((s.loss_mw * 1e3 - 1298.1).abs() < 0.1, "losses {} kW", s.loss_mw * 1e3);
        assert_balance(&inj, &s);
    }
}

#[test]
fn newton_and_sweep_agree_on_random_injections() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for name in ["case33bw.m", "case118zh.m"] {
        let net = net(name);
        let total = net.total_load_mw();
        for _ in 0..50 {
            let mut inj = Injections::from_loads(&net, rng.gen_range(0.2..1.1));
            for _ in 0..6 {
                let bus = rng.gen_range(1..net.n_bus());
                let p = rng.gen_range(-0.1..0.15) * total;
                let q = rng.gen_range(-0.05..0.05) * total;
                inj.add(bus, p, q);
            }
            let (nr, bfs) = both(&net, &inj);
            for i in 0..net.n_bus() {
                assert!((nr.vm_pu[i] - bfs.vm_pu[i]).abs() < 1e-9, "{name} bus {}: {} vs {}", i + 1, nr.vm_pu[i], bfs.vm_pu[i]);
                assert!((nr.va_rad[i] - bfs.va_rad[i]).abs() < 1e-9);
            }
            assert!((nr.slack_p_mw - bfs.slack_p_mw).abs() < 1e-7);
            assert!((nr.loss_mw - bfs.loss_mw).abs() < 1e-7);
            assert_balance(&inj, &nr);
            assert_balance(&inj, &bfs);
        }
    }
}

#[test]
fn impossible_load_is_an_error_not_an_answer() {
    let net = net("case33bw.m");
    let inj = Injections::from_loads(&net, 8.0);
    let nr = powerflow::run(&net, &inj, Method::Newton);
    let bfs = powerflow::run(&net, &inj, Method::Sweep);
    assert!(nr.is_err(), "newton returned {:?}", nr.map(|s| s.min_vm()));
    assert!(bfs.is_err(), "sweep returned {:?}", bfs.map(|s| s.min_vm()));
    let msg = bfs.unwrap_err().to_string();
    assert!(msg.contains("did not converge"), "{msg}");
}

#[test]
fn meshed_network_refuses_the_sweep() {
    let mut net = net("case33bw.m");
    net.set_branch_status(33, true); // close the 9-15 tie line
    assert!(net.radial.is_none());
    assert!(RadialSweep::new(&net).is_err());
    // Newton still solves the meshed feeder, and closing a tie raises the weakest voltage.
    let inj = Injections::from_loads(&net, 1.0);
    let meshed = powerflow::run(&net, &inj, Method::Newton).unwrap();
    assert!(meshed.min_vm().1 > 0.91309);
}
