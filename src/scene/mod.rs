//! Scene stage: a TOML file (plus `--set KEY=VALUE` overrides) → raw serde structs →
//! a validated [`Scene`]. Every error names the key path (e.g. `species[1].mass`) and,
//! where it comes from a file, the file.

pub mod init;
pub mod limits;
mod model;
pub mod raw;

use crate::base::EngineId;
pub use model::{CompareSpec, Dem, Floor, Init, Run, Scene, SceneError, Species, Top, Waveform};
use raw::RawScene;
use std::path::Path;

impl Scene {
    /// Refuse a run whose memory (or dump) estimate exceeds the limits of
    /// [`limits::check_demand`]; one line naming the key and the estimate.
    pub fn check_demand(
        &self,
        d: &limits::Demand,
        force: bool,
    ) -> Result<limits::Estimate, SceneError> {
        limits::check_demand(self, d, force).map_err(|(key, msg)| SceneError::Key {
            file: self.name.clone(),
            key,
            msg,
        })
    }

    /// This scene with further `--set` overrides on top (e.g. another seed for a
    /// replica), validated like a file.
    pub fn with_sets(&self, sets: &[String]) -> Result<Scene, SceneError> {
        let text = toml::to_string(&self.raw).map_err(|e| SceneError::Parse {
            file: self.name.clone(),
            msg: e.to_string(),
        })?;
        let mut s = Self::from_str(&text, &self.name, sets)?;
        s.sets = self.sets.iter().chain(sets).cloned().collect();
        Ok(s)
    }

    /// Load a scene file with `--set` overrides (each `KEY=VALUE`).
    pub fn load(path: &Path, sets: &[String]) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            one_line(SceneError::Io {
                file: file.clone(),
                msg: e.to_string(),
            })
        })?;
        Self::from_str(&text, &file, sets)
    }

    fn parse(text: &str, file: &str, sets: &[String]) -> Result<Scene, SceneError> {
        let mut value: toml::Value = toml::from_str(text).map_err(|e| SceneError::Parse {
            file: file.to_string(),
            msg: one_line_toml_error(&e.to_string()),
        })?;
        let mut set_paths = Vec::with_capacity(sets.len());
        for s in sets {
            let (path, created) = apply_set_at(&mut value, s)?;
            set_paths.push((s.as_str(), path));
            // A table the override created is its doing too (`--set A.b=1` makes `A`).
            if let Some(c) = created {
                set_paths.push((s.as_str(), c));
            }
        }
        let mut scene = Self::from_value(value, file).map_err(|e| blame_set(e, &set_paths))?;
        scene.sets = sets.to_vec();
        Ok(scene)
    }

    /// [`Scene::from_str`]; every error message is one line, whatever the input held.
    pub fn from_str(text: &str, file: &str, sets: &[String]) -> Result<Scene, SceneError> {
        Self::parse(text, file, sets).map_err(one_line)
    }

    fn from_value(value: toml::Value, file: &str) -> Result<Scene, SceneError> {
        let raw: RawScene = serde_path_to_error::deserialize(value).map_err(|e| {
            let key = e.path().to_string();
            SceneError::Key {
                file: file.to_string(),
                key: if key == "." {
                    "(top level)".into()
                } else {
                    key
                },
                // The TOML deserializer appends "\nin `KEY`": the key is already named.
                msg: e
                    .into_inner()
                    .to_string()
                    .lines()
                    .next()
                    .unwrap_or("")
                    .trim_end()
                    .to_string(),
            }
        })?;
        validate(raw, file)
    }
}

