//! Analysis of a cost study's runs: each run's quantities and distance from the EDMD
//! reference, the 1/sqrt(t) law, the error constants, the extrapolation to kn → ∞, the
//! frontier, the recommendation and the headline.

use super::execute::{read_summary, Rates};
use super::{
    fit, median, quantities, ratio_name, CostError, Entry, Extrapolation, FrontierRow, Headline,
    Options, Quantity, Recommendation, SamplingLaw, Study,
};
use crate::compare::{calibrate_errors, RunData};
use crate::engine;
use crate::engines::{DeckParams, Engine};
use crate::observe::stats::Estimate;
use crate::scene::Scene;
use std::path::Path;

/// What the analysis needs besides the runs.
pub(super) struct Inputs<'a> {
    pub file: &'a Path,
    /// Where the runs' directories are.
    pub runs: &'a Path,
    pub opts: &'a Options,
    pub reference: &'a Scene,
    pub dem_sets: &'a [String],
    pub kn0: f64,
    pub spc0: f64,
    pub rates: &'a Rates,
    /// The longest EDMD prefix that ran.
    pub longest: &'a Entry,
}

/// The analysis' results, in the order of [`super::CostStudy`]'s fields.
pub(super) struct Analysis {
    pub species: Vec<String>,
    pub laws: Vec<SamplingLaw>,
    pub constants: Vec<(String, f64)>,
    pub extrapolations: Vec<Extrapolation>,
    pub frontier: Vec<FrontierRow>,
    pub recommendation: Vec<Recommendation>,
    pub headline: Vec<Headline>,
    pub versions: Vec<(String, String)>,
}

pub(super) fn analyse(
    inp: &Inputs,
    entries: &mut [Entry],
    notes: &mut Vec<String>,
) -> Result<Analysis, CostError> {
    let ref_label = inp.longest.label.clone();
    let refd = RunData::load(&inp.runs.join(&ref_label))?;
    let species = refd.species.clone();
    let rname = ratio_name(&species);
    let ref_q = quantities(&refd, &refd);
    let versions = fill_entries(entries, &ref_label, &refd, &ref_q)?;
    let (laws, t_min) = sampling_laws(inp, entries, &refd, &ref_q, notes);
    let c_edmd = laws
        .iter()
        .find(|l| l.quantity == rname)
        .and_then(|l| l.law.as_ref())
        .map(|l| l.c);
    let constants = error_constants(inp, entries, &rname, c_edmd);
    let extrapolations = extrapolate(inp, entries, &ref_q);
    let facts = Facts {
        inp,
        entries,
        rname: &rname,
        constants: &constants,
        extrapolations: &extrapolations,
    };
    let ref_ratio = ref_q.iter().find(|q| q.name == rname).map(|q| q.value);
    let edmd_rate = inp.longest.cpu_per_time_unit();
    let mut accuracies: Vec<f64> = ref_ratio
        .map(|r| [4.0, 2.0, 1.0, 0.5].iter().map(|f| f * r.stderr).collect())
        .unwrap_or_default();
    if let Some(a) = inp.opts.accuracy {
        accuracies.push(a);
    }
    accuracies.sort_by(|a, b| b.total_cmp(a));
    accuracies.dedup();
    let mut frontier = Vec::new();
    if let (Some(c), Some(rate)) = (c_edmd, edmd_rate) {
        for &eps in &accuracies {
            let t = fit::time_for(c, eps);
            frontier.push(FrontierRow {
                accuracy: eps,
                edmd_sampling: t,
                edmd_cpu: rate * (inp.reference.run.warmup + t),
                edmd_below_correlation: t < t_min,
                dem: inp
                    .opts
                    .engines
                    .iter()
                    .filter_map(|&e| facts.recommend(e, eps))
                    .collect(),
            });
        }
    }
    let recommendation: Vec<Recommendation> = inp
        .opts
        .accuracy
        .map(|a| {
            inp.opts
                .engines
                .iter()
                .filter_map(|&e| facts.recommend(e, a))
                .collect()
        })
        .unwrap_or_default();
    let headline = match (ref_ratio, edmd_rate, c_edmd) {
        (Some(r), Some(rate_e), Some(ce)) => facts.headline(r.stderr, rate_e, ce, notes),
        _ => Vec::new(),
    };
    Ok(Analysis {
        species,
        laws,
        constants,
        extrapolations,
        frontier,
        recommendation,
        headline,
        versions,
    })
}

