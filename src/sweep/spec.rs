//! Sweep files: a base scene, a grid of scene keys (lists or ranges, crossed), zip
//! groups (keys that vary together), replicas and fixed overrides → a validated list
//! of points, each with its fully built [`Scene`].
//!
//! ```toml
//! version = 1
//! name = "fig9"
//! scene = "../scenes/fig1b.toml"          # relative to this file
//! replicas = 1                            # seeds: init.seed, init.seed + 1, …
//! [set]                                   # fixed overrides, like --set
//! "species.A.restitution" = 0.9
//! [grid]                                  # crossed: every combination
//! "species.B.restitution" = [0.3, 0.5, 0.7]
//! "species.B.diameter" = { from = 1.0, to = 2.0, steps = 3 }
//! [[zip]]                                 # one axis: the i-th values go together
//! "species.B.diameter" = [1.5, 2.0]
//! "species.B.mass" = [2.25, 4.0]
//! ```
//!
//! TOML tables are unordered, so `[grid]` axes are taken in key-name order, then the
//! zip groups in file order; the last axis varies fastest, replicas innermost.

use crate::scene::Scene;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{file}: cannot read: {msg}")]
    Io { file: String, msg: String },
    #[error("{file}: {msg}")]
    Parse { file: String, msg: String },
    #[error("{file}: key `{key}`: {msg}")]
    Key {
        file: String,
        key: String,
        msg: String,
    },
    #[error("{file}: point {point} ({keys}): {msg}")]
    Point {
        file: String,
        point: String,
        keys: String,
        msg: String,
    },
    #[error("{path}: {msg}")]
    Output { path: String, msg: String },
    #[error(transparent)]
    Write(#[from] crate::base::io::OutputError),
    #[error("{0}")]
    Failed(String),
}

/// One grid point: the values of the swept keys, the seed, and the scene they make.
#[derive(Debug, Clone)]
pub struct Point {
    pub index: usize,
    /// Directory name under `points/`: `p` and the zero-padded index.
    pub id: String,
    /// Swept keys in axis order, values as TOML literals.
    pub keys: Vec<(String, toml::Value)>,
    pub seed: u64,
    /// Every override applied to the base scene, in order (for provenance and Slurm).
    pub sets: Vec<String>,
    pub scene: Scene,
}

impl Point {
    /// `key=value, …` for messages.
    pub fn label(&self) -> String {
        let mut v: Vec<String> = self.keys.iter().map(|(k, x)| format!("{k}={x}")).collect();
        v.push(format!("seed={}", self.seed));
        v.join(", ")
    }
    /// The value of a swept key as a number (None if not swept or not numeric).
    pub fn num(&self, key: &str) -> Option<f64> {
        self.keys
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    }
}

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub name: String,
    pub description: String,
    pub file: PathBuf,
    pub scene_file: PathBuf,
    /// Swept keys, in axis order (zip groups contribute all their keys).
    pub keys: Vec<String>,
    pub species: Vec<String>,
    /// Overrides given from outside the file (`--set`, readings of `reproduce`).
    pub extra_sets: Vec<String>,
    pub points: Vec<Point>,
    /// What runs every point: `engine = "edmd"` (default), `"lammps"` or `"liggghts"`.
    pub engine: crate::run::Which,
    /// `mpi_ranks = N`: LAMMPS points run as `mpirun -np N lmp` (default 1, serial).
    pub mpi_ranks: u32,
    /// `dem_timeout = SECONDS`: kill a point's DEM engine after this long (default 6 h;
    /// a full-length LAMMPS point can take ~20 h). `sweep --timeout` overrides it.
    pub dem_timeout: Option<f64>,
    /// Independent replicas inside every point (`run --replicas K`, set by `reproduce`;
    /// 1 for a plain sweep). A stored point with fewer is not finished.
    pub point_replicas: usize,
}

const TOP_KEYS: [&str; 11] = [
    "version",
    "name",
    "description",
    "scene",
    "engine",
    "mpi_ranks",
    "dem_timeout",
    "replicas",
    "set",
    "grid",
    "zip",
];

/// A TOML value as a `--set` literal.
fn literal(v: &toml::Value) -> String {
    v.to_string()
}

/// Round a range value to 12 significant digits so that 0.1 steps print as 0.3, not
/// 0.30000000000000004 (the value ends up in point labels and the CSV).
fn tidy(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let s = format!("{:.11e}", x);
    s.parse().unwrap_or(x)
}

