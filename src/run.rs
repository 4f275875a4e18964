//! Glue for `nutcracker run`: run a scene through the EDMD or a DEM engine, feed every
//! sample to the one observer implementation, and write the outputs.

use crate::base::EngineId;
use crate::engine::{self, SimOptions};
use crate::engines::{self, runner, Engine};
use crate::observe::dump::{DumpBox, DumpWriter};
use crate::observe::profiles::{Observables, Observer};
use crate::observe::record::{EngineInfo, Extras, RunDir, RunSummary};
use crate::scene::Scene;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Edmd(#[from] engine::EngineError),
    #[error(transparent)]
    Dem(#[from] engines::EngineError),
    #[error(transparent)]
    Output(#[from] crate::base::io::OutputError),
    #[error("observables: {0}")]
    Observe(String),
    #[error("{0}")]
    Io(String),
    #[error("interrupted by a signal; nothing was written")]
    Interrupted,
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error("replicas: {0}")]
    Ensemble(#[from] crate::observe::ensemble::EnsembleError),
}

/// Which simulator runs the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    Edmd,
    Dem(Engine),
}

impl Which {
    /// Refuse MPI ranks for anything but LAMMPS (the only engine the runner starts under
    /// `mpirun`).
    pub fn check_mpi_ranks(&self, ranks: u32) -> Result<(), String> {
        if ranks > 1 && *self != Which::Dem(Engine::Lammps) {
            return Err(format!("{ranks} MPI ranks need engine = \"lammps\""));
        }
        Ok(())
    }

    /// The engine written as `engine` in summary.json.
    pub fn id(&self) -> EngineId {
        match self {
            Which::Edmd => EngineId::Edmd,
            Which::Dem(e) => e.id(),
        }
    }

    /// Its name in files and on the command line.
    pub fn name(&self) -> &'static str {
        self.id().name()
    }
}

impl From<EngineId> for Which {
    fn from(e: EngineId) -> Which {
        match e {
            EngineId::Edmd => Which::Edmd,
            EngineId::Lammps => Which::Dem(Engine::Lammps),
            EngineId::Liggghts => Which::Dem(Engine::Liggghts),
        }
    }
}

impl std::str::FromStr for Which {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        s.parse::<EngineId>().map(Which::from)
    }
}

pub struct Options {
    pub sim: SimOptions,
    /// Write every k-th sample to `dump.lammpstrj` (0 = none).
    pub dump_every: usize,
    pub force: bool,
    pub progress: bool,
    /// Draw the progress bar inside this group (several runs at once).
    pub multi: Option<indicatif::MultiProgress>,
    /// Name on the progress bar (default: the engine's).
    pub label: Option<String>,
    pub timeout: std::time::Duration,
    /// MPI ranks for an engine run (`mpirun -np N`); 1 = serial.
    pub mpi_ranks: u32,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            sim: SimOptions::default(),
            dump_every: 0,
            force: false,
            progress: false,
            multi: None,
            label: None,
            timeout: std::time::Duration::from_secs(6 * 3600),
            mpi_ranks: 1,
        }
    }
}

fn bar(
    total: u64,
    on: bool,
    what: &str,
    multi: Option<&indicatif::MultiProgress>,
) -> indicatif::ProgressBar {
    if !on {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(total);
    let pb = match multi {
        Some(m) => m.add(pb),
        None => pb,
    };
    pb.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} [{{elapsed_precise}}] {{wide_bar}} {{percent}}% (eta {{eta}})"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb
}

/// Run `scene` with `which`, write outputs into `out`, return the summary.
pub fn run_to_dir(
    scene: &Scene,
    which: Which,
    out: &Path,
    opts: Options,
) -> Result<RunSummary, RunError> {
    let (obs, info) = run(scene, which, out, &opts)?;
    // A signal that arrived after the last poll still stops the run before any output.
    if crate::interrupt::requested() {
        return Err(RunError::Interrupted);
    }
    Ok(RunDir::new(out).write(scene, &obs, &info)?)
}

/// Seeds of K replicas of a scene: init.seed, init.seed + 1, … (as sweeps number theirs).
pub fn replica_seeds(scene: &Scene, k: usize) -> Vec<u64> {
    (0..k as u64)
        .map(|r| scene.init.seed.wrapping_add(r))
        .collect()
}

