//! Engines stage: the soft-disk DEM equivalent of a scene as a LAMMPS or LIGGGHTS deck
//! ([`generate`]), run by the real engine ([`runner::run`]) and parsed back into
//! [`Frame`]s in the scene frame.
//!
//! The mapping (see [`deck`]): frictionless linear spring–dashpot, per-type-pair damping
//! from the asked restitution by the closed form, per-species floor damping, masses set
//! explicitly, the floor moving with exactly the scene's waveform. Only what the scene
//! needs appears in a deck. Generated text is deterministic: the same scene and state give
//! byte-identical files.

pub mod deck;
mod deckgen;
pub mod lammps;
pub mod liggghts;
pub mod runner;
pub mod stored;

/// Engine sessions, kept here for callers outside the library; the bottom layer holds
/// them so that the signal handler can end them.
pub use crate::base::group;

#[cfg(test)]
mod engine_tests;

pub use deck::{Contact, DeckParams};
pub use deckgen::{generate, generate_with_state, write_deck, Deck, GenOptions};
pub use runner::{
    find_binary, run, run_deck, run_with_state, Progress, RunMeta, RunOptions, RunResult,
};

use crate::base::EngineId;
use serde::Serialize;
use std::fmt;
use std::path::PathBuf;
// What the tests below and in the children reach through `super::*`.
#[cfg(test)]
use {crate::base::Frame, crate::scene::init::initial_state, crate::scene::Scene};

/// Name of the input script in every deck.
pub const INPUT: &str = "in.nutcracker";
/// Name of the data file with the initial state.
pub const DATA: &str = "data.nutcracker";
/// Name of the sampling dump written by a deck.
pub const DUMP: &str = "dump.nutcracker";
/// Name of the LIGGGHTS floor mesh.
pub const FLOOR_STL: &str = "floor.stl";
/// Name of the log each run keeps.
pub const LOG: &str = "log.lammps";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    Lammps,
    Liggghts,
}

impl Engine {
    pub const ALL: [Engine; 2] = [Engine::Lammps, Engine::Liggghts];

    /// The engine's id in records and on the command line.
    pub fn id(self) -> EngineId {
        match self {
            Engine::Lammps => EngineId::Lammps,
            Engine::Liggghts => EngineId::Liggghts,
        }
    }

    pub fn name(self) -> &'static str {
        self.id().name()
    }
    /// Executable looked up on PATH.
    pub fn binary(self) -> &'static str {
        match self {
            Engine::Lammps => "lmp",
            Engine::Liggghts => "liggghts",
        }
    }
    /// Environment variable that overrides the executable.
    pub fn env_var(self) -> &'static str {
        match self {
            Engine::Lammps => "NUTCRACKER_LMP",
            Engine::Liggghts => "NUTCRACKER_LIGGGHTS",
        }
    }
}

impl fmt::Display for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Engine::Lammps => "LAMMPS",
            Engine::Liggghts => "LIGGGHTS",
        })
    }
}

impl std::str::FromStr for Engine {
    type Err = String;
    fn from_str(s: &str) -> Result<Engine, String> {
        match s.to_ascii_lowercase().as_str() {
            "lammps" | "lmp" => Ok(Engine::Lammps),
            "liggghts" => Ok(Engine::Liggghts),
            _ => Err(format!("unknown engine `{s}`; expected lammps or liggghts")),
        }
    }
}

/// Where an engine failure can be read: the log path and its last lines.
#[derive(Debug, Clone)]
pub struct LogTail {
    pub path: PathBuf,
    pub tail: String,
}

