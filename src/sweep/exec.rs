//! Running a sweep: points in parallel (rayon), each into `DIR/points/<id>/` with
//! `summary.json` written last as its completion marker; finished points whose stored
//! scene hash matches are skipped, so an interrupted sweep resumes where it stopped.
//! Also the Slurm array script, `gather`, and `points.csv`.

use super::manifest::{Manifest, PointRecord};
use super::spec::{Point, Sweep, SweepError};
use super::{verdict, Verdict};
use crate::base::io::atomic_write;
use crate::observe::record::{finite, RunDir, RunSummary, SUMMARY};
use crate::observe::stats::Estimate;
use crate::run;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

pub const POINTS_CSV: &str = "points.csv";
pub const SLURM: &str = "sweep.slurm";

#[derive(Default, Clone)]
pub struct SweepOptions {
    /// Worker threads (0 = all cores).
    pub jobs: usize,
    /// Run only this point index (a Slurm array task); no points.csv is written.
    pub point: Option<usize>,
    /// Start at most this many points in this invocation, then stop as if interrupted
    /// (lets tests interrupt a sweep deterministically).
    pub max_points: Option<usize>,
    pub progress: bool,
    /// Set by a signal handler: start no new point.
    pub stop: Option<Arc<AtomicBool>>,
    /// DEM engine timeout per point (overrides the sweep file's `dem_timeout`).
    pub timeout: Option<std::time::Duration>,
}

#[derive(Debug, Clone)]
pub struct SweepOutcome {
    pub total: usize,
    /// Points already finished before this invocation (not recomputed).
    pub skipped: usize,
    /// Points run to completion by this invocation.
    pub ran: Vec<String>,
    /// Points without a valid result after this invocation.
    pub missing: Vec<String>,
    pub interrupted: bool,
    pub wall_seconds: f64,
}

/// One point's row of `points.csv`.
#[derive(Debug, Clone)]
pub struct PointResult {
    pub id: String,
    pub keys: Vec<(String, toml::Value)>,
    pub seed: u64,
    pub z: Vec<Estimate>,
    pub ratio: Option<Estimate>,
    pub delta: Option<Estimate>,
    pub verdict: Option<Verdict>,
    pub wall_seconds: f64,
    pub dir: PathBuf,
    /// Some(true/false) when the point ran with `run.equilibrate = "auto"`: whether every
    /// replica reached its steady state within `run.max_warmup`; None with a fixed
    /// warm-up (stationarity not measured).
    pub stationary: Option<bool>,
    /// Warm-up actually used (the auto warm-up's, the longest over the replicas).
    pub warmup_used: Option<f64>,
    /// Independent replicas behind the point's numbers.
    pub replicas: usize,
}

impl PointResult {
    pub fn num(&self, key: &str) -> Option<f64> {
        self.keys
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    }
}

/// Register SIGINT/SIGTERM: the first sets the returned flag (no new points start);
/// a second one exits at once with code 130, leaving running points without results.
pub fn install_signal_handlers() -> Result<Arc<AtomicBool>, SweepError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let e = |e: std::io::Error| SweepError::Failed(format!("signal handler: {e}"));
        // Registered first, so it sees the flag still false on the first signal.
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag)).map_err(e)?;
        signal_hook::flag::register(sig, Arc::clone(&flag)).map_err(e)?;
    }
    Ok(flag)
}

fn point_dir(out: &Path, id: &str) -> PathBuf {
    out.join("points").join(id)
}

