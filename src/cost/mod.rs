//! `nutcracker cost`: what accuracy costs in time. On one scene, measures
//! - the EDMD's standard errors against sampling time (prefixes of one long run) and the
//!   1/sqrt(t) law, and the cost of the TC collapse cure (t_c from 0 to the DEM contact
//!   time);
//! - per DEM engine, the distance from the EDMD against stiffness kn and timestep, its
//!   extrapolation to kn → ∞, and each run's cost;
//! - the frontier (error against cost for every method), a recommended (kn, dt) for an
//!   accuracy, and the speed headline (DEM over EDMD cost for the same error);
//! - cost per time unit against N.
//!
//! Runs run one at a time so that their timings are not disturbed by each other. Cost is
//! CPU seconds of the run (engine process, dump parsing and observation included); wall
//! seconds are recorded next to it. A run whose estimated wall time does not fit the
//! `budget` is planned, not run; estimates come from short probe runs (DEM: seconds per
//! step, EDMD: seconds per time unit), refined by every finished run.

pub mod fit;
pub mod machine;
pub mod report;

use crate::compare::{calibrate_errors, RunData};
use crate::engine::{self, SimOptions};
use crate::engines::{DeckParams, Engine};
use crate::observe::output::{write_json, OutputError};
use crate::observe::profiles::Observer;
use crate::observe::stats::Estimate;
use crate::report::EngineInfo;
use crate::run::{self, Which};
use crate::scene::{Scene, SceneError};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum CostError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Load(#[from] crate::compare::data::LoadError),
    #[error("EDMD reference run: {0}")]
    Reference(String),
    #[error("{0}")]
    Plan(String),
}

pub struct Options {
    /// Wall seconds the runs may take; longer runs are planned, not run.
    pub budget: f64,
    /// Requested standard error on Z_B/Z_A for the recommendation.
    pub accuracy: Option<f64>,
    pub engines: Vec<Engine>,
    /// EDMD sampling times (prefixes of one run); default 500 … the scene's sampling.
    pub samplings: Option<Vec<f64>>,
    /// DEM stiffnesses; default the DEM scene's kn × 0.1, 1, 10, 100, 1000.
    pub kns: Option<Vec<f64>>,
    /// DEM steps per contact at the DEM scene's kn.
    pub steps: Vec<f64>,
    /// TC model t_c values; default 0 (if allowed), 1e-5, 1e-4, 1e-3 and the DEM t_c.
    pub tcs: Option<Vec<f64>>,
    pub tc_sampling: Option<f64>,
    /// DEM sampling and warm-up (default: the scene's, with `compare.dem`).
    pub dem_sampling: Option<f64>,
    pub dem_warmup: Option<f64>,
    /// Multiples of the scene (box width and counts) for cost against N.
    pub sizes: Vec<usize>,
    pub fresh: bool,
    pub progress: bool,
    /// Kill a DEM run after this long (default: five times its estimated wall time, at
    /// least 10 min, or 1 h without an estimate).
    pub timeout: Option<std::time::Duration>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            budget: 1500.0,
            accuracy: None,
            engines: Engine::ALL.to_vec(),
            samplings: None,
            kns: None,
            steps: vec![10.0, 20.0, 50.0, 100.0],
            tcs: None,
            tc_sampling: None,
            dem_sampling: None,
            dem_warmup: None,
            sizes: vec![4, 15],
            fresh: false,
            progress: false,
            timeout: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Study {
    Probe,
    Sampling,
    Tc,
    Kn,
    Dt,
    Size,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Run,
    Reused,
    Planned,
    Failed,
}

impl Status {
    pub fn done(self) -> bool {
        matches!(self, Status::Run | Status::Reused)
    }
}

/// One named quantity with its (error-calibrated) estimate and its own block error.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Quantity {
    pub name: String,
    pub value: Estimate,
    pub raw_stderr: f64,
}

/// One run of the study, done or planned.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Entry {
    pub label: String,
    pub study: Study,
    /// "edmd", "lammps" or "liggghts".
    pub method: String,
    pub status: Status,
    pub note: String,
    pub sets: Vec<String>,
    pub n: usize,
    pub kn: Option<f64>,
    pub steps_per_contact: Option<f64>,
    pub dt: Option<f64>,
    /// Smallest DEM contact time of the deck.
    pub t_c_dem: Option<f64>,
    pub tc_over_period: Option<f64>,
    pub dem_steps: Option<u64>,
    /// TC model t_c (EDMD).
    pub tc: Option<f64>,
    pub warmup: f64,
    pub sampling: f64,
    pub estimated_cpu: Option<f64>,
    pub estimated_wall: Option<f64>,
    pub wall_seconds: Option<f64>,
    pub cpu_seconds: Option<f64>,
    pub collisions_per_cpu_second: Option<f64>,
    /// Z_<species>…, Z_B/Z_A, δ.
    pub quantities: Vec<Quantity>,
    /// Median relative error of the first species' density over bins holding ≥ 10% of
    /// its peak.
    pub profile_rel_err: Option<f64>,
    /// Error inflation from the reference's plateau (1 = none).
    pub inflation: f64,
    /// Quantity minus the EDMD reference, errors combined in quadrature.
    pub distance: Vec<Quantity>,
    #[serde(skip)]
    dir: Option<PathBuf>,
}

impl Entry {
    fn new(label: String, study: Study, method: &str, scene: &Scene, sets: Vec<String>) -> Entry {
        Entry {
            label,
            study,
            method: method.into(),
            status: Status::Planned,
            note: String::new(),
            sets,
            n: scene.n_total(),
            kn: None,
            steps_per_contact: None,
            dt: None,
            t_c_dem: None,
            tc_over_period: None,
            dem_steps: None,
            tc: Some(scene.tc).filter(|_| method == "edmd"),
            warmup: scene.run.warmup,
            sampling: scene.run.sampling,
            estimated_cpu: None,
            estimated_wall: None,
            wall_seconds: None,
            cpu_seconds: None,
            collisions_per_cpu_second: None,
            quantities: Vec::new(),
            profile_rel_err: None,
            inflation: 1.0,
            distance: Vec::new(),
            dir: None,
        }
    }

