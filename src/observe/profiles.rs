//! Profiles and global observables of a run, with block-averaged errors.
//!
//! [`Observer`] takes frames one at a time (so no run is held in memory) and splits them
//! into `run.blocks` contiguous blocks. Per species and z-bin it accumulates counts and
//! velocity moments per block; [`Observer::finish`] turns them into density and
//! temperature profiles, centres of mass, the T ratio, Z ratio, δ (paper Eq. 1) and g(r),
//! each with a standard error from the spread of the block values (or a jackknife over
//! blocks for nonlinear quantities).

use super::binning::{Binning, Bins, MAX_BINS, NO_BIN};
use super::gr::{Gr, GrAccumulator};
use super::series::{self, Stationarity};
use super::stats::{self, Estimate, Plateau};
use super::Frame;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// Definition of the granular temperature used by every profile.
pub const TEMPERATURE_DEFINITION: &str = "T_i(z) = m_i <|v - u_i(z)|^2> / 2 (2D, k_B = 1), \
u_i(z) = mean velocity of species i in the bin over the whole run";

/// Sums over the disks of one species in one bin.
#[derive(Clone, Copy, Debug, Default)]
struct Acc {
    c: f64,
    sx: f64,
    sz: f64,
    s2: f64,
}

impl Acc {
    fn add(&mut self, o: &Acc) {
        self.c += o.c;
        self.sx += o.sx;
        self.sz += o.sz;
        self.s2 += o.s2;
    }
    /// Σ|v − u|² = Σv² − 2u·Σv + c u² (clamped: rounding may make it slightly negative).
    fn fluct(&self, ux: f64, uz: f64) -> f64 {
        (self.s2 - 2.0 * (ux * self.sx + uz * self.sz) + self.c * (ux * ux + uz * uz)).max(0.0)
    }
    fn mean_v(&self) -> (f64, f64) {
        if self.c > 0.0 {
            (self.sx / self.c, self.sz / self.c)
        } else {
            (0.0, 0.0)
        }
    }
    /// m <|v − u|²>/2 with u this bin's own mean velocity.
    fn temperature(&self, m: f64) -> f64 {
        let (ux, uz) = self.mean_v();
        if self.c > 0.0 {
            0.5 * m * self.fluct(ux, uz) / self.c
        } else {
            0.0
        }
    }
}

#[derive(Clone, Debug)]
struct Block {
    frames: usize,
    acc: Vec<Bins<Acc>>,
    com_sum: Vec<f64>,
    com_frames: Vec<f64>,
}

impl Block {
    fn new(ns: usize) -> Block {
        Block {
            frames: 0,
            acc: vec![Bins::default(); ns],
            com_sum: vec![0.0; ns],
            com_frames: vec![0.0; ns],
        }
    }
    fn merge(&mut self, o: Block) {
        self.frames += o.frames;
        for (a, b) in self.acc.iter_mut().zip(o.acc) {
            for (k, v) in b.iter() {
                if let Some(s) = a.slot(k) {
                    s.add(&v);
                }
            }
        }
        for i in 0..self.com_sum.len() {
            self.com_sum[i] += o.com_sum[i];
            self.com_frames[i] += o.com_frames[i];
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ObserveError {
    #[error("frame at t = {t}: `{field}` has {got} entries, `x` has {expected}")]
    FrameLength {
        t: f64,
        field: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("frame at t = {t}: disk {disk} has species {species}, the scene has {n_species}")]
    UnknownSpecies {
        t: f64,
        disk: usize,
        species: u8,
        n_species: usize,
    },
    #[error("frame at t = {t}: disk {disk} has a non-finite {field}")]
    NonFinite {
        t: f64,
        disk: usize,
        field: &'static str,
    },
}

/// Streaming accumulator of the observables of one run.
#[derive(Clone, Debug)]
pub struct Observer {
    names: Vec<String>,
    masses: Vec<f64>,
    lx: f64,
    interval: f64,
    binning: Binning,
    block_len: usize,
    n_blocks: usize,
    blocks: Vec<Block>,
    frames: usize,
    t_first: f64,
    t_last: f64,
    com_series: Vec<Vec<f64>>,
    /// Per-frame series for the stationarity analysis: each species' temperature
    /// (m/2 ⟨|v − v̄|²⟩ over the species in that frame), Z_1/Z_0 and δ from coarse bins.
    temp_series: Vec<Vec<f64>>,
    ratio_series: Vec<f64>,
    delta_series: Vec<f64>,
    coarse: Bins<[f64; 2]>,
    out_of_range: u64,
    gr: GrAccumulator,
    gr_every: usize,
    /// Per-frame scratch of `add_frame`, one row per possible species byte.
    frame_sums: Box<[[f64; 5]; 256]>,
    /// Per-frame scratch: each disk's fine bin ([`NO_BIN`] outside the bins' range) and
    /// coarse bin ([`SLOW_BIN`]: left to the plain formula), see `frame_bins`.
    fine: Vec<i32>,
    coarse_of: Vec<i32>,
    /// Accumulate by the plain loops instead (the before of the bit-identity tests).
    #[cfg(test)]
    pub(crate) reference: bool,
}

/// Coarse bins of the per-frame δ series, in bin widths: one frame's counts in fine bins
/// are mostly 0 or 1, which says little about the overlap of the two profiles.
const COARSE_BINS: f64 = 4.0;

/// A disk's coarse bin when the fine one does not give it (`frame_bins`).
const SLOW_BIN: i32 = i32::MIN;

/// The open-box loop of `Observer::frame_bins` in AVX2 lanes, four disks at a time, by
/// the same operations: q = (z − z0)/dz, ⌊q⌋ (round toward −∞), |⌊q⌋| > MAX_BINS,
/// the 1e-300 guard, then truncation to i32 (exact: |⌊q⌋| ≤ MAX_BINS where kept) and
/// the arithmetic shift. q is never NaN (finite heights, dz > 0), where the scalar cast
/// would give 0. Returns how many disks it did (a multiple of four).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
fn open_bins_avx2(z0: f64, dz: f64, zs: &[f64], fine: &mut [i32], coarse: &mut [i32]) -> usize {
    use std::arch::x86_64::*;
    let n4 = zs.len().min(fine.len()).min(coarse.len()) / 4 * 4;
    // SAFETY: AVX2 is enabled for the whole build (the cfg above); every load and store
    // touches elements k .. k + 4 ≤ n4 ≤ the length of its slice, unaligned forms.
    unsafe {
        let (vz0, vdz) = (_mm256_set1_pd(z0), _mm256_set1_pd(dz));
        let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
        let vmax = _mm256_set1_pd(MAX_BINS as f64);
        let tiny = _mm256_set1_pd(1e-300);
        let zero = _mm256_setzero_pd();
        let (none, slow) = (_mm_set1_epi32(NO_BIN), _mm_set1_epi32(SLOW_BIN));
        // The low 32 bits of each 64-bit lane mask, as four 32-bit lanes.
        let narrow = |m: __m256d| {
            let m = _mm256_castpd_ps(m);
            let (lo, hi) = (_mm256_castps256_ps128(m), _mm256_extractf128_ps::<1>(m));
            _mm_castps_si128(_mm_shuffle_ps::<0b10_00_10_00>(lo, hi))
        };
        let mut k = 0;
        while k < n4 {
            let z = _mm256_loadu_pd(zs.as_ptr().add(k));
            let q = _mm256_div_pd(_mm256_sub_pd(z, vz0), vdz);
            let b = _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(q);
            let out = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_and_pd(b, abs), vmax);
            let exact = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_EQ_OQ>(q, zero),
                _mm256_cmp_pd::<_CMP_GE_OQ>(_mm256_and_pd(q, abs), tiny),
            );
            let keep = narrow(_mm256_andnot_pd(out, exact));
            let fb = _mm_blendv_epi8(_mm256_cvttpd_epi32(b), none, narrow(out));
            let cb = _mm_blendv_epi8(slow, _mm_srai_epi32::<2>(fb), keep);
            _mm_storeu_si128(fine.as_mut_ptr().add(k) as *mut __m128i, fb);
            _mm_storeu_si128(coarse.as_mut_ptr().add(k) as *mut __m128i, cb);
            k += 4;
        }
    }
    n4
}

impl Observer {
    /// `expected_samples` sets the block length `expected_samples / run.blocks` (at least
    /// 1); frames past the last block's share go to the last block.
    pub fn new(scene: &Scene, expected_samples: usize) -> Observer {
        let ns = scene.species.len();
        let n_blocks = scene.run.blocks.max(1);
        Observer {
            names: scene.species.iter().map(|s| s.name.clone()).collect(),
            masses: scene.species.iter().map(|s| s.mass).collect(),
            lx: scene.width,
            interval: scene.run.interval,
            binning: Binning::new(scene),
            block_len: (expected_samples / n_blocks).max(1),
            n_blocks,
            blocks: Vec::new(),
            frames: 0,
            t_first: 0.0,
            t_last: 0.0,
            com_series: vec![Vec::new(); ns],
            temp_series: vec![Vec::new(); ns],
            ratio_series: Vec::new(),
            delta_series: Vec::new(),
            coarse: Bins::default(),
            out_of_range: 0,
            gr: GrAccumulator::new(scene),
            gr_every: scene.run.gr_every.max(1),
            frame_sums: Box::new([[0.0; 5]; 256]),
            fine: Vec::new(),
            coarse_of: Vec::new(),
            #[cfg(test)]
            reference: false,
        }
    }

