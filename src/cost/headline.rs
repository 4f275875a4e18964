//! The speed headline, with one definition (issue 19), and the frontier and the
//! recommendation computed by the same function. Everything here is a function of what
//! `cost.json` holds, so that `nutcracker report DIR` recomputes it from a finished study.
//!
//! Definition: for a total error ε on Z_B/Z_A (statistical ⊕ soft-contact bias),
//! ratio = CPU_DEM(ε) / CPU_EDMD(ε), with
//! - CPU_EDMD(ε) = (EDMD CPU s per time unit) × (warm-up + (C_EDMD/ε)²), no bias (the
//!   EDMD is the reference; TC's t_c is tested separately);
//! - the DEM's bias bound b(kn) = B sqrt(kn_base/kn), B = |slope| + 2σ_slope of the
//!   weighted fit of Z_B/Z_A against sqrt(kn_base/kn); kn the smallest ≥ kn_base with
//!   b ≤ ε/√2; σ = sqrt(ε² − b²);
//! - CPU_DEM(ε) = (CPU s per step of the measured run nearest in kn) × (steps per time
//!   unit at that kn: dt ∝ t_c ∝ 1/sqrt(kn)) × (warm-up + (C_DEM/σ)²);
//! - C_EDMD = σ sqrt(t) of the EDMD's long prefixes (the 1/sqrt(t) law, blocks ≥ the
//!   correlation time); C_DEM = C_EDMD × k, k = (median σ sqrt(t) of the DEM's runs at
//!   kn ≥ kn_base and ≥ gen's steps per contact) / (σ sqrt(t) of the EDMD prefix of the
//!   nearest length), both errors calibrated to the reference's plateau: both methods
//!   measured the same way, on windows of the same length. The DEM has no run long
//!   enough for its own law.
//!
//! Errors: a block error from B blocks is uncertain by 1/sqrt(2(B − 1)) (relative); a
//! median of n by 1.25× that / sqrt(n). The ratio's error combines, in quadrature, its
//! changes under ±1σ of k, of C_EDMD and of the slope.

pub use super::ErrorConstant;
use super::{
    fit, ratio_name, CostStudy, Entry, Fitted, FrontierRow, Headline, Recommendation, Study,
};
use crate::base::EngineId;
use crate::observe::stats::Estimate;

/// Relative error of a block standard error from `b` blocks.
fn block_rel_err(b: f64) -> f64 {
    1.0 / (2.0 * (b - 1.0)).max(1.0).sqrt()
}

/// The EDMD side: its constant, rate, warm-up and the law's lower time limit.
struct Edmd {
    c: f64,
    c_err: f64,
    /// Blocks of the EDMD runs.
    blocks: f64,
    rate: f64,
    warmup: f64,
    t_min: f64,
    reference: Estimate,
    /// Calibrated σ sqrt(t) of each done prefix: (sampling, C).
    short: Vec<(f64, f64)>,
}

/// One DEM engine's measured inputs.
struct Dem {
    engine: EngineId,
    kn0: f64,
    spc0: f64,
    /// dt at (kn0, spc0).
    dt0: f64,
    warmup: f64,
    /// (kn, CPU s per step) of its done runs.
    per_step: Vec<(f64, f64)>,
    k: f64,
    k_err: f64,
    /// Sampling of the runs k rests on, and how many.
    window: f64,
    runs: usize,
    slope: f64,
    slope_err: f64,
    how_bias: &'static str,
    spc_runs: Vec<(f64, Estimate)>,
}

/// What the DEM needs for total error ε.
pub struct DemCost {
    pub kn: f64,
    pub steps_per_contact: f64,
    pub bias: f64,
    pub sampling: f64,
    pub cpu: f64,
    pub per_time_unit: f64,
}

use super::median;

fn edmd(c: &CostStudy, rname: &str) -> Option<Edmd> {
    let law = c.laws.iter().find(|l| l.quantity == rname)?;
    let pre: Vec<&Entry> = c
        .entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
    let longest = pre
        .iter()
        .max_by(|a, b| a.sampling.total_cmp(&b.sampling))?;
    let blocks = if c.reference_blocks > 0 {
        c.reference_blocks as f64
    } else {
        crate::scene::Scene::load(std::path::Path::new(&c.scene_file), &c.reference_sets)
            .map(|s| s.run.blocks as f64)
            .unwrap_or(10.0)
    };
    let lc = law.law.as_ref()?.c;
    Some(Edmd {
        c: lc,
        c_err: lc * block_rel_err(blocks),
        blocks,
        rate: longest.cpu_per_time_unit()?,
        warmup: longest.warmup,
        t_min: law.t_min,
        reference: longest.quantity(rname)?.value,
        short: pre
            .iter()
            .filter_map(|e| {
                Some((
                    e.sampling,
                    e.quantity(rname)?.value.stderr * e.sampling.sqrt(),
                ))
            })
            .collect(),
    })
}

