//! Event-time solvers. All follow the stable rule of Bannerman et al. (arXiv 1211.6718):
//! an overlapping pair (or disk below a wall) that approaches collides now, one that
//! recedes never, so round-off can neither stall a run nor let disks pass through.

pub const NEVER: f64 = f64::INFINITY;

/// Time until two disks at relative position d = r_j − r_i and relative velocity
/// v = v_j − v_i (linear relative motion) touch at distance sqrt(sig2).
///
/// On x86-64 (SSE2 is part of the base ISA) this is computed without branches: whether
/// a candidate recedes, overlaps or misses is data the branch predictor cannot learn
/// (about half of all candidates recede), so every case is computed and the answer
/// selected with masks, keeping the order of the rules. Same bits as the portable form.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn pair_time(dx: f64, dz: f64, vx: f64, vz: f64, sig2: f64) -> f64 {
    use std::arch::x86_64::*;
    let b = dx * vx + dz * vz;
    let c = dx * dx + dz * dz - sig2;
    let a = vx * vx + vz * vz;
    let disc = b * b - a * c;
    // SAFETY: SSE2 is always available on x86-64; these are plain register operations.
    unsafe {
        let (b, c, disc) = (_mm_set_sd(b), _mm_set_sd(c), _mm_set_sd(disc));
        let zero = _mm_setzero_pd();
        let never = _mm_set_sd(NEVER);
        // Cancellation-free smaller root; NaN where disc < 0, and then not selected.
        let root = _mm_div_sd(c, _mm_sub_sd(_mm_sqrt_sd(disc, disc), b));
        let miss = _mm_cmple_sd(disc, zero);
        let t = _mm_or_pd(_mm_and_pd(miss, never), _mm_andnot_pd(miss, root));
        let t = _mm_andnot_pd(_mm_cmple_sd(c, zero), t);
        let away = _mm_cmpge_sd(b, zero);
        _mm_cvtsd_f64(_mm_or_pd(_mm_and_pd(away, never), _mm_andnot_pd(away, t)))
    }
}

/// Portable form of [`pair_time`] (the rules in order, with early returns).
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub fn pair_time(dx: f64, dz: f64, vx: f64, vz: f64, sig2: f64) -> f64 {
    pair_time_branchy(dx, dz, vx, vz, sig2)
}

/// The earliest pair event found so far in a neighbour scan: its time from now and the
/// partner (u32::MAX if none).
///
/// (Comparing candidates as fractions, to divide once per scan instead of once per
/// candidate, was tried: the multiply–compare chain through the running best is longer
/// than one compare, and with the inline cell slots fig1b ran at 2.78–2.80 M collisions/s
/// with it against 2.85–2.86 M/s with a division per candidate.)
#[derive(Clone, Copy, Debug)]
pub struct Earliest {
    pub t: f64,
    pub who: u32,
}

impl Earliest {
    /// Nothing found yet (`who` = u32::MAX).
    #[inline(always)]
    pub fn never() -> Self {
        Earliest {
            t: NEVER,
            who: u32::MAX,
        }
    }
    /// A known event at time t from now (NEVER allowed).
    #[inline(always)]
    pub fn at(t: f64, who: u32) -> Self {
        Earliest { t, who }
    }
    /// Time from now (NEVER if none).
    #[inline(always)]
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Offer an event at time t (any solver); kept if strictly earlier (so among equal
    /// times the first offered wins). Selected with masks on x86-64: which candidate
    /// wins is data the branch predictor cannot learn.
    #[inline(always)]
    pub fn offer_time(&mut self, t: f64, who: u32) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is always available on x86-64; these are plain register operations.
        unsafe {
            use std::arch::x86_64::*;
            let (tv, bv) = (_mm_set_sd(t), _mm_set_sd(self.t));
            let m = _mm_cmplt_sd(tv, bv);
            self.t = _mm_cvtsd_f64(_mm_or_pd(_mm_and_pd(m, tv), _mm_andnot_pd(m, bv)));
            let mi = _mm_cvtsi128_si32(_mm_castpd_si128(m)) as u32;
            self.who = (who & mi) | (self.who & !mi);
        }
        #[cfg(not(target_arch = "x86_64"))]
        if t < self.t {
            *self = Earliest { t, who };
        }
    }
    /// Offer the pair of [`pair_time`]'s arguments.
    #[inline(always)]
    pub fn offer_pair(&mut self, dx: f64, dz: f64, vx: f64, vz: f64, sig2: f64, who: u32) {
        self.offer_time(pair_time(dx, dz, vx, vz, sig2), who);
    }
}

