//! Initial state: disks on a lattice in the initial region, species mixed at random,
//! Maxwellian velocities; all from the scene's seed, so every engine starts alike.

use crate::base::Frame;
use crate::scene::{Scene, Top};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Standard normal deviate by Box–Muller (deterministic given the RNG stream).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The initial state of a scene. Lattice spacing `init.spacing · σ_max`; with a floor the
/// first row sits `σ_max/2 + A` above z = 0 plus a small gap, rows fill bottom up and the
/// last row is partly filled. In a periodic box the lattice is stretched to tile it.
/// Centre-of-mass velocity is removed (per axis) when there is more than one disk.
pub fn initial_state(scene: &Scene) -> Frame {
    let mut rng = ChaCha8Rng::seed_from_u64(scene.init.seed);
    let n = scene.n_total();
    let smax = scene.max_diameter();
    let s = scene.init.spacing * smax;
    let w = scene.width;
    let (cols, dx, dz, z0) = match scene.top {
        Top::Periodic { height } => {
            let cols = (w / s).floor() as usize;
            let rows = (height / s).floor() as usize;
            // Fill rows as evenly as possible: choose the fewest rows that hold n.
            let rows_needed = n.div_ceil(cols).min(rows).max(1);
            (
                cols,
                w / cols as f64,
                height / rows_needed as f64,
                0.5 * height / rows_needed as f64,
            )
        }
        _ => {
            let a = scene.floor.as_ref().map_or(0.0, |f| f.amplitude);
            let cols = (w / s).floor() as usize;
            (
                cols,
                w / cols as f64,
                s,
                a + 0.5 * smax + 0.5 * (s - smax) + 1e-9,
            )
        }
    };
    let mut kinds: Vec<u8> = Vec::with_capacity(n);
    for (k, sp) in scene.species.iter().enumerate() {
        kinds.extend(std::iter::repeat(k as u8).take(sp.count));
    }
    kinds.shuffle(&mut rng);
    let mut f = Frame {
        t: 0.0,
        species: kinds,
        x: Vec::with_capacity(n),
        z: Vec::with_capacity(n),
        vx: Vec::with_capacity(n),
        vz: Vec::with_capacity(n),
        stored: Vec::new(),
    };
    for i in 0..n {
        let (r, c) = (i / cols, i % cols);
        // Alternate rows are shifted by half a spacing, which keeps species columns from
        // lining up; the shift keeps the spacing between rows ≥ s since dz ≥ s.
        let shift = if r % 2 == 1 { 0.5 * dx } else { 0.0 };
        f.x.push(((c as f64 + 0.5) * dx + shift) % w);
        f.z.push(z0 + r as f64 * dz);
        let m = scene.species[f.species[i] as usize].mass;
        let sd = (scene.init.temperature / m).sqrt();
        f.vx.push(sd * gauss(&mut rng));
        f.vz.push(sd * gauss(&mut rng));
    }
    if n > 1 {
        let mt: f64 = f
            .species
            .iter()
            .map(|&k| scene.species[k as usize].mass)
            .sum();
        let px: f64 = (0..n)
            .map(|i| scene.species[f.species[i] as usize].mass * f.vx[i])
            .sum();
        let pz: f64 = (0..n)
            .map(|i| scene.species[f.species[i] as usize].mass * f.vz[i])
            .sum();
        for i in 0..n {
            f.vx[i] -= px / mt;
            f.vz[i] -= pz / mt;
        }
    }
    f
}