    pub fn n_frames(&self) -> usize {
        self.frames
    }

    pub fn binning(&self) -> &Binning {
        &self.binning
    }

    fn validate(&self, f: &Frame) -> Result<(), ObserveError> {
        // Fast path for the frames that pass (all of them in a healthy run): one sweep
        // per field, no per-value error bookkeeping; the loop below names the culprit.
        // Folds without an early exit, so they run in SIMD lanes (90 M of a fig1b run's
        // instructions as `all`).
        let n = f.x.len();
        let ns = self.names.len();
        let finite = |v: &[f64]| v.iter().fold(true, |ok, x| ok & x.is_finite());
        let stored_ok = f.stored.is_empty() || f.stored.len() == n;
        if [f.species.len(), f.z.len(), f.vx.len(), f.vz.len()] == [n; 4]
            && stored_ok
            && finite(&f.stored)
            && f.species
                .iter()
                .fold(true, |ok, &s| ok & ((s as usize) < ns))
            && finite(&f.x)
            && finite(&f.z)
            && finite(&f.vx)
            && finite(&f.vz)
        {
            return Ok(());
        }
        for (field, got) in [
            ("species", f.species.len()),
            ("z", f.z.len()),
            ("vx", f.vx.len()),
            ("vz", f.vz.len()),
            ("stored", if stored_ok { n } else { f.stored.len() }),
        ] {
            if got != n {
                return Err(ObserveError::FrameLength {
                    t: f.t,
                    field,
                    expected: n,
                    got,
                });
            }
        }
        for k in 0..n {
            if f.species[k] as usize >= self.names.len() {
                return Err(ObserveError::UnknownSpecies {
                    t: f.t,
                    disk: k,
                    species: f.species[k],
                    n_species: self.names.len(),
                });
            }
            for (field, v) in [
                ("x", f.x[k]),
                ("z", f.z[k]),
                ("vx", f.vx[k]),
                ("vz", f.vz[k]),
                ("stored", f.stored.get(k).copied().unwrap_or(0.0)),
            ] {
                if !v.is_finite() {
                    return Err(ObserveError::NonFinite {
                        t: f.t,
                        disk: k,
                        field,
                    });
                }
            }
        }
        Ok(())
    }

    /// Add one snapshot. A malformed frame is refused whole (the observer is unchanged).
    pub fn add_frame(&mut self, f: &Frame) -> Result<(), ObserveError> {
        self.validate(f)?;
        #[cfg(test)]
        if self.reference {
            self.gr.reference = true;
            return self.add_frame_reference(f);
        }
        let ns = self.names.len();
        let bi = (self.frames / self.block_len).min(self.n_blocks - 1);
        while self.blocks.len() <= bi {
            self.blocks.push(Block::new(ns));
        }
        self.frame_bins(f);
        let block = &mut self.blocks[bi];
        block.frames += 1;
        // Per species: Σz, Σvx, Σvz, Σv², count (for Z_i and the frame's temperature),
        // indexed by the u8 species itself (no bounds check per disk).
        let sums = &mut self.frame_sums;
        sums[..ns].fill([0.0; 5]);
        self.coarse.clear_values();
        let coarse_dz = COARSE_BINS * self.binning.dz;
        let z0 = self.binning.z0;
        let two = ns >= 2;
        let n = f.len();
        let (spv, zv, vxv, vzv) = (&f.species[..n], &f.z[..n], &f.vx[..n], &f.vz[..n]);
        let (fine, coarse) = (&self.fine[..n], &self.coarse_of[..n]);
        // A DEM frame's contact energy counts as kinetic energy of its disk: v² gains
        // 2E/m (m the species' mass, as the temperature's ½ m v²). Loop-invariant test.
        let stored = &f.stored[..];
        let masses = &self.masses;
        // One pass in frame order: every sum receives its terms in the order the plain
        // loop gave them, so the values are the same to the bit.
        for k in 0..n {
            let (sp, z, vx, vz) = (spv[k], zv[k], vxv[k], vzv[k]);
            let s = sp as usize;
            let v2 = if stored.is_empty() {
                vx * vx + vz * vz
            } else {
                vx * vx + vz * vz + 2.0 * stored[k] / masses[s]
            };
            let t = &mut sums[sp as usize];
            t[0] += z;
            t[1] += vx;
            t[2] += vz;
            t[3] += v2;
            t[4] += 1.0;
            if s < 2 && two {
                let cb = match coarse[k] {
                    SLOW_BIN => {
                        let cb = ((z - z0) / coarse_dz).floor();
                        (cb.abs() <= MAX_BINS as f64).then(|| cb as i64)
                    }
                    c => Some(c as i64),
                };
                if let Some(c) = cb.and_then(|cb| self.coarse.slot(cb)) {
                    c[s] += 1.0;
                }
            }
            let b = fine[k];
            match (b != NO_BIN)
                .then_some(b as i64)
                .and_then(|b| block.acc[s].slot(b))
            {
                Some(a) => {
                    a.c += 1.0;
                    a.sx += vx;
                    a.sz += vz;
                    a.s2 += v2;
                }
                None => self.out_of_range += 1,
            }
        }
        for (s, &[zs, sx, sz, s2, c]) in sums[..ns].iter().enumerate() {
            if c > 0.0 {
                let zc = zs / c;
                self.com_series[s].push(zc);
                block.com_sum[s] += zc;
                block.com_frames[s] += 1.0;
                let fl = (s2 - (sx * sx + sz * sz) / c).max(0.0);
                self.temp_series[s].push(0.5 * self.masses[s] * fl / c);
            }
        }
        if two && sums[0][4] > 0.0 && sums[1][4] > 0.0 {
            let (za, zb) = (sums[0][0] / sums[0][4], sums[1][0] / sums[1][4]);
            self.push_pair_series(za, zb);
        }
        self.end_frame(f);
        Ok(())
    }

