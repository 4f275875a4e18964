//! `nutcracker compare`: plan the runs of a scene (EDMD on the scene; if the scene names a
//! twin, EDMD on the twin and the DEM engines on the twin), run them in parallel on the
//! local cores (reusing complete earlier runs of the same scene hash unless `fresh`),
//! then compare every pair and collect the discrepancies.

use crate::base::io::{atomic_write, OutputError};
use crate::base::EngineId;
use crate::compare::bias::floor_energy_deficit;
use crate::compare::matched::{alpha, compare_matched};
/// The record's types, kept here for callers outside the library.
pub use crate::compare::record::{Comparison, Discrepancy, Mdd, Role, RunEntry};
use crate::compare::{compare_runs_with, verdict, PairComparison, RunData};
use crate::observe::record::RunDir;
use crate::run::{self, Which};
use crate::scene::{Scene, SceneError};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{label}: {source}")]
    Run {
        label: String,
        #[source]
        source: run::RunError,
    },
    #[error(transparent)]
    Load(#[from] crate::compare::data::LoadError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{0}")]
    Plan(String),
}

pub struct Options {
    /// Engines to run (overrides the scene's `compare.engines`).
    pub engines: Option<Vec<String>>,
    pub tolerance: Option<f64>,
    /// Rerun even when a complete run of the same scene hash exists.
    pub fresh: bool,
    /// Runs at once (default: the number of cores).
    pub jobs: usize,
    pub progress: bool,
    pub timeout: std::time::Duration,
    pub force: bool,
    /// `KEY=VALUE` overrides applied to the DEM runs only, after `compare.dem` — an
    /// error injected on purpose (calibration); the matched EDMD runs without them.
    pub inject: Vec<String>,
    /// Run the EDMD in place of each DEM engine (label `edmd-as-<engine>`, the DEM's
    /// protocol and injections, its own seeds): the null hypothesis then holds exactly,
    /// so what the report flags measures the harness's statistics alone (calibration).
    pub stand_in: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            engines: None,
            tolerance: None,
            fresh: false,
            jobs: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            progress: false,
            timeout: std::time::Duration::from_secs(6 * 3600),
            force: false,
            inject: vec![],
            stand_in: false,
        }
    }
}

struct Task {
    label: String,
    which: Which,
    /// Judged as a DEM run (a DEM engine, or the EDMD standing in for one).
    dem_side: bool,
    role: Role,
    scene: Scene,
    sets: Vec<String>,
    replicas: usize,
}

pub const METHOD: &str = "Verdict by matched protocol: the EDMD also runs the DEM's exact protocol (same scene, initial lattice recipe, warm-up, window, sample interval) as K independent replicas (seeds init.seed + k); each DEM run is one more draw from that distribution under the null hypothesis, so z = (x_DEM − mean_EDMD)/(s·sqrt(1/K_DEM + 1/K)), s the replicas' run-to-run spread, a Student t with K − 1 degrees of freedom turned into the normal deviate of equal tail (exact, statrs); a discrepancy when |z| exceeds the tolerance. DEM engines against each other the same way. \
Profiles: per-bin deviates the same way on bins holding >= 2% of the EDMD's peak density; chi2 = sum z^2 mapped to a normal deviate z_chi (exact chi2 tails, both sides): a discrepancy when z_chi > tolerance, 'errors overstated: no power' when z_chi < -tolerance (bins are treated as independent; the calibration measures what that costs). \
Power: minimal detectable difference MDD = (t_{1-a/2} + t_{0.8})·sigma at the tolerance's two-sided rate a and 80% power; for profiles the smallest uniform relative offset the chi2 test sees at 80% power (Patnaik's non-central chi2). \
Stationarity: each run's scalars carry a drift test (first vs second half of the window, tau-based errors); the matched EDMD ensemble is compared with the EDMD's long steady-state run: a difference means the DEM window still holds the transient, reported as 'DEM too short: not stationary', never as a physics discrepancy. \
Steady-state pairs (DEM vs the long EDMD run, errors from blocks scaled to the tau-based error) are shown for information. \
Verdicts: sandwich when n_B has maxima below and above A's maximum, each 2 sigma above the dip between them; otherwise B on top / at the bottom when the 95% interval of Z_B/Z_A lies above / below 1, else mixed; a DEM verdict that none of the matched EDMD replicas gives, and that differs from theirs on average, is a discrepancy.";

/// A complete run of this version, engine, scene and replica count (reused as it is).
fn completed(dir: &Path, engine: EngineId, hash: &str, replicas: usize) -> bool {
    RunDir::new(dir).complete().is_some_and(|s| {
        s.made_by(engine, hash)
            && s.nutcracker_version == crate::VERSION
            && s.extra.replicas.as_ref().map(|r| r.count) == Some(replicas)
    })
}

