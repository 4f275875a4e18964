//! Observe stage: turns snapshots of disks (from the EDMD or parsed from a LAMMPS or
//! LIGGGHTS dump) into the paper's observables — density and temperature profiles per
//! species, centres of mass, the segregation parameter δ (Eq. 1), g(r) — each with a
//! standard error from block averaging. One implementation for every engine.
//!
//! - [`binning`]: the z-bins shared by profiles and g(r).
//! - [`stats`] (from [`crate::stats`]): block averaging, Flyvbjerg–Petersen plateau,
//!   jackknife, z-scores; [`series`]: τ_int, equilibration, drift.
//! - [`profiles`]: the streaming [`Observer`] and its result, [`Observables`].
//! - [`gr`]: g(r) per species pair, normalised by the run's own density profile.
//! - [`dump`]: LAMMPS dump text writer and parser (LAMMPS and LIGGGHTS files).
//! - [`output`]: profile and g(r) CSVs (atomic writes from [`crate::base::io`]).
//! - [`record`]: the typed `summary.json` and the run directory that writes, loads and
//!   reads back a run.

pub mod binning;
pub mod dump;
pub mod ensemble;
pub mod gr;
pub mod output;
pub mod profiles;
pub mod record;

/// Kept here for callers outside the library; the statistics sit below the EDMD, whose
/// automatic warm-up uses them.
pub use crate::stats::{self, series, Estimate};
pub use dump::{parse_dump, write_dump, Dump, DumpError, ParseOptions};
pub use gr::Gr;
pub use output::{atomic_write, write_gr_csv, write_json, write_profiles_csv, OutputError};
pub use profiles::{Observables, ObserveError, Observer, TEMPERATURE_DEFINITION};

/// Observers take frames; the type lives in the bottom layer.
pub use crate::base::Frame;

#[cfg(test)]
pub(crate) mod testutil {
    //! Synthetic scenes and frames with known answers.
    use super::Frame;
    use crate::scene::Scene;
    use rand::Rng;
    use rand_chacha::ChaCha8Rng;

    pub fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = 1.0 - rng.gen::<f64>();
        let u2: f64 = rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Species A (m = 1) and B (m = 2) of diameter 1 and restitution `alpha` under the
    /// scene head `head` (box, floor, gravity), bins of 0.5, 10 blocks.
    fn two_species(head: &str, n_a: usize, n_b: usize, alpha: f64) -> Scene {
        let text = format!(
            r#"
version = 1
{head}
[[species]]
name = "A"
count = {n_a}
diameter = 1.0
mass = 1.0
restitution = {alpha:?}
[[species]]
name = "B"
count = {n_b}
diameter = 1.0
mass = 2.0
restitution = {alpha:?}
[run]
warmup = 0.0
sampling = 100.0
interval = 1.0
bin_width = 0.5
blocks = 10
gr_every = 1
"#
        );
        Scene::from_str(&text, "test", &[]).expect("test scene")
    }

    /// Open box of width 20 over a sine floor of amplitude 0.1; species A (m = 1) and
    /// B (m = 2), bins of 0.5, 10 blocks.
    pub fn floor_scene(n_a: usize, n_b: usize) -> Scene {
        let head = "name = \"t\"\ngravity = 1.0\n[box]\nwidth = 20.0\n[floor]\nwaveform = \"sine\"\namplitude = 0.1\nomega = 10.0";
        two_species(head, n_a, n_b, 0.9)
    }

    /// Periodic square box of side `w`, species A (m = 1) and B (m = 2).
    pub fn periodic_scene(w: f64, n_a: usize, n_b: usize) -> Scene {
        two_species(
            &format!("[box]\nwidth = {w}\nheight = {w}\ntop = \"periodic\""),
            n_a,
            n_b,
            1.0,
        )
    }

    /// Disks uniform over the periodic box, Maxwellian velocities at T = 1.
    pub fn uniform_frame(scene: &Scene, t: f64, rng: &mut ChaCha8Rng) -> Frame {
        let h = match scene.top {
            crate::scene::Top::Periodic { height } => height,
            _ => 10.0,
        };
        frame_with(scene, t, rng, |_, rng| rng.gen::<f64>() * h)
    }

    /// Frame with heights from `zgen(species, rng)`, x uniform, v ~ N(0, 1/m) (T = 1).
    pub fn frame_with<F>(scene: &Scene, t: f64, rng: &mut ChaCha8Rng, mut zgen: F) -> Frame
    where
        F: FnMut(usize, &mut ChaCha8Rng) -> f64,
    {
        let mut f = Frame {
            t,
            ..Frame::default()
        };
        for (s, sp) in scene.species.iter().enumerate() {
            let sd = (1.0 / sp.mass).sqrt();
            for _ in 0..sp.count {
                f.species.push(s as u8);
                f.x.push(rng.gen::<f64>() * scene.width);
                f.z.push(zgen(s, rng));
                f.vx.push(sd * gauss(rng));
                f.vz.push(sd * gauss(rng));
            }
        }
        f
    }
}
