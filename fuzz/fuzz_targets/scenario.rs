//! The scenario loader on any TOML text, with the shipped network and series kept loaded
//! (whatever files it names); a scenario it accepts then builds an environment and takes an
//! idle step in both periods (an error is fine there, a panic is not).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sa2co_sim::timeseries::GbSeries;
use sa2co_sim::{Env, Network, PeriodName, Scenario};
use std::sync::OnceLock;

fn data() -> &'static (Network, GbSeries) {
    static DATA: OnceLock<(Network, GbSeries)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = sa2co_sim::data_dir();
        (Network::from_file(&dir.join("networks/case33bw.m")).unwrap(), GbSeries::from_file(&dir.join("gb_2019_2020_hourly.csv")).unwrap())
    })
}

fuzz_target!(|data_in: &[u8]| {
    let Ok(text) = std::str::from_utf8(data_in) else { return };
    let Ok(sc) = Scenario::parse(text, "fuzz.toml", |_, _| Ok(data().clone())) else { return };
    for period in [PeriodName::Train, PeriodName::Test] {
        if let Ok(mut env) = Env::new(&sc, period) {
            let _ = env.step(&vec![0.0; sc.ess.len()]);
        }
    }
});