    pub fn quantity(&self, name: &str) -> Option<&Quantity> {
        self.quantities.iter().find(|q| q.name == name)
    }

    pub fn dist(&self, name: &str) -> Option<&Quantity> {
        self.distance.iter().find(|q| q.name == name)
    }

    /// CPU seconds per simulated time unit (warm-up included).
    pub fn cpu_per_time_unit(&self) -> Option<f64> {
        self.cpu_seconds.map(|c| c / (self.warmup + self.sampling))
    }
}

/// Measured rates that turn a planned run into an estimated time.
#[derive(Default)]
struct Rates {
    /// (N, CPU s per time unit, wall s per time unit).
    edmd: Vec<(usize, f64, f64)>,
    /// (engine, N, kn, CPU s per step, wall s per step).
    dem: Vec<(String, usize, f64, f64, f64)>,
}

impl Rates {
    fn edmd(&self, n: usize, time: f64) -> Option<(f64, f64)> {
        let d = |m: usize| ((n as f64) / (m as f64)).ln().abs();
        let &(m, c, w) = self.edmd.iter().min_by(|a, b| d(a.0).total_cmp(&d(b.0)))?;
        // Collisions per time unit grow in proportion to N at fixed density.
        let s = n as f64 / m as f64 * time;
        Some((c * s, w * s))
    }

    fn dem(&self, engine: &str, n: usize, kn: f64, steps: u64) -> Option<(f64, f64)> {
        let d = |m: usize, k: f64| ((n as f64) / (m as f64)).ln().abs() + (kn / k).ln().abs();
        let (_, m, _, c, w) = self
            .dem
            .iter()
            .filter(|r| r.0 == engine)
            .min_by(|a, b| d(a.1, a.2).total_cmp(&d(b.1, b.2)))?;
        // Cost per step grows in proportion to N (neighbour lists, dumps).
        let s = steps as f64 * n as f64 / *m as f64;
        Some((c * s, w * s))
    }
}

