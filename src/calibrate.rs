//! `nutcracker calibrate`: what the comparison's "agree" and "discrepancy" are worth,
//! measured. The whole comparison (matched protocol, stationarity, verdicts) is run over
//! many seeds, first as it is — every flag raised then is a false alarm — and then with
//! errors of known size injected into the DEM runs only (restitution offsets, a heavier
//! B, a larger floor amplitude); the fraction of seeds on which the report flags the
//! error is the detection probability, per quantity and for the report as a whole.
//! Calibration by injection is the only direct measure of a test's power (project notes,
//! statistics.md).

use crate::base::io::{atomic_write, write_json, OutputError};
use crate::harness::{self, Comparison};
use crate::plot::{Axis, Label, Panel, Plot, Series, Style, COLORS};
use crate::scene::{Scene, SceneError};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("seed {seed}, {setting}: {source}")]
    Compare {
        seed: u64,
        setting: String,
        #[source]
        source: harness::CompareError,
    },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{0}")]
    Plan(String),
    #[error("interrupted by a signal")]
    Interrupted,
}

/// One injected error: its kind, its size and the overrides that make it.
#[derive(Debug, Clone, Serialize)]
pub struct Setting {
    /// "none", "restitution", "mass_B", "amplitude".
    pub injected: String,
    /// Restitution: absolute offset; mass and amplitude: relative offset.
    pub size: f64,
    pub sets: Vec<String>,
    /// The same error for an EDMD standing in for the DEM (`--stand-in`): the EDMD has
    /// no `dem.restitution_offset`, so it is applied to every species and pair.
    pub stand_in_sets: Vec<String>,
}

impl Setting {
    pub fn id(&self) -> String {
        if self.injected == "none" {
            "none".into()
        } else {
            format!("{}-{}", self.injected, self.size)
        }
    }
}

/// `x` rounded to 12 significant digits, so `2 × 1.1` is written 2.2.
fn clean(x: f64) -> f64 {
    format!("{x:.12e}").parse().unwrap_or(x)
}

/// The settings of issue 14: none; restitution −0.005, −0.01, −0.02, −0.05 (every pair);
/// the second species' mass +5 %, +10 %, +25 %; the floor amplitude +5 %.
pub fn settings(scene: &Scene) -> Vec<Setting> {
    let mut v = vec![Setting {
        injected: "none".into(),
        size: 0.0,
        sets: vec![],
        stand_in_sets: vec![],
    }];
    for d in [0.005, 0.01, 0.02, 0.05] {
        // What the DEM deck's offset does (`Scene::dem_restitution`): every pair's
        // restitution − d, clamped; pairs default to the mean of their species', so
        // offsetting each species offsets those pairs, and explicit pairs are offset too.
        let off = |e: f64| clean((e - d).clamp(1e-6, 1.0));
        let mut eq: Vec<String> = scene
            .species
            .iter()
            .map(|s| format!("species.{}.restitution={}", s.name, off(s.restitution)))
            .collect();
        eq.extend(
            scene
                .raw
                .pair
                .iter()
                .enumerate()
                .map(|(p, pr)| format!("pair.{p}.restitution={}", off(pr.restitution))),
        );
        v.push(Setting {
            injected: "restitution".into(),
            size: d,
            sets: vec![format!("dem.restitution_offset={}", -d)],
            stand_in_sets: eq,
        });
    }
    if let Some(b) = scene.species.get(1) {
        for f in [0.05, 0.10, 0.25] {
            let sets = vec![format!(
                "species.{}.mass={}",
                b.name,
                clean(b.mass * (1.0 + f))
            )];
            v.push(Setting {
                injected: format!("mass_{}", b.name),
                size: f,
                stand_in_sets: sets.clone(),
                sets,
            });
        }
    }
    if let Some(fl) = scene.floor.as_ref().filter(|f| f.moving()) {
        let sets = vec![format!("floor.amplitude={}", clean(fl.amplitude * 1.05))];
        v.push(Setting {
            injected: "amplitude".into(),
            size: 0.05,
            stand_in_sets: sets.clone(),
            sets,
        });
    }
    v
}