fn dem(c: &CostStudy, ed: &Edmd, engine: EngineId, rname: &str) -> Option<Dem> {
    let mine = |e: &&Entry| e.method == engine && e.status.done();
    let probe = c
        .entries
        .iter()
        .find(|e| e.method == engine && e.study == Study::Probe)?;
    let (kn0, spc0) = (probe.kn?, probe.steps_per_contact?);
    let base =
        c.entries.iter().filter(mine).find(|e| {
            e.study == Study::Kn && e.kn == Some(kn0) && e.steps_per_contact == Some(spc0)
        });
    let dt0 = base.and_then(|b| b.dt).or(probe.dt)?;
    let runs: Vec<&Entry> = c
        .entries
        .iter()
        .filter(mine)
        .filter(|e| matches!(e.study, Study::Kn | Study::Dt))
        .collect();
    let per_step = runs
        .iter()
        .chain(std::iter::once(&probe))
        .filter_map(|e| {
            let s = e.dem_steps.filter(|&s| s > 0)?;
            Some((e.kn?, e.cpu_seconds? / s as f64))
        })
        .collect();
    let alike: Vec<&&Entry> = runs
        .iter()
        .filter(|e| {
            e.kn.is_some_and(|k| k >= kn0)
                && e.steps_per_contact.unwrap_or(0.0) >= crate::engines::deck::MIN_STEPS_PER_CONTACT
        })
        .collect();
    let cs: Vec<f64> = alike
        .iter()
        .filter_map(|e| Some(e.quantity(rname)?.value.stderr * e.sampling.sqrt()))
        .collect();
    let n = cs.len();
    let med = median(cs)?;
    let window = median(alike.iter().map(|e| e.sampling).collect())?;
    // The EDMD prefix nearest in length, measured the same way.
    let &(_, ce_short) = ed.short.iter().min_by(|a, b| {
        (a.0 / window)
            .ln()
            .abs()
            .total_cmp(&(b.0 / window).ln().abs())
    })?;
    let k = med / ce_short;
    let b_dem = super::report::blocks_of(c);
    let k_err =
        k * (1.25 * block_rel_err(b_dem) / (n as f64).sqrt()).hypot(block_rel_err(ed.blocks));
    let ex = c
        .extrapolations
        .iter()
        .find(|x| x.method == Fitted::Engine(engine) && x.quantity == rname)
        .and_then(|x| x.line);
    let (slope, slope_err, how_bias) = match (ex, base.and_then(|b| b.dist(rname))) {
        (Some(l), _) => (
            l.slope.value.abs() + 2.0 * l.slope.stderr,
            l.slope.stderr,
            "B = |slope| + 2σ of the weighted fit against sqrt(kn_base/kn)",
        ),
        (None, Some(d)) => (
            d.value.value.abs() + 2.0 * d.value.stderr,
            d.value.stderr,
            "B = |distance| + 2σ of the base run (no fit: one stiffness)",
        ),
        _ => return None,
    };
    let spc_runs = runs
        .iter()
        .filter(|e| e.kn == Some(kn0))
        .filter_map(|e| Some((e.steps_per_contact?, e.quantity(rname)?.value)))
        .collect();
    Some(Dem {
        engine,
        kn0,
        spc0,
        dt0,
        warmup: base.map_or(probe.warmup, |b| b.warmup),
        per_step,
        k,
        k_err,
        window,
        runs: n,
        slope,
        slope_err,
        how_bias,
        spc_runs,
    })
}

impl Dem {
    /// Timestep: the smallest measured steps per contact ≥ gen's limit whose ratio differs
    /// from the finest one's by |Δ| + 2σ_Δ ≤ ε/4; else the base's.
    fn steps_per_contact(&self, eps: f64) -> f64 {
        let Some(&(_, f)) = self.spc_runs.iter().max_by(|a, b| a.0.total_cmp(&b.0)) else {
            return self.spc0;
        };
        self.spc_runs
            .iter()
            .filter(|(s, _)| *s >= crate::engines::deck::MIN_STEPS_PER_CONTACT)
            .filter(|(_, q)| {
                (q.value - f.value).abs() + 2.0 * q.stderr.hypot(f.stderr) <= eps / 4.0
            })
            .map(|p| p.0)
            .min_by(f64::total_cmp)
            .unwrap_or(self.spc0)
    }

