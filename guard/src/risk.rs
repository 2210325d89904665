//! High-risk buses: where the voltages come closest to or cross the limits.
//!
//! The rule, from data: over the training period, charge every ESS at full power in every hour
//! (the most stressing command; the idle feeder is inside the limits) and record each bus's
//! lowest |V|; and discharge every ESS at full power and record its highest |V|. Rank buses by
//! how far past (or how close to) a limit they get. With a count, take that many; without one,
//! take every bus that crosses a limit.

use sa2co_sim::{Env, PeriodName, Result, Scenario};

/// Internal bus indices, most at risk first.
pub fn high_risk_buses(sc: &Scenario) -> Result<Vec<usize>> {
    let mut env = Env::new(sc, PeriodName::Train)?;
    let n = sc.network.n_bus();
    let full: Vec<f64> = sc.ess.iter().map(|e| e.p_max_mw).collect();
    let empty: Vec<f64> = full.iter().map(|p| -p).collect();
    let idle = vec![0.0; full.len()];
    let mut low = vec![f64::INFINITY; n];
    let mut high = vec![f64::NEG_INFINITY; n];
    while !env.done() {
        for (i, v) in env.power_flow(&full)?.vm_pu.iter().enumerate() {
            low[i] = low[i].min(*v);
        }
        for (i, v) in env.power_flow(&empty)?.vm_pu.iter().enumerate() {
            high[i] = high[i].max(*v);
        }
        env.step(&idle)?;
    }
    let l = sc.limits;
    // Distance inside the limits (negative when outside): smaller is riskier.
    let slack = |i: usize| (low[i] - l.vmin_pu).min(l.vmax_pu - high[i]);
    let mut buses: Vec<usize> = (0..n).filter(|&i| i != sc.network.slack).collect();
    buses.sort_by(|&a, &b| slack(a).total_cmp(&slack(b)));
    match sc.guard.high_risk_buses {
        Some(k) => buses.truncate(k),
        None => buses.retain(|&i| slack(i) < 0.0),
    }
    Ok(buses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_finds_the_papers_twelve_buses_on_ieee33() {
        let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
        let mut ids: Vec<usize> = high_risk_buses(&sc).unwrap().iter().map(|&i| sc.network.buses[i].id).collect();
        ids.sort();
        // Section V.A: "nodes 12, 13, 14, 15, 16, 17, 18, 29, 30, 31, 32, and 33".
        assert_eq!(ids, vec![12, 13, 14, 15, 16, 17, 18, 29, 30, 31, 32, 33]);
    }
}