/// Each run's calibrated quantities, own errors and distance from the reference; the
/// engine versions met.
fn fill_entries(
    entries: &mut [Entry],
    ref_label: &str,
    refd: &RunData,
    ref_q: &[Quantity],
) -> Result<Vec<(String, String)>, CostError> {
    let mut versions: Vec<(String, String)> = Vec::new();
    for e in entries.iter_mut() {
        let Some(dir) = e.dir.clone() else { continue };
        let raw = RunData::load(&dir)?;
        if !versions.iter().any(|(m, _)| *m == raw.engine) {
            versions.push((raw.engine.clone(), raw.engine_version.clone()));
        }
        let mut d = raw.clone();
        if e.label != ref_label {
            calibrate_errors(&mut d, refd);
        }
        e.inflation = d.error_inflation.iter().copied().fold(1.0, f64::max);
        e.quantities = quantities(&d, &raw);
        e.profile_rel_err = super::profile_rel_err(&d);
        if let Ok(v) = read_summary(&dir) {
            if let (Some(c), Some(cpu)) =
                (v.get("collisions").and_then(|c| c.as_u64()), e.cpu_seconds)
            {
                if e.study != Study::Sampling {
                    e.collisions_per_cpu_second = Some(c as f64 / cpu.max(1e-9));
                }
            }
            if let Some(dt) = v.pointer("/deck/dt").and_then(|x| x.as_f64()) {
                e.dt = Some(dt);
            }
        }
        let comparable = matches!(e.study, Study::Kn | Study::Dt | Study::Tc);
        if comparable {
            for q in &e.quantities {
                if let Some(r) = ref_q.iter().find(|r| r.name == q.name) {
                    let err = q.value.stderr.hypot(r.value.stderr);
                    e.distance.push(Quantity {
                        name: q.name.clone(),
                        value: Estimate::new(q.value.value - r.value.value, err),
                        raw_stderr: q.raw_stderr.hypot(r.raw_stderr),
                    });
                }
            }
        }
    }
    Ok(versions)
}

/// The 1/sqrt(t) law on the prefixes' own block errors, and the time from which it is
/// expected to hold.
fn sampling_laws(
    inp: &Inputs,
    entries: &[Entry],
    refd: &RunData,
    ref_q: &[Quantity],
    notes: &mut Vec<String>,
) -> (Vec<SamplingLaw>, f64) {
    let reference = inp.reference;
    let interval = reference.run.interval;
    let tau = refd
        .plateau
        .iter()
        .flatten()
        .map(|p| {
            if p.reached {
                p.block_len as f64 * interval
            } else {
                refd.sampling_time
            }
        })
        .fold(0.0, f64::max);
    let t_min = tau * reference.run.blocks as f64;
    if tau >= refd.sampling_time / reference.run.blocks as f64 {
        notes.push(format!(
            "the reference run ({} time units) did not reach a block-error plateau with blocks shorter than the run / {}: errors and the 1/sqrt(t) constant are lower bounds",
            refd.sampling_time, reference.run.blocks
        ));
    }
    let pre: Vec<&Entry> = entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
    let mut laws = Vec::new();
    let names: Vec<String> = ref_q
        .iter()
        .map(|q| q.name.clone())
        .chain(["profile n_A".into()])
        .collect();
    for name in &names {
        let (t, s): (Vec<f64>, Vec<f64>) = pre
            .iter()
            .filter_map(|e| {
                let s = if name == "profile n_A" {
                    e.profile_rel_err
                } else {
                    e.quantity(name).map(|q| q.raw_stderr)
                };
                s.map(|s| (e.sampling, s))
            })
            .unzip();
        laws.push(SamplingLaw {
            quantity: name.clone(),
            law: fit::sqrt_law(&t, &s, t_min),
            t_min,
        });
    }
    (laws, t_min)
}

/// Per method: C = σ(ratio) sqrt(t); the EDMD's from its law, a DEM engine's the median
/// over its stiffness and timestep runs.
fn error_constants(
    inp: &Inputs,
    entries: &[Entry],
    rname: &str,
    c_edmd: Option<f64>,
) -> Vec<(String, f64)> {
    let mut constants = Vec::new();
    if let Some(c) = c_edmd {
        constants.push(("edmd".to_string(), c));
    }
    for &eng in &inp.opts.engines {
        let c = median(
            entries
                .iter()
                .filter(|e| {
                    e.method == eng.name()
                        && matches!(e.study, Study::Kn | Study::Dt)
                        && e.status.done()
                })
                .filter_map(|e| {
                    e.quantity(rname)
                        .map(|q| q.value.stderr * e.sampling.sqrt())
                })
                .collect(),
        );
        if let Some(c) = c {
            constants.push((eng.name().to_string(), c));
        }
    }
    constants
}