/// Run K independent replicas of `scene` (seeds [`replica_seeds`]) on `jobs` threads,
/// each into `out/replicas/rNN/` with its own outputs, and write their ensemble (mean,
/// replica-spread errors, stationarity of the replica-mean series) into `out`. K = 1 is
/// [`run_to_dir`].
pub fn run_replicas_to_dir(
    scene: &Scene,
    which: Which,
    out: &Path,
    opts: Options,
    k: usize,
    jobs: usize,
) -> Result<RunSummary, RunError> {
    if k <= 1 {
        return run_to_dir(scene, which, out, opts);
    }
    let start = std::time::Instant::now();
    // Seeds are TOML integers (i64) in a scene: refuse rather than fail to parse one.
    if scene.init.seed.saturating_add(k as u64 - 1) > crate::scene::MAX_SEED {
        return Err(RunError::Io(format!(
            "--replicas {k}: seeds init.seed = {} to init.seed + {} exceed {} (scene seeds \
             are 64-bit signed TOML integers)",
            scene.init.seed,
            k - 1,
            crate::scene::MAX_SEED
        )));
    }
    let seeds = replica_seeds(scene, k);
    let scenes: Vec<Scene> = seeds
        .iter()
        .map(|s| scene.with_sets(&[format!("init.seed={s}")]))
        .collect::<Result<_, _>>()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.clamp(1, k))
        .build()
        .map_err(|e| RunError::Io(format!("thread pool: {e}")))?;
    let width = format!("{}", k - 1).len().max(2);
    let results: Vec<Result<(Observables, EngineInfo), RunError>> = pool.install(|| {
        use rayon::prelude::*;
        scenes
            .par_iter()
            .enumerate()
            .map(|(r, sc)| {
                let dir = out.join("replicas").join(format!("r{r:0width$}"));
                let o = Options {
                    sim: opts.sim.clone(),
                    dump_every: 0,
                    force: opts.force,
                    progress: false,
                    multi: None,
                    label: None,
                    timeout: opts.timeout,
                    mpi_ranks: opts.mpi_ranks,
                };
                let (obs, info) = run(sc, which, &dir, &o)?;
                if crate::interrupt::requested() {
                    return Err(RunError::Interrupted);
                }
                RunDir::new(&dir).write(sc, &obs, &info)?;
                Ok((obs, info))
            })
            .collect()
    });
    let mut runs = Vec::with_capacity(k);
    let mut infos = Vec::with_capacity(k);
    for r in results {
        let (o, i) = r?;
        runs.push(o);
        infos.push(i);
    }
    let (obs, rep) = crate::observe::ensemble::combine(&runs, &seeds)?;
    let mut extra = infos[0].extra.clone();
    extra.replicas = Some(rep);
    // The ensemble reached its steady state only if every replica did; its warm-up is
    // the longest one (issue 15: a sweep point's `stationary` flag reads these).
    let eq: Vec<bool> = infos.iter().filter_map(|i| i.extra.equilibrated).collect();
    if !eq.is_empty() {
        extra.equilibrated = Some(eq.iter().all(|&b| b));
    }
    if let Some(w) = infos
        .iter()
        .filter_map(|i| i.extra.warmup_used)
        .reduce(f64::max)
    {
        extra.warmup_used = Some(w);
    }
    let cpu: f64 = infos.iter().map(|i| i.wall_seconds).sum();
    extra.replica_wall_seconds_total = Some(cpu);
    // A DEM ensemble's stored-energy fraction and an EDMD ensemble's TC-kept
    // dissipation: the mean over its replicas.
    if let Some(first) = &infos[0].extra.stored_energy_fraction {
        let mean = first
            .keys()
            .map(|name| {
                let v: Vec<f64> = infos
                    .iter()
                    .filter_map(|i| i.extra.stored_energy_fraction.as_ref()?.get(name).copied())
                    .collect();
                (name.clone(), v.iter().sum::<f64>() / v.len().max(1) as f64)
            })
            .collect();
        extra.stored_energy_fraction = Some(mean);
    }
    let kept: Vec<f64> = infos
        .iter()
        .filter_map(|i| i.extra.tc_kept_dissipation)
        .collect();
    if !kept.is_empty() {
        extra.tc_kept_dissipation = Some(kept.iter().sum::<f64>() / kept.len() as f64);
    }
    let total = |f: fn(&Extras) -> Option<u64>| infos.iter().map(|i| f(&i.extra)).sum();
    // Kept from the first replica when a replica lacks the count (as before).
    if let Some(t) = total(|x| x.collisions) {
        extra.collisions = Some(t);
    }
    if let Some(t) = total(|x| x.events_total) {
        extra.events_total = Some(t);
    }
    if let Some(t) = total(|x| x.steps) {
        extra.steps = Some(t);
    }
    let info = EngineInfo {
        engine: infos[0].engine,
        engine_version: infos[0].engine_version.clone(),
        wall_seconds: start.elapsed().as_secs_f64(),
        extra,
    };
    if crate::interrupt::requested() {
        return Err(RunError::Interrupted);
    }
    Ok(RunDir::new(out).write(scene, &obs, &info)?)
}