impl Sweep {
    /// Load and validate a sweep file; `extra_sets` are applied after the file's `set`.
    pub fn load(path: &Path, extra_sets: &[String]) -> Result<Sweep, SweepError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Io {
            file: file.clone(),
            msg: e.to_string(),
        })?;
        Self::from_str(&text, path, extra_sets)
    }

    pub fn from_str(text: &str, path: &Path, extra_sets: &[String]) -> Result<Sweep, SweepError> {
        let file = path.display().to_string();
        let key_err = |key: &str, msg: String| key_error(&file, key, msg);
        let root: toml::Table = toml::from_str(text).map_err(|e| SweepError::Parse {
            file: file.clone(),
            msg: e.to_string().lines().next().unwrap_or("").to_string(),
        })?;
        for k in root.keys() {
            if !TOP_KEYS.contains(&k.as_str()) {
                return Err(key_err(
                    k,
                    format!("unknown key; expected one of {}", TOP_KEYS.join(", ")),
                ));
            }
        }
        match root.get("version") {
            Some(toml::Value::Integer(1)) => {}
            Some(v) => {
                return Err(key_err(
                    "version",
                    format!("unsupported sweep version {v}; this nutcracker reads version 1"),
                ))
            }
            None => return Err(key_err("version", "missing (use version = 1)".into())),
        }
        let string = |k: &str| -> Result<Option<String>, SweepError> {
            match root.get(k) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(v) => Err(key_err(k, format!("must be a string, got {v}"))),
            }
        };
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let name = string("name")?.unwrap_or(stem);
        let description = string("description")?.unwrap_or_default();
        let engine: crate::run::Which = match string("engine")? {
            None => crate::run::Which::Edmd,
            Some(e) => e.parse().map_err(|m: String| key_err("engine", m))?,
        };
        let mpi_ranks = match root.get("mpi_ranks") {
            None => 1,
            Some(toml::Value::Integer(n)) if (1..=4096).contains(n) => *n as u32,
            Some(v) => {
                return Err(key_err(
                    "mpi_ranks",
                    format!("must be a whole number from 1 to 4096, got {v}"),
                ))
            }
        };
        engine
            .check_mpi_ranks(mpi_ranks)
            .map_err(|m| key_err("mpi_ranks", m))?;
        let dem_timeout = match root.get("dem_timeout") {
            None => None,
            Some(v) => match v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
                Some(t) if t > 0.0 && std::time::Duration::try_from_secs_f64(t).is_ok() => Some(t),
                _ => {
                    return Err(key_err(
                        "dem_timeout",
                        format!("must be a positive number of seconds, got {v}"),
                    ))
                }
            },
        };
        let scene_rel = string("scene")?
            .ok_or_else(|| key_err("scene", "missing: the base scene file".into()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let scene_file = dir.join(&scene_rel);
        let scene_text = std::fs::read_to_string(&scene_file).map_err(|e| {
            key_err(
                "scene",
                format!("cannot read `{}`: {e}", scene_file.display()),
            )
        })?;
        let replicas = match root.get("replicas") {
            None => 1,
            Some(toml::Value::Integer(n)) if *n >= 1 => *n as u64,
            Some(v) => {
                return Err(key_err(
                    "replicas",
                    format!("must be a whole number ≥ 1, got {v}"),
                ))
            }
        };

        let mut sets = Vec::new();
        match root.get("set") {
            None => {}
            Some(toml::Value::Table(t)) => {
                for (k, v) in t {
                    if v.is_table() || v.is_array() {
                        return Err(key_err(
                            &format!("set.{k}"),
                            "must be a single value".into(),
                        ));
                    }
                    sets.push(format!("{k}={}", literal(v)));
                }
            }
            Some(_) => return Err(key_err("set", "must be a table of KEY = value".into())),
        }
        sets.extend(extra_sets.iter().cloned());

        // Axes: each is a list of (key, value) rows of equal length.
        let (axes, keys) = read_axes(&root, &file)?;

        check_points(&root, &file, &axes, &keys, replicas)?;
        let scene_name = scene_file.display().to_string();
        let base = Scene::from_str(&scene_text, &scene_name, &sets)
            .map_err(|e| key_err("scene", e.to_string()))?;
        let species = base.species.iter().map(|s| s.name.clone()).collect();

        // Cartesian product, the last axis fastest, then replicas innermost.
        let points = build_points(
            &file,
            &axes,
            &sets,
            &scene_text,
            &scene_name,
            replicas,
            engine,
        )?;
        Ok(Sweep {
            name,
            description,
            // Absolute, so that `gather` and Slurm tasks find them from any directory.
            file: std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()),
            scene_file: std::fs::canonicalize(&scene_file).unwrap_or(scene_file),
            keys,
            species,
            extra_sets: extra_sets.to_vec(),
            points,
            engine,
            mpi_ranks,
            dem_timeout,
            point_replicas: 1,
        })
    }
}