/// Control characters (a newline in a `--set` argument or a species name) shown
/// escaped, so that a message stays one line.
fn printable(s: String) -> String {
    if !s.chars().any(char::is_control) {
        return s;
    }
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn one_line(e: SceneError) -> SceneError {
    match e {
        SceneError::Parse { file, msg } => SceneError::Parse {
            file: printable(file),
            msg: printable(msg),
        },
        SceneError::Key { file, key, msg } => SceneError::Key {
            file: printable(file),
            key: printable(key),
            msg: printable(msg),
        },
        SceneError::Set { arg, msg } => SceneError::Set {
            arg: printable(arg),
            msg: printable(msg),
        },
        SceneError::Io { file, msg } => SceneError::Io {
            file: printable(file),
            msg: printable(msg),
        },
    }
}

/// An error at a key that a `--set` wrote is the override's fault, not the file's: name
/// the argument (the last one wins, as it is the value that was used).
fn blame_set(e: SceneError, set_paths: &[(&str, String)]) -> SceneError {
    let SceneError::Key { key, msg, file } = e else {
        return e;
    };
    let under = |p: &str| {
        key == p
            || key
                .strip_prefix(p)
                .is_some_and(|r| r.starts_with('.') || r.starts_with('['))
    };
    match set_paths.iter().rev().find(|(_, p)| under(p)) {
        Some((arg, _)) => SceneError::Set {
            arg: arg.to_string(),
            msg: format!("key `{key}`: {msg}"),
        },
        None => SceneError::Key { file, key, msg },
    }
}

/// Apply one `KEY=VALUE` override to a TOML tree. Keys are dotted paths; an array
/// element is chosen by index (`species.1.mass`) or, for species, by name
/// (`species.B.mass`). Values are TOML literals; a bare word is taken as a string.
/// Returns the key path in the form errors use (`species[1].mass`).
pub fn apply_set(root: &mut toml::Value, arg: &str) -> Result<String, SceneError> {
    apply_set_at(root, arg).map(|(path, _)| path)
}

/// [`apply_set`], also returning the path of the first table it had to create.
fn apply_set_at(root: &mut toml::Value, arg: &str) -> Result<(String, Option<String>), SceneError> {
    let err = |msg: String| SceneError::Set {
        arg: arg.to_string(),
        msg,
    };
    let (key, val) = arg
        .split_once('=')
        .ok_or_else(|| err("expected KEY=VALUE".into()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(err("empty key".into()));
    }
    let val = val.trim();
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {val}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(val.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut path = String::new();
    let mut created: Option<String> = None;
    let mut cur = root;
    for (k, part) in parts.iter().enumerate() {
        let last = k + 1 == parts.len();
        cur = match cur {
            toml::Value::Table(t) => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(part);
                if last {
                    t.insert(part.to_string(), value);
                    return Ok((path, created));
                }
                if created.is_none() && !t.contains_key(*part) {
                    created = Some(path.clone());
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let idx = match part.parse::<usize>() {
                    Ok(i) => i,
                    Err(_) => a
                        .iter()
                        .position(|e| e.get("name").and_then(|n| n.as_str()) == Some(part))
                        .ok_or_else(|| err(format!("no element named `{part}`")))?,
                };
                let len = a.len();
                let el = a
                    .get_mut(idx)
                    .ok_or_else(|| err(format!("index {idx} out of range (length {len})")))?;
                path.push_str(&format!("[{idx}]"));
                if last {
                    *el = value;
                    return Ok((path, created));
                }
                el
            }
            _ => {
                return Err(err(format!(
                    "`{}` is a value, not a table",
                    parts[..k].join(".")
                )))
            }
        };
    }
    Ok((path, created))
}

/// Largest seed: scene files hold seeds as TOML integers, which are 64-bit signed.
pub const MAX_SEED: u64 = i64::MAX as u64;

/// Most disks a scene may hold (about 10 GB of event-loop state).
pub const MAX_DISKS: i64 = 100_000_000;

pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Removes every `null` member of every object, recursively (the hash's canonical form).
fn drop_nulls(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|_, x| !x.is_null());
            m.values_mut().for_each(drop_nulls);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(drop_nulls),
        _ => {}
    }
}

/// Errors that name the scene file and a key, and the value checks the sections share.
struct Keys<'a> {
    file: &'a str,
}

impl Keys<'_> {
    fn bad(&self, key: &str, msg: String) -> SceneError {
        SceneError::Key {
            file: self.file.to_string(),
            key: key.to_string(),
            msg,
        }
    }

    fn pos(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.bad(key, format!("must be a positive number, got {v}")))
        }
    }

    fn nonneg(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.bad(key, format!("must be zero or positive, got {v}")))
        }
    }

    fn rest(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        if !(v.is_finite() && v > 0.0 && v <= 1.0) {
            Err(self.bad(key, format!("restitution must lie in (0, 1], got {v}")))
        } else if v < limits::MIN_RESTITUTION {
            Err(self.bad(
                key,
                format!(
                    "restitution {} is below {:e}: the DEM decks cannot damp a contact that hard \
                     (they clamp at {:e}) and the event-driven rebounds stall in an inelastic \
                     collapse (Zeno)",
                    limits::sci(v),
                    limits::MIN_RESTITUTION,
                    limits::MIN_RESTITUTION
                ),
            ))
        } else {
            Ok(v)
        }
    }
}

