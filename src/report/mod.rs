//! Report stage: the outputs of one run (`summary.json`, `profiles.csv`,
//! `gr.csv`, optional dump), the same for every engine. Each file is written to a
//! temporary name and renamed; `summary.json` is written last, so its presence marks a
//! complete result. [`compare`]: the comparison report (HTML and Markdown) of a
//! [`crate::compare::record::Comparison`].

pub mod compare;
pub mod html;

use crate::base::io::{write_json, OutputError};
use crate::observe::output::{write_gr_csv, write_profiles_csv};
use crate::observe::profiles::Observables;
use crate::observe::stats::Estimate;
use crate::scene::Scene;
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::path::Path;

/// What the engine that produced a run reports about itself.
#[derive(Debug, Clone, Serialize)]
pub struct EngineInfo {
    pub engine: String,
    pub engine_version: String,
    pub wall_seconds: f64,
    /// Engine-specific fields merged into the summary (event counts, deck parameters …).
    pub extra: Map<String, Value>,
}

/// How every error in a summary was obtained.
pub const ERROR_METHOD: &str = "one run: block averaging over contiguous blocks (Z ratio and delta by jackknife over blocks, delta from the whole-run profiles), each scalar's block error scaled up to the tau-based error sqrt(g Var/n) of its frame series when that is larger (g = 2 tau_int, Sokal's automatic window); 'error_is_lower_bound' when the series spans fewer than 50 tau. Replicas (replicas.count > 1): mean over K independent seeds, error s/sqrt(K), Student t with K-1 degrees of freedom. 'stationarity' per scalar: start t0 maximising the effective sample count (Chodera 2016), g, n_eff, tau, and a half-half drift test (|drift_z| <= 3)";

/// Build the `summary.json` document.
pub fn summary(scene: &Scene, obs: &Observables, info: &EngineInfo) -> Value {
    let mut z_cm = Map::new();
    let mut species = Map::new();
    for (k, s) in scene.species.iter().enumerate() {
        let z = obs.com(k);
        z_cm.insert(s.name.clone(), json!(z));
        species.insert(
            s.name.clone(),
            json!({
                "count": s.count, "diameter": s.diameter, "mass": s.mass,
                "restitution": s.restitution, "z_cm": z,
                "temperature": obs.mean_temperature(k),
                "z_cm_plateau": obs.com_plateau.get(k),
            }),
        );
    }
    let floor = scene.floor.as_ref().map(|f| {
        json!({
            "waveform": f.waveform, "amplitude": f.amplitude, "omega": f.omega,
            "period": f.period(), "restitution": f.restitution,
            "peak_speed": f.peak_speed(), "mean_v2": f.mean_v2(),
            "peak_speed_convention": "bi-parabolic: 8A/T = (4/pi) A omega; sine: A omega",
        })
    });
    let mut stationarity = Map::new();
    for sc in &obs.scalars {
        let mut rec = serde_json::to_value(sc.stationarity).unwrap_or(Value::Null);
        if let Some(m) = rec.as_object_mut() {
            m.insert("error_inflation".into(), json!(sc.error_inflation));
            m.insert("error_is_lower_bound".into(), json!(sc.lower_bound));
        }
        stationarity.insert(sc.name.clone(), rec);
    }
    let stationary = obs.scalars.iter().all(|s| s.stationarity.stationary);
    let mut v = json!({
        "nutcracker_version": crate::VERSION,
        "engine": info.engine,
        "engine_version": info.engine_version,
        "scene": {
            "name": scene.name, "hash": scene.hash, "seed": scene.init.seed,
            "sets": scene.sets,
        },
        "floor": floor,
        "gravity": scene.gravity,
        "species": species,
        "z_cm": z_cm,
        "z_ratio": obs.z_ratio(),
        "delta": obs.delta(),
        "n_samples": obs.n_frames,
        "n_blocks": obs.n_blocks,
        "sampling_time": obs.sampling_time,
        "wall_seconds": info.wall_seconds,
        "stationarity": stationarity,
        "stationary": stationary,
        "error_method": ERROR_METHOD,
        "files": crate::observe::output::csv_meta(),
    });
    let m = v.as_object_mut().expect("object");
    // Disk-samples the profiles could not hold (beyond MAX_BINS bins): never dropped
    // silently. Absent when none, so ordinary summaries are unchanged.
    if obs.out_of_range > 0 {
        m.insert(
            "profile_samples_out_of_range".into(),
            json!({
                "count": obs.out_of_range,
                "note": "disk-samples above or below the profiles' bin range (run.bin_width too small for the bed, or a disk far away); profiles, Z and delta omit them",
            }),
        );
    }
    if !info.extra.contains_key("replicas") {
        m.insert(
            "replicas".into(),
            json!(crate::observe::ensemble::single(obs, scene.init.seed)),
        );
    }
    for (k, val) in &info.extra {
        m.insert(k.clone(), val.clone());
    }
    v
}

/// Write a run's outputs into `dir` (created if needed).
pub fn write_run(
    dir: &Path,
    scene: &Scene,
    obs: &Observables,
    info: &EngineInfo,
) -> Result<Value, OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
    write_profiles_csv(&dir.join("profiles.csv"), obs, scene)?;
    write_gr_csv(&dir.join("gr.csv"), obs.gr())?;
    let s = summary(scene, obs, info);
    write_json(&dir.join("summary.json"), &s)?;
    Ok(s)
}

/// `value ± stderr` for terminals.
pub fn pm(e: &Estimate) -> String {
    format!("{:.4} ± {:.4}", e.value, e.stderr)
}