/// Run the comparison of the scene file `file` with `sets`, writing runs under
/// `out/runs/`. Does not write the report (see [`crate::report::compare`]).
pub fn compare(
    file: &Path,
    sets: &[String],
    out: &Path,
    opts: &Options,
) -> Result<(Comparison, Vec<RunData>), CompareError> {
    let t0 = Instant::now();
    let scene = Scene::load(file, sets)?;
    let spec = scene.compare.clone();
    let engines: Vec<EngineId> = match &opts.engines {
        Some(names) => names
            .iter()
            .map(|e| e.parse())
            .collect::<Result<_, _>>()
            .map_err(CompareError::Plan)?,
        None => spec.engines.clone(),
    };
    let tol = opts.tolerance.unwrap_or(spec.tolerance);
    if !(tol > 0.0 && tol.is_finite()) {
        return Err(CompareError::Plan(format!(
            "tolerance must be a positive number, got {tol}"
        )));
    }
    let (tasks, use_twin) = plan_tasks(file, sets, &scene, &engines, &opts.inject, opts.stand_in)?;
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).map_err(|e| OutputError::io(&runs_dir, e))?;
    let reused = run_tasks(&tasks, &runs_dir, opts)?;
    let data: Vec<RunData> = tasks
        .iter()
        .map(|t| RunData::load(&runs_dir.join(&t.label)))
        .collect::<Result<_, _>>()?;
    let idx = |l: &str| tasks.iter().position(|t| t.label == l);
    let reference = if use_twin {
        idx("edmd-twin")
    } else {
        idx("edmd")
    };
    let matched_idx = idx("edmd-matched");
    let mut notes = lower_bound_notes(&data);
    let (verdict_counts, matched_reps) = matched_verdicts(&runs_dir, &tasks, matched_idx);
    let entries = run_entries(&tasks, &data, &reused, matched_idx, &verdict_counts);
    let dem_idx: Vec<usize> = (0..tasks.len()).filter(|&k| tasks[k].dem_side).collect();
    let pairs = steady_state_pairs(&tasks, &data, reference, &dem_idx, tol, &matched_reps);
    let matched = matched_pairs(&tasks, &data, matched_idx, &dem_idx, tol, &matched_reps);
    let mut stationarity_failures = Vec::new();
    let protocol_check = protocol_check(
        &tasks,
        &data,
        reference,
        matched_idx,
        tol,
        &matched_reps,
        &mut stationarity_failures,
    );
    let drift_tests = dem_drift(
        &tasks,
        &data,
        &dem_idx,
        &runs_dir,
        &matched_reps,
        tol,
        &mut stationarity_failures,
    );
    let twin_check = twin_check(
        &tasks,
        &data,
        idx("edmd"),
        idx("edmd-twin"),
        tol,
        &matched_reps,
        &mut notes,
    );
    let k_matched = matched_idx.map_or(0, |m| data[m].replicas);
    let mut discrepancies = judge_pairs(
        &matched,
        &entries,
        &verdict_counts,
        k_matched,
        data.first().map_or(&[][..], |d| &d.species),
        tol,
        &mut notes,
    );
    if let Some(t) = &twin_check {
        twin_discrepancies(t, &mut discrepancies);
    }
    let mdd = verdict_power(&matched);
    tc_notes(&tasks, &data, &mdd, &mut notes);
    let tests: usize = matched
        .iter()
        .map(|p| p.scalars.len() + p.profiles.len())
        .sum::<usize>()
        + matched.len()
        + drift_tests
        + protocol_check.as_ref().map_or(0, |p| p.scalars.len());
    let a1 = alpha(tol);
    let family = 1.0 - (1.0 - a1).powi(tests as i32);
    let stationary = stationarity_failures.is_empty();
    let headline = headline_text(
        &matched,
        &mdd,
        &discrepancies,
        &stationarity_failures,
        k_matched,
        tol,
    );
    let c = Comparison {
        nutcracker_version: crate::VERSION.into(),
        scene_file: file.display().to_string(),
        scene_name: scene.name.clone(),
        scene_hash: scene.hash.clone(),
        command_sets: sets.to_vec(),
        twin_sets: if use_twin { spec.twin.clone() } else { vec![] },
        dem_sets: spec.dem.clone(),
        tolerance: tol,
        agree: discrepancies.is_empty() && stationary,
        runs: entries,
        twin_check,
        matched,
        protocol_check,
        stationary,
        stationarity_failures,
        mdd,
        headline,
        tests,
        family_false_alarm_rate: family,
        pairs,
        discrepancies,
        notes,
        method: METHOD.into(),
        wall_seconds: t0.elapsed().as_secs_f64(),
        species: scene.species.iter().map(|s| s.name.clone()).collect(),
    };
    Ok((c, data))
}