fn validate(raw: RawScene, file: &str) -> Result<Scene, SceneError> {
    let ck = &Keys { file };
    if raw.version != 1 {
        return Err(ck.bad(
            "version",
            format!(
                "unsupported scene version {}; this nutcracker reads version 1",
                raw.version
            ),
        ));
    }
    let (width, top) = read_box(ck, &raw)?;
    let gravity = ck.nonneg("gravity", raw.gravity.unwrap_or(0.0))?;
    let floor = read_floor(ck, &raw, top, gravity)?;
    let species = read_species(ck, &raw)?;
    let pr = read_pairs(ck, &raw, &species)?;
    let (tc, rest_time, max_events_per_tc) = read_collapse(ck, &raw, &floor, gravity, &species)?;
    let init = read_init(ck, &raw)?;
    // A steady state to wait for exists when the floor drives the bed or nothing
    // dissipates; a bed cooling on a static floor only settles (see `read_run`).
    let driven = floor.as_ref().is_some_and(|f| f.moving());
    let conservative = pr.iter().flatten().all(|&a| a == 1.0)
        && floor.as_ref().is_none_or(|f| f.restitution == 1.0);
    let run = read_run(ck, &raw, &species, driven || conservative)?;
    let dem = read_dem(ck, &raw)?;
    check_initial_region(ck, width, top, &floor, &species, &init)?;
    let compare = validate_compare(raw.compare.as_ref(), ck)?;
    let hash = scene_hash(&raw);
    let dem_hash = scene_hash(&raw::RawScene {
        collapse: None,
        ..raw.clone()
    });
    let scene = Scene {
        name: raw.name.clone().unwrap_or_else(|| "scene".into()),
        width,
        top,
        gravity,
        floor,
        species,
        pair_restitution: pr,
        tc,
        rest_time,
        max_events_per_tc,
        init,
        run,
        dem,
        compare,
        hash,
        dem_hash,
        raw,
        sets: Vec::new(),
    };
    limits::check(&scene).map_err(|(key, msg)| ck.bad(&key, msg))?;
    Ok(scene)
}

/// The `[box]` table: its width and top.
fn read_box(ck: &Keys, raw: &RawScene) -> Result<(f64, Top), SceneError> {
    let width = ck.pos("box.width", raw.box_.width)?;
    let top = match raw.box_.top.as_deref().unwrap_or("open") {
        "open" => {
            if raw.box_.height.is_some() {
                return Err(ck.bad(
                    "box.height",
                    "an open top takes no height (set box.top = \"wall\" for a ceiling)".into(),
                ));
            }
            Top::Open
        }
        "wall" => Top::Wall {
            height: ck.pos(
                "box.height",
                raw.box_.height.ok_or_else(|| {
                    ck.bad("box.height", "required when box.top = \"wall\"".into())
                })?,
            )?,
        },
        "periodic" => Top::Periodic {
            height: ck.pos(
                "box.height",
                raw.box_.height.ok_or_else(|| {
                    ck.bad("box.height", "required when box.top = \"periodic\"".into())
                })?,
            )?,
        },
        other => {
            return Err(ck.bad(
                "box.top",
                format!("unknown top `{other}`; expected \"open\", \"wall\" or \"periodic\""),
            ))
        }
    };
    Ok((width, top))
}

/// The `[floor]` table, which a periodic box must not have (nor gravity).
fn read_floor(
    ck: &Keys,
    raw: &RawScene,
    top: Top,
    gravity: f64,
) -> Result<Option<Floor>, SceneError> {
    let floor = match (&raw.floor, top) {
        (Some(_), Top::Periodic { .. }) => {
            return Err(ck.bad(
                "floor",
                "a periodic box (box.top = \"periodic\") has no floor".into(),
            ))
        }
        (None, Top::Periodic { .. }) => None,
        (None, _) => {
            return Err(ck.bad(
                "floor",
                "missing: a box with a floor needs a [floor] table (or box.top = \"periodic\")"
                    .into(),
            ))
        }
        (Some(f), _) => {
            let waveform = match f.waveform.as_str() {
                "static" => Waveform::Static,
                "sine" => Waveform::Sine,
                "biparabolic" | "bi-parabolic" => Waveform::Biparabolic,
                other => {
                    return Err(ck.bad(
                        "floor.waveform",
                        format!(
                            "unknown waveform `{other}`; expected \"static\", \"sine\" or \"biparabolic\""
                        ),
                    ))
                }
            };
            let (amplitude, omega) = if waveform == Waveform::Static {
                if let Some(a) = f.amplitude {
                    if a != 0.0 {
                        return Err(ck.bad(
                            "floor.amplitude",
                            "a static floor has no amplitude (remove it or choose a waveform)"
                                .into(),
                        ));
                    }
                }
                (
                    0.0,
                    f.omega
                        .map(|w| ck.pos("floor.omega", w))
                        .transpose()?
                        .unwrap_or(1.0),
                )
            } else {
                let a = f.amplitude.ok_or_else(|| {
                    ck.bad("floor.amplitude", "required for a moving floor".into())
                })?;
                if !(a.is_finite() && a >= 0.0) {
                    return Err(ck.bad(
                        "floor.amplitude",
                        format!("must be zero or positive, got {a}"),
                    ));
                }
                let w = f
                    .omega
                    .ok_or_else(|| ck.bad("floor.omega", "required for a moving floor".into()))?;
                (a, ck.pos("floor.omega", w)?)
            };
            Some(Floor {
                waveform,
                amplitude,
                omega,
                restitution: ck.rest("floor.restitution", f.restitution.unwrap_or(1.0))?,
            })
        }
    };
    if matches!(top, Top::Periodic { .. }) && gravity != 0.0 {
        return Err(ck.bad(
            "gravity",
            "a periodic box (box.top = \"periodic\") cannot have gravity".into(),
        ));
    }
    Ok(floor)
}

