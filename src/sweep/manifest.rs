//! The sweep's own records: `sweep.json` ([`Manifest`]: the sweep as it ran, written
//! before any point and read back by `gather`) and each point's `point.json`
//! ([`PointRecord`]), written and read by the same code.
//!
//! Key order: both were first written from `serde_json::Value`s, whose maps sort their
//! keys; the records go through a `Value` on the way out ([`Manifest::write`]) so the
//! files keep that order whatever the order of the fields below.

use super::spec::{Point, Sweep, SweepError};
use crate::base::io::write_json;
use crate::base::EngineId;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MANIFEST: &str = "sweep.json";
pub const POINT: &str = "point.json";

/// One point as it ran: its id, swept keys (as `--set` literals), seed, every override
/// and the scene hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointRecord {
    pub id: String,
    pub keys: Vec<(String, String)>,
    pub seed: u64,
    pub sets: Vec<String>,
    pub hash: String,
}

impl PointRecord {
    pub fn of(p: &Point) -> PointRecord {
        PointRecord {
            id: p.id.clone(),
            keys: p
                .keys
                .iter()
                .map(|(k, v)| (k.clone(), v.to_string()))
                .collect(),
            seed: p.seed,
            sets: p.sets.clone(),
            hash: p.scene.hash.clone(),
        }
    }
}

/// `sweep.json`. Sweeps written before `engine`, `mpi_ranks` and `dem_timeout` were
/// recorded ran EDMD points, serially: those are the defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub nutcracker_version: String,
    pub name: String,
    pub description: String,
    /// Absolute where the sweep could canonicalise it, so `gather` works from anywhere.
    pub sweep_file: String,
    pub scene_file: String,
    pub extra_sets: Vec<String>,
    #[serde(default = "edmd")]
    pub engine: EngineId,
    #[serde(default = "one")]
    pub mpi_ranks: u32,
    #[serde(default)]
    pub dem_timeout: Option<f64>,
    pub keys: Vec<String>,
    pub species: Vec<String>,
    pub points: Vec<PointRecord>,
}

fn edmd() -> EngineId {
    EngineId::Edmd
}

fn one() -> u32 {
    1
}

impl Manifest {
    pub fn of(sweep: &Sweep) -> Manifest {
        Manifest {
            nutcracker_version: crate::VERSION.into(),
            name: sweep.name.clone(),
            description: sweep.description.clone(),
            sweep_file: sweep.file.display().to_string(),
            scene_file: sweep.scene_file.display().to_string(),
            extra_sets: sweep.extra_sets.clone(),
            engine: sweep.engine.id(),
            mpi_ranks: sweep.mpi_ranks,
            dem_timeout: sweep.dem_timeout,
            keys: sweep.keys.clone(),
            species: sweep.species.clone(),
            points: sweep.points.iter().map(PointRecord::of).collect(),
        }
    }

    /// Write `dir/sweep.json`.
    pub fn write(&self, dir: &Path) -> Result<(), SweepError> {
        write_sorted(&dir.join(MANIFEST), self)
    }

    /// Read `dir/sweep.json`.
    pub fn load(dir: &Path) -> Result<Manifest, SweepError> {
        let path = dir.join(MANIFEST);
        let file = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|e| SweepError::Io {
            file: file.clone(),
            msg: format!("{e} (run `nutcracker sweep … --slurm` or a sweep first)"),
        })?;
        let de = &mut serde_json::Deserializer::from_str(&text);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            let msg = e.into_inner().to_string();
            if key == "." {
                SweepError::Parse { file, msg }
            } else {
                SweepError::Key { file, key, msg }
            }
        })
    }
}

impl PointRecord {
    /// Write `dir/point.json`.
    pub fn write(&self, dir: &Path) -> Result<(), SweepError> {
        write_sorted(&dir.join(POINT), self)
    }
}

/// Pretty JSON with the keys sorted at every level (see the module doc).
fn write_sorted<T: Serialize>(path: &Path, t: &T) -> Result<(), SweepError> {
    let v = serde_json::to_value(t).map_err(|e| SweepError::Output {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    Ok(write_json(path, &v)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every checked-in `sweep.json` (and `point.json`) loads, and writing it again
    /// gives the same bytes: the typed record is the file format.
    #[test]
    fn checked_in_manifests_load_and_write_back_unchanged() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference");
        let mut dirs = vec![root];
        let (mut sweeps, mut points) = (0, 0);
        let tmp = tempfile::tempdir().unwrap();
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    dirs.push(p);
                    continue;
                }
                let name = p.file_name().unwrap().to_str().unwrap();
                if name == MANIFEST {
                    let m = Manifest::load(&d).unwrap_or_else(|e| panic!("{e}"));
                    m.write(tmp.path()).unwrap();
                    sweeps += 1;
                } else if name == POINT {
                    let r: PointRecord =
                        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                    r.write(tmp.path()).unwrap();
                    points += 1;
                } else {
                    continue;
                }
                let again = std::fs::read_to_string(tmp.path().join(name)).unwrap();
                assert_eq!(
                    again,
                    std::fs::read_to_string(&p).unwrap(),
                    "{}",
                    p.display()
                );
            }
        }
        assert!(
            sweeps >= 10 && points >= 10,
            "{sweeps} sweeps, {points} points"
        );
    }

    /// A sweep written before `engine`, `mpi_ranks` and `dem_timeout` were recorded
    /// reads as the EDMD run serially; a wrong type names its key.
    #[test]
    fn old_manifests_read_with_defaults_and_bad_keys_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let old = r#"{"description": "", "extra_sets": ["run.sampling=6000"], "keys": [],
            "name": "fig1a", "nutcracker_version": "0.1.0", "points": [{"hash": "c978efa78fea3208",
            "id": "p0000", "keys": [["species.B.mass", "2.0"]], "seed": 1, "sets": []}],
            "scene_file": "/x/fig1a.toml", "species": ["A", "B"], "sweep_file": "/x/s.toml"}"#;
        std::fs::write(dir.path().join(MANIFEST), old).unwrap();
        let m = Manifest::load(dir.path()).unwrap();
        assert_eq!(m.engine, EngineId::Edmd);
        assert_eq!((m.mpi_ranks, m.dem_timeout), (1, None));
        assert_eq!(m.points[0].keys[0].1, "2.0");
        std::fs::write(
            dir.path().join(MANIFEST),
            old.replace(r#""sweep_file": "/x/s.toml""#, r#""sweep_file": 3"#),
        )
        .unwrap();
        let e = Manifest::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("sweep.json: key `sweep_file`"), "{e}");
        assert_eq!(e.lines().count(), 1);
    }
}
