//! The known soft-contact bias: a DEM floor contact lasts t_c, during which the floor
//! keeps moving, so a linear spring–dashpot floor returns less energy than the hard wall
//! of the EDMD (measured after one bounce: −1.7% at kn = 1e5, −0.2% at 1e6 for A = 0.01,
//! ω = 100; README, "DEM mapping and its limits"). This module predicts that deficit for a scene's own floor,
//! stiffness and timestep by integrating single contacts — the same contact law as the
//! decks (force kn δ + η (u − v), η = 2β sqrt(kn m), β from the asked restitution) — and
//! comparing with the exact hard-wall rebound v' = u − e (v − u).

use crate::physics::FloorMotion;
use crate::scene::Floor;

/// Damping ratio β of a linear spring–dashpot with restitution `e`:
/// e = exp(−πβ/sqrt(1 − β²)) (e.g. Schäfer, Dippel & Wolf, J. Phys. I 6, 5 (1996)).
pub fn damping_ratio(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let l = -e.ln();
    l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
}

/// Relative deficit of the outgoing energy ⟨E'⟩ (kinetic + potential, after separation)
/// of a soft floor contact against the hard wall, averaged over `n_phase` arrival phases
/// and the given impact speeds. Positive = the soft floor returns less.
pub fn floor_energy_deficit(
    floor: &Floor,
    g: f64,
    mass: f64,
    kn: f64,
    dt: f64,
    speeds: &[f64],
    n_phase: usize,
) -> f64 {
    let fm = FloorMotion::new(floor);
    let e = floor.restitution;
    let eta = 2.0 * damping_ratio(e) * (kn * mass).sqrt();
    let period = fm.period;
    let y0 = fm.amplitude + 0.01;
    let (mut sum_soft, mut sum_hard) = (0.0, 0.0);
    for &v in speeds {
        for k in 0..n_phase {
            let t0 = period * k as f64 / n_phase as f64;
            // Hard wall: first crossing of y(t) = y0 − v s − g s²/2 with the floor,
            // bracketed by steps of T/4000 and refined by bisection.
            let gap = |s: f64| y0 - v * s - 0.5 * g * s * s - fm.state(t0 + s).0;
            let h = period / 4000.0;
            let mut s = 0.0;
            while gap(s + h) > 0.0 {
                s += h;
            }
            let (mut lo, mut hi) = (s, s + h);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if gap(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let sc = 0.5 * (lo + hi);
            let (yw, u) = fm.state(t0 + sc);
            let vd = -v - g * sc;
            let v_out = u - e * (vd - u);
            sum_hard += 0.5 * v_out * v_out + g * yw;
            let soft = SoftFloor {
                floor: &fm,
                g,
                mass,
                kn,
                eta,
                dt,
            };
            let (_, y, vy) = soft.rebound(t0, y0, -v);
            sum_soft += 0.5 * vy * vy + g * y;
        }
    }
    1.0 - sum_soft / sum_hard
}

/// A disk on a soft moving floor, as the decks model it: gravity g, mass m, and while
/// its lowest point overlaps the floor (δ = y_w − y > 0) the linear spring–dashpot force
/// kn δ + η (u − v); integrated by velocity Verlet with step dt, as the engines do.
pub struct SoftFloor<'a> {
    pub floor: &'a FloorMotion,
    pub g: f64,
    pub mass: f64,
    pub kn: f64,
    pub eta: f64,
    pub dt: f64,
}

impl SoftFloor<'_> {
    #[inline]
    fn acc(&self, t: f64, y: f64, vy: f64) -> f64 {
        let (yw, u) = self.floor.state(t);
        let d = yw - y;
        if d > 0.0 {
            -self.g + (self.kn * d + self.eta * (u - vy)) / self.mass
        } else {
            -self.g
        }
    }

    /// One velocity-Verlet step from (t, y, v) with acceleration a at its start; returns
    /// the new (y, v, a) at t + dt.
    #[inline]
    fn step(&self, t: f64, y: f64, vy: f64, a: f64) -> (f64, f64, f64) {
        let vh = vy + 0.5 * self.dt * a;
        let y = y + self.dt * vh;
        let a = self.acc(t + self.dt, y, vh);
        (y, vh + 0.5 * self.dt * a, a)
    }

    /// One contact, from (t0, y0, v0) in free flight above the floor to the first step
    /// after the disk leaves it again. Returns (t, y, v_y) there.
    pub fn rebound(&self, t0: f64, y0: f64, v0: f64) -> (f64, f64, f64) {
        let (mut t, mut y, mut vy) = (t0, y0, v0);
        let mut a = self.acc(t, y, vy);
        let mut touched = false;
        for _ in 0..100_000_000 {
            (y, vy, a) = self.step(t, y, vy, a);
            t += self.dt;
            if self.floor.state(t).0 > y {
                touched = true;
            } else if touched {
                break;
            }
        }
        (t, y, vy)
    }

    /// `steps` steps from (t0, y0, v0), contacts and flights alike: what a DEM engine
    /// computes for a lone disk. Returns (y, v_y).
    pub fn trajectory(&self, t0: f64, y0: f64, v0: f64, steps: u64) -> (f64, f64) {
        let (mut y, mut vy) = (y0, v0);
        let mut a = self.acc(t0, y, vy);
        for k in 0..steps {
            (y, vy, a) = self.step(t0 + k as f64 * self.dt, y, vy, a);
        }
        (y, vy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Waveform;

    fn floor(a: f64, w: f64, e: f64) -> Floor {
        Floor {
            waveform: Waveform::Biparabolic,
            amplitude: a,
            omega: w,
            restitution: e,
        }
    }

    fn tc(kn: f64, m: f64, e: f64) -> f64 {
        let b = damping_ratio(e);
        std::f64::consts::PI * (m / kn).sqrt() / (1.0 - b * b).sqrt()
    }

    #[test]
    fn damping_ratio_inverts_the_restitution() {
        for e in [0.3, 0.5, 0.9, 0.98] {
            let b = damping_ratio(e);
            let back = (-std::f64::consts::PI * b / (1.0 - b * b).sqrt()).exp();
            assert!((back - e).abs() < 1e-12);
        }
    }

    #[test]
    fn deficit_falls_with_stiffness_as_measured_in_the_engines() {
        // Notes (engines.md): disks at v = −2 on the A = 0.01, ω = 100 floor lose 1.7%
        // of ⟨v²⟩ at kn = 1e5 and 0.2% at 1e6 (LAMMPS and LIGGGHTS). Same order here.
        let f = floor(0.01, 100.0, 0.9);
        let d5 = floor_energy_deficit(&f, 0.15, 1.0, 1e5, tc(1e5, 1.0, 0.9) / 50.0, &[2.0], 100);
        let d6 = floor_energy_deficit(&f, 0.15, 1.0, 1e6, tc(1e6, 1.0, 0.9) / 50.0, &[2.0], 100);
        assert!(d5 > 0.005 && d5 < 0.04, "{d5}");
        assert!(d6 > 0.0 && d6 < 0.006, "{d6}");
        assert!(d5 > 3.0 * d6);
        // The twin floor (A = 0.1, ω = 10, same Aω) at kn = 1e5 is far from the floor
        // period: the deficit is below the 1e6 one of the original floor.
        let t = floor(0.1, 10.0, 0.9);
        let dt5 = floor_energy_deficit(&t, 0.15, 1.0, 1e5, tc(1e5, 1.0, 0.9) / 50.0, &[2.0], 100);
        assert!(dt5.abs() < d6.max(0.002), "{dt5} vs {d6}");
    }
}
