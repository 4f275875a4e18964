//! The run record: one typed `summary.json` ([`RunSummary`]), written and read by the
//! same code, and the directory that holds a run's files ([`RunDir`]: write, load,
//! "complete?", and the one reader of its CSVs). Every stage that writes a run or reads
//! one back (report, run, compare, cost, sweep, reproduce, the CLI) goes through here.
//!
//! Key order: `summary.json` has always been written from a `serde_json::Value`, whose
//! maps (without serde_json's `preserve_order`) sort their keys at every level. The
//! record is turned into a `Value` before it is written ([`RunSummary::to_value`]), so
//! the files keep that order whatever the order of the fields below.

use super::ensemble::Replicas;
use super::output::{column_key, write_gr_csv, write_profiles_csv};
use super::profiles::Observables;
use crate::base::io::{write_json, OutputError};
use crate::base::EngineId;
use crate::scene::{Scene, Waveform};
use crate::stats::series::Stationarity;
use crate::stats::{Estimate, Plateau};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How every error in a summary was obtained.
pub const ERROR_METHOD: &str = "one run: block averaging over contiguous blocks (Z ratio and delta by jackknife over blocks, delta from the whole-run profiles), each scalar's block error scaled up to the tau-based error sqrt(g Var/n) of its frame series when that is larger (g = 2 tau_int, Sokal's automatic window); 'error_is_lower_bound' when the series spans fewer than 50 tau. Replicas (replicas.count > 1): mean over K independent seeds, error s/sqrt(K), Student t with K-1 degrees of freedom. 'stationarity' per scalar: start t0 maximising the effective sample count (Chodera 2016), g, n_eff, tau, and a half-half drift test (|drift_z| <= 3)";

pub const SUMMARY: &str = "summary.json";
pub const PROFILES: &str = "profiles.csv";
pub const GR: &str = "gr.csv";

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {msg}")]
    Bad { path: String, msg: String },
}