/// Extrapolation to kn → ∞, linear in x = sqrt(kn0 / kn) ∝ t_c, per engine and for all
/// engines together.
fn extrapolate(inp: &Inputs, entries: &[Entry], ref_q: &[Quantity]) -> Vec<Extrapolation> {
    let engines = &inp.opts.engines;
    let mut extrapolations = Vec::new();
    let mut groups: Vec<(String, Vec<&str>)> = engines
        .iter()
        .map(|e| (e.name().to_string(), vec![e.name()]))
        .collect();
    if engines.len() > 1 {
        groups.push((
            "dem (all engines)".into(),
            engines.iter().map(|e| e.name()).collect(),
        ));
    }
    for (gname, members) in &groups {
        let pts: Vec<&Entry> = entries
            .iter()
            .filter(|e| {
                members.contains(&e.method.as_str())
                    && e.study == Study::Kn
                    && e.status.done()
                    && e.steps_per_contact == Some(inp.spc0)
            })
            .collect();
        for r in ref_q {
            let (x, y): (Vec<f64>, Vec<Estimate>) = pts
                .iter()
                .filter_map(|e| Some(((inp.kn0 / e.kn?).sqrt(), e.quantity(&r.name)?.value)))
                .unzip();
            let line = fit::weighted_line(&x, &y);
            let z = line
                .map(|l| crate::observe::stats::z_score(l.intercept, r.value))
                .unwrap_or(f64::NAN);
            extrapolations.push(Extrapolation {
                method: gname.clone(),
                quantity: r.name.clone(),
                line,
                kn: pts.iter().filter_map(|e| e.kn).collect(),
                edmd: r.value,
                z,
                meets: z.abs() <= 3.0,
            });
        }
    }
    extrapolations
}

/// What recommendations and headlines are computed from.
struct Facts<'a> {
    inp: &'a Inputs<'a>,
    entries: &'a [Entry],
    rname: &'a str,
    constants: &'a [(String, f64)],
    extrapolations: &'a [Extrapolation],
}

