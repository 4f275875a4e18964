//! Execution of a cost study's plan: probes first, then the EDMD prefixes (as many as fit
//! half of the budget), then the other runs, base DEM runs first and then cheapest first.
//! Runs run one at a time so that their timings are not disturbed by each other; a run
//! that does not fit the budget stays planned with an estimate.

use super::plan::{Plan, Planned, Scenes};
use super::{CostError, Entry, Options, Status, Study};
use crate::base::io::{write_json, OutputError};
use crate::base::machine;
use crate::base::EngineId;
use crate::engine::{self, SimOptions};
use crate::observe::profiles::Observer;
use crate::observe::record::{EngineInfo, Extras, RunDir, RunSummary};
use crate::run::{self, Which};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub(super) const TIMES: &str = "cost-times.json";

/// `cost-times.json` beside a run: what the study measured of it (the run's own summary
/// does not hold CPU time).
#[derive(Serialize, Deserialize)]
struct Times {
    cpu_seconds: f64,
    wall_seconds: f64,
}

/// Measured rates that turn a planned run into an estimated time.
#[derive(Default)]
pub(super) struct Rates {
    /// (N, CPU s per time unit, wall s per time unit).
    edmd: Vec<(usize, f64, f64)>,
    /// (engine, N, kn, CPU s per step, wall s per step).
    dem: Vec<(EngineId, usize, f64, f64, f64)>,
}

impl Rates {
    fn edmd(&self, n: usize, time: f64) -> Option<(f64, f64)> {
        let d = |m: usize| ((n as f64) / (m as f64)).ln().abs();
        let &(m, c, w) = self.edmd.iter().min_by(|a, b| d(a.0).total_cmp(&d(b.0)))?;
        // Collisions per time unit grow in proportion to N at fixed density.
        let s = n as f64 / m as f64 * time;
        Some((c * s, w * s))
    }

    pub(super) fn dem(
        &self,
        engine: EngineId,
        n: usize,
        kn: f64,
        steps: u64,
    ) -> Option<(f64, f64)> {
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

/// What execution leaves for the analysis.
pub(super) struct Executed {
    /// The plan's scenes, handed back.
    pub scenes: Option<Scenes>,
    /// Probes, prefixes, then the other runs in the order they were executed.
    pub entries: Vec<Entry>,
    /// The longest EDMD prefix that ran: the reference.
    pub longest: Entry,
}

/// A complete run directory of `engine` with scene hash `hash`, and its recorded times.
fn cached(dir: &Path, engine: EngineId, hash: &str) -> Option<(f64, f64)> {
    if !RunDir::new(dir).complete()?.made_by(engine, hash) {
        return None;
    }
    let t: Times = serde_json::from_str(&std::fs::read_to_string(dir.join(TIMES)).ok()?).ok()?;
    Some((t.wall_seconds, t.cpu_seconds))
}

pub(super) fn read_summary(dir: &Path) -> Result<RunSummary, CostError> {
    RunDir::new(dir)
        .load()
        .map_err(|e| CostError::Plan(e.to_string()))
}

pub(super) struct Ctx<'a> {
    pub runs: PathBuf,
    pub opts: &'a Options,
    pub start: Instant,
    pub rates: Rates,
}

/// Run the plan under `out/runs/`.
pub(super) fn execute<'a>(
    plan: Plan,
    opts: &'a Options,
    out: &Path,
    start: Instant,
) -> Result<(Executed, Ctx<'a>), CostError> {
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| OutputError::io(&runs, e))?;
    let mut ctx = Ctx {
        runs,
        opts,
        start,
        rates: Rates::default(),
    };
    let Plan {
        scenes,
        probes,
        prefixes,
        runs: todo,
        kn0,
        ..
    } = plan;
    let mut entries: Vec<Entry> = Vec::new();
    for Planned {
        mut entry,
        scene,
        which,
    } in probes
    {
        ctx.execute(&mut entry, &scene, which)?;
        entries.push(entry);
    }
    let (mut pre_entries, pre_scenes): (Vec<Entry>, Vec<Scene>) = prefixes
        .into_iter()
        .map(|mut p| {
            ctx.estimate(&mut p.entry, &p.scene);
            (p.entry, p.scene)
        })
        .unzip();
    // Drop the longest prefixes until the run fits half of the budget: the reference
    // must exist, the DEM runs need the rest.
    let cached_all = !opts.fresh
        && pre_entries
            .iter()
            .zip(&pre_scenes)
            .all(|(e, s)| cached(&ctx.runs.join(&e.label), EngineId::Edmd, &s.hash).is_some());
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

    // Base DEM runs first (the distance at the scene's own stiffness), then by cost.
    let mut todo = todo;
    for p in todo.iter_mut() {
        ctx.estimate(&mut p.entry, &p.scene);
    }
    let is_base = |e: &Entry| e.study == Study::Kn && e.kn == Some(kn0);
    todo.sort_by(|a, b| {
        (!is_base(&a.entry)).cmp(&!is_base(&b.entry)).then(
            a.entry
                .estimated_wall
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.entry.estimated_wall.unwrap_or(f64::INFINITY)),
        )
    });
    for Planned {
        mut entry,
        scene,
        which,
    } in todo
    {
        ctx.execute(&mut entry, &scene, which)?;
        // Planned runs get the latest estimate.
        if entry.status == Status::Planned {
            ctx.estimate(&mut entry, &scene);
        }
        entries.push(entry);
    }
    Ok((
        Executed {
            scenes: Some(scenes),
            entries,
            longest,
        },
        ctx,
    ))
}

