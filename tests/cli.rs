//! The command line as a user meets it, through the built binary: every mistake exits 2
//! with one message and no panic; engine faults (fake engines on PATH) name the engine
//! and the log and leave no result behind; SIGTERM/SIGINT stop a run cleanly (exit 130,
//! no outputs, no temporary files); two processes give byte-identical outputs.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

// The CLI definition, compiled into this test crate so that it can be walked; the binary
// keeps it (test = false for the binary, and the definition stays next to its dispatch).
#[allow(dead_code)]
#[path = "../src/main.rs"]
mod bin_main;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_nutcracker"));
    c.env("RUST_BACKTRACE", "1")
        .env_remove("NUTCRACKER_LMP")
        .env_remove("NUTCRACKER_LIGGGHTS")
        .stdin(Stdio::null());
    c
}

struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn output(mut c: Command) -> Out {
    let o = c.output().expect("run nutcracker");
    Out {
        code: o.status.code(),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

fn nc(args: &[&str]) -> Out {
    let mut c = bin();
    c.args(args);
    output(c)
}

/// What a refused or failed run must not leave in its output directory: a result, or a
/// temporary file on its way to becoming one.
fn leftovers(out: &Path) -> Vec<String> {
    match std::fs::read_dir(out) {
        Err(_) => Vec::new(),
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect(),
    }
}

fn shows_panic(s: &str) -> bool {
    ["panicked", "backtrace", "RUST_BACKTRACE"]
        .iter()
        .any(|w| s.contains(w))
}

#[test]
fn every_cli_mistake_exits_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out = out.to_str().unwrap();
    let good = root().join("reference/scenes/fig1b.toml");
    let good = good.to_str().unwrap();
    let syntax = root().join("tests/scenes/bad/syntax-error.toml");
    let syntax = syntax.to_str().unwrap();
    let dir = tmp.path().to_str().unwrap();
    // Guards keep a run short should a mistake ever be accepted.
    let run = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["run", good, "--out", out, "-q"]
            .iter()
            // (run.sampling = 0 is refused since issue 18: the shortest valid run.)
            .chain(
                [
                    "--set",
                    "run.warmup=0",
                    "--set",
                    "run.sampling=1",
                    "--set",
                    "run.interval=0.05",
                ]
                .iter(),
            )
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            v(&["run", "/nonexistent/scene.toml", "--out", out]),
            "/nonexistent/scene.toml",
        ),
        (v(&["run", dir, "--out", out]), "cannot read"),
        (v(&["run", syntax, "--out", out]), "syntax-error.toml"),
        (
            run(&["--engine", "fluent"]),
            "invalid value 'fluent' for '--engine <ENGINE>'; [possible values: edmd, lammps, liggghts]",
        ),
        (run(&["--queue", "calendar"]), "[possible values: tree, heap]"),
        (run(&["--set", "box.colour=red"]), "--set box.colour=red"),
        (run(&["--set", "box.width=wide"]), "--set box.width=wide"),
        (
            run(&["--set", "species.A.count=1.5"]),
            "--set species.A.count=1.5",
        ),
        (run(&["--set", "nonsense"]), "expected KEY=VALUE"),
        (run(&["--timeout=-1"]), "--timeout"),
        (run(&["--timeout", "0"]), "--timeout"),
        // Every command that runs an engine takes --timeout, checked alike.
        (
            v(&["compare", good, "--out", out, "--timeout", "nan"]),
            "--timeout",
        ),
        (
            v(&["cost", good, "--out", out, "--timeout=-5"]),
            "--timeout",
        ),
        (
            v(&["sweep", good, "--out", out, "--timeout", "0"]),
            "--timeout",
        ),
        (
            v(&["reproduce", "--out", out, "--timeout", "x"]),
            "--timeout",
        ),
        (run(&["--dump", "many"]), "--dump"),
        (
            v(&["gen", "abaqus", good, "-o", out]),
            "invalid value 'abaqus'",
        ),
        (
            v(&["gen", "lammps", good, "-o", out, "--set", "dem.kn=soft"]),
            "--set dem.kn=soft",
        ),
        (
            v(&["gen", "lammps", "/nonexistent.toml", "-o", out]),
            "/nonexistent.toml",
        ),
        (v(&["frobnicate"]), "frobnicate"),
        (v(&[]), "subcommand"),
        (v(&["run"]), "--out"),
        (v(&["run", good, "--out", out, "--bogus"]), "--bogus"),
    ];
    let mut problems = Vec::new();
    for (args, want) in &cases {
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = nc(&argv);
        let msg = o.stderr.trim_end();
        let mut p = Vec::new();
        if o.code != Some(2) {
            p.push(format!("exit code {:?}, expected 2", o.code));
        }
        if msg.lines().count() != 1 {
            p.push(format!("{} lines on stderr", msg.lines().count()));
        }
        if !msg.starts_with("nutcracker: error: ") || !msg.contains(want) {
            p.push(format!("stderr does not name `{want}`"));
        }
        if shows_panic(msg) {
            p.push("a panic".into());
        }
        if !o.stdout.is_empty() {
            p.push(format!("stdout {:?}", o.stdout));
        }
        if !p.is_empty() {
            problems.push(format!(
                "nutcracker {}: {}\n    {msg:?}",
                argv.join(" "),
                p.join("; ")
            ));
        }
    }
    assert!(
        leftovers(Path::new(out)).is_empty(),
        "refused runs wrote {:?}",
        leftovers(Path::new(out))
    );
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
    // Help and version are not errors.
    for a in ["--help", "--version"] {
        let o = nc(&[a]);
        assert_eq!(o.code, Some(0), "{a}: {}", o.stderr);
        assert!(o.stdout.contains("nutcracker"), "{a}: {}", o.stdout);
    }
}