    /// Each disk's fine bin into `fine` and coarse bin into `coarse_of`, in a pass of
    /// its own (SIMD lanes, no branch). The bins are those of [`Binning::index`]. In an
    /// open box the fine bin's quotient q = (z − z0)/dz gives the coarse bin too:
    /// (z − z0)/(4 dz) is q/4 exactly (a power-of-two scaling commutes with rounding
    /// while q/4 is a normal number, hence the 1e-300 guard), and ⌊q/4⌋ = ⌊⌊q⌋/4⌋, an
    /// arithmetic shift of the fine bin; elsewhere [`SLOW_BIN`] leaves it to the plain
    /// formula. |bin| ≤ [`MAX_BINS`] fits an i32.
    fn frame_bins(&mut self, f: &Frame) {
        let n = f.len();
        // Every entry is written below: no need to clear them frame after frame.
        if self.fine.len() != n {
            self.fine.resize(n, 0);
            self.coarse_of.resize(n, SLOW_BIN);
        }
        let (fine, coarse) = (&mut self.fine[..n], &mut self.coarse_of[..n]);
        let zs = &f.z[..n];
        if self.binning.period.is_some() {
            let index = self.binning.indexer_finite();
            for ((o, c), &z) in fine.iter_mut().zip(coarse.iter_mut()).zip(zs) {
                *o = index(z).map_or(NO_BIN, |b| b as i32);
                *c = SLOW_BIN;
            }
            return;
        }
        let (z0, dz) = (self.binning.z0, self.binning.dz);
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        let done = open_bins_avx2(z0, dz, zs, fine, coarse);
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        let done = 0;
        for ((o, c), &z) in fine[done..]
            .iter_mut()
            .zip(&mut coarse[done..])
            .zip(&zs[done..])
        {
            let q = (z - z0) / dz;
            let b = q.floor();
            // As `indexer_finite`: out of range only when |b| > MAX_BINS.
            let out = b.abs() > MAX_BINS as f64;
            let fb = if out { NO_BIN } else { b as i32 };
            let exact = q == 0.0 || q.abs() >= 1e-300;
            *o = fb;
            *c = if !out && exact { fb >> 2 } else { SLOW_BIN };
        }
    }

    /// Z_B/Z_A and δ of the frame just binned (δ from the coarse bins, paper Eq. 1).
    fn push_pair_series(&mut self, za: f64, zb: f64) {
        self.ratio_series.push(zb / za);
        let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
        for (_, [a, b]) in self.coarse.iter() {
            ab += a * b;
            aa += a * a;
            bb += b * b;
        }
        self.delta_series.push(1.0 - ab / (aa * bb).sqrt());
    }

    /// g(r) on its schedule and the frame count and times, after every frame.
    fn end_frame(&mut self, f: &Frame) {
        if self.frames % self.gr_every == 0 {
            // The reference path bins the heights itself, as before issue 19.
            #[cfg(test)]
            let plain = self.reference;
            #[cfg(not(test))]
            let plain = false;
            if plain {
                self.gr.add_frame(f, &self.binning);
            } else {
                self.gr.add_frame_binned(f, &self.fine);
            }
        }
        if self.frames == 0 {
            self.t_first = f.t;
        }
        self.t_last = f.t;
        self.frames += 1;
    }

    /// The accumulation as it was before the speed-ups (issue 19), kept as the
    /// reference the bit-identity tests compare against.
    #[cfg(test)]
    fn add_frame_reference(&mut self, f: &Frame) -> Result<(), ObserveError> {
        let ns = self.names.len();
        let bi = (self.frames / self.block_len).min(self.n_blocks - 1);
        while self.blocks.len() <= bi {
            self.blocks.push(Block::new(ns));
        }
        let block = &mut self.blocks[bi];
        block.frames += 1;
        let mut zsum = vec![0.0; ns];
        let mut cnt = vec![0usize; ns];
        // Σvx, Σvz, Σv² per species for the frame's temperature.
        let mut vsum = vec![[0.0f64; 3]; ns];
        self.coarse.clear_values();
        let coarse_dz = COARSE_BINS * self.binning.dz;
        for k in 0..f.len() {
            let s = f.species[k] as usize;
            zsum[s] += f.z[k];
            cnt[s] += 1;
            let v = &mut vsum[s];
            v[0] += f.vx[k];
            v[1] += f.vz[k];
            let e2 = f.stored.get(k).map_or(0.0, |e| 2.0 * e / self.masses[s]);
            let v2 = f.vx[k] * f.vx[k] + f.vz[k] * f.vz[k] + e2;
            v[2] += v2;
            if s < 2 && ns >= 2 {
                let cb = ((f.z[k] - self.binning.z0) / coarse_dz).floor();
                if cb.abs() <= MAX_BINS as f64 {
                    if let Some(c) = self.coarse.slot(cb as i64) {
                        c[s] += 1.0;
                    }
                }
            }
            let slot = self
                .binning
                .index(f.z[k])
                .and_then(|b| block.acc[s].slot(b));
            match slot {
                Some(a) => {
                    a.c += 1.0;
                    a.sx += f.vx[k];
                    a.sz += f.vz[k];
                    a.s2 += v2;
                }
                None => self.out_of_range += 1,
            }
        }
        for s in 0..ns {
            if cnt[s] > 0 {
                let zc = zsum[s] / cnt[s] as f64;
                self.com_series[s].push(zc);
                block.com_sum[s] += zc;
                block.com_frames[s] += 1.0;
                let c = cnt[s] as f64;
                let [sx, sz, s2] = vsum[s];
                let fl = (s2 - (sx * sx + sz * sz) / c).max(0.0);
                self.temp_series[s].push(0.5 * self.masses[s] * fl / c);
            }
        }
        if ns >= 2 && cnt[0] > 0 && cnt[1] > 0 {
            self.push_pair_series(zsum[0] / cnt[0] as f64, zsum[1] / cnt[1] as f64);
        }
        self.end_frame(f);
        Ok(())
    }

