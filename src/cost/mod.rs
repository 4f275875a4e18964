//! `nutcracker cost`: what accuracy costs in time. On one scene, measures
//! - the EDMD's standard errors against sampling time (prefixes of one long run) and the
//!   1/sqrt(t) law, and the cost of the TC collapse cure (t_c from 0 to the DEM contact
//!   time);
//! - per DEM engine, the distance from the EDMD against stiffness kn and timestep, its
//!   extrapolation to kn → ∞, and each run's cost;
//! - the frontier (error against cost for every method), a recommended (kn, dt) for an
//!   accuracy, and the speed headline (DEM over EDMD cost for the same error);
//! - cost per time unit against N.
//!
//! Runs run one at a time so that their timings are not disturbed by each other. Cost is
//! CPU seconds of the run (engine process, dump parsing and observation included); wall
//! seconds are recorded next to it. A run whose estimated wall time does not fit the
//! `budget` is planned, not run; estimates come from short probe runs (DEM: seconds per
//! step, EDMD: seconds per time unit), refined by every finished run.

mod analyse;
mod execute;
pub mod fit;
mod fmt;
pub mod headline;
mod pipeline;
pub mod plan;
pub mod report;

pub use pipeline::study;

/// Machine, clock and git provenance, kept here for callers outside the library; it is
/// the bottom layer's, shared with bench, calibrate and reproduce.
pub use crate::base::machine;

use crate::base::io::OutputError;
use crate::base::EngineId;
use crate::compare::RunData;
use crate::engines::Engine;
use crate::observe::stats::Estimate;
use crate::scene::{Scene, SceneError};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum CostError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Load(#[from] crate::compare::data::LoadError),
    #[error("EDMD reference run: {0}")]
    Reference(String),
    #[error("{0}")]
    Plan(String),
    /// A DEM probe, the smallest run of its engine, timed out: every other run of that
    /// engine is larger and has no measured rate to be planned by, so each would be
    /// started only to time out in turn (or, with a longer timeout, fill the budget
    /// blind).
    #[error(
        "{label}, the smallest run of {engine}, timed out: no run of {engine} fits the \
         timeout, raise --timeout; {source}"
    )]
    ProbeTimeout {
        label: String,
        engine: String,
        #[source]
        source: Box<crate::run::RunError>,
    },
}

pub struct Options {
    /// Wall seconds the runs may take; longer runs are planned, not run.
    pub budget: f64,
    /// Requested standard error on Z_B/Z_A for the recommendation.
    pub accuracy: Option<f64>,
    pub engines: Vec<Engine>,
    /// EDMD sampling times (prefixes of one run); default 500 … the scene's sampling.
    pub samplings: Option<Vec<f64>>,
    /// DEM stiffnesses; default the DEM scene's kn × 0.1, 1, 10, 100, 1000.
    pub kns: Option<Vec<f64>>,
    /// DEM steps per contact at the DEM scene's kn.
    pub steps: Vec<f64>,
    /// TC model t_c values; default 0 (if allowed), 1e-5, 1e-4, 1e-3 and the DEM t_c.
    pub tcs: Option<Vec<f64>>,
    pub tc_sampling: Option<f64>,
    /// DEM sampling and warm-up (default: the scene's, with `compare.dem`).
    pub dem_sampling: Option<f64>,
    pub dem_warmup: Option<f64>,
    /// Multiples of the scene (box width and counts) for cost against N.
    pub sizes: Vec<usize>,
    pub fresh: bool,
    pub progress: bool,
    /// Kill a DEM run after this long (default: five times its estimated wall time, at
    /// least 10 min, or 1 h without an estimate).
    pub timeout: Option<std::time::Duration>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            budget: 1500.0,
            accuracy: None,
            engines: Engine::ALL.to_vec(),
            samplings: None,
            kns: None,
            steps: vec![10.0, 20.0, 50.0, 100.0],
            tcs: None,
            tc_sampling: None,
            dem_sampling: None,
            dem_warmup: None,
            sizes: vec![4, 15],
            fresh: false,
            progress: false,
            timeout: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Study {
    Probe,
    Sampling,
    Tc,
    Kn,
    Dt,
    Size,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Run,
    Reused,
    Planned,
    Failed,
}

impl Status {
    pub fn done(self) -> bool {
        matches!(self, Status::Run | Status::Reused)
    }
}

/// One named quantity with its (error-calibrated) estimate and its own block error.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Quantity {
    pub name: String,
    pub value: Estimate,
    pub raw_stderr: f64,
}

