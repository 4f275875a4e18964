//! Stationarity and autocorrelation of one run's time series: where the transient ends,
//! how correlated the rest is, and whether it drifts.
//!
//! - Integrated autocorrelation time τ_int = 1/2 + Σ_{k≥1} ρ(k) with Sokal's automatic
//!   window: sum up to the smallest M with M ≥ c·τ̂(M), c = 5 (Sokal, "Monte Carlo
//!   methods in statistical mechanics", 1996 lecture notes, §3; the same rule as emcee).
//!   Its error is τ·sqrt(2(2M + 1)/n) (ibid., Eq. 3.19). The statistical inefficiency is
//!   g = 2 τ_int (in samples): Var(mean) = g·Var(x)/n.
//! - Geyer's initial monotone sequence estimator (Geyer, Stat. Sci. 7, 473 (1992)) as an
//!   independent check that needs no window constant.
//! - Equilibration: the start t0 that maximises the effective number of samples
//!   N_eff = (n − t0)/g(t0) of the rest of the series (Chodera, JCTC 12, 1799 (2016)),
//!   evaluated on a coarse grid of candidates in the first half, which is what keeps the
//!   choice from jumping with the noise of g.
//! - Drift: the means of the first and second halves of the production part must agree
//!   within their τ-based errors; a transient longer than the window shows up here
//!   before any τ looks wrong.
//!
//! Autocovariances come from an FFT, so every lag costs O(n log n) in all. Series longer
//! than [`MAX_POINTS`] (memory bound) are first reduced to batch means of consecutive
//! samples: τ of the batch series times the batch length is τ of the series whenever τ
//! exceeds a batch, and an upper bound (≤ batch/2) otherwise, so errors can only grow.

use super::{mean, z_score, Estimate};
use serde::{Deserialize, Serialize};

/// Series longer than this are analysed as batch means (see the module doc).
pub const MAX_POINTS: usize = 1 << 21;
/// Sokal's window constant c.
pub const SOKAL_C: f64 = 5.0;
/// Candidate starts t0 on the grid k·n/(2·CANDIDATES), k = 0 … CANDIDATES − 1.
pub const CANDIDATES: usize = 20;
/// |z| of the half–half drift test beyond which a series is called not stationary.
pub const DRIFT_Z: f64 = 3.0;
/// A production window shorter than this many τ gives a τ (and an error) that is only a
/// lower bound (the rule of thumb of Sokal 1996 and of the project's notes).
pub const MIN_SPAN_TAUS: f64 = 50.0;

/// Integrated autocorrelation time of a series, in samples.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Autocorr {
    /// τ_int = 1/2 + Σ ρ(k) (1/2 for uncorrelated samples).
    pub tau: f64,
    /// Its statistical error, τ·sqrt(2(2M + 1)/n).
    pub tau_err: f64,
    /// The window M where the sum stopped.
    pub window: usize,
    /// Whether the window condition M ≥ c·τ was met before the lags ran out (n/4);
    /// otherwise τ is a lower bound.
    pub converged: bool,
}

impl Autocorr {
    /// Statistical inefficiency g = 2 τ_int ≥ 1.
    pub fn g(&self) -> f64 {
        (2.0 * self.tau).max(1.0)
    }
}

/// The bit-reversal permutation the transforms start with (the reference's; the fast
/// one reads it from a table, [`bit_reverse_real`]).
#[cfg(test)]
fn bit_reverse(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
}

