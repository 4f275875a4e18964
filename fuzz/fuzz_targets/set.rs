//! `--set` overrides on a valid scene: each input line is one override; any failure
//! is blamed on an override and is one line.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nutcracker::scene::Scene;

const FIG1B: &str = include_str!("../../reference/scenes/fig1b.toml");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let sets: Vec<String> = text.split('\n').take(8).map(str::to_string).collect();
        if let Err(e) = Scene::from_str(FIG1B, "fig1b.toml", &sets) {
            let m = e.to_string();
            assert!(!m.contains('\n'), "multi-line error: {m}");
            assert!(m.starts_with("--set "), "not blamed on --set: {m}");
        }
    }
});