/// The runs of a comparison: each DEM engine (on the twin when the scene names one), the
/// EDMD on the scene, on the twin, and the matched replicas of the DEM's protocol; and
/// whether the twin is used.
fn plan_tasks(
    file: &Path,
    sets: &[String],
    scene: &Scene,
    engines: &[EngineId],
    inject: &[String],
    stand_in: bool,
) -> Result<(Vec<Task>, bool), CompareError> {
    let spec = &scene.compare;
    let dem: Vec<EngineId> = engines.iter().copied().filter(|e| e.is_dem()).collect();
    let use_twin = !spec.twin.is_empty() && !dem.is_empty();
    let mut twin_sets: Vec<String> = sets.to_vec();
    if use_twin {
        twin_sets.extend(spec.twin.iter().cloned());
    }
    let mut dem_sets = twin_sets.clone();
    // A DEM deck warms up for a fixed time; the matched EDMD must do the same.
    if scene.run.auto_warmup.is_some() {
        dem_sets.push("run.equilibrate=fixed".into());
    }
    dem_sets.extend(spec.dem.iter().cloned());
    let mut injected_sets = dem_sets.clone();
    injected_sets.extend(inject.iter().cloned());
    let mut tasks = Vec::new();
    for e in &dem {
        let (label, which) = if stand_in {
            (format!("edmd-as-{}", e.name()), Which::Edmd)
        } else {
            (e.name().to_string(), Which::from(*e))
        };
        tasks.push(Task {
            label,
            which,
            dem_side: true,
            role: if use_twin { Role::Twin } else { Role::Scene },
            scene: Scene::load(file, &injected_sets)?,
            sets: injected_sets.clone(),
            replicas: spec.dem_replicas,
        });
    }
    // The matched replicas take the seeds after the DEM's (init.seed + K_DEM + k), so no
    // replica starts from a DEM run's initial state.
    let dem_scene = Scene::load(file, &dem_sets)?;
    let mut matched_sets = dem_sets.clone();
    matched_sets.push(format!(
        "init.seed={}",
        dem_scene.init.seed.wrapping_add(spec.dem_replicas as u64)
    ));
    if engines.contains(&EngineId::Edmd) || !dem.is_empty() {
        // The DEM runs are judged against the EDMD of their own scene, so an EDMD run
        // of it exists whenever a DEM engine runs.
        tasks.push(Task {
            label: "edmd".into(),
            which: Which::Edmd,
            dem_side: false,
            role: Role::Scene,
            scene: scene.clone(),
            sets: sets.to_vec(),
            replicas: 1,
        });
        if use_twin {
            tasks.push(Task {
                label: "edmd-twin".into(),
                which: Which::Edmd,
                dem_side: false,
                role: Role::Twin,
                scene: Scene::load(file, &twin_sets)?,
                sets: twin_sets.clone(),
                replicas: 1,
            });
        }
        if !dem.is_empty() {
            // The DEM's exact protocol, many times: what the DEM runs are judged against.
            tasks.push(Task {
                label: "edmd-matched".into(),
                which: Which::Edmd,
                dem_side: false,
                role: if use_twin { Role::Twin } else { Role::Scene },
                scene: Scene::load(file, &matched_sets)?,
                sets: matched_sets.clone(),
                replicas: spec.matched_replicas,
            });
        }
    }
    Ok((tasks, use_twin))
}

/// Runs the tasks on `opts.jobs` threads, longest first; for each, whether an earlier
/// complete run was reused.
fn run_tasks(tasks: &[Task], runs_dir: &Path, opts: &Options) -> Result<Vec<bool>, CompareError> {
    let multi = indicatif::MultiProgress::new();
    if !opts.progress {
        multi.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // Longest first: DEM runs, then EDMD.
    let queue: Mutex<Vec<(usize, &Task)>> = Mutex::new(tasks.iter().enumerate().rev().collect());
    let results: Mutex<Vec<Option<Result<bool, CompareError>>>> =
        Mutex::new((0..tasks.len()).map(|_| None).collect());
    let jobs = opts.jobs.clamp(1, tasks.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let next = queue.lock().expect("queue").pop();
                let Some((i, t)) = next else { break };
                let r = run_task(t, &runs_dir, opts, &multi);
                // One failed run fails the comparison: start no more (a DEM timeout
                // would otherwise wait for every queued EDMD run before it is told).
                if r.is_err() {
                    queue.lock().expect("queue").clear();
                }
                results.lock().expect("results")[i] = Some(r);
            });
        }
    });
    let results = results.into_inner().expect("results");
    let mut reused = Vec::new();
    let mut not_run = None;
    for (t, r) in tasks.iter().zip(results) {
        match r {
            Some(Ok(b)) => reused.push(b),
            Some(Err(e)) => return Err(e),
            None => not_run = not_run.or(Some(t.label.clone())),
        }
    }
    if let Some(label) = not_run {
        return Err(CompareError::Plan(format!("{label}: not run")));
    }
    Ok(reused)
}