/// The reference form of [`pair_time`]; the x86-64 one is tested against it.
#[inline(always)]
pub fn pair_time_branchy(dx: f64, dz: f64, vx: f64, vz: f64, sig2: f64) -> f64 {
    let b = dx * vx + dz * vz;
    if b >= 0.0 {
        return NEVER;
    }
    let c = dx * dx + dz * dz - sig2;
    if c <= 0.0 {
        return 0.0;
    }
    let a = vx * vx + vz * vz;
    let disc = b * b - a * c;
    if disc <= 0.0 {
        return NEVER;
    }
    // Cancellation-free smaller root: c / (−b + sqrt(b² − ac)).
    c / (disc.sqrt() - b)
}

/// Real roots of a t² + b t + c = 0 (a ≠ 0), ascending, or None if there are none.
/// Numerically stable form (Numerical Recipes, 3rd ed., §5.6):
/// q = −½(b + sgn(b)√(b² − 4ac)), roots q/a and c/q; each adds numbers of one sign, so
/// neither loses digits to cancellation when 4ac ≪ b² (the textbook (−b ± √…)/2a does:
/// one of its roots is then the difference of two nearly equal numbers).
#[inline]
pub fn quadratic_roots(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - 4.0 * a * c;
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let q = -0.5 * (b + disc.sqrt().copysign(b));
    if q == 0.0 {
        // b = 0 and disc = 0, so c = 0: a double root at 0.
        return Some((0.0, 0.0));
    }
    let (r0, r1) = (q / a, c / q);
    Some(if r0 <= r1 { (r0, r1) } else { (r1, r0) })
}

/// Time until a disk at height h ≥ 0 above a level, rising at vz under gravity g > 0
/// (z(t) = h + vz t − g t²/2 relative to the level), comes down to it: the later root,
/// which always exists for h ≥ 0; 0 if the disk is at or (round-off) below the level and
/// not rising. Numerical Recipes' stable form (see [`quadratic_roots`]) with a = g/2,
/// b = −vz, c = −h: the later root is (vz + √D)/g for vz > 0 and 2h/(√D − vz) otherwise,
/// D = vz² + 2gh. The textbook (vz + √D)/g, used for every vz before, cancels for a disk
/// falling fast through a short drop (2gh ≪ vz²): with g = 1e-20 it gave 0 or a time
/// ~1e16 off, so the disk never crossed into the cell below and passed through its
/// neighbours there. Both forms are evaluated, one numerator–denominator pair selected,
/// and one division done: no branch the predictor would have to learn (vz's sign).
#[inline(always)]
pub fn fall_time(h: f64, vz: f64, g: f64) -> f64 {
    let disc = vz * vz + 2.0 * g * h;
    let s = disc.sqrt();
    let up = vz > 0.0;
    let num = if up { vz + s } else { 2.0 * h };
    let den = if up { g } else { s - vz };
    if disc <= 0.0 {
        0.0
    } else {
        (num / den).max(0.0)
    }
}

/// First time τ ≥ 0 at which a gap g(τ) = h + wτ − kτ² closes while closing
/// (g = 0, g' < 0). `h` is the current gap, `w` its rate (positive = opening) and `k`
/// half the effective acceleration pulling the disk onto the wall (g_eff/2; negative when
/// the wall pulls away faster than gravity). Returns NEVER if it does not close.
#[inline]
pub fn gap_time(h: f64, w: f64, k: f64) -> f64 {
    if h <= 0.0 {
        if w < 0.0 {
            return 0.0;
        }
        // Touching or a hair inside and opening: the next closing is the later root.
        if k > 0.0 {
            let disc = w * w + 4.0 * k * h;
            return if disc <= 0.0 {
                // Inside and never out again (round-off): hit now, the caller lifts it.
                0.0
            } else {
                (w + disc.sqrt()) / (2.0 * k)
            };
        }
        return NEVER;
    }
    if k > 0.0 {
        let disc = w * w + 4.0 * k * h;
        if w <= 0.0 {
            2.0 * h / (disc.sqrt() - w)
        } else {
            (w + disc.sqrt()) / (2.0 * k)
        }
    } else if k < 0.0 {
        if w >= 0.0 {
            return NEVER;
        }
        let disc = w * w + 4.0 * k * h;
        if disc < 0.0 {
            return NEVER;
        }
        2.0 * h / (disc.sqrt() - w)
    } else if w < 0.0 {
        -h / w
    } else {
        NEVER
    }
}