/// The `[[species]]` tables.
fn read_species(ck: &Keys, raw: &RawScene) -> Result<Vec<Species>, SceneError> {
    if raw.species.is_empty() {
        return Err(ck.bad("species", "at least one [[species]] is required".into()));
    }
    if raw.species.len() > 8 {
        return Err(ck.bad("species", "at most 8 species are supported".into()));
    }
    let mut species = Vec::new();
    for (i, s) in raw.species.iter().enumerate() {
        let k = |f: &str| format!("species[{i}].{f}");
        if s.name.is_empty()
            || s.name
                .chars()
                .any(|c| !c.is_ascii_alphanumeric() && c != '_')
        {
            return Err(ck.bad(
                &k("name"),
                format!("`{}` is not a valid name (letters, digits, _)", s.name),
            ));
        }
        if species.iter().any(|o: &Species| o.name == s.name) {
            return Err(ck.bad(&k("name"), format!("duplicate species name `{}`", s.name)));
        }
        if s.count <= 0 {
            return Err(ck.bad(
                &k("count"),
                format!("must be a positive integer, got {}", s.count),
            ));
        }
        // Beyond this the initial state alone would not fit in memory; refuse it here
        // rather than fail an allocation later.
        let total: i128 = species
            .iter()
            .map(|o: &Species| o.count as i128)
            .sum::<i128>()
            + s.count as i128;
        if total > MAX_DISKS as i128 {
            return Err(ck.bad(
                &k("count"),
                format!("{total} disks in all is more than the supported {MAX_DISKS}"),
            ));
        }
        species.push(Species {
            name: s.name.clone(),
            count: s.count as usize,
            diameter: ck.pos(&k("diameter"), s.diameter)?,
            mass: ck.pos(&k("mass"), s.mass)?,
            restitution: ck.rest(&k("restitution"), s.restitution)?,
        });
    }
    check_species_sizes(&species, ck)?;
    Ok(species)
}

/// Pair restitutions: the mean of the two species' unless a `[[pair]]` gives it.
fn read_pairs(ck: &Keys, raw: &RawScene, species: &[Species]) -> Result<Vec<Vec<f64>>, SceneError> {
    let ns = species.len();
    let mut pr = vec![vec![0.0; ns]; ns];
    for i in 0..ns {
        for j in 0..ns {
            pr[i][j] = 0.5 * (species[i].restitution + species[j].restitution);
        }
    }
    for (p, pair) in raw.pair.iter().enumerate() {
        let key = format!("pair[{p}].species");
        if pair.species.len() != 2 {
            return Err(ck.bad(&key, "must name exactly two species".into()));
        }
        let idx = |n: &str| {
            species
                .iter()
                .position(|s| s.name == n)
                .ok_or_else(|| ck.bad(&key, format!("no species named `{n}`")))
        };
        let (a, b) = (idx(&pair.species[0])?, idx(&pair.species[1])?);
        if let Some(q) = raw.pair[..p].iter().position(|o| {
            let n = |k: usize| o.species.get(k).map(String::as_str);
            let (x, y) = (pair.species[0].as_str(), pair.species[1].as_str());
            (n(0), n(1)) == (Some(x), Some(y)) || (n(0), n(1)) == (Some(y), Some(x))
        }) {
            return Err(ck.bad(
                &key,
                format!(
                    "the pair {}-{} is already given by pair[{q}]",
                    pair.species[0], pair.species[1]
                ),
            ));
        }
        let r = ck.rest(&format!("pair[{p}].restitution"), pair.restitution)?;
        pr[a][b] = r;
        pr[b][a] = r;
    }
    Ok(pr)
}

/// Default of `collapse.max_events_per_tc`. Measured per disk within t_c over 8 polls
/// (reference/robustness.md): the vibrated reference and test scenes 3·10⁻⁴ – 7·10⁻³,
/// stress-settle until it jams (t = 13) 5·10⁻², so at least 200 times below; the jammed
/// `tests/scenes/hard/settle.toml` passes 10 at t = 6.64 and reaches 45. With 10 events
/// within t_c a disk's collisions all but never (e⁻¹⁰, were they Poisson) find both
/// partners free of a collision within t_c: TC makes them all elastic.
pub const MAX_EVENTS_PER_TC: f64 = 10.0;

