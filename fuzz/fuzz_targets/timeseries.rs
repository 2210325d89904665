//! The GB time-series CSV reader: any text is a series or an error naming its line.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sa2co_sim::timeseries::GbSeries;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = GbSeries::parse(text, "fuzz.csv");
});
