//! One run's results as the comparison sees them, read back from the run directory
//! (`summary.json`, `profiles.csv`, `gr.csv`), so fresh and cached runs are treated alike.

use crate::base::EngineId;
use crate::observe::record::{finite, RunDir, SUMMARY};
use crate::observe::series::Stationarity;
use crate::observe::stats::{Estimate, Plateau};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A run directory that cannot be read (the record's error: `path: reason`).
pub use crate::observe::record::RecordError as LoadError;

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
    pub engine: EngineId,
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
    /// DEM runs: elastic energy in contacts at the samples over the kinetic energy, per
    /// species (counted in the temperatures); empty for the EDMD.
    pub stored_fraction: Vec<f64>,
    /// EDMD runs with TC: the fraction of the collisional dissipation that TC's elastic
    /// collisions kept (`tc_kept_dissipation`).
    pub tc_kept: Option<f64>,
    /// The run's collapse.tc (EDMD runs).
    pub tc: Option<f64>,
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

impl RunData {
    /// Read a complete run directory. `summary.json` is written last by every run, so a
    /// directory without it is not a result.
    pub fn load(dir: &Path) -> Result<RunData, LoadError> {
        let rd = RunDir::new(dir);
        let s = rd.load()?;
        let sp = rd.file(SUMMARY);
        // Species order is that of the profile columns, not the JSON map's.
        let table = rd.profiles()?;
        let species = table.species();
        if species.is_empty() {
            return Err(bad(&table.path, "no density columns"));
        }
        let mut z_cm = Vec::new();
        let mut plateau = Vec::new();
        let mut mean_t = Vec::new();
        for n in &species {
            let o = s
                .species
                .get(n)
                .ok_or_else(|| bad(&sp, format!("no species `{n}`")))?;
            z_cm.push(
                finite(Some(o.z_cm))
                    .ok_or_else(|| bad(&sp, format!("species.{n}.z_cm missing")))?,
            );
            plateau.push(o.z_cm_plateau.clone());
            mean_t.push(finite(Some(o.temperature)).unwrap_or(Estimate::new(f64::NAN, 0.0)));
        }
        let mut prof = Profiles {
            z: table.column("z")?,
            ..Default::default()
        };
        for n in &species {
            prof.density.push(table.estimates(&format!("n_{n}"))?);
            prof.temperature.push(table.estimates(&format!("T_{n}"))?);
        }
        for n in species.iter().skip(1) {
            prof.temperature_ratio
                .push(table.estimates(&format!("T_{n}_over_T_{}", species[0]))?);
        }
        let gr = match rd.gr() {
            Ok(t) if !t.header.is_empty() => GrData {
                r: t.rows.iter().map(|r| r[0]).collect(),
                names: t.header[1..].to_vec(),
                g: (1..t.header.len())
                    .map(|c| t.rows.iter().map(|r| r[c]).collect())
                    .collect(),
            },
            _ => GrData::default(),
        };
        let ns = species.len();
        let dof = s
            .extra
            .replicas
            .as_ref()
            .map(|r| r.dof)
            .filter(|d| !d.is_nan())
            .unwrap_or(s.n_blocks.saturating_sub(1).max(1) as f64);
        let stationarity = s
            .stationarity
            .iter()
            .map(|(k, r)| (k.clone(), r.test, r.error_is_lower_bound))
            .collect();
        let stored_fraction = match &s.extra.stored_energy_fraction {
            Some(m) => species
                .iter()
                .map(|n| m.get(n).copied().unwrap_or(f64::NAN))
                .collect(),
            None => Vec::new(),
        };
        Ok(RunData {
            dir: dir.to_path_buf(),
            replicas: s.replica_count().max(1),
            engine: s.engine,
            engine_version: s.engine_version,
            scene_name: s.scene.name,
            scene_hash: s.scene.hash,
            seed: s.scene.seed,
            wall_seconds: s.wall_seconds,
            sampling_time: s.sampling_time,
            n_samples: s.n_samples as u64,
            n_blocks: s.n_blocks as u64,
            species,
            z_cm,
            plateau,
            mean_temperature: mean_t,
            z_ratio: finite(s.z_ratio),
            delta: finite(s.delta),
            profiles: prof,
            gr,
            stored_fraction,
            tc_kept: s.extra.tc_kept_dissipation,
            tc: s.extra.tc,
            deck: s.extra.deck,
            error_inflation: vec![1.0; ns],
            dof,
            stationarity,
        })
    }
}
