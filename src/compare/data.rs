//! One run's results as the comparison sees them, read back from the run directory
//! (`summary.json`, `profiles.csv`, `gr.csv`), so fresh and cached runs are treated alike.

use crate::observe::series::Stationarity;
use crate::observe::stats::{Estimate, Plateau};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: {msg}")]
    Bad { path: String, msg: String },
}

fn bad(path: &Path, msg: impl Into<String>) -> LoadError {
    LoadError::Bad {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

/// Profiles of one run on the run's own bins (`z` = bin centres).
#[derive(Debug, Clone, Serialize, Default)]
pub struct Profiles {
    pub z: Vec<f64>,
    /// `density[s][bin]`, `temperature[s][bin]`.
    pub density: Vec<Vec<Estimate>>,
    pub temperature: Vec<Vec<Estimate>>,
    /// `T_s / T_0` for every species s ≥ 1.
    pub temperature_ratio: Vec<Vec<Estimate>>,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct GrData {
    pub r: Vec<f64>,
    /// Column names (`g_A_A`, …) and values.
    pub names: Vec<String>,
    pub g: Vec<Vec<f64>>,
}

/// Everything the comparison needs from one run.
#[derive(Debug, Clone, Serialize)]
pub struct RunData {
    pub dir: PathBuf,
    pub engine: String,
    pub engine_version: String,
    pub scene_name: String,
    pub scene_hash: String,
    pub seed: u64,
    pub wall_seconds: f64,
    pub sampling_time: f64,
    pub n_samples: u64,
    pub n_blocks: u64,
    pub species: Vec<String>,
    pub z_cm: Vec<Estimate>,
    pub plateau: Vec<Option<Plateau>>,
    pub mean_temperature: Vec<Estimate>,
    pub z_ratio: Option<Estimate>,
    pub delta: Option<Estimate>,
    pub profiles: Profiles,
    pub gr: GrData,
    /// DEM deck parameters (kn, dt, t_c …) when the run was a DEM one.
    pub deck: Option<Value>,
    /// Factor by which the run's errors were inflated to the long-run plateau, per
    /// species (1 = untouched); see [`super::calibrate_errors`].
    pub error_inflation: Vec<f64>,
    /// Independent replicas behind the values (1 = one run); errors are s/√K then.
    pub replicas: usize,
    /// Degrees of freedom of the errors (K − 1 for replicas, blocks − 1 for one run).
    pub dof: f64,
    /// Per scalar (`Z_A`, `T_A`, `Z_B/Z_A`, `delta`, …): stationarity of its series and
    /// whether its error is only a lower bound.
    pub stationarity: Vec<(String, Stationarity, bool)>,
}

impl RunData {
    /// Every run passed its drift test on every scalar (true when none was recorded).
    pub fn stationary(&self) -> bool {
        self.stationarity.iter().all(|(_, s, _)| s.stationary)
    }

    /// Scalars whose drift test failed.
    pub fn drifting(&self) -> Vec<String> {
        self.stationarity
            .iter()
            .filter(|(_, s, _)| !s.stationary)
            .map(|(n, s, _)| format!("{n} (drift z = {:.1})", s.drift_z))
            .collect()
    }

    /// Stationarity record of a scalar by its comparison name (`T_A (mean)` → `T_A`,
    /// `δ` → `delta`).
    pub fn stationarity_of(&self, name: &str) -> Option<&Stationarity> {
        let key = match name {
            "δ" => "delta",
            n => n.trim_end_matches(" (mean)"),
        };
        self.stationarity
            .iter()
            .find(|(n, _, _)| n == key)
            .map(|(_, s, _)| s)
    }

    /// The scalars a comparison tests, in report order: Z_i and mean T_i per species,
    /// then Z_1/Z_0 and δ.
    pub fn scalars(&self) -> Vec<(String, Estimate)> {
        let mut v = Vec::new();
        for (s, n) in self.species.iter().enumerate() {
            v.push((format!("Z_{n}"), self.z_cm[s]));
            if self.mean_temperature[s].value.is_finite() {
                v.push((format!("T_{n} (mean)"), self.mean_temperature[s]));
            }
        }
        if let Some(z) = self.z_ratio {
            v.push((format!("Z_{}/Z_{}", self.species[1], self.species[0]), z));
        }
        if let Some(d) = self.delta {
            v.push(("δ".into(), d));
        }
        v
    }
}

fn est(v: &Value) -> Option<Estimate> {
    Some(Estimate::new(
        v.get("value")?.as_f64()?,
        v.get("stderr")?.as_f64()?,
    ))
}

/// Data rows of a CSV: (header, rows), each column named by its key without the unit
/// (`z [sigma_A]` → `z`). Files written before the units moved into the header (bare
/// names after `#` comment lines, `reference/`) read alike; `NaN` marks undefined bins.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, e.to_string()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => h
            .split(',')
            .map(|s| crate::observe::output::column_key(s).to_string())
            .collect(),
        None => return Err(bad(path, "no header line")),
    };
    let mut rows = Vec::new();
    for (i, l) in lines {
        let r: Result<Vec<f64>, _> = l.split(',').map(|c| c.trim().parse::<f64>()).collect();
        let r = r.map_err(|e| bad(path, format!("line {}: {e}", i + 1)))?;
        if r.len() != header.len() {
            return Err(bad(
                path,
                format!(
                    "line {}: {} fields, header has {}",
                    i + 1,
                    r.len(),
                    header.len()
                ),
            ));
        }
        rows.push(r);
    }
    Ok((header, rows))
}

fn col(header: &[String], name: &str, path: &Path) -> Result<usize, LoadError> {
    header
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| bad(path, format!("no column `{name}`")))
}

