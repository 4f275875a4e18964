//! The dump parsers (observe's and the runner's): any text parses or fails cleanly.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nutcracker::engines::runner;
use nutcracker::observe::dump::{parse_dump_str, ParseOptions};

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let strict = ParseOptions {
            n_atoms: Some(2),
            n_species: Some(2),
            dt: Some(0.01),
            ..ParseOptions::default()
        };
        for opts in [ParseOptions::default(), strict] {
            if let Err(e) = parse_dump_str(text, "fuzz.dump", &opts) {
                assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
            }
        }
        let _ = runner::read_dump(text);
    }
});