    pub fn finish(mut self) -> Observables {
        let ns = self.names.len();
        self.fold_short_tail();
        let blocks = &self.blocks;
        let nb = blocks.len();

        // Union of the bin ranges touched by any block and species.
        let range = match self.binning.fixed_len() {
            Some(n) => Some((0, n as i64)),
            None => blocks
                .iter()
                .flat_map(|b| b.acc.iter().filter_map(|a| a.range()))
                .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1))),
        };
        let (lo, hi) = range.unwrap_or((0, 0));
        let bins: Vec<i64> = (lo..hi).collect();
        let z: Vec<f64> = bins.iter().map(|&b| self.binning.centre(b)).collect();
        let widths: Vec<f64> = bins.iter().map(|&b| self.binning.width(b)).collect();

        // totals[s][k] and per-block values.
        let totals = self.bin_totals(&bins);

        let mut density = Vec::with_capacity(ns);
        let mut temperature = Vec::with_capacity(ns);
        let mut samples = Vec::with_capacity(ns);
        let mut mean_temperature = Vec::with_capacity(ns);
        for s in 0..ns {
            let (dens, temp, mean) = self.species_profiles(&totals, s, &bins, &widths);
            mean_temperature.push(mean);
            density.push(dens);
            temperature.push(temp);
            samples.push(totals[s].iter().map(|t| t.c as u64).collect::<Vec<u64>>());
        }

        // T_k/T_0 per bin, jackknife over blocks (u re-estimated in each subsample).
        let mut temperature_ratio = Vec::new();
        for s in 1..ns {
            let col = self.temperature_ratio_profile(&totals, s, &bins);
            temperature_ratio.push(col);
        }

        // Centres of mass: per-frame mean heights, block means.
        let mut com = Vec::with_capacity(ns);
        let mut com_plateau = Vec::with_capacity(ns);
        for s in 0..ns {
            let val = stats::mean(&self.com_series[s]);
            let bm: Vec<f64> = blocks
                .iter()
                .filter(|bl| bl.com_frames[s] > 0.0)
                .map(|bl| bl.com_sum[s] / bl.com_frames[s])
                .collect();
            com.push(if bm.len() >= 2 {
                Estimate::new(val, stats::stderr_of_mean(&bm))
            } else {
                Estimate::fallback(val)
            });
            com_plateau.push(stats::blocking_analysis(&self.com_series[s]));
        }

        let (mut z_ratio, mut delta) = if ns >= 2 {
            let (z_ratio, delta) = self.z_ratio_and_delta(&totals, &bins, &widths, &com);
            (Some(z_ratio), Some(delta))
        } else {
            (None, None)
        };
        let (scalars, scalar_series) =
            self.scalar_stats(&mut com, &mut mean_temperature, &mut z_ratio, &mut delta);
        let dt = self.interval;

        let dens_vals: Vec<Vec<f64>> = density
            .iter()
            .map(|d| d.iter().map(|e| e.value).collect())
            .collect();
        let gr = self.gr.finish(&dens_vals, lo);

        Observables {
            species: self.names,
            n_frames: self.frames,
            n_blocks: nb,
            block_len: self.block_len,
            sampling_time: self.frames as f64 * self.interval,
            t_first: self.t_first,
            t_last: self.t_last,
            width: self.lx,
            binning: self.binning,
            z,
            bin_width: widths,
            density,
            temperature,
            samples,
            temperature_ratio,
            mean_temperature,
            com,
            com_plateau,
            z_ratio,
            delta,
            scalars,
            series: scalar_series,
            sample_interval: dt,
            gr,
            out_of_range: self.out_of_range,
        }
    }

    /// A short trailing block (fewer frames arrived than expected) would carry a much
    /// larger variance than the others; it is folded into its predecessor.
    fn fold_short_tail(&mut self) {
        if self.blocks.len() >= 2 {
            let last = self.blocks.last().map_or(0, |b| b.frames);
            if 2 * last < self.block_len {
                let b = self.blocks.pop().expect("non-empty");
                self.blocks.last_mut().expect("non-empty").merge(b);
            }
        }
    }

    /// totals[s][k]: the sums of species s in bin k over all blocks.
    fn bin_totals(&self, bins: &[i64]) -> Vec<Vec<Acc>> {
        let ns = self.names.len();
        (0..ns)
            .map(|s| {
                bins.iter()
                    .map(|&b| {
                        let mut t = Acc::default();
                        for bl in &self.blocks {
                            t.add(&bl.acc[s].get(b));
                        }
                        t
                    })
                    .collect()
            })
            .collect()
    }

    /// Species s's density and temperature profiles and its mean temperature, errors from
    /// the blocks.
    fn species_profiles(
        &self,
        totals: &[Vec<Acc>],
        s: usize,
        bins: &[i64],
        widths: &[f64],
    ) -> (Vec<Estimate>, Vec<Estimate>, Estimate) {
        let blocks = &self.blocks;
        let nb = blocks.len();
        let frames = self.frames as f64;
        let m = self.masses[s];
        let mut dens = Vec::with_capacity(bins.len());
        let mut temp = Vec::with_capacity(bins.len());
        let mut blk_fluct = vec![0.0; nb];
        let mut blk_count = vec![0.0; nb];
        let mut tot_fluct = 0.0;
        let mut tot_count = 0.0;
        for (k, &b) in bins.iter().enumerate() {
            let t = totals[s][k];
            let area = self.lx * widths[k];
            let n_val = if frames > 0.0 {
                t.c / (frames * area)
            } else {
                0.0
            };
            let n_blocks: Vec<f64> = blocks
                .iter()
                .map(|bl| bl.acc[s].get(b).c / (bl.frames as f64 * area))
                .collect();
            dens.push(if nb >= 2 {
                Estimate::new(n_val, stats::stderr_of_mean(&n_blocks))
            } else {
                Estimate::fallback(n_val)
            });
            let (ux, uz) = t.mean_v();
            let t_val = t.temperature(m);
            let mut t_blocks = Vec::with_capacity(nb);
            for (bi, bl) in blocks.iter().enumerate() {
                let a = bl.acc[s].get(b);
                if a.c > 0.0 {
                    let fl = a.fluct(ux, uz);
                    t_blocks.push(0.5 * m * fl / a.c);
                    blk_fluct[bi] += fl;
                    blk_count[bi] += a.c;
                }
            }
            tot_fluct += t.fluct(ux, uz);
            tot_count += t.c;
            temp.push(if t.c == 0.0 {
                // Never visited: T undefined; reported as 0 ± 0 with samples = 0.
                Estimate::new(0.0, 0.0)
            } else if t_blocks.len() >= 2 {
                Estimate::new(t_val, stats::stderr_of_mean(&t_blocks))
            } else {
                Estimate::fallback(t_val)
            });
        }
        let mt_val = if tot_count > 0.0 {
            0.5 * m * tot_fluct / tot_count
        } else {
            0.0
        };
        let mt_blocks: Vec<f64> = (0..nb)
            .filter(|&bi| blk_count[bi] > 0.0)
            .map(|bi| 0.5 * m * blk_fluct[bi] / blk_count[bi])
            .collect();
        let mean = if mt_blocks.len() >= 2 {
            Estimate::new(mt_val, stats::stderr_of_mean(&mt_blocks))
        } else {
            Estimate::fallback(mt_val)
        };
        (dens, temp, mean)
    }

    /// T_s/T_0 per bin, jackknife over blocks (u re-estimated in each subsample).
    fn temperature_ratio_profile(
        &self,
        totals: &[Vec<Acc>],
        s: usize,
        bins: &[i64],
    ) -> Vec<Estimate> {
        let blocks = &self.blocks;
        let (m0, m1) = (self.masses[0], self.masses[s]);
        let ratio = |v: &[f64]| {
            let a0 = Acc {
                c: v[0],
                sx: v[1],
                sz: v[2],
                s2: v[3],
            };
            let a1 = Acc {
                c: v[4],
                sx: v[5],
                sz: v[6],
                s2: v[7],
            };
            a1.temperature(m1) / a0.temperature(m0)
        };
        bins.iter()
            .enumerate()
            .map(|(k, &b)| {
                let sums: Vec<Vec<f64>> = blocks
                    .iter()
                    .map(|bl| {
                        let (a, c) = (bl.acc[0].get(b), bl.acc[s].get(b));
                        vec![a.c, a.sx, a.sz, a.s2, c.c, c.sx, c.sz, c.s2]
                    })
                    .collect();
                let usable =
                    |sp: usize| blocks.iter().filter(|bl| bl.acc[sp].get(b).c > 0.0).count();
                let (t0, t1) = (totals[0][k], totals[s][k]);
                let full = ratio(&[t0.c, t0.sx, t0.sz, t0.s2, t1.c, t1.sx, t1.sz, t1.s2]);
                if usable(0) >= 2 && usable(s) >= 2 {
                    stats::jackknife(&sums, ratio).unwrap_or_else(|_| Estimate::fallback(full))
                } else {
                    Estimate::fallback(full)
                }
            })
            .collect()
    }

    /// Z_1/Z_0 and δ, jackknife over blocks.
    fn z_ratio_and_delta(
        &self,
        totals: &[Vec<Acc>],
        bins: &[i64],
        widths: &[f64],
        com: &[Estimate],
    ) -> (Estimate, Estimate) {
        let blocks = &self.blocks;
        let zr = |v: &[f64]| (v[2] / v[3]) / (v[0] / v[1]);
        let sums: Vec<Vec<f64>> = blocks
            .iter()
            .map(|bl| {
                vec![
                    bl.com_sum[0],
                    bl.com_frames[0],
                    bl.com_sum[1],
                    bl.com_frames[1],
                ]
            })
            .collect();
        let full = com[1].value / com[0].value;
        let z_ratio = stats::jackknife(&sums, zr).unwrap_or_else(|_| Estimate::fallback(full));

        // δ from whole-run profiles (short-profile δ is biased upward), jackknife
        // over blocks. Only counts enter: δ is invariant under rescaling n_A or n_B.
        let nbins = bins.len();
        let w = widths.to_vec();
        let delta_of = move |v: &[f64]| delta_from_counts(&v[..nbins], &v[nbins..], &w);
        let sums: Vec<Vec<f64>> = blocks
            .iter()
            .map(|bl| {
                let mut v: Vec<f64> = bins.iter().map(|&b| bl.acc[0].get(b).c).collect();
                v.extend(bins.iter().map(|&b| bl.acc[1].get(b).c));
                v
            })
            .collect();
        let ca: Vec<f64> = totals[0].iter().map(|t| t.c).collect();
        let cb: Vec<f64> = totals[1].iter().map(|t| t.c).collect();
        let full = delta_from_counts(&ca, &cb, widths);
        let delta = stats::jackknife(&sums, delta_of).unwrap_or_else(|_| Estimate::fallback(full));
        (z_ratio, delta)
    }

    /// Stationarity and τ of every scalar's frame series; a block error that is
    /// smaller than the τ-based error of the same series (blocks shorter than the
    /// correlation time) is scaled up to it.
    /// Returns the scalars' records and their frame series.
    fn scalar_stats(
        &self,
        com: &mut [Estimate],
        mean_temperature: &mut [Estimate],
        z_ratio: &mut Option<Estimate>,
        delta: &mut Option<Estimate>,
    ) -> (Vec<ScalarStats>, Vec<Vec<f64>>) {
        let ns = self.names.len();
        let dt = self.interval;
        let nb = self.blocks.len();
        let t_start = self.t_first;
        let block_err = |x: &[f64]| stats::blocked(x, nb.max(2)).map_or(0.0, |e| e.stderr);
        let mut scalars = Vec::new();
        let mut scalar_series = Vec::new();
        let mut inflate = |name: String, x: &[f64], e: Option<&mut Estimate>| {
            if x.len() < 2 {
                return;
            }
            let (st, tau_err) = series::stationarity_and_whole(x, t_start, dt);
            let be = block_err(x);
            let factor = if be > 0.0 && tau_err > be {
                tau_err / be
            } else {
                1.0
            };
            if let Some(e) = e {
                e.stderr *= factor;
            }
            scalars.push(ScalarStats {
                name,
                stationarity: st,
                error_inflation: factor,
                lower_bound: !st.long_enough,
            });
            scalar_series.push(x.to_vec());
        };
        for s in 0..ns {
            let n = &self.names[s];
            inflate(format!("Z_{n}"), &self.com_series[s], com.get_mut(s));
            inflate(
                format!("T_{n}"),
                &self.temp_series[s],
                mean_temperature.get_mut(s),
            );
        }
        if ns >= 2 {
            let n = &self.names;
            inflate(
                format!("Z_{}/Z_{}", n[1], n[0]),
                &self.ratio_series,
                z_ratio.as_mut(),
            );
            inflate("delta".into(), &self.delta_series, delta.as_mut());
        }
        (scalars, scalar_series)
    }
}