/// Evaluate a polynomial with coefficients c[0] + c[1] t + … (Horner).
#[inline]
fn peval(c: &[f64], t: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &a| acc * t + a)
}

/// Real roots of a polynomial (degree ≤ 4) in the open interval (lo, hi), ascending,
/// written into `out`; returns how many. Roots are isolated between the roots of the
/// derivative (found recursively), so every sign change is caught; each bracket is
/// refined by bisection to full precision. No allocation: this runs inside predictions.
pub fn poly_roots_into(c: &[f64], lo: f64, hi: f64, out: &mut [f64; 4]) -> usize {
    let mut deg = c.len();
    while deg > 0 && c[deg - 1] == 0.0 {
        deg -= 1;
    }
    if deg <= 1 {
        return 0;
    }
    if deg == 2 {
        let t = -c[0] / c[1];
        if t > lo && t < hi {
            out[0] = t;
            return 1;
        }
        return 0;
    }
    let mut d = [0.0; 4];
    for k in 1..deg {
        d[k - 1] = c[k] * k as f64;
    }
    let mut crit = [0.0; 4];
    let nc = poly_roots_into(&d[..deg - 1], lo, hi, &mut crit);
    let mut pts = [0.0; 6];
    pts[0] = lo;
    pts[1..=nc].copy_from_slice(&crit[..nc]);
    pts[nc + 1] = hi;
    let c = &c[..deg];
    let mut n = 0;
    for w in pts[..nc + 2].windows(2) {
        if let Some(r) = bracket(c, w[0], w[1], lo) {
            out[n] = r;
            n += 1;
        }
    }
    n
}

/// The root of `c` in a monotone bracket [a, b], if its ends differ in sign.
fn bracket(c: &[f64], mut a: f64, mut b: f64, lo: f64) -> Option<f64> {
    let (mut fa, fb) = (peval(c, a), peval(c, b));
    if fa == 0.0 {
        return if a > lo { Some(a) } else { None };
    }
    if fa.signum() == fb.signum() || !b.is_finite() {
        return None;
    }
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = peval(c, m);
        if fm == 0.0 {
            return Some(m);
        }
        if fm.signum() == fa.signum() {
            a = m;
            fa = fm;
        } else {
            b = m;
        }
    }
    Some(0.5 * (a + b))
}

/// Convenience wrapper of [`poly_roots_into`].
pub fn poly_roots(c: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let mut out = [0.0; 4];
    let n = poly_roots_into(c, lo, hi, &mut out);
    out[..n].to_vec()
}

