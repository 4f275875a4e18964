//! What a run of the event loop reports: its error, the events it processed by kind,
//! and its statistics. Shared by the loop (`sim.rs`) and the stage that drives it (the
//! folder's face), so it sits below both.

use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("cannot set up the simulation: {0}")]
    Setup(String),
    #[error("the event loop stalled: {0}")]
    Stalled(String),
    #[error("invariant violated: {0}")]
    Invariant(String),
    #[error("interrupted by a signal before the end of the run; nothing was written")]
    Interrupted,
}

/// Events processed, by kind. An effect the scene does not have shows zero here.
#[derive(Clone, Debug, Default, Serialize, PartialEq, Eq)]
pub struct EventCounts {
    pub pair: u64,
    pub floor: u64,
    pub ceiling: u64,
    pub cell: u64,
    pub phase: u64,
    pub sample: u64,
    /// Pair events found stale when popped (the partner had moved on).
    pub stale: u64,
    /// Sine-floor root searches that asked to be resumed.
    pub recheck: u64,
    /// Disks put to rest on the floor, and taken off it at a phase switch.
    pub rest: u64,
    pub detach: u64,
}

impl EventCounts {
    pub fn total(&self) -> u64 {
        self.pair
            + self.floor
            + self.ceiling
            + self.cell
            + self.phase
            + self.sample
            + self.stale
            + self.recheck
    }
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct RunStats {
    pub collisions: u64,
    pub events: EventCounts,
    pub tc_elastic: u64,
    /// With TC: the energy the collisions would dissipate at their own restitutions,
    /// and the part of it that TC's elastic collisions kept.
    pub tc_dissipation: f64,
    pub tc_kept: f64,
    pub max_overlap: f64,
    /// Samples at which the overlap was measured (every tenth, see `Sim::sample`).
    pub overlap_checks: u64,
    pub samples: u64,
    pub sim_time: f64,
    /// Stacked rest (static inelastic floor only, see `sim.rs`): disks asleep now, and
    /// the first time every disk was asleep. `None` when the scene has no stacked rest.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resting: Option<RestStats>,
}

/// Disks at rest (asleep) in a bed on a static inelastic floor.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct RestStats {
    /// Disks asleep at the end of the run.
    pub count: u64,
    /// First time at which every disk was asleep (the bed came to rest), if it did.
    pub first_all_rest_time: Option<f64>,
    /// Times a disk was put to sleep, and woken.
    pub sleeps: u64,
    pub wakes: u64,
    /// Times a disk that bounced off an asleep one and touched another it approached
    /// had the approaching velocity removed (it would have met it again at once).
    pub unwedged: u64,
}