impl Ctx<'_> {
    pub(super) fn spent(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn say(&self, msg: &str) {
        if self.opts.progress {
            eprintln!("[{:6.0} s] {msg}", self.spent());
        }
    }

    fn estimate(&self, e: &mut Entry, scene: &Scene) {
        let est = match e.method {
            EngineId::Edmd => self.rates.edmd(e.n, e.warmup + e.sampling),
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

    /// Reuse a complete run directory of this entry's scene, if there is one.
    fn reuse(&mut self, e: &mut Entry, dir: &Path, engine: EngineId, hash: &str) -> bool {
        if self.opts.fresh {
            return false;
        }
        let Some((w, c)) = cached(dir, engine, hash) else {
            return false;
        };
        e.status = Status::Reused;
        e.wall_seconds = Some(w);
        e.cpu_seconds = Some(c);
        e.dir = Some(dir.to_path_buf());
        self.learn(e);
        true
    }

    /// Run (or reuse) one planned entry if it fits; fill its times and rates. A failed
    /// run is recorded as failed (the study explores decks that may fail), but for a
    /// DEM probe that timed out ([`CostError::ProbeTimeout`]).
    fn execute(&mut self, e: &mut Entry, scene: &Scene, which: Which) -> Result<(), CostError> {
        self.estimate(e, scene);
        let dir = self.runs.join(&e.label);
        if self.reuse(e, &dir, which.id(), scene.run_hash(which.id())) {
            return Ok(());
        }
        if !self.fits(e) {
            e.status = Status::Planned;
            return Ok(());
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
                let times = Times {
                    cpu_seconds: cpu,
                    wall_seconds: wall,
                };
                let _ = write_json(&dir.join(TIMES), &times);
                e.status = Status::Run;
                e.wall_seconds = Some(wall);
                e.cpu_seconds = Some(cpu);
                e.dir = Some(dir);
                self.learn(e);
            }
            Err(err) => {
                if e.study == Study::Probe
                    && matches!(
                        err,
                        run::RunError::Dem(crate::engines::EngineError::Timeout { .. })
                    )
                {
                    return Err(CostError::ProbeTimeout {
                        label: e.label.clone(),
                        engine: which.id().to_string(),
                        source: Box::new(err),
                    });
                }
                e.status = Status::Failed;
                e.note = err.to_string().lines().next().unwrap_or("").to_string();
                self.say(&format!("{} failed: {}", e.label, e.note));
            }
        }
        Ok(())
    }

    fn learn(&mut self, e: &mut Entry) {
        let (Some(c), Some(w)) = (e.cpu_seconds, e.wall_seconds) else {
            return;
        };
        // The CPU clock ticks every 10 ms: a shorter run (a fast probe) reads 0 and would
        // estimate every run free; time it by the wall clock instead.
        let c = if c < 0.01 { w } else { c };
        if e.method == EngineId::Edmd {
            let t = e.warmup + e.sampling;
            self.rates.edmd.push((e.n, c / t, w / t));
        } else if let Some(dir) = &e.dir {
            // The deck's own step count and timestep, as run.
            if let Ok(v) = read_summary(dir) {
                let steps = v.extra.steps;
                if let Some(s) = steps.filter(|&s| s > 0) {
                    e.dem_steps = Some(s);
                    self.rates.dem.push((
                        e.method,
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

/// EDMD prefixes: one run of the longest sampling, observed by one observer per sampling
/// time, each seeing only the samples of its own prefix — the same samples a separate
/// run of that length gives (the EDMD is deterministic, and sampling does not perturb
/// the dynamics) — and timed when its last sample arrives.
fn run_prefixes(ctx: &mut Ctx, entries: &mut [Entry], scenes: &[Scene]) -> Result<(), CostError> {
    let all_cached = !ctx.opts.fresh
        && entries
            .iter()
            .zip(scenes)
            .all(|(e, s)| cached(&ctx.runs.join(&e.label), EngineId::Edmd, &s.hash).is_some());
    if all_cached {
        for (e, s) in entries.iter_mut().zip(scenes) {
            let dir = ctx.runs.join(&e.label);
            let (w, c) = cached(&dir, EngineId::Edmd, &s.hash).expect("checked");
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
        let extra = Extras {
            prefix_of: Some(long.run.sampling),
            collisions: Some(outcome.stats.collisions),
            collisions_per_cpu_second: Some(coll_rate),
            tc: Some(s.tc),
            ..Default::default()
        };
        let info = EngineInfo {
            engine: EngineId::Edmd,
            engine_version: format!("nutcracker-edmd {}", crate::VERSION),
            wall_seconds: marks[k].0,
            extra,
        };
        RunDir::new(&dir).write(s, &o.finish(), &info)?;
        let times = Times {
            cpu_seconds: marks[k].1,
            wall_seconds: marks[k].0,
        };
        write_json(&dir.join(TIMES), &times)?;
        e.status = Status::Run;
        e.wall_seconds = Some(marks[k].0);
        e.cpu_seconds = Some(marks[k].1);
        e.collisions_per_cpu_second = Some(coll_rate);
        e.dir = Some(dir);
    }
    Ok(())
}