/// Notes on single runs whose windows are too short for their errors to be more than
/// lower bounds.
/// A note for each EDMD run whose TC model shifts its temperatures by a third of the
/// smallest relative difference the temperature tests could detect, or more: the
/// EDMD side then carries a model error the verdict may see.
fn tc_notes(tasks: &[Task], data: &[RunData], mdd: &[Mdd], notes: &mut Vec<String>) {
    let smallest = mdd
        .iter()
        .filter(|m| m.quantity.starts_with("T_") && m.rel.is_finite() && m.rel > 0.0)
        .map(|m| m.rel)
        .fold(f64::INFINITY, f64::min);
    if !smallest.is_finite() {
        return;
    }
    for (t, d) in tasks.iter().zip(data) {
        let (Some(kept), Some(tc)) = (d.tc_kept, d.tc) else {
            continue;
        };
        let bias = crate::compare::record::TC_BIAS_PER_KEPT * kept;
        if bias >= smallest / 3.0 {
            notes.push(format!(
                "{}: the TC model (collapse.tc = {tc:e}) kept {:.2} % of the collisional dissipation, which raises the EDMD's temperatures by about {:.2} %, against a smallest detectable temperature difference of {:.2} %: lower collapse.tc until the kept fraction is negligible",
                t.label,
                100.0 * kept,
                100.0 * bias,
                100.0 * smallest
            ));
        }
    }
}

fn lower_bound_notes(data: &[RunData]) -> Vec<String> {
    let mut notes = Vec::new();
    for d in data {
        let lb: Vec<&str> = d
            .stationarity
            .iter()
            .filter(|(_, _, lb)| *lb)
            .map(|(n, _, _)| n.as_str())
            .collect();
        if d.replicas == 1 && !lb.is_empty() {
            notes.push(format!(
                "{} ({:.0} time units): the window spans fewer than 50 correlation times of {}; their single-run errors are lower bounds",
                d.engine,
                d.sampling_time,
                lb.join(", ")
            ));
        }
    }
    notes
}

/// The matched replicas one by one, and how many of them gave each verdict.
fn matched_verdicts(
    runs_dir: &Path,
    tasks: &[Task],
    matched_idx: Option<usize>,
) -> (Vec<(String, usize)>, Vec<RunData>) {
    // The matched replicas, one by one: their verdicts and their bin correlations.
    let mut verdict_counts: Vec<(String, usize)> = Vec::new();
    let mut matched_reps: Vec<RunData> = Vec::new();
    if let Some(m) = matched_idx {
        for r in load_replicas(&runs_dir.join(&tasks[m].label)) {
            matched_reps.push(r.clone());
            if r.species.len() < 2 {
                continue;
            }
            if let Some(v) = verdict(
                r.z_ratio,
                &r.profiles.z,
                &r.profiles.density[0],
                &r.profiles.density[1],
            ) {
                match verdict_counts.iter_mut().find(|(l, _)| *l == v.label) {
                    Some(c) => c.1 += 1,
                    None => verdict_counts.push((v.label.clone(), 1)),
                }
            }
        }
    }
    (verdict_counts, matched_reps)
}

/// The report's entry for each run, with its verdict.
fn run_entries(
    tasks: &[Task],
    data: &[RunData],
    reused: &[bool],
    matched_idx: Option<usize>,
    verdict_counts: &[(String, usize)],
) -> Vec<RunEntry> {
    // Runs and their verdicts.
    let mut entries = Vec::new();
    for (k, t) in tasks.iter().enumerate() {
        let d = &data[k];
        let v = if d.species.len() >= 2 {
            verdict(
                d.z_ratio,
                &d.profiles.z,
                &d.profiles.density[0],
                &d.profiles.density[1],
            )
        } else {
            None
        };
        let deficit = floor_deficits(t, d);
        entries.push(RunEntry {
            label: t.label.clone(),
            engine: d.engine,
            engine_version: d.engine_version.clone(),
            role: t.role,
            sets: t.sets.clone(),
            dir: format!("runs/{}", t.label),
            scene_hash: d.scene_hash.clone(),
            sampling_time: d.sampling_time,
            wall_seconds: d.wall_seconds,
            reused: reused[k],
            deck: d.deck.clone(),
            error_inflation: d.error_inflation.clone(),
            replicas: d.replicas,
            stationary: d.stationary(),
            drifting: d.drifting(),
            verdict: v,
            verdict_counts: if Some(k) == matched_idx {
                verdict_counts.to_vec()
            } else {
                vec![]
            },
            floor_energy_deficit: deficit,
            stored_energy_fraction: d.stored_fraction.clone(),
            tc_kept_dissipation: d.tc_kept,
        });
    }
    entries
}

/// The soft floor's energy deficit per species for a DEM run on a moving floor (empty
/// otherwise).
fn floor_deficits(t: &Task, d: &RunData) -> Vec<f64> {
    let mut deficit = Vec::new();
    if let (Which::Dem(_), Some(f)) = (t.which, t.scene.floor.as_ref()) {
        if f.moving() {
            let kn = t.scene.dem.kn;
            let dt = d
                .deck
                .as_ref()
                .and_then(|p| p.get("dt"))
                .and_then(|v| v.as_f64())
                .unwrap_or(0.0);
            if dt > 0.0 {
                let speed = f.amplitude * f.omega;
                for sp in &t.scene.species {
                    deficit.push(floor_energy_deficit(
                        f,
                        t.scene.gravity,
                        sp.mass,
                        kn,
                        dt,
                        &[0.5 * speed, speed, 2.0 * speed],
                        64,
                    ));
                }
            }
        }
    }
    deficit
}