/// [`bit_reverse`] of `re` alone, by a table of the swaps (i, j), i < j, made once per
/// length: the same permutation without the carry loop per index (a third of the
/// FFTs' instructions). `im` is +0.0 everywhere when both callers transform, so
/// permuting it would change nothing.
fn bit_reverse_real(re: &mut [f64]) {
    let n = re.len();
    SWAPS.with(|t| {
        let mut t = t.borrow_mut();
        let (len_of, swaps) = &mut *t;
        if *len_of != n {
            swaps.clear();
            let mut j = 0;
            for i in 1..n {
                let mut bit = n >> 1;
                while j & bit != 0 {
                    j ^= bit;
                    bit >>= 1;
                }
                j |= bit;
                if i < j {
                    swaps.push((i as u32, j as u32));
                }
            }
            *len_of = n;
        }
        let p = re.as_mut_ptr();
        for &(i, j) in swaps.iter() {
            debug_assert!(i < j && (j as usize) < n);
            // SAFETY: the table was made for this length: i < j < n.
            unsafe { std::ptr::swap(p.add(i as usize), p.add(j as usize)) };
        }
    });
}

thread_local! {
    /// The bit-reversal swaps of the last transform length: (length, pairs).
    static SWAPS: std::cell::RefCell<(usize, Vec<(u32, u32)>)> =
        const { std::cell::RefCell::new((0, Vec::new())) };
}

/// In-place iterative radix-2 FFT of (re, im); `inverse` uses the conjugate roots and
/// does not normalise. The length must be a power of two, and `im` +0.0 everywhere on
/// entry (see [`bit_reverse_real`]). Only the first `keep` outputs are needed: a
/// butterfly k of a stage feeds positions k and k + half of its block in every later
/// stage, so stages stop at k < keep and the outputs kept are computed by the same
/// operations as in the full transform.
fn fft(re: &mut [f64], im: &mut [f64], inverse: bool, keep: usize) {
    let n = re.len();
    debug_assert!(im.iter().all(|v| v.to_bits() == 0));
    bit_reverse_real(re);
    // Each stage's twiddles, made by the same recurrence every block of the stage would
    // run (so the values, and the transform, are bit for bit those of the recurrence in
    // the loop), then read from the table: 40 % fewer flops per butterfly. Real and
    // imaginary parts in separate tables and the butterflies written over slices, so
    // the compiler runs them in SIMD lanes (the same operations per lane: Rust never
    // fuses a multiply and an add unasked). The tables of the last length are kept
    // per thread: a stationarity analysis transforms 20 series of one length twice.
    TWIDDLES.with(|t| {
        let mut t = t.borrow_mut();
        let (len_of, twr, twi) = &mut t[inverse as usize];
        if *len_of != n {
            twiddles(n, inverse, twr, twi);
            *len_of = n;
        }
        let mut len = 2;
        while len <= n {
            let half = len / 2;
            // Stage `half`'s table starts at half − 1 (1 + 2 + … + half/2 before it).
            let (twr, twi) = (&twr[half - 1..len - 1], &twi[half - 1..len - 1]);
            let m = half.min(keep.max(1));
            if half == 1 {
                // The first stage alone, without the per-block slicing (same operations).
                let (cr, ci) = (twr[0], twi[0]);
                for (rc, ic) in re.chunks_exact_mut(2).zip(im.chunks_exact_mut(2)) {
                    let tr = rc[1] * cr - ic[1] * ci;
                    let ti = rc[1] * ci + ic[1] * cr;
                    rc[1] = rc[0] - tr;
                    ic[1] = ic[0] - ti;
                    rc[0] += tr;
                    ic[0] += ti;
                }
            } else {
                for (rc, ic) in re.chunks_exact_mut(len).zip(im.chunks_exact_mut(len)) {
                    let (ra, rb) = rc.split_at_mut(half);
                    let (ia, ib) = ic.split_at_mut(half);
                    butterflies(
                        &mut ra[..m],
                        &mut rb[..m],
                        &mut ia[..m],
                        &mut ib[..m],
                        &twr[..m],
                        &twi[..m],
                    );
                }
            }
            len <<= 1;
        }
    });
}

thread_local! {
    /// Twiddle tables of every stage of the last transform length, forward and inverse:
    /// (length, real parts, imaginary parts).
    static TWIDDLES: std::cell::RefCell<[(usize, Vec<f64>, Vec<f64>); 2]> =
        const { std::cell::RefCell::new([(0, Vec::new(), Vec::new()), (0, Vec::new(), Vec::new())]) };
}