impl Facts<'_> {
    fn constant(&self, m: &str) -> Option<f64> {
        self.constants.iter().find(|(k, _)| k == m).map(|c| c.1)
    }

    /// Bias slope bound at x = sqrt(kn0/kn): |b| + 2 σ_b from the kn fit, else from the
    /// base run's distance, scaled ∝ t_c.
    fn bias_slope(&self, eng: Engine) -> Option<(f64, &'static str)> {
        let rname = self.rname;
        let ex = self
            .extrapolations
            .iter()
            .find(|x| x.method == eng.name() && x.quantity == rname)
            .and_then(|x| x.line);
        let base = self.entries.iter().find(|e| {
            e.method == eng.name()
                && e.study == Study::Kn
                && e.kn == Some(self.inp.kn0)
                && e.status.done()
        });
        match (ex, base.and_then(|b| b.dist(rname))) {
            (Some(l), _) => Some((
                l.slope.value.abs() + 2.0 * l.slope.stderr,
                "bias bound (|slope| + 2σ) · sqrt(kn_base/kn) from the weighted fit against sqrt(kn_base/kn)",
            )),
            (None, Some(d)) => Some((
                d.value.value.abs() + 2.0 * d.value.stderr,
                "bias bound (|distance| + 2σ) of the base run, scaled ∝ t_c ∝ 1/sqrt(kn)",
            )),
            _ => None,
        }
    }

    /// Timestep: the smallest measured steps per contact ≥ gen's limit with no
    /// significant change from the finest one.
    fn steps_per_contact(&self, eng: Engine, eps: f64) -> f64 {
        let rname = self.rname;
        let dts: Vec<&Entry> = self
            .entries
            .iter()
            .filter(|e| {
                e.method == eng.name()
                    && e.kn == Some(self.inp.kn0)
                    && matches!(e.study, Study::Kn | Study::Dt)
                    && e.status.done()
            })
            .collect();
        let finest = dts.iter().max_by(|a, b| {
            a.steps_per_contact
                .unwrap_or(0.0)
                .total_cmp(&b.steps_per_contact.unwrap_or(0.0))
        });
        let mut spc = self.inp.spc0;
        if let Some(f) = finest.and_then(|f| f.quantity(rname).map(|q| q.value)) {
            // Accepted only with evidence that the change is below ε/4: |Δ| + 2σ_Δ ≤ ε/4.
            let mut ok: Vec<f64> = dts
                .iter()
                .filter(|e| {
                    e.steps_per_contact.unwrap_or(0.0)
                        >= crate::engines::deck::MIN_STEPS_PER_CONTACT
                })
                .filter(|e| {
                    e.quantity(rname).is_some_and(|q| {
                        let d = (q.value.value - f.value).abs();
                        d + 2.0 * q.value.stderr.hypot(f.stderr) <= eps / 4.0
                    })
                })
                .filter_map(|e| e.steps_per_contact)
                .collect();
            ok.sort_by(f64::total_cmp);
            if let Some(&s) = ok.first() {
                spc = s;
            }
        }
        spc
    }

    fn recommend(&self, eng: Engine, eps: f64) -> Option<Recommendation> {
        let inp = self.inp;
        let kn0 = inp.kn0;
        let c = self.constant(eng.name())?;
        let (slope, how) = self.bias_slope(eng)?;
        let spc = self.steps_per_contact(eng, eps);
        // The softest kn on a 1–2–5 grid from kn_base up whose bias bound is ≤ ε/2.
        let grid = (0..30).map(|i| [1.0, 2.0, 5.0][i % 3] * 10f64.powi(i as i32 / 3));
        let kn = grid
            .map(|g| g * 10f64.powf(kn0.log10().floor()))
            .filter(|&k| k >= kn0)
            .find(|&k| slope * (kn0 / k).sqrt() <= eps / 2.0)
            .unwrap_or(kn0 * 1e6);
        let bias = slope * (kn0 / kn).sqrt();
        let sigma = (eps * eps - bias * bias).max(0.0).sqrt();
        let t = fit::time_for(c, sigma);
        let sets = [
            inp.dem_sets.to_vec(),
            vec![
                format!("dem.kn={kn:e}"),
                format!("dem.steps_per_contact={spc}"),
            ],
        ]
        .concat();
        let cpu = Scene::load(inp.file, &sets).ok().and_then(|s| {
            let p = DeckParams::new(&s, &engine::init::initial_state(&s), true).ok()?;
            let steps_per_tu = p.interval_steps as f64 / s.run.interval;
            let per_step = inp.rates.dem(eng.name(), s.n_total(), kn, 1)?.0;
            Some(per_step * steps_per_tu * (s.run.warmup + t))
        });
        Some(Recommendation {
            engine: eng.name().into(),
            accuracy: eps,
            kn,
            steps_per_contact: spc,
            bias_bound: bias,
            sampling: t,
            cpu_seconds: cpu,
            gen_args: format!("--set dem.kn={kn:e} --set dem.steps_per_contact={spc}"),
            how: format!("{how}; statistics: σ = sqrt(ε² − bias²) with C = {c:.3} (σ·sqrt(t) of this engine's runs, errors calibrated to the reference's plateau)"),
        })
    }

    /// Headline: DEM over EDMD cost for the reference's own error on Z_B/Z_A, at a
    /// measured kn whose results all agree with the EDMD within 3σ.
    fn headline(&self, eps: f64, rate_e: f64, ce: f64, notes: &mut Vec<String>) -> Vec<Headline> {
        let inp = self.inp;
        let kn0 = inp.kn0;
        let mut headline = Vec::new();
        for &eng in &inp.opts.engines {
            let Some(cd) = self.constant(eng.name()) else {
                continue;
            };
            let mut agreeing: Vec<&Entry> = self
                .entries
                .iter()
                .filter(|e| {
                    e.method == eng.name()
                        && e.study == Study::Kn
                        && e.status.done()
                        && !e.distance.is_empty()
                        && e.distance
                            .iter()
                            .all(|d| (d.value.value / d.value.stderr).abs() <= 3.0)
                })
                .collect();
            // The scene's own DEM stiffness when it agrees, else the softest that does.
            agreeing.sort_by(|a, b| {
                (a.kn != Some(kn0))
                    .cmp(&(b.kn != Some(kn0)))
                    .then(a.kn.unwrap_or(0.0).total_cmp(&b.kn.unwrap_or(0.0)))
            });
            let Some(e) = agreeing.first() else {
                notes.push(format!("{}: no measured stiffness agrees with the EDMD within 3σ on every quantity; no headline", eng.name()));
                continue;
            };
            let Some(rate_d) = e.cpu_per_time_unit() else {
                continue;
            };
            let td = fit::time_for(cd, eps);
            let te = fit::time_for(ce, eps);
            let dem_cpu = rate_d * (e.warmup + td);
            let edmd_cpu = rate_e * (inp.reference.run.warmup + te);
            headline.push(Headline {
                engine: eng.name().into(),
                kn: e.kn.unwrap_or(0.0),
                steps_per_contact: e.steps_per_contact.unwrap_or(0.0),
                accuracy: eps,
                dem_sampling: td,
                dem_cpu,
                edmd_cpu,
                ratio: dem_cpu / edmd_cpu,
                per_time_unit_ratio: rate_d / rate_e,
                how: format!(
                    "ε = the reference's own error on {}; each method's CPU s per time unit (run {} and {}) × (warm-up + (C/ε)²), C_edmd = {ce:.3}, C_{} = {cd:.3}",
                    self.rname, e.label, inp.longest.label, eng.name()
                ),
            });
        }
        headline
    }
}