/// Steady state (informative): each DEM engine against the long EDMD run.
fn steady_state_pairs(
    tasks: &[Task],
    data: &[RunData],
    reference: Option<usize>,
    dem_idx: &[usize],
    tol: f64,
    matched_reps: &[RunData],
) -> Vec<PairComparison> {
    let mut pairs = Vec::new();
    if let Some(r) = reference {
        for &k in dem_idx {
            pairs.push(compare_runs_with(
                &data[r],
                &data[k],
                &tasks[r].label,
                &tasks[k].label,
                f64::NEG_INFINITY,
                tol,
                matched_reps,
            ));
        }
    }
    pairs
}

/// The verdict's pairs: each DEM engine against the matched replicas, and the DEM
/// engines against each other.
fn matched_pairs(
    tasks: &[Task],
    data: &[RunData],
    matched_idx: Option<usize>,
    dem_idx: &[usize],
    tol: f64,
    matched_reps: &[RunData],
) -> Vec<PairComparison> {
    let mut matched = Vec::new();
    if let Some(m) = matched_idx {
        for &k in dem_idx {
            matched.push(compare_matched(
                &data[m],
                &data[k],
                &data[m],
                matched_reps,
                &tasks[m].label,
                &tasks[k].label,
                tol,
            ));
        }
        for (x, &i) in dem_idx.iter().enumerate() {
            for &j in &dem_idx[x + 1..] {
                matched.push(compare_matched(
                    &data[i],
                    &data[j],
                    &data[m],
                    matched_reps,
                    &tasks[i].label,
                    &tasks[j].label,
                    tol,
                ));
            }
        }
    }
    matched
}

/// Whether the DEM's window is in the steady state: the matched ensemble against the long
/// run (a failure is added to `failures`).
fn protocol_check(
    tasks: &[Task],
    data: &[RunData],
    reference: Option<usize>,
    matched_idx: Option<usize>,
    tol: f64,
    matched_reps: &[RunData],
    stationarity_failures: &mut Vec<String>,
) -> Option<PairComparison> {
    match (reference, matched_idx) {
        (Some(r), Some(m)) => {
            let pc = compare_runs_with(
                &data[r],
                &data[m],
                &tasks[r].label,
                &tasks[m].label,
                f64::NEG_INFINITY,
                tol,
                matched_reps,
            );
            let off: Vec<String> = pc
                .scalars
                .iter()
                .filter(|s| s.beyond)
                .map(|s| {
                    format!(
                        "{} {:.4} ± {:.4} in the window vs {:.4} ± {:.4} in the steady state (z = {:.1})",
                        s.name, s.b.value, s.b.stderr, s.a.value, s.a.stderr, s.z
                    )
                })
                .collect();
            if !off.is_empty() {
                let sc = &tasks[m].scene;
                stationarity_failures.push(format!(
                    "DEM too short: not stationary — {} EDMD runs of the DEM's protocol (warm-up {}, window {}) have not reached the steady state: {}",
                    data[m].replicas,
                    sc.run.warmup,
                    sc.run.sampling,
                    off.join("; ")
                ));
            }
            Some(pc)
        }
        _ => None,
    }
}