/// Run and observe without writing the main outputs (the dump, if asked, goes to `out`).
pub fn run(
    scene: &Scene,
    which: Which,
    out: &Path,
    opts: &Options,
) -> Result<(Observables, EngineInfo), RunError> {
    let r = &scene.run;
    let expected = (r.sampling / r.interval).round() as usize;
    let mut obs = Observer::new(scene, expected.max(1));
    // A run killed by SIGKILL (no destructor runs) leaves its temporaries; remove those.
    crate::base::io::remove_stale_temps(out);
    let mut dump: Option<(tempfile::NamedTempFile, PathBuf)> = None;
    if opts.dump_every > 0 {
        std::fs::create_dir_all(out)
            .map_err(|e| RunError::Io(format!("{}: {e}", out.display())))?;
        let f = crate::base::io::temp_file_in(out)
            .map_err(|e| RunError::Io(format!("{}: {e}", out.display())))?;
        dump = Some((f, out.join("dump.lammpstrj")));
    }
    let mut err: Option<String> = None;
    let mut k = 0usize;
    let (mut info, frames_seen) = match which {
        Which::Edmd => {
            let pb = bar(
                1000,
                opts.progress,
                opts.label.as_deref().unwrap_or("edmd"),
                opts.multi.as_ref(),
            );
            let t_end = r.warmup + r.sampling;
            let mut writer = dump
                .as_mut()
                .map(|(f, _)| DumpWriter::new(std::io::BufWriter::new(f.as_file_mut()), scene));
            let mut on_sample = |f: &crate::base::Frame| {
                if let Err(e) = obs.add_frame(f) {
                    err.get_or_insert(e.to_string());
                }
                if let Some(w) = writer.as_mut() {
                    if k % opts.dump_every == 0 {
                        let bx = DumpBox::for_scene(scene, f);
                        if let Err(e) = w.write_frame(k as u64, f, &bx) {
                            err.get_or_insert(format!("dump: {e}"));
                        }
                    }
                }
                k += 1;
            };
            let mut progress = |t: f64| pb.set_position((1000.0 * t / t_end) as u64);
            let o = engine::run_scene(scene, opts.sim.clone(), &mut on_sample, &mut progress)?;
            if let Some(w) = writer {
                let mut b = w.into_inner();
                b.flush().map_err(|e| RunError::Io(format!("dump: {e}")))?;
            }
            pb.finish_and_clear();
            let extra = edmd_extra(scene, &o);
            (
                EngineInfo {
                    engine: EngineId::Edmd,
                    engine_version: format!("nutcracker-edmd {}", crate::VERSION),
                    wall_seconds: o.wall_seconds,
                    extra,
                },
                k,
            )
        }
        Which::Dem(e) => run_dem(e, scene, opts, &mut obs, &mut dump)?,
    };
    if let Some(e) = err {
        return Err(RunError::Observe(e));
    }
    if frames_seen == 0 {
        return Err(RunError::Observe(
            "no samples were taken (run.sampling is 0?)".into(),
        ));
    }
    if let Some((f, path)) = dump {
        crate::base::io::public(f.as_file())
            .map_err(|e| RunError::Io(format!("{}: {e}", path.display())))?;
        f.persist(&path)
            .map_err(|e| RunError::Io(format!("{}: {e}", path.display())))?;
        info.extra.dump = Some(crate::observe::dump::dump_meta(
            scene,
            "dump.lammpstrj",
            opts.dump_every,
        ));
    }
    Ok((obs.finish(), info))
}