/// One swept axis: rows of (key, value), all of one length.
type Axis = Vec<Vec<(String, toml::Value)>>;

/// An error at `key` of the sweep file `file`.
fn key_error(file: &str, key: &str, msg: String) -> SweepError {
    SweepError::Key {
        file: file.to_string(),
        key: key.to_string(),
        msg,
    }
}

/// The swept axes (`[grid]` keys and `[[zip]]` groups), each a list of (key, value) rows
/// of equal length, and the swept keys in order.
fn read_axes(root: &toml::Table, file: &str) -> Result<(Vec<Axis>, Vec<String>), SweepError> {
    let key_err = |key: &str, msg: String| key_error(file, key, msg);
    let mut axes: Vec<Axis> = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    let seen = |k: &str, at: &str, keys: &mut Vec<String>| -> Result<(), SweepError> {
        if keys.iter().any(|x| x == k) {
            return Err(key_err(at, format!("`{k}` is swept twice")));
        }
        keys.push(k.to_string());
        Ok(())
    };
    match root.get("grid") {
        None => {}
        Some(toml::Value::Table(t)) => {
            for (k, v) in t {
                let at = format!("grid.{k}");
                let vals = values(v, &at, file)?;
                seen(k, &at, &mut keys)?;
                axes.push(vals.into_iter().map(|x| vec![(k.clone(), x)]).collect());
            }
        }
        Some(_) => return Err(key_err("grid", "must be a table of KEY = values".into())),
    }
    match root.get("zip") {
        None => {}
        Some(toml::Value::Array(groups)) => {
            for (g, group) in groups.iter().enumerate() {
                let t = group.as_table().ok_or_else(|| {
                    key_err(&format!("zip[{g}]"), "must be a table [[zip]]".into())
                })?;
                if t.is_empty() {
                    return Err(key_err(&format!("zip[{g}]"), "is empty".into()));
                }
                let mut cols: Vec<(String, Vec<toml::Value>)> = Vec::new();
                for (k, v) in t {
                    let at = format!("zip[{g}].{k}");
                    let vals = values(v, &at, file)?;
                    if let Some((k0, v0)) = cols.first() {
                        if v0.len() != vals.len() {
                            return Err(key_err(
                                &at,
                                format!(
                                    "has {} values but `{k0}` in the same zip group has {}",
                                    vals.len(),
                                    v0.len()
                                ),
                            ));
                        }
                    }
                    seen(k, &at, &mut keys)?;
                    cols.push((k.clone(), vals));
                }
                let n = cols[0].1.len();
                axes.push(
                    (0..n)
                        .map(|i| {
                            cols.iter()
                                .map(|(k, v)| (k.clone(), v[i].clone()))
                                .collect()
                        })
                        .collect(),
                );
            }
        }
        Some(_) => return Err(key_err("zip", "must be an array of tables [[zip]]".into())),
    }

    Ok((axes, keys))
}

/// A swept seed with replicas is refused, and so is a sweep with too many points.
fn check_points(
    root: &toml::Table,
    file: &str,
    axes: &[Axis],
    keys: &[String],
    replicas: u64,
) -> Result<(), SweepError> {
    let key_err = |key: &str, msg: String| key_error(file, key, msg);
    // Replicas renumber init.seed: a swept seed would make replicas of one point
    // the same runs as other points, counted as independent.
    if replicas > 1 {
        if let Some(k) = keys.iter().find(|k| k.as_str() == "init.seed") {
            let at = axes_key(root, k);
            return Err(key_err(
                &at,
                format!(
                    "init.seed is swept and replicas = {replicas} renumbers it too: points \
                     would repeat each other's runs and count as independent (sweep the \
                     seed or use replicas, not both)"
                ),
            ));
        }
    }
    // Points are built eagerly, each with its scene: bound their number first (in
    // f64, as a product of axis lengths can overflow).
    let n_points = axes.iter().map(|a| a.len() as f64).product::<f64>() * replicas as f64;
    if !(n_points <= crate::scene::limits::MAX_SWEEP_POINTS) {
        let key = if replicas as f64 > n_points.sqrt() {
            "replicas"
        } else if root.contains_key("grid") {
            "grid"
        } else {
            "zip"
        };
        return Err(key_err(
            key,
            format!(
                "the sweep has {} points (about {} of memory for their scenes); at most {}",
                crate::scene::limits::sci(n_points),
                crate::scene::limits::bytes(n_points * crate::scene::limits::BYTES_PER_SWEEP_POINT),
                crate::scene::limits::MAX_SWEEP_POINTS
            ),
        ));
    }
    Ok(())
}

