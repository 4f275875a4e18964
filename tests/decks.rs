//! Checked-in decks: `lammps-inputs/X/` and `liggghts-inputs/X/` hold the decks that
//! `nutcracker gen lammps|liggghts reference/scenes/X.toml -o <engine>-inputs/X` writes.
//! [`checked_in_decks_are_current`] regenerates every deck and fails on any byte
//! difference, naming the file and its first differing line.
//!
//! To regenerate the checked-in decks after an intended change to the generators or the
//! scenes (as LAMMPS's force-style tests regenerate their YAML files), run
//!
//! ```text
//! NUTCRACKER_UPDATE_DECKS=1 cargo test --release --test integration decks::
//! ```
//!
//! and review the diff before committing it.

use nutcracker::engines::{self, Engine, GenOptions, DATA, FLOOR_STL, INPUT};
use nutcracker::scene::Scene;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Environment variable that makes the deck test rewrite the checked-in decks.
const UPDATE: &str = "NUTCRACKER_UPDATE_DECKS";

/// Reference scenes whose decks are refused for physical reasons (no deck is checked in),
/// with a substring of the refusal. None now: `stress-large` (m_B = 6.25, which touches the
/// floor for 0.125 T at kn = 1e6) states kn = 2e6 in its scene.
const REFUSED: &[(&str, &str)] = &[];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn updating() -> bool {
    std::env::var(UPDATE).is_ok_and(|v| v == "1")
}

fn dir_of(engine: Engine) -> PathBuf {
    root().join(format!("{}-inputs", engine.name()))
}

/// Stems of the reference scenes, sorted.
fn scene_stems() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join("reference/scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    v.sort();
    assert!(!v.is_empty());
    v
}

fn load(stem: &str, sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let path = root().join("reference/scenes").join(format!("{stem}.toml"));
    Scene::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// The deck of a reference scene, exactly as `nutcracker gen` writes it (no `--force`).
fn generate(engine: Engine, stem: &str) -> Result<engines::Deck, String> {
    engines::generate(engine, &load(stem, &[]), &GenOptions::default()).map_err(|e| e.to_string())
}

/// What running a deck by hand leaves next to it (git-ignored; not deck files).
const RUN_OUTPUTS: &[&str] = &[engines::LOG, "log.liggghts", engines::DUMP];

/// Files of a directory (names) other than run outputs, empty if it does not exist.
fn files_in(dir: &Path) -> BTreeSet<String> {
    match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| !RUN_OUTPUTS.contains(&n.as_str()))
            .collect(),
        Err(_) => BTreeSet::new(),
    }
}

/// First difference between two texts: its line number and both lines.
fn first_difference(want: &str, got: &str) -> String {
    let (mut a, mut b) = (want.lines(), got.lines());
    let mut n = 0;
    loop {
        n += 1;
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => continue,
            (None, None) => return "they differ only in line endings".into(),
            (x, y) => {
                let show = |l: Option<&str>| match l {
                    Some(l) if l.len() > 200 => format!("{:?}...", &l[..200]),
                    Some(l) => format!("{l:?}"),
                    None => "(end of file)".into(),
                };
                return format!(
                    "first difference at line {n}:\n      checked in: {}\n      generated:  {}",
                    show(x),
                    show(y)
                );
            }
        }
    }
}

#[test]
fn checked_in_decks_are_current() {
    let update = updating();
    let mut problems = Vec::new();
    let mut written = Vec::new();
    let stems = scene_stems();
    for engine in Engine::ALL {
        let base = dir_of(engine);
        // Deck directories without a scene.
        for d in files_in(&base) {
            if base.join(&d).is_dir() && !stems.contains(&d) {
                problems.push(format!(
                    "{}/{d}: no reference/scenes/{d}.toml (remove the directory)",
                    base.display()
                ));
            }
        }
        for stem in &stems {
            let dir = base.join(stem);
            let refused = REFUSED.iter().find(|(s, _)| s == stem).map(|(_, why)| *why);
            let deck = match (generate(engine, stem), refused) {
                (Ok(d), None) => d,
                (Ok(_), Some(_)) => {
                    problems.push(format!(
                        "{engine} {stem}: generates now; remove it from REFUSED in tests/decks.rs \
                         and run with {UPDATE}=1"
                    ));
                    continue;
                }
                (Err(e), Some(why)) => {
                    if !e.contains(why) {
                        problems.push(format!("{engine} {stem}: refused for another reason: {e}"));
                    }
                    if dir.exists() {
                        problems.push(format!(
                            "{}: a deck is checked in for a refused scene",
                            dir.display()
                        ));
                    }
                    continue;
                }
                (Err(e), None) => {
                    problems.push(format!("{engine} {stem}: refused: {e}"));
                    continue;
                }
            };
            let names: BTreeSet<String> = deck.files.iter().map(|(n, _)| n.clone()).collect();
            if update {
                engines::write_deck(&deck, &dir).unwrap_or_else(|e| panic!("{e}"));
                for stale in files_in(&dir).difference(&names) {
                    std::fs::remove_file(dir.join(stale)).unwrap();
                }
                written.push(dir.display().to_string());
                continue;
            }
            // Regenerate through the same writer `nutcracker gen` uses, into a temp dir.
            let tmp = tempfile::tempdir().unwrap();
            engines::write_deck(&deck, tmp.path()).unwrap_or_else(|e| panic!("{e}"));
            for name in &names {
                let want = dir.join(name);
                let got = std::fs::read(tmp.path().join(name)).unwrap();
                match std::fs::read(&want) {
                    Err(e) => problems.push(format!("{}: {e}", want.display())),
                    Ok(w) if w != got => problems.push(format!(
                        "{} differs from the generated file; {}",
                        want.display(),
                        first_difference(
                            &String::from_utf8_lossy(&w),
                            &String::from_utf8_lossy(&got)
                        )
                    )),
                    Ok(_) => {}
                }
            }
            for extra in files_in(&dir).difference(&names) {
                problems.push(format!(
                    "{}: not written by the generator (stale)",
                    dir.join(extra).display()
                ));
            }
        }
    }
    if update {
        eprintln!("{UPDATE}=1: rewrote {}", written.join(", "));
    }
    assert!(
        problems.is_empty(),
        "checked-in decks are out of date (after an intended change, regenerate them with \
         `{UPDATE}=1 cargo test --release --test integration decks::` and review the diff):\n  {}",
        problems.join("\n  ")
    );
}

