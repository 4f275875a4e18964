//! The elastic energy a DEM run holds in its contacts at each sample instant.
//!
//! While a soft contact lasts, part of the pair's kinetic energy sits in the spring
//! (½ kn δ² at overlap δ) and comes back as the disks part; the hard-disk limit the EDMD
//! computes keeps it kinetic throughout (its collisions take no time). A granular
//! temperature from the dumped velocities alone therefore reads low by the stored
//! fraction, about ν t_c/4 for ν collisions per disk per unit time: measured on a LAMMPS
//! dump of calib-small at kn = 1e5 (window 500, 1001 frames) as 0.82 % of the kinetic
//! energy of A and 0.90 % of B's, the larger part of the DEM's ≈ 1.2 % colder T_A at zero
//! injected error (reference/calibration/README.md). It falls as t_c ∝ kn^(−1/2).
//!
//! Each disk's share of a pair contact's energy is m_j/(m_i + m_j), its share of the
//! pair's relative kinetic energy in their centre-of-mass frame; a wall contact's is all
//! the disk's. The frames carry the shares (`Frame::stored`) and the profiles add them to
//! the kinetic energy of the disk's species and bin.

use crate::base::Frame;
use crate::physics::FloorMotion;
use crate::scene::{Scene, Top};

/// Mean stored energy over the frames as a fraction of the kinetic energy, per species
/// (the kinetic energy about the origin, not about the mean flow: a bias estimate).
pub type StoredFraction = Vec<f64>;