/// The points: the Cartesian product of the axes, the last axis fastest, then replicas
/// innermost, each with its scene.
fn build_points(
    file: &str,
    axes: &[Axis],
    sets: &[String],
    scene_text: &str,
    scene_name: &str,
    replicas: u64,
    engine: crate::run::Which,
) -> Result<Vec<Point>, SweepError> {
    let key_err = |key: &str, msg: String| key_error(file, key, msg);
    let mut combos: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
    for axis in axes {
        let mut next = Vec::with_capacity(combos.len() * axis.len());
        for c in &combos {
            for row in axis {
                let mut c2 = c.clone();
                c2.extend(row.iter().cloned());
                next.push(c2);
            }
        }
        combos = next;
    }
    let total = combos.len() * replicas as usize;
    let width = (total.max(1) - 1).to_string().len().max(4);
    let mut points = Vec::with_capacity(total);
    for combo in combos {
        let mut psets = sets.to_vec();
        psets.extend(combo.iter().map(|(k, v)| format!("{k}={}", literal(v))));
        let at_seed = Scene::from_str(scene_text, scene_name, &psets);
        for r in 0..replicas {
            let index = points.len();
            let id = format!("p{index:0width$}");
            let keys_label = combo
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ");
            let perr = |msg: String| SweepError::Point {
                file: file.to_string(),
                point: id.clone(),
                keys: keys_label.clone(),
                msg,
            };
            let s0 = at_seed.as_ref().map_err(|e| perr(e.to_string()))?;
            // Seeds are TOML integers (i64): refuse rather than fail to parse one.
            let seed = s0
                .init
                .seed
                .checked_add(r)
                .filter(|&s| s <= crate::scene::MAX_SEED)
                .ok_or_else(|| {
                    key_err(
                        "replicas",
                        format!(
                            "seeds init.seed = {} to init.seed + {} exceed {} (scene seeds are \
                             64-bit signed TOML integers)",
                            s0.init.seed,
                            replicas - 1,
                            crate::scene::MAX_SEED
                        ),
                    )
                })?;
            let mut fsets = psets.clone();
            fsets.push(format!("init.seed={seed}"));
            let scene =
                Scene::from_str(scene_text, scene_name, &fsets).map_err(|e| perr(e.to_string()))?;
            // Memory estimated before any point runs (sweeps have no --force).
            scene
                .check_demand(
                    &crate::scene::limits::Demand {
                        dem: engine != crate::run::Which::Edmd,
                        ..Default::default()
                    },
                    false,
                )
                .map_err(|e| perr(e.to_string()))?;
            points.push(Point {
                index,
                id,
                keys: combo.clone(),
                seed,
                sets: fsets,
                scene,
            });
        }
    }
    Ok(points)
}

/// Where a swept key was given: `grid.KEY` or the zip group holding it.
fn axes_key(root: &toml::Table, k: &str) -> String {
    if root
        .get("grid")
        .and_then(|g| g.as_table())
        .is_some_and(|g| g.contains_key(k))
    {
        return format!("grid.{k}");
    }
    if let Some(toml::Value::Array(groups)) = root.get("zip") {
        if let Some(g) = groups
            .iter()
            .position(|g| g.as_table().is_some_and(|t| t.contains_key(k)))
        {
            return format!("zip[{g}].{k}");
        }
    }
    k.to_string()
}

