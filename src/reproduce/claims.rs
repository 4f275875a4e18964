//! The claims file (`reference/paper-claims.toml`) and the checks that turn a sweep's
//! results into a verdict per claim: every check reduces the results to measurements
//! (value ± stderr) and compares each with the paper's target at two standard errors.

use crate::observe::record::RunDir;
use crate::observe::stats::Estimate;
use crate::sweep::derive::{self, Series};
use crate::sweep::exec::PointResult;
use serde::Deserialize;
use std::path::Path;

/// How many standard errors decide a comparison.
pub const SIGMAS: f64 = 2.0;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimsFile {
    pub version: u32,
    /// k of the verdict rule (must equal [`SIGMAS`]: stated in the file, fixed in code).
    pub sigmas: f64,
    /// Sweep files, relative to the claims file.
    pub sweeps_dir: String,
    /// Sweeps to run first: `sweep` (its baseline reading) or `sweep--reading`; the rest
    /// follow in claims order, baseline readings first. An interrupted reproduction then
    /// has the most telling claims done.
    #[serde(default)]
    pub run_order: Vec<String>,
    #[serde(default)]
    pub reading: Vec<Reading>,
    pub mode: Modes,
    pub claim: Vec<Claim>,
}

/// One reading of a convention the paper leaves open, as scene overrides.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    pub name: String,
    pub text: String,
    #[serde(default)]
    pub sets: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Modes {
    pub full: Mode,
    pub quick: Mode,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mode {
    /// Overrides for every point (sampling time, warm-up).
    pub sets: Vec<String>,
    /// Independent replicas per point (`run --replicas K`); errors from their spread.
    #[serde(default = "one")]
    pub replicas: usize,
    /// Claims on points without a measured steady state (auto warm-up) or with fewer
    /// than `replicas` replicas are inconclusive.
    #[serde(default)]
    pub require_steady: bool,
    /// Restrict to these readings (default: each claim's own list).
    pub readings: Option<Vec<String>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    pub id: String,
    /// The claim in words, close to the paper's.
    pub text: String,
    /// Where the paper says it.
    pub source: String,
    /// Stem of a sweep file in `sweeps_dir`.
    pub sweep: String,
    /// The paper's value or inequality, as shown in the report.
    pub paper: String,
    #[serde(default = "baseline")]
    pub readings: Vec<String>,
    /// Keep only points whose swept key has one of these values.
    #[serde(default)]
    pub select: toml::Table,
    /// Why the tolerance (or threshold) has its value; required where a check has one.
    pub tolerance: Option<String>,
    /// A control sweep whose true value is ≈ 0 (α_B = α_A): the noise floor.
    pub control: Option<Control>,
    pub check: Check,
}

/// The control points of a claim: points of `sweep` matched to the claim's points on
/// the keys `match_on`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Control {
    pub sweep: String,
    /// Keys matched between a point and its control (keys the claim's sweep does not
    /// vary are skipped: pin them with `select`).
    #[serde(default)]
    pub match_on: Vec<String>,
    /// Keep only these control points (as a claim's `select`).
    #[serde(default)]
    pub select: toml::Table,
}

fn one() -> usize {
    1
}

fn baseline() -> Vec<String> {
    vec!["baseline".into()]
}

/// A per-point quantity.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    Delta,
    /// Z_B / Z_A.
    ZRatio,
    /// Z_B − Z_A.
    ZGap,
    ZA,
    ZB,
}

impl Quantity {
    pub fn of(self, p: &PointResult) -> Option<Estimate> {
        match self {
            Quantity::Delta => p.delta,
            Quantity::ZRatio => p.ratio,
            Quantity::ZGap => derive::z_gap(p),
            Quantity::ZA => p.z.first().copied(),
            Quantity::ZB => p.z.get(1).copied(),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Delta => "δ",
            Quantity::ZRatio => "Z_B/Z_A",
            Quantity::ZGap => "Z_B − Z_A",
            Quantity::ZA => "Z_A",
            Quantity::ZB => "Z_B",
        }
    }
}

/// The checks. Comparisons are at [`SIGMAS`] standard errors; `tol` is the paper-side
/// tolerance of an approximate value ("≈").
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Check {
    /// Every selected point: quantity > value.
    AllAbove { quantity: Quantity, value: f64 },
    /// Every selected point: quantity < value.
    AllBelow { quantity: Quantity, value: f64 },
    /// Every selected point: |quantity − value| ≤ tol.
    AllNear {
        quantity: Quantity,
        value: f64,
        tol: f64,
    },
    /// Within each group, the quantity increases (sign = 1) or decreases (sign = −1)
    /// from each value of `along` to the next.
    Trend {
        quantity: Quantity,
        along: String,
        #[serde(default)]
        group_by: Vec<String>,
        sign: f64,
    },
    /// The value of `along` where Z_A = Z_B, for each group, ≈ value ± tol.
    Crossing {
        along: String,
        #[serde(default)]
        group_by: Vec<String>,
        value: f64,
        tol: f64,
    },
    /// Each group has a Z_A = Z_B crossing along `along`, below `below` if given.
    CrossingExists {
        along: String,
        #[serde(default)]
        group_by: Vec<String>,
        below: Option<f64>,
    },
    /// The crossing along `along` increases (sign = 1) or decreases (−1) with `group_by`.
    CrossingTrend {
        along: String,
        group_by: String,
        sign: f64,
    },
    /// The minimum of the quantity over the selected points ≈ value ± tol.
    Min {
        quantity: Quantity,
        value: f64,
        tol: f64,
    },
    /// (max − min)/mean of the quantity over the selected points < max.
    RelativeSpread { quantity: Quantity, max: f64 },
    /// Peak of the total density n_A + n_B: its height z ≈ z ± z_tol, value ≈ n ± n_tol.
    DensityPeak {
        z: f64,
        z_tol: f64,
        n: f64,
        n_tol: f64,
    },
    /// The density maximum of B lies below that of A.
    PeakOrder,
    /// Slope of T_A(z) (T_B(z) with `species = "B"`) for z in [from, to] has the sign
    /// `sign`.
    TemperatureSlope {
        from: f64,
        to: f64,
        sign: f64,
        #[serde(default)]
        species: Option<String>,
    },
    /// The height of the minimum of T_A lies above that of the maximum of n_A + n_B:
    /// z_Tmin − z_nmax > 0.
    PeakOffset,
    /// The maximum of n of `species` exceeds `value`.
    DensityMax { species: String, value: f64 },
    /// The spread of B's heights, sqrt(⟨(z − Z_B)²⟩), is smaller than A's: ratio < 1.
    Narrower,
    /// T_B/T_A averaged over the bins with z in [from, to] ≈ the kinetic-theory value
    /// (Garzó & Dufty 1999, see `kinetic.rs`) of those bins' composition, ± tol.
    /// With `outside = true` the allowed region is the complement: |ratio − theory| > tol.
    RatioTheory {
        from: f64,
        to: f64,
        tol: f64,
        #[serde(default)]
        outside: bool,
    },
    /// g(r) of `pair` (e.g. "B_B") has its highest peak at r ∈ [at − 0.05, at + 0.25]
    /// and it is more than `ratio` times the highest value for r ∈ [at + 0.35, 2·at + 0.5]
    /// (the next shell).
    GrContactPeak { pair: String, at: f64, ratio: f64 },
    /// g(r) of `pair` has a split second peak, the hexagonal signature: maxima near √3
    /// and 2 (in units of `at`) both above the minimum between them.
    GrSplitPeak { pair: String, at: f64 },
    /// Second differences of the quantity along `along` within each group have the sign
    /// `sign` and the first differences too (growing ever faster: a divergence).
    Accelerating {
        quantity: Quantity,
        along: String,
        #[serde(default)]
        group_by: Vec<String>,
    },
    /// Every selected point reached its measured steady state (auto warm-up).
    Steady,
    /// Within each group, the point of minimum quantity lies at the Z_A = Z_B crossing
    /// along `along`, to within the grid spacing there.
    MinAtCrossing {
        quantity: Quantity,
        along: String,
        #[serde(default)]
        group_by: Vec<String>,
    },
    /// Every selected point exceeds its control (the claim's `control`) by kσ.
    AboveControl { quantity: Quantity },
    /// Not measurable: an inconsistency of the paper, recorded so the report says which
    /// choice the scenes made.
    Note { choice: String },
    /// T_B/T_A changes by less than `tol` (relative) over z in [from, to].
    RatioFlat { from: f64, to: f64, tol: f64 },
    /// n_A + n_B < value for every bin with z ≥ from.
    DensityBelow { from: f64, value: f64 },
    /// T_B/T_A < 1 in every bin where n_A and n_B·N_A/N_B exceed `min_density`.
    ColderB { min_density: f64 },
    /// B over-represented both below A's lower quartile and above its upper quartile:
    /// both fractions of B > 0.25.
    Sandwich,
}