/// Twiddles of every stage of a length-`n` transform, stage `half` at `half − 1 ..
/// 2·half − 1`: w_k = w^k by the recurrence c ← c·w from c = 1.
fn twiddles(n: usize, inverse: bool, twr: &mut Vec<f64>, twi: &mut Vec<f64>) {
    let sign = if inverse { 1.0 } else { -1.0 };
    twr.clear();
    twi.clear();
    let mut len = 2;
    while len <= n {
        let half = len / 2;
        let ang = sign * 2.0 * std::f64::consts::PI / len as f64;
        let (wr, wi) = (ang.cos(), ang.sin());
        let (mut cr, mut ci) = (1.0f64, 0.0f64);
        for _ in 0..half {
            twr.push(cr);
            twi.push(ci);
            let nr = cr * wr - ci * wi;
            ci = cr * wi + ci * wr;
            cr = nr;
        }
        len <<= 1;
    }
}

/// One block's butterflies: (a, b) ← (a + w·b, a − w·b), w = (cr, ci).
#[inline(always)]
fn butterflies(
    ra: &mut [f64],
    rb: &mut [f64],
    ia: &mut [f64],
    ib: &mut [f64],
    twr: &[f64],
    twi: &[f64],
) {
    let k = ra.len();
    let (rb, ia, ib, twr, twi) = (
        &mut rb[..k],
        &mut ia[..k],
        &mut ib[..k],
        &twr[..k],
        &twi[..k],
    );
    for k in 0..k {
        let (cr, ci) = (twr[k], twi[k]);
        let tr = rb[k] * cr - ib[k] * ci;
        let ti = rb[k] * ci + ib[k] * cr;
        rb[k] = ra[k] - tr;
        ib[k] = ia[k] - ti;
        ra[k] += tr;
        ia[k] += ti;
    }
}

/// The transform as it was before the speed-ups (issue 19): the reference of the
/// bit-identity tests.
#[cfg(test)]
fn fft_reference(re: &mut [f64], im: &mut [f64], inverse: bool) {
    let n = re.len();
    bit_reverse(re, im);
    let sign = if inverse { 1.0 } else { -1.0 };
    // Each stage's twiddles, made once by the same recurrence every block of the stage
    // would run (so the values, and the transform, are bit for bit those of the
    // recurrence in the loop), then read from the table: 40 % fewer flops per butterfly.
    let mut tw: Vec<(f64, f64)> = Vec::with_capacity(n / 2);
    let mut len = 2;
    while len <= n {
        let half = len / 2;
        let ang = sign * 2.0 * std::f64::consts::PI / len as f64;
        let (wr, wi) = (ang.cos(), ang.sin());
        tw.clear();
        let (mut cr, mut ci) = (1.0f64, 0.0f64);
        for _ in 0..half {
            tw.push((cr, ci));
            let nr = cr * wr - ci * wi;
            ci = cr * wi + ci * wr;
            cr = nr;
        }
        for (rc, ic) in re.chunks_exact_mut(len).zip(im.chunks_exact_mut(len)) {
            let (ra, rb) = rc.split_at_mut(half);
            let (ia, ib) = ic.split_at_mut(half);
            for k in 0..half {
                let (cr, ci) = tw[k];
                let tr = rb[k] * cr - ib[k] * ci;
                let ti = rb[k] * ci + ib[k] * cr;
                rb[k] = ra[k] - tr;
                ib[k] = ia[k] - ti;
                ra[k] += tr;
                ia[k] += ti;
            }
        }
        len <<= 1;
    }
}