/// δ = 1 − ∫n_A n_B dz / sqrt(∫n_A² dz ∫n_B² dz) from bin counts and bin widths
/// (n ∝ c/w, so ∫ n_A n_B dz ∝ Σ c_A c_B / w). NaN when a profile is empty.
pub fn delta_from_counts(ca: &[f64], cb: &[f64], widths: &[f64]) -> f64 {
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for ((a, b), w) in ca.iter().zip(cb).zip(widths) {
        ab += a * b / w;
        aa += a * a / w;
        bb += b * b / w;
    }
    1.0 - ab / (aa * bb).sqrt()
}

/// How far one scalar's frame series can be trusted: its stationarity record, the factor
/// by which its block error was scaled up to the τ-based error, and whether that error
/// is only a lower bound (production span under 50 τ).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ScalarStats {
    pub name: String,
    pub stationarity: Stationarity,
    pub error_inflation: f64,
    pub lower_bound: bool,
}

/// Everything measured in one run. Profiles are indexed `[species][bin]`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Observables {
    pub species: Vec<String>,
    pub n_frames: usize,
    /// Blocks actually used for errors (after folding a short trailing block).
    pub n_blocks: usize,
    /// Nominal block length in frames.
    pub block_len: usize,
    /// `n_frames × run.interval`: the time span the frames represent.
    pub sampling_time: f64,
    pub t_first: f64,
    pub t_last: f64,
    /// Box width L_x.
    pub width: f64,
    pub binning: Binning,
    /// Bin centres.
    pub z: Vec<f64>,
    /// Bin widths (all `run.bin_width` except a partial last bin of a periodic box).
    pub bin_width: Vec<f64>,
    /// Number density n_i(z), normalised so Σ_b n_i(b) L_x dz_b = ⟨N_i⟩.
    pub density: Vec<Vec<Estimate>>,
    /// Granular temperature, see [`TEMPERATURE_DEFINITION`]; 0 ± 0 where never visited.
    pub temperature: Vec<Vec<Estimate>>,
    /// Disk-frames per bin (0 marks bins where T is undefined).
    pub samples: Vec<Vec<u64>>,
    /// `temperature_ratio[k-1]`: T_k/T_0 per bin, for species k ≥ 1.
    pub temperature_ratio: Vec<Vec<Estimate>>,
    /// Mean temperature of each species over the whole system (same local-u definition).
    pub mean_temperature: Vec<Estimate>,
    /// Centre of mass height Z_i (mean over frames of the species' mean height).
    pub com: Vec<Estimate>,
    /// Block-size analysis of the Z_i series.
    pub com_plateau: Vec<Plateau>,
    /// Z_1/Z_0 with jackknife error (≥ 2 species).
    pub z_ratio: Option<Estimate>,
    /// Segregation parameter δ of species 0 and 1 (paper Eq. 1), jackknife error.
    pub delta: Option<Estimate>,
    /// Stationarity and error basis of every scalar (Z_i, T_i, Z_1/Z_0, δ).
    pub scalars: Vec<ScalarStats>,
    /// The frame series behind `scalars` (same order), for ensembles of replicas; not
    /// serialised.
    #[serde(skip)]
    pub series: Vec<Vec<f64>>,
    /// Time between frames.
    #[serde(default)]
    pub sample_interval: f64,
    pub gr: Gr,
    /// Disk-frames left out of the profiles (non-finite or absurd heights only).
    pub out_of_range: u64,
}