/// One comparison of one seed under one setting.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    pub setting: String,
    pub seed: u64,
    /// The report said "agree" (exit code 0).
    pub agree: bool,
    pub stationary: bool,
    /// Quantities flagged in the matched EDMD-vs-DEM comparison ("verdict" for a
    /// verdict discrepancy).
    pub flagged: Vec<String>,
    /// The report's own nominal family-wise false-alarm rate.
    #[serde(default)]
    pub nominal: f64,
    pub wall_seconds: f64,
    /// Every test's normal deviate (matched scalars, profiles' z_χ, the combined test,
    /// the protocol check's scalars as `protocol <name>`): the null widths are read
    /// from these.
    #[serde(default)]
    pub z: std::collections::BTreeMap<String, f64>,
}

/// One test's z over the seeds of zero injection: unit width and zero mean when the
/// test is calibrated (the combined test's z is a two-sided deviate, |N(0, 1)| under the
/// null: mean 0.80, SD 0.60).
#[derive(Debug, Clone, Serialize)]
pub struct NullWidth {
    pub test: String,
    pub seeds: usize,
    pub mean: f64,
    pub mean_err: f64,
    pub sd: f64,
    /// Seeds on which the test flagged (its own side: |z| for scalars, z > tol for
    /// profiles and the combined test).
    pub flagged: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct PowerRow {
    pub injected: String,
    pub size: f64,
    /// A quantity, or "report" for the whole report (exit code 1).
    pub quantity: String,
    pub detection_rate: f64,
    pub detections: usize,
    pub seeds: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub nutcracker_version: String,
    pub git_commit: Option<String>,
    pub scene_file: String,
    pub scene_name: String,
    pub scene_hash: String,
    /// The `--set` overrides every trial ran with (the hash above includes them).
    #[serde(default)]
    pub sets: Vec<String>,
    pub engines: Vec<crate::base::EngineId>,
    /// The EDMD stood in for the DEM engines (`--stand-in`): the null hypothesis held
    /// exactly, so the rates measure the harness's statistics, not the DEM's physics.
    #[serde(default)]
    pub stand_in: bool,
    /// The DEM protocol (`compare.dem`) every trial ran: the scene hash leaves the
    /// [compare] section out, so this is what says which calibration a scene has.
    pub dem_protocol: Vec<String>,
    pub tolerance: f64,
    pub dem_replicas: usize,
    pub matched_replicas: usize,
    /// Seeds per setting by default (init.seed = 1 + 1000 k: no overlap with replica
    /// seeds); `power[].seeds` has each setting's count.
    pub seeds: usize,
    /// Nominal family-wise rate of the report's tests if they were independent (what
    /// comparison.json promises as `family_false_alarm_rate`).
    pub nominal_false_alarm_rate: f64,
    /// Measured at zero injection: the fraction of seeds whose report flagged anything.
    pub false_alarm_rate: Option<f64>,
    pub false_alarms: Option<usize>,
    /// 95 % Clopper–Pearson-free (Wilson) interval of the false-alarm rate.
    pub false_alarm_interval: Option<(f64, f64)>,
    pub power: Vec<PowerRow>,
    /// Every test's z at zero injection (`null-widths.csv`).
    #[serde(default)]
    pub null_widths: Vec<NullWidth>,
    pub settings: Vec<Setting>,
    pub trials: Vec<Trial>,
    pub machine: String,
    pub wall_seconds: f64,
    pub method: String,
}

pub const METHOD: &str = "Each trial is one full `nutcracker compare` of the scene with init.seed = 1 + 1000 k (the DEM runs take seeds s … s + K_DEM − 1, the matched EDMD replicas the next K): the DEM engines run the scene's [compare] protocol with the setting's overrides applied to them only; the EDMD runs it without. At zero injection every flag is a false alarm; with an injection, the detection rate is the fraction of seeds on which the report (exit code 1) or a given quantity was flagged. With --stand-in the EDMD runs in place of each DEM engine (same protocol, injections, seeds s … s + K_DEM − 1; the restitution offset applied to every species and pair): the null hypothesis then holds exactly, so the rates measure the harness's statistics alone, apart from any difference between the DEM's physics and the EDMD's. Intervals: Wilson score, 95 %.";

/// Wilson score interval of k successes in n at 95 %.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let z = 1.959_964;
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

fn trial_of(setting: &Setting, seed: u64, c: &Comparison) -> Trial {
    let mut flagged = Vec::new();
    for p in c.matched.iter().filter(|p| p.a == "edmd-matched") {
        for s in p.scalars.iter().filter(|s| s.beyond) {
            flagged.push(s.name.clone());
        }
        for pr in p.profiles.iter().filter(|x| x.beyond) {
            flagged.push(pr.name.clone());
        }
        if p.combined.as_ref().is_some_and(|c| c.beyond) {
            flagged.push(harness::COMBINED.into());
        }
    }
    if c.discrepancies.iter().any(|d| d.kind == "verdict") {
        flagged.push("verdict".into());
    }
    if !c.stationary {
        flagged.push("stationarity".into());
    }
    flagged.sort();
    flagged.dedup();
    let mut z = std::collections::BTreeMap::new();
    for p in c.matched.iter().filter(|p| p.a == "edmd-matched") {
        for s in &p.scalars {
            z.insert(s.name.clone(), s.z);
        }
        for pr in &p.profiles {
            z.insert(pr.name.clone(), pr.z_chi2);
        }
        if let Some(cb) = &p.combined {
            z.insert(harness::COMBINED.to_string(), cb.z);
        }
    }
    for s in c.protocol_check.iter().flat_map(|p| &p.scalars) {
        z.insert(format!("protocol {}", s.name), s.z);
    }
    Trial {
        setting: setting.id(),
        seed,
        agree: c.agree,
        stationary: c.stationary,
        flagged,
        nominal: c.family_false_alarm_rate,
        wall_seconds: c.wall_seconds,
        z,
    }
}

/// The null widths of every test, from the trials at zero injection; `tol` decides
/// which z's count as flagged.
pub fn null_widths(trials: &[Trial], tol: f64) -> Vec<NullWidth> {
    let null: Vec<&Trial> = trials.iter().filter(|t| t.setting == "none").collect();
    let mut names: Vec<&String> = null.iter().flat_map(|t| t.z.keys()).collect();
    names.sort();
    names.dedup();
    names
        .into_iter()
        .filter_map(|name| {
            let v: Vec<f64> = null
                .iter()
                .filter_map(|t| t.z.get(name).copied())
                .filter(|x| x.is_finite())
                .collect();
            if v.len() < 2 {
                return None;
            }
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let one_sided = name.ends_with("(z)") || name == harness::COMBINED;
            let flagged = v
                .iter()
                .filter(|x| if one_sided { **x > tol } else { x.abs() > tol })
                .count();
            Some(NullWidth {
                test: name.clone(),
                seeds: v.len(),
                mean,
                mean_err: sd / n.sqrt(),
                sd,
                flagged,
            })
        })
        .collect()
}

pub struct Options {
    pub seeds: usize,
    /// Seeds for particular settings (id, count), overriding `seeds`.
    pub seeds_for: Vec<(String, usize)>,
    /// Seeds start at init.seed = 1 + 1000 first_seed.
    pub first_seed: u64,
    /// Skip the trials whose runs are not all on disk instead of running them.
    pub existing: bool,
    /// Only these setting ids (`none`, `restitution-0.05`, …); empty = all.
    pub only: Vec<String>,
    pub jobs: usize,
    pub progress: bool,
    pub timeout: std::time::Duration,
    /// `--set` overrides applied to the scene of every trial, before its seed.
    pub sets: Vec<String>,
    /// The EDMD stands in for every DEM engine ([`crate::harness::Options::stand_in`]).
    pub stand_in: bool,
}

/// Whether every run of a trial in `dir` is complete.
fn on_disk(dir: &Path, labels: &[String]) -> bool {
    labels
        .iter()
        .all(|l| crate::observe::record::RunDir::new(dir.join("runs").join(l)).is_complete())
}

fn jobs_list_len(chosen: &[Setting], count_for: &dyn Fn(&Setting) -> usize) -> usize {
    chosen.iter().map(count_for).sum()
}

/// Run the calibration of `file` into `out` (trials under `out/trials/`, reused when
/// complete) and write `calibration.json`, `power.csv`, `power.svg`.
pub fn run(file: &Path, out: &Path, opts: &Options) -> Result<Calibration, CalibrateError> {
    let start = std::time::Instant::now();
    let scene = Scene::load(file, &opts.sets)?;
    if opts.seeds == 0 || opts.seeds > 10_000 {
        return Err(CalibrateError::Plan(format!(
            "--seeds {}: must be between 1 and 10000",
            opts.seeds
        )));
    }
    let all = settings(&scene);
    for o in &opts.only {
        if !all.iter().any(|s| &s.id() == o) {
            return Err(CalibrateError::Plan(format!(
                "--only {o}: no such setting ({})",
                all.iter().map(|s| s.id()).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    let chosen: Vec<Setting> = all
        .into_iter()
        .filter(|s| opts.only.is_empty() || opts.only.contains(&s.id()))
        .collect();
    if !scene.compare.engines.iter().any(|e| e.is_dem()) {
        return Err(CalibrateError::Plan(
            "compare.engines names no DEM engine: nothing to calibrate".into(),
        ));
    }
    for (id, n) in &opts.seeds_for {
        if !chosen.iter().any(|s| &s.id() == id) || *n == 0 || *n > 10_000 {
            return Err(CalibrateError::Plan(format!(
                "--seeds-for {id}={n}: no such setting among those chosen, or a count outside 1–10000"
            )));
        }
    }
    let count_for = |st: &Setting| {
        opts.seeds_for
            .iter()
            .find(|(id, _)| *id == st.id())
            .map_or(opts.seeds, |(_, n)| *n)
    };
    let first = opts.first_seed;
    let mut file_engines: Vec<String> = scene
        .compare
        .engines
        .iter()
        .map(|e| {
            if opts.stand_in && e.is_dem() {
                format!("edmd-as-{}", e.name())
            } else {
                e.name().to_string()
            }
        })
        .collect();
    file_engines.extend(["edmd-matched".to_string()]);
    if first > 1_000_000 {
        return Err(CalibrateError::Plan(format!(
            "--first-seed {first}: must be at most 1000000"
        )));
    }
    let jobs_list: Vec<(usize, u64)> = (0..chosen.len())
        .flat_map(|i| (0..count_for(&chosen[i]) as u64).map(move |k| (i, 1 + 1000 * (first + k))))
        .collect();
    // Interleave settings so an interrupted calibration has a bit of every one.
    let mut jobs_list = jobs_list;
    jobs_list.sort_by_key(|&(i, s)| (s, i));
    let total = jobs_list_len(&chosen, &count_for);
    let results = run_trials(file, out, opts, &chosen, jobs_list, &file_engines, total);
    if crate::interrupt::requested() {
        return Err(CalibrateError::Interrupted);
    }
    let mut trials = Vec::new();
    for r in results {
        trials.push(r?);
    }
    trials.sort_by(|a, b| a.setting.cmp(&b.setting).then(a.seed.cmp(&b.seed)));
    let (power, fa) = power_rows(&chosen, &trials);
    let tol = scene.compare.tolerance;
    // The family-wise rate the report itself promises (comparison.json
    // `family_false_alarm_rate`), the same for every trial of the scene.
    let nominal = trials.iter().map(|t| t.nominal).fold(0.0, f64::max);
    let cal = Calibration {
        nutcracker_version: crate::VERSION.into(),
        git_commit: crate::base::machine::git_commit(file.parent().unwrap_or(Path::new("."))),
        scene_file: file.display().to_string(),
        scene_name: scene.name.clone(),
        scene_hash: scene.hash.clone(),
        sets: opts.sets.clone(),
        engines: scene.compare.engines.clone(),
        stand_in: opts.stand_in,
        dem_protocol: scene.compare.dem.clone(),
        tolerance: tol,
        dem_replicas: scene.compare.dem_replicas,
        matched_replicas: scene.compare.matched_replicas,
        seeds: opts.seeds,
        nominal_false_alarm_rate: nominal,
        false_alarm_rate: fa.map(|(k, n)| k as f64 / n.max(1) as f64),
        false_alarms: fa.map(|(k, _)| k),
        false_alarm_interval: fa.map(|(k, n)| wilson(k, n)),
        power,
        null_widths: null_widths(&trials, tol),
        settings: chosen,
        trials,
        machine: format!("{:?}", crate::base::machine::machine()),
        wall_seconds: start.elapsed().as_secs_f64(),
        method: METHOD.into(),
    };
    write(out, &cal)?;
    Ok(cal)
}

/// Runs the trials (setting index, seed) on `opts.jobs` threads, the last first, until
/// done or interrupted; with `opts.existing`, only those whose runs are all on disk.
fn run_trials(
    file: &Path,
    out: &Path,
    opts: &Options,
    chosen: &[Setting],
    jobs_list: Vec<(usize, u64)>,
    file_engines: &[String],
    total: usize,
) -> Vec<Result<Trial, CalibrateError>> {
    let queue = Mutex::new(jobs_list.into_iter().rev().collect::<Vec<_>>());
    let results: Mutex<Vec<Result<Trial, CalibrateError>>> = Mutex::new(Vec::new());
    let done = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|sc| {
        for _ in 0..opts.jobs.max(1) {
            sc.spawn(|| loop {
                if crate::interrupt::requested() {
                    break;
                }
                let next = queue.lock().expect("queue").pop();
                let Some((i, seed)) = next else { break };
                let st = &chosen[i];
                let dir: PathBuf = out
                    .join("trials")
                    .join(st.id())
                    .join(format!("seed-{seed}"));
                if opts.existing && !on_disk(&dir, file_engines) {
                    continue;
                }
                let o = harness::Options {
                    engines: None,
                    tolerance: None,
                    fresh: false,
                    jobs: 1,
                    progress: false,
                    timeout: opts.timeout,
                    force: false,
                    inject: if opts.stand_in {
                        st.stand_in_sets.clone()
                    } else {
                        st.sets.clone()
                    },
                    stand_in: opts.stand_in,
                };
                let mut sets = opts.sets.clone();
                sets.push(format!("init.seed={seed}"));
                // Each trial keeps its comparison.json, so that every test's z can be
                // read back (null widths, tails) without judging the runs again.
                let r = harness::compare(file, &sets, &dir, &o)
                    .map_err(|e| CalibrateError::Compare {
                        seed,
                        setting: st.id(),
                        source: e,
                    })
                    .and_then(|(c, _)| {
                        write_json(&dir.join("comparison.json"), &c)?;
                        Ok(trial_of(st, seed, &c))
                    });
                let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                if opts.progress {
                    match &r {
                        Ok(t) => eprintln!(
                            "[{n}/{total}] {} seed {seed}: {} {}",
                            t.setting,
                            if t.agree { "agree" } else { "FLAGGED" },
                            t.flagged.join(" ")
                        ),
                        Err(e) => eprintln!("[{n}/{total}] error: {e}"),
                    }
                }
                results.lock().expect("results").push(r);
            });
        }
    });
    results.into_inner().expect("results")
}

/// Detection rates per setting and quantity (every quantity ever flagged, plus the
/// report), and the report's false alarms at zero injection (detections, seeds).
fn power_rows(chosen: &[Setting], trials: &[Trial]) -> (Vec<PowerRow>, Option<(usize, usize)>) {
    // Quantities: every one ever flagged, plus the report.
    let mut quantities: Vec<String> = vec!["report".into()];
    for t in trials {
        for q in &t.flagged {
            if !quantities.contains(q) {
                quantities.push(q.clone());
            }
        }
    }
    let mut power = Vec::new();
    let mut fa = None;
    for st in chosen {
        let ts: Vec<&Trial> = trials.iter().filter(|t| t.setting == st.id()).collect();
        let n = ts.len();
        for q in &quantities {
            let k = ts
                .iter()
                .filter(|t| {
                    if q == "report" {
                        !t.agree
                    } else {
                        t.flagged.contains(q)
                    }
                })
                .count();
            if st.injected == "none" && q == "report" {
                fa = Some((k, n));
            }
            power.push(PowerRow {
                injected: st.injected.clone(),
                size: st.size,
                quantity: q.clone(),
                detection_rate: k as f64 / n.max(1) as f64,
                detections: k,
                seeds: n,
            });
        }
    }
    (power, fa)
}

/// `calibration.json`, `power.csv` (injected,size,quantity,detection_rate,detections,
/// seeds) and `power.svg` (the report's detection rate against the injected size).
pub fn write(out: &Path, c: &Calibration) -> Result<(), OutputError> {
    std::fs::create_dir_all(out).map_err(|e| OutputError::io(out, e))?;
    write_json(&out.join("calibration.json"), c)?;
    let mut csv = String::from("injected,size,quantity,detection_rate,detections,seeds\n");
    for r in &c.power {
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.injected, r.size, r.quantity, r.detection_rate, r.detections, r.seeds
        ));
    }
    atomic_write(&out.join("power.csv"), csv.as_bytes())?;
    let mut w = String::from("test,seeds,mean,mean_err,sd,flagged\n");
    for r in &c.null_widths {
        w.push_str(&format!(
            "\"{}\",{},{:.4},{:.4},{:.4},{}\n",
            r.test, r.seeds, r.mean, r.mean_err, r.sd, r.flagged
        ));
    }
    atomic_write(&out.join("null-widths.csv"), w.as_bytes())?;
    let mut kinds: Vec<&str> = Vec::new();
    for s in &c.settings {
        if s.injected != "none" && !kinds.contains(&s.injected.as_str()) {
            kinds.push(&s.injected);
        }
    }
    let fa = c.false_alarm_rate;
    let series: Vec<Series> = kinds
        .iter()
        .enumerate()
        .map(|(k, kind)| {
            let mut pts: Vec<(f64, f64)> = c
                .power
                .iter()
                .filter(|r| r.injected == *kind && r.quantity == "report")
                .map(|r| (r.size, r.detection_rate))
                .collect();
            if let Some(f) = fa {
                pts.push((0.0, f));
            }
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series::new(kind.to_string(), COLORS[k % COLORS.len()], Style::Line).xy(
                pts.iter().map(|p| p.0).collect(),
                pts.iter().map(|p| p.1).collect(),
            )
        })
        .collect();
    let lo = c.power.iter().map(|r| r.seeds).min().unwrap_or(0);
    let hi = c.power.iter().map(|r| r.seeds).max().unwrap_or(0);
    let seeds = if lo == hi {
        format!("{lo}")
    } else {
        format!("{lo}–{hi}")
    };
    let svg = Plot::new(
        format!(
            "{}: detection rate of the report, {seeds} seeds per point",
            c.scene_name
        ),
        Axis::linear(Label::dimensionless(
            "injected error (restitution: absolute; mass, amplitude: relative)",
        )),
        Panel::new(
            Axis::linear(Label::dimensionless("fraction of seeds flagged")),
            series,
        ),
    )
    .width(720.0)
    .render();
    atomic_write(&out.join("power.svg"), svg.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval() {
        let (lo, hi) = wilson(0, 20);
        assert!(lo == 0.0 && (hi - 0.161).abs() < 0.002, "{hi}");
        let (lo, hi) = wilson(10, 20);
        assert!((lo - 0.299).abs() < 0.002 && (hi - 0.701).abs() < 0.002);
    }

    #[test]
    fn settings_cover_the_issue() {
        let s = Scene::from_str(
            &std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/reference/scenes/calib-small.toml"
            ))
            .unwrap(),
            "calib-small",
            &[],
        )
        .unwrap();
        let ids: Vec<String> = settings(&s).iter().map(|x| x.id()).collect();
        assert_eq!(
            ids,
            [
                "none",
                "restitution-0.005",
                "restitution-0.01",
                "restitution-0.02",
                "restitution-0.05",
                "mass_B-0.05",
                "mass_B-0.1",
                "mass_B-0.25",
                "amplitude-0.05"
            ]
        );
        let m = &settings(&s)[6];
        assert_eq!(m.sets, ["species.B.mass=2.2"]);
    }
}