/// The outcome of a claim (for one reading).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Reproduced,
    NotReproduced,
    Inconclusive,
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Outcome::Reproduced => "reproduced",
            Outcome::NotReproduced => "not reproduced",
            Outcome::Inconclusive => "inconclusive",
        })
    }
}

/// The region of values the paper allows for one measured quantity.
#[derive(Debug, Clone, Copy)]
pub enum Target {
    /// "> v".
    Above(f64),
    /// "< v".
    Below(f64),
    /// "≈ v" with the tolerance of the quoted digits: [v − tol, v + tol].
    Near(f64, f64),
}

/// One judgement of one measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum One {
    Pass,
    Fail,
    Unclear,
}

/// THE verdict rule, the only one (stated in the claims file's header and the report):
/// with d the distance of the measurement from the paper's value and kσ = [`SIGMAS`]
/// standard errors, a measurement passes when its whole interval lies inside the
/// allowed region (≈: |d| + kσ ≤ tol), fails when the whole interval lies outside it
/// (≈: |d| − kσ > tol) and is unclear otherwise. An inequality is the same rule with the
/// region a half line. A wider error bar only widens the interval, so it can turn a
/// pass or a fail into unclear, never a fail into a pass.
pub fn judge(m: Estimate, t: Target) -> One {
    if !m.value.is_finite() || !m.stderr.is_finite() || m.stderr < 0.0 {
        return One::Unclear;
    }
    let k = SIGMAS * m.stderr;
    let (lo, hi) = (m.value - k, m.value + k);
    match t {
        Target::Above(v) if lo > v => One::Pass,
        Target::Above(v) if hi <= v => One::Fail,
        Target::Below(v) if hi < v => One::Pass,
        Target::Below(v) if lo >= v => One::Fail,
        Target::Near(v, tol) => {
            let d = (m.value - v).abs();
            if d + k <= tol {
                One::Pass
            } else if d - k > tol {
                One::Fail
            } else {
                One::Unclear
            }
        }
        _ => One::Unclear,
    }
}

pub fn combine(ones: &[One]) -> Outcome {
    if ones.is_empty() {
        Outcome::Inconclusive
    } else if ones.contains(&One::Fail) {
        Outcome::NotReproduced
    } else if ones.iter().all(|&o| o == One::Pass) {
        Outcome::Reproduced
    } else {
        Outcome::Inconclusive
    }
}

/// What a check measured and concluded.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub outcome: Outcome,
    /// Our numbers, for the table.
    pub ours: String,
    /// Anything the reader needs to judge the verdict.
    pub note: String,
}

fn pm(e: Estimate) -> String {
    let digits = if e.stderr > 0.0 && e.stderr.is_finite() {
        (-(e.stderr.log10().floor()) as i32 + 1).clamp(1, 5) as usize
    } else {
        3
    };
    format!("{:.*} ± {:.*}", digits, e.value, digits, e.stderr)
}