fn bad(path: &Path, msg: impl Into<String>) -> RecordError {
    RecordError::Bad {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

/// A part that older summaries may lack or hold in another shape: absent, null or
/// unreadable reads as the default, so one odd field does not hide the whole run.
fn lenient<'de, D: Deserializer<'de>, T: DeserializeOwned + Default>(d: D) -> Result<T, D::Error> {
    let v = Value::deserialize(d)?;
    Ok(serde_json::from_value(v).unwrap_or_default())
}

/// A map whose unreadable entries are left out (a stationarity record with an infinite
/// τ is written with nulls).
fn lenient_map<'de, D: Deserializer<'de>, T: DeserializeOwned>(
    d: D,
) -> Result<BTreeMap<String, T>, D::Error> {
    let m = <BTreeMap<String, Value>>::deserialize(d)?;
    Ok(m.into_iter()
        .filter_map(|(k, v)| serde_json::from_value(v).ok().map(|t| (k, t)))
        .collect())
}

/// An estimate whose value and error are both numbers (JSON writes NaN and ∞ as null).
pub fn finite(e: Option<Estimate>) -> Option<Estimate> {
    e.filter(|e| e.value.is_finite() && e.stderr.is_finite())
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneRecord {
    pub name: String,
    pub hash: String,
    pub seed: u64,
    /// The `--set` overrides on top of the scene file.
    #[serde(default)]
    pub sets: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloorRecord {
    pub waveform: Waveform,
    pub amplitude: f64,
    pub omega: f64,
    pub period: f64,
    pub restitution: f64,
    pub peak_speed: f64,
    pub mean_v2: f64,
    pub peak_speed_convention: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeciesRecord {
    pub count: usize,
    pub diameter: f64,
    pub mass: f64,
    pub restitution: f64,
    pub z_cm: Estimate,
    pub temperature: Estimate,
    #[serde(default, deserialize_with = "lenient")]
    pub z_cm_plateau: Option<Plateau>,
}

/// One scalar's drift test and error basis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StationarityRecord {
    #[serde(flatten)]
    pub test: Stationarity,
    #[serde(default = "one")]
    pub error_inflation: f64,
    #[serde(default)]
    pub error_is_lower_bound: bool,
}

fn one() -> f64 {
    1.0
}

/// Disk-samples the profiles could not hold, never dropped silently.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutOfRange {
    pub count: u64,
    pub note: String,
}

/// What the engine that made a run adds to its summary; absent fields are not written.
/// EDMD runs fill the event counts, DEM runs the deck, cost prefixes `prefix_of`,
/// replica ensembles the totals.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Extras {
    // The EDMD.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collisions: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events_total: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events_per_time_unit: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collisions_per_second: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_overlap: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub overlap_checks: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tc_elastic_collisions: Option<u64>,
    /// The fraction of the collisional dissipation that TC's elastic collisions kept
    /// (EDMD with TC): a model error of about this relative size on temperatures.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tc_kept_dissipation: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tc: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_time: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulated_time: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resting: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warmup_used: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub equilibrated: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub equilibration: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub code_path: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bytes_per_disk: Option<f64>,
    // A DEM engine.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deck: Option<Value>,
    /// Elastic energy held in contacts at the sample instants, as a fraction of the
    /// kinetic energy, per species name; the temperatures include it
    /// (`engines::stored`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stored_energy_fraction: Option<std::collections::BTreeMap<String, f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub binary: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpi_ranks: Option<u32>,
    // A cost study's EDMD prefix.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prefix_of: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collisions_per_cpu_second: Option<f64>,
    // A replica ensemble.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replica_wall_seconds_total: Option<f64>,
    /// The ensemble's record; a single run gets [`super::ensemble::single`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replicas: Option<Replicas>,
    // `--dump`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dump: Option<Value>,
}

/// What the engine that produced a run reports about itself.
#[derive(Debug, Clone)]
pub struct EngineInfo {
    pub engine: EngineId,
    pub engine_version: String,
    pub wall_seconds: f64,
    pub extra: Extras,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub nutcracker_version: String,
    pub engine: EngineId,
    pub engine_version: String,
    pub scene: SceneRecord,
    #[serde(default, deserialize_with = "lenient")]
    pub floor: Option<FloorRecord>,
    pub gravity: f64,
    pub species: BTreeMap<String, SpeciesRecord>,
    pub z_cm: BTreeMap<String, Estimate>,
    pub z_ratio: Option<Estimate>,
    pub delta: Option<Estimate>,
    pub n_samples: usize,
    pub n_blocks: usize,
    pub sampling_time: f64,
    pub wall_seconds: f64,
    #[serde(default, deserialize_with = "lenient_map")]
    pub stationarity: BTreeMap<String, StationarityRecord>,
    #[serde(default)]
    pub stationary: bool,
    pub error_method: String,
    #[serde(default, skip_serializing_if = "Value::is_null")]
    pub files: Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile_samples_out_of_range: Option<OutOfRange>,
    #[serde(flatten)]
    pub extra: Extras,
}

impl RunSummary {
    /// The summary of a run of `scene` observed as `obs` by the engine of `info`.
    pub fn new(scene: &Scene, obs: &Observables, info: &EngineInfo) -> RunSummary {
        let mut z_cm = BTreeMap::new();
        let mut species = BTreeMap::new();
        for (k, s) in scene.species.iter().enumerate() {
            let z = obs.com(k);
            z_cm.insert(s.name.clone(), z);
            species.insert(
                s.name.clone(),
                SpeciesRecord {
                    count: s.count,
                    diameter: s.diameter,
                    mass: s.mass,
                    restitution: s.restitution,
                    z_cm: z,
                    temperature: obs.mean_temperature(k),
                    z_cm_plateau: obs.com_plateau.get(k).cloned(),
                },
            );
        }
        let floor = scene.floor.as_ref().map(|f| FloorRecord {
            waveform: f.waveform,
            amplitude: f.amplitude,
            omega: f.omega,
            period: f.period(),
            restitution: f.restitution,
            peak_speed: f.peak_speed(),
            mean_v2: f.mean_v2(),
            peak_speed_convention: "bi-parabolic: 8A/T = (4/pi) A omega; sine: A omega".into(),
        });
        let stationarity = obs
            .scalars
            .iter()
            .map(|sc| {
                let rec = StationarityRecord {
                    test: sc.stationarity,
                    error_inflation: sc.error_inflation,
                    error_is_lower_bound: sc.lower_bound,
                };
                (sc.name.clone(), rec)
            })
            .collect();
        let mut extra = info.extra.clone();
        if extra.replicas.is_none() {
            extra.replicas = Some(super::ensemble::single(obs, scene.init.seed));
        }
        RunSummary {
            nutcracker_version: crate::VERSION.into(),
            engine: info.engine,
            engine_version: info.engine_version.clone(),
            scene: SceneRecord {
                name: scene.name.clone(),
                hash: scene.run_hash(info.engine).to_string(),
                seed: scene.init.seed,
                sets: scene.sets.clone(),
            },
            floor,
            gravity: scene.gravity,
            species,
            z_cm,
            z_ratio: obs.z_ratio(),
            delta: obs.delta(),
            n_samples: obs.n_frames,
            n_blocks: obs.n_blocks,
            sampling_time: obs.sampling_time,
            wall_seconds: info.wall_seconds,
            stationary: obs.scalars.iter().all(|s| s.stationarity.stationary),
            stationarity,
            error_method: ERROR_METHOD.into(),
            files: super::output::csv_meta(),
            // Absent when none, so ordinary summaries are unchanged.
            profile_samples_out_of_range: (obs.out_of_range > 0).then(|| OutOfRange {
                count: obs.out_of_range,
                note: "disk-samples above or below the profiles' bin range (run.bin_width too small for the bed, or a disk far away); profiles, Z and delta omit them".into(),
            }),
            extra,
        }
    }

    /// The document as written: every map's keys sorted (see the module doc).
    pub fn to_value(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    /// Made by `engine` from the scene of hash `hash`.
    pub fn made_by(&self, engine: EngineId, hash: &str) -> bool {
        self.engine == engine && self.scene.hash == hash
    }

    /// Independent runs behind the values (1 for a single run or an old summary).
    pub fn replica_count(&self) -> usize {
        self.extra.replicas.as_ref().map_or(1, |r| r.count)
    }

    /// The deck's timestep (DEM runs).
    pub fn deck_dt(&self) -> Option<f64> {
        self.extra.deck.as_ref()?.get("dt")?.as_f64()
    }
}

/// A table of numbers read from a run's CSV: column keys (names without their
/// ` [unit]`) and rows.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub path: PathBuf,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Read `path`. Files written before the units moved into the header (bare names
    /// after `#` comment lines, `reference/`) read alike; `NaN` marks undefined bins.
    pub fn read(path: &Path) -> Result<Table, RecordError> {
        let text = std::fs::read_to_string(path).map_err(|e| bad(path, e.to_string()))?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
        let header: Vec<String> = match lines.next() {
            Some((_, h)) => h.split(',').map(|s| column_key(s).to_string()).collect(),
            None => return Err(bad(path, "no header line")),
        };
        let mut rows = Vec::new();
        for (i, l) in lines {
            let r: Result<Vec<f64>, _> = l.split(',').map(|c| c.trim().parse::<f64>()).collect();
            let r = r.map_err(|e| bad(path, format!("line {}: {e}", i + 1)))?;
            if r.len() != header.len() {
                let msg = format!(
                    "line {}: {} fields, header has {}",
                    i + 1,
                    r.len(),
                    header.len()
                );
                return Err(bad(path, msg));
            }
            rows.push(r);
        }
        Ok(Table {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// Index of column `name`.
    pub fn col(&self, name: &str) -> Result<usize, RecordError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| bad(&self.path, format!("no column `{name}`")))
    }

    pub fn column(&self, name: &str) -> Result<Vec<f64>, RecordError> {
        let c = self.col(name)?;
        Ok(self.rows.iter().map(|r| r[c]).collect())
    }

    /// Column `name` with its error column `name_err`.
    pub fn estimates(&self, name: &str) -> Result<Vec<Estimate>, RecordError> {
        let v = self.col(name)?;
        let e = self.col(&format!("{name}_err"))?;
        Ok(self
            .rows
            .iter()
            .map(|r| Estimate::new(r[v], r[e]))
            .collect())
    }

    /// Species of a profiles table, in column order (`n_A`, `n_B`, …).
    pub fn species(&self) -> Vec<String> {
        self.header
            .iter()
            .filter_map(|h| h.strip_prefix("n_").filter(|n| !n.ends_with("_err")))
            .map(String::from)
            .collect()
    }
}

/// The directory of one run: `profiles.csv`, `gr.csv`, and `summary.json`, written last
/// so that its presence marks a complete result.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunDir(PathBuf);

impl RunDir {
    pub fn new(path: impl Into<PathBuf>) -> RunDir {
        RunDir(path.into())
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Write a run's outputs (the directory is created if needed), the summary last.
    pub fn write(
        &self,
        scene: &Scene,
        obs: &Observables,
        info: &EngineInfo,
    ) -> Result<RunSummary, OutputError> {
        std::fs::create_dir_all(&self.0).map_err(|e| OutputError::io(&self.0, e))?;
        write_profiles_csv(&self.file(PROFILES), obs, scene)?;
        write_gr_csv(&self.file(GR), obs.gr())?;
        let s = RunSummary::new(scene, obs, info);
        write_json(&self.file(SUMMARY), &s.to_value())?;
        Ok(s)
    }

    /// The run's summary.
    pub fn load(&self) -> Result<RunSummary, RecordError> {
        let p = self.file(SUMMARY);
        let text = std::fs::read_to_string(&p).map_err(|e| bad(&p, e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| bad(&p, e.to_string()))
    }

    /// The summary of a complete run: a readable summary and its profiles.
    pub fn complete(&self) -> Option<RunSummary> {
        let s = self.load().ok()?;
        self.file(PROFILES).exists().then_some(s)
    }

    pub fn is_complete(&self) -> bool {
        self.complete().is_some()
    }

    /// Remove the summary, so that a stale result does not pass for this run's if the
    /// rerun dies.
    pub fn forget(&self) -> std::io::Result<()> {
        match std::fs::remove_file(self.file(SUMMARY)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }

    /// The complete replica runs of an ensemble (`replicas/rNN`), in order; empty for a
    /// single run.
    pub fn replicas(&self) -> Vec<RunDir> {
        let Ok(rd) = std::fs::read_dir(self.0.join("replicas")) else {
            return vec![];
        };
        let mut v: Vec<RunDir> = rd
            .filter_map(|e| e.ok().map(|e| RunDir(e.path())))
            .filter(|d| d.is_complete())
            .collect();
        v.sort();
        v
    }

    pub fn profiles(&self) -> Result<Table, RecordError> {
        Table::read(&self.file(PROFILES))
    }

    pub fn gr(&self) -> Result<Table, RecordError> {
        Table::read(&self.file(GR))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every summary checked in under `reference/` (written by earlier versions, some
    /// without stationarity or replicas) reads as a record.
    #[test]
    fn every_checked_in_summary_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference");
        let mut stack = vec![root];
        let mut n = 0;
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.file_name() == Some(SUMMARY.as_ref()) {
                    let s = RunDir::new(p.parent().unwrap()).load();
                    assert!(s.is_ok(), "{}: {:?}", p.display(), s.err());
                    n += 1;
                }
            }
        }
        assert!(n > 100, "{n} summaries");
    }

    #[test]
    fn a_summary_round_trips_through_its_file_with_sorted_keys() {
        let scene = super::super::testutil::floor_scene(40, 8);
        let mut obs = super::super::Observer::new(&scene, 20);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        for k in 0..20 {
            let f = super::super::testutil::frame_with(&scene, k as f64, &mut rng, |_, r| {
                rand::Rng::gen::<f64>(r) * 6.0
            });
            obs.add_frame(&f).unwrap();
        }
        let obs = obs.finish();
        let info = EngineInfo {
            engine: EngineId::Edmd,
            engine_version: "test".into(),
            wall_seconds: 1.5,
            extra: Extras {
                collisions: Some(7),
                ..Default::default()
            },
        };
        let dir = tempfile::tempdir().unwrap();
        let rd = RunDir::new(dir.path());
        assert!(!rd.is_complete());
        let s = rd.write(&scene, &obs, &info).unwrap();
        let back = rd.complete().expect("complete");
        assert_eq!(back.to_value(), s.to_value());
        assert!(back.made_by(EngineId::Edmd, &scene.hash));
        assert!(!back.made_by(EngineId::Lammps, &scene.hash));
        assert_eq!((back.replica_count(), back.extra.collisions), (1, Some(7)));
        let text = std::fs::read_to_string(rd.file(SUMMARY)).unwrap();
        let top: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("  \"") && !l.starts_with("   "))
            .map(|l| l.trim().split('"').nth(1).unwrap())
            .collect();
        let mut sorted = top.clone();
        sorted.sort();
        assert_eq!(top, sorted);
        assert!(top.contains(&"collisions") && !top.contains(&"deck"));
        assert_eq!(rd.profiles().unwrap().species(), ["A", "B"]);
        rd.forget().unwrap();
        assert!(!rd.is_complete());
    }
}