impl Observables {
    pub fn n_species(&self) -> usize {
        self.species.len()
    }
    pub fn n_bins(&self) -> usize {
        self.z.len()
    }
    pub fn species_index(&self, name: &str) -> Option<usize> {
        self.species.iter().position(|s| s == name)
    }
    pub fn density(&self, i: usize) -> &[Estimate] {
        &self.density[i]
    }
    pub fn temperature(&self, i: usize) -> &[Estimate] {
        &self.temperature[i]
    }
    /// T_k/T_0 per bin (k ≥ 1).
    pub fn temperature_ratio(&self, k: usize) -> Option<&[Estimate]> {
        k.checked_sub(1)
            .and_then(|i| self.temperature_ratio.get(i))
            .map(|v| v.as_slice())
    }
    pub fn com(&self, i: usize) -> Estimate {
        self.com[i]
    }
    pub fn mean_temperature(&self, i: usize) -> Estimate {
        self.mean_temperature[i]
    }
    pub fn z_ratio(&self) -> Option<Estimate> {
        self.z_ratio
    }
    pub fn delta(&self) -> Option<Estimate> {
        self.delta
    }
    pub fn gr(&self) -> &Gr {
        &self.gr
    }
    /// ∫ n_i dz · L_x: the mean number of disks of species i in the profiles.
    pub fn density_integral(&self, i: usize) -> f64 {
        let lx = self.width;
        self.density[i]
            .iter()
            .zip(&self.bin_width)
            .map(|(n, w)| n.value * w * lx)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{floor_scene, frame_with, periodic_scene, uniform_frame};
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Exponential heights of scale `lambda` above z = 0.5.
    fn expo(rng: &mut ChaCha8Rng, lambda: f64) -> f64 {
        0.5 - lambda * (1.0 - rng.gen::<f64>()).ln()
    }

    fn run<F>(scene: &Scene, nf: usize, expected: usize, seed: u64, mut zgen: F) -> Observables
    where
        F: FnMut(usize, &mut ChaCha8Rng) -> f64,
    {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut obs = Observer::new(scene, expected);
        for k in 0..nf {
            obs.add_frame(&frame_with(scene, k as f64, &mut rng, &mut zgen))
                .unwrap();
        }
        obs.finish()
    }

    fn all_finite(o: &Observables) -> bool {
        let ests = o
            .density
            .iter()
            .chain(&o.temperature)
            .chain(&o.temperature_ratio)
            .flatten()
            .chain(&o.com)
            .chain(&o.mean_temperature)
            .chain(o.delta.iter())
            .chain(o.z_ratio.iter());
        let mut ok = true;
        for e in ests {
            ok &= e.value.is_finite() && e.stderr.is_finite() && e.stderr >= 0.0;
        }
        ok && o.gr.g.iter().flatten().all(|g| g.is_finite())
    }

    /// Outputs of one observer, as `nutcracker run` writes them: profiles.csv, gr.csv,
    /// summary.json (fixed engine fields), and the frame series bit for bit.
    fn written(scene: &Scene, o: &Observables) -> Vec<Vec<u8>> {
        let dir = tempfile::tempdir().unwrap();
        let info = crate::observe::record::EngineInfo {
            engine: crate::base::EngineId::Edmd,
            engine_version: "test".into(),
            wall_seconds: 1.0,
            extra: Default::default(),
        };
        crate::observe::record::RunDir::new(dir.path())
            .write(scene, o, &info)
            .unwrap();
        let mut out: Vec<Vec<u8>> = ["profiles.csv", "gr.csv", "summary.json"]
            .iter()
            .map(|f| std::fs::read(dir.path().join(f)).unwrap())
            .collect();
        let bits: Vec<u8> = o
            .series
            .iter()
            .flatten()
            .flat_map(|v| v.to_bits().to_le_bytes())
            .collect();
        out.push(bits);
        out
    }

    /// Both observers' outputs: the sped-up one, and the plain loops of before issue 19
    /// (the reference switch: profiles, g(r) pair search, FFT).
    fn fast_and_reference(
        scene: &Scene,
        expected: usize,
        feed: &mut dyn FnMut(&mut dyn FnMut(&Frame)),
    ) -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
        let mut fast = Observer::new(scene, expected);
        let mut slow = Observer::new(scene, expected);
        slow.reference = true;
        feed(&mut |f: &Frame| {
            let (a, b) = (fast.add_frame(f), slow.add_frame(f));
            assert_eq!(a, b);
        });
        let a = fast.finish();
        super::super::series::REFERENCE.with(|r| r.set(true));
        let b = slow.finish();
        super::super::series::REFERENCE.with(|r| r.set(false));
        (written(scene, &a), written(scene, &b))
    }