/// One run of the study, done or planned.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Entry {
    pub label: String,
    pub study: Study,
    pub method: EngineId,
    pub status: Status,
    pub note: String,
    pub sets: Vec<String>,
    pub n: usize,
    pub kn: Option<f64>,
    pub steps_per_contact: Option<f64>,
    pub dt: Option<f64>,
    /// Smallest DEM contact time of the deck.
    pub t_c_dem: Option<f64>,
    pub tc_over_period: Option<f64>,
    pub dem_steps: Option<u64>,
    /// TC model t_c (EDMD).
    pub tc: Option<f64>,
    pub warmup: f64,
    pub sampling: f64,
    pub estimated_cpu: Option<f64>,
    pub estimated_wall: Option<f64>,
    pub wall_seconds: Option<f64>,
    pub cpu_seconds: Option<f64>,
    pub collisions_per_cpu_second: Option<f64>,
    /// Z_<species>…, Z_B/Z_A, δ.
    pub quantities: Vec<Quantity>,
    /// Median relative error of the first species' density over bins holding ≥ 10% of
    /// its peak.
    pub profile_rel_err: Option<f64>,
    /// Error inflation from the reference's plateau (1 = none).
    pub inflation: f64,
    /// Quantity minus the EDMD reference, errors combined in quadrature.
    pub distance: Vec<Quantity>,
    #[serde(skip)]
    dir: Option<PathBuf>,
}

impl Entry {
    fn new(
        label: String,
        kind: Study,
        method: EngineId,
        scene: &Scene,
        sets: Vec<String>,
    ) -> Entry {
        Entry {
            label,
            study: kind,
            method,
            status: Status::Planned,
            note: String::new(),
            sets,
            n: scene.n_total(),
            kn: None,
            steps_per_contact: None,
            dt: None,
            t_c_dem: None,
            tc_over_period: None,
            dem_steps: None,
            tc: Some(scene.tc).filter(|_| method == EngineId::Edmd),
            warmup: scene.run.warmup,
            sampling: scene.run.sampling,
            estimated_cpu: None,
            estimated_wall: None,
            wall_seconds: None,
            cpu_seconds: None,
            collisions_per_cpu_second: None,
            quantities: Vec::new(),
            profile_rel_err: None,
            inflation: 1.0,
            distance: Vec::new(),
            dir: None,
        }
    }

    pub fn quantity(&self, name: &str) -> Option<&Quantity> {
        self.quantities.iter().find(|q| q.name == name)
    }

    pub fn dist(&self, name: &str) -> Option<&Quantity> {
        self.distance.iter().find(|q| q.name == name)
    }

    /// CPU seconds per simulated time unit (warm-up included).
    pub fn cpu_per_time_unit(&self) -> Option<f64> {
        self.cpu_seconds.map(|c| c / (self.warmup + self.sampling))
    }
}

/// What an extrapolation fits: one DEM engine's runs, or all DEM engines' together
/// (written "dem (all engines)").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Fitted {
    Engine(EngineId),
    AllDem(AllDem),
}

/// The name of the all-DEM fit in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AllDem {
    #[serde(rename = "dem (all engines)")]
    AllDem,
}

impl Fitted {
    pub const ALL_DEM: Fitted = Fitted::AllDem(AllDem::AllDem);

    /// Whether `e`'s runs are among the fitted ones.
    pub fn includes(self, e: EngineId) -> bool {
        match self {
            Fitted::Engine(x) => x == e,
            Fitted::AllDem(_) => e.is_dem(),
        }
    }
}

impl std::fmt::Display for Fitted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fitted::Engine(e) => e.fmt(f),
            Fitted::AllDem(_) => f.write_str("dem (all engines)"),
        }
    }
}

/// One method's statistical constant C = σ(ratio) sqrt(t), with its error.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ErrorConstant {
    pub method: EngineId,
    pub c: f64,
    pub err: f64,
    pub how: String,
}