/// Autocovariances C(0..=max_lag) (biased, 1/n normalisation, as Sokal recommends), by
/// FFT of the zero-padded series (Wiener–Khinchin): O(n log n) for every lag at once.
fn autocov(x: &[f64], max_lag: usize) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let m = mean(x);
    let size = (2 * n).next_power_of_two();
    let mut re = vec![0.0; size];
    let mut im = vec![0.0; size];
    for (r, v) in re.iter_mut().zip(x) {
        *r = v - m;
    }
    let keep = max_lag.min(n - 1) + 1;
    #[cfg(test)]
    let reference = REFERENCE.with(|r| r.get());
    #[cfg(not(test))]
    let reference = false;
    if reference {
        #[cfg(test)]
        fft_reference(&mut re, &mut im, false);
    } else {
        fft(&mut re, &mut im, false, size);
    }
    for (r, i) in re.iter_mut().zip(im.iter_mut()) {
        *r = *r * *r + *i * *i;
        *i = 0.0;
    }
    if reference {
        #[cfg(test)]
        fft_reference(&mut re, &mut im, true);
    } else {
        fft(&mut re, &mut im, true, keep);
    }
    let norm = (size * n) as f64;
    re.truncate(keep);
    re.iter().map(|c| c / norm).collect()
}

#[cfg(test)]
thread_local! {
    /// Transform by [`fft_reference`] (the before of the bit-identity tests).
    pub(crate) static REFERENCE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Batch means of `b` consecutive samples (a short last batch is dropped).
fn batches(x: &[f64], b: usize) -> Vec<f64> {
    if b <= 1 {
        return x.to_vec();
    }
    x.chunks_exact(b).map(mean).collect()
}

/// Batch length that brings `n` samples down to at most [`MAX_POINTS`].
fn batch_len(n: usize) -> usize {
    n.div_ceil(MAX_POINTS).max(1)
}

/// τ_int of `x` in units of its own samples (no batching), Sokal's window.
fn sokal_raw(x: &[f64]) -> Autocorr {
    let n = x.len();
    if n < 4 {
        return Autocorr {
            tau: 0.5,
            tau_err: f64::INFINITY,
            window: 0,
            converged: false,
        };
    }
    let max_lag = n / 4;
    let c = autocov(x, max_lag);
    let c0 = c[0];
    if !(c0 > 0.0) {
        // A constant series: no fluctuation, no correlation to measure.
        return Autocorr {
            tau: 0.5,
            tau_err: 0.0,
            window: 0,
            converged: true,
        };
    }
    let mut tau = 0.5;
    let mut window = c.len() - 1;
    let mut converged = false;
    for (m, ck) in c.iter().enumerate().skip(1) {
        tau += ck / c0;
        if m as f64 >= SOKAL_C * tau {
            window = m;
            converged = true;
            break;
        }
    }
    let tau = tau.max(0.5);
    Autocorr {
        tau,
        tau_err: tau * (2.0 * (2 * window + 1) as f64 / n as f64).sqrt(),
        window,
        converged,
    }
}

/// τ_int of a series in samples (Sokal's automatic window), batching long series.
pub fn integrated_autocorr(x: &[f64]) -> Autocorr {
    let b = batch_len(x.len());
    let a = sokal_raw(&batches(x, b));
    let bf = b as f64;
    Autocorr {
        // A batch mean series with τ_b has τ ≈ b·τ_b; uncorrelated batches (τ_b = 1/2)
        // bound τ by b/2 from above.
        tau: if b > 1 { a.tau * bf } else { a.tau },
        tau_err: a.tau_err * bf,
        window: a.window * b,
        converged: a.converged,
    }
}

/// Geyer's initial monotone sequence estimate of τ_int (samples): pairs
/// Γ_k = C(2k) + C(2k+1) summed while positive, each capped by its predecessor.
pub fn geyer_ims(x: &[f64]) -> f64 {
    let b = batch_len(x.len());
    let y = batches(x, b);
    let n = y.len();
    if n < 4 {
        return 0.5 * b as f64;
    }
    let c = autocov(&y, n / 2);
    if !(c[0] > 0.0) {
        return 0.5;
    }
    let mut sum = 0.0;
    let mut prev = f64::INFINITY;
    let mut k = 0;
    while 2 * k + 1 < c.len() {
        let g = (c[2 * k] + c[2 * k + 1]).min(prev);
        if g <= 0.0 {
            break;
        }
        sum += g;
        prev = g;
        k += 1;
    }
    // Σ Γ_k = C(0) + 2 Σ_{k≥1} C(k) (truncated), so τ = Σ Γ / C(0) − 1/2.
    ((sum / c[0]) - 0.5).max(0.5) * b as f64
}

/// The stationarity record of one scalar's series, as `summary.json` carries it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stationarity {
    /// Simulated time where the stationary (production) part starts.
    pub t0: f64,
    /// Samples before t0.
    pub discarded: usize,
    /// Statistical inefficiency of the production part, in samples (g = 2 τ_int).
    pub g: f64,
    /// Effective number of independent samples after t0, (n − t0)/g.
    pub n_eff: f64,
    /// Integrated autocorrelation time of the production part, in time units, and its
    /// error.
    pub tau: f64,
    pub tau_err: f64,
    /// Mean of the production part and its τ-based standard error sqrt(g·Var/n).
    pub mean: f64,
    pub stderr: f64,
    /// Second half minus first half of the production part, in units of its error.
    pub drift_z: f64,
    /// The drift test passes (|drift_z| ≤ [`DRIFT_Z`]).
    pub stationary: bool,
    /// The production span is at least [`MIN_SPAN_TAUS`] τ and the window converged;
    /// otherwise τ and every error built on it are lower bounds.
    pub long_enough: bool,
    /// Length of the production part in time units.
    pub span: f64,
}