    /// CPU seconds per step of the measured run nearest in kn (first of equals).
    fn cpu_per_step(&self, kn: f64) -> Option<f64> {
        let d = |k: f64| (kn / k).ln().abs();
        self.per_step
            .iter()
            .min_by(|a, b| d(a.0).total_cmp(&d(b.0)))
            .map(|p| p.1)
    }

    fn cost(&self, eps: f64, c_dem: f64, slope: f64) -> Option<DemCost> {
        let target = eps / std::f64::consts::SQRT_2;
        let kn = (self.kn0 * (slope / target).powi(2)).max(self.kn0);
        let bias = slope * (self.kn0 / kn).sqrt();
        let sigma = (eps * eps - bias * bias).max(0.0).sqrt();
        let t = fit::time_for(c_dem, sigma);
        let spc = self.steps_per_contact(eps);
        let dt = self.dt0 * (self.kn0 / kn).sqrt() * self.spc0 / spc;
        let per_time_unit = self.cpu_per_step(kn)? / dt;
        Some(DemCost {
            kn,
            steps_per_contact: spc,
            bias,
            sampling: t,
            cpu: per_time_unit * (self.warmup + t),
            per_time_unit,
        })
    }
}

impl Edmd {
    fn cpu(&self, eps: f64, c: f64) -> f64 {
        self.rate * (self.warmup + fit::time_for(c, eps))
    }
}

fn engines(c: &CostStudy) -> Vec<EngineId> {
    let mut v: Vec<EngineId> = Vec::new();
    for e in &c.entries {
        if e.method.is_dem() && !v.contains(&e.method) {
            v.push(e.method);
        }
    }
    v
}

/// Round a stiffness to two significant digits for a deck.
fn kn_arg(kn: f64) -> f64 {
    let e = 10f64.powf(kn.log10().floor() - 1.0);
    (kn / e).ceil() * e
}

fn headline_of(c: &CostStudy, ed: &Edmd, d: &Dem, eps: f64, rname: &str) -> Option<Headline> {
    let ratio = |k: f64, ce: f64, slope: f64| -> Option<f64> {
        Some(d.cost(eps, k * ce, slope)?.cpu / ed.cpu(eps, ce))
    };
    let dc = d.cost(eps, d.k * ed.c, d.slope)?;
    let r = ratio(d.k, ed.c, d.slope)?;
    let half = |a: Option<f64>, b: Option<f64>| Some((a? - b?) / 2.0);
    let err = [
        half(
            ratio(d.k + d.k_err, ed.c, d.slope),
            ratio(d.k - d.k_err, ed.c, d.slope),
        )?,
        half(
            ratio(d.k, ed.c + ed.c_err, d.slope),
            ratio(d.k, ed.c - ed.c_err, d.slope),
        )?,
        half(
            ratio(d.k, ed.c, d.slope + d.slope_err),
            ratio(d.k, ed.c, (d.slope - d.slope_err).max(0.0)),
        )?,
    ]
    .iter()
    .fold(0.0f64, |a, x| a.hypot(*x));
    let c_dem = d.k * ed.c;
    let c_dem_err = c_dem * (d.k_err / d.k).hypot(ed.c_err / ed.c);
    Some(Headline {
        engine: d.engine,
        kn: dc.kn,
        steps_per_contact: dc.steps_per_contact,
        accuracy: eps,
        dem_sampling: dc.sampling,
        dem_cpu: dc.cpu,
        edmd_cpu: ed.cpu(eps, ed.c),
        ratio: r,
        per_time_unit_ratio: dc.per_time_unit / ed.rate,
        how: format!(
            "total error ε = {eps:.3e} on {rname} (the reference's own error), statistical ⊕ bias; DEM at kn = {:.2e} (bias bound {:.2e} ≤ ε/√2, {}: B = {:.3} ± {:.3}), t = (C/σ)², σ = sqrt(ε² − bias²); C_edmd = {:.3} ± {:.3} (1/sqrt(t) law of the long prefixes), C_{} = {:.3} ± {:.3} = C_edmd × {:.3} ± {:.3} (median of {} runs of {:.0} units against the EDMD prefix of the nearest length, errors calibrated alike); CPU s per time unit: EDMD {:.3e}, DEM {:.3e} (per step of its nearest-kn run × steps at this kn)",
            dc.kn, dc.bias, d.how_bias, d.slope, d.slope_err, ed.c, ed.c_err, d.engine, c_dem, c_dem_err, d.k, d.k_err, d.runs, d.window, ed.rate, dc.per_time_unit
        ),
        ratio_err: err,
        bias_bound: dc.bias,
        edmd_sampling: fit::time_for(ed.c, eps),
        c_edmd: ed.c,
        c_edmd_err: ed.c_err,
        c_dem,
        c_dem_err,
        command: command(c),
        line: String::new(),
    })
    .map(|mut h| {
        h.line = line(&h, &c.species);
        h
    })
}

