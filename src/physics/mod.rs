//! Physics stage: what a disk does between events (free flight) and at them (collision
//! rules), kept apart as in DynamO so one rule serves every flight. Built from the scene:
//! effects the scene does not ask for are compile-time constants of the engine (see
//! [`crate::engine`]), so they cost nothing.

pub mod roots;

use crate::scene::{Floor, Waveform};

/// The floor's motion as a piecewise polynomial in time. Bi-parabolic: one parabola per
/// half period T/2, peak displacement A, so the velocity is a triangle wave of peak
/// 8A/T = (4/π)Aω and the acceleration is ∓32A/T² (first half up and decelerating).
/// Sine: y = A sin ωt. Static: y = 0.
#[derive(Clone, Copy, Debug)]
pub struct FloorMotion {
    pub waveform: Waveform,
    pub amplitude: f64,
    pub omega: f64,
    pub period: f64,
    /// |acceleration| of the bi-parabolic floor, 32A/T².
    pub acc: f64,
}

impl FloorMotion {
    pub fn new(f: &Floor) -> Self {
        let period = f.period();
        let (waveform, amplitude) = if f.amplitude == 0.0 {
            (Waveform::Static, 0.0)
        } else {
            (f.waveform, f.amplitude)
        };
        FloorMotion {
            waveform,
            amplitude,
            omega: f.omega,
            period,
            acc: 32.0 * amplitude / (period * period),
        }
    }

    pub fn static_floor() -> Self {
        FloorMotion {
            waveform: Waveform::Static,
            amplitude: 0.0,
            omega: 1.0,
            period: 2.0 * std::f64::consts::PI,
            acc: 0.0,
        }
    }

    /// Half-period index k (the k-th parabola spans [kT/2, (k+1)T/2)).
    #[inline]
    pub fn half_index(&self, t: f64) -> i64 {
        (t / (0.5 * self.period)).floor() as i64
    }

    /// Position, velocity and acceleration of the bi-parabolic floor at time t, given the
    /// half-period index k it belongs to (passed explicitly so that at a phase switch the
    /// new parabola is used even when round-off puts t a hair before kT/2).
    #[inline]
    pub fn biparabolic_state(&self, t: f64, k: i64) -> (f64, f64, f64) {
        let h = 0.5 * self.period;
        let s = t - k as f64 * h; // time into this half period
        let a = self.amplitude;
        // First half (k even): y = A[1 − (4s/T − 1)²] = (8A/T) s − (16A/T²) s², rising then falling.
        let sign = if k.rem_euclid(2) == 0 { 1.0 } else { -1.0 };
        let v0 = 8.0 * a / self.period;
        let y = sign * (v0 * s - 0.5 * self.acc * s * s);
        let v = sign * (v0 - self.acc * s);
        (y, v, -sign * self.acc)
    }

    /// Position and velocity at t (any waveform).
    #[inline]
    pub fn state(&self, t: f64) -> (f64, f64) {
        match self.waveform {
            Waveform::Static => (0.0, 0.0),
            Waveform::Sine => {
                let (s, c) = (self.omega * t).sin_cos();
                (self.amplitude * s, self.amplitude * self.omega * c)
            }
            Waveform::Biparabolic => {
                let (y, v, _) = self.biparabolic_state(t, self.half_index(t));
                (y, v)
            }
        }
    }

    /// Lowest position the floor reaches.
    pub fn lowest(&self) -> f64 {
        -self.amplitude
    }
}

/// Normal restitution impulse between two disks: the velocity changes Δv_i, Δv_j for unit
/// normal n (from i to j), relative normal velocity u_n = (v_j − v_i)·n < 0, restitution α.
/// Afterwards (v_j − v_i)·n = −α u_n; momentum is conserved exactly in exact arithmetic.
#[inline]
pub fn pair_impulse(mi: f64, mj: f64, alpha: f64, un: f64) -> (f64, f64) {
    let k = (1.0 + alpha) * un / (mi + mj);
    (k * mj, -k * mi)
}
