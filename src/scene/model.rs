//! The validated scene: the types every stage reads, below the reading and checking
//! that make them (the folder's face) and the limits that judge them.

use super::raw::RawScene;
use crate::base::EngineId;
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: {msg}")]
    Parse { file: String, msg: String },
    #[error("{file}: key `{key}`: {msg}")]
    Key {
        file: String,
        key: String,
        msg: String,
    },
    #[error("--set {arg}: {msg}")]
    Set { arg: String, msg: String },
    #[error("{file}: cannot read: {msg}")]
    Io { file: String, msg: String },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Waveform {
    Static,
    Sine,
    Biparabolic,
}

#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    pub waveform: Waveform,
    /// Peak displacement A.
    pub amplitude: f64,
    /// Angular frequency ω (period 2π/ω).
    pub omega: f64,
    pub restitution: f64,
}

impl Floor {
    pub fn period(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega
    }
    /// Peak floor speed: Aω (sine), 8A/T = (4/π)Aω (bi-parabolic), 0 (static).
    pub fn peak_speed(&self) -> f64 {
        match self.waveform {
            Waveform::Static => 0.0,
            Waveform::Sine => self.amplitude * self.omega,
            Waveform::Biparabolic => 8.0 * self.amplitude / self.period(),
        }
    }
    /// Time average of the squared floor speed.
    pub fn mean_v2(&self) -> f64 {
        let p = self.peak_speed();
        match self.waveform {
            Waveform::Static => 0.0,
            Waveform::Sine => p * p / 2.0,
            Waveform::Biparabolic => p * p / 3.0,
        }
    }
    pub fn moving(&self) -> bool {
        self.waveform != Waveform::Static && self.amplitude > 0.0
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum Top {
    Open,
    Wall { height: f64 },
    Periodic { height: f64 },
}

#[derive(Debug, Clone, Serialize)]
pub struct Species {
    pub name: String,
    pub count: usize,
    pub diameter: f64,
    pub mass: f64,
    pub restitution: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Run {
    pub warmup: f64,
    /// Some(ceiling) when the warm-up runs until stationary (`run.equilibrate = "auto"`).
    pub auto_warmup: Option<f64>,
    /// The key a size limit blames for the ceiling: `run.warmup` when the default ceiling
    /// is 10·run.warmup (derived from what the user wrote), else `run.max_warmup`.
    #[serde(skip)]
    pub ceiling_key: &'static str,
    pub sampling: f64,
    pub interval: f64,
    pub bin_width: f64,
    pub blocks: usize,
    pub gr_rmax: f64,
    pub gr_bin: f64,
    pub gr_every: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Init {
    pub seed: u64,
    pub temperature: f64,
    pub height: Option<f64>,
    pub spacing: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Dem {
    pub kn: f64,
    pub steps_per_contact: f64,
    pub restitution_offset: f64,
}

/// Settings of `nutcracker compare` for this scene (the `[compare]` section).
#[derive(Debug, Clone, Serialize)]
pub struct CompareSpec {
    pub engines: Vec<EngineId>,
    pub tolerance: f64,
    pub twin: Vec<String>,
    pub dem: Vec<String>,
    pub dem_replicas: usize,
    pub matched_replicas: usize,
}

impl Default for CompareSpec {
    fn default() -> Self {
        CompareSpec {
            engines: EngineId::ALL.to_vec(),
            tolerance: 3.0,
            twin: vec![],
            dem: vec![],
            dem_replicas: 1,
            matched_replicas: 16,
        }
    }
}

/// A validated scene. Invariants: counts > 0, sizes and masses > 0, restitutions in
/// (0, 1], `floor.is_none()` iff `top` is periodic, gravity 0 when periodic.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    pub name: String,
    pub width: f64,
    pub top: Top,
    pub gravity: f64,
    pub floor: Option<Floor>,
    pub species: Vec<Species>,
    /// Symmetric matrix of pair restitutions α_ij.
    pub pair_restitution: Vec<Vec<f64>>,
    pub tc: f64,
    pub rest_time: f64,
    /// Events per disk within one `tc` beyond which the event loop ends the run
    /// (`collapse.max_events_per_tc`; applied only with TC on an inelastic scene).
    pub max_events_per_tc: f64,
    pub init: Init,
    pub run: Run,
    pub dem: Dem,
    pub compare: CompareSpec,
    /// Stable 64-bit hash (hex) of the canonical raw scene after overrides.
    pub hash: String,
    /// The same without `[collapse]`, which only the EDMD reads: a DEM run is keyed by
    /// it, so changing the EDMD's TC model reuses the (slow) DEM runs.
    pub dem_hash: String,
    /// The raw scene after overrides, for provenance.
    #[serde(skip)]
    pub raw: RawScene,
    /// The `--set` overrides that made this scene from its file, in the order applied
    /// (for provenance: the hash says whether two scenes differ, these say how).
    pub sets: Vec<String>,
}

impl Scene {
    pub fn n_total(&self) -> usize {
        self.species.iter().map(|s| s.count).sum()
    }
    /// The hash a run of `engine` is keyed by (what that engine reads of the scene).
    pub fn run_hash(&self, engine: EngineId) -> &str {
        if engine.is_dem() {
            &self.dem_hash
        } else {
            &self.hash
        }
    }
    pub fn max_diameter(&self) -> f64 {
        self.species.iter().map(|s| s.diameter).fold(0.0, f64::max)
    }
    pub fn all_elastic(&self) -> bool {
        self.pair_restitution.iter().flatten().all(|&a| a == 1.0)
    }
    /// Pair restitution with the DEM test offset applied (clamped to (0, 1]).
    pub fn dem_restitution(&self, i: usize, j: usize) -> f64 {
        (self.pair_restitution[i][j] + self.dem.restitution_offset).clamp(1e-6, 1.0)
    }
}
