use sa2co_sim::ess::EssParams;
use sa2co_sim::powerflow::Injections;
use sa2co_sim::{data_dir, Network};
use sa2co_solver::*;
fn main() {
    let net = Network::from_file(&data_dir().join("networks/case33bw.m")).unwrap();
    let spec = [(16, 0.15, 0.6), (20, 0.1, 0.4), (24, 0.1, 0.4), (31, 0.2, 0.6)];
    let ess: Vec<EssParams> = spec.iter().enumerate().map(|(k, &(bus, p, e))| EssParams { name: format!("ESS{}", k + 1), bus, p_max_mw: p, e_mwh: e, soe_min: 0.1, soe_max: 0.9, soe_init: 0.1, eta_ch: 0.95, eta_dis: 0.95 }).collect();
    let price: Vec<f64> = (0..24).map(|t| 40.0 + 30.0 * (-(((t as f64) - 18.0) / 3.0).powi(2)).exp() * 3.0 - 15.0 * (-(((t as f64) - 4.0) / 3.0).powi(2)).exp()).collect();
    let load: Vec<f64> = (0..24).map(|t| 0.45 + 0.2 * (-(((t as f64) - 18.0) / 4.0).powi(2)).exp()).collect();
    let inj: Vec<Injections> = load.iter().map(|&s| Injections::from_loads(&net, s)).collect();
    let mut da = DayAhead::new(&net, &ess, 0.95, 1.05, 24).unwrap();
    let soe0 = vec![0.1; 4];
    for (ce, label) in [(price.clone(), "normal"), (price.iter().map(|p| p - 120.0).collect::<Vec<_>>(), "negative")] {
        let d = da.solve_day(&DayInput { injections: &inj, c_e: &ce, c_r: 50.0, soe_init: &soe0 }).unwrap();
        println!("{label}: {:?} obj {:.4} cost {:.4} gap {:.2e} verr {:.2e} simult {} rounds {} its {} t {:?}", d.status, d.objective, d.cost, d.relaxation_gap, d.voltage_error_pu, d.simultaneous, d.rounds, d.iterations, d.solve_time);
        for t in 0..24 { println!("  t{t:2} ce {:7.2} load {:.2} p {:?} soe {:?} minv {:.5}", ce[t], load[t], d.p_ess_mw[t].iter().map(|p| (p*1e4).round()/1e4).collect::<Vec<_>>(), d.soe[t+1].iter().map(|p| (p*1e4).round()/1e4).collect::<Vec<_>>(), d.hours[t].vm_pu.iter().cloned().fold(9.0, f64::min)); }
    }
}
