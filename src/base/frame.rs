//! The state every stage passes on: positions and velocities of all disks at one time.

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
    /// Energy each disk holds in soft contacts at `t` (its share of ½ kn δ²; a DEM
    /// frame's, see `engines::stored`), counted with its kinetic energy by the
    /// temperatures. Empty for the EDMD, whose contacts take no time.
    pub stored: Vec<f64>,
}

impl Frame {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}
