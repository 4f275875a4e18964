//! Running a deck through the real engine: find the executable, run it in a fresh
//! directory with its log kept, report progress from the thermo lines, kill it on a
//! timeout, and parse the dump into [`Frame`]s. A result is returned only for a complete,
//! consistent run; every failure names the engine, the log and its last lines.

use super::deck::DeckParams;
use super::deckgen::{generate_with_state, write_deck, Deck, GenOptions};
use super::group::Group;
use super::{Engine, EngineError, LogTail, DUMP, INPUT, LOG};
use crate::base::Frame;
use crate::scene::init::initial_state;
use crate::scene::Scene;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Name of the captured screen output (stdout and stderr) of a run.
pub const SCREEN: &str = "screen.txt";

/// Progress of a running engine, from its thermo output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub engine: Engine,
    pub step: u64,
    pub total_steps: u64,
}

pub struct RunOptions<'a> {
    /// Kill the engine after this long.
    pub timeout: Duration,
    /// Executable to use instead of the env var / PATH lookup.
    pub binary: Option<PathBuf>,
    /// Run here (created if needed) instead of a fresh temporary directory; kept.
    pub workdir: Option<PathBuf>,
    /// Keep the temporary directory after a successful run (it is always kept after a
    /// failure, so that the log named in the error exists).
    pub keep: bool,
    pub gen: GenOptions,
    /// Called with each thermo line's step.
    pub progress: Option<&'a mut dyn FnMut(Progress)>,
    /// Run the engine as `mpirun -np N` (LAMMPS decomposes the box over the ranks); 1 =
    /// one serial process.
    pub mpi_ranks: u32,
    /// Between SIGTERM and SIGKILL when the engine's session is ended.
    pub grace: Duration,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        RunOptions {
            timeout: Duration::from_secs(3600),
            binary: None,
            workdir: None,
            keep: false,
            gen: GenOptions::default(),
            progress: None,
            mpi_ranks: 1,
            grace: super::group::GRACE,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunMeta {
    pub engine: Engine,
    /// First line of the log, e.g. `LAMMPS (29 Sep 2021 - Update 2)`.
    pub engine_version: String,
    pub binary: PathBuf,
    pub wall_seconds: f64,
    pub steps: u64,
    pub params: DeckParams,
    /// MPI ranks the engine ran on (1 = serial).
    pub mpi_ranks: u32,
    /// The run directory, when it was kept.
    pub dir: Option<PathBuf>,
    /// Mean elastic energy in contacts over the frames, as a fraction of the kinetic
    /// energy, per species (filled by [`run_with_state`]; empty from [`run_deck`]).
    pub stored_fraction: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct RunResult {
    /// Sampled frames: z is the scene-frame height (the engines' y), species = type − 1,
    /// disks in the order of the initial state, t = step · dt.
    pub frames: Vec<Frame>,
    pub meta: RunMeta,
}

/// Locate an engine's executable: `explicit`, else the env var (`NUTCRACKER_LMP`,
/// `NUTCRACKER_LIGGGHTS`), else `lmp` / `liggghts` on PATH.
pub fn find_binary(engine: Engine, explicit: Option<&Path>) -> Result<PathBuf, EngineError> {
    let missing = |binary: String| EngineError::MissingBinary {
        engine,
        binary,
        env_var: engine.env_var(),
    };
    let wanted: PathBuf = match explicit {
        Some(p) => p.to_path_buf(),
        None => match std::env::var_os(engine.env_var()) {
            Some(v) if !v.is_empty() => PathBuf::from(v),
            _ => PathBuf::from(engine.binary()),
        },
    };
    which::which(&wanted).map_err(|_| missing(wanted.display().to_string()))
}

/// Run a scene from its initial state.
pub fn run(engine: Engine, scene: &Scene, opts: RunOptions) -> Result<RunResult, EngineError> {
    run_with_state(engine, scene, &initial_state(scene), opts)
}

/// Run a scene from `state`.
pub fn run_with_state(
    engine: Engine,
    scene: &Scene,
    state: &Frame,
    opts: RunOptions,
) -> Result<RunResult, EngineError> {
    let deck = generate_with_state(engine, scene, state, &opts.gen)?;
    let mut res = run_deck(&deck, opts)?;
    res.meta.stored_fraction = super::stored::add_stored_energy(&mut res.frames, scene);
    Ok(res)
}

/// Last `n` lines of a file ("" if unreadable).
fn last_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// The log and its last lines; the screen output when the log is empty (an abort can
/// leave the log's buffer unwritten).
fn log_tail(dir: &Path) -> LogTail {
    let log = dir.join(LOG);
    let tail = last_lines(&log, 10);
    if tail.trim().is_empty() {
        let screen = dir.join(SCREEN);
        return LogTail {
            tail: last_lines(&screen, 10),
            path: screen,
        };
    }
    LogTail { path: log, tail }
}

/// Steps of the thermo lines in `text`: lines after a header starting with `Step`, up to
/// a `Loop time` line, whose first field is an integer.
pub fn thermo_steps(text: &str) -> Vec<u64> {
    let mut out = Vec::new();
    let mut inside = false;
    for l in text.lines() {
        let first = l.split_whitespace().next().unwrap_or("");
        if first == "Step" {
            inside = true;
        } else if first == "Loop" {
            inside = false;
        } else if inside {
            if let Ok(s) = first.parse::<u64>() {
                out.push(s);
            }
        }
    }
    out
}

/// Run a generated deck.
pub fn run_deck(deck: &Deck, mut opts: RunOptions) -> Result<RunResult, EngineError> {
    let engine = deck.engine;
    let binary = find_binary(engine, opts.binary.as_deref())?;
    let (dir, temp) = match &opts.workdir {
        Some(d) => (d.clone(), false),
        None => {
            let t = tempfile::Builder::new()
                .prefix(&format!("nutcracker-{}-", engine.name()))
                .tempdir()
                .map_err(io(&std::env::temp_dir()))?;
            (t.keep(), true)
        }
    };
    write_deck(deck, &dir)?;
    let screen_path = dir.join(SCREEN);
    let mut cmd = engine_command(engine, &binary, opts.mpi_ranks, &dir, &screen_path)?;
    let start = Instant::now();
    let mut group = Group::new(cmd.spawn().map_err(io(&binary))?);
    let total = deck.params.total_steps;
    let (status, reported) = wait_engine(
        &mut group, &mut opts, engine, &binary, total, &dir, temp, start,
    )?;
    // Helpers the engine left behind go with it.
    group.end(opts.grace);
    if crate::interrupt::requested() {
        if temp {
            let _ = std::fs::remove_dir_all(&dir);
        }
        return Err(EngineError::Interrupted { engine });
    }
    let wall_seconds = start.elapsed().as_secs_f64();
    let log_path = dir.join(LOG);
    let log_text = std::fs::read_to_string(&log_path).unwrap_or_default();
    let screen_text = std::fs::read_to_string(&screen_path).unwrap_or_default();
    if !status.success() {
        return Err(exit_error(
            engine,
            deck,
            &dir,
            status,
            &log_text,
            &screen_text,
        ));
    }
    if let Some(cb) = opts.progress.as_mut() {
        for &step in &thermo_steps(&log_text)[reported.min(thermo_steps(&log_text).len())..] {
            cb(Progress {
                engine,
                step,
                total_steps: total,
            });
        }
    }
    let engine_version = check_log(engine, &log_text, total, &dir)?;
    let frames = read_frames(engine, deck, &dir)?;
    let kept = if temp && !opts.keep {
        let _ = std::fs::remove_dir_all(&dir);
        None
    } else {
        Some(dir)
    };
    Ok(RunResult {
        frames,
        meta: RunMeta {
            engine,
            engine_version,
            binary,
            wall_seconds,
            steps: total,
            params: deck.params.clone(),
            mpi_ranks: opts.mpi_ranks.max(1),
            dir: kept,
            stored_fraction: Vec::new(),
        },
    })
}

/// An I/O error at `path`, for `map_err`.
fn io(path: &Path) -> impl FnOnce(std::io::Error) -> EngineError {
    let path = path.to_path_buf();
    move |source| EngineError::Io { path, source }
}

/// The engine's command: unbuffered, under mpirun for several ranks, in `dir`, its
/// screen output into `screen_path`, in a session of its own.
fn engine_command(
    engine: Engine,
    binary: &Path,
    mpi_ranks: u32,
    dir: &Path,
    screen_path: &Path,
) -> Result<Command, EngineError> {
    let screen = std::fs::File::create(screen_path).map_err(io(screen_path))?;
    let screen2 = screen.try_clone().map_err(io(screen_path))?;
    let mpirun = if mpi_ranks > 1 {
        Some(
            which::which("mpirun").map_err(|_| EngineError::MissingBinary {
                engine,
                binary: "mpirun".into(),
                env_var: "PATH",
            })?,
        )
    } else {
        None
    };
    // Unbuffered screen output, so that an abort still shows its message; then mpirun
    // when asked; then the engine.
    let mut argv: Vec<std::ffi::OsString> = Vec::new();
    if let Ok(sb) = which::which("stdbuf") {
        argv.extend([sb.into_os_string(), "-o0".into(), "-e0".into()]);
    }
    if let Some(m) = &mpirun {
        argv.extend([
            m.clone().into_os_string(),
            "-np".into(),
            mpi_ranks.to_string().into(),
        ]);
    }
    argv.push(binary.as_os_str().to_os_string());
    let mut cmd = Command::new(&argv[0]);
    cmd.args(&argv[1..]);
    if mpirun.is_some() {
        // Open MPI refuses root and more ranks than cores unless told; these variables
        // are Open MPI's own and ignored by other MPIs.
        cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .env("OMPI_MCA_rmaps_base_oversubscribe", "1");
    }
    cmd.args(["-in", INPUT, "-log", LOG])
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::from(screen))
        .stderr(Stdio::from(screen2));
    // Its own session, so that the whole engine (mpirun and its ranks, or any process
    // the engine forks) can be ended together; see [`super::group`].
    super::group::own_session(&mut cmd);
    Ok(cmd)
}

/// Waits for the engine, reporting thermo steps as they appear; ends it on an interrupt
/// (removing a temporary `dir`) or at the timeout. Returns its exit status and how many
/// steps were reported.
fn wait_engine(
    group: &mut Group,
    opts: &mut RunOptions,
    engine: Engine,
    binary: &Path,
    total: u64,
    dir: &Path,
    temp: bool,
    start: Instant,
) -> Result<(std::process::ExitStatus, usize), EngineError> {
    let screen_path = dir.join(SCREEN);
    let mut reported = 0usize;
    let mut polls = 0u64;
    let status = loop {
        if let Some(st) = group.child().try_wait().map_err(io(binary))? {
            break st;
        }
        if crate::interrupt::requested() {
            group.end(opts.grace);
            // Nothing of an interrupted run is worth keeping, unless the caller chose the
            // directory.
            if temp {
                let _ = std::fs::remove_dir_all(dir);
            }
            return Err(EngineError::Interrupted { engine });
        }
        if start.elapsed() > opts.timeout {
            group.end(opts.grace);
            return Err(EngineError::Timeout {
                engine,
                seconds: start.elapsed().as_secs_f64(),
                log: log_tail(dir),
            });
        }
        if let Some(cb) = opts.progress.as_mut() {
            let text = std::fs::read_to_string(&screen_path).unwrap_or_default();
            let steps = thermo_steps(&text);
            for &step in &steps[reported.min(steps.len())..] {
                cb(Progress {
                    engine,
                    step,
                    total_steps: total,
                });
            }
            reported = steps.len();
        }
        // Once a second: /proc is read for it, and it only serves the second-signal path.
        polls += 1;
        if polls % 20 == 1 {
            group.refresh();
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Ok((status, reported))
}

/// The error of an engine that exited with a failure: lost atoms when its log says so.
fn exit_error(
    engine: Engine,
    deck: &Deck,
    dir: &Path,
    status: std::process::ExitStatus,
    log_text: &str,
    screen_text: &str,
) -> EngineError {
    let lost = |text: &str| {
        text.lines()
            .find(|l| l.contains("Lost atoms"))
            .map(str::to_string)
    };
    if let Some(line) = lost(log_text).or_else(|| lost(screen_text)) {
        // "ERROR: Lost atoms: original N current M"
        let nums: Vec<usize> = line
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        return EngineError::LostAtoms {
            engine,
            step: thermo_steps(log_text).last().copied().unwrap_or(0),
            expected: deck.n_atoms,
            found: nums.get(1).copied().unwrap_or(0),
            log: log_tail(dir),
        };
    }
    EngineError::Exit {
        engine,
        status: status.to_string(),
        log: log_tail(dir),
    }
}

/// A finished engine's log: it names the engine, holds no error, reaches the last step
/// and has no NaN in its thermo output. Returns the engine's version line.
fn check_log(
    engine: Engine,
    log_text: &str,
    total: u64,
    dir: &Path,
) -> Result<String, EngineError> {
    let unexpected = |detail: String| EngineError::UnexpectedLog {
        engine,
        detail,
        log: log_tail(dir),
    };
    let engine_version = log_text.lines().next().unwrap_or("").trim().to_string();
    let want = match engine {
        Engine::Lammps => "LAMMPS",
        Engine::Liggghts => "LIGGGHTS",
    };
    if !engine_version.starts_with(want) {
        return Err(unexpected(format!(
            "first line `{engine_version}` does not name {want}"
        )));
    }
    if let Some(l) = log_text.lines().find(|l| l.starts_with("ERROR")) {
        return Err(unexpected(format!("exit status 0 but the log has `{l}`")));
    }
    let steps = thermo_steps(&log_text);
    match steps.last() {
        Some(&s) if s == total => {}
        other => {
            return Err(unexpected(format!(
                "the last thermo step is {other:?}, expected {total}"
            )))
        }
    }
    if log_text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("Step"))
        .any(|l| {
            l.split_whitespace()
                .any(|t| t.eq_ignore_ascii_case("nan") || t.eq_ignore_ascii_case("-nan"))
        })
    {
        return Err(EngineError::NaN {
            engine,
            detail: "thermo output".into(),
            log: log_tail(dir),
        });
    }
    Ok(engine_version)
}

/// The frames of the run's dump, with the dump's problems as engine errors.
fn read_frames(engine: Engine, deck: &Deck, dir: &Path) -> Result<Vec<Frame>, EngineError> {
    let dump_path = dir.join(DUMP);
    let dump_text = std::fs::read_to_string(&dump_path).map_err(io(&dump_path))?;
    frames_from_dump(&dump_text, deck).map_err(|e| match e {
        DumpProblem::Lost { step, found } => EngineError::LostAtoms {
            engine,
            step,
            expected: deck.n_atoms,
            found,
            log: log_tail(dir),
        },
        DumpProblem::NaN(detail) => EngineError::NaN {
            engine,
            detail,
            log: log_tail(dir),
        },
        DumpProblem::Truncated(detail) => EngineError::TruncatedDump {
            engine,
            dump: dump_path.clone(),
            detail,
            log: log_tail(dir),
        },
    })
}

/// What can be wrong with a dump.
#[derive(Debug, PartialEq)]
pub enum DumpProblem {
    Lost { step: u64, found: usize },
    NaN(String),
    Truncated(String),
}

/// One snapshot of a `dump custom` file.
#[derive(Debug, Clone, PartialEq)]
pub struct DumpFrame {
    pub step: u64,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// Minimal reader of `dump custom` text: 9 header lines (`ITEM: TIMESTEP`, the step,
/// `ITEM: NUMBER OF ATOMS`, the count, `ITEM: BOX BOUNDS ...` and three bound lines,
/// `ITEM: ATOMS col...`) then one row per atom. Fails on a short frame or an unparsable
/// field; NaN values are kept (parsed as NaN) for the caller to judge.
pub fn read_dump(text: &str) -> Result<Vec<DumpFrame>, DumpProblem> {
    let t = |s: String| DumpProblem::Truncated(s);
    let mut lines = text.lines();
    let mut frames = Vec::new();
    while let Some(l) = lines.next() {
        if l.trim().is_empty() {
            continue;
        }
        if l.trim() != "ITEM: TIMESTEP" {
            return Err(t(format!("expected `ITEM: TIMESTEP`, found `{l}`")));
        }
        let mut next = |what: &str| {
            lines
                .next()
                .ok_or_else(|| t(format!("ends inside a frame header (at {what})")))
        };
        let step: u64 = next("the step")?
            .trim()
            .parse()
            .map_err(|_| t("bad timestep".into()))?;
        next("NUMBER OF ATOMS")?;
        let n: usize = next("the atom count")?
            .trim()
            .parse()
            .map_err(|_| t("bad atom count".into()))?;
        for _ in 0..4 {
            next("BOX BOUNDS")?;
        }
        let head = next("ITEM: ATOMS")?;
        let columns: Vec<String> = head
            .strip_prefix("ITEM: ATOMS")
            .ok_or_else(|| t(format!("expected `ITEM: ATOMS`, found `{head}`")))?
            .split_whitespace()
            .map(str::to_string)
            .collect();
        // The count comes from the file: a corrupt one must not size the allocation.
        let mut rows = Vec::with_capacity(n.min(1 << 20));
        for k in 0..n {
            let row = lines
                .next()
                .ok_or_else(|| t(format!("frame at step {step} ends after {k} of {n} atoms")))?;
            let vals: Result<Vec<f64>, _> = row.split_whitespace().map(|v| v.parse()).collect();
            let vals = vals.map_err(|_| t(format!("unparsable row `{row}` at step {step}")))?;
            if vals.len() != columns.len() {
                return Err(t(format!(
                    "row `{row}` at step {step} has {} fields, expected {}",
                    vals.len(),
                    columns.len()
                )));
            }
            rows.push(vals);
        }
        frames.push(DumpFrame {
            step,
            columns,
            rows,
        });
    }
    Ok(frames)
}

/// Parse a run's dump into scene-frame [`Frame`]s and check it against the deck: the
/// expected number of frames at the expected steps, every atom present, nothing NaN.
pub fn frames_from_dump(text: &str, deck: &Deck) -> Result<Vec<Frame>, DumpProblem> {
    let p = &deck.params;
    let raw = read_dump(text)?;
    if raw.len() != p.n_frames {
        return Err(DumpProblem::Truncated(format!(
            "{} frames, expected {}",
            raw.len(),
            p.n_frames
        )));
    }
    let mut out = Vec::with_capacity(raw.len());
    for (k, f) in raw.iter().enumerate() {
        let step = p.warmup_steps + k as u64 * p.interval_steps;
        if f.step != step {
            return Err(DumpProblem::Truncated(format!(
                "frame {k} is at step {}, expected {step}",
                f.step
            )));
        }
        if f.rows.len() != deck.n_atoms {
            return Err(DumpProblem::Lost {
                step,
                found: f.rows.len(),
            });
        }
        let col = |name: &str| {
            f.columns
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| DumpProblem::Truncated(format!("no column `{name}`")))
        };
        let (ci, ct, cx, cy, cvx, cvy) = (
            col("id")?,
            col("type")?,
            col("x")?,
            col("y")?,
            col("vx")?,
            col("vy")?,
        );
        let mut fr = Frame {
            t: step as f64 * p.dt,
            ..Frame::default()
        };
        for (a, r) in f.rows.iter().enumerate() {
            if r.iter().any(|v| v.is_nan()) {
                return Err(DumpProblem::NaN(format!(
                    "dump at step {step}, atom {}",
                    r[ci]
                )));
            }
            if r[ci] != (a + 1) as f64 {
                return Err(DumpProblem::Truncated(format!(
                    "frame at step {step}: row {a} has id {}, expected {} (sorted ids)",
                    r[ci],
                    a + 1
                )));
            }
            // Types are 1..=N_species; anything else is an error, not a species mod 256.
            let ty = r[ct];
            if !(ty >= 1.0 && ty <= deck.n_species as f64 && ty.fract() == 0.0) {
                return Err(DumpProblem::Truncated(format!(
                    "frame at step {step}: atom {} has type {ty}, expected 1 to {}",
                    r[ci], deck.n_species
                )));
            }
            fr.species.push((ty as usize - 1) as u8);
            // Atoms are remapped into the box only at re-neighbouring: wrap x.
            fr.x.push(r[cx].rem_euclid(deck.width));
            fr.z.push(r[cy]);
            fr.vx.push(r[cvx]);
            fr.vz.push(r[cvy]);
        }
        out.push(fr);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::super::*;
    use super::*;

    const DUMP2: &str = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp fm pp\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y vx vy\n1 1 0.5 1 2 3\n2 2 0.25 2 4 5\n";

    #[test]
    fn reads_a_dump() {
        let f = read_dump(&format!(
            "{DUMP2}{}",
            DUMP2.replace("\n0\nITEM: N", "\n10\nITEM: N")
        ))
        .unwrap();
        assert_eq!(f.len(), 2);
        assert_eq!(f[1].step, 10);
        assert_eq!(f[0].columns, ["id", "type", "x", "y", "vx", "vy"]);
        assert_eq!(f[0].rows[1], vec![2.0, 2.0, 0.25, 2.0, 4.0, 5.0]);
        let cut = &DUMP2[..DUMP2.len() - 14];
        assert!(matches!(read_dump(cut), Err(DumpProblem::Truncated(_))));
    }

    #[test]
    fn parses_thermo_steps() {
        let log = "x\n   Step Atoms KinEng\n 0 2 0.5\n 100 2 0.5\nLoop time of 1\nStep Atoms\n 100 2 1\n 200 2 nan\n";
        assert_eq!(thermo_steps(log), vec![0, 100, 100, 200]);
    }

    #[test]
    fn missing_binary_says_how_to_install() {
        let e = find_binary(Engine::Lammps, Some(Path::new("/nonexistent/lmp-nope"))).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("apt-get install -y lammps liggghts") && m.contains("NUTCRACKER_LMP"),
            "{m}"
        );
    }

    fn fake_engine(dir: &Path, body: &str) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join("fake-engine");
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
        p
    }

    fn run_fake(body: &str, timeout: f64) -> EngineError {
        let s = scene(MIX);
        let bin = tempfile::tempdir().unwrap();
        let work = tempfile::tempdir().unwrap();
        let opts = RunOptions {
            binary: Some(fake_engine(bin.path(), body)),
            workdir: Some(work.path().join("run")),
            timeout: Duration::from_secs_f64(timeout),
            ..RunOptions::default()
        };
        run(Engine::Lammps, &s, opts).unwrap_err()
    }

    #[test]
    fn fake_engine_failures() {
        let e = run_fake(
            "echo 'LAMMPS (fake)' > log.lammps; echo 'ERROR: boom' >> log.lammps; exit 3",
            10.0,
        );
        assert!(matches!(e, EngineError::Exit { .. }), "{e}");
        let m = e.to_string();
        assert!(
            m.contains("LAMMPS") && m.contains("log.lammps") && m.contains("ERROR: boom"),
            "{m}"
        );

        let e = run_fake("echo started; sleep 30", 0.5);
        assert!(matches!(e, EngineError::Timeout { .. }), "{e}");
        assert!(e.to_string().contains("started"), "{e}");

        let e = run_fake("echo 'LAMMPS (fake)' > log.lammps; echo 'ERROR: Lost atoms: original 24 current 23' >> log.lammps; exit 1", 10.0);
        assert!(
            matches!(
                e,
                EngineError::LostAtoms {
                    found: 23,
                    expected: 24,
                    ..
                }
            ),
            "{e}"
        );

        let e = run_fake("echo 'something else' > log.lammps", 10.0);
        assert!(matches!(e, EngineError::UnexpectedLog { .. }), "{e}");
    }

    #[test]
    fn fake_engine_bad_dumps() {
        let s = scene(MIX);
        let d = generate(Engine::Lammps, &s, &GenOptions::default()).unwrap();
        let p = &d.params;
        let frame = |step: u64, n: usize, nan: bool| {
            let mut f = format!("ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp fm pp\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y vx vy\n");
            for a in 0..n {
                let v = if nan && a == 1 { "nan" } else { "0.5" };
                f.push_str(&format!("{} 1 1 1 {v} 0\n", a + 1));
            }
            f
        };
        let good: String = (0..p.n_frames)
            .map(|k| {
                frame(
                    p.warmup_steps + k as u64 * p.interval_steps,
                    d.n_atoms,
                    false,
                )
            })
            .collect();
        let fr = frames_from_dump(&good, &d).unwrap();
        assert_eq!(fr.len(), p.n_frames);
        assert!((fr[0].t - s.run.warmup).abs() < 1e-9);
        assert_eq!(fr[0].len(), d.n_atoms);

        let short: String = good
            .lines()
            .take(good.lines().count() - 3)
            .map(|l| format!("{l}\n"))
            .collect();
        assert!(matches!(
            frames_from_dump(&short, &d),
            Err(DumpProblem::Truncated(_))
        ));
        let mut lost = good.clone();
        lost.push_str(""); // same frames, but one with an atom missing:
        let lost = lost.replacen(
            &frame(p.warmup_steps, d.n_atoms, false),
            &frame(p.warmup_steps, d.n_atoms - 1, false),
            1,
        );
        assert!(matches!(
            frames_from_dump(&lost, &d),
            Err(DumpProblem::Lost { .. })
        ));
        let nan = good.replacen(
            &frame(p.warmup_steps, d.n_atoms, false),
            &frame(p.warmup_steps, d.n_atoms, true),
            1,
        );
        assert!(matches!(
            frames_from_dump(&nan, &d),
            Err(DumpProblem::NaN(_))
        ));
        // Issue 18: atom type 257 was read as species 0 (mod 256); any type outside
        // 1..=N_species is refused, as is a fractional one.
        let first = frame(p.warmup_steps, d.n_atoms, false);
        for ty in ["257", "0", "3", "1.5"] {
            let bad = first.replacen("\n1 1 1 1 ", &format!("\n1 {ty} 1 1 "), 1);
            assert_ne!(bad, first);
            match frames_from_dump(&good.replacen(&first, &bad, 1), &d) {
                Err(DumpProblem::Truncated(m)) => assert!(m.contains("type"), "{m}"),
                other => panic!("type {ty}: {other:?}"),
            }
        }

        // Through a fake engine: a complete log but a dump one frame short.
        let bin = tempfile::tempdir().unwrap();
        let work = tempfile::tempdir().unwrap();
        let dumpfile = work.path().join("expected.dump");
        std::fs::write(&dumpfile, &short).unwrap();
        let body = format!(
            "printf 'LAMMPS (fake)\\nStep Atoms KinEng\\n{} 24 1\\nLoop time\\n' > log.lammps; cp {} dump.nutcracker",
            p.total_steps,
            dumpfile.display()
        );
        let opts = RunOptions {
            binary: Some(fake_engine(bin.path(), &body)),
            workdir: Some(work.path().join("run")),
            ..RunOptions::default()
        };
        let e = run_deck(&d, opts).unwrap_err();
        assert!(matches!(e, EngineError::TruncatedDump { .. }), "{e}");
        assert!(e.to_string().contains("dump.nutcracker"), "{e}");
    }
}