/// The `[collapse]` table: (tc, rest_time, max_events_per_tc).
fn read_collapse(
    ck: &Keys,
    raw: &RawScene,
    floor: &Option<Floor>,
    gravity: f64,
    species: &[Species],
) -> Result<(f64, f64, f64), SceneError> {
    let c = raw.collapse.clone().unwrap_or(raw::RawCollapse {
        tc: None,
        rest_time: None,
        max_events_per_tc: None,
    });
    let tc = ck.nonneg("collapse.tc", c.tc.unwrap_or(0.0))?;
    // The simulator puts disks to rest on a static or bi-parabolic inelastic floor, but
    // not on a sine floor: there, only the TC model stops the infinite bounce sequence.
    if let Some(f) = &floor {
        if gravity > 0.0
            && f.moving()
            && f.waveform == Waveform::Sine
            && f.restitution < 1.0
            && tc == 0.0
        {
            return Err(ck.bad(
                "collapse.tc",
                format!(
                    "a sine floor with floor.restitution < 1 needs collapse.tc > 0 (e.g. 1e-4): \
                     disks cannot be put to rest on a sine floor, and without the TC model \
                     their bounces on it collapse (floor.restitution = {}, collapse.tc = 0)",
                    f.restitution
                ),
            ));
        }
    }
    let rest_time = ck.nonneg(
        "collapse.rest_time",
        c.rest_time.unwrap_or(if tc > 0.0 { tc } else { 1e-6 }),
    )?;
    // A disk whose remaining bounces would last less than rest_time is put to rest, and
    // contacts slower than g·rest_time neither wake a resting disk nor rebound below
    // that speed: beyond a hundredth of the free-fall time over the smallest diameter,
    // √(σ/g), disks visibly in motion (rising up to 10⁻⁴ σ) would be frozen.
    // Only a rest_time given explicitly: the default follows collapse.tc, which
    // `limits` bounds with its own reason.
    if gravity > 0.0 && c.rest_time.is_some() {
        let smin = species
            .iter()
            .map(|s| s.diameter)
            .fold(f64::INFINITY, f64::min);
        let limit = 1e-2 * (smin / gravity).sqrt();
        if rest_time > limit {
            return Err(ck.bad(
                "collapse.rest_time",
                format!(
                    "must be at most {limit:.3e} (a hundredth of the free-fall time over the \
                     smallest diameter, √(σ/g)): disks whose bounces last less than rest_time \
                     are put to rest, so a longer one freezes disks visibly in motion, got \
                     {rest_time:e}"
                ),
            ));
        }
    }
    let max_events_per_tc = match c.max_events_per_tc {
        None => MAX_EVENTS_PER_TC,
        Some(_) if tc == 0.0 => {
            return Err(ck.bad(
                "collapse.max_events_per_tc",
                "needs collapse.tc > 0: it bounds the events per disk within one tc \
                 (without TC, inelastic collapse is caught by the clock no longer advancing)"
                    .to_string(),
            ))
        }
        Some(m) if m.is_finite() && (1.0..=1e9).contains(&m) => m,
        Some(m) => {
            return Err(ck.bad(
                "collapse.max_events_per_tc",
                format!(
                    "must be between 1 and 1e9 (below one event per disk within tc the TC \
                     model works as meant and the bound would end healthy runs), got {m}"
                ),
            ))
        }
    };
    Ok((tc, rest_time, max_events_per_tc))
}

/// The `[init]` table.
fn read_init(ck: &Keys, raw: &RawScene) -> Result<Init, SceneError> {
    let i = raw.init.clone().unwrap_or(raw::RawInit {
        seed: None,
        temperature: None,
        height: None,
        spacing: None,
    });
    let init = Init {
        seed: i.seed.unwrap_or(1),
        temperature: ck.nonneg("init.temperature", i.temperature.unwrap_or(1.0))?,
        height: i.height.map(|h| ck.pos("init.height", h)).transpose()?,
        spacing: {
            let s = ck.pos("init.spacing", i.spacing.unwrap_or(1.05))?;
            if s < 1.0 {
                return Err(ck.bad(
                    "init.spacing",
                    format!("must be at least 1 (disks would overlap), got {s}"),
                ));
            }
            s
        },
    };
    Ok(init)
}

/// Smallest default ceiling of the automatic warm-up (`run.max_warmup`, else
/// max(10·run.warmup, this)).
const MIN_AUTO_CEILING: f64 = 2000.0;