/// The values of one swept key: a non-empty list of scalars or `{from, to, steps}`.
fn values(v: &toml::Value, at: &str, file: &str) -> Result<Vec<toml::Value>, SweepError> {
    let err = |msg: String| key_error(file, at, msg);
    match v {
        toml::Value::Array(a) => {
            if a.is_empty() {
                return Err(err("empty list of values".into()));
            }
            if let Some(x) = a.iter().find(|x| x.is_array() || x.is_table()) {
                return Err(err(format!("values must be single values, got {x}")));
            }
            Ok(a.clone())
        }
        toml::Value::Table(t) => {
            for k in t.keys() {
                if !["from", "to", "steps"].contains(&k.as_str()) {
                    return Err(err(format!(
                        "unknown range key `{k}`; a range is {{ from, to, steps }}"
                    )));
                }
            }
            let num = |k: &str| -> Result<(f64, bool), SweepError> {
                match t.get(k) {
                    Some(toml::Value::Float(x)) if x.is_finite() => Ok((*x, false)),
                    Some(toml::Value::Integer(i)) => Ok((*i as f64, true)),
                    Some(x) => Err(err(format!("range `{k}` must be a number, got {x}"))),
                    None => Err(err(format!("range needs `{k}`"))),
                }
            };
            let (from, fi) = num("from")?;
            let (to, ti) = num("to")?;
            let steps = match t.get("steps") {
                Some(toml::Value::Integer(n)) if *n >= 1 => *n as usize,
                Some(x) => {
                    return Err(err(format!(
                        "range `steps` must be a whole number ≥ 1, got {x}"
                    )))
                }
                None => return Err(err("range needs `steps`".into())),
            };
            if steps == 1 && from != to {
                return Err(err(
                    "range with steps = 1 needs from = to (use steps ≥ 2)".into()
                ));
            }
            let vals: Vec<f64> = (0..steps)
                .map(|i| {
                    if steps == 1 {
                        from
                    } else {
                        tidy(from + (to - from) * i as f64 / (steps - 1) as f64)
                    }
                })
                .collect();
            // Integer endpoints with integral steps stay integers (counts, seeds).
            let ints = fi && ti && vals.iter().all(|x| x.fract() == 0.0);
            Ok(vals
                .into_iter()
                .map(|x| {
                    if ints {
                        toml::Value::Integer(x as i64)
                    } else {
                        toml::Value::Float(x)
                    }
                })
                .collect())
        }
        other => Err(err(format!(
            "must be a list of values or a range {{ from, to, steps }}, got {other}"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(body: &str) -> Result<Sweep, SweepError> {
        let dir = tempfile::tempdir().unwrap();
        let scene = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/fig1b.toml"),
        )
        .unwrap();
        std::fs::write(dir.path().join("base.toml"), scene).unwrap();
        let p = dir.path().join("s.toml");
        let text = format!("version = 1\nscene = \"base.toml\"\n{body}");
        Sweep::from_str(&text, &p, &[])
    }

    #[test]
    fn grid_zip_and_replicas_cross_in_order() {
        let s = sweep(
            "replicas = 2\n[set]\n\"run.sampling\" = 10.0\n[grid]\n\"species.B.restitution\" = { from = 0.3, to = 0.5, steps = 3 }\n[[zip]]\n\"species.B.diameter\" = [1.5, 2.0]\n\"species.B.mass\" = [2.25, 4.0]\n",
        )
        .unwrap();
        assert_eq!(s.points.len(), 3 * 2 * 2);
        assert_eq!(
            s.keys,
            [
                "species.B.restitution",
                "species.B.diameter",
                "species.B.mass"
            ]
        );
        let p = &s.points[3];
        // index 3 = restitution 0.3, second zip row, second replica.
        assert_eq!(p.num("species.B.restitution"), Some(0.3));
        assert_eq!(p.scene.species[1].diameter, 2.0);
        assert_eq!(p.scene.species[1].mass, 4.0);
        assert_eq!(p.seed, 2);
        assert_eq!(p.scene.init.seed, 2);
        assert_eq!(s.points[4].num("species.B.restitution"), Some(0.4));
        assert_eq!(s.points[11].scene.species[1].restitution, 0.5);
        assert_eq!(s.points[0].scene.run.sampling, 10.0);
        assert_eq!(s.points[0].id, "p0000");
        // Same keys, different seeds: different hashes.
        assert_ne!(s.points[0].scene.hash, s.points[1].scene.hash);
    }

    #[test]
    fn integer_ranges_stay_integers() {
        let s = sweep("[grid]\n\"species.B.count\" = { from = 10, to = 30, steps = 3 }\n").unwrap();
        let counts: Vec<usize> = s.points.iter().map(|p| p.scene.species[1].count).collect();
        assert_eq!(counts, [10, 20, 30]);
    }

    #[test]
    fn mistakes_name_the_key() {
        let cases = [
            ("[grid]\n\"species.B.mass\" = []\n", "grid.species.B.mass"),
            ("[grid]\n\"species.B.mass\" = [0.0]\n", "species[1].mass"),
            ("[[zip]]\na = [1, 2]\nb = [1]\n", "zip[0].b"),
            ("replicas = 0\n", "replicas"),
            ("colour = 1\n", "colour"),
        ];
        for (body, want) in cases {
            let e = sweep(body).unwrap_err().to_string();
            assert!(e.contains(want), "{body}: {e}");
            assert!(e.contains("s.toml"), "{e}");
        }
    }
}