    /// Issue 19: a run with and without the sampling speed-ups writes the same bytes.
    /// Real EDMD frames of fig1b, fig1a and stress-large (open box, the g(r) grid's
    /// rows follow the bed; each frame also checked against the engine's plain frame
    /// fill), an elastic periodic box, a small periodic box (fewer than five g(r)
    /// cells across, so neighbour cells repeat, and periodic z), and synthetic frames
    /// with disks below the floor, far above it, out of the bins' range and outside
    /// the periodic box.
    #[test]
    fn sampling_speedups_are_bit_identical() {
        use crate::engine::sim::FRAME_CHECK;
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes");
        let sets = |w: &str, s: &str| vec![format!("run.warmup={w}"), format!("run.sampling={s}")];
        let periodic = {
            let mut sc = periodic_scene(40.0, 700, 300);
            sc.run.interval = 0.25;
            sc.run.sampling = 50.0;
            sc.run.gr_every = 3;
            sc
        };
        let scenes = [
            ("fig1b.toml", "20", "150"),
            ("fig1a.toml", "20", "100"),
            ("stress-large.toml", "20", "100"),
            ("periodic", "", ""),
        ]
        .map(|(file, w, smp)| {
            let sc = if file == "periodic" {
                periodic.clone()
            } else {
                Scene::load(&dir.join(file), &sets(w, smp)).unwrap()
            };
            (file, sc)
        });
        for (file, scene) in scenes {
            let expected = (scene.run.sampling / scene.run.interval).round() as usize;
            FRAME_CHECK.with(|c| c.set((true, 0, 0)));
            let (a, b) = fast_and_reference(&scene, expected, &mut |add| {
                crate::engine::run_scene(&scene, Default::default(), &mut |f| add(f), &mut |_| {})
                    .unwrap();
            });
            let (_, checked, differed) = FRAME_CHECK.with(|c| c.replace((false, 0, 0)));
            assert!(
                checked as usize >= expected,
                "{file}: {checked} frames checked"
            );
            assert_eq!(differed, 0, "{file}: frames differ from the plain fill");
            assert!(
                a[1].len() > 1000 && a[3].len() > 8 * 1000,
                "{file}: outputs too short"
            );
            for (k, name) in ["profiles.csv", "gr.csv", "summary.json", "series"]
                .iter()
                .enumerate()
            {
                assert!(a[k] == b[k], "{file}: {name} differs");
            }
        }
        // Periodic: width 9 < 3 r_max (so < 5 cells of r_max / 2), g(r) on every frame.
        let scene = periodic_scene(9.0, 40, 12);
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let (a, b) = fast_and_reference(&scene, 120, &mut |add| {
            for k in 0..130 {
                let mut f = uniform_frame(&scene, k as f64, &mut rng);
                // Some disks outside [0, L): minimum image through the slow branch.
                f.x[0] += 3.0 * scene.width;
                f.z[1] -= 2.0 * scene.width;
                add(&f);
            }
        });
        assert_eq!(a, b, "periodic box");
        let scene = floor_scene(60, 9);
        let mut rng = ChaCha8Rng::seed_from_u64(78);
        let mut k = 0;
        let (a, b) = fast_and_reference(&scene, 90, &mut |add| {
            for t in 0..100 {
                let f = frame_with(&scene, t as f64, &mut rng, |_, r| {
                    k += 1;
                    match k % 97 {
                        0 => -4.0,
                        1 => 300.0,
                        2 => 1e300,
                        _ => r.gen::<f64>() * 12.0,
                    }
                });
                add(&f);
            }
        });
        assert_eq!(a, b, "open box with stray disks");
    }

    #[test]
    fn density_integral_is_exact_and_bins_sit_on_multiples_of_the_width() {
        let scene = floor_scene(100, 20);
        let o = run(&scene, 50, 50, 1, |s, rng| expo(rng, 2.0 + s as f64));
        assert!((o.density_integral(0) - 100.0).abs() < 1e-9);
        assert!((o.density_integral(1) - 20.0).abs() < 1e-9);
        // A = 0.1, dz = 0.5: bin 0 is [−0.5, 0), bin k is [(k − 1) dz, k dz).
        assert_eq!(o.binning.z0, -0.5);
        let k0 = ((o.z[0] - 0.25) / 0.5).round();
        assert!((o.z[0] - (k0 + 0.5) * 0.5).abs() < 1e-12);
        assert_eq!(o.n_frames, 50);
        assert_eq!(o.n_blocks, 10);
        assert_eq!(o.sampling_time, 50.0);
        assert!(all_finite(&o));
    }

    #[test]
    fn bins_grow_so_no_disk_is_dropped() {
        let scene = floor_scene(10, 2);
        let mut k = 0;
        let o = run(&scene, 20, 20, 2, |_, rng| {
            k += 1;
            match k % 7 {
                0 => -3.0,  // below the floor's lowest point (DEM overlap)
                1 => 400.0, // a disk flung high
                _ => rng.gen::<f64>() * 5.0,
            }
        });
        assert!(o.z[0] - 0.25 <= -3.0 && *o.z.last().unwrap() + 0.25 > 400.0);
        assert!((o.density_integral(0) - 10.0).abs() < 1e-9);
        assert!((o.density_integral(1) - 2.0).abs() < 1e-9);
        assert_eq!(o.out_of_range, 0);
        assert!(all_finite(&o));
    }

    #[test]
    fn uniform_heights_give_flat_density() {
        let scene = periodic_scene(24.0, 300, 100);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut obs = Observer::new(&scene, 200);
        for k in 0..200 {
            obs.add_frame(&uniform_frame(&scene, k as f64, &mut rng))
                .unwrap();
        }
        let o = obs.finish();
        assert_eq!(o.n_bins(), 48);
        assert!((o.z[0] - 0.25).abs() < 1e-12 && (o.z[47] - 23.75).abs() < 1e-12);
        for (s, n) in [(0, 300.0), (1, 100.0)] {
            let expect = n / 576.0;
            let mut chi2 = 0.0;
            for e in o.density(s) {
                assert!(e.stderr > 0.0);
                let z = (e.value - expect) / e.stderr;
                chi2 += z * z;
                assert!(z.abs() < 5.0, "species {s}: {e:?} vs {expect}");
            }
            // 48 bins, 10 blocks: χ²/bin near 1 says the errors are honest.
            assert!(chi2 / 48.0 < 2.5 && chi2 / 48.0 > 0.3, "{chi2}");
            assert!((o.density_integral(s) - n).abs() < 1e-9);
        }
        // Same profiles: δ near 0 (small positive bias from noise).
        let d = o.delta().unwrap();
        assert!(d.value >= 0.0 && d.value < 0.005, "{d:?}");
    }

    #[test]
    fn identical_profiles_give_delta_near_zero() {
        let scene = floor_scene(200, 50);
        let o = run(&scene, 400, 400, 4, |_, rng| expo(rng, 3.0));
        let d = o.delta().unwrap();
        assert!(d.value < 0.01, "{d:?}");
        assert!(d.stderr > 0.0 && d.stderr < 0.01, "{d:?}");
    }

    #[test]
    fn disjoint_profiles_give_delta_one() {
        let scene = floor_scene(50, 10);
        let o = run(&scene, 40, 40, 5, |s, rng| {
            if s == 0 {
                rng.gen::<f64>() * 5.0
            } else {
                10.0 + rng.gen::<f64>() * 5.0
            }
        });
        let d = o.delta().unwrap();
        assert!((d.value - 1.0).abs() < 1e-12 && d.stderr < 1e-12, "{d:?}");
        assert!(o.z_ratio().unwrap().value > 4.0);
    }

