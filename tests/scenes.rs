//! Scenes: every bad scene in `tests/scenes/bad/` is refused with the message its first
//! line names (`# error: <substring>`), the command line reports bad scenes and bad
//! `--set` overrides as one line with exit code 2, every reference scene loads, and
//! `--set` overrides reach the loaded scene by dotted path, array index and species name.
//! Bad sweep files in `tests/scenes/bad/sweeps/` are checked the same way.

use nutcracker::scene::{Scene, Top, Waveform};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `.toml` files of a directory of the crate, sorted by name.
fn tomls(dir: &str) -> Vec<PathBuf> {
    let dir = root().join(dir);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    v.sort();
    v
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// The expected message substring of a bad scene: its first line, `# error: <substring>`.
fn expected(p: &Path) -> Result<String, String> {
    let text = std::fs::read_to_string(p).map_err(|e| e.to_string())?;
    let first = text.lines().next().unwrap_or("");
    match first.strip_prefix("# error: ") {
        Some(w) if !w.trim().is_empty() => Ok(w.trim_end().to_string()),
        _ => Err(format!(
            "first line is not `# error: <substring>`: {first:?}"
        )),
    }
}

fn fig1b() -> PathBuf {
    root().join("reference/scenes/fig1b.toml")
}

fn load_with(sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::load(&fig1b(), &sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"))
}

/// Load every file with `load`; a file must fail, and `judge(name, want, message)`
/// says what is wrong with its message (None: right). Returns the problems.
fn refusal_problems(
    files: &[PathBuf],
    load: impl Fn(&Path) -> Result<(), String>,
    judge: impl Fn(&str, &str, &str) -> Option<String>,
) -> Vec<String> {
    let mut problems = Vec::new();
    for f in files {
        let want = match expected(f) {
            Ok(w) => w,
            Err(e) => {
                problems.push(format!("{}: {e}", name(f)));
                continue;
            }
        };
        match load(f) {
            Ok(()) => problems.push(format!(
                "{}: loaded, but should fail with `{want}`",
                name(f)
            )),
            Err(msg) => problems.extend(judge(&name(f), &want, &msg)),
        }
    }
    problems
}

#[test]
fn bad_scenes_are_refused_with_their_message() {
    let files = tomls("tests/scenes/bad");
    assert!(files.len() >= 20, "only {} bad scenes", files.len());
    let problems = refusal_problems(
        &files,
        |f| Scene::load(f, &[]).map(|_| ()).map_err(|e| e.to_string()),
        |file, want, msg| {
            if !msg.contains(want) {
                Some(format!("{file}: expected `{want}`\n    got `{msg}`"))
            } else if !msg.contains(file) {
                Some(format!(
                    "{file}: the message does not name the file: `{msg}`"
                ))
            } else {
                None
            }
        },
    );
    assert!(
        problems.is_empty(),
        "{} of {} bad scenes misbehave:\n  {}",
        problems.len(),
        files.len(),
        problems.join("\n  ")
    );
}

/// Every bad sweep file is refused with its `# error:` message, naming the file, on
/// one line; through the command line too (exit code 2).
#[test]
fn bad_sweeps_are_refused_with_their_message() {
    let files = tomls("tests/scenes/bad/sweeps");
    assert!(files.len() >= 15, "only {} bad sweeps", files.len());
    let problems = refusal_problems(
        &files,
        |f| {
            nutcracker::sweep::Sweep::load(f, &[])
                .map(|_| ())
                .map_err(|e| e.to_string())
        },
        |file, want, msg| {
            (!msg.contains(want) || !msg.contains(file) || msg.contains('\n')).then(|| {
                format!("{file}: expected one line naming the file and `{want}`\n    got `{msg}`")
            })
        },
    );
    let tmp = tempfile::tempdir().unwrap();
    let f = root().join("tests/scenes/bad/sweeps/zip-length-mismatch.toml");
    let (code, _, err) = cli(&[
        "sweep",
        f.to_str().unwrap(),
        "--out",
        tmp.path().to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("zip[0].species.B.mass"), "{err}");
    assert!(
        std::fs::read_dir(tmp.path()).unwrap().next().is_none(),
        "a refused sweep wrote files"
    );
    assert!(
        problems.is_empty(),
        "{} of {} bad sweeps misbehave:\n  {}",
        problems.len(),
        files.len(),
        problems.join("\n  ")
    );
}

/// The CLI prints an error as one line; so must every scene error be one line.
#[test]
fn bad_scene_messages_are_one_line() {
    let mut problems = Vec::new();
    for f in tomls("tests/scenes/bad") {
        if let Err(e) = Scene::load(&f, &[]) {
            let msg = e.to_string();
            if msg.contains('\n') {
                problems.push(format!("{}: {msg:?}", name(&f)));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "{} scene errors span several lines:\n  {}",
        problems.len(),
        problems.join("\n  ")
    );
}

/// Run the built binary; returns (exit code, stdout, stderr).
fn cli(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("run nutcracker");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_reports_bad_input_in_one_line_with_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out = out.to_str().unwrap();
    let bad = root().join("tests/scenes/bad/count-negative.toml");
    let bad = bad.to_str().unwrap();
    let good = fig1b();
    let good = good.to_str().unwrap();
    // The guards keep a run short should a mistake ever go unnoticed.
    let guard = [
        "--set",
        "run.warmup=0",
        "--set",
        "run.sampling=1",
        "--set",
        "run.interval=0.05",
        "--quiet",
    ];
    let run = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["run", good, "--out", out]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(guard.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            ["run", bad, "--out", out]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            "species[1].count",
        ),
        (run(&["--set", "run.warmupp=1"]), "run.warmupp"),
        (run(&["--set", "box.width=abc"]), "box.width"),
        (run(&["--set", "box.width"]), "box.width"),
        (run(&["--set", "species.C.mass=2"]), "species.C.mass"),
        (run(&["--set", "species.5.mass=2"]), "species.5.mass"),
        (
            ["gen", "lammps", good, "--set", "box.width=abc", "-o", out]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            "box.width",
        ),
    ];
    let mut problems = Vec::new();
    for (args, key) in &cases {
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, stdout, stderr) = cli(&argv);
        let what = format!("nutcracker {}", argv.join(" "));
        let mut p = Vec::new();
        if code != Some(2) {
            p.push(format!("exit code {code:?}, expected 2"));
        }
        let msg = stderr.trim_end();
        if msg.lines().count() != 1 {
            p.push(format!(
                "{} lines on stderr, expected one",
                msg.lines().count()
            ));
        }
        if !msg.contains(key) {
            p.push(format!("stderr does not name `{key}`"));
        }
        if ["panicked", "backtrace", "RUST_BACKTRACE"]
            .iter()
            .any(|w| msg.contains(w))
        {
            p.push("stderr shows a panic".into());
        }
        if !stdout.is_empty() {
            p.push(format!("stdout is not empty: {stdout:?}"));
        }
        if !p.is_empty() {
            problems.push(format!("{what}: {}\n    stderr: {stderr:?}", p.join("; ")));
        }
    }
    assert!(
        !Path::new(out).join("summary.json").exists(),
        "a refused run wrote output"
    );
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

/// The size bounds of issue 18 leave every good and hard test scene valid.
#[test]
fn good_and_hard_scenes_load() {
    let mut problems = Vec::new();
    for dir in ["tests/scenes/good", "tests/scenes/hard"] {
        for f in tomls(dir) {
            if let Err(e) = Scene::load(&f, &[]) {
                problems.push(e.to_string());
            }
        }
    }
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

/// Issue 18: inputs that crashed (exit 101/134) or allocated tens of GB are refused at
/// set-up, exit 2, one line naming the key, within seconds and without output.
#[test]
fn oversized_and_crashing_inputs_are_refused_at_set_up() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out = out.to_str().unwrap();
    let good = fig1b();
    let good = good.to_str().unwrap();
    let calib = root().join("reference/scenes/calib-small.toml");
    let calib = calib.to_str().unwrap();
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let cases: Vec<(Vec<String>, &[&str])> = vec![
        // Memory estimate: 1e8 wide is ~20 GiB of cells and g(r) grid.
        (
            v(&["run", good, "--out", out, "-q", "--set", "box.width=1e8"]),
            &["key `box.width`", "GiB of memory", "--force"],
        ),
        (
            v(&[
                "run",
                good,
                "--out",
                out,
                "-q",
                "--set",
                "species.A.count=30000000",
                "--set",
                "box.width=1e5",
                "--set",
                "run.sampling=1",
                "--set",
                "run.warmup=0",
                "--set",
                "run.interval=0.05",
                // (The automatic warm-up's 2000-unit ceiling would be refused first.)
                "--set",
                "run.equilibrate=fixed",
            ]),
            &["key `species[0].count`", "GiB of memory"],
        ),
        (
            v(&["gen", "lammps", good, "-o", out, "--set", "box.width=1.02"]),
            &["init.spacing", "does not fit box.width"],
        ),
        (
            v(&[
                "gen",
                "lammps",
                calib,
                "-o",
                out,
                "--set",
                "init.spacing=13",
            ]),
            &["--set init.spacing=13", "does not fit box.width = 12"],
        ),
        (
            v(&[
                "gen",
                "lammps",
                good,
                "-o",
                out,
                "--set",
                "dem.restitution_offset=nan",
            ]),
            &["dem.restitution_offset", "got NaN"],
        ),
        (v(&["bench", "--reps", "0", "--out", out]), &["--reps 0"]),
        (
            v(&[
                "run",
                good,
                "--out",
                out,
                "-q",
                "--replicas",
                "2",
                "--set",
                "init.seed=9223372036854775807",
            ]),
            &["--replicas 2", "exceed 9223372036854775807"],
        ),
    ];
    let mut problems = Vec::new();
    for (args, wants) in &cases {
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let t0 = std::time::Instant::now();
        let (code, _, stderr) = cli(&argv);
        let what = format!("nutcracker {}", argv.join(" "));
        let msg = stderr.trim_end();
        if code != Some(2) || msg.lines().count() != 1 || msg.contains("panicked") {
            problems.push(format!("{what}: exit {code:?}, stderr {stderr:?}"));
        } else if let Some(w) = wants.iter().find(|w| !msg.contains(*w)) {
            problems.push(format!("{what}: stderr lacks `{w}`: {msg}"));
        }
        if t0.elapsed().as_secs() > 20 {
            problems.push(format!("{what}: took {:?}", t0.elapsed()));
        }
    }
    assert!(
        !Path::new(out).join("summary.json").exists(),
        "a refused run wrote output"
    );
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

#[test]
fn reference_scenes_load() {
    let files = tomls("reference/scenes");
    assert!(files.len() >= 5, "{files:?}");
    let mut problems = Vec::new();
    for f in &files {
        match Scene::load(f, &[]) {
            Ok(s) => {
                let stem = f.file_stem().unwrap().to_string_lossy();
                if s.name != stem {
                    problems.push(format!(
                        "{}: name `{}` differs from the file stem",
                        name(f),
                        s.name
                    ));
                }
                if s.n_total() == 0 || s.floor.is_none() {
                    problems.push(format!("{}: no disks or no floor", name(f)));
                }
            }
            Err(e) => problems.push(e.to_string()),
        }
    }
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

#[test]
fn set_overrides_by_dotted_path() {
    let s0 = load_with(&[]);
    let s = load_with(&[
        "box.width=60",
        "gravity=0.2",
        "floor.omega=50",
        "floor.waveform=sine",
        "init.spacing=1.2",
        "dem.kn=2e6",
        "run.blocks=10",
    ]);
    assert_eq!(s.width, 60.0);
    assert_eq!(s.gravity, 0.2);
    let f = s.floor.as_ref().unwrap();
    assert_eq!(f.omega, 50.0);
    assert_eq!(f.waveform, Waveform::Sine);
    assert_eq!(f.amplitude, 0.01, "untouched keys keep their value");
    assert_eq!(s.init.spacing, 1.2);
    assert_eq!(s.dem.kn, 2e6);
    assert_eq!(s.run.blocks, 10);
    assert_eq!(s.top, Top::Open);
    assert_ne!(s.hash, s0.hash, "overrides change the scene hash");
    assert_eq!(s0.hash, load_with(&[]).hash, "the hash is stable");
    // Pinned: cached runs (sweeps, reproduce, compare) are found by this hash, so a change
    // of the scene format that keeps fig1b's physics must not change it. Absent optional
    // keys are not hashed; update this value only when fig1b.toml itself changes.
    assert_eq!(s0.hash, "fcd15bee6b83fa5c", "fig1b's scene hash moved");
    // DEM runs are keyed without [collapse], which only the EDMD reads: a new TC
    // setting reuses them, while every other key still re-keys them.
    let tc = load_with(&["collapse.tc=1e-6"]);
    assert_ne!(tc.hash, s0.hash);
    assert_eq!(tc.dem_hash, s0.dem_hash, "collapse.* re-keyed a DEM run");
    assert_ne!(
        s.dem_hash, s0.dem_hash,
        "physics overrides must re-key DEM runs"
    );
    assert_eq!(tc.run_hash(nutcracker::base::EngineId::Lammps), s0.dem_hash);
    assert_eq!(tc.run_hash(nutcracker::base::EngineId::Edmd), tc.hash);
    // A missing table is created; the last override of a key wins.
    let s = load_with(&[
        "box.top=wall",
        "box.height=80",
        "gravity=0.1",
        "gravity=0.3",
    ]);
    assert_eq!(s.top, Top::Wall { height: 80.0 });
    assert_eq!(s.gravity, 0.3);
    let s = Scene::from_str(
        &std::fs::read_to_string(fig1b())
            .unwrap()
            .replace("[collapse]\ntc = 1e-4\n", ""),
        "no-collapse",
        &["collapse.tc=2e-4".to_string()],
    )
    .unwrap();
    assert_eq!(s.tc, 2e-4);
}

#[test]
fn set_overrides_species_by_index() {
    let s = load_with(&["species.1.restitution=0.6"]);
    assert_eq!(s.species[1].name, "B");
    assert_eq!(s.species[1].restitution, 0.6);
    assert_eq!(s.species[0].restitution, 1.0, "species A untouched");
    assert_eq!(s.pair_restitution[1][1], 0.6);
    // Unpaired species mix by the mean: (1 + 0.6) / 2.
    assert!((s.pair_restitution[0][1] - 0.8).abs() < 1e-15);
    assert_eq!(s.pair_restitution[1][0], s.pair_restitution[0][1]);
    let s = load_with(&["species.0.count=600"]);
    assert_eq!((s.species[0].count, s.species[1].count), (600, 40));
}

#[test]
fn set_overrides_species_by_name() {
    let s = load_with(&["species.B.mass=2"]);
    assert_eq!(
        s.species[1].mass, 2.0,
        "an integer literal sets a float key"
    );
    assert_eq!(s.species[0].mass, 1.0, "species A untouched");
    let s = load_with(&["species.A.diameter=0.9", "species.B.count=20"]);
    assert_eq!(s.species[0].diameter, 0.9);
    assert_eq!(s.species[1].count, 20);
    assert_eq!(s.n_total(), 660);
    // Index and name address the same element.
    assert_eq!(
        load_with(&["species.B.restitution=0.4"]).hash,
        load_with(&["species.1.restitution=0.4"]).hash
    );
}

#[test]
fn set_mistakes_are_refused_naming_the_override() {
    let cases = [
        ("run.warmupp=1", "run.warmupp"),
        ("box.width=abc", "box.width"),
        ("box.width", "--set box.width: expected KEY=VALUE"),
        ("=1", "empty key"),
        ("species.C.mass=2", "no element named `C`"),
        ("species.5.mass=2", "index 5 out of range (length 2)"),
        ("box.width.x=1", "`box.width` is a value, not a table"),
        ("species.B.restitution=1.5", "species[1].restitution"),
    ];
    let mut problems = Vec::new();
    for (set, want) in cases {
        match Scene::load(&fig1b(), &[set.to_string()]) {
            Ok(_) => problems.push(format!("--set {set}: accepted")),
            Err(e) if !e.to_string().contains(want) => {
                problems.push(format!("--set {set}: expected `{want}`, got `{e}`"))
            }
            Err(_) => {}
        }
    }
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

/// A wrong type or an unknown key written by `--set` is the override's fault: the
/// message names the argument, not the scene file (which is fine).
#[test]
fn set_errors_blame_the_override_not_the_file() {
    let cases = [
        ("box.width=abc", "invalid type"),
        ("species.B.mass=heavy", "species[1].mass"),
        ("species.1.colour=1", "unknown field `colour`"),
        ("box.foo=1", "unknown field `foo`"),
        ("floor=3", "key `floor`"),
        ("species.A.mass=-1", "must be a positive number"),
        ("run.blocks=1.5", "run.blocks"),
        // Found by the property tests: a table the override creates is its doing, and
        // a control character in the argument does not break the message's line.
        ("A.box=-1", "unknown field `A`"),
        ("box\n=1", "box\\n"),
    ];
    let mut problems = Vec::new();
    for (set, want) in cases {
        match Scene::load(&fig1b(), &[set.to_string()]) {
            Ok(_) => problems.push(format!("--set {set}: accepted")),
            Err(e) => {
                let m = e.to_string();
                if m.lines().count() != 1 {
                    problems.push(format!("--set {set:?}: several lines: `{m}`"));
                }
                let shown = set.replace('\n', "\\n");
                if !m.starts_with(&format!("--set {shown}: ")) || !m.contains(want) {
                    problems.push(format!(
                        "--set {set}: expected `--set {set}: …{want}…`, got `{m}`"
                    ));
                }
                if m.contains("fig1b.toml") {
                    problems.push(format!("--set {set}: blames the file: `{m}`"));
                }
            }
        }
    }
    // An error elsewhere in the file is still the file's, even with overrides present.
    let e = Scene::from_str(
        &std::fs::read_to_string(fig1b())
            .unwrap()
            .replace("width = ", "width = -"),
        "neg.toml",
        &["species.A.mass=2".to_string()],
    )
    .unwrap_err()
    .to_string();
    if !e.starts_with("neg.toml: key `box.width`") {
        problems.push(format!("file error misattributed: `{e}`"));
    }
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}
