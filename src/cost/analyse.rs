//! Analysis of a cost study's runs: each run's quantities and distance from the EDMD
//! reference, the 1/sqrt(t) law, the error constants, the extrapolation to kn → ∞, the
//! frontier, the recommendation and the headline.

use super::execute::read_summary;
use super::{
    fit, quantities, CostError, Entry, Extrapolation, Fitted, Options, Quantity, SamplingLaw, Study,
};
use crate::base::EngineId;
use crate::compare::{calibrate_errors, RunData};
use crate::observe::stats::Estimate;
use crate::scene::Scene;
use std::path::Path;

/// What the analysis needs besides the runs.
pub(super) struct Inputs<'a> {
    /// Where the runs' directories are.
    pub runs: &'a Path,
    pub opts: &'a Options,
    pub reference: &'a Scene,
    pub kn0: f64,
    pub spc0: f64,
    /// The longest EDMD prefix that ran.
    pub longest: &'a Entry,
}

/// The analysis' results, in the order of [`super::CostStudy`]'s fields.
pub(super) struct Analysis {
    pub species: Vec<String>,
    pub laws: Vec<SamplingLaw>,
    pub extrapolations: Vec<Extrapolation>,
    pub versions: Vec<(EngineId, String)>,
}

pub(super) fn analyse(
    inp: &Inputs,
    entries: &mut [Entry],
    notes: &mut Vec<String>,
) -> Result<Analysis, CostError> {
    let ref_label = inp.longest.label.clone();
    let refd = RunData::load(&inp.runs.join(&ref_label))?;
    let species = refd.species.clone();
    let ref_q = quantities(&refd, &refd);
    let versions = fill_entries(entries, &ref_label, &refd, &ref_q)?;
    let (laws, _t_min) = sampling_laws(inp, entries, &refd, &ref_q, notes);
    let extrapolations = extrapolate(inp, entries, &ref_q);
    Ok(Analysis {
        species,
        laws,
        extrapolations,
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
) -> Result<Vec<(EngineId, String)>, CostError> {
    let mut versions: Vec<(EngineId, String)> = Vec::new();
    for e in entries.iter_mut() {
        let Some(dir) = e.dir.clone() else { continue };
        let raw = RunData::load(&dir)?;
        if !versions.iter().any(|(m, _)| raw.engine == *m) {
            versions.push((raw.engine, raw.engine_version.clone()));
        }
        let mut d = raw.clone();
        if e.label != ref_label {
            calibrate_errors(&mut d, refd);
        }
        e.inflation = d.error_inflation.iter().copied().fold(1.0, f64::max);
        e.quantities = quantities(&d, &raw);
        e.profile_rel_err = super::profile_rel_err(&d);
        if let Ok(v) = read_summary(&dir) {
            if let (Some(c), Some(cpu)) = (v.extra.collisions, e.cpu_seconds) {
                if e.study != Study::Sampling {
                    e.collisions_per_cpu_second = Some(c as f64 / cpu.max(1e-9));
                }
            }
            if let Some(dt) = v.deck_dt() {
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

/// Extrapolation to kn → ∞, linear in x = sqrt(kn0 / kn) ∝ t_c, per engine and for all
/// engines together.
fn extrapolate(inp: &Inputs, entries: &[Entry], ref_q: &[Quantity]) -> Vec<Extrapolation> {
    let engines = &inp.opts.engines;
    let mut extrapolations = Vec::new();
    let mut groups: Vec<(Fitted, Vec<EngineId>)> = engines
        .iter()
        .map(|e| (Fitted::Engine(e.id()), vec![e.id()]))
        .collect();
    if engines.len() > 1 {
        groups.push((Fitted::ALL_DEM, engines.iter().map(|e| e.id()).collect()));
    }
    for (gname, members) in &groups {
        let pts: Vec<&Entry> = entries
            .iter()
            .filter(|e| {
                members.contains(&e.method)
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
                method: *gname,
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
