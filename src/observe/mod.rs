//! Observe stage: turns snapshots of disks (from the EDMD or parsed from a LAMMPS or
//! LIGGGHTS dump) into the paper's observables — density and temperature profiles per
//! species, centres of mass, the segregation parameter δ (Eq. 1), g(r) — each with a
//! standard error from block averaging. One implementation for every engine.

pub mod stats;

pub use stats::Estimate;

/// One snapshot of all disks at time `t`. `species[i]` indexes the scene's species list.
/// `z` is the height in the scene frame (mean floor position at z = 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub t: f64,
    pub species: Vec<u8>,
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub vx: Vec<f64>,
    pub vz: Vec<f64>,
}

impl Frame {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}