/// First time in [0, tmax) at which f(t) = |d + v t + q t² ẑ|² − σ² closes (relative
/// motion with a constant relative vertical acceleration 2q: one disk resting on the
/// floor, the other in flight). Stable rule at t = 0 as for [`pair_time`].
pub fn pair_time_accel(dx: f64, dz: f64, vx: f64, vz: f64, q: f64, sig2: f64, tmax: f64) -> f64 {
    if q == 0.0 {
        return pair_time(dx, dz, vx, vz, sig2);
    }
    let c0 = dx * dx + dz * dz - sig2;
    let c1 = 2.0 * (dx * vx + dz * vz);
    if c0 <= 0.0 {
        if c1 < 0.0 {
            return 0.0;
        }
        if c1 == 0.0 && dz * q < 0.0 {
            return 0.0;
        }
    }
    // Window in which contact is possible at all: |Δx(t)| ≤ σ (linear in t) and
    // before |Δz(t)| leaves [−σ, σ] for good. Most pairs are rejected here cheaply.
    let sig = sig2.sqrt();
    // Only upper bounds: a lower bound would put the bracket's end where f is below its
    // own round-off and the root could be lost.
    // No fixed cap on an unbounded horizon (a cap of 1e12 once stood here, and at speeds
    // of 1e-12 contacts beyond it were lost): the |Δz| window below is finite whenever
    // q ≠ 0, which holds here.
    let (lo, mut hi) = (0.0, tmax);
    if vx != 0.0 {
        let (a, b) = ((-sig - dx) / vx, (sig - dx) / vx);
        hi = hi.min(a.max(b));
    } else if dx.abs() > sig {
        return NEVER;
    }
    // Largest root of q t² + vz t + dz = ±σ bounds the last time |Δz| ≤ σ. In the stable
    // form: the textbook (−vz ± √D)/2q lost that root to cancellation when 4q(dz ∓ σ) ≪
    // vz² (weak gravity, fast disks), cutting the window short and missing the contact.
    let far = |s: f64| quadratic_roots(q, vz, dz - s).map_or(f64::NEG_INFINITY, |r| r.1);
    hi = hi.min(f64::max(far(sig), far(-sig)));
    if lo >= hi {
        return NEVER;
    }
    let c = [
        c0,
        c1,
        vx * vx + vz * vz + 2.0 * dz * q,
        2.0 * vz * q,
        q * q,
    ];
    let dc = [c[1], 2.0 * c[2], 3.0 * c[3], 4.0 * c[4]];
    let mut roots = [0.0; 4];
    let nr = poly_roots_into(&c, lo, hi, &mut roots);
    let slope = |t: f64| peval(&dc, t);
    if c0 <= 0.0 {
        // Touching and (for now) opening, but the relative acceleration may turn the
        // motion around before they part: then they meet when the approach begins, i.e.
        // at the first maximum of f reached while f ≤ 0.
        let parted = roots[..nr]
            .iter()
            .cloned()
            .find(|&t| slope(t) > 0.0)
            .unwrap_or(NEVER);
        let mut crit = [0.0; 4];
        let ncr = poly_roots_into(&dc, lo, hi, &mut crit);
        let turn = crit[..ncr]
            .iter()
            .cloned()
            .find(|&t| peval(&[dc[1], 2.0 * dc[2], 3.0 * dc[3]], t) < 0.0)
            .unwrap_or(NEVER);
        if turn < parted {
            return turn;
        }
    }
    // A closing crossing: f goes from + to −.
    roots[..nr]
        .iter()
        .cloned()
        .find(|&t| slope(t) < 0.0)
        .unwrap_or(NEVER)
}

