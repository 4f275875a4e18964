//! `nutcracker compare`: plan the runs of a scene (EDMD on the scene; if the scene names a
//! twin, EDMD on the twin and the DEM engines on the twin), run them in parallel on the
//! local cores (reusing complete earlier runs of the same scene hash unless `fresh`),
//! then compare every pair and collect the discrepancies.

use super::bias::floor_energy_deficit;
use super::{calibrate_errors, compare_runs, verdict, PairComparison, RunData, Verdict};
use crate::observe::output::{atomic_write, OutputError};
use crate::run::{self, Which};
use crate::scene::{Scene, SceneError};
use serde::Serialize;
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
    Load(#[from] super::data::LoadError),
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
        }
    }
}

/// Which scene a run used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The scene as given (with the command line's overrides).
    Scene,
    /// The twin (`compare.twin` overrides) — for the EDMD check and, with
    /// `compare.dem`, for the DEM engines.
    Twin,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunEntry {
    pub label: String,
    pub engine: String,
    pub engine_version: String,
    pub role: Role,
    /// The overrides on top of the scene file that this run used.
    pub sets: Vec<String>,
    pub dir: String,
    pub scene_hash: String,
    pub sampling_time: f64,
    pub wall_seconds: f64,
    pub reused: bool,
    pub deck: Option<serde_json::Value>,
    pub error_inflation: Vec<f64>,
    pub verdict: Option<Verdict>,
    /// Predicted relative deficit of the energy a soft floor contact returns, per
    /// species (DEM runs with a moving floor only).
    pub floor_energy_deficit: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Discrepancy {
    /// "verdict", "scalar", "profile" or "twin".
    pub kind: String,
    pub pair: String,
    pub what: String,
    pub detail: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub nutcracker_version: String,
    pub scene_file: String,
    pub scene_name: String,
    pub scene_hash: String,
    pub command_sets: Vec<String>,
    pub twin_sets: Vec<String>,
    pub dem_sets: Vec<String>,
    pub tolerance: f64,
    pub runs: Vec<RunEntry>,
    /// EDMD on the scene against EDMD on the twin (present when a twin is used).
    pub twin_check: Option<PairComparison>,
    pub pairs: Vec<PairComparison>,
    pub discrepancies: Vec<Discrepancy>,
    /// Differences beyond the tolerance that the soft-contact floor bias accounts for.
    pub explained: Vec<Discrepancy>,
    pub notes: Vec<String>,
    pub agree: bool,
    pub method: String,
    pub wall_seconds: f64,
    pub species: Vec<String>,
}

struct Task {
    label: String,
    which: Which,
    role: Role,
    scene: Scene,
    sets: Vec<String>,
}

pub const METHOD: &str = "Errors: block averaging over contiguous blocks of samples (Flyvbjerg–Petersen block-size analysis checks the plateau); Z_B/Z_A and δ by jackknife over blocks. \
Runs whose blocks are shorter than the correlation time get their errors (Z_i, T_i, profiles, Z_B/Z_A, δ) inflated by the long EDMD run's plateau-to-block ratio for Z_i — conservative for the profiles, whose bins decorrelate faster (compare χ²/bin with 1). \
Scalars: t = (a − b)/sqrt(σa² + σb²), a Student t whose degrees of freedom (Welch–Satterthwaite, blocks − 1 per run) account for errors estimated from few blocks, turned into the normal deviate z of equal tail probability (Wallace 1959); a discrepancy when |z| exceeds the tolerance. \
Profiles: per-bin z (the same way) on bins holding ≥ 2% of the species' peak density in both runs; χ² = Σz² mapped to a normal deviate z_χ (Wilson–Hilferty), a discrepancy when z_χ exceeds the tolerance (bins are treated as independent). \
Verdicts: sandwich when n_B has maxima below and above A's maximum, each 2σ above the dip between them; otherwise B on top / at the bottom when the 95% interval of Z_B/Z_A lies above / below 1, else mixed.";

fn completed(dir: &Path, engine: &str, hash: &str) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    v.get("engine").and_then(|e| e.as_str()) == Some(engine)
        && v.get("nutcracker_version").and_then(|e| e.as_str()) == Some(crate::VERSION)
        && v.pointer("/scene/hash").and_then(|h| h.as_str()) == Some(hash)
        && dir.join("profiles.csv").exists()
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
    let engines = opts.engines.clone().unwrap_or(spec.engines.clone());
    for e in &engines {
        if !["edmd", "lammps", "liggghts"].contains(&e.as_str()) {
            return Err(CompareError::Plan(format!(
                "unknown engine `{e}` (edmd, lammps, liggghts)"
            )));
        }
    }
    let tol = opts.tolerance.unwrap_or(spec.tolerance);
    if !(tol > 0.0 && tol.is_finite()) {
        return Err(CompareError::Plan(format!(
            "tolerance must be a positive number, got {tol}"
        )));
    }
    let dem: Vec<&String> = engines.iter().filter(|e| *e != "edmd").collect();
    let use_twin = !spec.twin.is_empty() && !dem.is_empty();
    let mut twin_sets: Vec<String> = sets.to_vec();
    if use_twin {
        twin_sets.extend(spec.twin.iter().cloned());
    }
    let mut dem_sets = twin_sets.clone();
    dem_sets.extend(spec.dem.iter().cloned());
    let mut tasks = Vec::new();
    for e in &dem {
        tasks.push(Task {
            label: e.to_string(),
            which: e.parse().map_err(CompareError::Plan)?,
            role: if use_twin { Role::Twin } else { Role::Scene },
            scene: Scene::load(file, &dem_sets)?,
            sets: dem_sets.clone(),
        });
    }
    if engines.iter().any(|e| e == "edmd") || !dem.is_empty() {
        // The DEM runs are judged against the EDMD of their own scene, so an EDMD run
        // of it exists whenever a DEM engine runs.
        tasks.push(Task {
            label: "edmd".into(),
            which: Which::Edmd,
            role: Role::Scene,
            scene: scene.clone(),
            sets: sets.to_vec(),
        });
        if use_twin {
            tasks.push(Task {
                label: "edmd-twin".into(),
                which: Which::Edmd,
                role: Role::Twin,
                scene: Scene::load(file, &twin_sets)?,
                sets: twin_sets.clone(),
            });
        }
    }
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).map_err(|e| OutputError::io(&runs_dir, e))?;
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
                results.lock().expect("results")[i] = Some(r);
            });
        }
    });
    let mut reused = Vec::new();
    for (t, r) in tasks.iter().zip(results.into_inner().expect("results")) {
        match r {
            Some(Ok(b)) => reused.push(b),
            Some(Err(e)) => return Err(e),
            None => {
                return Err(CompareError::Plan(format!("{}: not run", t.label)));
            }
        }
    }
    let mut data: Vec<RunData> = tasks
        .iter()
        .map(|t| RunData::load(&runs_dir.join(&t.label)))
        .collect::<Result<_, _>>()?;
    let idx = |l: &str| tasks.iter().position(|t| t.label == l);
    let reference = if use_twin {
        idx("edmd-twin")
    } else {
        idx("edmd")
    };
    let mut notes = Vec::new();
    if let Some(r) = reference {
        let refd = data[r].clone();
        for (k, t) in tasks.iter().enumerate() {
            if matches!(t.which, Which::Dem(_)) {
                notes.extend(calibrate_errors(&mut data[k], &refd));
            }
        }
    }
    for d in &data {
        for (s, p) in d.plateau.iter().enumerate() {
            if let Some(p) = p {
                if !p.reached && d.error_inflation[s] == 1.0 {
                    notes.push(format!(
                        "{}: the block-size analysis of Z_{} reached no plateau; its error is a lower bound",
                        d.engine, d.species[s]
                    ));
                }
            }
        }
    }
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
        entries.push(RunEntry {
            label: t.label.clone(),
            engine: d.engine.clone(),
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
            verdict: v,
            floor_energy_deficit: deficit,
        });
    }
    // Pairs: each DEM engine against the EDMD of its scene, then the DEM engines
    // against each other; the twin check separately.
    let mut pairs = Vec::new();
    let dem_idx: Vec<usize> = (0..tasks.len())
        .filter(|&k| matches!(tasks[k].which, Which::Dem(_)))
        .collect();
    if let Some(r) = reference {
        for &k in &dem_idx {
            pairs.push(compare_runs(
                &data[r],
                &data[k],
                &tasks[r].label,
                &tasks[k].label,
                f64::NEG_INFINITY,
                tol,
            ));
        }
    }
    for (x, &i) in dem_idx.iter().enumerate() {
        for &j in &dem_idx[x + 1..] {
            pairs.push(compare_runs(
                &data[i],
                &data[j],
                &tasks[i].label,
                &tasks[j].label,
                f64::NEG_INFINITY,
                tol,
            ));
        }
    }
    // The floor's amplitude shapes the first layer of disks directly (their centres
    // spread over ±A around σ/2), so the twin check leaves out z < 2 A_max + σ_max; on
    // fig1b the bins below z = 1.5 differ by up to 20σ there and agree above.
    let twin_check = match (idx("edmd"), idx("edmd-twin")) {
        (Some(a), Some(b)) => {
            let amp = |s: &Scene| s.floor.as_ref().map_or(0.0, |f| f.amplitude);
            let z_min = 2.0 * amp(&tasks[a].scene).max(amp(&tasks[b].scene))
                + tasks[a].scene.max_diameter();
            notes.push(format!(
                "The twin check compares profiles above z = {z_min:.2} only: below, the floor amplitude (A = {} vs {}) shapes the first layer directly.",
                amp(&tasks[a].scene),
                amp(&tasks[b].scene)
            ));
            Some(compare_runs(
                &data[a],
                &data[b],
                "edmd",
                "edmd-twin",
                z_min,
                tol,
            ))
        }
        _ => None,
    };
    let mut discrepancies = Vec::new();
    let mut explained = Vec::new();
    let entry = |l: &str| entries.iter().find(|e| e.label == l);
    for p in &pairs {
        let name = format!("{} vs {}", p.a, p.b);
        if let (Some(va), Some(vb)) = (
            entry(&p.a).and_then(|e| e.verdict.as_ref()),
            entry(&p.b).and_then(|e| e.verdict.as_ref()),
        ) {
            if va.kind != vb.kind {
                discrepancies.push(Discrepancy {
                    kind: "verdict".into(),
                    pair: name.clone(),
                    what: "segregation verdict".into(),
                    detail: format!("{}: {}; {}: {}", p.a, va.label, p.b, vb.label),
                });
            }
        }
        // The soft-contact bias applies to an EDMD-vs-DEM pair: DEM lower, by no more
        // than twice the predicted floor energy deficit beyond the tolerance.
        let dem_entry = if p.a.starts_with("edmd") {
            entry(&p.b)
        } else {
            None
        };
        for s in p.scalars.iter().filter(|s| s.beyond) {
            let d = Discrepancy {
                kind: "scalar".into(),
                pair: name.clone(),
                what: s.name.clone(),
                detail: format!(
                    "{} = {:.4} ± {:.4} vs {:.4} ± {:.4}: z = {:.2} (t = {:.2}, {:.0} dof)",
                    s.name, s.a.value, s.a.stderr, s.b.value, s.b.stderr, s.z, s.t, s.dof
                ),
            };
            let sp = data[0]
                .species
                .iter()
                .position(|n| s.name == format!("Z_{n}") || s.name == format!("T_{n} (mean)"));
            let bias = match (dem_entry, sp) {
                (Some(e), Some(k)) => e.floor_energy_deficit.get(k).copied(),
                _ => None,
            };
            let sigma = (s.a.stderr.powi(2) + s.b.stderr.powi(2)).sqrt();
            match bias {
                Some(eps)
                    if s.b.value < s.a.value
                        && (s.a.value - s.b.value) <= 2.0 * eps.abs() * s.a.value.abs() + tol * sigma =>
                {
                    explained.push(Discrepancy {
                        detail: format!(
                            "{}; lower in the DEM as the soft floor predicts (it returns {:.2}% less energy per bounce at this kn, dt)",
                            d.detail,
                            100.0 * eps
                        ),
                        ..d
                    })
                }
                _ => discrepancies.push(d),
            }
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
    }
    if let Some(t) = &twin_check {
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
    let c = Comparison {
        nutcracker_version: crate::VERSION.into(),
        scene_file: file.display().to_string(),
        scene_name: scene.name.clone(),
        scene_hash: scene.hash.clone(),
        command_sets: sets.to_vec(),
        twin_sets: if use_twin { spec.twin.clone() } else { vec![] },
        dem_sets: spec.dem.clone(),
        tolerance: tol,
        agree: discrepancies.is_empty(),
        runs: entries,
        twin_check,
        pairs,
        discrepancies,
        explained,
        notes,
        method: METHOD.into(),
        wall_seconds: t0.elapsed().as_secs_f64(),
        species: scene.species.iter().map(|s| s.name.clone()).collect(),
    };
    Ok((c, data))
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
    let engine = match t.which {
        Which::Edmd => "edmd",
        Which::Dem(e) => e.name(),
    };
    if !opts.fresh && completed(&dir, engine, &t.scene.hash) {
        return Ok(true);
    }
    std::fs::create_dir_all(&dir).map_err(|e| OutputError::io(&dir, e))?;
    // A stale summary must not survive a failed rerun as if it were this run's.
    let _ = std::fs::remove_file(dir.join("summary.json"));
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
    run::run_to_dir(&t.scene, t.which, &dir, ro).map_err(|e| CompareError::Run {
        label: t.label.clone(),
        source: e,
    })?;
    Ok(false)
}
