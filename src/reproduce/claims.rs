//! The claims file (`reference/paper-claims.toml`) and the checks that turn a sweep's
//! results into a verdict per claim: every check reduces the results to measurements
//! (value ± stderr) and compares each with the paper's target at two standard errors.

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
    pub check: Check,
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
    /// Slope of T_A(z) for z in [from, to] has the sign `sign`.
    TemperatureSlope { from: f64, to: f64, sign: f64 },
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

#[derive(Debug, Clone, Copy)]
enum Target {
    Above(f64),
    Below(f64),
    Near(f64, f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum One {
    Pass,
    Fail,
    Unclear,
}

fn judge(m: Estimate, t: Target) -> One {
    let k = SIGMAS * m.stderr;
    if !m.value.is_finite() {
        return One::Unclear;
    }
    match t {
        Target::Above(v) if m.value - k > v => One::Pass,
        Target::Above(v) if m.value + k < v => One::Fail,
        Target::Below(v) if m.value + k < v => One::Pass,
        Target::Below(v) if m.value - k > v => One::Fail,
        Target::Near(v, tol) => {
            let d = (m.value - v).abs();
            if d > tol + k {
                One::Fail
            } else if k <= tol {
                One::Pass
            } else {
                One::Unclear
            }
        }
        _ => One::Unclear,
    }
}

fn combine(ones: &[One]) -> Outcome {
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

pub fn read_profiles(path: &Path) -> Result<Profiles, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    // `#` lines: files written before the units moved into the header (`reference/`).
    let body: String = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n");
    let mut r = csv::Reader::from_reader(body.as_bytes());
    let head: Vec<String> = r
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .iter()
        .map(|h| crate::observe::output::column_key(h).to_string())
        .collect();
    let col = |name: &str| head.iter().position(|h| h == name);
    let species: Vec<String> = head
        .iter()
        .filter_map(|h| h.strip_prefix("n_").filter(|s| !s.ends_with("_err")))
        .map(String::from)
        .collect();
    let mut p = Profiles {
        n: vec![vec![]; species.len()],
        t: vec![vec![]; species.len()],
        ..Default::default()
    };
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let f = |i: Option<usize>| -> Result<f64, String> {
            let i = i.ok_or_else(|| format!("{}: missing column", path.display()))?;
            rec.get(i)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| format!("{}: row {}: bad number", path.display(), line + 1))
        };
        p.z.push(f(col("z"))?);
        for (k, s) in species.iter().enumerate() {
            p.n[k].push(Estimate::new(
                f(col(&format!("n_{s}")))?,
                f(col(&format!("n_{s}_err")))?,
            ));
            p.t[k].push(Estimate::new(
                f(col(&format!("T_{s}")))?,
                f(col(&format!("T_{s}_err")))?,
            ));
        }
        if species.len() >= 2 {
            let name = format!("T_{}_over_T_{}", species[1], species[0]);
            p.ratio.push(Estimate::new(
                f(col(&name))?,
                f(col(&format!("{name}_err")))?,
            ));
        }
    }
    if p.z.len() < 2 || species.len() < 2 {
        return Err(format!(
            "{}: needs two species and two bins",
            path.display()
        ));
    }
    Ok(p)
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

fn profile_check(
    pts: &[PointResult],
    vary: &[String],
    check: &Check,
) -> Result<Evaluation, String> {
    let mut ms: Vec<(String, Estimate)> = Vec::new();
    let mut target = Target::Above(0.0);
    let mut notes: Vec<String> = Vec::new();
    let mut extra: Vec<One> = Vec::new();
    for p in pts {
        let pr = read_profiles(&p.dir.join("profiles.csv"))?;
        let label = short(p, vary);
        let lab = |s: &str| {
            if label.is_empty() {
                s.to_string()
            } else {
                format!("{label} {s}")
            }
        };
        match check {
            Check::DensityPeak { z, z_tol, n, n_tol } => {
                let b = pr.peak(|b| pr.total(b).value);
                let zp = Estimate::new(pr.z[b], pr.dz());
                let np = pr.total(b);
                extra.push(judge(zp, Target::Near(*z, *z_tol)));
                extra.push(judge(np, Target::Near(*n, *n_tol)));
                ms.push((lab("z_max"), zp));
                ms.push((lab("n_max"), np));
                notes.push(
                    "peak of a 5-bin moving average of n_A + n_B; z error = bin width".into(),
                );
            }
            Check::PeakOrder => {
                let ba = pr.peak(|b| pr.n[0][b].value);
                let bb = pr.peak(|b| pr.n[1][b].value);
                let d = Estimate::new(pr.z[bb] - pr.z[ba], pr.dz() * 2f64.sqrt());
                target = Target::Below(0.0);
                ms.push((lab("z_max,B − z_max,A"), d));
            }
            Check::TemperatureSlope { from, to, sign } => {
                let s = pr
                    .slope(&pr.t[0], *from, *to)
                    .ok_or_else(|| format!("fewer than 3 bins in z ∈ [{from}, {to}]"))?;
                target = if *sign > 0.0 {
                    Target::Above(0.0)
                } else {
                    Target::Below(0.0)
                };
                ms.push((lab("dT_A/dz"), s));
            }
            Check::RatioFlat { from, to, tol } => {
                let s = pr
                    .slope(&pr.ratio, *from, *to)
                    .ok_or_else(|| format!("fewer than 3 bins in z ∈ [{from}, {to}]"))?;
                let sel: Vec<Estimate> =
                    pr.z.iter()
                        .zip(&pr.ratio)
                        .filter(|(z, _)| **z >= *from && **z <= *to)
                        .map(|(_, e)| *e)
                        .collect();
                // Bins without a defined ratio (NaN: too few samples) have no say.
                let sel: Vec<Estimate> = sel.into_iter().filter(|e| e.value.is_finite()).collect();
                let mean = sel.iter().map(|e| e.value).sum::<f64>() / sel.len() as f64;
                let rel = Estimate::new(
                    s.value * (to - from) / mean,
                    s.stderr * (to - from) / mean.abs(),
                );
                target = Target::Near(0.0, *tol);
                ms.push((lab("relative change of T_B/T_A"), rel));
                notes.push(format!("mean T_B/T_A there {mean:.3}"));
            }
            Check::DensityBelow { from, value } => {
                let b = (0..pr.z.len())
                    .filter(|&b| pr.z[b] >= *from)
                    .max_by(|&a, &c| pr.total(a).value.total_cmp(&pr.total(c).value))
                    .ok_or_else(|| format!("no bins above z = {from}"))?;
                target = Target::Below(*value);
                ms.push((lab(&format!("max n at z ≥ {from}")), pr.total(b)));
            }
            Check::ColderB { min_density } => {
                target = Target::Below(1.0);
                // n_B rescaled by N_A/N_B (as in the paper's Fig. 1), so that a tracer
                // species' bins qualify where it is as present as A.
                let sum = |k: usize| pr.n[k].iter().map(|e| e.value).sum::<f64>();
                let scale = sum(0) / sum(1).max(f64::MIN_POSITIVE);
                let bins: Vec<usize> = (0..pr.z.len())
                    .filter(|&b| {
                        pr.n[0][b].value >= *min_density
                            && pr.n[1][b].value * scale >= *min_density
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
                notes.push(format!(
                    "{}{} of {} bins with n_A, n_B ≥ {min_density} have T_B/T_A ≥ 1; worst at z = {:.2}",
                    if label.is_empty() { String::new() } else { format!("{label}: ") },
                    above,
                    bins.len(),
                    pr.z[worst]
                ));
                for &b in &bins {
                    extra.push(judge(pr.ratio[b], Target::Below(1.0)));
                }
                ms.push((lab("worst bin T_B/T_A"), pr.ratio[worst]));
            }
            Check::Sandwich => {
                let (lo, hi) = (pr.quantile(0, 0.25), pr.quantile(0, 0.75));
                target = Target::Above(0.25);
                ms.push((lab("B below A's lower quartile"), pr.fraction(1, lo, false)));
                ms.push((lab("B above A's upper quartile"), pr.fraction(1, hi, true)));
                notes.push(format!(
                    "A's quartiles z = {lo:.2}, {hi:.2}; 0.25 each if B were distributed like A"
                ));
            }
            _ => unreachable!("not a profile check"),
        }
    }
    // Checks with several judgements per point (every bin, both peak coordinates)
    // collected them in `extra`; the rest judge what they report.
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

/// Evaluate one claim on the results of its sweep.
pub fn evaluate(claim: &Claim, all: &[PointResult]) -> Result<Evaluation, String> {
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
        } => {
            let ss = derive::series(&pts, along, &keys(group_by), |p| quantity.of(p));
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
            let t = if *sign > 0.0 {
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
        Check::Crossing {
            along,
            group_by,
            value,
            tol,
        } => {
            let cs = derive::critical(&pts, along, &keys(group_by));
            let mut ms = Vec::new();
            let mut ones = Vec::new();
            let mut notes = Vec::new();
            for (s, c) in &cs {
                let g = series_label(s, group_by);
                match c {
                    Some(c) => {
                        let e = Estimate::new(c.x, c.stderr);
                        ones.push(judge(e, Target::Near(*value, *tol)));
                        ms.push((g, e));
                    }
                    None => {
                        ones.push(no_crossing(s));
                        notes.push(format!(
                            "{}no crossing of Z_B − Z_A in {} ∈ [{}, {}]",
                            if g.is_empty() {
                                String::new()
                            } else {
                                format!("{g}: ")
                            },
                            short_key(along),
                            s.x.first().unwrap_or(&f64::NAN),
                            s.x.last().unwrap_or(&f64::NAN)
                        ));
                    }
                }
            }
            notes.push("linear interpolation of Z_B − Z_A between the bracketing points; ± adds to their errors the grid error (the shift a parabola through a third neighbouring point gives)".into());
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
        Check::CrossingExists {
            along,
            group_by,
            below,
        } => {
            let cs = derive::critical(&pts, along, &keys(group_by));
            let mut ms = Vec::new();
            let mut ones = Vec::new();
            for (s, c) in &cs {
                match c {
                    Some(c) => {
                        let e = Estimate::new(c.x, c.stderr);
                        ones.push(match below {
                            Some(b) => judge(e, Target::Below(*b)),
                            None => One::Pass,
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
        Check::CrossingTrend {
            along,
            group_by,
            sign,
        } => {
            let cs = derive::critical(&pts, along, &[group_by.as_str()]);
            let found: Vec<(f64, Estimate)> = cs
                .iter()
                .filter_map(|(s, c)| c.map(|c| (s.group[0], Estimate::new(c.x, c.stderr))))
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
            let t = if *sign > 0.0 {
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
        c => profile_check(&pts, &vary, c)?,
    })
}

/// A curve without a sign change: a failure if every point is clearly on one side.
fn no_crossing(s: &Series) -> One {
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
    fn judgements_at_two_standard_errors() {
        let e = Estimate::new;
        assert_eq!(judge(e(1.0, 0.4), Target::Above(0.0)), One::Pass);
        assert_eq!(judge(e(1.0, 0.6), Target::Above(0.0)), One::Unclear);
        assert_eq!(judge(e(-1.0, 0.4), Target::Above(0.0)), One::Fail);
        assert_eq!(judge(e(1.2, 0.01), Target::Near(1.17, 0.05)), One::Pass);
        assert_eq!(judge(e(1.3, 0.01), Target::Near(1.17, 0.05)), One::Fail);
        // Consistent, but the error bar is wider than the tolerance.
        assert_eq!(judge(e(1.2, 0.1), Target::Near(1.17, 0.05)), One::Unclear);
        assert_eq!(combine(&[One::Pass, One::Unclear]), Outcome::Inconclusive);
        assert_eq!(combine(&[One::Pass, One::Fail]), Outcome::NotReproduced);
        assert_eq!(combine(&[One::Pass, One::Pass]), Outcome::Reproduced);
        assert_eq!(combine(&[]), Outcome::Inconclusive);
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