/// The command that reproduces a study's runs (then `nutcracker report DIR` redoes this
/// analysis from its cost.json).
pub fn command(c: &CostStudy) -> String {
    let mut s = format!("nutcracker cost {} --out DIR", c.scene_file);
    for x in &c.command_sets {
        s.push_str(&format!(" --set {x}"));
    }
    if let Some(e) = c
        .entries
        .iter()
        .find(|e| e.method.is_dem() && e.study == Study::Kn)
    {
        s.push_str(&format!(
            " --dem-warmup {} --dem-sampling {}",
            e.warmup, e.sampling
        ));
    }
    s.push_str(&format!(" --budget {}", c.budget));
    s
}

fn recommendation(ed: &Edmd, d: &Dem, eps: f64) -> Option<Recommendation> {
    let dc = d.cost(eps, d.k * ed.c, d.slope)?;
    let kn = kn_arg(dc.kn);
    Some(Recommendation {
        engine: d.engine,
        accuracy: eps,
        kn: dc.kn,
        steps_per_contact: dc.steps_per_contact,
        bias_bound: dc.bias,
        sampling: dc.sampling,
        cpu_seconds: Some(dc.cpu),
        gen_args: format!(
            "--set dem.kn={kn:e} --set dem.steps_per_contact={}",
            dc.steps_per_contact
        ),
        how: format!(
            "total error ε: bias bound B·sqrt(kn_base/kn) ≤ ε/√2 ({}), σ = sqrt(ε² − bias²) with C = {:.3} (the EDMD's C × {:.3}, measured alike)",
            d.how_bias,
            d.k * ed.c,
            d.k
        ),
    })
}

/// Recompute the error constants, the frontier, the recommendation and the headline of a
/// study from its entries, laws and extrapolations.
pub fn refresh(c: &mut CostStudy) {
    let rname = ratio_name(&c.species);
    let Some(ed) = edmd(c, &rname) else {
        c.headline.clear();
        return;
    };
    let dems: Vec<Dem> = engines(c)
        .iter()
        .filter_map(|&e| dem(c, &ed, e, &rname))
        .collect();
    let mut constants = vec![ErrorConstant {
        method: EngineId::Edmd,
        c: ed.c,
        err: ed.c_err,
        how: "1/sqrt(t) law of the prefixes at t ≥ the correlation time × blocks".into(),
    }];
    for d in &dems {
        constants.push(ErrorConstant {
            method: d.engine,
            c: d.k * ed.c,
            err: d.k * ed.c * (d.k_err / d.k).hypot(ed.c_err / ed.c),
            how: format!(
                "C_edmd × {:.3} ± {:.3}: median σ·sqrt(t) of {} runs of {:.0} units over the EDMD prefix of the nearest length's",
                d.k, d.k_err, d.runs, d.window
            ),
        });
    }
    let mut accuracies: Vec<f64> = [4.0, 2.0, 1.0, 0.5]
        .iter()
        .map(|f| f * ed.reference.stderr)
        .collect();
    let asked = c
        .accuracy
        .or_else(|| c.recommendation.first().map(|r| r.accuracy));
    accuracies.extend(asked);
    accuracies.sort_by(|a, b| b.total_cmp(a));
    accuracies.dedup();
    c.frontier = accuracies
        .iter()
        .map(|&eps| {
            let t = fit::time_for(ed.c, eps);
            FrontierRow {
                accuracy: eps,
                edmd_sampling: t,
                edmd_cpu: ed.cpu(eps, ed.c),
                edmd_below_correlation: t < ed.t_min,
                dem: dems
                    .iter()
                    .filter_map(|d| recommendation(&ed, d, eps))
                    .collect(),
            }
        })
        .collect();
    c.recommendation = asked
        .map(|a| {
            dems.iter()
                .filter_map(|d| recommendation(&ed, d, a))
                .collect()
        })
        .unwrap_or_default();
    c.headline = dems
        .iter()
        .filter_map(|d| headline_of(c, &ed, d, ed.reference.stderr, &rname))
        .collect();
    c.error_constants = constants.iter().map(|k| (k.method, k.c)).collect();
    c.constants = constants;
    c.headline_definition = DEFINITION.into();
}