/// The `[run]` table.
fn read_run(
    ck: &Keys,
    raw: &RawScene,
    species: &[Species],
    steady: bool,
) -> Result<Run, SceneError> {
    let r = &raw.run;
    let sigma_min = species
        .iter()
        .map(|s| s.diameter)
        .fold(f64::INFINITY, f64::min);
    let warmup = ck.nonneg("run.warmup", r.warmup)?;
    // Issue 14: the warm-up comes from stationarity detection unless the scene asks for a
    // fixed one, so a new scene's window does not silently hold its transient. Without a
    // steady state (an inelastic bed on a static floor cools and settles) there is nothing
    // to detect, so such a scene keeps its fixed warm-up unless it asks for "auto".
    // The default ceiling saturates rather than overflows: a huge warm-up is then refused
    // by the size limits under its own key.
    let default_ceiling = (10.0 * warmup).max(MIN_AUTO_CEILING).min(f64::MAX);
    let mode = r
        .equilibrate
        .as_deref()
        .unwrap_or(if steady { "auto" } else { "fixed" });
    let auto_warmup = match mode {
        "fixed" if r.equilibrate.is_none() && r.max_warmup.is_some() => {
            return Err(ck.bad(
                "run.max_warmup",
                "only with run.equilibrate = \"auto\" (the default only when the floor \
                 vibrates or nothing dissipates: a bed cooling on a static floor has no \
                 steady state to wait for)"
                    .into(),
            ));
        }
        // An explicit "fixed" may keep a ceiling from the file (compare's DEM runs).
        "fixed" => None,
        "auto" => {
            let m = r.max_warmup.unwrap_or(default_ceiling);
            if !(m.is_finite() && m >= warmup && m > 0.0) {
                return Err(ck.bad(
                    "run.max_warmup",
                    format!("must be a finite number of at least run.warmup = {warmup}, got {m}"),
                ));
            }
            Some(m)
        }
        o => {
            return Err(ck.bad(
                "run.equilibrate",
                format!("must be \"fixed\" or \"auto\", got \"{o}\""),
            ))
        }
    };
    let run = Run {
        warmup,
        auto_warmup,
        ceiling_key: if r.max_warmup.is_none() && default_ceiling > MIN_AUTO_CEILING {
            "run.warmup"
        } else {
            "run.max_warmup"
        },
        sampling: {
            let s = ck.nonneg("run.sampling", r.sampling)?;
            if s == 0.0 {
                return Err(ck.bad(
                    "run.sampling",
                    "must be positive: a run without samples has no profiles to report".into(),
                ));
            }
            s
        },
        interval: ck.pos("run.interval", r.interval)?,
        bin_width: ck.pos("run.bin_width", r.bin_width.unwrap_or(0.5 * sigma_min))?,
        blocks: match r.blocks.unwrap_or(20) {
            b if b >= 2 => b as usize,
            b => return Err(ck.bad("run.blocks", format!("must be at least 2, got {b}"))),
        },
        gr_rmax: ck.pos("run.gr_rmax", r.gr_rmax.unwrap_or(5.0 * sigma_min))?,
        gr_bin: ck.pos("run.gr_bin", r.gr_bin.unwrap_or(0.05 * sigma_min))?,
        gr_every: r.gr_every.unwrap_or(10).max(1) as usize,
    };
    if run.sampling > 0.0 && run.sampling / run.interval < run.blocks as f64 {
        return Err(ck.bad(
            "run.interval",
            format!(
                "sampling {} / interval {} gives fewer samples than run.blocks = {}",
                run.sampling, run.interval, run.blocks
            ),
        ));
    }
    Ok(run)
}

/// The `[dem]` table.
fn read_dem(ck: &Keys, raw: &RawScene) -> Result<Dem, SceneError> {
    let d = raw.dem.clone().unwrap_or(raw::RawDem {
        kn: None,
        steps_per_contact: None,
        restitution_offset: None,
    });
    let dem = Dem {
        kn: ck.pos("dem.kn", d.kn.unwrap_or(1e6))?,
        steps_per_contact: ck.pos("dem.steps_per_contact", d.steps_per_contact.unwrap_or(50.0))?,
        restitution_offset: {
            let o = d.restitution_offset.unwrap_or(0.0);
            if !(o.is_finite() && o.abs() <= 1.0) {
                return Err(ck.bad(
                    "dem.restitution_offset",
                    format!("must be a number from -1 to 1 (it shifts a restitution in (0, 1]), got {o}"),
                ));
            }
            o
        },
    };
    if !(1.0..=1e6).contains(&dem.steps_per_contact) {
        return Err(ck.bad(
            "dem.steps_per_contact",
            format!(
                "must lie in [1, 1e6]: fewer than one step cannot resolve a contact, more make a \
                 DEM run unfinishable; got {}",
                dem.steps_per_contact
            ),
        ));
    }
    Ok(dem)
}