/// Each DEM run's drift against the drift of the matched replicas in the same window
/// (failures are added to `stationarity_failures`); the number of tests made.
fn dem_drift(
    tasks: &[Task],
    data: &[RunData],
    dem_idx: &[usize],
    runs_dir: &Path,
    matched_reps: &[RunData],
    tol: f64,
    stationarity_failures: &mut Vec<String>,
) -> usize {
    // A DEM run's own drift test is judged against the drift that the matched replicas
    // show in the same window (a prediction interval of drift_z): τ estimated from one
    // short window is too noisy to trust |drift_z| ≤ 3 by itself. Like is compared with
    // like: each DEM replica's drift_z (one run, as each EDMD replica is) gives
    // t_j = (d_j − m)/(s·sqrt(1 + 1/K)), and the K_DEM runs are combined into one test
    // per scalar, Σ z(t_j)/√K_DEM. The drift of an ensemble's averaged series is not
    // distributed as one run's: on 20 null seeds of calib-small its spread was 1.16–1.32
    // of the replicas' (one false alarm at z = 4.3), each run's 0.96–1.17.
    let mut drift_tests = 0usize;
    for &k in dem_idx {
        let d = &data[k];
        let singles = load_replicas(&runs_dir.join(&tasks[k].label));
        let runs: Vec<&RunData> = if singles.is_empty() {
            vec![d]
        } else {
            singles.iter().collect()
        };
        let mut off = Vec::new();
        for (name, st, _) in &d.stationarity {
            drift_tests += 1;
            let drifts: Vec<f64> = matched_reps
                .iter()
                .filter_map(|r| r.stationarity_of(name))
                .map(|s| s.drift_z)
                .filter(|x| x.is_finite())
                .collect();
            let own: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.stationarity_of(name))
                .map(|s| s.drift_z)
                .filter(|x| x.is_finite())
                .collect();
            let beyond = if drifts.len() >= 4 && !own.is_empty() {
                let kf = drifts.len() as f64;
                let m = drifts.iter().sum::<f64>() / kf;
                let sd = (drifts.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (kf - 1.0)).sqrt();
                let z = own
                    .iter()
                    .map(|x| {
                        crate::compare::t_to_z((x - m) / (sd * (1.0 + 1.0 / kf).sqrt()), kf - 1.0)
                    })
                    .sum::<f64>()
                    / (own.len() as f64).sqrt();
                (z.abs() > tol).then(|| {
                    format!(
                        "{name} (drift z = {}; the replicas: {m:.1} ± {sd:.1}; combined z = {z:.1})",
                        own.iter()
                            .map(|x| format!("{x:.1}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
            } else {
                (!st.stationary).then(|| format!("{name} (drift z = {:.1})", st.drift_z))
            };
            off.extend(beyond);
        }
        if !off.is_empty() {
            stationarity_failures.push(format!(
                "DEM too short: not stationary — {} drifts within its own window more than EDMD runs of its protocol do: {}",
                tasks[k].label,
                off.join(", ")
            ));
        }
    }
    drift_tests
}

/// The scene against its twin, above the layer the floor's amplitude shapes (a note says
/// where).
fn twin_check(
    tasks: &[Task],
    data: &[RunData],
    edmd: Option<usize>,
    edmd_twin: Option<usize>,
    tol: f64,
    matched_reps: &[RunData],
    notes: &mut Vec<String>,
) -> Option<PairComparison> {
    // The floor's amplitude shapes the first layer of disks directly (their centres
    // spread over ±A around σ/2), so the twin check leaves out z < 2 A_max + σ_max; on
    // fig1b the bins below z = 1.5 differ by up to 20σ there and agree above.
    match (edmd, edmd_twin) {
        (Some(a), Some(b)) => {
            let amp = |s: &Scene| s.floor.as_ref().map_or(0.0, |f| f.amplitude);
            let z_min = 2.0 * amp(&tasks[a].scene).max(amp(&tasks[b].scene))
                + tasks[a].scene.max_diameter();
            notes.push(format!(
                "The twin check compares profiles above z = {z_min:.2} only: below, the floor amplitude (A = {} vs {}) shapes the first layer directly.",
                amp(&tasks[a].scene),
                amp(&tasks[b].scene)
            ));
            // Bin correlations from the matched replicas (the twin's DEM protocol): the
            // long runs' block means move together across bins as the short windows do.
            Some(compare_runs_with(
                &data[a],
                &data[b],
                "edmd",
                "edmd-twin",
                z_min,
                tol,
                matched_reps,
            ))
        }
        _ => None,
    }
}

/// The discrepancies of the verdict's pairs (verdicts, scalars, profiles); informative
/// findings are added to `notes`. None is excused by a soft-contact bias: the harness
/// once let a DEM Z or T lower than the EDMD's by up to twice the soft floor's predicted
/// per-drop energy deficit pass as "explained", but measured in a gas the soft floor
/// heats it (T_A +0.5–0.6 % at kn = 1e5) and leaves the bed's height unchanged within
/// 0.13 % (reference/calibration/README.md, session 13), so the excuse had the wrong sign.
/// (It applied in none of session 14's 505 calibration comparisons.) The
/// prediction is still quoted in the discrepancy, as the scale of the floor's softness.
fn judge_pairs(
    matched: &[PairComparison],
    entries: &[RunEntry],
    verdict_counts: &[(String, usize)],
    k_matched: usize,
    species: &[String],
    tol: f64,
    notes: &mut Vec<String>,
) -> Vec<Discrepancy> {
    let mut discrepancies = Vec::new();
    let entry = |l: &str| entries.iter().find(|e| e.label == l);
    for p in matched {
        let name = format!("{} vs {}", p.a, p.b);
        if let (Some(va), Some(vb)) = (
            entry(&p.a).and_then(|e| e.verdict.as_ref()),
            entry(&p.b).and_then(|e| e.verdict.as_ref()),
        ) {
            // Against the matched ensemble, a verdict differs only when no replica gave
            // it; between two DEM engines, when their labels differ and the ensemble
            // never gave one of them.
            let seen = |l: &str| verdict_counts.iter().any(|(x, c)| x == l && *c > 0);
            let differs = va.kind != vb.kind && !(seen(&va.label) && seen(&vb.label));
            if differs {
                discrepancies.push(Discrepancy {
                    kind: "verdict".into(),
                    pair: name.clone(),
                    what: "segregation verdict".into(),
                    detail: format!(
                        "{}: {}; {}: {} (the {} matched EDMD replicas gave: {})",
                        p.a,
                        va.label,
                        p.b,
                        vb.label,
                        k_matched,
                        verdict_counts
                            .iter()
                            .map(|(l, c)| format!("{l} × {c}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                });
            }
        }
        // The soft floor's predicted deficit, quoted for an EDMD-vs-DEM pair's Z and T.
        let dem_entry = if p.a.starts_with("edmd") {
            entry(&p.b)
        } else {
            None
        };
        for s in p.scalars.iter().filter(|s| s.beyond) {
            let sp = species
                .iter()
                .position(|n| s.name == format!("Z_{n}") || s.name == format!("T_{n} (mean)"));
            let floor = dem_entry
                .zip(sp)
                .and_then(|(e, k)| e.floor_energy_deficit.get(k))
                .map(|eps| {
                    format!(
                        "; not excused by the soft floor (it returns {:.2}% less energy per drop at this kn, dt, but heats a gas: reference/calibration/README.md)",
                        100.0 * eps
                    )
                })
                .unwrap_or_default();
            discrepancies.push(Discrepancy {
                kind: "scalar".into(),
                pair: name.clone(),
                what: s.name.clone(),
                detail: format!(
                    "{} = {:.4} ± {:.4} vs {:.4} ± {:.4}: z = {:.2} (t = {:.2}, {:.0} dof; detectable at 80%: {:.4}){floor}",
                    s.name, s.a.value, s.a.stderr, s.b.value, s.b.stderr, s.z, s.t, s.dof, s.mdd
                ),
            });
        }
        // Informative only, not in the verdict: on the calibration scene this test saw
        // the soft-contact DEM's own equation of state (the bed 1–2.5 % lower at the
        // same temperatures) on 19 of 20 null seeds at kn = 1e4 and on 2 of 14 at 1e5
        // (p-values far from uniform), so at the stated α it is not calibrated against
        // DEM physics; reference/calibration/README.md.
        if let Some(c) = p.combined.as_ref().filter(|c| c.beyond) {
            notes.push(format!(
                "{name}: {} tested at once (informative, not in the verdict): Hotelling T² = {:.1}, F = {:.2} on ({:.0}, {:.0}) dof, p = {:.2e} (z = {:.2}) — beyond {tol}σ; at kn = 1e4–1e5 this test also sees the soft-contact bias",
                c.quantities.join(", "),
                c.t2,
                c.f,
                c.dof.0,
                c.dof.1,
                c.p_value,
                c.z
            ));
        }
        for pr in p.profiles.iter().filter(|x| x.beyond) {
            discrepancies.push(Discrepancy {
                kind: "profile".into(),
                pair: name.clone(),
                what: pr.name.clone(),
                detail: format!(
                    "χ² = {:.1} over {} bins (z_χ = {:.2}); largest abs z = {:.2} at z = {:.2}; {} bins beyond {}σ",
                    pr.chi2, pr.bins, pr.z_chi2, pr.max_abs_z, pr.z_of_max, pr.bins_beyond, tol
                ),
            });
        }
        for pr in p.profiles.iter().filter(|x| x.overstated) {
            notes.push(format!(
                "{name}: {} has χ²/bin = {:.2} (z_χ = {:.2}): the errors are overstated and this test has lost its power",
                pr.name,
                pr.chi2 / pr.bins.max(1) as f64,
                pr.z_chi2
            ));
        }
    }
    discrepancies
}

/// The twin check's differences, as discrepancies of kind "twin".
fn twin_discrepancies(t: &PairComparison, discrepancies: &mut Vec<Discrepancy>) {
    for s in t.scalars.iter().filter(|s| s.beyond) {
        discrepancies.push(Discrepancy {
            kind: "twin".into(),
            pair: "edmd vs edmd-twin".into(),
            what: s.name.clone(),
            detail: format!(
                "the twin scene differs from the scene: {} = {:.4} ± {:.4} vs {:.4} ± {:.4} (z = {:.2}); DEM results speak for the twin only",
                s.name, s.a.value, s.a.stderr, s.b.value, s.b.stderr, s.z
            ),
        });
    }
    for pr in t.profiles.iter().filter(|x| x.beyond) {
        discrepancies.push(Discrepancy {
            kind: "twin".into(),
            pair: "edmd vs edmd-twin".into(),
            what: pr.name.clone(),
            detail: format!(
                "the twin's profile differs: z_χ = {:.2} over {} bins",
                pr.z_chi2, pr.bins
            ),
        });
    }
}

/// Power of the verdict: what the matched EDMD-vs-engine pairs could have detected.
fn verdict_power(matched: &[PairComparison]) -> Vec<Mdd> {
    let mut mdd = Vec::new();
    for p in matched.iter().filter(|p| p.a == "edmd-matched") {
        for s in &p.scalars {
            mdd.push(Mdd {
                quantity: s.name.clone(),
                engine: p.b.clone(),
                abs: s.mdd,
                rel: s.mdd_rel,
            });
        }
        for pr in &p.profiles {
            mdd.push(Mdd {
                quantity: pr.name.clone(),
                engine: p.b.clone(),
                abs: f64::NAN,
                rel: pr.mdd_rel,
            });
        }
    }
    mdd
}

/// The first line of every report: the verdict, and what it could have detected.
fn headline_text(
    matched: &[PairComparison],
    mdd: &[Mdd],
    discrepancies: &[Discrepancy],
    failures: &[String],
    k: usize,
    tol: f64,
) -> String {
    if matched.is_empty() {
        return if discrepancies.is_empty() {
            "no DEM engine ran: EDMD only".into()
        } else {
            format!("{} discrepancies (EDMD only)", discrepancies.len())
        };
    }
    // Largest MDD over engines, per quantity, in first-seen order.
    let mut worst: Vec<(String, f64)> = Vec::new();
    for m in mdd {
        match worst.iter_mut().find(|(q, _)| *q == m.quantity) {
            Some(w) => w.1 = w.1.max(m.rel),
            None => worst.push((m.quantity.clone(), m.rel)),
        }
    }
    let within = worst
        .iter()
        .map(|(q, r)| format!("{q} {:.1} %", 100.0 * r))
        .collect::<Vec<_>>()
        .join(", ");
    let head = if !failures.is_empty() {
        "DEM too short: not stationary".to_string()
    } else if !discrepancies.is_empty() {
        format!("{} discrepancies", discrepancies.len())
    } else {
        "all engines agree".to_string()
    };
    format!(
        "{head}. Matched protocol ({k} EDMD replicas): differences this large would have been detected at {tol}σ with 80 % power: {within}"
    )
}

/// Name of the combined (Hotelling) test of every species' Z and T in calibration flags.
pub const COMBINED: &str = "Z, T combined";

/// The single runs of a replica ensemble in `dir/replicas/rNN`, in order; empty for a
/// single run.
fn load_replicas(dir: &Path) -> Vec<RunData> {
    RunDir::new(dir)
        .replicas()
        .iter()
        .filter_map(|d| RunData::load(d.path()).ok())
        .collect()
}

/// Run one task into `runs_dir/label` unless a complete run of the same hash is there.
/// Returns whether the earlier run was reused.
fn run_task(
    t: &Task,
    runs_dir: &Path,
    opts: &Options,
    multi: &indicatif::MultiProgress,
) -> Result<bool, CompareError> {
    let dir: PathBuf = runs_dir.join(&t.label);
    if !opts.fresh
        && completed(
            &dir,
            t.which.id(),
            t.scene.run_hash(t.which.id()),
            t.replicas,
        )
    {
        return Ok(true);
    }
    std::fs::create_dir_all(&dir).map_err(|e| OutputError::io(&dir, e))?;
    // A stale summary must not survive a failed rerun as if it were this run's.
    let _ = RunDir::new(&dir).forget();
    let raw = toml::to_string(&t.scene.raw).unwrap_or_default();
    atomic_write(
        &dir.join("scene.toml"),
        format!(
            "# effective scene of this run: overrides {:?}\n{raw}",
            t.sets
        )
        .as_bytes(),
    )?;
    let ro = run::Options {
        progress: opts.progress,
        multi: Some(multi.clone()),
        label: Some(t.label.clone()),
        timeout: opts.timeout,
        force: opts.force,
        ..Default::default()
    };
    let ranks = ro.mpi_ranks.max(1) as usize;
    let jobs = (opts.jobs / ranks).max(1);
    run::run_replicas_to_dir(&t.scene, t.which, &dir, ro, t.replicas, jobs).map_err(|e| {
        CompareError::Run {
            label: t.label.clone(),
            source: e,
        }
    })?;
    Ok(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A DEM Z or T a little below the EDMD's, beyond the tolerance but within twice the
    /// soft floor's predicted per-drop deficit, used to pass as "explained" by the soft
    /// floor. A soft floor heats a gas (reference/calibration/README.md, session 13), so
    /// each is a discrepancy now, quoting the prediction. On the checked-in fig1b
    /// comparison (LAMMPS, predicted deficit 0.18 %), made 0.2 % colder or lower.
    #[test]
    fn a_colder_or_lower_dem_is_not_excused_by_the_soft_floor() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/reference/fig1b/compare/comparison.json"
        );
        let c: Comparison = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let mut pair = c.matched[0].clone();
        assert_eq!(
            (pair.a.as_str(), pair.b.as_str()),
            ("edmd-matched", "lammps")
        );
        let eps = c
            .runs
            .iter()
            .find(|r| r.label == "lammps")
            .unwrap()
            .floor_energy_deficit[0];
        assert!(eps > 0.001, "the prediction this test relies on: {eps}");
        for name in ["T_A (mean)", "Z_A"] {
            let s = pair.scalars.iter_mut().find(|s| s.name == name).unwrap();
            s.b.value = s.a.value * (1.0 - 0.002);
            s.beyond = true;
        }
        let mut notes = Vec::new();
        let d = judge_pairs(
            &[pair],
            &c.runs,
            &[],
            0,
            &c.species,
            c.tolerance,
            &mut notes,
        );
        let names: Vec<&str> = d.iter().map(|d| d.what.as_str()).collect();
        assert_eq!(names, ["Z_A", "T_A (mean)"], "{d:?}");
        assert!(
            d.iter().all(|d| d
                .detail
                .contains("not excused by the soft floor (it returns 0.18% less")),
            "{d:?}"
        );
    }
}