/// A small DEM scene (static floor, gravity, kn = 1e5: a real LAMMPS run takes ~1 s).
const DEM_SCENE: &str = r#"
version = 1
name = "tiny"
gravity = 1.0
[box]
width = 8.0
[floor]
waveform = "static"
restitution = 0.8
[[species]]
name = "A"
count = 6
diameter = 1.0
mass = 1.0
restitution = 0.9
[init]
seed = 2
temperature = 0.5
[run]
warmup = 0.2
sampling = 1.0
interval = 0.05
blocks = 4
[dem]
kn = 1e5
steps_per_contact = 50
"#;

/// Write an executable `lmp` into `dir`; `body` runs with the usual PATH.
fn fake_lmp(dir: &Path, body: &str) {
    let p = dir.join("lmp");
    std::fs::write(&p, format!("#!/bin/sh\nPATH=/usr/bin:/bin\n{body}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
}

struct Fake {
    _tmp: tempfile::TempDir,
    bindir: PathBuf,
    scene: PathBuf,
    out: PathBuf,
    tmpdir: PathBuf,
}

fn fake_setup() -> Fake {
    let tmp = tempfile::tempdir().unwrap();
    let bindir = tmp.path().join("bin");
    let tmpdir = tmp.path().join("tmp");
    std::fs::create_dir_all(&bindir).unwrap();
    std::fs::create_dir_all(&tmpdir).unwrap();
    let scene = tmp.path().join("tiny.toml");
    std::fs::write(&scene, DEM_SCENE).unwrap();
    Fake {
        bindir,
        scene,
        out: tmp.path().join("out"),
        tmpdir,
        _tmp: tmp,
    }
}

/// `nutcracker CMD SCENE ARGS… -q --out OUT EXTRA…` on the fake's tiny scene, PATH holding
/// only the fake's directory and TMPDIR the fake's.
fn fake_command(f: &Fake, cmd: &str, args: &[&str], extra: &[&str]) -> Command {
    let mut c = bin();
    c.args([cmd, f.scene.to_str().unwrap()])
        .args(args)
        .args(["-q", "--out"])
        .arg(&f.out)
        .args(extra)
        .env("PATH", &f.bindir)
        .env("TMPDIR", &f.tmpdir);
    c
}

/// Run the tiny scene with `--engine lammps`, PATH holding only the fake's directory.
fn run_fake(f: &Fake, extra: &[&str]) -> Out {
    output(fake_command(f, "run", &["--engine", "lammps"], extra))
}

/// The real LAMMPS, for fakes that run it and then spoil its output.
fn real_lmp() -> Option<PathBuf> {
    let p = ["/usr/bin/lmp", "/usr/local/bin/lmp"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    if p.is_none() {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but lmp is not installed");
        }
        eprintln!("skipping the dump-spoiling fakes: lmp is not installed");
    }
    p
}

#[test]
fn engine_faults_name_the_engine_and_the_log_and_write_nothing() {
    let mut cases: Vec<(&str, String, &str, Vec<&str>)> = vec![
        ("missing binary", String::new(), "not found on PATH", vec![]),
        (
            "non-zero exit",
            "echo 'LAMMPS (fake)' > log.lammps; echo 'ERROR: boom' >> log.lammps; exit 3".into(),
            "exited with",
            vec![],
        ),
        (
            "timeout",
            "echo 'LAMMPS (fake)' > log.lammps; sleep 30".into(),
            "timed out",
            vec!["--timeout", "1"],
        ),
        (
            "lost atoms (engine)",
            "echo 'LAMMPS (fake)' > log.lammps; echo 'ERROR: Lost atoms: original 6 current 5' >> log.lammps; exit 1".into(),
            "lost atoms: 5",
            vec![],
        ),
        (
            "log in an unexpected format",
            "echo 'Welcome to FakeDEM 1.0' > log.lammps; echo 'all done' >> log.lammps".into(),
            "unexpected log",
            vec![],
        ),
        (
            "log without thermo output",
            "echo 'LAMMPS (fake)' > log.lammps".into(),
            "last thermo step",
            vec![],
        ),
    ];
    if let Some(lmp) = real_lmp() {
        let real = format!("{} \"$@\" > /dev/null || exit $?", lmp.display());
        let n = 6;
        // Each spoils the last frame of the real dump (9 header lines + n rows).
        let last = |awk: &str| {
            format!(
                "{real}\nawk -v total=$(wc -l < dump.nutcracker) -v n={n} '{{ first = total - n - 8 }} {awk}' dump.nutcracker > d.tmp && mv d.tmp dump.nutcracker"
            )
        };
        cases.push((
            "truncated dump",
            format!("{real}\nhead -n -2 dump.nutcracker > d.tmp && mv d.tmp dump.nutcracker"),
            "truncated dump",
            vec![],
        ));
        cases.push((
            "NaN in the dump",
            last("NR == total {{ $5 = \"nan\" }} {{ print }}")
                .replace("{{", "{")
                .replace("}}", "}"),
            "NaN",
            vec![],
        ));
        cases.push((
            "an atom lost from the dump",
            last("NR == first + 3 {{ $0 = n - 1 }} NR != total {{ print }}")
                .replace("{{", "{")
                .replace("}}", "}"),
            "lost atoms: 5",
            vec![],
        ));
        cases.push((
            "an atom too many in the dump",
            last("NR == first + 3 {{ $0 = n + 1 }} {{ print }} NR == total {{ print }}")
                .replace("{{", "{")
                .replace("}}", "}"),
            "wrong atom count: 7",
            vec![],
        ));
    }
    let mut problems = Vec::new();
    for (what, body, want, extra) in &cases {
        let f = fake_setup();
        if !body.is_empty() {
            fake_lmp(&f.bindir, body);
        }
        let t0 = Instant::now();
        let o = run_fake(&f, extra);
        let msg = o.stderr.trim_end();
        let first = msg.lines().next().unwrap_or("");
        let mut p = Vec::new();
        if o.code != Some(2) {
            p.push(format!("exit code {:?}", o.code));
        }
        if !first.contains("LAMMPS") || !msg.contains(want) {
            p.push(format!("message does not name LAMMPS and `{want}`"));
        }
        if !body.is_empty() && *what != "timeout" && !first.contains("log") {
            p.push("first line names no log".into());
        }
        if shows_panic(msg) {
            p.push("a panic".into());
        }
        let left = leftovers(&f.out);
        if !left.is_empty() {
            p.push(format!("output directory holds {left:?}"));
        }
        if t0.elapsed() > Duration::from_secs(25) {
            p.push("the timeout did not stop the engine".into());
        }
        if !p.is_empty() {
            problems.push(format!("{what}: {}\n    {msg:?}", p.join("; ")));
        }
    }
    assert!(problems.is_empty(), "\n  {}", problems.join("\n  "));
}

/// Wait until `path` exists (a sign that the run got going), at most `secs`.
fn wait_for(path: &Path, secs: f64) {
    let t0 = Instant::now();
    while !path.exists() && t0.elapsed().as_secs_f64() < secs {
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(pid: u32, sig: &str) {
    let st = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
}

#[test]
fn a_signal_stops_a_run_cleanly() {
    // EDMD: fig1b is far too long to finish; the dump's temporary file is created at once.
    for sig in ["TERM", "INT"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let mut c = bin();
        c.args([
            "run",
            root().join("reference/scenes/fig1b.toml").to_str().unwrap(),
        ])
        .args([
            "--set",
            "run.warmup=0",
            "--set",
            "run.sampling=4000",
            "--dump",
            "1",
            "-q",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        let child = c.spawn().unwrap();
        wait_for(&out, 10.0);
        std::thread::sleep(Duration::from_millis(500));
        signal(child.id(), sig);
        let t0 = Instant::now();
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(130), "SIG{sig}: {stderr}");
        assert!(stderr.contains("interrupted"), "SIG{sig}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(t0.elapsed() < Duration::from_secs(20), "slow to stop");
        let left = leftovers(&out);
        assert!(left.is_empty(), "SIG{sig}: left {left:?}");
    }
    // DEM: the engine is killed and its run directory removed.
    let f = fake_setup();
    let started = f.tmpdir.join("started");
    fake_lmp(
        &f.bindir,
        &format!(
            "echo 'LAMMPS (fake)' > log.lammps; touch {}; sleep 30",
            started.display()
        ),
    );
    let mut c = bin();
    c.args([
        "run",
        f.scene.to_str().unwrap(),
        "--engine",
        "lammps",
        "-q",
        "--out",
    ])
    .arg(&f.out)
    .env("PATH", &f.bindir)
    .env("TMPDIR", &f.tmpdir)
    .stderr(Stdio::piped());
    let child = c.spawn().unwrap();
    wait_for(&started, 10.0);
    assert!(started.exists(), "the fake engine never started");
    signal(child.id(), "TERM");
    let t0 = Instant::now();
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("LAMMPS: interrupted"), "{stderr}");
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "the engine was not killed"
    );
    assert!(leftovers(&f.out).is_empty());
    let runs: Vec<String> = leftovers(&f.tmpdir)
        .into_iter()
        .filter(|n| n.starts_with("nutcracker-"))
        .collect();
    assert!(runs.is_empty(), "run directories left: {runs:?}");
}

/// Wait for `child` at most `secs`; kill it and fail if it is still running then (the
/// runs below hung for ever before the event loop polled the flag and the clock).
fn wait_or_kill(mut child: std::process::Child, secs: f64, what: &str) -> std::process::Output {
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed().as_secs_f64() > secs {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {secs} s (killed)");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// A run that spins inside one slice of the driver stops on one SIGTERM, fast: the event
/// loop polls the flag about every 10⁶ events (a sample counting as N). Before, the flag
/// was polled only between slices and one signal was ignored. (A sample interval of 1e-9,
/// which never ended a slice, is now refused by size; here a slice is 10⁴ time units,
/// ~10⁷ collisions, several seconds.)
#[test]
fn one_sigterm_stops_a_spinning_run_within_two_seconds() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut c = bin();
    c.args([
        "run",
        root().join("reference/scenes/fig1b.toml").to_str().unwrap(),
    ])
    .args([
        "--set",
        "run.warmup=0",
        "--set",
        "run.sampling=2000000",
        // Creates the output directory at once (a sign the run got going); no dump
        // sample is ever due.
        "--dump",
        "1000000000000",
        "-q",
        "--out",
    ])
    .arg(&out)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let child = c.spawn().unwrap();
    wait_for(&out, 10.0);
    std::thread::sleep(Duration::from_millis(300));
    signal(child.id(), "TERM");
    let t0 = Instant::now();
    let o = wait_or_kill(child, 10.0, "after one SIGTERM");
    let took = t0.elapsed();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(took < Duration::from_secs(2), "took {took:?} to stop");
    let left = leftovers(&out);
    assert!(left.is_empty(), "left {left:?}");
}

/// Runs a hard scene with `sets` (bounded by `secs`) and asserts that it ends with exit 2,
/// one line holding every `want`, no panic and nothing written.
fn ends_with_one_line_error(scene: &str, sets: &[&str], secs: f64, what: &str, wants: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut c = bin();
    c.arg("run")
        .arg(root().join("tests/scenes/hard").join(scene))
        .arg("-q");
    for s in sets {
        c.args(["--set", s]);
    }
    c.arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let o = wait_or_kill(c.spawn().unwrap(), secs, what);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(!shows_panic(&stderr), "{stderr}");
    for want in wants {
        assert!(stderr.contains(want), "no {want:?} in {stderr}");
    }
    let left = leftovers(&out);
    assert!(left.is_empty(), "left {left:?}");
}

/// Inelastic collapse (α = 0.2, no TC model): the clock stops advancing. The stall
/// detector ends the run with one line naming the cause and the cure, exit 2, within
/// bounded time (about 10⁷ events: a few seconds), and nothing is written.
#[test]
fn a_collapsing_scene_ends_with_a_stall_error_not_a_hang() {
    ends_with_one_line_error(
        "collapse.toml",
        &[],
        120.0,
        "a collapsing run",
        &["stalled", "inelastic collapse", "collapse.tc > 0"],
    );
}

/// A jammed settling bed (`tests/scenes/hard/settle.toml`, which would run for hours) is
/// ended by the event-rate bound: exit 2, one line naming the rate, the bound, the key
/// and the likely cause, nothing written. The bound is lowered to one event per disk
/// within tc (`--set`, which the key allows) so that it fires at t ≈ 5.9 after about 10⁷
/// events; `tests/hard.rs` runs the scene with the default bound.
#[test]
fn a_jammed_bed_ends_with_the_event_rate_bound_not_a_hang() {
    ends_with_one_line_error(
        "settle.toml",
        &["collapse.max_events_per_tc=1"],
        300.0,
        "a jammed bed",
        &[
            "events per disk per time unit at t = ",
            "collapse.max_events_per_tc / collapse.tc = 1e0 / 1e-4 = 1.00e4",
            "jammed or settled bed",
            "raise collapse.max_events_per_tc",
        ],
    );
}

/// Every result names its provenance in summary.json (the `--set` overrides too); the
/// CSVs are one header line with units, then numbers, as plain CSV readers expect.
#[test]
fn results_carry_their_provenance() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("tiny.toml");
    std::fs::write(&scene, DEM_SCENE).unwrap();
    let mut engines = vec!["edmd"];
    if real_lmp().is_some() {
        engines.push("lammps");
    }
    for engine in engines {
        let out = tmp.path().join(engine);
        let o = nc(&[
            "run",
            scene.to_str().unwrap(),
            "--engine",
            engine,
            "-q",
            "--set",
            "run.blocks=4",
            "--set",
            "init.seed=2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.code, Some(0), "{engine}: {}", o.stderr);
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let hash = s["scene"]["hash"].as_str().unwrap().to_string();
        assert_eq!(hash.len(), 16);
        assert_eq!(s["scene"]["seed"], 2);
        assert_eq!(s["nutcracker_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(s["engine"], engine);
        let version = s["engine_version"].as_str().unwrap();
        assert!(!version.is_empty());
        if engine == "lammps" {
            assert!(s["deck"]["kn"].as_f64().unwrap() == 1e5, "{}", s["deck"]);
            assert!(s["deck"]["dt"].as_f64().unwrap() > 0.0);
        }
        assert_eq!(
            s["scene"]["sets"],
            serde_json::json!(["run.blocks=4", "init.seed=2"])
        );
        assert!(s["files"]["profiles.csv"]["empty_bins"]
            .as_str()
            .unwrap()
            .contains("NaN"));
        for f in ["profiles.csv", "gr.csv"] {
            let text = std::fs::read_to_string(out.join(f)).unwrap();
            let mut r = csv::Reader::from_reader(text.as_bytes());
            let head = r.headers().unwrap().clone();
            assert!(
                head.get(0) == Some("z [sigma_A]") || head.get(0) == Some("r [sigma_A]"),
                "{head:?}"
            );
            let mut rows = 0;
            for rec in r.records() {
                let rec = rec.unwrap();
                assert!(rec.iter().all(|v| v.parse::<f64>().is_ok()), "{rec:?}");
                rows += 1;
            }
            assert!(rows > 0, "{engine} {f}: no rows");
        }
    }
}

/// Processes whose working directory lies under `dir` (an engine runs in its run
/// directory, so these are the engine's processes however they were started).
fn procs_under(dir: &Path) -> Vec<(i32, String)> {
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        let zombie = stat
            .rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|s| s == "Z" || s == "X");
        match std::fs::read_link(e.path().join("cwd")) {
            Ok(cwd) if !zombie && cwd.starts_with(&dir) => out.push((pid, stat)),
            _ => {}
        }
    }
    out
}

/// Wait until processes under `dir` are gone, at most `secs`; what is left.
fn survivors(dir: &Path, secs: f64) -> Vec<(i32, String)> {
    let t0 = Instant::now();
    loop {
        let p = procs_under(dir);
        if p.is_empty() || t0.elapsed().as_secs_f64() > secs {
            return p;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn kill_all(p: &[(i32, String)]) {
    for (pid, _) in p {
        let _ = Command::new("kill")
            .args(["-KILL", &pid.to_string()])
            .status();
    }
}

/// Issue 18: a DEM timeout under `--mpi 2` killed `mpirun` and left the two LAMMPS ranks
/// running with PPID 1. The engine now runs in its own process group, ended as a whole:
/// when the run has failed, no process is left in its run directory.
#[test]
fn no_engine_process_survives_a_dem_timeout_under_mpi_2() {
    if real_lmp().is_none() || which::which("mpirun").is_err() {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but mpirun or lmp is missing");
        }
        eprintln!("skipping: mpirun or lmp is missing");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let tmpdir = tmp.path().join("tmp");
    std::fs::create_dir_all(&tmpdir).unwrap();
    let out = tmp.path().join("out");
    let mut c = bin();
    // Far too long to finish (~10⁷ steps); the timeout ends it a few seconds in.
    c.args([
        "run",
        root()
            .join("tests/scenes/good/compare-small.toml")
            .to_str()
            .unwrap(),
        "--engine",
        "lammps",
        "--mpi",
        "2",
        "--timeout",
        "4",
        "-q",
        "--set",
        "run.warmup=0",
        "--set",
        "run.sampling=20000",
        "--out",
    ])
    .arg(&out)
    .env("TMPDIR", &tmpdir)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let child = c.spawn().unwrap();
    // Both ranks must have been running, or the test proves nothing.
    let t0 = Instant::now();
    let mut ranks = 0;
    while t0.elapsed() < Duration::from_secs(4) {
        let n = procs_under(&tmpdir)
            .iter()
            .filter(|(_, s)| s.contains("(lmp)"))
            .count();
        ranks = ranks.max(n);
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = wait_or_kill(child, 60.0, "a DEM run past its timeout");
    let ended = t0.elapsed();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let left = survivors(&tmpdir, 0.5);
    kill_all(&left);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("timed out"), "{stderr}");
    assert_eq!(ranks, 2, "expected 2 LAMMPS ranks while running");
    assert!(left.is_empty(), "survived the timeout: {left:?}");
    eprintln!(
        "mpi 2: ended {:.2} s after start (timeout 4 s)",
        ended.as_secs_f64()
    );
    assert!(leftovers(&out).is_empty());
}

/// A fake engine that forks a grandchild (no MPI) and hangs: the timeout and a signal end
/// the grandchild too, also one that ignores SIGTERM (SIGKILL after the grace period).
#[test]
fn a_forked_grandchild_of_the_engine_does_not_survive() {
    for (what, trap, sig) in [
        ("timeout", "", None),
        ("timeout, SIGTERM ignored", "trap '' TERM;", None),
        ("SIGTERM to nutcracker", "", Some("TERM")),
        ("SIGINT to nutcracker", "trap '' TERM;", Some("INT")),
    ] {
        let f = fake_setup();
        let started = f.tmpdir.join("started");
        fake_lmp(
            &f.bindir,
            &format!(
                "{trap} echo 'LAMMPS (fake)' > log.lammps; ({trap} sleep 300) & touch {}; sleep 300",
                started.display()
            ),
        );
        let mut c = bin();
        c.args([
            "run",
            f.scene.to_str().unwrap(),
            "--engine",
            "lammps",
            "-q",
            "--timeout",
            if sig.is_some() { "60" } else { "1" },
            "--out",
        ])
        .arg(&f.out)
        .env("PATH", &f.bindir)
        .env("TMPDIR", &f.tmpdir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        let child = c.spawn().unwrap();
        wait_for(&started, 10.0);
        assert!(started.exists(), "{what}: the fake engine never started");
        let running = procs_under(&f.tmpdir).len();
        if let Some(s) = sig {
            signal(child.id(), s);
        }
        let t0 = Instant::now();
        let o = wait_or_kill(child, 30.0, what);
        let took = t0.elapsed();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let left = survivors(&f.tmpdir, 0.5);
        kill_all(&left);
        assert!(running >= 2, "{what}: {running} processes while running");
        assert!(left.is_empty(), "{what}: survived: {left:?}");
        let want = if sig.is_some() { 130 } else { 2 };
        assert_eq!(o.status.code(), Some(want), "{what}: {stderr}");
        eprintln!("{what}: ended in {:.2} s", took.as_secs_f64());
    }
}

/// Every file under `dir`, relative to it (recursively).
fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}

/// Issue 18: `--timeout` under `compare` and `cost`, which had none. A fake `lmp` that
/// records its pid and sleeps; `--engines lammps` so that no other DEM engine runs, on
/// the tiny scene (6 disks, 1.2 time units: the EDMD runs beside it take milliseconds).
/// The command must end within a bounded time with exit 2, its first line naming LAMMPS
/// and the timeout, no process of the engine left, and no result or temporary file of
/// the engine's run nor a report in `--out` (complete EDMD runs may stay: they are reused
/// by the next run of the command). Returns the files left under `--out`.
fn engine_timeout_under(cmd: &str, extra: &[&str], run_dir: &str, reports: &[&str]) -> Vec<String> {
    let f = fake_setup();
    let pidfile = f.tmpdir.join("engine.pid");
    fake_lmp(
        &f.bindir,
        &format!(
            "echo 'LAMMPS (fake)' > log.lammps; echo $$ > {}; exec sleep 60",
            pidfile.display()
        ),
    );
    let mut c = fake_command(&f, cmd, &["--engines", "lammps", "--timeout", "1"], extra);
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    let t0 = Instant::now();
    let o = wait_or_kill(c.spawn().unwrap(), 60.0, &format!("{cmd} past --timeout 1"));
    let took = t0.elapsed();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let left = survivors(&f.tmpdir, 0.5);
    kill_all(&left);
    let pid = std::fs::read_to_string(&pidfile)
        .unwrap_or_else(|_| panic!("{cmd}: the fake engine never started: {stderr}"));
    let alive = std::fs::read_to_string(format!("/proc/{}/stat", pid.trim()))
        .ok()
        .filter(|st| {
            st.rfind(')')
                .and_then(|i| st[i + 1..].split_whitespace().next())
                .is_some_and(|s| s != "Z" && s != "X")
        });
    let first = stderr.lines().next().unwrap_or("");
    eprintln!(
        "{cmd}: ended {:.2} s after start: {first}",
        took.as_secs_f64()
    );
    assert_eq!(o.status.code(), Some(2), "{cmd}: {stderr}");
    assert!(!shows_panic(&stderr), "{cmd}: {stderr}");
    assert!(
        // The time printed is the measured one: 1.0 s on a quiet machine, more under load.
        first.contains("LAMMPS") && first.contains("timed out after "),
        "{cmd}: first line names no LAMMPS timeout: {stderr}"
    );
    assert!(left.is_empty(), "{cmd}: survived the timeout: {left:?}");
    assert!(
        alive.is_none(),
        "{cmd}: the engine (pid {}) is alive",
        pid.trim()
    );
    // Ended by the timeout (1 s, SIGTERM at once, a 3 s grace at most), not the sleep.
    assert!(took < Duration::from_secs(30), "{cmd}: took {took:?}");
    let files = files_under(&f.out);
    for file in &files {
        let name = file.rsplit('/').next().unwrap();
        assert!(
            !name.starts_with(".nutcracker-") && !name.ends_with(".tmp"),
            "{cmd}: temporary file {file} left"
        );
        assert!(
            !(file.starts_with(&format!("runs/{run_dir}/")) && name == "summary.json"),
            "{cmd}: the timed-out run has a result: {file}"
        );
        assert!(!reports.contains(&file.as_str()), "{cmd}: wrote {file}");
    }
    files
}

/// `compare` on one job: the DEM run goes first (longest first) and times out; the
/// comparison has failed, so the EDMD runs queued behind it are not started (before,
/// every queued run ran to its end before the timeout was reported).
#[test]
fn compare_ends_an_engine_past_its_timeout() {
    let files = engine_timeout_under(
        "compare",
        &["--jobs", "1"],
        "lammps",
        &[
            "comparison.json",
            "report.html",
            "report.md",
            "comparison-profiles.csv",
        ],
    );
    assert_eq!(
        files,
        ["runs/lammps/scene.toml"],
        "compare ran on past the timeout"
    );
}

/// `cost`: the probe of LAMMPS (its smallest run) times out, so no run of LAMMPS fits
/// the timeout: the study ends there (exit 2) instead of starting every other LAMMPS
/// run only to time it out in turn — 11 more timeouts and the EDMD size runs, 53 s,
/// exit 0, before.
#[test]
fn cost_ends_an_engine_past_its_timeout() {
    let files = engine_timeout_under(
        "cost",
        &[],
        "lammps-probe",
        &["cost.json", "cost.html", "cost.md", "cost.csv"],
    );
    // Nothing ran after the probes (EDMD's first, then LAMMPS').
    assert!(
        files.iter().all(|f| f.starts_with("runs/edmd-probe/")),
        "cost ran on past the LAMMPS probe: {files:?}"
    );
}

/// Issue 18: `--out` naming an existing file or /dev/null failed only after the whole
/// run. Now every command that writes a directory refuses it first, in one line; a
/// newline in the path is escaped rather than splitting that line.
#[test]
fn an_out_that_cannot_be_a_directory_is_refused_before_running() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a file");
    std::fs::write(&file, "keep me").unwrap();
    let newline = tmp.path().join("two\nlines");
    std::fs::write(&newline, "keep me").unwrap();
    let under = file.join("sub");
    let good = root().join("reference/scenes/fig1b.toml");
    let small = root().join("tests/scenes/good/compare-small.toml");
    let sweep = tmp.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "version = 1\nscene = {:?}\n[grid]\n\"species.B.mass\" = [1.0, 2.0]\n",
            good.display()
        ),
    )
    .unwrap();
    for out in [file.as_path(), Path::new("/dev/null"), &newline, &under] {
        let o = out.to_str().unwrap();
        let cmds: Vec<Vec<&str>> = vec![
            vec!["run", good.to_str().unwrap(), "-q", "--out", o],
            vec!["compare", small.to_str().unwrap(), "-q", "--out", o],
            vec!["cost", small.to_str().unwrap(), "-q", "--out", o],
            vec!["sweep", sweep.to_str().unwrap(), "-q", "--out", o],
            vec!["gen", "lammps", good.to_str().unwrap(), "-o", o],
            vec!["reproduce", "--quick", "-q", "--out", o],
        ];
        for args in cmds {
            let t0 = Instant::now();
            let r = nc(&args);
            let msg = r.stderr.trim_end();
            assert_eq!(r.code, Some(2), "{args:?}: {msg}");
            assert_eq!(msg.lines().count(), 1, "{args:?}: {msg}");
            assert!(msg.contains("is not a directory"), "{args:?}: {msg}");
            assert!(t0.elapsed() < Duration::from_secs(5), "{args:?} ran first");
        }
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    let r = nc(&[
        "run",
        good.to_str().unwrap(),
        "--out",
        newline.to_str().unwrap(),
    ]);
    assert!(r.stderr.contains("two\\nlines"), "{}", r.stderr);
}

/// Issue 18: "File exists (os error 17): File exists (os error 17)". An error whose
/// message already embeds its cause printed that cause a second time.
#[test]
fn each_cause_of_an_error_is_printed_once() {
    let good = root().join("reference/scenes/fig1b.toml");
    // /proc accepts no new directories: the deck cannot be written.
    let r = nc(&[
        "gen",
        "lammps",
        good.to_str().unwrap(),
        "-o",
        "/proc/nutcracker-no/deck",
    ]);
    let msg = r.stderr.trim_end();
    assert_eq!(r.code, Some(2), "{msg}");
    assert_eq!(msg.lines().count(), 1, "{msg}");
    assert_eq!(msg.matches("os error").count(), 1, "{msg}");
}

/// Issue 18: SIGKILL during `--dump` (no destructor runs) left a hidden temporary file of
/// the dump in the output directory for ever. The next run there removes temporaries of
/// processes that are gone.
#[test]
fn a_later_run_removes_the_temporaries_of_a_killed_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut c = bin();
    c.args([
        "run",
        root().join("reference/scenes/fig1b.toml").to_str().unwrap(),
        "--set",
        "run.warmup=0",
        "--set",
        "run.sampling=4000",
        "--dump",
        "1",
        "-q",
        "--out",
    ])
    .arg(&out);
    let mut child = c.spawn().unwrap();
    wait_for(&out, 10.0);
    std::thread::sleep(Duration::from_millis(500));
    signal(child.id(), "KILL");
    child.wait().unwrap();
    let temps = |d: &Path| -> Vec<String> {
        leftovers(d)
            .into_iter()
            .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
            .collect()
    };
    assert_eq!(temps(&out).len(), 1, "{:?}", leftovers(&out));
    let o = nc(&[
        "run",
        root()
            .join("tests/scenes/good/compare-small.toml")
            .to_str()
            .unwrap(),
        "--set",
        "run.warmup=0",
        "--set",
        "run.sampling=10",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(temps(&out).is_empty(), "left {:?}", leftovers(&out));
    assert!(out.join("summary.json").exists());
}

/// Every argument and subcommand says what it is; engines and queues list their values.
#[test]
fn every_argument_of_every_subcommand_has_help() {
    use clap::CommandFactory;
    fn walk(c: &clap::Command, path: &str, missing: &mut Vec<String>) {
        for a in c.get_arguments().filter(|a| !a.is_hide_set()) {
            if a.get_help().is_none() && a.get_long_help().is_none() {
                missing.push(format!("{path} {}", a.get_id()));
            }
        }
        for s in c.get_subcommands().filter(|s| s.get_name() != "help") {
            let p = format!("{path} {}", s.get_name());
            if s.get_about().is_none() {
                missing.push(format!("{p} (about)"));
            }
            walk(s, &p, missing);
        }
    }
    let mut cmd = bin_main::Cli::command();
    cmd.build();
    let mut missing = Vec::new();
    walk(&cmd, "nutcracker", &mut missing);
    assert!(missing.is_empty(), "no help text: {missing:?}");
    let run = cmd.find_subcommand("run").unwrap();
    for (arg, want) in [("engine", "liggghts"), ("queue", "heap")] {
        let a = run.get_arguments().find(|a| a.get_id() == arg).unwrap();
        let names: Vec<String> = a
            .get_possible_values()
            .iter()
            .map(|v| v.get_name().to_string())
            .collect();
        assert!(names.iter().any(|n| n == want), "{arg}: {names:?}");
    }
    // Help shows examples and the sentinels; reproduce names what it writes.
    let help = nc(&["run", "--help"]).stdout;
    assert!(
        help.contains("Examples:") && help.contains("0 = no dump"),
        "{help}"
    );
    let help = nc(&["run", "-h"]).stdout;
    assert!(
        help.contains("[possible values: edmd, lammps, liggghts]"),
        "{help}"
    );
    let help = nc(&["reproduce", "--help"]).stdout;
    for f in [
        "report.md",
        "report.html",
        "claims.json",
        "figures",
        "sweeps",
    ] {
        assert!(help.contains(f), "reproduce --help lacks {f}: {help}");
    }
    assert!(nc(&["cost", "--help"])
        .stdout
        .contains("--budget <SECONDS>"));
}

#[test]
fn completions_man_page_and_version() {
    let o = nc(&["completions", "bash"]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(
        o.stdout.contains("_nutcracker()"),
        "{}",
        &o.stdout[..o.stdout.len().min(500)]
    );
    for sub in ["run", "compare", "sweep", "reproduce", "completions", "man"] {
        assert!(o.stdout.contains(sub), "completion lacks {sub}");
    }
    let o = nc(&["man"]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(
        o.stdout.starts_with(".ie") || o.stdout.contains(".TH nutcracker"),
        "{}",
        o.stdout
    );
    for sub in ["run", "compare", "sweep", "reproduce", "gather", "cost"] {
        assert!(o.stdout.contains(sub), "man page lacks {sub}");
    }
    let tmp = tempfile::tempdir().unwrap();
    let o = nc(&["man", "--dir", tmp.path().to_str().unwrap()]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    for page in ["nutcracker.1", "nutcracker-run.1", "nutcracker-reproduce.1"] {
        let t = std::fs::read_to_string(tmp.path().join(page)).unwrap();
        assert!(t.contains(".TH"), "{page}");
    }
    let v = nc(&["--version"]).stdout;
    assert!(
        v.contains(env!("CARGO_PKG_VERSION")) && v.contains("(commit "),
        "{v}"
    );
    assert!(v.contains("target-cpu "), "{v}");
}

/// `profiles.csv` is one header line and numbers: Rust's csv reader and Python's `csv`
/// module with default options load it; empty bins are NaN, never a false 0.
#[test]
fn profiles_csv_loads_with_plain_readers_and_empty_bins_are_nan() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("reference/scenes/fig1a.toml");
    let o = nc(&[
        "run",
        scene.to_str().unwrap(),
        "-q",
        "--set",
        "run.warmup=20",
        "--set",
        "run.sampling=40",
        "--set",
        "run.blocks=4",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    let path = tmp.path().join("profiles.csv");
    let mut r = csv::Reader::from_path(&path).unwrap();
    let head = r.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let (nb, tb, tbe) = (
        col("n_B [1/sigma_A^2]"),
        col("T_B [m_A (A omega)^2]"),
        col("T_B_err [m_A (A omega)^2]"),
    );
    let mut empty = 0;
    for rec in r.records() {
        let v: Vec<f64> = rec.unwrap().iter().map(|x| x.parse().unwrap()).collect();
        assert!(v[tb] != 0.0, "a temperature of exactly 0: {v:?}");
        if v[nb] == 0.0 {
            empty += 1;
            assert!(v[tb].is_nan() && v[tbe].is_nan(), "{v:?}");
        }
    }
    assert!(empty > 0, "the scene should leave B's top bins empty");
    let Ok(py) = which::which("python3") else {
        eprintln!("python3 not found: Python csv check skipped");
        return;
    };
    let script = r#"
import csv, math, sys
rows = list(csv.reader(open(sys.argv[1], newline="")))
head, body = rows[0], rows[1:]
vals = [[float(x) for x in r] for r in body]
assert all(len(r) == len(head) for r in vals)
n, t = head.index("n_B [1/sigma_A^2]"), head.index("T_B [m_A (A omega)^2]")
empty = [r for r in vals if r[n] == 0.0]
assert empty and all(math.isnan(r[t]) for r in empty), empty
print(len(vals), len(empty))
"#;
    let o = Command::new(py)
        .args(["-c", script, path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