/// The initial lattice fits the box and the initial region.
fn check_initial_region(
    ck: &Keys,
    width: f64,
    top: Top,
    floor: &Option<Floor>,
    species: &[Species],
    init: &Init,
) -> Result<(), SceneError> {
    // Capacity of the initial region: a lattice of spacing `spacing`·σ_max.
    let n: usize = species.iter().map(|s| s.count).sum();
    let smax = species.iter().map(|s| s.diameter).fold(0.0, f64::max);
    if smax >= width {
        return Err(ck.bad(
            "box.width",
            format!("width {width} must exceed the largest diameter {smax}"),
        ));
    }
    // The initial lattice needs at least one column (else `initial_state` divides by 0).
    if init.spacing * smax > width {
        let key = limits::odd(&[("init.spacing", init.spacing), ("box.width", width / smax)]);
        return Err(ck.bad(
            key,
            format!(
                "a lattice row of spacing init.spacing · σ_max = {} does not fit box.width = {width}: \
                 no column for the initial disks",
                init.spacing * smax
            ),
        ));
    }
    let (region_h, what) = match (top, init.height) {
        (Top::Periodic { height }, _) => (height, "box.height"),
        (Top::Wall { height }, None) => (
            height - floor.as_ref().map_or(0.0, |f| f.amplitude),
            "box.height",
        ),
        (_, Some(h)) => (h, "init.height"),
        (Top::Open, None) => (f64::INFINITY, "init.height"),
    };
    if region_h.is_finite() {
        let cap = lattice_capacity(
            width,
            region_h,
            smax,
            init.spacing,
            matches!(top, Top::Periodic { .. }),
        );
        if n > cap {
            return Err(ck.bad(
                what,
                format!(
                    "{n} disks do not fit the initial region ({width} × {region_h}): a lattice of spacing {:.4} holds {cap}",
                    init.spacing * smax
                ),
            ));
        }
    }
    if let (Top::Wall { height }, Some(h)) = (top, init.height) {
        if h > height {
            return Err(ck.bad("init.height", format!("{h} exceeds box.height {height}")));
        }
    }
    Ok(())
}

/// The scene's hash: FNV-1a of the canonical raw scene without `[compare]`.
fn scene_hash(raw: &RawScene) -> String {
    // The [compare] section changes no run's result, so it stays out of the hash: a
    // cached run stays valid when only the comparison settings change.
    let mut hashed = raw.clone();
    hashed.compare = None;
    // Absent optional keys are dropped before hashing, so adding a new optional key to
    // the format does not re-key every cached run whose scene does not use it.
    let mut value = serde_json::to_value(&hashed).expect("raw scene serialises");
    drop_nulls(&mut value);
    let canon = serde_json::to_string(&value).expect("raw scene serialises");
    format!("{:016x}", fnv1a(canon.as_bytes()))
}

/// Diameters whose squares are normal doubles and whose ratio the cell grid handles;
/// masses within a ratio double precision resolves.
fn check_species_sizes(species: &[Species], ck: &Keys) -> Result<(), SceneError> {
    let (lo, hi) = limits::DIAMETER_RANGE;
    for (i, s) in species.iter().enumerate() {
        if !(lo..=hi).contains(&s.diameter) {
            return Err(ck.bad(
                &format!("species[{i}].diameter"),
                format!(
                    "{} is outside [{lo:e}, {hi:e}]: collision times solve |Δr|² = σ², and σ² \
                     must neither underflow nor overflow a double",
                    limits::sci(s.diameter)
                ),
            ));
        }
    }
    let (lo, hi) = limits::MASS_RANGE;
    for (i, s) in species.iter().enumerate() {
        if !(lo..=hi).contains(&s.mass) {
            return Err(ck.bad(
                &format!("species[{i}].mass"),
                format!(
                    "{} is outside [{lo:e}, {hi:e}]: kinetic and potential energies (½ m v²,                      m g z, summed over the disks) must stay finite doubles",
                    limits::sci(s.mass)
                ),
            ));
        }
    }
    let arg = |f: &dyn Fn(&Species) -> f64, max: bool| {
        (0..species.len())
            .max_by(|&a, &b| {
                let o = f(&species[a]).total_cmp(&f(&species[b]));
                if max {
                    o
                } else {
                    o.reverse()
                }
            })
            .unwrap_or(0)
    };
    for (what, f, limit, why) in [
        (
            "diameter",
            (&|s: &Species| s.diameter) as &dyn Fn(&Species) -> f64,
            limits::MAX_DIAMETER_RATIO,
            "cells are as wide as the largest disk, so one holds up to (σ_max/σ_min)² small disks, \
             all scanned at every event",
        ),
        (
            "mass",
            &|s: &Species| s.mass,
            limits::MAX_MASS_RATIO,
            "a collision would change the heavy disk's velocity by less than 1e-6 of the light \
             one's, and energy sums would mix scales a double cannot add",
        ),
    ] {
        let (a, b) = (arg(f, true), arg(f, false));
        let ratio = f(&species[a]) / f(&species[b]);
        if !(ratio <= limit) {
            let ka = format!("species[{a}].{what}");
            let kb = format!("species[{b}].{what}");
            let key = limits::odd(&[(&ka, f(&species[a])), (&kb, f(&species[b]))]);
            return Err(ck.bad(
                key,
                format!(
                    "{} / {} = {} exceeds {limit:e}: {why}",
                    limits::sci(f(&species[a])),
                    limits::sci(f(&species[b])),
                    limits::sci(ratio)
                ),
            ));
        }
    }
    Ok(())
}