/// The EDMD's own record in the summary: event counts and rates, overlaps, the TC and
/// resting state, the warm-up used and the code path.
fn edmd_extra(scene: &Scene, o: &engine::RunOutcome) -> Extras {
    let n = scene.n_total() as f64;
    let span = o.stats.sim_time.max(f64::MIN_POSITIVE);
    let value = |v: serde_json::Result<serde_json::Value>| v.unwrap_or(serde_json::Value::Null);
    Extras {
        collisions: Some(o.stats.collisions),
        events: Some(value(serde_json::to_value(&o.stats.events))),
        events_total: Some(o.stats.events.total()),
        events_per_time_unit: Some(o.stats.events.total() as f64 / span),
        collisions_per_second: Some(o.stats.collisions as f64 / o.wall_seconds.max(1e-9)),
        max_overlap: Some(o.stats.max_overlap),
        overlap_checks: Some(o.stats.overlap_checks),
        tc_elastic_collisions: Some(o.stats.tc_elastic),
        tc_kept_dissipation: (scene.tc > 0.0 && o.stats.tc_dissipation > 0.0)
            .then(|| o.stats.tc_kept / o.stats.tc_dissipation),
        tc: Some(scene.tc),
        rest_time: Some(scene.rest_time),
        simulated_time: Some(o.stats.sim_time),
        resting: o.stats.resting.as_ref().map(|r| value(serde_json::to_value(r))),
        warmup_used: Some(o.warmup),
        equilibrated: o.equilibrated,
        equilibration: o.equilibrated.filter(|ok| !ok).map(|_| {
            format!(
                "not stationary after {} time units (run.max_warmup): Z_i or T_i still drift; the samples that follow hold the transient",
                o.warmup
            )
        }),
        code_path: Some(o.variant.clone()),
        bytes_per_disk: Some(o.bytes as f64 / n),
        ..Default::default()
    }
}

/// Runs a DEM engine on the scene and feeds its frames (after the first, the end of the
/// warm-up) to `obs` and the dump; returns the engine's record and the frames seen.
fn run_dem(
    e: Engine,
    scene: &Scene,
    opts: &Options,
    obs: &mut Observer,
    dump: &mut Option<(tempfile::NamedTempFile, PathBuf)>,
) -> Result<(EngineInfo, usize), RunError> {
    let mut k = 0usize;
    let pb = bar(
        1000,
        opts.progress,
        opts.label.as_deref().unwrap_or(e.name()),
        opts.multi.as_ref(),
    );
    let mut prog = |p: runner::Progress| {
        if p.total_steps > 0 {
            pb.set_position(1000 * p.step / p.total_steps);
        }
    };
    let ro = runner::RunOptions {
        timeout: opts.timeout,
        gen: engines::GenOptions { force: opts.force },
        progress: Some(&mut prog),
        mpi_ranks: opts.mpi_ranks,
        ..Default::default()
    };
    let res = runner::run(e, scene, ro)?;
    pb.finish_and_clear();
    // The first frame is the end of the warm-up; samples follow it, as in the EDMD.
    let mut writer = dump
        .as_mut()
        .map(|(f, _)| DumpWriter::new(std::io::BufWriter::new(f.as_file_mut()), scene));
    for f in res.frames.iter().skip(1) {
        obs.add_frame(f)
            .map_err(|e| RunError::Observe(e.to_string()))?;
        if let Some(w) = writer.as_mut() {
            if k % opts.dump_every == 0 {
                w.write_frame(k as u64, f, &DumpBox::for_scene(scene, f))
                    .map_err(|e| RunError::Io(format!("dump: {e}")))?;
            }
        }
        k += 1;
    }
    if let Some(w) = writer {
        w.into_inner()
            .flush()
            .map_err(|e| RunError::Io(format!("dump: {e}")))?;
    }
    let extra = Extras {
        deck: Some(serde_json::to_value(&res.meta.params).unwrap_or(serde_json::Value::Null)),
        steps: Some(res.meta.steps),
        binary: Some(res.meta.binary.clone()),
        mpi_ranks: Some(res.meta.mpi_ranks),
        // A deck warms up for a fixed time: it cannot test its own stationarity while it
        // runs, so `run.equilibrate = "auto"` does not apply (the window's stationarity
        // record says whether the warm-up was long enough).
        warmup_used: Some(scene.run.warmup),
        stored_energy_fraction: Some(
            scene
                .species
                .iter()
                .zip(&res.meta.stored_fraction)
                .map(|(s, &f)| (s.name.clone(), f))
                .collect(),
        ),
        ..Default::default()
    };
    Ok((
        EngineInfo {
            engine: e.id(),
            engine_version: res.meta.engine_version.clone(),
            wall_seconds: res.meta.wall_seconds,
            extra,
        },
        k,
    ))
}