/// τ-based standard error of the mean of `x` with inefficiency `g`.
fn tau_stderr(x: &[f64], g: f64) -> f64 {
    let n = x.len();
    if n < 2 {
        return f64::INFINITY;
    }
    let m = mean(x);
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64;
    (g * var / n as f64).sqrt()
}

/// Half–half drift z of `x` with inefficiency `g` (0 for a series too short to split).
pub fn drift_z(x: &[f64], g: f64) -> f64 {
    let h = x.len() / 2;
    if h < 2 {
        return 0.0;
    }
    let (a, b) = (&x[..h], &x[x.len() - h..]);
    let half = |y: &[f64]| Estimate::new(mean(y), tau_stderr(y, g));
    z_score(half(b), half(a))
}

/// Stationarity analysis of a series sampled every `dt` from time `t_start` (the time
/// of `x[0]`): equilibration by maximum N_eff, τ and the error of the production part,
/// the drift test.
pub fn stationarity(x: &[f64], t_start: f64, dt: f64) -> Stationarity {
    stationarity_and_whole(x, t_start, dt).0
}

/// [`stationarity`] and [`whole_series_stderr`] of the same series, sharing the
/// whole-series τ (the first candidate start) instead of computing it twice.
pub fn stationarity_and_whole(x: &[f64], t_start: f64, dt: f64) -> (Stationarity, f64) {
    let n = x.len();
    let whole = integrated_autocorr(x);
    let whole_stderr = tau_stderr(x, whole.g());
    let mut best = (0usize, whole);
    if n >= 2 * CANDIDATES {
        let mut best_neff = (n as f64) / best.1.g();
        for k in 1..CANDIDATES {
            let t0 = k * n / (2 * CANDIDATES);
            let a = integrated_autocorr(&x[t0..]);
            let neff = (n - t0) as f64 / a.g();
            // Strictly better only: ties keep the earlier start (more data).
            if neff > best_neff * (1.0 + 1e-9) {
                best_neff = neff;
                best = (t0, a);
            }
        }
    }
    let (t0, a) = best;
    let prod = &x[t0..];
    let g = a.g();
    let span = prod.len() as f64 * dt;
    let tau = a.tau * dt;
    let dz = drift_z(prod, g);
    let st = Stationarity {
        t0: t_start + t0 as f64 * dt,
        discarded: t0,
        g,
        n_eff: prod.len() as f64 / g,
        tau,
        tau_err: a.tau_err * dt,
        mean: mean(prod),
        stderr: tau_stderr(prod, g),
        drift_z: dz,
        stationary: dz.abs() <= DRIFT_Z,
        long_enough: a.converged && span >= MIN_SPAN_TAUS * tau,
        span,
    };
    (st, whole_stderr)
}

