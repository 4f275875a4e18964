//! The engines' log parser (thermo steps) on any text.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nutcracker::engines::runner;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        for s in runner::thermo_steps(text) {
            assert!(text.contains(&s.to_string()));
        }
    }
});