impl fmt::Display for LogTail {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "log {}; its last lines:\n{}",
            self.path.display(),
            self.tail
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(
        "refused: the floor contact time t_c = {t_c:.4e} is {ratio:.3} of the floor period \
         T = {period:.4e}, more than T/10 (kn = {kn:e} is too soft to resolve the floor's \
         motion); raise dem.kn or pass --force"
    )]
    FloorUnresolved {
        t_c: f64,
        period: f64,
        ratio: f64,
        kn: f64,
    },
    #[error(
        "refused: dt = {dt:.4e} resolves the contact time t_c = {t_c:.4e} with only \
         {steps:.1} steps, fewer than 20 (dt > t_c/20); raise dem.steps_per_contact or \
         pass --force"
    )]
    ContactsUnresolved { dt: f64, t_c: f64, steps: f64 },
    #[error("invalid initial state: {0}")]
    InvalidState(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{engine}: executable `{binary}` not found on PATH (or set {env_var}); install \
         it with `apt-get install -y lammps liggghts`"
    )]
    MissingBinary {
        engine: Engine,
        binary: String,
        env_var: &'static str,
    },
    #[error("{engine}: exited with {status}; {log}")]
    Exit {
        engine: Engine,
        status: String,
        log: LogTail,
    },
    #[error("{engine}: timed out after {seconds:.1} s and was killed; {log}")]
    Timeout {
        engine: Engine,
        seconds: f64,
        log: LogTail,
    },
    #[error(
        "{engine}: {}: {found} in the dump at step {step}, expected {expected}; {log}",
        if .found < .expected { "lost atoms" } else { "wrong atom count" }
    )]
    LostAtoms {
        engine: Engine,
        step: u64,
        expected: usize,
        found: usize,
        log: LogTail,
    },
    #[error("{engine}: NaN in the output ({detail}); {log}")]
    NaN {
        engine: Engine,
        detail: String,
        log: LogTail,
    },
    #[error("{engine}: truncated dump {dump}: {detail}; {log}")]
    TruncatedDump {
        engine: Engine,
        dump: PathBuf,
        detail: String,
        log: LogTail,
    },
    #[error(
        "{engine}: interrupted by a signal; the engine was killed and its run directory removed"
    )]
    Interrupted { engine: Engine },
    #[error("{engine}: unexpected log: {detail}; {log}")]
    UnexpectedLog {
        engine: Engine,
        detail: String,
        log: LogTail,
    },
}

#[cfg(test)]
pub(crate) mod testutil {
    use super::*;

    pub fn scene(text: &str) -> Scene {
        Scene::from_str(text, "test.toml", &[]).unwrap()
    }

    pub fn scene_with(text: &str, sets: &[&str]) -> Scene {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scene::from_str(text, "test.toml", &sets).unwrap()
    }

    /// Two species, bi-parabolic floor, gravity: the general case.
    pub const MIX: &str = r#"
version = 1
name = "mix"
gravity = 0.15
[box]
width = 12.0
[floor]
waveform = "biparabolic"
amplitude = 0.01
omega = 100.0
restitution = 0.9
[[species]]
name = "A"
count = 20
diameter = 1.0
mass = 1.0
restitution = 0.98
[[species]]
name = "B"
count = 4
diameter = 1.5
mass = 2.0
restitution = 0.7
[init]
seed = 3
temperature = 0.5
[run]
warmup = 0.5
sampling = 1.0
interval = 0.05
blocks = 2
[dem]
kn = 1e6
steps_per_contact = 50
"#;