fn list(ms: &[(String, Estimate)]) -> String {
    ms.iter()
        .map(|(l, e)| {
            if l.is_empty() {
                pm(*e)
            } else {
                format!("{l}: {}", pm(*e))
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn evaluate_all(ms: Vec<(String, Estimate)>, t: Target, note: String) -> Evaluation {
    let ones: Vec<One> = ms.iter().map(|(_, m)| judge(*m, t)).collect();
    Evaluation {
        outcome: combine(&ones),
        ours: list(&ms),
        note,
    }
}

/// Short label of a point: the swept values that vary among the selected points.
fn short(p: &PointResult, vary: &[String]) -> String {
    p.keys
        .iter()
        .filter(|(k, _)| vary.contains(k))
        .map(|(k, v)| format!("{}={v}", short_key(k)))
        .collect::<Vec<_>>()
        .join(",")
}

/// `species.B.restitution` → `α_B` and the like, for compact tables.
pub fn short_key(k: &str) -> String {
    let parts: Vec<&str> = k.split('.').collect();
    match parts.as_slice() {
        ["species", s, "restitution"] => format!("α_{s}"),
        ["species", s, "mass"] => format!("m_{s}"),
        ["species", s, "diameter"] => format!("σ_{s}"),
        ["species", s, "count"] => format!("N_{s}"),
        _ => k.to_string(),
    }
}

/// Keys whose values differ among `pts`.
fn varying(pts: &[PointResult]) -> Vec<String> {
    let Some(first) = pts.first() else {
        return vec![];
    };
    first
        .keys
        .iter()
        .filter(|(k, v)| {
            pts.iter()
                .any(|p| p.keys.iter().any(|(k2, v2)| k2 == k && v2 != v))
        })
        .map(|(k, _)| k.clone())
        .collect()
}

/// Keep the points matching `select` (each key's value among the listed ones).
pub fn select(points: &[PointResult], sel: &toml::Table) -> Vec<PointResult> {
    points
        .iter()
        .filter(|p| {
            sel.iter().all(|(k, allowed)| {
                let Some(x) = p.num(k) else { return false };
                let ok = |v: &toml::Value| {
                    v.as_float()
                        .or_else(|| v.as_integer().map(|i| i as f64))
                        .is_some_and(|a| (a - x).abs() < 1e-9)
                };
                match allowed {
                    toml::Value::Array(a) => a.iter().any(ok),
                    v => ok(v),
                }
            })
        })
        .cloned()
        .collect()
}

/// Profiles of one point, read back from its `profiles.csv`.
#[derive(Debug, Clone, Default)]
pub struct Profiles {
    pub z: Vec<f64>,
    pub n: Vec<Vec<Estimate>>,
    pub t: Vec<Vec<Estimate>>,
    /// T_B/T_A per bin.
    pub ratio: Vec<Estimate>,
}

/// The profiles of the run in `dir`, from the one reader of run files.
pub fn read_profiles(dir: &Path) -> Result<Profiles, String> {
    let t = RunDir::new(dir).profiles().map_err(|e| e.to_string())?;
    let species = t.species();
    if t.rows.len() < 2 || species.len() < 2 {
        return Err(format!(
            "{}: needs two species and two bins",
            t.path.display()
        ));
    }
    let est = |name: &str| t.estimates(name).map_err(|e| e.to_string());
    Ok(Profiles {
        z: t.column("z").map_err(|e| e.to_string())?,
        n: species
            .iter()
            .map(|s| est(&format!("n_{s}")))
            .collect::<Result<_, _>>()?,
        t: species
            .iter()
            .map(|s| est(&format!("T_{s}")))
            .collect::<Result<_, _>>()?,
        ratio: est(&format!("T_{}_over_T_{}", species[1], species[0]))?,
    })
}

impl Profiles {
    fn total(&self, b: usize) -> Estimate {
        let (a, c) = (self.n[0][b], self.n[1][b]);
        Estimate::new(
            a.value + c.value,
            (a.stderr.powi(2) + c.stderr.powi(2)).sqrt(),
        )
    }
    fn dz(&self) -> f64 {
        self.z[1] - self.z[0]
    }
    /// Bin of the maximum of a 5-bin moving average (the raw maximum of a noisy profile
    /// is biased upward and jumps between neighbours).
    fn peak(&self, f: impl Fn(usize) -> f64) -> usize {
        let n = self.z.len();
        let smooth = |b: usize| {
            let (lo, hi) = (b.saturating_sub(2), (b + 2).min(n - 1));
            (lo..=hi).map(&f).sum::<f64>() / (hi - lo + 1) as f64
        };
        (0..n)
            .max_by(|&a, &b| smooth(a).total_cmp(&smooth(b)))
            .unwrap_or(0)
    }
    /// Weighted least-squares slope of `y` over the bins with z in [from, to].
    fn slope(&self, y: &[Estimate], from: f64, to: f64) -> Option<Estimate> {
        let pts: Vec<(f64, f64, f64)> = self
            .z
            .iter()
            .zip(y)
            .filter(|(z, e)| **z >= from && **z <= to && e.stderr > 0.0 && e.value.is_finite())
            .map(|(z, e)| (*z, e.value, 1.0 / e.stderr.powi(2)))
            .collect();
        if pts.len() < 3 {
            return None;
        }
        let sw: f64 = pts.iter().map(|p| p.2).sum();
        let zm = pts.iter().map(|p| p.2 * p.0).sum::<f64>() / sw;
        let ym = pts.iter().map(|p| p.2 * p.1).sum::<f64>() / sw;
        let szz: f64 = pts.iter().map(|p| p.2 * (p.0 - zm).powi(2)).sum();
        let b = pts
            .iter()
            .map(|p| p.2 * (p.0 - zm) * (p.1 - ym))
            .sum::<f64>()
            / szz;
        // Scale by the reduced χ² when the scatter exceeds the bin errors.
        let chi2: f64 = pts
            .iter()
            .map(|p| p.2 * (p.1 - ym - b * (p.0 - zm)).powi(2))
            .sum::<f64>()
            / (pts.len() - 2) as f64;
        Some(Estimate::new(b, (chi2.max(1.0) / szz).sqrt()))
    }
    /// Fraction of species k in the bins with z < cut (or ≥ cut when `above`), with the
    /// error from the bin errors taken as independent.
    fn fraction(&self, k: usize, cut: f64, above: bool) -> Estimate {
        let tot: f64 = self.n[k].iter().map(|e| e.value).sum();
        let (mut s, mut v) = (0.0, 0.0);
        for (z, e) in self.z.iter().zip(&self.n[k]) {
            if (*z >= cut) == above {
                s += e.value;
                v += e.stderr.powi(2);
            }
        }
        Estimate::new(s / tot, v.sqrt() / tot)
    }
    /// Height below which a fraction q of species k lies.
    fn quantile(&self, k: usize, q: f64) -> f64 {
        let tot: f64 = self.n[k].iter().map(|e| e.value).sum();
        let mut acc = 0.0;
        for (z, e) in self.z.iter().zip(&self.n[k]) {
            acc += e.value;
            if acc >= q * tot {
                return *z;
            }
        }
        *self.z.last().unwrap_or(&0.0)
    }
}

/// Mean ± standard error over the replicas of a per-run number (None with < 2 replicas).
fn over_replicas(dir: &Path, f: impl Fn(&Path) -> Option<f64>) -> Option<Estimate> {
    let vals: Vec<f64> = RunDir::new(dir)
        .replicas()
        .iter()
        .filter_map(|d| f(d.path()))
        .collect();
    replica_mean(&vals)
}

/// Mean of per-replica values with its error from their spread; None below 2 values.
fn replica_mean(vals: &[f64]) -> Option<Estimate> {
    if vals.len() < 2 {
        return None;
    }
    let n = vals.len() as f64;
    let m = vals.iter().sum::<f64>() / n;
    let var = vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    Some(Estimate::new(m, (var / n).sqrt()))
}

/// A location read off a grid of step `step` (a bin, an r shell) is known only to within
/// the step: its quantisation error, uniform over ±step/2, has standard deviation
/// step/√12, and it does not average away over replicas that all pick the same cell
/// (their spread is then 0). Added in quadrature to the replicas' error.
fn on_grid(e: Estimate, step: f64) -> Estimate {
    Estimate::new(e.value, e.stderr.hypot(step / 12f64.sqrt()))
}

/// A per-profile number with its error: the replicas' spread when the point has them,
/// else the value of the ensemble profile. `grid` is the step of the grid the number is
/// read off (a location: its quantisation error enters, and a single run's error is that
/// step, a resolution, not a statistical error — the note says so); None for a number
/// that is not a grid location (a single run's error is then unknown).
fn profile_number(
    dir: &Path,
    pr: &Profiles,
    f: impl Fn(&Profiles) -> f64,
    grid: Option<f64>,
    notes: &mut Vec<String>,
) -> Estimate {
    let rep = over_replicas(dir, |d| read_profiles(d).ok().map(|p| f(&p)));
    match (rep, grid) {
        (Some(e), Some(step)) => {
            notes.push("error = spread of the replicas ⊕ grid step/√12".into());
            on_grid(e, step)
        }
        (Some(e), None) => {
            notes.push("error = spread of the replicas".into());
            e
        }
        (None, _) => {
            notes.push("one run: error = bin width (a resolution, not a statistical error)".into());
            Estimate::new(f(pr), grid.unwrap_or(f64::NAN))
        }
    }
}

/// g(r) of one pair from a `gr.csv`: (r, g).
fn read_gr(dir: &Path, pair: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let t = RunDir::new(dir).gr().map_err(|e| e.to_string())?;
    let g = t.column(&format!("g_{pair}")).map_err(|e| e.to_string())?;
    Ok((t.rows.iter().map(|r| r[0]).collect(), g))
}

fn max_in(r: &[f64], g: &[f64], lo: f64, hi: f64) -> Option<(f64, f64)> {
    r.iter()
        .zip(g)
        .filter(|(x, _)| **x >= lo && **x <= hi)
        .map(|(x, y)| (*x, *y))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

fn min_in(r: &[f64], g: &[f64], lo: f64, hi: f64) -> Option<(f64, f64)> {
    r.iter()
        .zip(g)
        .filter(|(x, _)| **x >= lo && **x <= hi)
        .map(|(x, y)| (*x, *y))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Contact-peak measures of g(r): (position of the highest peak near `at`, its height
/// over the next shell's maximum).
fn gr_contact(r: &[f64], g: &[f64], at: f64) -> Option<(f64, f64)> {
    let (x, h) = max_in(r, g, at - 0.05, 2.0 * at + 0.5)?;
    let (_, h2) = max_in(r, g, at + 0.35, 2.0 * at + 0.5)?;
    Some((x, h / h2.max(f64::MIN_POSITIVE)))
}

/// Depth of the split second peak: min(g(√3·at), g(2·at)) maxima − the minimum between.
fn gr_split(r: &[f64], g: &[f64], at: f64) -> Option<f64> {
    let (_, a) = max_in(r, g, 1.60 * at, 1.82 * at)?;
    let (_, b) = max_in(r, g, 1.92 * at, 2.10 * at)?;
    let (_, m) = min_in(r, g, 1.78 * at, 1.96 * at)?;
    Some(a.min(b) - m)
}

/// Species parameters of a point, from its `summary.json`.
fn species_params(dir: &Path) -> Result<Vec<(f64, f64, f64)>, String> {
    let s = RunDir::new(dir).load().map_err(|e| e.to_string())?;
    // Species in the profiles' order (A, B): sorted by name as in the scenes.
    Ok(s.species
        .values()
        .map(|p| (p.mass, p.diameter, p.restitution))
        .collect())
}

/// What a profile check collects over the points: the measurements, the target they are
/// judged against, notes, and the judgements of checks that make several per point.
struct Tally {
    ms: Vec<(String, Estimate)>,
    target: Target,
    notes: Vec<String>,
    extra: Vec<One>,
}

/// `l: ` for a label `l`, nothing for none.
fn colon_prefix(l: &str) -> String {
    if l.is_empty() {
        String::new()
    } else {
        format!("{l}: ")
    }
}

/// `s` prefixed by a point's label (when there is one).
fn labelled(label: &str, s: &str) -> String {
    if label.is_empty() {
        s.to_string()
    } else {
        format!("{label} {s}")
    }
}

fn profile_check(
    pts: &[PointResult],
    vary: &[String],
    check: &Check,
) -> Result<Evaluation, String> {
    let mut acc = Tally {
        ms: Vec::new(),
        target: Target::Above(0.0),
        notes: Vec::new(),
        extra: Vec::new(),
    };
    for p in pts {
        let pr = read_profiles(&p.dir)?;
        let label = short(p, vary);
        let lab = |s: &str| labelled(&label, s);
        match check {
            Check::DensityPeak { z, z_tol, n, n_tol } => {
                density_peak(p, &pr, &label, *z, *z_tol, *n, *n_tol, &mut acc)
            }

            Check::PeakOrder => {
                let d = profile_number(
                    &p.dir,
                    &pr,
                    |q| q.z[q.peak(|b| q.n[1][b].value)] - q.z[q.peak(|b| q.n[0][b].value)],
                    Some(pr.dz() * 2f64.sqrt()),
                    &mut acc.notes,
                );
                acc.target = Target::Below(0.0);
                acc.ms.push((lab("z_max,B − z_max,A"), d));
            }
            Check::PeakOffset => {
                // T_A's minimum over the bins below the density maximum's … top: the
                // minimum of a 5-bin moving average of T_A where n_A ≥ 0.005.
                let tmin = |q: &Profiles| {
                    let b = q.peak(|b| {
                        if q.n[0][b].value >= 0.005 && q.t[0][b].value.is_finite() {
                            -q.t[0][b].value
                        } else {
                            f64::NEG_INFINITY
                        }
                    });
                    q.z[b] - q.z[q.peak(|b| q.total(b).value)]
                };
                let d = profile_number(
                    &p.dir,
                    &pr,
                    tmin,
                    Some(pr.dz() * 2f64.sqrt()),
                    &mut acc.notes,
                );
                acc.target = Target::Above(0.0);
                acc.ms.push((lab("z_Tmin − z_nmax"), d));
            }
            Check::DensityMax { species, value } => {
                let k = usize::from(species == "B");
                let b = pr.peak(|b| pr.n[k][b].value);
                acc.target = Target::Above(*value);
                acc.ms.push((lab(&format!("max n_{species}")), pr.n[k][b]));
                acc.notes
                    .push(format!("5-bin moving-average peak at z = {:.2}", pr.z[b]));
            }
            Check::Narrower => narrower(p, &pr, &label, &mut acc),

            Check::RatioTheory {
                from,
                to,
                tol,
                outside,
            } => ratio_theory(p, &pr, &label, *from, *to, *tol, *outside, &mut acc)?,

            Check::GrContactPeak { pair, at, ratio } => {
                gr_contact_peak(p, &label, pair, *at, *ratio, &mut acc)
            }

            Check::GrSplitPeak { pair, at } => gr_split_peak(p, &label, pair, *at, &mut acc),

            Check::TemperatureSlope {
                from,
                to,
                sign,
                species,
            } => {
                let k = usize::from(species.as_deref() == Some("B"));
                let s = pr
                    .slope(&pr.t[k], *from, *to)
                    .ok_or_else(|| format!("fewer than 3 bins in z ∈ [{from}, {to}]"))?;
                acc.target = if *sign > 0.0 {
                    Target::Above(0.0)
                } else {
                    Target::Below(0.0)
                };
                acc.ms
                    .push((lab(if k == 1 { "dT_B/dz" } else { "dT_A/dz" }), s));
            }
            Check::RatioFlat { from, to, tol } => {
                ratio_flat(&pr, &label, *from, *to, *tol, &mut acc)?
            }

            Check::DensityBelow { from, value } => {
                let b = (0..pr.z.len())
                    .filter(|&b| pr.z[b] >= *from)
                    .max_by(|&a, &c| pr.total(a).value.total_cmp(&pr.total(c).value))
                    .ok_or_else(|| format!("no bins above z = {from}"))?;
                acc.target = Target::Below(*value);
                acc.ms
                    .push((lab(&format!("max n at z ≥ {from}")), pr.total(b)));
            }
            Check::ColderB { min_density } => colder_b(&pr, &label, *min_density, &mut acc)?,

            Check::Sandwich => {
                let (lo, hi) = (pr.quantile(0, 0.25), pr.quantile(0, 0.75));
                acc.target = Target::Above(0.25);
                acc.ms
                    .push((lab("B below A's lower quartile"), pr.fraction(1, lo, false)));
                acc.ms
                    .push((lab("B above A's upper quartile"), pr.fraction(1, hi, true)));
                acc.notes.push(format!(
                    "A's quartiles z = {lo:.2}, {hi:.2}; 0.25 each if B were distributed like A"
                ));
            }
            _ => unreachable!("not a profile check"),
        }
    }
    // Checks with several judgements per point (every bin, both peak coordinates)
    // collected them in `extra`; the rest judge what they report.
    let Tally {
        ms,
        target,
        mut notes,
        extra,
    } = acc;
    let ones: Vec<One> = if extra.is_empty() {
        ms.iter().map(|(_, m)| judge(*m, target)).collect()
    } else {
        extra
    };
    notes.dedup();
    Ok(Evaluation {
        outcome: combine(&ones),
        ours: list(&ms),
        note: notes.join("; "),
    })
}

/// `density_peak`: the height and value of the total density's peak.
fn density_peak(
    p: &PointResult,
    pr: &Profiles,
    label: &str,
    z: f64,
    z_tol: f64,
    n: f64,
    n_tol: f64,
    acc: &mut Tally,
) {
    let lab = |s: &str| labelled(label, s);
    let zp = profile_number(
        &p.dir,
        pr,
        |q| q.z[q.peak(|b| q.total(b).value)],
        Some(pr.dz()),
        &mut acc.notes,
    );
    let b = pr.peak(|b| pr.total(b).value);
    let np = pr.total(b);
    acc.extra.push(judge(zp, Target::Near(z, z_tol)));
    acc.extra.push(judge(np, Target::Near(n, n_tol)));
    acc.ms.push((lab("z_max"), zp));
    acc.ms.push((lab("n_max"), np));
    acc.notes
        .push("peak of a 5-bin moving average of n_A + n_B".into());
}

/// `ratio_flat`: the relative change of T_B/T_A over [from, to].
fn ratio_flat(
    pr: &Profiles,
    label: &str,
    from: f64,
    to: f64,
    tol: f64,
    acc: &mut Tally,
) -> Result<(), String> {
    let lab = |s: &str| labelled(label, s);
    let s = pr
        .slope(&pr.ratio, from, to)
        .ok_or_else(|| format!("fewer than 3 bins in z ∈ [{from}, {to}]"))?;
    let sel: Vec<Estimate> =
        pr.z.iter()
            .zip(&pr.ratio)
            .filter(|(z, _)| **z >= from && **z <= to)
            .map(|(_, e)| *e)
            .collect();
    // Bins without a defined ratio (NaN: too few samples) have no say.
    let sel: Vec<Estimate> = sel.into_iter().filter(|e| e.value.is_finite()).collect();
    let mean = sel.iter().map(|e| e.value).sum::<f64>() / sel.len() as f64;
    let rel = Estimate::new(
        s.value * (to - from) / mean,
        s.stderr * (to - from) / mean.abs(),
    );
    acc.target = Target::Near(0.0, tol);
    acc.ms.push((lab("relative change of T_B/T_A"), rel));
    acc.notes.push(format!("mean T_B/T_A there {mean:.3}"));
    Ok(())
}

/// `gr_split_peak`: the depth of the split second peak of g(r).
fn gr_split_peak(p: &PointResult, label: &str, pair: &str, at: f64, acc: &mut Tally) {
    let lab = |s: &str| labelled(label, s);
    let f = |d: &Path| {
        let (r, g) = read_gr(d, pair).ok()?;
        gr_split(&r, &g, at)
    };
    acc.target = Target::Above(0.0);
    match over_replicas(&p.dir, f) {
        Some(e) => acc.ms.push((lab("second-peak split depth"), e)),
        None => {
            acc.notes
                .push("g(r) needs ≥ 2 replicas for an error".into());
            acc.ms.push((
                lab("second-peak split depth"),
                Estimate::new(f(&p.dir).unwrap_or(f64::NAN), f64::NAN),
            ));
        }
    }
    acc.notes.push(format!(
        "maxima of g_{pair} in r ∈ [1.60, 1.82]·{at} and [1.92, 2.10]·{at} above the minimum in [1.78, 1.96]·{at}"
    ));
}

/// `narrower`: the spread of B's heights against A's.
fn narrower(p: &PointResult, pr: &Profiles, label: &str, acc: &mut Tally) {
    let lab = |s: &str| labelled(label, s);
    let spread = |q: &Profiles, k: usize| {
        let w: f64 = q.n[k].iter().map(|e| e.value).sum();
        let m =
            q.z.iter()
                .zip(&q.n[k])
                .map(|(z, e)| z * e.value)
                .sum::<f64>()
                / w;
        (q.z.iter()
            .zip(&q.n[k])
            .map(|(z, e)| (z - m).powi(2) * e.value)
            .sum::<f64>()
            / w)
            .sqrt()
    };
    let r = profile_number(
        &p.dir,
        &pr,
        |q| spread(q, 1) / spread(q, 0),
        None,
        &mut acc.notes,
    );
    acc.target = Target::Below(1.0);
    acc.ms.push((lab("spread_B/spread_A"), r));
    acc.notes
        .push("spread = sqrt(⟨(z − Z)²⟩) over the density profile".into());
}

/// `ratio_theory`: T_B/T_A against kinetic theory over the bins in [from, to].
fn ratio_theory(
    p: &PointResult,
    pr: &Profiles,
    label: &str,
    from: f64,
    to: f64,
    tol: f64,
    outside: bool,
    acc: &mut Tally,
) -> Result<(), String> {
    let lab = |s: &str| labelled(label, s);
    let par = species_params(&p.dir)?;
    let (a, b) = (par[0], par[1]);
    // Bins whose temperatures rest on too few samples (as the figures mask
    // them) have no say: a bin a B disk crossed once has T_B ≈ 0 ± ~0.
    let ok = |e: Estimate| {
        let m = crate::report::compare::mask_few_samples(e);
        m.value.is_finite() && m.stderr > 0.0
    };
    let bins: Vec<usize> = (0..pr.z.len())
        .filter(|&i| {
            pr.z[i] >= from
                && pr.z[i] <= to
                && pr.ratio[i].value.is_finite()
                && ok(pr.t[0][i])
                && ok(pr.t[1][i])
                && pr.n[1][i].value > 0.0
        })
        .collect();
    if bins.is_empty() {
        return Err(format!("no bin with both species in z ∈ [{from}, {to}]"));
    }
    // Plain mean of (measured − theory) over the bins, errors as independent
    // (inverse-variance weights would hand the verdict to the bins with the
    // fewest collisions, whose errors are the least trustworthy).
    let (mut sw, mut sd, mut st, mut se) = (0.0, 0.0, 0.0, 0.0);
    for &i in &bins {
        let th = super::kinetic::temperature_ratio(
            [
                super::kinetic::Sp {
                    n: pr.n[0][i].value,
                    mass: a.0,
                    diameter: a.1,
                },
                super::kinetic::Sp {
                    n: pr.n[1][i].value,
                    mass: b.0,
                    diameter: b.1,
                },
            ],
            super::kinetic::pair_alpha(a.2, b.2),
        )
        .ok_or("kinetic theory: no solution")?;
        sw += 1.0;
        sd += pr.ratio[i].value - th;
        st += th;
        se += pr.ratio[i].stderr.powi(2);
    }
    let d = Estimate::new(sd / sw, se.sqrt() / sw);
    // The complement of a band is judged by the same interval rule: inside
    // the band (pass of "≈") is a fail of "outside", and vice versa.
    let o = judge(d, Target::Near(0.0, tol));
    acc.extra.push(if outside {
        match o {
            One::Pass => One::Fail,
            One::Fail => One::Pass,
            u => u,
        }
    } else {
        o
    });
    acc.ms.push((lab("T_B/T_A − theory"), d));
    acc.notes.push(format!(
        "{}kinetic theory (Garzó & Dufty 1999, dilute, Maxwellian) T_B/T_A = {:.3} over {} bins with z ∈ [{from}, {to}]",
        colon_prefix(&label),
        st / sw,
        bins.len()
    ));
    Ok(())
}

/// `gr_contact_peak`: the contact peak of g(r) and its height over the next shell.
fn gr_contact_peak(p: &PointResult, label: &str, pair: &str, at: f64, ratio: f64, acc: &mut Tally) {
    let lab = |s: &str| labelled(label, s);
    // Each replica's g(r) is read once, for both the peak's position and its height.
    let peaks: Vec<(f64, f64)> = RunDir::new(&p.dir)
        .replicas()
        .iter()
        .filter_map(|d| {
            let (r, g) = read_gr(d.path(), pair).ok()?;
            gr_contact(&r, &g, at)
        })
        .collect();
    let xs: Vec<f64> = peaks.iter().map(|p| p.0).collect();
    let hs: Vec<f64> = peaks.iter().map(|p| p.1).collect();
    let ensemble = read_gr(&p.dir, pair).ok();
    match (replica_mean(&xs), replica_mean(&hs)) {
        (Some(x), Some(h)) => {
            let step = ensemble
                .as_ref()
                .and_then(|(r, _)| Some(r.get(1)? - r.first()?));
            let x = match step {
                Some(step) => on_grid(x, step),
                None => {
                    acc.notes.push(format!(
                        "g_{pair}: the ensemble's g(r) has fewer than 2 shells, so the peak's \
                         grid error is not included"
                    ));
                    x
                }
            };
            acc.extra.push(judge(x, Target::Near(at + 0.1, 0.15)));
            acc.extra.push(judge(h, Target::Above(ratio)));
            acc.ms.push((lab(&format!("g_{pair} peak at r")), x));
            acc.ms.push((lab("peak / next shell"), h));
        }
        _ => {
            acc.extra.push(One::Unclear);
            acc.notes
                .push("g(r) needs ≥ 2 replicas for an error".into());
            if let Some((x, h)) = ensemble.and_then(|(r, g)| gr_contact(&r, &g, at)) {
                acc.ms.push((
                    lab(&format!("g_{pair} peak at r")),
                    Estimate::new(x, f64::NAN),
                ));
                acc.ms
                    .push((lab("peak / next shell"), Estimate::new(h, f64::NAN)));
            }
        }
    }
}

/// `colder_b`: T_B/T_A < 1 in every bin that holds both species.
fn colder_b(pr: &Profiles, label: &str, min_density: f64, acc: &mut Tally) -> Result<(), String> {
    let lab = |s: &str| labelled(label, s);
    acc.target = Target::Below(1.0);
    // n_B rescaled by N_A/N_B (as in the paper's Fig. 1), so that a tracer
    // species' bins qualify where it is as present as A.
    let sum = |k: usize| pr.n[k].iter().map(|e| e.value).sum::<f64>();
    let scale = sum(0) / sum(1).max(f64::MIN_POSITIVE);
    let bins: Vec<usize> = (0..pr.z.len())
        .filter(|&b| {
            pr.n[0][b].value >= min_density
                && pr.n[1][b].value * scale >= min_density
                && pr.ratio[b].stderr > 0.0
        })
        .collect();
    let worst = bins
        .iter()
        .copied()
        .max_by(|&a, &c| {
            let s = |b: usize| (pr.ratio[b].value - 1.0) / pr.ratio[b].stderr;
            s(a).total_cmp(&s(c))
        })
        .ok_or_else(|| "no bin holds both species".to_string())?;
    let above = bins.iter().filter(|&&b| pr.ratio[b].value >= 1.0).count();
    acc.notes.push(format!(
        "{}{} of {} bins with n_A, n_B ≥ {min_density} have T_B/T_A ≥ 1; worst at z = {:.2}",
        colon_prefix(&label),
        above,
        bins.len(),
        pr.z[worst]
    ));
    for &b in &bins {
        acc.extra.push(judge(pr.ratio[b], Target::Below(1.0)));
    }
    acc.ms.push((lab("worst bin T_B/T_A"), pr.ratio[worst]));
    Ok(())
}

fn keys(v: &[String]) -> Vec<&str> {
    v.iter().map(|s| s.as_str()).collect()
}

fn series_label(s: &Series, by: &[String]) -> String {
    by.iter()
        .zip(&s.group)
        .map(|(k, v)| format!("{}={v}", short_key(k)))
        .collect::<Vec<_>>()
        .join(",")
}

/// Evaluate one claim on the results of its sweep (and of its control sweep, if any).
pub fn evaluate(
    claim: &Claim,
    all: &[PointResult],
    control: &[PointResult],
) -> Result<Evaluation, String> {
    if let Check::Note { choice } = &claim.check {
        return Ok(Evaluation {
            outcome: Outcome::Inconclusive,
            ours: "—".into(),
            note: format!(
                "not measurable: an inconsistency of the paper; the scenes' choice: {choice}"
            ),
        });
    }
    let pts = select(all, &claim.select);
    if pts.is_empty() {
        return Ok(Evaluation {
            outcome: Outcome::Inconclusive,
            ours: "no points".into(),
            note: "none of the selected points has finished".into(),
        });
    }
    let vary = varying(&pts);
    let per_point = |q: Quantity| -> Vec<(String, Estimate)> {
        pts.iter()
            .filter_map(|p| q.of(p).map(|e| (short(p, &vary), e)))
            .collect()
    };
    Ok(match &claim.check {
        Check::AllAbove { quantity, value } => {
            evaluate_all(per_point(*quantity), Target::Above(*value), String::new())
        }
        Check::AllBelow { quantity, value } => {
            evaluate_all(per_point(*quantity), Target::Below(*value), String::new())
        }
        Check::AllNear {
            quantity,
            value,
            tol,
        } => evaluate_all(
            per_point(*quantity),
            Target::Near(*value, *tol),
            String::new(),
        ),
        Check::Trend {
            quantity,
            along,
            group_by,
            sign,
        } => trend(&pts, *quantity, along, group_by, *sign),

        Check::Crossing {
            along,
            group_by,
            value,
            tol,
        } => crossing(&pts, along, group_by, *value, *tol),

        Check::CrossingExists {
            along,
            group_by,
            below,
        } => crossing_exists(&pts, along, group_by, *below),

        Check::CrossingTrend {
            along,
            group_by,
            sign,
        } => crossing_trend(&pts, along, group_by, *sign),

        Check::Min {
            quantity,
            value,
            tol,
        } => {
            let ms = per_point(*quantity);
            let best = ms
                .iter()
                .min_by(|a, b| a.1.value.total_cmp(&b.1.value))
                .cloned()
                .ok_or("no values")?;
            evaluate_all(
                vec![best.clone()],
                Target::Near(*value, *tol),
                format!("minimum over {} points at {}", ms.len(), best.0),
            )
        }
        Check::RelativeSpread { quantity, max } => {
            let ms = per_point(*quantity);
            let hi = ms
                .iter()
                .max_by(|a, b| a.1.value.total_cmp(&b.1.value))
                .ok_or("no values")?;
            let lo = ms
                .iter()
                .min_by(|a, b| a.1.value.total_cmp(&b.1.value))
                .ok_or("no values")?;
            let mean = ms.iter().map(|m| m.1.value).sum::<f64>() / ms.len() as f64;
            let e = Estimate::new(
                (hi.1.value - lo.1.value) / mean,
                (hi.1.stderr.powi(2) + lo.1.stderr.powi(2)).sqrt() / mean,
            );
            evaluate_all(
                vec![("(max − min)/mean".into(), e)],
                Target::Below(*max),
                format!(
                    "{} from {} ({}) to {} ({})",
                    quantity.name(),
                    pm(lo.1),
                    lo.0,
                    pm(hi.1),
                    hi.0
                ),
            )
        }
        Check::AboveControl { quantity } => above_control(&pts, *quantity, &vary, claim, control),

        Check::Steady => steady(&pts, &vary),

        Check::Accelerating {
            quantity,
            along,
            group_by,
        } => accelerating(&pts, *quantity, along, group_by),

        Check::MinAtCrossing {
            quantity,
            along,
            group_by,
        } => min_at_crossing(&pts, *quantity, along, group_by),

        Check::Note { .. } => unreachable!("handled above"),
        c => profile_check(&pts, &vary, c)?,
    })
}

/// `trend`: the differences between neighbouring points of each group have the sign.
fn trend(
    pts: &[PointResult],
    quantity: Quantity,
    along: &str,
    group_by: &[String],
    sign: f64,
) -> Evaluation {
    let ss = derive::series(pts, along, &keys(group_by), |p| quantity.of(p));
    let mut ms = Vec::new();
    for s in &ss {
        for i in 1..s.x.len() {
            let (a, b) = (s.y[i - 1], s.y[i]);
            let d = Estimate::new(
                b.value - a.value,
                (a.stderr.powi(2) + b.stderr.powi(2)).sqrt(),
            );
            let g = series_label(s, group_by);
            ms.push((
                format!(
                    "{}{}{}→{}",
                    g,
                    if g.is_empty() { "" } else { " " },
                    s.x[i - 1],
                    s.x[i]
                ),
                d,
            ));
        }
    }
    let t = if sign > 0.0 {
        Target::Above(0.0)
    } else {
        Target::Below(0.0)
    };
    evaluate_all(
        ms,
        t,
        format!(
            "differences of {} between neighbouring {}",
            quantity.name(),
            short_key(along)
        ),
    )
}

/// `crossing`: each group's Z_A = Z_B crossing ≈ value ± tol.
fn crossing(
    pts: &[PointResult],
    along: &str,
    group_by: &[String],
    value: f64,
    tol: f64,
) -> Evaluation {
    let cs = derive::critical(pts, along, &keys(group_by));
    let mut ms = Vec::new();
    let mut ones = Vec::new();
    let mut notes = Vec::new();
    for (s, c) in &cs {
        let g = series_label(s, group_by);
        match c {
            Some(c) => {
                let e = bracketed(c, s);
                ones.push(judge(e, Target::Near(value, tol)));
                notes.push(format!(
                    "{}bracket [{}, {}]",
                    colon_prefix(&g),
                    s.x[c.lo],
                    s.x.get(c.lo + 1).unwrap_or(&f64::NAN)
                ));
                ms.push((g, e));
            }
            None => {
                ones.push(no_crossing(s));
                notes.push(format!(
                    "{}no crossing of Z_B − Z_A in {} ∈ [{}, {}]",
                    colon_prefix(&g),
                    short_key(along),
                    s.x.first().unwrap_or(&f64::NAN),
                    s.x.last().unwrap_or(&f64::NAN)
                ));
            }
        }
    }
    notes.push("linear interpolation of Z_B − Z_A between the bracketing points; its ±2σ interval spans the whole bracket (a grid error: refine the grid around the crossing to narrow it)".into());
    Evaluation {
        outcome: combine(&ones),
        ours: if ms.is_empty() {
            "no crossing".into()
        } else {
            list(&ms)
        },
        note: notes.join("; "),
    }
}

/// `crossing_exists`: each group has a crossing, below `below` if given.
fn crossing_exists(
    pts: &[PointResult],
    along: &str,
    group_by: &[String],
    below: Option<f64>,
) -> Evaluation {
    let cs = derive::critical(pts, along, &keys(group_by));
    let mut ms = Vec::new();
    let mut ones = Vec::new();
    for (s, c) in &cs {
        match c {
            Some(c) => {
                let e = bracketed(c, s);
                // A crossing exists when points lie clearly on both sides of Z_A = Z_B.
                let side = |sg: f64| {
                    s.y.iter().any(|y| {
                        judge(Estimate::new(sg * y.value, y.stderr), Target::Above(0.0))
                            == One::Pass
                    })
                };
                let both = if side(1.0) && side(-1.0) {
                    One::Pass
                } else {
                    One::Unclear
                };
                ones.push(match below {
                    Some(b) => match judge(e, Target::Below(b)) {
                        One::Pass => both,
                        o => o,
                    },
                    None => both,
                });
                ms.push((series_label(s, group_by), e));
            }
            None => {
                ones.push(no_crossing(s));
                ms.push((series_label(s, group_by), Estimate::new(f64::NAN, f64::NAN)));
            }
        }
    }
    Evaluation {
        outcome: combine(&ones),
        ours: list(&ms).replace("NaN ± NaN", "none in range"),
        note: format!("critical {} where Z_A = Z_B", short_key(along)),
    }
}

/// `crossing_trend`: the crossing moves with `group_by` in the sign's direction.
fn crossing_trend(pts: &[PointResult], along: &str, group_by: &str, sign: f64) -> Evaluation {
    let cs = derive::critical(pts, along, &[group_by]);
    let found: Vec<(f64, Estimate)> = cs
        .iter()
        .filter_map(|(s, c)| c.as_ref().map(|c| (s.group[0], bracketed(c, s))))
        .collect();
    let mut ms = Vec::new();
    for w in found.windows(2) {
        ms.push((
            format!("{}={}→{}", short_key(group_by), w[0].0, w[1].0),
            Estimate::new(
                w[1].1.value - w[0].1.value,
                (w[0].1.stderr.powi(2) + w[1].1.stderr.powi(2)).sqrt(),
            ),
        ));
    }
    let t = if sign > 0.0 {
        Target::Above(0.0)
    } else {
        Target::Below(0.0)
    };
    let mut e = evaluate_all(
        ms,
        t,
        format!(
            "critical {}: {}",
            short_key(along),
            found
                .iter()
                .map(|(g, c)| format!("{}={g}: {}", short_key(group_by), pm(*c)))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    );
    if found.len() < cs.len() {
        e.note.push_str(&format!(
            "; {} of {} groups have no crossing in range",
            cs.len() - found.len(),
            cs.len()
        ));
        if e.outcome == Outcome::Reproduced {
            e.outcome = Outcome::Inconclusive;
        }
    }
    e
}

/// `above_control`: every point exceeds its control point.
fn above_control(
    pts: &[PointResult],
    quantity: Quantity,
    vary: &[String],
    claim: &Claim,
    control: &[PointResult],
) -> Evaluation {
    let by = claim
        .control
        .as_ref()
        .map(|c| c.match_on.clone())
        .unwrap_or_default();
    let mut ms = Vec::new();
    let mut notes = Vec::new();
    for p in pts {
        let Some(v) = quantity.of(p) else { continue };
        let c = control.iter().find(|c| {
            by.iter().all(|k| match (c.num(k), p.num(k)) {
                (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                // Not varied by the claim's sweep: pinned by the control's select.
                (_, None) => true,
                _ => false,
            })
        });
        match c.and_then(|c| quantity.of(c)) {
            Some(cv) => ms.push((
                short(p, vary),
                Estimate::new(
                    v.value - cv.value,
                    (v.stderr.powi(2) + cv.stderr.powi(2)).sqrt(),
                ),
            )),
            None => {
                notes.push(format!("{}: no control point", short(p, vary)));
                ms.push((short(p, vary), Estimate::new(f64::NAN, f64::NAN)));
            }
        }
    }
    let floor: Vec<String> = control
        .iter()
        .filter_map(|c| {
            quantity.of(c).map(|e| {
                format!(
                    "{}: {}",
                    by.iter()
                        .map(|k| format!("{}={}", short_key(k), c.num(k).unwrap_or(f64::NAN)))
                        .collect::<Vec<_>>()
                        .join(","),
                    pm(e)
                )
            })
        })
        .collect();
    notes.push(format!(
        "{} minus its noise floor (control α_B = α_A: {})",
        quantity.name(),
        if floor.is_empty() {
            "not run".into()
        } else {
            floor.join("; ")
        }
    ));
    evaluate_all(ms, Target::Above(0.0), notes.join("; "))
}

/// `steady`: every point reached its steady state.
fn steady(pts: &[PointResult], vary: &[String]) -> Evaluation {
    let ones: Vec<One> = pts
        .iter()
        .map(|p| match p.stationary {
            Some(true) => One::Pass,
            _ => One::Unclear,
        })
        .collect();
    Evaluation {
        outcome: combine(&ones),
        ours: pts
            .iter()
            .map(|p| {
                format!(
                    "{}{}",
                    colon_prefix(&short(p, vary)),
                    match p.stationary {
                        Some(true) => "steady",
                        Some(false) => "not steady within run.max_warmup",
                        None => "not measured (fixed warm-up)",
                    }
                )
            })
            .collect::<Vec<_>>()
            .join("; "),
        note: "a steady state is the paper's reason for a finite centre of mass; a point not steady within its ceiling leaves the claim open (it does not show divergence)".into(),
    }
}

/// `accelerating`: first differences and slope changes > 0 along each group.
fn accelerating(
    pts: &[PointResult],
    quantity: Quantity,
    along: &str,
    group_by: &[String],
) -> Evaluation {
    let ss = derive::series(pts, along, &keys(group_by), |p| quantity.of(p));
    let mut ms = Vec::new();
    for s in &ss {
        let g = series_label(s, group_by);
        for i in 1..s.x.len() {
            let (a, b) = (s.y[i - 1], s.y[i]);
            ms.push((
                format!("{g} Δ {}→{}", s.x[i - 1], s.x[i]),
                Estimate::new(
                    b.value - a.value,
                    (a.stderr.powi(2) + b.stderr.powi(2)).sqrt(),
                ),
            ));
        }
        for i in 2..s.x.len() {
            // Slope change on a possibly uneven grid.
            let (x0, x1, x2) = (s.x[i - 2], s.x[i - 1], s.x[i]);
            let (y0, y1, y2) = (s.y[i - 2], s.y[i - 1], s.y[i]);
            let (h1, h2) = (x1 - x0, x2 - x1);
            let v = (y2.value - y1.value) / h2 - (y1.value - y0.value) / h1;
            let e = ((y2.stderr / h2).powi(2)
                + (y1.stderr * (1.0 / h1 + 1.0 / h2)).powi(2)
                + (y0.stderr / h1).powi(2))
            .sqrt();
            ms.push((format!("{g} slope change at {x1}"), Estimate::new(v, e)));
        }
    }
    evaluate_all(
        ms,
        Target::Above(0.0),
        format!(
            "{} rising ever faster along {}: first differences and slope changes > 0",
            quantity.name(),
            short_key(along)
        ),
    )
}

/// `min_at_crossing`: each group's minimum lies at its crossing, to the grid spacing.
fn min_at_crossing(
    pts: &[PointResult],
    quantity: Quantity,
    along: &str,
    group_by: &[String],
) -> Evaluation {
    let cs = derive::critical(pts, along, &keys(group_by));
    let qs = derive::series(pts, along, &keys(group_by), |p| quantity.of(p));
    let mut ms = Vec::new();
    let mut ones = Vec::new();
    let mut notes = Vec::new();
    for ((s, c), q) in cs.iter().zip(&qs) {
        let g = series_label(s, group_by);
        let Some(c) = c else {
            ones.push(One::Unclear);
            notes.push(format!("{g}: no crossing in range"));
            continue;
        };
        let Some(i) = (0..q.x.len()).min_by(|&a, &b| q.y[a].value.total_cmp(&q.y[b].value)) else {
            continue;
        };
        // The minimum is only known to a grid point: the tolerance is the grid
        // spacing beside it (the farther neighbour).
        let h = [i.checked_sub(1), Some(i + 1)]
            .iter()
            .flatten()
            .filter_map(|&j| q.x.get(j).map(|x| (x - q.x[i]).abs()))
            .fold(0.0, f64::max);
        let d = Estimate::new(q.x[i] - c.x, c.stderr);
        ones.push(judge(d, Target::Near(0.0, h)));
        ms.push((format!("{g} argmin − crossing"), d));
        notes.push(format!(
            "{g}: min {} {} at {}, crossing {}; grid spacing {h}",
            quantity.name(),
            pm(q.y[i]),
            q.x[i],
            pm(Estimate::new(c.x, c.stderr))
        ));
    }
    Evaluation {
        outcome: combine(&ones),
        ours: list(&ms),
        note: notes.join("; "),
    }
}

/// A crossing as a measurement whose ±kσ interval covers the whole bracket between the
/// two grid points (issue 15: no interpolation across a jump): σ is the interpolated
/// crossing's error and the bracket's farther end / k, in quadrature. Narrowing it needs
/// a finer grid around the crossing, not a better fit.
pub fn bracketed(c: &derive::Crossing, s: &Series) -> Estimate {
    let (x1, x2) = (s.x[c.lo], *s.x.get(c.lo + 1).unwrap_or(&s.x[c.lo]));
    let half = (c.x - x1).abs().max((x2 - c.x).abs()) / SIGMAS;
    Estimate::new(c.x, c.stderr.hypot(half))
}

/// A curve without a sign change: a failure if every point is clearly on one side.
pub fn no_crossing(s: &Series) -> One {
    let above = s.y.iter().all(|e| e.value - SIGMAS * e.stderr > 0.0);
    let below = s.y.iter().all(|e| e.value + SIGMAS * e.stderr < 0.0);
    if above || below {
        One::Fail
    } else {
        One::Unclear
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_location_on_a_grid_keeps_its_quantisation_error() {
        // Four replicas on the same bin: spread 0, error step/√12.
        let e = on_grid(Estimate::new(11.25, 0.0), 0.25);
        assert!(
            (e.stderr - 0.25 / 12f64.sqrt()).abs() < 1e-15,
            "{}",
            e.stderr
        );
        // A spread far above the step is barely changed.
        let e = on_grid(Estimate::new(1.0, 1.0), 0.01);
        assert!((e.stderr - 1.0).abs() < 1e-5);
    }

    #[test]
    fn judgements_at_two_standard_errors() {
        let e = Estimate::new;
        assert_eq!(judge(e(1.0, 0.4), Target::Above(0.0)), One::Pass);
        assert_eq!(judge(e(1.0, 0.6), Target::Above(0.0)), One::Unclear);
        assert_eq!(judge(e(-1.0, 0.4), Target::Above(0.0)), One::Fail);
        assert_eq!(judge(e(-1.0, 0.4), Target::Below(0.0)), One::Pass);
        assert_eq!(judge(e(1.0, 0.4), Target::Below(0.0)), One::Fail);
        assert_eq!(judge(e(1.0, 0.6), Target::Below(0.0)), One::Unclear);
        // ≈: the whole ±2σ interval inside [v − tol, v + tol] passes …
        assert_eq!(judge(e(1.18, 0.01), Target::Near(1.17, 0.05)), One::Pass);
        // … the interval reaching past the edge is unclear (the old rule passed it) …
        assert_eq!(judge(e(1.2, 0.01), Target::Near(1.17, 0.05)), One::Unclear);
        // … and one wholly outside fails.
        assert_eq!(judge(e(1.3, 0.01), Target::Near(1.17, 0.05)), One::Fail);
        assert_eq!(judge(e(1.2, 0.1), Target::Near(1.17, 0.05)), One::Unclear);
        assert_eq!(
            judge(e(f64::NAN, 0.1), Target::Near(1.0, 0.05)),
            One::Unclear
        );
        assert_eq!(judge(e(1.0, f64::NAN), Target::Above(0.0)), One::Unclear);
        assert_eq!(combine(&[One::Pass, One::Unclear]), Outcome::Inconclusive);
        assert_eq!(combine(&[One::Pass, One::Fail]), Outcome::NotReproduced);
        assert_eq!(combine(&[One::Pass, One::Pass]), Outcome::Reproduced);
        assert_eq!(combine(&[]), Outcome::Inconclusive);
    }

    /// Issue 15: fig7's Z_B/Z_A = 1.069 ± 0.019 against "≈ 1 (±0.05)" was "reproduced"
    /// under |d| ≤ tol + 2σ. Its interval [1.031, 1.107] leaves the allowed region.
    #[test]
    fn a_result_outside_the_tolerance_band_is_not_reproduced() {
        let m = Estimate::new(1.069, 0.019);
        assert_eq!(judge(m, Target::Near(1.0, 0.05)), One::Unclear);
        assert_ne!(
            combine(&[judge(m, Target::Near(1.0, 0.05))]),
            Outcome::Reproduced
        );
        // The same value with a small error bar fails outright.
        assert_eq!(
            judge(Estimate::new(1.069, 0.005), Target::Near(1.0, 0.05)),
            One::Fail
        );
    }

    /// Property over σ: growing the error bar of a measurement never turns a failure (or
    /// an unclear result) into a pass, for every kind of target.
    #[test]
    fn a_growing_error_bar_never_turns_a_failure_into_a_pass() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let rank = |o: One| match o {
            One::Fail => 0,
            One::Unclear => 1,
            One::Pass => 2,
        };
        let mut seen = [0usize; 3];
        for _ in 0..20_000 {
            let v: f64 = rng.gen_range(-2.0..2.0);
            let t = match rng.gen_range(0..3) {
                0 => Target::Above(rng.gen_range(-1.0..1.0)),
                1 => Target::Below(rng.gen_range(-1.0..1.0)),
                _ => Target::Near(rng.gen_range(-1.0..1.0), rng.gen_range(0.0..0.5)),
            };
            let s1: f64 = rng.gen_range(0.0..1.0);
            let s2 = s1 + rng.gen_range(0.0..1.0);
            let (a, b) = (
                judge(Estimate::new(v, s1), t),
                judge(Estimate::new(v, s2), t),
            );
            seen[rank(a)] += 1;
            // Never Fail → Pass or Unclear → Pass; never Pass → Fail.
            if a != One::Pass {
                assert_ne!(b, One::Pass, "{v} ± {s1} → ± {s2} vs {t:?}: {a:?} → {b:?}");
            }
            if a == One::Pass {
                assert_ne!(b, One::Fail, "{v} ± {s1} → ± {s2} vs {t:?}");
            }
        }
        // The sample exercised every outcome.
        assert!(seen.iter().all(|&n| n > 1000), "{seen:?}");
    }

    #[test]
    fn the_reference_claims_file_parses() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/paper-claims.toml");
        let c: ClaimsFile = toml::from_str(&std::fs::read_to_string(&p).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(c.claim.len() >= 15);
        for cl in &c.claim {
            for r in &cl.readings {
                assert!(
                    c.reading.iter().any(|x| &x.name == r),
                    "{}: reading {r}",
                    cl.id
                );
            }
        }
    }
}