/// First time in [0, tmax) at which a disk in free flight (gap to a sine floor
/// g(t) = h0 + w0 t − (g/2) t² − A sin(ω(t0+t)) + A sin(ωt0)) closes. Conservative
/// advancement with the bound |g''| ≤ g + Aω²: each step goes to the root of a lower
/// bound of the gap, so no contact is ever skipped; a step count limit returns a
/// re-check time instead (flagged by `true`) so a grazing approach cannot hang the run.
#[allow(clippy::too_many_arguments)]
pub fn sine_floor_time(
    z: f64,
    vz: f64,
    grav: f64,
    radius: f64,
    amp: f64,
    omega: f64,
    t0: f64,
    tmax: f64,
) -> (f64, bool) {
    let m = grav + amp * omega * omega;
    let mut tau = 0.0;
    for _ in 0..64 {
        let t = t0 + tau;
        let (s, c) = (omega * t).sin_cos();
        let gap = z + vz * tau - 0.5 * grav * tau * tau - radius - amp * s;
        let rate = vz - grav * tau - amp * omega * c;
        if gap <= 1e-13 * (1.0 + radius) {
            if rate < 0.0 {
                return (tau, false);
            }
            // Touching and opening: step past with the lower bound from a zero gap.
            if rate > 0.0 && m > 0.0 {
                let step = 2.0 * rate / m;
                tau += step.max(1e-12);
                if tau >= tmax {
                    return (NEVER, false);
                }
                continue;
            }
        }
        // Lower bound: gap + rate s − (m/2) s² ≥ 0 until its positive root.
        let step = gap_time(gap.max(0.0), rate, 0.5 * m);
        if !step.is_finite() {
            return (NEVER, false);
        }
        tau += step.max(1e-15);
        if tau >= tmax {
            return (NEVER, false);
        }
    }
    (tau, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_time_head_on() {
        // Disks 3 apart closing at speed 1, contact at distance 1 → t = 2.
        let t = pair_time(3.0, 0.0, -1.0, 0.0, 1.0);
        assert!((t - 2.0).abs() < 1e-15);
        assert_eq!(pair_time(3.0, 0.0, 1.0, 0.0, 1.0), NEVER);
        // Overlapping and approaching → now; overlapping and receding → never.
        assert_eq!(pair_time(0.9, 0.0, -1.0, 0.0, 1.0), 0.0);
        assert_eq!(pair_time(0.9, 0.0, 1.0, 0.0, 1.0), NEVER);
        // Miss.
        assert_eq!(pair_time(3.0, 2.0, -1.0, 0.0, 1.0), NEVER);
    }

    #[test]
    fn pair_time_forms_agree_bitwise() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let edge = [0.0, -0.0, 1.0, -1.0, f64::INFINITY, f64::NAN];
        for k in 0..200_000 {
            let mut v: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-2.0..2.0));
            if k % 7 == 0 {
                v[k % 4] = edge[(k / 7) % edge.len()];
            }
            let s2 = if k % 11 == 0 {
                0.0
            } else {
                rng.gen_range(0.1..2.0)
            };
            let (t0, t1) = (
                pair_time(v[0], v[1], v[2], v[3], s2),
                pair_time_branchy(v[0], v[1], v[2], v[3], s2),
            );
            assert!(t0.to_bits() == t1.to_bits(), "{v:?} {s2}: {t0} vs {t1}");
            // Offered to an empty `Earliest`, the same time (non-finite input: never,
            // where the reference may give NaN).
            let mut e = Earliest::never();
            e.offer_pair(v[0], v[1], v[2], v[3], s2, 7);
            if v.iter().all(|x| x.is_finite()) {
                assert!(
                    e.time().to_bits() == t1.to_bits(),
                    "{v:?} {s2}: {} vs {t1}",
                    e.time()
                );
                assert_eq!(e.who == 7, t1 < NEVER, "{v:?}");
            } else {
                assert!(
                    e.time() == NEVER || e.time().to_bits() == t1.to_bits(),
                    "{v:?}"
                );
            }
        }
    }

    #[test]
    fn earliest_keeps_the_minimum_of_a_scan() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for _ in 0..20_000 {
            let mut e = Earliest::at(rng.gen_range(0.0..3.0), 99);
            let mut want = (e.time(), 99);
            for j in 0..rng.gen_range(0..12) {
                let v: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-3.0..3.0));
                e.offer_pair(v[0], v[1], v[2], v[3], 1.0, j);
                let t = pair_time_branchy(v[0], v[1], v[2], v[3], 1.0);
                if t < want.0 {
                    want = (t, j);
                }
            }
            assert!(
                e.time().to_bits() == want.0.to_bits(),
                "{} vs {}",
                e.time(),
                want.0
            );
            assert_eq!(e.who, want.1);
        }
    }

    #[test]
    fn gap_time_ballistic() {
        // Dropped from gap 1 under g=2 (k=1): t = 1.
        assert!((gap_time(1.0, 0.0, 1.0) - 1.0).abs() < 1e-15);
        // Thrown up at w=2 from gap 0 with k=1: returns at t=2.
        assert!((gap_time(0.0, 2.0, 1.0) - 2.0).abs() < 1e-15);
        // Wall pulling away faster than gravity, disk moving up: never.
        assert_eq!(gap_time(0.1, 0.5, -1.0), NEVER);
        assert_eq!(gap_time(-1e-15, -1.0, 1.0), 0.0);
    }

    /// Residual of h + vz t − g t²/2 = 0 against the size of its terms, in ulps.
    fn fall_residual(h: f64, vz: f64, g: f64, t: f64) -> f64 {
        let terms = [h, vz * t, -0.5 * g * t * t];
        let scale = terms.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        terms.iter().sum::<f64>().abs() / (scale * f64::EPSILON)
    }

    #[test]
    fn fall_time_keeps_its_digits_where_the_textbook_root_cancels() {
        // A disk 1 above the level falling at 1 under g = 1e-20: t = 1 − 5e-21 ≈ 1. The
        // textbook (vz + √(vz² + 2gh))/g, used before, gives exactly 0 (√ rounds to |vz|):
        // no digit left, and the disk never crossed into the cell below.
        let (h, vz, g): (f64, f64, f64) = (1.0, -1.0, 1e-20);
        let naive = (vz + (vz * vz + 2.0 * g * h).sqrt()) / g;
        assert_eq!(naive, 0.0);
        assert!((fall_time(h, vz, g) - 1.0).abs() < 1e-15);
        // Milder: g = 1e-8 leaves the textbook form about 8 digits; the stable one all.
        let (h, vz, g): (f64, f64, f64) = (0.7, -1.3, 1e-8);
        let naive = (vz + (vz * vz + 2.0 * g * h).sqrt()) / g;
        let t = fall_time(h, vz, g);
        assert!(fall_residual(h, vz, g, t) < 4.0, "{t}");
        assert!(fall_residual(h, vz, g, naive) > 1e6, "{naive}");
        // Across scales, falling and rising: the residual stays at round-off.
        for g in [1e-30, 1e-18, 1e-6, 1.0, 1e6] {
            for v in [1e-12, 1e-6, 1.0, 1e6] {
                for (h, vz) in [(0.5, -v), (0.5, v), (1e-9, -v), (2.0, 0.0)] {
                    let t = fall_time(h, vz, g);
                    assert!(t > 0.0 && t.is_finite(), "g {g} h {h} vz {vz}: {t}");
                    let r = fall_residual(h, vz, g, t);
                    assert!(r < 8.0, "g {g} h {h} vz {vz}: t {t}, residual {r} ulp");
                }
            }
        }
        // Thrown up from the level: back after 2 vz / g.
        assert!((fall_time(0.0, 1.0, 2.0) - 1.0).abs() < 1e-15);
        // At or a hair below the level and not rising: now.
        assert_eq!(fall_time(0.0, -1.0, 1.0), 0.0);
        assert_eq!(fall_time(-1e-15, -1.0, 1.0), 0.0);
        assert_eq!(fall_time(-1e-15, 0.0, 1.0), 0.0);
    }

    #[test]
    fn quadratic_roots_keep_their_digits() {
        // t² + 1e10 t + 1 = 0: roots −1e10 and −1e-10. The textbook (−b + √(b² − 4ac))/2a
        // gives exactly 0 for the small one (b² − 4 rounds to b²); the stable form, c/q.
        let (a, b, c): (f64, f64, f64) = (1.0, 1e10, 1.0);
        assert_eq!((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a), 0.0);
        let (r0, r1) = quadratic_roots(a, b, c).unwrap();
        assert!(
            (r0 + 1e10).abs() < 1e-5 && (r1 + 1e-10).abs() < 1e-25,
            "{r0} {r1}"
        );
        // Negative b, and a tiny leading coefficient (the linear limit t = −c/b).
        let (r0, r1) = quadratic_roots(1e-20, -1.0, 3.0).unwrap();
        assert!(
            (r0 - 3.0).abs() < 1e-15 && (r1 - 1e20).abs() < 1e5,
            "{r0} {r1}"
        );
        assert_eq!(quadratic_roots(1.0, 0.0, 1.0), None);
        assert_eq!(quadratic_roots(1.0, 0.0, 0.0), Some((0.0, 0.0)));
        assert_eq!(quadratic_roots(1.0, -3.0, 2.0), Some((1.0, 2.0)));
        assert_eq!(quadratic_roots(-1.0, 3.0, -2.0), Some((1.0, 2.0)));
        assert_eq!(quadratic_roots(1.0, f64::NAN, 1.0), None);
    }

    #[test]
    fn accel_pair_window_survives_weak_gravity_and_slow_disks() {
        // j 2 below i, rising at 1 towards it, relative acceleration 2q = 2e-20: contact
        // at t ≈ 1. The textbook root of the |Δz| window's end cancelled to 0, so the
        // window was empty and the contact lost.
        let t = pair_time_accel(0.0, -2.0, 0.0, 1.0, 1e-20, 1.0, NEVER);
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        // Rising at 1e-13 under 2q = 2e-40: contact at t ≈ 1e13, beyond the fixed 1e12
        // horizon that once capped an unbounded search.
        let t = pair_time_accel(0.0, -2.0, 0.0, 1e-13, 1e-40, 1.0, NEVER);
        assert!((t / 1e13 - 1.0).abs() < 1e-9, "{t}");
    }

    #[test]
    fn quartic_roots() {
        // (t-1)(t-2)(t-3)(t-4)
        let c = [24.0, -50.0, 35.0, -10.0, 1.0];
        let r = poly_roots(&c, 0.0, 10.0);
        assert_eq!(r.len(), 4);
        for (k, x) in r.iter().enumerate() {
            assert!((x - (k + 1) as f64).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn accel_pair_matches_linear_limit() {
        let t0 = pair_time(3.0, 0.5, -1.0, 0.0, 1.0);
        let t1 = pair_time_accel(3.0, 0.5, -1.0, 0.0, 1e-12, 1.0, 100.0);
        assert!((t0 - t1).abs() < 1e-9, "{t0} {t1}");
        // Falling disk onto a resting one directly below: dz = -2 (j below i is d = r_j - r_i),
        // relative acceleration: j at rest, i falls with g=2 → d_z(t) = -2 + t² (q = 1).
        let t = pair_time_accel(0.0, -2.0, 0.0, 0.0, 1.0, 1.0, 100.0);
        assert!((t - 1.0).abs() < 1e-12, "{t}");
    }

    #[test]
    fn sine_floor_drop() {
        // Amplitude 0 reduces to a ballistic drop: gap 1, g = 2 → t = 1.
        let (t, recheck) = sine_floor_time(1.5, 0.0, 2.0, 0.5, 0.0, 10.0, 0.3, 100.0);
        assert!(!recheck);
        assert!((t - 1.0).abs() < 1e-9, "{t}");
        // With a real amplitude the contact must be a true root of the gap.
        let (a, w, g, r, z, t0) = (0.01, 100.0, 0.15, 0.5, 1.0, 0.123);
        let (t, _) = sine_floor_time(z, -1.0, g, r, a, w, t0, 100.0);
        let gap = z - t - 0.5 * g * t * t - r - a * (w * (t0 + t)).sin();
        assert!(gap.abs() < 1e-9, "gap {gap} at {t}");
        assert!(t > 0.4 && t < 0.52);
    }
}

#[cfg(test)]
mod brute {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Compare the quartic solver with a fine time march on random configurations.
    #[test]
    fn accel_pair_never_misses() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..3000 {
            let dx: f64 = rng.gen_range(-2.0..2.0);
            let dz: f64 = rng.gen_range(-2.0..2.0);
            let vx: f64 = rng.gen_range(-1.0..1.0);
            let vz: f64 = rng.gen_range(-1.0..1.0);
            let q: f64 = rng.gen_range(-0.2..0.2);
            let s2 = 1.0;
            if dx * dx + dz * dz <= s2 {
                continue;
            }
            let t = pair_time_accel(dx, dz, vx, vz, q, s2, 20.0);
            // March.
            let mut tb = NEVER;
            let h = 1e-4;
            for k in 0..200000 {
                let tt = k as f64 * h;
                let x = dx + vx * tt;
                let z = dz + vz * tt + q * tt * tt;
                if x * x + z * z < s2 {
                    tb = tt;
                    break;
                }
            }
            if tb.is_finite() {
                assert!(
                    t <= tb + 1e-9 && t > tb - 2e-4,
                    "case {case}: solver {t} march {tb} ({dx},{dz},{vx},{vz},{q})"
                );
            } else {
                assert!(
                    !t.is_finite() || t > 19.99 - 1e-3,
                    "case {case}: solver {t} but march none"
                );
            }
        }
    }
}
