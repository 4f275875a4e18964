//! Raw scene structs: exactly what a scene file may contain, nothing validated yet.
//! Unknown keys are refused (`deny_unknown_fields`) so a typo never passes silently.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawScene {
    /// Format version of the scene file; only 1 exists.
    pub version: u32,
    pub name: Option<String>,
    pub description: Option<String>,
    /// Gravitational acceleration (pointing to −z); absent or 0 = no gravity.
    pub gravity: Option<f64>,
    #[serde(rename = "box")]
    pub box_: RawBox,
    pub floor: Option<RawFloor>,
    pub species: Vec<RawSpecies>,
    #[serde(default)]
    pub pair: Vec<RawPair>,
    pub collapse: Option<RawCollapse>,
    pub init: Option<RawInit>,
    pub run: RawRun,
    pub dem: Option<RawDem>,
    /// How `nutcracker compare` treats this scene; not part of the scene hash (it changes
    /// no result of a run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compare: Option<RawCompare>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawBox {
    pub width: f64,
    /// Height of the box: required for `top = "wall"` and `top = "periodic"`.
    pub height: Option<f64>,
    /// "open" (default), "wall" (a static elastic ceiling at `height`) or "periodic"
    /// (periodic in z too: no floor, no gravity; used for bulk hard-disk tests).
    pub top: Option<String>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawFloor {
    /// "static", "sine" or "biparabolic".
    pub waveform: String,
    pub amplitude: Option<f64>,
    pub omega: Option<f64>,
    /// Floor–disk normal restitution (1 = elastic floor, the paper's likely choice).
    pub restitution: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpecies {
    pub name: String,
    pub count: i64,
    pub diameter: f64,
    pub mass: f64,
    pub restitution: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPair {
    pub species: Vec<String>,
    pub restitution: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawCollapse {
    /// TC-model time (Luding & McNamara 1998): a collision is elastic when either
    /// partner collided less than `tc` ago. 0 disables the model.
    pub tc: Option<f64>,
    /// A disk whose floor rebound would fly for less than this time is put to rest on
    /// the floor (exact treatment of the infinite bounce sequence). Default: tc.
    pub rest_time: Option<f64>,
    /// With the TC model on an inelastic scene: end the run (an error, not a hang) when
    /// the disks' events per disk within one `tc` exceed this, measured over about
    /// 8·10⁶ events (a jammed bed whose rattling TC makes elastic). Default 10, in [1, 10⁹].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_events_per_tc: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawInit {
    pub seed: Option<u64>,
    /// Initial temperature (velocities drawn from a Maxwellian, v ~ N(0, T/m)).
    pub temperature: Option<f64>,
    /// Height of the initial region above the floor (default: as many lattice rows as needed).
    pub height: Option<f64>,
    /// Lattice spacing relative to the largest diameter (default 1.05).
    pub spacing: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawRun {
    pub warmup: f64,
    pub sampling: f64,
    /// Time between samples.
    pub interval: f64,
    /// Profile bin width in z.
    pub bin_width: Option<f64>,
    /// Number of blocks for block-averaged standard errors (default 20).
    pub blocks: Option<u32>,
    /// g(r) range and bin width, and how many samples between g(r) samples.
    pub gr_rmax: Option<f64>,
    pub gr_bin: Option<f64>,
    pub gr_every: Option<u32>,
    /// "auto": warm up at least `warmup`, then until every Z_i and T_i passes its
    /// stationarity test, at most `max_warmup`; "fixed": warm up for `warmup`. Default
    /// "auto" when a steady state exists (a vibrating floor, or nothing dissipates),
    /// else "fixed".
    /// Left out of the serialised scene when absent, so older scenes keep their hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equilibrate: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_warmup: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawDem {
    /// Normal spring stiffness (linear spring–dashpot).
    pub kn: Option<f64>,
    /// Steps per contact time: dt = t_c / steps_per_contact.
    pub steps_per_contact: Option<f64>,
    /// Extra restitution offset applied to DEM decks only (for testing the harness).
    pub restitution_offset: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawCompare {
    /// Engines to run: any of "edmd", "lammps", "liggghts" (default: all three).
    pub engines: Option<Vec<String>>,
    /// Discrepancy threshold in standard errors (default 3).
    pub tolerance: Option<f64>,
    /// `KEY=VALUE` overrides that turn the scene into the twin the DEM engines run (same
    /// A·ω, larger A: a softer, cheaper DEM resolves the floor). The EDMD runs both and
    /// checks that they agree.
    pub twin: Option<Vec<String>>,
    /// `KEY=VALUE` overrides for the DEM runs only: run length, stiffness, timestep.
    pub dem: Option<Vec<String>>,
    /// Independent DEM runs per engine (seeds init.seed + k); default 1.
    pub dem_replicas: Option<i64>,
    /// EDMD replicas of the DEM's exact protocol that the DEM runs are judged against;
    /// default 16.
    pub matched_replicas: Option<i64>,
}