    /// Whether the engine can be run; skips (false) with a printed reason when it is
    /// missing and `CI` is unset, panics when `CI` is set.
    pub fn available(engine: Engine) -> bool {
        match find_binary(engine, None) {
            Ok(_) => true,
            Err(e) => {
                if std::env::var_os("CI").is_some() {
                    panic!("CI is set but the engine is missing: {e}");
                }
                eprintln!("skipping {engine} test: {e}");
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::*;
    use super::*;

    #[test]
    fn decks_are_deterministic() {
        let s = scene(MIX);
        for e in Engine::ALL {
            let a = generate(e, &s, &GenOptions::default()).unwrap();
            let b = generate(e, &s, &GenOptions::default()).unwrap();
            assert_eq!(a.files, b.files);
            let names: Vec<&str> = a.files.iter().map(|(n, _)| n.as_str()).collect();
            assert!(names.contains(&INPUT) && names.contains(&DATA), "{names:?}");
            assert_eq!(names.contains(&FLOOR_STL), e == Engine::Liggghts);
        }
    }

    #[test]
    fn header_names_scene_and_numbers() {
        let s = scene(MIX);
        for e in Engine::ALL {
            let d = generate(e, &s, &GenOptions::default()).unwrap();
            let head: String = d
                .input()
                .lines()
                .take_while(|l| l.starts_with('#'))
                .collect::<Vec<_>>()
                .join("\n");
            for want in [
                "mix",
                s.hash.as_str(),
                crate::VERSION,
                "t_c",
                "dt",
                "overlap",
                "floor period",
            ] {
                assert!(head.contains(want), "{e}: header lacks {want}:\n{head}");
            }
        }
    }

    #[test]
    fn data_file_keeps_the_initial_state() {
        let s = scene(MIX);
        let st = initial_state(&s);
        for e in Engine::ALL {
            let d = generate(e, &s, &GenOptions::default()).unwrap();
            let data = d.file(DATA).unwrap();
            let atoms: Vec<&str> = data
                .lines()
                .skip_while(|l| !l.starts_with("Atoms"))
                .skip(2)
                .take_while(|l| !l.is_empty())
                .collect();
            assert_eq!(atoms.len(), st.len());
            for (k, l) in atoms.iter().enumerate() {
                let f: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
                assert_eq!(f[0] as usize, k + 1);
                assert_eq!(f[1] as usize, st.species[k] as usize + 1);
                assert_eq!(f[2], s.species[st.species[k] as usize].diameter);
                assert_eq!(f[4], st.x[k]);
                assert_eq!(f[5], st.z[k]);
            }
            let vel: Vec<&str> = data
                .lines()
                .skip_while(|l| !l.starts_with("Velocities"))
                .skip(2)
                .take_while(|l| !l.is_empty())
                .collect();
            assert_eq!(vel.len(), st.len());
            let f: Vec<f64> = vel[3]
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            assert_eq!((f[1], f[2]), (st.vx[3], st.vz[3]));
        }
    }

    #[test]
    fn write_deck_writes_every_file() {
        let s = scene(MIX);
        let dir = tempfile::tempdir().unwrap();
        let d = generate(Engine::Liggghts, &s, &GenOptions::default()).unwrap();
        d.write(&dir.path().join("deck")).unwrap();
        for (n, c) in &d.files {
            assert_eq!(
                &std::fs::read_to_string(dir.path().join("deck").join(n)).unwrap(),
                c
            );
        }
        let left: Vec<_> = std::fs::read_dir(dir.path().join("deck"))
            .unwrap()
            .collect();
        assert_eq!(left.len(), d.files.len(), "no temporary files left behind");
    }

    #[test]
    fn no_gravity_no_gravity_fix() {
        let s = scene_with(MIX, &["gravity=0"]);
        for e in Engine::ALL {
            let d = generate(e, &s, &GenOptions::default()).unwrap();
            assert!(!d.input().contains("gravity"), "{e}");
        }
    }

    #[test]
    fn bad_state_is_refused() {
        let s = scene(MIX);
        let mut st = initial_state(&s);
        st.species[0] = 7;
        assert!(matches!(
            generate_with_state(Engine::Lammps, &s, &st, &GenOptions::default()),
            Err(EngineError::InvalidState(_))
        ));
    }
}

#[cfg(test)]
mod reference_scenes {
    use super::*;

    /// The checked-in scenes generate decks for both engines without `force`.
    #[test]
    fn reference_scenes_generate() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            let s = Scene::load(&path, &[]).unwrap();
            for e in Engine::ALL {
                let d = generate(e, &s, &GenOptions::default())
                    .unwrap_or_else(|err| panic!("{}: {e}: {err}", path.display()));
                assert_eq!(d.n_atoms, s.n_total());
                if e == Engine::Lammps {
                    eprintln!("{}:\n{}", path.display(), d.params);
                }
            }
            n += 1;
        }
        assert!(n > 0);
    }
}