/// Fits and conclusions of the study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SamplingLaw {
    pub quantity: String,
    pub law: Option<fit::SqrtLaw>,
    /// The sampling time from which the law is expected to hold (blocks × correlation
    /// time of the reference run).
    pub t_min: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Extrapolation {
    pub method: String,
    pub quantity: String,
    /// Fit of the value against x = sqrt(kn_base / kn) (∝ t_c).
    pub line: Option<fit::Line>,
    pub kn: Vec<f64>,
    pub edmd: Estimate,
    pub z: f64,
    pub meets: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Recommendation {
    pub engine: String,
    pub accuracy: f64,
    pub kn: f64,
    pub steps_per_contact: f64,
    pub bias_bound: f64,
    pub sampling: f64,
    pub cpu_seconds: Option<f64>,
    pub gen_args: String,
    pub how: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrontierRow {
    pub accuracy: f64,
    pub edmd_sampling: f64,
    pub edmd_cpu: f64,
    /// The 1/sqrt(t) law is used below the correlation time: a lower bound.
    pub edmd_below_correlation: bool,
    pub dem: Vec<Recommendation>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Headline {
    pub engine: String,
    pub kn: f64,
    pub steps_per_contact: f64,
    pub accuracy: f64,
    pub dem_sampling: f64,
    pub dem_cpu: f64,
    pub edmd_cpu: f64,
    pub ratio: f64,
    /// DEM over EDMD CPU seconds per simulated time unit, measured side by side.
    pub per_time_unit_ratio: f64,
    pub how: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CostStudy {
    pub nutcracker_version: String,
    pub git_commit: Option<String>,
    pub date: String,
    pub machine: machine::Machine,
    pub load_average_end: String,
    pub scene_file: String,
    pub scene_name: String,
    pub scene_hash: String,
    pub command_sets: Vec<String>,
    /// Overrides of the EDMD reference (the twin when the scene has one) and of the DEM.
    pub reference_sets: Vec<String>,
    pub dem_sets: Vec<String>,
    pub reference_hash: String,
    pub dem_hash: String,
    pub budget: f64,
    pub wall_seconds: f64,
    pub species: Vec<String>,
    pub entries: Vec<Entry>,
    pub laws: Vec<SamplingLaw>,
    /// Per method: C = σ(Z_B/Z_A) sqrt(t).
    pub error_constants: Vec<(String, f64)>,
    pub extrapolations: Vec<Extrapolation>,
    pub frontier: Vec<FrontierRow>,
    pub recommendation: Vec<Recommendation>,
    pub headline: Vec<Headline>,
    pub engine_versions: Vec<(String, String)>,
    pub notes: Vec<String>,
}

const TIMES: &str = "cost-times.json";

/// A complete run directory of `engine` with scene hash `hash`, and its recorded times.
fn cached(dir: &Path, engine: &str, hash: &str) -> Option<(f64, f64)> {
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()?;
    if v.get("engine")?.as_str()? != engine || v.pointer("/scene/hash")?.as_str()? != hash {
        return None;
    }
    let t: Value = serde_json::from_str(&std::fs::read_to_string(dir.join(TIMES)).ok()?).ok()?;
    Some((
        t.get("wall_seconds")?.as_f64()?,
        t.get("cpu_seconds")?.as_f64()?,
    ))
}

fn scaled_sets(scene: &Scene, k: usize) -> Vec<String> {
    let mut v = vec![format!("box.width={}", scene.width * k as f64)];
    for s in &scene.species {
        v.push(format!("species.{}.count={}", s.name, s.count * k));
    }
    v
}

struct Ctx<'a> {
    runs: PathBuf,
    opts: &'a Options,
    start: Instant,
    rates: Rates,
}

impl Ctx<'_> {
    fn spent(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn say(&self, msg: &str) {
        if self.opts.progress {
            eprintln!("[{:6.0} s] {msg}", self.spent());
        }
    }

    fn estimate(&self, e: &mut Entry, scene: &Scene) {
        let est = match e.method.as_str() {
            "edmd" => self.rates.edmd(e.n, e.warmup + e.sampling),
            m => e
                .dem_steps
                .and_then(|s| self.rates.dem(m, e.n, scene.dem.kn, s)),
        };
        if let Some((c, w)) = est {
            e.estimated_cpu = Some(c);
            e.estimated_wall = Some(w);
        }
    }

    /// Whether an estimated run fits what is left of the budget (an unknown estimate
    /// fits: it is a probe).
    fn fits(&self, e: &Entry) -> bool {
        match e.estimated_wall {
            None => true,
            Some(w) => self.spent() + w <= self.opts.budget,
        }
    }

    /// Run (or reuse) one planned entry if it fits; fill its times and rates.
    fn execute(&mut self, e: &mut Entry, scene: &Scene, which: Which) {
        self.estimate(e, scene);
        let dir = self.runs.join(&e.label);
        let engine = match which {
            Which::Edmd => "edmd",
            Which::Dem(x) => x.name(),
        };
        if !self.opts.fresh {
            if let Some((w, c)) = cached(&dir, engine, &scene.hash) {
                e.status = Status::Reused;
                e.wall_seconds = Some(w);
                e.cpu_seconds = Some(c);
                e.dir = Some(dir);
                self.learn(e);
                return;
            }
        }
        if !self.fits(e) {
            e.status = Status::Planned;
            return;
        }
        self.say(&format!(
            "run {} (estimated {})",
            e.label,
            e.estimated_wall
                .map(|w| format!("{w:.0} s"))
                .unwrap_or_else(|| "unknown".into())
        ));
        let c0 = machine::cpu_seconds();
        let t0 = Instant::now();
        let timeout = self
            .opts
            .timeout
            .map(|t| t.as_secs_f64())
            .unwrap_or_else(|| {
                e.estimated_wall
                    .map(|w| (5.0 * w).max(600.0))
                    .unwrap_or(3600.0)
            });
        let opts = run::Options {
            // The study explores decks beyond gen's limits on purpose (soft kn, few steps).
            force: true,
            progress: self.opts.progress,
            label: Some(e.label.clone()),
            timeout: std::time::Duration::from_secs_f64(timeout),
            ..Default::default()
        };
        match run::run_to_dir(scene, which, &dir, opts) {
            Ok(_) => {
                let wall = t0.elapsed().as_secs_f64();
                let cpu = match (c0, machine::cpu_seconds()) {
                    (Some(a), Some(b)) => b - a,
                    _ => wall,
                };
                let _ = write_json(
                    &dir.join(TIMES),
                    &json!({"wall_seconds": wall, "cpu_seconds": cpu}),
                );
                e.status = Status::Run;
                e.wall_seconds = Some(wall);
                e.cpu_seconds = Some(cpu);
                e.dir = Some(dir);
                self.learn(e);
            }
            Err(err) => {
                e.status = Status::Failed;
                e.note = err.to_string().lines().next().unwrap_or("").to_string();
                self.say(&format!("{} failed: {}", e.label, e.note));
            }
        }
    }

    fn learn(&mut self, e: &mut Entry) {
        let (Some(c), Some(w)) = (e.cpu_seconds, e.wall_seconds) else {
            return;
        };
        // The CPU clock ticks every 10 ms: a shorter run (a fast probe) reads 0 and would
        // estimate every run free; time it by the wall clock instead.
        let c = if c < 0.01 { w } else { c };
        if e.method == "edmd" {
            let t = e.warmup + e.sampling;
            self.rates.edmd.push((e.n, c / t, w / t));
        } else if let Some(dir) = &e.dir {
            // The deck's own step count and timestep, as run.
            if let Ok(v) = read_summary(dir) {
                let steps = v.get("steps").and_then(|s| s.as_u64());
                if let Some(s) = steps.filter(|&s| s > 0) {
                    e.dem_steps = Some(s);
                    self.rates.dem.push((
                        e.method.clone(),
                        e.n,
                        e.kn.unwrap_or(0.0),
                        c / s as f64,
                        w / s as f64,
                    ));
                }
            }
        }
    }
}

fn read_summary(dir: &Path) -> Result<Value, CostError> {
    let p = dir.join("summary.json");
    let t = std::fs::read_to_string(&p).map_err(|e| OutputError::io(&p, e))?;
    serde_json::from_str(&t).map_err(|e| CostError::Plan(format!("{}: {e}", p.display())))
}

/// Fill an entry's deck fields for a DEM scene (planned or not).
fn dem_entry(
    label: String,
    study: Study,
    engine: Engine,
    scene: &Scene,
    sets: Vec<String>,
) -> Entry {
    let mut e = Entry::new(label, study, engine.name(), scene, sets);
    e.kn = Some(scene.dem.kn);
    e.steps_per_contact = Some(scene.dem.steps_per_contact);
    let init = engine::init::initial_state(scene);
    if let Ok(p) = DeckParams::new(scene, &init, true) {
        e.dt = Some(p.dt);
        e.t_c_dem = Some(p.t_c_min);
        e.tc_over_period = p.tc_over_period;
        e.dem_steps = Some(p.total_steps);
    }
    e
}

/// EDMD prefixes: one run of the longest sampling, observed by one observer per sampling
/// time, each seeing only the samples of its own prefix — the same samples a separate
/// run of that length gives (the EDMD is deterministic, and sampling does not perturb
/// the dynamics) — and timed when its last sample arrives.
fn run_prefixes(ctx: &mut Ctx, entries: &mut [Entry], scenes: &[Scene]) -> Result<(), CostError> {
    let all_cached = !ctx.opts.fresh
        && entries
            .iter()
            .zip(scenes)
            .all(|(e, s)| cached(&ctx.runs.join(&e.label), "edmd", &s.hash).is_some());
    if all_cached {
        for (e, s) in entries.iter_mut().zip(scenes) {
            let dir = ctx.runs.join(&e.label);
            let (w, c) = cached(&dir, "edmd", &s.hash).expect("checked");
            e.status = Status::Reused;
            e.wall_seconds = Some(w);
            e.cpu_seconds = Some(c);
            e.dir = Some(dir);
        }
        return Ok(());
    }
    let long = scenes.last().expect("at least one sampling");
    let counts: Vec<usize> = scenes
        .iter()
        .map(|s| (s.run.sampling / s.run.interval).round() as usize)
        .collect();
    let mut observers: Vec<Observer> = scenes
        .iter()
        .zip(&counts)
        .map(|(s, &c)| Observer::new(s, c.max(1)))
        .collect();
    let mut marks: Vec<(f64, f64)> = vec![(0.0, 0.0); scenes.len()];
    let mut err: Option<String> = None;
    let mut i = 0usize;
    ctx.say(&format!(
        "run EDMD sampling {} (prefixes {})",
        long.run.sampling,
        scenes
            .iter()
            .map(|s| s.run.sampling.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let c0 = machine::cpu_seconds().unwrap_or(0.0);
    let t0 = Instant::now();
    let mut on_sample = |f: &crate::observe::Frame| {
        for (k, o) in observers.iter_mut().enumerate() {
            if i < counts[k] {
                if let Err(e) = o.add_frame(f) {
                    err.get_or_insert(e.to_string());
                }
                if i + 1 == counts[k] {
                    let c = machine::cpu_seconds().map(|c| c - c0);
                    let w = t0.elapsed().as_secs_f64();
                    marks[k] = (w, c.unwrap_or(w));
                }
            }
        }
        i += 1;
    };
    let outcome = engine::run_scene(long, SimOptions::default(), &mut on_sample, &mut |_| {})
        .map_err(|e| CostError::Reference(e.to_string()))?;
    if let Some(e) = err {
        return Err(CostError::Reference(e));
    }
    let coll_rate = outcome.stats.collisions as f64 / marks.last().map_or(1.0, |m| m.1.max(1e-9));
    for (k, (o, s)) in observers.into_iter().zip(scenes).enumerate() {
        let e = &mut entries[k];
        let dir = ctx.runs.join(&e.label);
        let mut extra = Map::new();
        extra.insert("prefix_of".into(), json!(long.run.sampling));
        extra.insert("collisions".into(), json!(outcome.stats.collisions));
        extra.insert("collisions_per_cpu_second".into(), json!(coll_rate));
        extra.insert("tc".into(), json!(s.tc));
        let info = EngineInfo {
            engine: "edmd".into(),
            engine_version: format!("nutcracker-edmd {}", crate::VERSION),
            wall_seconds: marks[k].0,
            extra,
        };
        crate::report::write_run(&dir, s, &o.finish(), &info)?;
        write_json(
            &dir.join(TIMES),
            &json!({"wall_seconds": marks[k].0, "cpu_seconds": marks[k].1}),
        )?;
        e.status = Status::Run;
        e.wall_seconds = Some(marks[k].0);
        e.cpu_seconds = Some(marks[k].1);
        e.collisions_per_cpu_second = Some(coll_rate);
        e.dir = Some(dir);
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Quantities of a run with calibrated errors (and its own), in a fixed order.
fn quantities(d: &RunData, raw: &RunData) -> Vec<Quantity> {
    let mut q = Vec::new();
    for (s, n) in d.species.iter().enumerate() {
        q.push(Quantity {
            name: format!("Z_{n}"),
            value: d.z_cm[s],
            raw_stderr: raw.z_cm[s].stderr,
        });
    }
    if let (Some(x), Some(r)) = (d.z_ratio, raw.z_ratio) {
        q.push(Quantity {
            name: ratio_name(&d.species),
            value: x,
            raw_stderr: r.stderr,
        });
    }
    if let (Some(x), Some(r)) = (d.delta, raw.delta) {
        q.push(Quantity {
            name: "δ".into(),
            value: x,
            raw_stderr: r.stderr,
        });
    }
    q
}

pub fn ratio_name(species: &[String]) -> String {
    match species {
        [a, b, ..] => format!("Z_{b}/Z_{a}"),
        _ => "Z ratio".into(),
    }
}

fn profile_rel_err(d: &RunData) -> Option<f64> {
    let n = d.profiles.density.first()?;
    let peak = n.iter().map(|e| e.value).fold(0.0, f64::max);
    median(
        n.iter()
            .filter(|e| e.value >= 0.1 * peak && e.value > 0.0)
            .map(|e| e.stderr / e.value)
            .collect(),
    )
}

/// Run the cost study of scene file `file` with `sets`, writing runs under `out/runs/`.
/// Does not write the report (see [`report::write`]).
pub fn study(
    file: &Path,
    sets: &[String],
    out: &Path,
    opts: &Options,
) -> Result<CostStudy, CostError> {
    let start = Instant::now();
    let date = machine::now_utc();
    // The commit the runs start from (read again at the end it would name whatever was
    // checked out meanwhile, not the code that ran).
    let git_commit = machine::git_commit(file.parent().unwrap_or(Path::new(".")));
    let mach = machine::machine();
    let base = Scene::load(file, sets)?;
    let spec = base.compare.clone();
    let use_twin = !spec.twin.is_empty() && !opts.engines.is_empty();
    let mut ref_sets = sets.to_vec();
    if use_twin {
        ref_sets.extend(spec.twin.iter().cloned());
    }
    let reference = Scene::load(file, &ref_sets)?;
    let mut dem_sets = ref_sets.clone();
    dem_sets.extend(spec.dem.iter().cloned());
    if let Some(w) = opts.dem_warmup {
        dem_sets.push(format!("run.warmup={w}"));
    }
    if let Some(s) = opts.dem_sampling {
        dem_sets.push(format!("run.sampling={s}"));
    }
    let dem_scene = Scene::load(file, &dem_sets)?;
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| OutputError::io(&runs, e))?;
    let mut ctx = Ctx {
        runs,
        opts,
        start,
        rates: Rates::default(),
    };
    let mut notes = Vec::new();
    let load = |extra: &[String], base: &[String]| -> Result<(Scene, Vec<String>), CostError> {
        let mut s = base.to_vec();
        s.extend(extra.iter().cloned());
        Ok((Scene::load(file, &s)?, s))
    };
    let mut entries: Vec<Entry> = Vec::new();

    // 1. EDMD probe: seconds per time unit.
    let probe_t = (reference.run.sampling / 100.0).clamp(20.0 * reference.run.interval, 200.0);
    let (ps, pset) = load(&[format!("run.sampling={probe_t}")], &ref_sets)?;
    let mut e = Entry::new("edmd-probe".into(), Study::Probe, "edmd", &ps, pset);
    ctx.execute(&mut e, &ps, Which::Edmd);
    entries.push(e);

    // 2. DEM probes: seconds per step, at the DEM scene's kn.
    // Two blocks: a probe measures speed, not physics.
    let probe_sets = [
        format!("run.warmup={}", 2.0 * dem_scene.run.interval),
        format!("run.sampling={}", (4.0 * dem_scene.run.interval).max(2.0)),
        "run.blocks=2".to_string(),
    ];
    for &eng in &opts.engines {
        let (s, st) = load(&probe_sets, &dem_sets)?;
        let mut e = dem_entry(format!("{}-probe", eng.name()), Study::Probe, eng, &s, st);
        ctx.execute(&mut e, &s, Which::Dem(eng));
        entries.push(e);
    }

    // 3. The EDMD reference and its prefixes.
    let full = reference.run.sampling;
    let mut samplings = opts.samplings.clone().unwrap_or_else(|| {
        [
            500.0, 1000.0, 2000.0, 5000.0, 10_000.0, 20_000.0, 40_000.0, 80_000.0,
        ]
        .into_iter()
        .filter(|&t| t < full)
        .chain([full])
        .collect()
    });
    samplings.sort_by(f64::total_cmp);
    samplings.dedup();
    samplings.retain(|&t| t > 0.0);
    if samplings.is_empty() {
        return Err(CostError::Plan("no EDMD sampling times".into()));
    }
    let mut pre_entries = Vec::new();
    let mut pre_scenes = Vec::new();
    for &t in &samplings {
        let (s, st) = load(&[format!("run.sampling={t}")], &ref_sets)?;
        let mut e = Entry::new(format!("edmd-t{t}"), Study::Sampling, "edmd", &s, st);
        ctx.estimate(&mut e, &s);
        pre_entries.push(e);
        pre_scenes.push(s);
    }
    // Drop the longest prefixes until the run fits half of the budget: the reference
    // must exist, the DEM runs need the rest.
    let cached_all = !opts.fresh
        && pre_entries
            .iter()
            .zip(&pre_scenes)
            .all(|(e, s)| cached(&ctx.runs.join(&e.label), "edmd", &s.hash).is_some());
    let mut keep = pre_entries.len();
    if !cached_all {
        while keep > 1
            && ctx.spent() + pre_entries[keep - 1].estimated_wall.unwrap_or(0.0) > 0.5 * opts.budget
        {
            keep -= 1;
        }
    }
    run_prefixes(&mut ctx, &mut pre_entries[..keep], &pre_scenes[..keep])?;
    let longest = pre_entries[keep - 1].clone();
    ctx.learn(&mut longest.clone());
    entries.extend(pre_entries);
    let ref_label = longest.label.clone();

    // 4. DEM base runs, then everything else, cheapest first.
    let kn0 = dem_scene.dem.kn;
    let spc0 = dem_scene.dem.steps_per_contact;
    let mut todo: Vec<(Entry, Scene, Which)> = Vec::new();
    for &eng in &opts.engines {
        let kns = opts.kns.clone().unwrap_or_else(|| {
            [0.1, 1.0, 10.0, 100.0, 1000.0]
                .iter()
                .map(|f| f * kn0)
                .collect()
        });
        for kn in kns {
            let (s, st) = load(
                &[
                    format!("dem.kn={kn:e}"),
                    format!("dem.steps_per_contact={spc0}"),
                ],
                &dem_sets,
            )?;
            let l = format!("{}-kn{kn:e}-s{spc0}", eng.name());
            todo.push((dem_entry(l, Study::Kn, eng, &s, st), s, Which::Dem(eng)));
        }
        for &spc in &opts.steps {
            if spc == spc0 {
                continue;
            }
            let (s, st) = load(
                &[
                    format!("dem.kn={kn0:e}"),
                    format!("dem.steps_per_contact={spc}"),
                ],
                &dem_sets,
            )?;
            let l = format!("{}-kn{kn0:e}-s{spc}", eng.name());
            todo.push((dem_entry(l, Study::Dt, eng, &s, st), s, Which::Dem(eng)));
        }
    }
    // TC: 0 where the scene allows it, up to the DEM contact time.
    let t_c_dem = entries
        .iter()
        .find(|e| e.study == Study::Probe && e.method != "edmd")
        .and_then(|e| e.t_c_dem)
        .or_else(|| {
            DeckParams::new(&dem_scene, &engine::init::initial_state(&dem_scene), true)
                .ok()
                .map(|p| p.t_c_min)
        });
    let mut tcs = opts.tcs.clone().unwrap_or_else(|| {
        let mut v = vec![0.0, 1e-5, 1e-4, 1e-3];
        v.extend(t_c_dem);
        v
    });
    tcs.sort_by(f64::total_cmp);
    tcs.dedup();
    let tc_sampling = opts.tc_sampling.unwrap_or((full / 4.0).max(samplings[0]));
    for tc in tcs {
        match load(
            &[
                format!("collapse.tc={tc:e}"),
                format!("run.sampling={tc_sampling}"),
            ],
            &ref_sets,
        ) {
            Ok((s, st)) => {
                let l = if tc == 0.0 {
                    "edmd-tc0".into()
                } else {
                    format!("edmd-tc{tc:e}")
                };
                let e = Entry::new(l, Study::Tc, "edmd", &s, st);
                todo.push((e, s, Which::Edmd));
            }
            Err(err) => notes.push(format!(
                "collapse.tc = {tc:e} is refused by the scene: {err}"
            )),
        }
    }
    // Cost against N: short runs of wider copies (cost per time unit, not physics).
    for &k in &opts.sizes {
        let sc = scaled_sets(&reference, k);
        let mut es = sc.clone();
        es.push(format!("run.warmup={}", reference.run.warmup.min(50.0)));
        es.push("run.sampling=50".into());
        let (s, st) = load(&es, &ref_sets)?;
        let e = Entry::new(
            format!("edmd-n{}", s.n_total()),
            Study::Size,
            "edmd",
            &s,
            st,
        );
        todo.push((e, s, Which::Edmd));
        for &eng in &opts.engines {
            let mut ds = scaled_sets(&dem_scene, k);
            ds.extend(probe_sets.iter().cloned());
            let (s, st) = load(&ds, &dem_sets)?;
            let l = format!("{}-n{}", eng.name(), s.n_total());
            todo.push((dem_entry(l, Study::Size, eng, &s, st), s, Which::Dem(eng)));
        }
    }
    // Base DEM runs first (the distance at the scene's own stiffness), then by cost.
    for (e, _, _) in todo.iter_mut() {
        let s = Scene::load(file, &e.sets)?;
        ctx.estimate(e, &s);
    }
    let is_base = |e: &Entry| e.study == Study::Kn && e.kn == Some(kn0);
    todo.sort_by(|a, b| {
        (!is_base(&a.0)).cmp(&!is_base(&b.0)).then(
            a.0.estimated_wall
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.0.estimated_wall.unwrap_or(f64::INFINITY)),
        )
    });
    for (mut e, s, w) in todo {
        ctx.execute(&mut e, &s, w);
        // Planned runs get the latest estimate.
        if e.status == Status::Planned {
            ctx.estimate(&mut e, &s);
        }
        entries.push(e);
    }

    // 5. Analysis.
    let ref_dir = ctx.runs.join(&ref_label);
    let refd = RunData::load(&ref_dir)?;
    let species = refd.species.clone();
    let rname = ratio_name(&species);
    let ref_q = quantities(&refd, &refd);
    let mut versions: Vec<(String, String)> = Vec::new();
    for e in entries.iter_mut() {
        let Some(dir) = e.dir.clone() else { continue };
        let raw = RunData::load(&dir)?;
        if !versions.iter().any(|(m, _)| *m == raw.engine) {
            versions.push((raw.engine.clone(), raw.engine_version.clone()));
        }
        let mut d = raw.clone();
        if e.label != ref_label {
            calibrate_errors(&mut d, &refd);
        }
        e.inflation = d.error_inflation.iter().copied().fold(1.0, f64::max);
        e.quantities = quantities(&d, &raw);
        e.profile_rel_err = profile_rel_err(&d);
        if let Ok(v) = read_summary(&dir) {
            if let (Some(c), Some(cpu)) =
                (v.get("collisions").and_then(|c| c.as_u64()), e.cpu_seconds)
            {
                if e.study != Study::Sampling {
                    e.collisions_per_cpu_second = Some(c as f64 / cpu.max(1e-9));
                }
            }
            if let Some(dt) = v.pointer("/deck/dt").and_then(|x| x.as_f64()) {
                e.dt = Some(dt);
            }
        }
        let comparable = matches!(e.study, Study::Kn | Study::Dt | Study::Tc);
        if comparable {
            for q in &e.quantities {
                if let Some(r) = ref_q.iter().find(|r| r.name == q.name) {
                    let err = q.value.stderr.hypot(r.value.stderr);
                    e.distance.push(Quantity {
                        name: q.name.clone(),
                        value: Estimate::new(q.value.value - r.value.value, err),
                        raw_stderr: q.raw_stderr.hypot(r.raw_stderr),
                    });
                }
            }
        }
    }

    // 5a. The 1/sqrt(t) law on the prefixes' own block errors.
    let interval = reference.run.interval;
    let tau = refd
        .plateau
        .iter()
        .flatten()
        .map(|p| {
            if p.reached {
                p.block_len as f64 * interval
            } else {
                refd.sampling_time
            }
        })
        .fold(0.0, f64::max);
    let t_min = tau * reference.run.blocks as f64;
    if tau >= refd.sampling_time / reference.run.blocks as f64 {
        notes.push(format!(
            "the reference run ({} time units) did not reach a block-error plateau with blocks shorter than the run / {}: errors and the 1/sqrt(t) constant are lower bounds",
            refd.sampling_time, reference.run.blocks
        ));
    }
    let pre: Vec<&Entry> = entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
    let mut laws = Vec::new();
    let names: Vec<String> = ref_q
        .iter()
        .map(|q| q.name.clone())
        .chain(["profile n_A".into()])
        .collect();
    for name in &names {
        let (t, s): (Vec<f64>, Vec<f64>) = pre
            .iter()
            .filter_map(|e| {
                let s = if name == "profile n_A" {
                    e.profile_rel_err
                } else {
                    e.quantity(name).map(|q| q.raw_stderr)
                };
                s.map(|s| (e.sampling, s))
            })
            .unzip();
        laws.push(SamplingLaw {
            quantity: name.clone(),
            law: fit::sqrt_law(&t, &s, t_min),
            t_min,
        });
    }
    let c_edmd = laws
        .iter()
        .find(|l| l.quantity == rname)
        .and_then(|l| l.law.as_ref())
        .map(|l| l.c);
    let mut constants = Vec::new();
    if let Some(c) = c_edmd {
        constants.push(("edmd".to_string(), c));
    }
    for &eng in &opts.engines {
        let c = median(
            entries
                .iter()
                .filter(|e| {
                    e.method == eng.name()
                        && matches!(e.study, Study::Kn | Study::Dt)
                        && e.status.done()
                })
                .filter_map(|e| {
                    e.quantity(&rname)
                        .map(|q| q.value.stderr * e.sampling.sqrt())
                })
                .collect(),
        );
        if let Some(c) = c {
            constants.push((eng.name().to_string(), c));
        }
    }
    let constant = |m: &str| constants.iter().find(|(k, _)| k == m).map(|c| c.1);

    // 5b. Extrapolation to kn → ∞, linear in x = sqrt(kn0 / kn) ∝ t_c.
    let mut extrapolations = Vec::new();
    let mut groups: Vec<(String, Vec<&str>)> = opts
        .engines
        .iter()
        .map(|e| (e.name().to_string(), vec![e.name()]))
        .collect();
    if opts.engines.len() > 1 {
        groups.push((
            "dem (all engines)".into(),
            opts.engines.iter().map(|e| e.name()).collect(),
        ));
    }
    for (gname, members) in &groups {
        let pts: Vec<&Entry> = entries
            .iter()
            .filter(|e| {
                members.contains(&e.method.as_str())
                    && e.study == Study::Kn
                    && e.status.done()
                    && e.steps_per_contact == Some(spc0)
            })
            .collect();
        for r in &ref_q {
            let (x, y): (Vec<f64>, Vec<Estimate>) = pts
                .iter()
                .filter_map(|e| Some(((kn0 / e.kn?).sqrt(), e.quantity(&r.name)?.value)))
                .unzip();
            let line = fit::weighted_line(&x, &y);
            let z = line
                .map(|l| crate::observe::stats::z_score(l.intercept, r.value))
                .unwrap_or(f64::NAN);
            extrapolations.push(Extrapolation {
                method: gname.clone(),
                quantity: r.name.clone(),
                line,
                kn: pts.iter().filter_map(|e| e.kn).collect(),
                edmd: r.value,
                z,
                meets: z.abs() <= 3.0,
            });
        }
    }

    // 5c. Recommendations and the frontier.
    let ref_ratio = ref_q.iter().find(|q| q.name == rname).map(|q| q.value);
    let edmd_rate = longest.cpu_per_time_unit();
    let mut accuracies: Vec<f64> = ref_ratio
        .map(|r| [4.0, 2.0, 1.0, 0.5].iter().map(|f| f * r.stderr).collect())
        .unwrap_or_default();
    if let Some(a) = opts.accuracy {
        accuracies.push(a);
    }
    accuracies.sort_by(|a, b| b.total_cmp(a));
    accuracies.dedup();
    let recommend = |eng: Engine, eps: f64| -> Option<Recommendation> {
        let c = constant(eng.name())?;
        // Bias bound at x = sqrt(kn0/kn): |b| x + 2 σ_b x from the kn fit, else from the
        // base run's distance, scaled ∝ t_c.
        let ex = extrapolations
            .iter()
            .find(|x| x.method == eng.name() && x.quantity == rname)
            .and_then(|x| x.line);
        let base = entries.iter().find(|e| {
            e.method == eng.name() && e.study == Study::Kn && e.kn == Some(kn0) && e.status.done()
        });
        let (slope, how) = match (ex, base.and_then(|b| b.dist(&rname))) {
            (Some(l), _) => (
                l.slope.value.abs() + 2.0 * l.slope.stderr,
                "bias bound (|slope| + 2σ) · sqrt(kn_base/kn) from the weighted fit against sqrt(kn_base/kn)",
            ),
            (None, Some(d)) => (
                d.value.value.abs() + 2.0 * d.value.stderr,
                "bias bound (|distance| + 2σ) of the base run, scaled ∝ t_c ∝ 1/sqrt(kn)",
            ),
            _ => return None,
        };
        // Timestep: the smallest measured steps per contact ≥ gen's limit with no
        // significant change from the finest one.
        let dts: Vec<&Entry> = entries
            .iter()
            .filter(|e| {
                e.method == eng.name()
                    && e.kn == Some(kn0)
                    && matches!(e.study, Study::Kn | Study::Dt)
                    && e.status.done()
            })
            .collect();
        let finest = dts.iter().max_by(|a, b| {
            a.steps_per_contact
                .unwrap_or(0.0)
                .total_cmp(&b.steps_per_contact.unwrap_or(0.0))
        });
        let mut spc = spc0;
        if let Some(f) = finest.and_then(|f| f.quantity(&rname).map(|q| q.value)) {
            // Accepted only with evidence that the change is below ε/4: |Δ| + 2σ_Δ ≤ ε/4.
            let mut ok: Vec<f64> = dts
                .iter()
                .filter(|e| {
                    e.steps_per_contact.unwrap_or(0.0)
                        >= crate::engines::deck::MIN_STEPS_PER_CONTACT
                })
                .filter(|e| {
                    e.quantity(&rname).is_some_and(|q| {
                        let d = (q.value.value - f.value).abs();
                        d + 2.0 * q.value.stderr.hypot(f.stderr) <= eps / 4.0
                    })
                })
                .filter_map(|e| e.steps_per_contact)
                .collect();
            ok.sort_by(f64::total_cmp);
            if let Some(&s) = ok.first() {
                spc = s;
            }
        }
        // The softest kn on a 1–2–5 grid from kn_base up whose bias bound is ≤ ε/2.
        let grid = (0..30).map(|i| [1.0, 2.0, 5.0][i % 3] * 10f64.powi(i as i32 / 3));
        let kn = grid
            .map(|g| g * 10f64.powf(kn0.log10().floor()))
            .filter(|&k| k >= kn0)
            .find(|&k| slope * (kn0 / k).sqrt() <= eps / 2.0)
            .unwrap_or(kn0 * 1e6);
        let bias = slope * (kn0 / kn).sqrt();
        let sigma = (eps * eps - bias * bias).max(0.0).sqrt();
        let t = fit::time_for(c, sigma);
        let sets = [
            dem_sets.clone(),
            vec![
                format!("dem.kn={kn:e}"),
                format!("dem.steps_per_contact={spc}"),
            ],
        ]
        .concat();
        let cpu = Scene::load(file, &sets).ok().and_then(|s| {
            let p = DeckParams::new(&s, &engine::init::initial_state(&s), true).ok()?;
            let steps_per_tu = p.interval_steps as f64 / s.run.interval;
            let per_step = ctx.rates.dem(eng.name(), s.n_total(), kn, 1)?.0;
            Some(per_step * steps_per_tu * (s.run.warmup + t))
        });
        Some(Recommendation {
            engine: eng.name().into(),
            accuracy: eps,
            kn,
            steps_per_contact: spc,
            bias_bound: bias,
            sampling: t,
            cpu_seconds: cpu,
            gen_args: format!("--set dem.kn={kn:e} --set dem.steps_per_contact={spc}"),
            how: format!("{how}; statistics: σ = sqrt(ε² − bias²) with C = {c:.3} (σ·sqrt(t) of this engine's runs, errors calibrated to the reference's plateau)"),
        })
    };
    let mut frontier = Vec::new();
    if let (Some(c), Some(rate)) = (c_edmd, edmd_rate) {
        for &eps in &accuracies {
            let t = fit::time_for(c, eps);
            frontier.push(FrontierRow {
                accuracy: eps,
                edmd_sampling: t,
                edmd_cpu: rate * (reference.run.warmup + t),
                edmd_below_correlation: t < t_min,
                dem: opts
                    .engines
                    .iter()
                    .filter_map(|&e| recommend(e, eps))
                    .collect(),
            });
        }
    }
    let recommendation: Vec<Recommendation> = opts
        .accuracy
        .map(|a| {
            opts.engines
                .iter()
                .filter_map(|&e| recommend(e, a))
                .collect()
        })
        .unwrap_or_default();

    // 5d. Headline: DEM over EDMD cost for the reference's own error on Z_B/Z_A, at a
    // measured kn whose results all agree with the EDMD within 3σ.
    let mut headline = Vec::new();
    if let (Some(r), Some(rate_e), Some(ce)) = (ref_ratio, edmd_rate, c_edmd) {
        for &eng in &opts.engines {
            let Some(cd) = constant(eng.name()) else {
                continue;
            };
            let mut agreeing: Vec<&Entry> = entries
                .iter()
                .filter(|e| {
                    e.method == eng.name()
                        && e.study == Study::Kn
                        && e.status.done()
                        && !e.distance.is_empty()
                        && e.distance
                            .iter()
                            .all(|d| (d.value.value / d.value.stderr).abs() <= 3.0)
                })
                .collect();
            // The scene's own DEM stiffness when it agrees, else the softest that does.
            agreeing.sort_by(|a, b| {
                (a.kn != Some(kn0))
                    .cmp(&(b.kn != Some(kn0)))
                    .then(a.kn.unwrap_or(0.0).total_cmp(&b.kn.unwrap_or(0.0)))
            });
            let Some(e) = agreeing.first() else {
                notes.push(format!("{}: no measured stiffness agrees with the EDMD within 3σ on every quantity; no headline", eng.name()));
                continue;
            };
            let Some(rate_d) = e.cpu_per_time_unit() else {
                continue;
            };
            let eps = r.stderr;
            let td = fit::time_for(cd, eps);
            let te = fit::time_for(ce, eps);
            let dem_cpu = rate_d * (e.warmup + td);
            let edmd_cpu = rate_e * (reference.run.warmup + te);
            headline.push(Headline {
                engine: eng.name().into(),
                kn: e.kn.unwrap_or(0.0),
                steps_per_contact: e.steps_per_contact.unwrap_or(0.0),
                accuracy: eps,
                dem_sampling: td,
                dem_cpu,
                edmd_cpu,
                ratio: dem_cpu / edmd_cpu,
                per_time_unit_ratio: rate_d / rate_e,
                how: format!(
                    "ε = the reference's own error on {rname}; each method's CPU s per time unit (run {} and {}) × (warm-up + (C/ε)²), C_edmd = {ce:.3}, C_{} = {cd:.3}",
                    e.label, ref_label, eng.name()
                ),
            });
        }
    }
    if use_twin {
        notes.push(format!(
            "the EDMD reference and every DEM run use the twin scene ({}), which the EDMD shows equivalent to the scene (`nutcracker compare`)",
            spec.twin.join(", ")
        ));
    }
    notes.push("EDMD sampling points are prefixes of one run: their errors are correlated, each is computed from its own samples only".into());
    notes.push("cost = CPU seconds of the run (engine, dump parsing, observation); on an unloaded core it equals wall time — the machine is shared, so wall seconds are listed but not used".into());
    let mut dem_hash = dem_scene.hash.clone();
    if opts.engines.is_empty() {
        dem_hash.clear();
    }
    Ok(CostStudy {
        nutcracker_version: crate::VERSION.into(),
        git_commit,
        date,
        machine: mach,
        load_average_end: machine::load_average(),
        scene_file: file.display().to_string(),
        scene_name: base.name.clone(),
        scene_hash: base.hash.clone(),
        command_sets: sets.to_vec(),
        reference_sets: ref_sets,
        dem_sets,
        reference_hash: reference.hash.clone(),
        dem_hash,
        budget: opts.budget,
        wall_seconds: ctx.spent(),
        species,
        entries,
        laws,
        error_constants: constants,
        extrapolations,
        frontier,
        recommendation,
        headline,
        engine_versions: versions,
        notes,
    })
    .map(|mut s| {
        s.entries.iter_mut().for_each(|e| {
            if e.status == Status::Planned && e.note.is_empty() {
                e.note = match e.estimated_cpu {
                    Some(c) => format!("planned, not run, estimated {c:.0} s"),
                    None => "planned, not run (no rate measured)".into(),
                };
            }
        });
        s
    })
}
