//! The scenario parser on arbitrary bytes: scenarios or a typed error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qpath_environments::parse_scenarios;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = parse_scenarios(text, "fuzz.scen".as_ref());
    }
});