/// One line that says what the headline is.
pub const DEFINITION: &str = "DEM over EDMD CPU seconds to reach the same total error ε on Z_B/Z_A (statistical ⊕ soft-contact bias), ε = the EDMD reference's own error; the DEM at the softest kn whose bias bound (|slope| + 2σ of the fit against sqrt(kn_base/kn)) is ≤ ε/√2; both statistical constants measured alike; error from the constants' and the slope's errors";

pub use super::fmt::ratio_text;

/// The headline's one-line summary, for `compare`'s report and the cost report.
pub fn line(h: &Headline, species: &[String]) -> String {
    format!(
        "{}: {} the EDMD's CPU time for the same total error ε = {:.2e} on {} (statistical ⊕ soft-contact bias; DEM at kn = {:.2e}, t_c/{}, bias bound {:.1e}; DEM {:.3e} CPU s, EDMD {:.3e} CPU s)",
        h.engine,
        ratio_text(h.ratio, h.ratio_err),
        h.accuracy,
        ratio_name(species),
        h.kn,
        h.steps_per_contact,
        h.bias_bound,
        h.dem_cpu,
        h.edmd_cpu
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The checked-in fig1b study, recomputed: the headline follows its definition by
    /// hand, and the frontier row at the same ε is the same number.
    #[test]
    fn headline_of_fig1b_follows_its_definition_and_matches_the_frontier() {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/reference/cost/fig1b/cost.json"
        );
        let mut c: CostStudy = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        refresh(&mut c);
        let h = c
            .headline
            .iter()
            .find(|h| h.engine == EngineId::Lammps)
            .unwrap();
        let e = |l: &str| c.entries.iter().find(|e| e.label == l).unwrap();
        // By hand: B from the fit, kn for B sqrt(kn0/kn) = ε/√2, σ = ε/√2.
        let line = c
            .extrapolations
            .iter()
            .find(|x| x.method == Fitted::Engine(EngineId::Lammps) && x.quantity == "Z_B/Z_A")
            .unwrap()
            .line
            .unwrap();
        let b = line.slope.value.abs() + 2.0 * line.slope.stderr;
        let eps = e("edmd-t80000").quantity("Z_B/Z_A").unwrap().value.stderr;
        let kn = 1e5 * (b * 2f64.sqrt() / eps).powi(2);
        assert!((h.kn / kn - 1.0).abs() < 1e-12, "{} vs {kn}", h.kn);
        // C_DEM: the EDMD's law × (median of the three 450-unit runs at kn ≥ 1e5 and
        // ≥ 20 steps per contact) / (the 500-unit prefix's), errors calibrated alike.
        let cs = |l: &str| e(l).quantity("Z_B/Z_A").unwrap().value.stderr * e(l).sampling.sqrt();
        let mut d = [
            cs("lammps-kn1e5-s50"),
            cs("lammps-kn1e5-s20"),
            cs("lammps-kn1e5-s100"),
        ];
        d.sort_by(f64::total_cmp);
        let c_dem = 1.4732924293636325 * d[1] / cs("edmd-t500");
        assert!((h.c_dem / c_dem - 1.0).abs() < 1e-12);
        let base = e("lammps-kn1e5-s50");
        let per_step = base.cpu_seconds.unwrap() / base.dem_steps.unwrap() as f64;
        let dt = base.dt.unwrap() * (1e5 / kn).sqrt();
        let t = (c_dem / (eps / 2f64.sqrt())).powi(2);
        let dem_cpu = per_step / dt * (base.warmup + t);
        let ref_run = e("edmd-t80000");
        let edmd_cpu = ref_run.cpu_per_time_unit().unwrap()
            * (ref_run.warmup + (1.4732924293636325 / eps).powi(2));
        assert!((h.ratio / (dem_cpu / edmd_cpu) - 1.0).abs() < 1e-9);
        // One function: the frontier at the same ε says the same.
        let row = c.frontier.iter().find(|r| r.accuracy == eps).unwrap();
        let f = row
            .dem
            .iter()
            .find(|d| d.engine == EngineId::Lammps)
            .unwrap();
        assert_eq!(f.cpu_seconds, Some(h.dem_cpu));
        assert_eq!(row.edmd_cpu, h.edmd_cpu);
        // Its error: positive and smaller than the ratio (each input known to ≲ 50 %).
        assert!(
            h.ratio_err > 0.1 * h.ratio && h.ratio_err < h.ratio,
            "{h:?}"
        );
        assert!(h.line.contains(&ratio_text(h.ratio, h.ratio_err)));
    }
}
