//! The comparison record: what `compare` writes as `comparison.json` and the report
//! renders (and re-renders from the file). Below the harness that fills it, so the
//! report reads it without reaching the runs.

use super::{PairComparison, Verdict};
use serde::{Deserialize, Serialize};

/// Which scene a run used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The scene as given (with the command line's overrides).
    Scene,
    /// The twin (`compare.twin` overrides) — for the EDMD check and, with
    /// `compare.dem`, for the DEM engines.
    Twin,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunEntry {
    pub label: String,
    pub engine: crate::base::EngineId,
    pub engine_version: String,
    pub role: Role,
    /// The overrides on top of the scene file that this run used.
    pub sets: Vec<String>,
    pub dir: String,
    pub scene_hash: String,
    pub sampling_time: f64,
    pub wall_seconds: f64,
    pub reused: bool,
    pub deck: Option<serde_json::Value>,
    pub error_inflation: Vec<f64>,
    /// Independent runs behind this entry (replicas, seeds init.seed + k).
    pub replicas: usize,
    /// Every scalar of the run passed its own drift test.
    pub stationary: bool,
    /// Scalars whose drift test failed.
    pub drifting: Vec<String>,
    pub verdict: Option<Verdict>,
    /// For the matched EDMD ensemble: how many replicas gave each verdict.
    pub verdict_counts: Vec<(String, usize)>,
    /// Predicted relative deficit of the energy a soft floor contact returns, per
    /// species (DEM runs with a moving floor only).
    pub floor_energy_deficit: Vec<f64>,
    /// DEM runs: the elastic energy held in contacts at the sample instants as a fraction
    /// of the kinetic energy, per species; the temperatures count it (the dumped
    /// velocities alone would read that much colder). Empty for the EDMD.
    #[serde(default)]
    pub stored_energy_fraction: Vec<f64>,
    /// EDMD runs with TC: the fraction of the collisional dissipation that TC's elastic
    /// collisions kept; its temperatures read high by about [`TC_BIAS_PER_KEPT`] times it.
    #[serde(default)]
    pub tc_kept_dissipation: Option<f64>,
}

/// Relative temperature bias of the EDMD per unit of TC-kept dissipation, measured on
/// calib-small (8 replicas × 20 000 units each, against collapse.tc = 1e-5 and 1e-6):
/// kept 0.11 %, 1.08 %, 3.15 %, 7.0 % at tc = 1e-4, 1e-3, 3e-3, 7e-3 raised T_A by
/// 0.16 %, 1.43 %, 4.5 %, 10.4 % (ratios 1.3–1.5). A gas heats until its dissipation
/// again balances the floor's input.
pub const TC_BIAS_PER_KEPT: f64 = 1.4;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Discrepancy {
    /// "verdict", "scalar", "profile" or "twin".
    pub kind: String,
    pub pair: String,
    pub what: String,
    pub detail: String,
}

/// Minimal detectable difference of one quantity in the matched comparison of the EDMD
/// with one engine.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Mdd {
    pub quantity: String,
    pub engine: String,
    #[serde(deserialize_with = "crate::base::io::nan_if_null")]
    pub abs: f64,
    /// Relative to the EDMD's value (profiles: uniform relative offset).
    pub rel: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Comparison {
    pub nutcracker_version: String,
    pub scene_file: String,
    pub scene_name: String,
    pub scene_hash: String,
    pub command_sets: Vec<String>,
    pub twin_sets: Vec<String>,
    pub dem_sets: Vec<String>,
    pub tolerance: f64,
    pub runs: Vec<RunEntry>,
    /// EDMD on the scene against EDMD on the twin (present when a twin is used).
    pub twin_check: Option<PairComparison>,
    /// The verdict: each DEM run against EDMD replicas of its exact protocol, and the DEM
    /// engines against each other with the same spread.
    pub matched: Vec<PairComparison>,
    /// The matched EDMD ensemble against the EDMD's steady state: a difference means the
    /// DEM's window has not reached the steady state.
    pub protocol_check: Option<PairComparison>,
    /// Whether the DEM protocol's window is stationary (protocol check and every DEM
    /// run's own drift tests).
    pub stationary: bool,
    /// Why not, one line each ("DEM too short: not stationary …").
    pub stationarity_failures: Vec<String>,
    /// Minimal detectable differences of the matched comparison (EDMD vs each engine).
    pub mdd: Vec<Mdd>,
    /// One line: what the comparison found and what it could have seen.
    pub headline: String,
    /// Tests whose flag makes the report say "discrepancy" or "not stationary" — the
    /// matched pairs' scalars, profiles (upper tail: the lower one only adds a note)
    /// and verdict, the protocol check's scalars and the DEM runs' drift
    /// tests — and the chance that at least one of them raises a false alarm if they
    /// were independent tests at the tolerance.
    pub tests: usize,
    pub family_false_alarm_rate: f64,
    /// Steady state: the DEM runs against the long EDMD run (informative; the DEM is
    /// judged by `matched`).
    pub pairs: Vec<PairComparison>,
    pub discrepancies: Vec<Discrepancy>,
    pub notes: Vec<String>,
    pub agree: bool,
    pub method: String,
    pub wall_seconds: f64,
    pub species: Vec<String>,
}