/// The stored summary of a point if it is complete and was made from the same scene by
/// the same engine.
pub fn finished(sweep: &Sweep, out: &Path, p: &Point) -> Option<RunSummary> {
    let s = RunDir::new(point_dir(out, &p.id)).complete()?;
    (s.made_by(sweep.engine.id(), p.scene.run_hash(sweep.engine.id()))
        && s.replica_count() >= sweep.point_replicas)
        .then_some(s)
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::Output {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

/// A point's DEM timeout: `--timeout`, else the sweep's `dem_timeout`, else 6 h.
pub fn point_timeout(sweep: &Sweep, opts: &SweepOptions) -> std::time::Duration {
    opts.timeout
        .or_else(|| sweep.dem_timeout.map(std::time::Duration::from_secs_f64))
        .unwrap_or(run::Options::default().timeout)
}

fn run_point(sweep: &Sweep, out: &Path, p: &Point, opts: &SweepOptions) -> Result<f64, SweepError> {
    let dir = point_dir(out, &p.id);
    std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
    // A stale result (other scene hash) must not pass for complete if this run dies.
    RunDir::new(&dir)
        .forget()
        .map_err(|e| io_err(&dir.join(SUMMARY), e))?;
    PointRecord::of(p).write(&dir)?;
    let opts = run::Options {
        mpi_ranks: sweep.mpi_ranks,
        timeout: point_timeout(sweep, opts),
        ..Default::default()
    };
    // Replicas run one after another inside the point: the sweep's pool already holds
    // one point per core.
    let s = run::run_replicas_to_dir(&p.scene, sweep.engine, &dir, opts, sweep.point_replicas, 1)
        .map_err(|e| SweepError::Failed(format!("point {} ({}): {e}", p.id, p.label())))?;
    Ok(s.wall_seconds)
}

fn progress_bar(total: u64, on: bool, name: &str) -> indicatif::ProgressBar {
    if !on {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(total);
    pb.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{name} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} points (eta {{eta}}) {{msg}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb
}

/// Run (or resume) a sweep into `out`. Writes `sweep.json` (the point list) first and
/// `points.csv` at the end (not for a single `--point`).
pub fn run_sweep(
    sweep: &Sweep,
    out: &Path,
    opts: &SweepOptions,
) -> Result<SweepOutcome, SweepError> {
    let start = std::time::Instant::now();
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    Manifest::of(sweep).write(out)?;
    let chosen: Vec<&Point> = match opts.point {
        Some(i) => vec![sweep.points.get(i).ok_or_else(|| {
            SweepError::Failed(format!(
                "--point {i}: the sweep has {} points (0–{})",
                sweep.points.len(),
                sweep.points.len().saturating_sub(1)
            ))
        })?],
        None => sweep.points.iter().collect(),
    };
    let pending: Vec<&Point> = chosen
        .iter()
        .copied()
        .filter(|p| finished(sweep, out, p).is_none())
        .collect();
    let skipped = chosen.len() - pending.len();
    let pb = progress_bar(chosen.len() as u64, opts.progress, &sweep.name);
    pb.set_position(skipped as u64);
    let started = AtomicUsize::new(0);
    let stopped = AtomicBool::new(false);
    let ran = Mutex::new(Vec::new());
    let errors = Mutex::new(Vec::new());
    let jobs = if opts.jobs == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        opts.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::Failed(format!("thread pool: {e}")))?;
    pool.install(|| {
        pending.par_iter().with_max_len(1).for_each(|p| {
            let signalled = opts.stop.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
                || crate::interrupt::requested();
            let over_budget = opts
                .max_points
                .is_some_and(|m| started.fetch_add(1, Ordering::SeqCst) >= m);
            if signalled || over_budget {
                stopped.store(true, Ordering::SeqCst);
                return;
            }
            pb.set_message(p.label());
            match run_point(sweep, out, p, opts) {
                Ok(_) => ran.lock().expect("lock").push(p.id.clone()),
                // A point cut short by the signal is not a failure: it wrote nothing and
                // runs again on resume.
                Err(_) if crate::interrupt::requested() => stopped.store(true, Ordering::SeqCst),
                Err(e) => errors.lock().expect("lock").push(e.to_string()),
            }
            pb.inc(1);
        })
    });
    pb.finish_and_clear();
    let errors = errors.into_inner().expect("lock");
    let mut ran = ran.into_inner().expect("lock");
    ran.sort();
    let missing: Vec<String> = chosen
        .iter()
        .filter(|p| finished(sweep, out, p).is_none())
        .map(|p| p.id.clone())
        .collect();
    if opts.point.is_none() {
        write_points_csv(sweep, out)?;
    }
    if !errors.is_empty() {
        return Err(SweepError::Failed(format!(
            "{} point(s) failed: {}",
            errors.len(),
            errors.join("; ")
        )));
    }
    Ok(SweepOutcome {
        total: chosen.len(),
        skipped,
        ran,
        missing,
        interrupted: stopped.load(Ordering::SeqCst),
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Results of every finished point (in point order); the rest are missing.
pub fn collect(sweep: &Sweep, out: &Path) -> (Vec<PointResult>, Vec<String>) {
    let mut done = Vec::new();
    let mut missing = Vec::new();
    for p in &sweep.points {
        match finished(sweep, out, p) {
            None => missing.push(p.id.clone()),
            Some(s) => {
                let z: Vec<Estimate> = sweep
                    .species
                    .iter()
                    .map(|n| {
                        finite(s.z_cm.get(n).copied()).unwrap_or(Estimate::new(f64::NAN, f64::NAN))
                    })
                    .collect();
                let ratio = finite(s.z_ratio);
                done.push(PointResult {
                    id: p.id.clone(),
                    keys: p.keys.clone(),
                    seed: p.seed,
                    z,
                    ratio,
                    delta: finite(s.delta),
                    verdict: ratio.map(verdict),
                    wall_seconds: s.wall_seconds,
                    dir: point_dir(out, &p.id),
                    stationary: s.extra.equilibrated,
                    warmup_used: s.extra.warmup_used,
                    replicas: s.replica_count(),
                });
            }
        }
    }
    (done, missing)
}

fn fmt(e: Option<Estimate>) -> [String; 2] {
    match e {
        Some(e) => [e.value.to_string(), e.stderr.to_string()],
        None => [String::new(), String::new()],
    }
}

/// `points.csv`: one row per point (missing ones with `status = missing` and empty
/// results), columns `point,status,<keys>,seed,Z_<s>,Z_<s>_err…,Z_B_over_Z_A,…_err,
/// delta,delta_err,verdict,wall_seconds`.
pub fn write_points_csv(sweep: &Sweep, out: &Path) -> Result<Vec<String>, SweepError> {
    let (done, missing) = collect(sweep, out);
    let sp = &sweep.species;
    let mut header: Vec<String> = vec!["point".into(), "status".into()];
    header.extend(sweep.keys.iter().cloned());
    header.push("seed".into());
    for n in sp {
        header.push(format!("Z_{n}"));
        header.push(format!("Z_{n}_err"));
    }
    let ratio = if sp.len() >= 2 {
        format!("Z_{}_over_Z_{}", sp[1], sp[0])
    } else {
        "Z_ratio".into()
    };
    header.push(ratio.clone());
    header.push(format!("{ratio}_err"));
    header.extend(["delta", "delta_err", "verdict", "wall_seconds"].map(String::from));
    // Steady state and replicas (issue 15): `stationary` is true/false under
    // `run.equilibrate = "auto"`, empty with a fixed warm-up (not measured).
    header.extend(["stationary", "warmup_used", "replicas"].map(String::from));
    let path = out.join(POINTS_CSV);
    let mut w = csv::Writer::from_writer(Vec::new());
    let werr = |e: csv::Error| io_err(&path, e);
    w.write_record(&header).map_err(werr)?;
    let mut it = done.iter().peekable();
    for p in &sweep.points {
        let mut row: Vec<String> = vec![p.id.clone()];
        let r = it.next_if(|r| r.id == p.id);
        row.push(if r.is_some() { "done" } else { "missing" }.into());
        row.extend(p.keys.iter().map(|(_, v)| match v {
            toml::Value::String(s) => s.clone(),
            v => v.to_string(),
        }));
        row.push(p.seed.to_string());
        match r {
            Some(r) => {
                for z in &r.z {
                    row.extend(fmt(Some(*z)));
                }
                row.extend(fmt(r.ratio));
                row.extend(fmt(r.delta));
                row.push(r.verdict.map(|v| v.to_string()).unwrap_or_default());
                row.push(r.wall_seconds.to_string());
                row.push(r.stationary.map(|b| b.to_string()).unwrap_or_default());
                row.push(r.warmup_used.map(|w| w.to_string()).unwrap_or_default());
                row.push(r.replicas.to_string());
            }
            None => row.extend(std::iter::repeat(String::new()).take(header.len() - row.len())),
        }
        w.write_record(&row).map_err(werr)?;
    }
    let bytes = w.into_inner().map_err(|e| io_err(&path, e))?;
    atomic_write(&path, &bytes)?;
    Ok(missing)
}

/// Single-quote for a POSIX shell.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What `sweep --slurm` puts into the job script besides the points.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// The `nutcracker` the tasks run: a name looked up on the node's PATH, or a path.
    pub binary: PathBuf,
    /// `#SBATCH --time` (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH:MM`, …).
    pub time: Option<String>,
    /// `#SBATCH --mem` (per node, e.g. `4G`).
    pub mem: Option<String>,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Array throttle: at most this many tasks at once (`--array=0-N%K`).
    pub max_parallel: Option<usize>,
    /// Further sbatch options, one `#SBATCH` line each, e.g. `--qos=long`.
    pub extra: Vec<String>,
    /// `--timeout` for every task's DEM engine (default: the sweep's `dem_timeout`).
    pub timeout: Option<f64>,
}

/// Whether `t` is one of Slurm's time formats: minutes, MM:SS, HH:MM:SS, D-HH,
/// D-HH:MM, D-HH:MM:SS, or UNLIMITED.
fn slurm_time_ok(t: &str) -> bool {
    if t.eq_ignore_ascii_case("unlimited") || t.eq_ignore_ascii_case("infinite") {
        return true;
    }
    let num = |s: &str| !s.is_empty() && s.len() <= 6 && s.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    days.map_or(true, num) && parts.len() <= 3 && parts.iter().all(|p| num(p))
}

/// A value that goes into a `#SBATCH` line: one printable token (a newline would start
/// a new script line, a space would end the option).
fn sbatch_token(what: &str, v: &str) -> Result<(), SweepError> {
    if v.is_empty() || v.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(SweepError::Failed(format!(
            "{what} {v:?}: must be one word without spaces or control characters"
        )));
    }
    Ok(())
}

impl SlurmOptions {
    /// Refuse what sbatch would reject or misread, before anything is written.
    pub fn validate(&self) -> Result<(), SweepError> {
        let bad = |m: String| Err(SweepError::Failed(m));
        if let Some(t) = &self.time {
            sbatch_token("--time", t)?;
            if !slurm_time_ok(t) {
                return bad(format!(
                    "--time {t:?}: not a Slurm time (MINUTES, HH:MM:SS, D-HH:MM:SS, …)"
                ));
            }
        }
        if let Some(m) = &self.mem {
            sbatch_token("--mem", m)?;
            let digits = m.trim_end_matches(|c: char| "KMGTkmgt".contains(c));
            if digits.is_empty()
                || !digits.bytes().all(|b| b.is_ascii_digit())
                || m.len() - digits.len() > 1
            {
                return bad(format!(
                    "--mem {m:?}: expected a size such as 4000 (MB), 4G or 500M"
                ));
            }
        }
        if let Some(p) = &self.partition {
            sbatch_token("--partition", p)?;
        }
        if let Some(a) = &self.account {
            sbatch_token("--account", a)?;
        }
        if self.max_parallel == Some(0) {
            return bad("--max-parallel 0: must be at least 1".into());
        }
        for x in &self.extra {
            if !x.starts_with('-') || x.chars().any(|c| c.is_control()) {
                return bad(format!(
                    "--sbatch {x:?}: expected one sbatch option such as --qos=long, on one line"
                ));
            }
        }
        if let Some(t) = self.timeout {
            if !(t > 0.0 && std::time::Duration::try_from_secs_f64(t).is_ok()) {
                return bad(format!(
                    "--timeout {t}: must be a positive number of seconds"
                ));
            }
        }
        if self.binary.as_os_str().is_empty() {
            return bad("--binary: empty".into());
        }
        Ok(())
    }
}

/// The Slurm job-array script: one array task per point, each running `nutcracker` on
/// the same sweep file into the same directory.
pub fn slurm_script(sweep: &Sweep, sweep_file: &Path, out: &Path, o: &SlurmOptions) -> String {
    let n = sweep.points.len();
    let bin = sh(&o.binary.display().to_string());
    let mut cmd = format!(
        "\"$NUTCRACKER\" sweep {} --out {} --point \"$SLURM_ARRAY_TASK_ID\"",
        sh(&sweep_file.display().to_string()),
        sh(&out.display().to_string())
    );
    for s in &sweep.extra_sets {
        cmd.push_str(&format!(" --set {}", sh(s)));
    }
    if let Some(t) = o.timeout {
        cmd.push_str(&format!(" --timeout {t}"));
    }
    let mut sb = vec![
        format!("--job-name=nutcracker-{}", sweep.name),
        format!(
            "--array=0-{}{}",
            n.saturating_sub(1),
            o.max_parallel.map(|k| format!("%{k}")).unwrap_or_default()
        ),
        format!("--ntasks={}", sweep.mpi_ranks.max(1)),
        "--cpus-per-task=1".into(),
        format!("--output={}/slurm-%A_%a.out", out.display()),
    ];
    let opt = |name: &str, v: &Option<String>| v.as_ref().map(|v| format!("--{name}={v}"));
    sb.extend(opt("time", &o.time));
    sb.extend(opt("mem", &o.mem));
    sb.extend(opt("partition", &o.partition));
    sb.extend(opt("account", &o.account));
    sb.extend(o.extra.iter().cloned());
    let sbatch: String = sb.iter().map(|l| format!("#SBATCH {l}\n")).collect();
    let timeout = match o.timeout.or(sweep.dem_timeout) {
        Some(t) => format!("{t} s"),
        None => "6 h (set dem_timeout in the sweep file or --timeout)".into(),
    };
    format!(
        "#!/bin/bash\n\
         # nutcracker sweep `{name}`: {n} points, one per array task; DEM timeout {timeout}.\n\
         # Submit with `sbatch {script}`, then merge with `nutcracker gather {dir}`.\n\
         # The binary must run on every node: build it portably\n\
         # (RUSTFLAGS=\"-C target-cpu=x86-64\" cargo install --path .), not with the\n\
         # repository's default target-cpu=native.\n\
         {sbatch}\
         set -euo pipefail\n\
         NUTCRACKER={bin}\n\
         if ! command -v \"$NUTCRACKER\" > /dev/null; then\n\
         \x20   echo \"nutcracker: $NUTCRACKER not found on $(hostname) (PATH=$PATH)\" >&2\n\
         \x20   exit 127\n\
         fi\n\
         {cmd} --jobs 1 --quiet\n",
        name = sweep.name,
        script = out.join(SLURM).display(),
        dir = out.display(),
    )
}

/// Write `DIR/sweep.slurm` (and the manifest, so that `gather` works before any task).
pub fn write_slurm(sweep: &Sweep, out: &Path, o: &SlurmOptions) -> Result<PathBuf, SweepError> {
    o.validate()?;
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let script = slurm_script(sweep, &abs(&sweep.file), &abs(out), o);
    Manifest::of(sweep).write(out)?;
    let path = out.join(SLURM);
    atomic_write(&path, script.as_bytes())?;
    Ok(path)
}

/// Merge what the array tasks wrote: re-read the sweep named in `DIR/sweep.json`,
/// write `points.csv`, return (the sweep, missing point ids).
pub fn gather(out: &Path) -> Result<(Sweep, Vec<String>), SweepError> {
    let m = Manifest::load(out)?;
    let sweep = Sweep::load(Path::new(&m.sweep_file), &m.extra_sets)?;
    let missing = write_points_csv(&sweep, out)?;
    Ok((sweep, missing))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_timeout_flag_then_key_then_six_hours() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("base.toml"),
            std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-small.toml"),
            )
            .unwrap(),
        )
        .unwrap();
        let load = |extra: &str| {
            let text = format!("version = 1\nscene = \"base.toml\"\n{extra}");
            Sweep::from_str(&text, &dir.path().join("s.toml"), &[]).unwrap()
        };
        let secs = |sw: &Sweep, o: &SweepOptions| point_timeout(sw, o).as_secs_f64();
        let none = SweepOptions::default();
        let flag = SweepOptions {
            timeout: Some(std::time::Duration::from_secs(60)),
            ..Default::default()
        };
        assert_eq!(secs(&load(""), &none), 6.0 * 3600.0);
        assert_eq!(secs(&load("dem_timeout = 72000"), &none), 72000.0);
        assert_eq!(secs(&load("dem_timeout = 72000"), &flag), 60.0);
    }

    #[test]
    fn slurm_times() {
        for t in [
            "30",
            "30:00",
            "20:00:00",
            "1-00",
            "1-12:00",
            "2-00:00:00",
            "UNLIMITED",
        ] {
            assert!(slurm_time_ok(t), "{t}");
        }
        for t in ["", "1 day", "1:2:3:4", "a-10", "-10", "10:", "1.5"] {
            assert!(!slurm_time_ok(t), "{t}");
        }
    }
}