/// The checked-in decks carry the files the README names.
#[test]
fn checked_in_decks_have_their_files() {
    for engine in Engine::ALL {
        for stem in scene_stems() {
            if REFUSED.iter().any(|(s, _)| *s == stem) {
                continue;
            }
            let dir = dir_of(engine).join(&stem);
            let mut want = vec![INPUT, DATA];
            if engine == Engine::Liggghts {
                want.push(FLOOR_STL);
            }
            for f in want {
                assert!(
                    dir.join(f).is_file(),
                    "{} is missing",
                    dir.join(f).display()
                );
            }
            let input = std::fs::read_to_string(dir.join(INPUT)).unwrap();
            assert!(
                input.contains(&format!("read_data {DATA}")),
                "{}",
                dir.display()
            );
            assert!(
                input.contains(&format!("from scene `{stem}`")),
                "{}",
                dir.display()
            );
        }
        assert!(dir_of(engine).join("README.md").is_file());
    }
}

fn lines_with<'a>(deck: &'a str, words: &[&str]) -> Vec<&'a str> {
    deck.lines()
        .filter(|l| !l.starts_with('#'))
        .filter(|l| words.iter().any(|w| l.contains(w)))
        .collect()
}

/// Words of the floor-motion commands of each engine.
fn motion_words(engine: Engine) -> &'static [&'static str] {
    match engine {
        Engine::Lammps => &["variable", "region", "move", "floor_y"],
        Engine::Liggghts => &["variable", "move/mesh", "floor_v", "floor_t"],
    }
}

/// "Only what the scene needs": the static floor of stress-settle has no floor-motion
/// lines in the checked-in decks, while the moving floor of fig1b has them; a scene with
/// gravity = 0 has no gravity fix, while the checked-in decks (gravity 0.15) have one.
#[test]
fn decks_hold_only_what_the_scene_needs() {
    for engine in Engine::ALL {
        let read = |stem: &str| {
            let p = dir_of(engine).join(stem).join(INPUT);
            std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        };
        let settle = read("stress-settle");
        assert!(
            load("stress-settle", &[])
                .floor
                .as_ref()
                .is_some_and(|f| !f.moving()),
            "stress-settle should have a static floor"
        );
        let moving = lines_with(&settle, motion_words(engine));
        assert!(
            moving.is_empty(),
            "{engine} stress-settle (static floor) moves its floor: {moving:?}"
        );
        assert!(
            settle.contains("# floor contact time") && settle.contains("static floor: no period")
        );
        let fig1b = read("fig1b");
        assert!(
            lines_with(&fig1b, motion_words(engine)).len() >= 3,
            "{engine} fig1b (moving floor) lacks floor-motion lines"
        );
        for stem in ["fig1b", "stress-settle"] {
            let d = read(stem);
            assert_eq!(
                lines_with(&d, &["gravity"]),
                vec!["fix gravity all gravity 0.15 vector 0 -1 0"],
                "{engine} {stem}"
            );
        }

        // Overrides as `--set` gives them: no gravity, then also a static floor.
        for sets in [
            &["gravity=0"][..],
            &["gravity=0", "floor.waveform=static", "floor.amplitude=0"],
        ] {
            let s = load("fig1b", sets);
            assert_eq!(s.gravity, 0.0);
            let d = engines::generate(engine, &s, &GenOptions::default())
                .unwrap_or_else(|e| panic!("{engine} {sets:?}: {e}"));
            let g = lines_with(d.input(), &["gravity"]);
            assert!(
                g.is_empty(),
                "{engine} {sets:?}: gravity = 0 but the deck has {g:?}"
            );
            let m = lines_with(d.input(), motion_words(engine));
            assert_eq!(
                m.is_empty(),
                sets.len() > 1,
                "{engine} {sets:?}: floor motion {m:?}"
            );
        }
    }
}
