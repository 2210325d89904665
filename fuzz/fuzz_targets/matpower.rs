//! The MATPOWER parser and the network built from it: any text is a case or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sa2co_sim::matpower::MatpowerCase;
use sa2co_sim::Network;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(case) = MatpowerCase::parse(text, "fuzz.m") {
        let _ = Network::from_case(&case);
    }
});