/// τ-based standard error of the mean of the whole series `x` (no truncation): the
/// error a fixed sampling window carries whatever its transient.
pub fn whole_series_stderr(x: &[f64]) -> f64 {
    tau_stderr(x, integrated_autocorr(x).g())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observe::testutil::gauss;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn ar1(n: usize, phi: f64, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Start in the stationary distribution, so the series has no transient.
        let mut x = gauss(&mut rng) / (1.0 - phi * phi).sqrt();
        (0..n)
            .map(|_| {
                x = phi * x + gauss(&mut rng);
                x
            })
            .collect()
    }

    /// Issue 19: the pruned, SIMD-friendly transform gives the autocovariances of the
    /// plain one bit for bit, at every length (so every padded size and every number of
    /// lags kept).
    #[test]
    fn autocov_matches_the_plain_transform_bit_for_bit() {
        let x = ar1(5000, 0.9, 7);
        for n in (1..300).chain([511, 512, 513, 1000, 2047, 2100, 4000, 5000]) {
            for lag in [0, 1, n / 4, n / 2, n] {
                let fast = autocov(&x[..n], lag);
                REFERENCE.with(|r| r.set(true));
                let slow = autocov(&x[..n], lag);
                REFERENCE.with(|r| r.set(false));
                let bits = |v: &[f64]| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fast), bits(&slow), "n = {n}, max lag = {lag}");
            }
        }
    }

    /// AR(1): ρ(k) = φ^k, so τ_int = (1 + φ)/(2(1 − φ)) exactly.
    #[test]
    fn ar1_tau_is_recovered_within_its_own_error() {
        for (phi, n) in [(0.0, 20_000), (0.5, 20_000), (0.9, 50_000), (0.98, 200_000)] {
            let exact = (1.0 + phi) / (2.0 * (1.0 - phi));
            let mut hits = 0;
            for seed in 0..8 {
                let x = ar1(n, phi, 100 + seed);
                let a = integrated_autocorr(&x);
                let rel = (a.tau / exact - 1.0).abs();
                // Stated tolerance: 15 % on every seed, and within 2 of its own errors
                // on most (Sokal's window truncates a little of the tail: biased low).
                assert!(rel < 0.15, "φ = {phi}: τ = {} vs {exact}", a.tau);
                hits += ((a.tau - exact).abs() <= 2.0 * a.tau_err) as usize;
                let gy = geyer_ims(&x);
                assert!(
                    (gy / exact - 1.0).abs() < 0.2,
                    "Geyer φ = {phi}: {gy} vs {exact}"
                );
                assert!(a.converged);
            }
            assert!(hits >= 6, "φ = {phi}: τ within 2σ on {hits} of 8 seeds");
        }
    }

    #[test]
    fn stationary_ar1_keeps_its_start_and_passes_the_drift_test() {
        let phi = 0.9;
        let mut false_alarms = 0;
        for seed in 0..40 {
            let x = ar1(20_000, phi, seed);
            let s = stationarity(&x, 0.0, 0.5);
            assert!(
                s.discarded <= 20_000 / 4,
                "seed {seed}: no transient, but t0 = {}",
                s.t0
            );
            false_alarms += (!s.stationary) as usize;
            assert!(s.long_enough);
            // The τ-based error matches the exact one: σ² g / n with σ² = 1/(1 − φ²).
            let exact = ((1.0 / (1.0 - phi * phi)) * (1.0 + phi)
                / (1.0 - phi)
                / (20_000 - s.discarded) as f64)
                .sqrt();
            assert!(
                (s.stderr / exact - 1.0).abs() < 0.25,
                "{} vs {exact}",
                s.stderr
            );
            // τ = 9.5 samples of 0.5 time units, within 3 of its own errors.
            assert!(
                (s.tau - 0.5 * 9.5).abs() < 3.0 * s.tau_err,
                "τ = {} ± {}",
                s.tau,
                s.tau_err
            );
        }
        // 3σ two-sided: 0.27 % nominal; allow 2 of 40 for the estimated g.
        assert!(false_alarms <= 2, "{false_alarms} of 40 drift alarms");
    }

    /// An exponential transient of amplitude 20σ and decay length L on top of AR(1):
    /// the bias exp(−t/L)·20σ falls below the production error after about
    /// L·ln(20σ/σ_mean) samples; detected t0 must lie between L and 8L.
    #[test]
    fn exponential_transient_is_cut_off() {
        let (n, l, phi) = (40_000usize, 1_000.0, 0.8);
        let sd = 1.0 / (1.0f64 - phi * phi).sqrt();
        for seed in 0..10 {
            let mut x = ar1(n, phi, 500 + seed);
            for (k, v) in x.iter_mut().enumerate() {
                *v += 20.0 * sd * (-(k as f64) / l).exp();
            }
            let s = stationarity(&x, 10.0, 1.0);
            assert!(
                s.discarded as f64 >= l && s.discarded as f64 <= 8.0 * l,
                "seed {seed}: t0 = {} samples for L = {l}",
                s.discarded
            );
            assert!((s.t0 - 10.0 - s.discarded as f64).abs() < 1e-9);
            assert!(s.stationary, "{s:?}");
            let exact_tau = (1.0 + phi) / (2.0 * (1.0 - phi));
            assert!((s.tau / exact_tau - 1.0).abs() < 0.2, "τ = {}", s.tau);
        }
    }

    #[test]
    fn a_transient_longer_than_the_window_fails_the_drift_test() {
        // Decay length 3× the series: no candidate start removes it.
        let (n, phi) = (5_000usize, 0.5);
        let mut flagged = 0;
        for seed in 0..10 {
            let mut x = ar1(n, phi, 900 + seed);
            for (k, v) in x.iter_mut().enumerate() {
                *v += 10.0 * (-(k as f64) / (3.0 * n as f64)).exp();
            }
            flagged += (!stationarity(&x, 0.0, 1.0).stationary) as usize;
        }
        assert!(flagged >= 9, "only {flagged} of 10 flagged");
    }

    #[test]
    fn short_series_are_flagged_too_short() {
        let x = ar1(400, 0.99, 3);
        let s = stationarity(&x, 0.0, 1.0);
        assert!(!s.long_enough, "{s:?}");
        assert!(s.stderr.is_finite());
    }

    #[test]
    fn degenerate_series_do_not_panic() {
        for x in [vec![], vec![1.0], vec![2.0; 3], vec![2.0; 1000]] {
            let s = stationarity(&x, 0.0, 1.0);
            assert!(s.g >= 1.0 && !s.tau.is_nan(), "{s:?}");
            let _ = geyer_ims(&x);
        }
        let s = stationarity(&[2.0; 1000], 0.0, 1.0);
        assert!(s.stationary && s.stderr == 0.0);
    }

    #[test]
    fn batching_keeps_tau() {
        // 5·10⁶ samples go through batches of 3: τ = 49.5 samples is still recovered.
        let phi = 0.98;
        let x = ar1(5_000_000, phi, 42);
        let a = integrated_autocorr(&x);
        assert!((a.tau / 49.5 - 1.0).abs() < 0.15, "{a:?}");
    }
}