/// Fits and conclusions of the study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SamplingLaw {
    pub quantity: String,
    pub law: Option<fit::SqrtLaw>,
    /// The sampling time from which the law is expected to hold (blocks × correlation
    /// time of the reference run).
    pub t_min: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Extrapolation {
    pub method: Fitted,
    pub quantity: String,
    /// Fit of the value against x = sqrt(kn_base / kn) (∝ t_c).
    pub line: Option<fit::Line>,
    pub kn: Vec<f64>,
    pub edmd: Estimate,
    pub z: f64,
    pub meets: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Recommendation {
    pub engine: EngineId,
    pub accuracy: f64,
    pub kn: f64,
    pub steps_per_contact: f64,
    pub bias_bound: f64,
    pub sampling: f64,
    pub cpu_seconds: Option<f64>,
    pub gen_args: String,
    pub how: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrontierRow {
    pub accuracy: f64,
    pub edmd_sampling: f64,
    pub edmd_cpu: f64,
    /// The 1/sqrt(t) law is used below the correlation time: a lower bound.
    pub edmd_below_correlation: bool,
    pub dem: Vec<Recommendation>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Headline {
    pub engine: EngineId,
    pub kn: f64,
    pub steps_per_contact: f64,
    pub accuracy: f64,
    pub dem_sampling: f64,
    pub dem_cpu: f64,
    pub edmd_cpu: f64,
    pub ratio: f64,
    /// DEM (at this kn) over EDMD CPU seconds per simulated time unit.
    pub per_time_unit_ratio: f64,
    pub how: String,
    /// Standard error of `ratio` (see [`headline`]).
    #[serde(default)]
    pub ratio_err: f64,
    #[serde(default)]
    pub bias_bound: f64,
    #[serde(default)]
    pub edmd_sampling: f64,
    #[serde(default)]
    pub c_edmd: f64,
    #[serde(default)]
    pub c_edmd_err: f64,
    #[serde(default)]
    pub c_dem: f64,
    #[serde(default)]
    pub c_dem_err: f64,
    /// The command that reproduces the runs.
    #[serde(default)]
    pub command: String,
    /// The headline in one line ([`headline::line`]), as `compare`'s report prints it.
    #[serde(default)]
    pub line: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CostStudy {
    pub nutcracker_version: String,
    pub git_commit: Option<String>,
    pub date: String,
    pub machine: machine::Machine,
    pub load_average_end: String,
    pub scene_file: String,
    pub scene_name: String,
    pub scene_hash: String,
    pub command_sets: Vec<String>,
    /// Overrides of the EDMD reference (the twin when the scene has one) and of the DEM.
    pub reference_sets: Vec<String>,
    pub dem_sets: Vec<String>,
    pub reference_hash: String,
    pub dem_hash: String,
    pub budget: f64,
    pub wall_seconds: f64,
    pub species: Vec<String>,
    pub entries: Vec<Entry>,
    pub laws: Vec<SamplingLaw>,
    /// Per method: C = σ(Z_B/Z_A) sqrt(t) (the values of `constants`).
    pub error_constants: Vec<(EngineId, f64)>,
    /// Per method: C with its error and how it was measured.
    #[serde(default)]
    pub constants: Vec<ErrorConstant>,
    /// What the headline means ([`headline::DEFINITION`]); empty in studies written
    /// before it had one definition.
    #[serde(default)]
    pub headline_definition: String,
    /// Blocks of the EDMD reference runs (0: not recorded).
    #[serde(default)]
    pub reference_blocks: usize,
    /// The accuracy asked for the recommendation.
    #[serde(default)]
    pub accuracy: Option<f64>,
    pub extrapolations: Vec<Extrapolation>,
    pub frontier: Vec<FrontierRow>,
    pub recommendation: Vec<Recommendation>,
    pub headline: Vec<Headline>,
    pub engine_versions: Vec<(EngineId, String)>,
    pub notes: Vec<String>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Quantities of a run with calibrated errors (and its own), in a fixed order.
fn quantities(d: &RunData, raw: &RunData) -> Vec<Quantity> {
    let mut q = Vec::new();
    for (s, n) in d.species.iter().enumerate() {
        q.push(Quantity {
            name: format!("Z_{n}"),
            value: d.z_cm[s],
            raw_stderr: raw.z_cm[s].stderr,
        });
    }
    if let (Some(x), Some(r)) = (d.z_ratio, raw.z_ratio) {
        q.push(Quantity {
            name: ratio_name(&d.species),
            value: x,
            raw_stderr: r.stderr,
        });
    }
    if let (Some(x), Some(r)) = (d.delta, raw.delta) {
        q.push(Quantity {
            name: "δ".into(),
            value: x,
            raw_stderr: r.stderr,
        });
    }
    q
}

pub fn ratio_name(species: &[String]) -> String {
    match species {
        [a, b, ..] => format!("Z_{b}/Z_{a}"),
        _ => "Z ratio".into(),
    }
}

fn profile_rel_err(d: &RunData) -> Option<f64> {
    let n = d.profiles.density.first()?;
    let peak = n.iter().map(|e| e.value).fold(0.0, f64::max);
    median(
        n.iter()
            .filter(|e| e.value >= 0.1 * peak && e.value > 0.0)
            .map(|e| e.stderr / e.value)
            .collect(),
    )
}
