//! The scene parser: any text gives a scene or a one-line error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nutcracker::scene::Scene;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Err(e) = Scene::from_str(text, "fuzz.toml", &[]) {
            assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
        }
    }
});
