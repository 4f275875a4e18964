use nutcracker::engine::{self, SimOptions, Simulation};
use nutcracker::observe::Frame;
use nutcracker::scene::Scene;

/// A scene from TOML text, panicking with the message if invalid.
pub fn scene(text: &str) -> Scene {
    Scene::from_str(text, "test", &[]).unwrap_or_else(|e| panic!("{e}"))
}

pub fn strict() -> SimOptions {
    SimOptions {
        check_every: 10_000,
        strict: true,
        ..Default::default()
    }
}

pub fn build(s: &Scene, f: &Frame) -> Box<dyn Simulation> {
    engine::build(s, f, strict()).unwrap_or_else(|e| panic!("{e}"))
}

pub fn frame(species: Vec<u8>, x: Vec<f64>, z: Vec<f64>, vx: Vec<f64>, vz: Vec<f64>) -> Frame {
    Frame {
        t: 0.0,
        species,
        x,
        z,
        vx,
        vz,
        stored: Vec::new(),
    }
}

/// A minimal scene header: a width, optional gravity, the given floor and box, one or two
/// species; run settings are irrelevant for tests that drive the engine directly.
pub fn mini(
    width: f64,
    gravity: f64,
    top: &str,
    floor: &str,
    species: &str,
    extra: &str,
) -> String {
    format!(
        "version = 1\nname = \"t\"\ngravity = {gravity}\n[box]\nwidth = {width}\n{top}\n{floor}\n{species}\n{extra}\n[run]\nwarmup = 0.0\nsampling = 10.0\ninterval = 0.1\nblocks = 2\n"
    )
}

pub fn species1(count: usize, alpha: f64) -> String {
    format!("[[species]]\nname = \"A\"\ncount = {count}\ndiameter = 1.0\nmass = 1.0\nrestitution = {alpha}\n")
}

/// Whether `bin` is on PATH; skips with a printed reason locally, panics when `CI` is set.
pub fn need(bin: &str, what: &str) -> bool {
    if which::which(bin).is_ok() {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!("CI is set but `{bin}` ({what}) is missing");
    }
    eprintln!("skipping: `{bin}` ({what}) is not on PATH");
    false
}