/// Fill `stored` of every frame with each disk's share of the elastic energy in its
/// contacts (linear spring kn δ, the decks' normal force; the dashpot stores nothing)
/// and return the mean stored fraction per species.
pub fn add_stored_energy(frames: &mut [Frame], scene: &Scene) -> StoredFraction {
    let ns = scene.species.len();
    let kn = scene.dem.kn;
    let rad: Vec<f64> = scene.species.iter().map(|s| 0.5 * s.diameter).collect();
    let mass: Vec<f64> = scene.species.iter().map(|s| s.mass).collect();
    let reach = 2.0 * rad.iter().cloned().fold(0.0, f64::max);
    let floor = scene.floor.as_ref().map(FloorMotion::new);
    let (ceiling, period_z) = match scene.top {
        Top::Wall { height } => (Some(height), None),
        Top::Periodic { height } => (None, Some(height)),
        Top::Open => (None, None),
    };
    let w = scene.width;
    let (mut kin, mut sto) = (vec![0.0; ns], vec![0.0; ns]);
    let mut order: Vec<(f64, usize)> = Vec::new();
    for f in frames.iter_mut() {
        let n = f.len();
        let mut e = vec![0.0; n];
        // Walls: the floor at its position at the frame's time, the ceiling at its height.
        let yf = floor.as_ref().map(|fm| fm.state(f.t).0);
        for (k, ek) in e.iter_mut().enumerate() {
            let r = rad[f.species[k] as usize];
            if let Some(y) = yf {
                let d = y - (f.z[k] - r);
                if d > 0.0 {
                    *ek += 0.5 * kn * d * d;
                }
            }
            if let Some(h) = ceiling {
                let d = f.z[k] + r - h;
                if d > 0.0 {
                    *ek += 0.5 * kn * d * d;
                }
            }
        }
        // Pairs: sweep in z (sorted), x periodic; with a periodic top the disks within
        // `reach` of it enter again one period lower.
        order.clear();
        order.extend((0..n).map(|k| (f.z[k], k)));
        if let Some(h) = period_z {
            order.extend(
                (0..n)
                    .filter(|&k| f.z[k] > h - reach)
                    .map(|k| (f.z[k] - h, k)),
            );
        }
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        for a in 0..order.len() {
            let (za, i) = order[a];
            for &(zb, j) in &order[a + 1..] {
                if zb - za >= reach {
                    break;
                }
                if i == j {
                    continue;
                }
                let (si, sj) = (f.species[i] as usize, f.species[j] as usize);
                let mut dx = f.x[i] - f.x[j];
                dx -= w * (dx / w).round();
                let dz = zb - za;
                let d = rad[si] + rad[sj] - dx.hypot(dz);
                if d > 0.0 {
                    let en = 0.5 * kn * d * d;
                    let (mi, mj) = (mass[si], mass[sj]);
                    e[i] += en * mj / (mi + mj);
                    e[j] += en * mi / (mi + mj);
                }
            }
        }
        for (k, &ek) in e.iter().enumerate() {
            let s = f.species[k] as usize;
            kin[s] += 0.5 * mass[s] * (f.vx[k] * f.vx[k] + f.vz[k] * f.vz[k]);
            sto[s] += ek;
        }
        f.stored = e;
    }
    (0..ns)
        .map(|s| if kin[s] > 0.0 { sto[s] / kin[s] } else { 0.0 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(top: &str) -> Scene {
        let floor = if top.contains("periodic") {
            "gravity = 0.0\n[box]\nwidth = 10.0\n"
        } else {
            "gravity = 1.0\n[floor]\nwaveform = \"static\"\nrestitution = 0.9\n[box]\nwidth = 10.0\n"
        };
        let text = format!(
            r#"
version = 1
name = "t"
{floor}{top}
[[species]]
name = "A"
count = 2
diameter = 1.0
mass = 1.0
restitution = 0.9
[[species]]
name = "B"
count = 1
diameter = 2.0
mass = 3.0
restitution = 0.9
[run]
warmup = 1.0
sampling = 100.0
interval = 0.5
[dem]
kn = 1000.0
"#
        );
        Scene::from_str(&text, "t.toml", &[]).unwrap()
    }

    fn frame(species: Vec<u8>, x: Vec<f64>, z: Vec<f64>) -> Frame {
        let n = x.len();
        Frame {
            t: 0.0,
            species,
            x,
            z,
            vx: vec![1.0; n],
            vz: vec![0.0; n],
            ..Frame::default()
        }
    }

    #[test]
    fn pair_energy_is_split_by_the_partner_mass_across_the_periodic_edge() {
        let s = scene("");
        // A (r = 0.5) at x = 9.9 and B (r = 1) at x = 1.3 (image distance 1.4): δ = 0.1.
        let mut fr = vec![frame(vec![0, 1], vec![9.9, 1.3], vec![5.0, 5.0])];
        add_stored_energy(&mut fr, &s);
        let en = 0.5 * 1000.0 * 0.1f64.powi(2);
        assert!(
            (fr[0].stored[0] - en * 3.0 / 4.0).abs() < 1e-9,
            "{:?}",
            fr[0].stored
        );
        assert!((fr[0].stored[1] - en / 4.0).abs() < 1e-9);
    }

    #[test]
    fn floor_ceiling_and_periodic_top_contacts_are_counted() {
        // The floor (static, at 0): A at z = 0.45 overlaps it by 0.05.
        let s = scene("");
        let mut fr = vec![frame(vec![0, 0], vec![2.0, 6.0], vec![0.45, 3.0])];
        let frac = add_stored_energy(&mut fr, &s);
        assert!((fr[0].stored[0] - 0.5 * 1000.0 * 0.0025).abs() < 1e-9);
        assert_eq!(fr[0].stored[1], 0.0);
        // Kinetic energy of A: 2 disks × ½ · 1 · 1².
        assert!((frac[0] - 1.25 / 1.0).abs() < 1e-9, "{frac:?}");
        // A ceiling at 8: A at z = 7.6 overlaps it by 0.1.
        let s = scene("top = \"wall\"\nheight = 8.0");
        let mut fr = vec![frame(vec![0, 0], vec![2.0, 6.0], vec![7.6, 3.0])];
        add_stored_energy(&mut fr, &s);
        assert!((fr[0].stored[0] - 0.5 * 1000.0 * 0.01).abs() < 1e-9);
        // A periodic top at 8: disks at z = 7.8 and 0.6 (same x) are 0.8 apart: δ = 0.2.
        let s = scene("top = \"periodic\"\nheight = 8.0");
        let mut fr = vec![frame(vec![0, 0], vec![2.0, 2.0], vec![7.8, 0.6])];
        add_stored_energy(&mut fr, &s);
        let en = 0.5 * 1000.0 * 0.04;
        assert!(
            (fr[0].stored[0] - en / 2.0).abs() < 1e-9,
            "{:?}",
            fr[0].stored
        );
        assert!((fr[0].stored[1] - en / 2.0).abs() < 1e-9);
    }

    #[test]
    fn disks_apart_store_nothing() {
        let s = scene("");
        let mut fr = vec![frame(
            vec![0, 0, 1],
            vec![1.0, 2.0, 5.0],
            vec![3.0, 3.0, 3.0],
        )];
        let frac = add_stored_energy(&mut fr, &s);
        assert_eq!(fr[0].stored, vec![0.0; 3]);
        assert_eq!(frac, vec![0.0, 0.0]);
    }
}