fn validate_compare(c: Option<&raw::RawCompare>, ck: &Keys) -> Result<CompareSpec, SceneError> {
    let mut spec = CompareSpec::default();
    let Some(c) = c else { return Ok(spec) };
    if let Some(e) = &c.engines {
        if e.is_empty() {
            return Err(ck.bad("compare.engines", "must name at least one engine".into()));
        }
        spec.engines.clear();
        for (i, name) in e.iter().enumerate() {
            let id = name
                .parse::<EngineId>()
                .map_err(|msg| ck.bad(&format!("compare.engines[{i}]"), msg))?;
            if e[..i].contains(name) {
                return Err(ck.bad(
                    &format!("compare.engines[{i}]"),
                    format!("`{name}` given twice"),
                ));
            }
            spec.engines.push(id);
        }
    }
    if let Some(t) = c.tolerance {
        if !(t.is_finite() && t > 0.0) {
            return Err(ck.bad(
                "compare.tolerance",
                format!("must be a positive number, got {t}"),
            ));
        }
        spec.tolerance = t;
    }
    for (what, list, dst) in [
        ("compare.twin", &c.twin, &mut spec.twin),
        ("compare.dem", &c.dem, &mut spec.dem),
    ] {
        for (i, s) in list.iter().flatten().enumerate() {
            if !s.contains('=') {
                return Err(ck.bad(
                    &format!("{what}[{i}]"),
                    format!("expected KEY=VALUE, got `{s}`"),
                ));
            }
            if s.trim_start().starts_with("compare.") {
                return Err(ck.bad(
                    &format!("{what}[{i}]"),
                    "cannot override the [compare] section".into(),
                ));
            }
        }
        *dst = list.clone().unwrap_or_default();
    }
    // Bounds: a prediction interval from fewer than 4 replicas has t_{0.99865, 2} ≈ 19
    // (no power); above the caps a comparison could not finish on one machine.
    for (key, v, lo, hi, dst) in [
        (
            "compare.dem_replicas",
            c.dem_replicas,
            1,
            64,
            &mut spec.dem_replicas,
        ),
        (
            "compare.matched_replicas",
            c.matched_replicas,
            4,
            1000,
            &mut spec.matched_replicas,
        ),
    ] {
        if let Some(v) = v {
            if v < lo || v > hi {
                return Err(ck.bad(
                    key,
                    format!("must be an integer from {lo} to {hi}, got {v}"),
                ));
            }
            *dst = v as usize;
        }
    }
    Ok(spec)
}

/// Number of lattice sites of spacing `spacing·smax` in a `w × h` region. In a periodic
/// box the spacing is stretched to tile the box; otherwise rows start half a spacing
/// above the bottom and must fit below the top.
pub fn lattice_capacity(w: f64, h: f64, smax: f64, spacing: f64, periodic: bool) -> usize {
    let s = spacing * smax;
    let cols = (w / s).floor() as usize;
    let rows = if periodic {
        (h / s).floor() as usize
    } else {
        ((h - smax) / s).floor() as usize + usize::from(h >= smax)
    };
    cols * rows
}

/// "TOML parse error at line L, column C" plus the reason, without the source excerpt.
fn one_line_toml_error(msg: &str) -> String {
    let mut lines = msg.lines().map(str::trim).filter(|l| !l.is_empty());
    let head = lines.next().unwrap_or("TOML parse error").to_string();
    let rest: Vec<&str> = lines
        .filter(|l| !l.contains('|') && !l.starts_with('^'))
        .collect();
    if rest.is_empty() {
        head
    } else {
        format!("{head}: {}", rest.join("; "))
    }
}