impl RunData {
    /// Read a complete run directory. `summary.json` is written last by every run, so a
    /// directory without it is not a result.
    pub fn load(dir: &Path) -> Result<RunData, LoadError> {
        let sp = dir.join("summary.json");
        let text = std::fs::read_to_string(&sp).map_err(|e| bad(&sp, e.to_string()))?;
        let s: Value = serde_json::from_str(&text).map_err(|e| bad(&sp, e.to_string()))?;
        let get_str = |k: &str| s.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
        let scene = s.get("scene").cloned().unwrap_or(Value::Null);
        let species_obj = s
            .get("species")
            .and_then(|v| v.as_object())
            .ok_or_else(|| bad(&sp, "no `species` object"))?;
        // Species order is that of the profile columns, not the JSON map's.
        let pp = dir.join("profiles.csv");
        let (header, rows) = read_csv(&pp)?;
        let mut species = Vec::new();
        for h in &header {
            if let Some(n) = h.strip_prefix("n_") {
                if !n.ends_with("_err") {
                    species.push(n.to_string());
                }
            }
        }
        if species.is_empty() {
            return Err(bad(&pp, "no density columns"));
        }
        let mut z_cm = Vec::new();
        let mut plateau = Vec::new();
        let mut mean_t = Vec::new();
        for n in &species {
            let o = species_obj
                .get(n)
                .ok_or_else(|| bad(&sp, format!("no species `{n}`")))?;
            z_cm.push(
                o.get("z_cm")
                    .and_then(est)
                    .ok_or_else(|| bad(&sp, format!("species.{n}.z_cm missing")))?,
            );
            plateau.push(
                o.get("z_cm_plateau")
                    .and_then(|p| serde_json::from_value::<Plateau>(p.clone()).ok()),
            );
            mean_t.push(
                o.get("temperature")
                    .and_then(est)
                    .unwrap_or(Estimate::new(f64::NAN, 0.0)),
            );
        }
        let zc = col(&header, "z", &pp)?;
        let mut prof = Profiles {
            z: rows.iter().map(|r| r[zc]).collect(),
            ..Default::default()
        };
        let pick = |name: &str| -> Result<Vec<Estimate>, LoadError> {
            let v = col(&header, name, &pp)?;
            let e = col(&header, &format!("{name}_err"), &pp)?;
            Ok(rows.iter().map(|r| Estimate::new(r[v], r[e])).collect())
        };
        for n in &species {
            prof.density.push(pick(&format!("n_{n}"))?);
            prof.temperature.push(pick(&format!("T_{n}"))?);
        }
        for n in species.iter().skip(1) {
            prof.temperature_ratio
                .push(pick(&format!("T_{n}_over_T_{}", species[0]))?);
        }
        let gp = dir.join("gr.csv");
        let gr = match read_csv(&gp) {
            Ok((h, rows)) if !h.is_empty() => GrData {
                r: rows.iter().map(|r| r[0]).collect(),
                names: h[1..].to_vec(),
                g: (1..h.len())
                    .map(|c| rows.iter().map(|r| r[c]).collect())
                    .collect(),
            },
            _ => GrData::default(),
        };
        let ns = species.len();
        let replicas = s
            .pointer("/replicas/count")
            .and_then(|v| v.as_u64())
            .unwrap_or(1)
            .max(1) as usize;
        let n_blocks = s.get("n_blocks").and_then(|v| v.as_u64()).unwrap_or(0);
        let dof = s
            .pointer("/replicas/dof")
            .and_then(|v| v.as_f64())
            .unwrap_or(n_blocks.saturating_sub(1).max(1) as f64);
        let mut stationarity = Vec::new();
        if let Some(m) = s.get("stationarity").and_then(|v| v.as_object()) {
            for (k, v) in m {
                if let Ok(st) = serde_json::from_value::<Stationarity>(v.clone()) {
                    let lb = v
                        .get("error_is_lower_bound")
                        .and_then(|b| b.as_bool())
                        .unwrap_or(false);
                    stationarity.push((k.clone(), st, lb));
                }
            }
        }
        Ok(RunData {
            dir: dir.to_path_buf(),
            engine: get_str("engine"),
            engine_version: get_str("engine_version"),
            scene_name: scene
                .get("name")
                .and_then(|v| v.as_str())
                .unwrap_or("")
                .into(),
            scene_hash: scene
                .get("hash")
                .and_then(|v| v.as_str())
                .unwrap_or("")
                .into(),
            seed: scene.get("seed").and_then(|v| v.as_u64()).unwrap_or(0),
            wall_seconds: s
                .get("wall_seconds")
                .and_then(|v| v.as_f64())
                .unwrap_or(0.0),
            sampling_time: s
                .get("sampling_time")
                .and_then(|v| v.as_f64())
                .unwrap_or(0.0),
            n_samples: s.get("n_samples").and_then(|v| v.as_u64()).unwrap_or(0),
            n_blocks: s.get("n_blocks").and_then(|v| v.as_u64()).unwrap_or(0),
            species,
            z_cm,
            plateau,
            mean_temperature: mean_t,
            z_ratio: s.get("z_ratio").and_then(est),
            delta: s.get("delta").and_then(est),
            profiles: prof,
            gr,
            deck: s.get("deck").cloned(),
            error_inflation: vec![1.0; ns],
            replicas,
            dof,
            stationarity,
        })
    }
}
