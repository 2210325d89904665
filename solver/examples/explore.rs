use sa2co_sim::powerflow::{Injections, NewtonRaphson, PowerFlowSolver};
use sa2co_sim::{data_dir, Network};
use sa2co_solver::*;
fn main() {
    let net = Network::from_file(&data_dir().join("networks/case33bw.m")).unwrap();
    let buses = [16, 20, 24, 31];
    let pmax = [0.15, 0.1, 0.1, 0.2];
    let lo: Vec<f64> = pmax.iter().map(|p| -p).collect();
    let mut sd = SafeDispatch::new(&net, &buses, 0.95, 1.05).unwrap();
    for (scale, pv) in [(0.3, 1.0), (0.3, 1.2), (0.2, 1.3), (0.2, 1.5)] {
        let mut inj = Injections::from_loads(&net, scale);
        for b in [18, 33] { inj.add(net.bus_index(b).unwrap(), pv, 0.0); }
        let idle = NewtonRaphson::new(&net).solve(&inj).unwrap();
        let h = HourInput { injections: &inj, ess_lo_mw: &lo, ess_hi_mw: &pmax, c_e: 40.0, c_r: 50.0 };
        let d = sd.solve(&h, Objective::Cost).unwrap();
        let vmax = d.vm_pu.iter().cloned().fold(0.0, f64::max);
        println!("scale {scale} pv {pv}: idle max {:.4} {:?} p={:?} vmax={vmax:.6} gap={:.2e} verr={:.2e} rounds={}", idle.max_vm().1, d.status, d.p_ess_mw, d.relaxation_gap, d.voltage_error_pu, d.rounds);
    }
}