    #[test]
    fn centre_of_mass_of_exponential_heights() {
        let scene = floor_scene(100, 20);
        let o = run(&scene, 500, 500, 6, |s, rng| expo(rng, [2.0, 4.0][s]));
        for (s, lambda) in [(0, 2.0), (1, 4.0)] {
            let c = o.com(s);
            let expect = 0.5 + lambda;
            // Independent frames: error = λ / sqrt(N_i · frames).
            let n = [100.0, 20.0][s] * 500.0;
            let se = lambda / f64::sqrt(n);
            assert!((c.value - expect).abs() < 4.0 * se, "{c:?} vs {expect}");
            assert!((c.stderr / se - 1.0).abs() < 0.6, "{c:?} vs {se}");
            let p = &o.com_plateau[s];
            assert!(p.reached, "{p:?}");
            assert!((p.stderr / se - 1.0).abs() < 0.2);
        }
        let zr = o.z_ratio().unwrap();
        assert!(
            (zr.value - 4.5 / 2.5).abs() < 4.0 * zr.stderr + 1e-3,
            "{zr:?}"
        );
        assert!(zr.stderr > 0.0);
    }

    #[test]
    fn maxwellian_temperatures() {
        // frame_with draws v ~ N(0, 1/m): T = 1 for both species (m_B = 2).
        let scene = floor_scene(200, 100);
        let o = run(&scene, 300, 300, 7, |_, rng| rng.gen::<f64>() * 10.0);
        for s in 0..2 {
            let mt = o.mean_temperature(s);
            assert!((mt.value - 1.0).abs() < 0.02, "{mt:?}");
            assert!((mt.value - 1.0).abs() < 5.0 * mt.stderr, "{mt:?}");
            for (e, &c) in o.temperature(s).iter().zip(&o.samples[s]) {
                if c > 1000 {
                    assert!(
                        (e.value - 1.0).abs() < 0.1 && (e.value - 1.0).abs() < 5.0 * e.stderr,
                        "{e:?}"
                    );
                }
            }
        }
        let ratio = o.temperature_ratio(1).unwrap();
        assert!(o.temperature_ratio(0).is_none() && o.temperature_ratio(2).is_none());
        for (k, r) in ratio.iter().enumerate() {
            if o.samples[1][k] > 1000 {
                assert!(
                    (r.value - 1.0).abs() < 5.0 * r.stderr && r.stderr < 0.1,
                    "{r:?}"
                );
            }
        }
    }

    #[test]
    fn temperature_uses_the_local_mean_velocity() {
        // A uniform drift (u = (3, −1)) is not temperature.
        let scene = floor_scene(50, 10);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut obs = Observer::new(&scene, 100);
        for k in 0..100 {
            let mut f = frame_with(&scene, k as f64, &mut rng, |_, r| r.gen::<f64>() * 4.0);
            f.vx.iter_mut().for_each(|v| *v += 3.0);
            f.vz.iter_mut().for_each(|v| *v -= 1.0);
            obs.add_frame(&f).unwrap();
        }
        let o = obs.finish();
        assert!((o.mean_temperature(0).value - 1.0).abs() < 0.05);
        assert!((o.mean_temperature(1).value - 1.0).abs() < 0.1);
    }

    #[test]
    fn fewer_frames_than_expected() {
        let scene = floor_scene(20, 5);
        // 37 of 100 frames, block length 10: blocks of 10, 10, 10, 7.
        let o = run(&scene, 37, 100, 9, |_, rng| rng.gen::<f64>() * 5.0);
        assert_eq!((o.n_frames, o.n_blocks), (37, 4));
        assert!(all_finite(&o));
        // 32 frames: the trailing block of 2 is folded into the third.
        let o = run(&scene, 32, 100, 9, |_, rng| rng.gen::<f64>() * 5.0);
        assert_eq!(o.n_blocks, 3);
        assert!((o.density_integral(0) - 20.0).abs() < 1e-9);
        assert!(all_finite(&o));
        // A single frame, and none at all: fallback errors, never NaN.
        let o = run(&scene, 1, 100, 9, |_, rng| rng.gen::<f64>() * 5.0);
        assert_eq!(o.n_blocks, 1);
        assert!(all_finite(&o));
        assert_eq!(o.com(0).stderr, o.com(0).value.abs());
        let o = run(&scene, 0, 100, 9, |_, _| 0.0);
        assert_eq!((o.n_frames, o.n_bins()), (0, 0));
        assert!(all_finite(&o));
        // More frames than expected: extras go to the last block.
        let o = run(&scene, 250, 100, 9, |_, rng| rng.gen::<f64>() * 5.0);
        assert_eq!(o.n_blocks, 10);
    }

    #[test]
    fn sparse_bins_have_no_nan() {
        // Species B visits its top bins in a single block only.
        let scene = floor_scene(30, 3);
        let mut k = 0;
        let o = run(&scene, 100, 100, 10, |s, rng| {
            k += 1;
            if s == 1 && k == 60 * 33 + 31 {
                30.0
            } else {
                rng.gen::<f64>() * 3.0
            }
        });
        assert!(all_finite(&o));
        let top = o.n_bins() - 1;
        assert_eq!(o.samples[1][top], 1);
        assert_eq!(o.samples[0][top], 0);
        assert_eq!(o.temperature[0][top], Estimate::new(0.0, 0.0));
        let t = o.temperature[1][top];
        assert_eq!(t.stderr, t.value.abs());
        let json = serde_json::to_string(&o).unwrap();
        // NaN would serialise as null; the only legitimate null is `period` (open box).
        assert!(
            !json.replace("\"period\":null", "").contains("null"),
            "{json}"
        );
        let back: Observables = serde_json::from_str(&json).unwrap();
        assert_eq!(back.n_bins(), o.n_bins());
    }

    #[test]
    fn malformed_frames_are_refused_whole() {
        let scene = floor_scene(3, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut obs = Observer::new(&scene, 10);
        let good = frame_with(&scene, 0.0, &mut rng, |_, _| 1.0);
        let mut f = good.clone();
        f.vz.pop();
        assert!(matches!(
            obs.add_frame(&f),
            Err(ObserveError::FrameLength { field: "vz", .. })
        ));
        let mut f = good.clone();
        f.species[2] = 7;
        assert!(matches!(
            obs.add_frame(&f),
            Err(ObserveError::UnknownSpecies {
                disk: 2,
                species: 7,
                ..
            })
        ));
        let mut f = good.clone();
        f.z[1] = f64::NAN;
        assert!(matches!(
            obs.add_frame(&f),
            Err(ObserveError::NonFinite {
                disk: 1,
                field: "z",
                ..
            })
        ));
        assert_eq!(obs.n_frames(), 0);
        obs.add_frame(&good).unwrap();
        assert_eq!(obs.finish().n_frames, 1);
    }

    #[test]
    fn single_species_has_no_pair_observables() {
        let text = floor_scene(1, 1).raw.clone();
        let mut raw = text;
        raw.species.truncate(1);
        let toml = toml::to_string(&raw).unwrap();
        let scene = Scene::from_str(&toml, "t", &[]).unwrap();
        let o = run(&scene, 20, 20, 12, |_, rng| rng.gen::<f64>());
        assert!(o.delta().is_none() && o.z_ratio().is_none());
        assert!(o.temperature_ratio.is_empty());
        assert_eq!(o.gr.pairs, vec![(0, 0)]);
    }
}
