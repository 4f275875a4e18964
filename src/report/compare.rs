//! The comparison report: `report.html` (one self-contained page, inline SVG),
//! `report.md` (the same tables for terminals and pull requests), `comparison.json` and
//! `comparison-profiles.csv`. Discrepancies come first.

use super::html::{self, blocks, Block};
use crate::base::io::{atomic_write, write_json, OutputError};
use crate::base::EngineId;
use crate::compare::record::{Comparison, Role};
use crate::compare::{PairComparison, RunData, MIN_DENSITY_FRACTION};
use crate::observe::stats::Estimate;
use crate::plot::{Axis, Label, Panel, Plot, Series, Style, COLORS};
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

fn pm(e: &Estimate) -> String {
    format!("{:.4} ± {:.4}", e.value, e.stderr)
}

fn ci(e: &Estimate) -> String {
    format!(
        "[{:.4}, {:.4}]",
        e.value - 1.96 * e.stderr,
        e.value + 1.96 * e.stderr
    )
}

/// Fractions as percentages with `digits` decimals, comma-separated.
fn pct_list(v: &[f64], digits: usize) -> String {
    v.iter()
        .map(|d| format!("{:.digits$}%", 100.0 * d))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Rows of the results table: (quantity, per-run estimate).
fn quantities(c: &Comparison, data: &[RunData]) -> Vec<(String, Vec<Option<Estimate>>)> {
    let mut q = Vec::new();
    for (s, n) in c.species.iter().enumerate() {
        q.push((
            format!("Z_{n}"),
            data.iter().map(|d| d.z_cm.get(s).copied()).collect(),
        ));
    }
    if c.species.len() >= 2 {
        q.push((
            format!("Z_{}/Z_{}", c.species[1], c.species[0]),
            data.iter().map(|d| d.z_ratio).collect(),
        ));
        q.push(("δ".into(), data.iter().map(|d| d.delta).collect()));
    }
    for (s, n) in c.species.iter().enumerate() {
        q.push((
            format!("T_{n} (mean)"),
            data.iter()
                .map(|d| d.mean_temperature.get(s).copied())
                .collect(),
        ));
    }
    q
}

fn role(r: Role) -> &'static str {
    match r {
        Role::Scene => "scene",
        Role::Twin => "twin",
    }
}

fn deck_line(d: &serde_json::Value) -> String {
    let g = |k: &str| d.get(k).and_then(|v| v.as_f64());
    let mut s = String::new();
    if let Some(v) = g("kn") {
        let _ = write!(s, "kn = {v:.3e}");
    }
    if let Some(v) = g("dt") {
        let _ = write!(s, ", dt = {v:.3e}");
    }
    if let Some(v) = g("t_c_min") {
        let _ = write!(s, ", t_c(min) = {v:.3e}");
    }
    if let Some(v) = g("tc_over_period") {
        let _ = write!(s, ", t_c/T_floor = {v:.3}");
    }
    s
}

/// How long a DEM run would take to match the EDMD's precision on Z_B/Z_A (errors fall
/// as 1/sqrt(t)).
/// What the DEM's precision costs: the cost study's headline, read from
/// `reference/cost/<scene>/cost.json` beside the scene's folder (the one definition, see
/// `cost::headline`), else where to get it. One run's error cannot give it: its error
/// from a window shorter than the correlation time, and the soft contact's bias, need
/// the cost study's long EDMD run and its DEM runs over kn.
fn cost_to_match(c: &Comparison) -> Vec<String> {
    if !c.runs.iter().any(|e| e.engine.is_dem()) {
        return vec![];
    }
    let stem = Path::new(&c.scene_file)
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let study = Path::new(&c.scene_file)
        .parent()
        .and_then(|p| p.parent())
        .map(|p| p.join("cost").join(&stem).join("cost.json"));
    let lines: Vec<String> = study
        .as_ref()
        .and_then(|p| std::fs::read_to_string(p).ok())
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            let h = v.get("headline")?.as_array()?.clone();
            Some(
                h.iter()
                    .filter_map(|h| h.get("line")?.as_str().filter(|l| !l.is_empty()))
                    .map(|l| format!("{l} — from {}", study.as_ref().unwrap().display()))
                    .collect(),
            )
        })
        .unwrap_or_default();
    if !lines.is_empty() {
        return lines;
    }
    vec![format!(
        "no cost study of this scene ({} absent or written before the headline had one definition): `nutcracker cost {}` measures the DEM's cost at equal total error (statistics ⊕ soft-contact bias); one run's error cannot give it.",
        study.map(|p| p.display().to_string()).unwrap_or_else(|| "?".into()),
        c.scene_file
    )]
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1} %", 100.0 * x)
    } else {
        "–".into()
    }
}

fn pair_table_md(p: &PairComparison, tol: f64) -> String {
    let mut s = format!(
        "| {} vs {} | {} | {} | z (t, dof) | detectable (80 %) | |\n|---|---|---|---|---|---|\n",
        p.a, p.b, p.a, p.b
    );
    for x in &p.scalars {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} ({:.2}, {:.0}) | {:.4} ({}) | {} |",
            x.name,
            pm(&x.a),
            pm(&x.b),
            x.z,
            x.t,
            x.dof,
            x.mdd,
            pct(x.mdd_rel),
            if x.beyond { "**beyond**" } else { "ok" }
        );
    }
    for x in &p.profiles {
        let _ = writeln!(
            s,
            "| {} | χ² = {:.1} / {} bins (χ²/bin {:.2}) | {} | z_χ = {:.2} | {} | {} |",
            x.name,
            x.chi2,
            x.bins,
            x.chi2 / x.bins.max(1) as f64,
            if x.bins > 0 {
                format!("max abs z = {:.2} at z = {:.2}", x.max_abs_z, x.z_of_max)
            } else {
                "no common populated bins".into()
            },
            x.z_chi2,
            pct(x.mdd_rel),
            if x.beyond {
                "**beyond**"
            } else if x.overstated {
                "errors overstated: no power"
            } else {
                "ok"
            }
        );
    }
    let _ = writeln!(s, "\nTolerance: {tol} standard errors.\n");
    s
}

/// The Markdown report.
pub fn markdown(c: &Comparison, data: &[RunData]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# nutcracker compare: {}\n", c.scene_name);
    let _ = writeln!(s, "**{}**\n", c.headline);
    let _ = writeln!(
        s,
        "{} tests at {}σ (matched scalars, profiles and verdicts; the protocol check; the DEM runs' drift tests): the chance of at least one false alarm is {:.1} % if they were independent (measured: `reference/calibration/`).\n",
        c.tests,
        c.tolerance,
        100.0 * c.family_false_alarm_rate
    );
    for p in &c.matched {
        if let Some(t) = &p.combined {
            let _ = writeln!(
                s,
                "{} vs {}: {} at once (Hotelling T², informative, not in the verdict) p = {:.2e}, z = {:.2}{}\n",
                p.a,
                p.b,
                t.quantities.join(", "),
                t.p_value,
                t.z,
                if t.beyond {
                    " — beyond the tolerance"
                } else {
                    ""
                }
            );
        }
    }
    md_stationarity(&mut s, c);
    md_power(&mut s, c);
    md_discrepancies(&mut s, c);
    md_verdicts(&mut s, c);
    md_results(&mut s, c, data);
    md_pairs(&mut s, c);
    md_runs_and_method(&mut s, c);
    let _ = writeln!(
        s,
        "\nScene `{}` (hash {}), nutcracker {}, comparison wall time {:.0} s.",
        c.scene_file, c.scene_hash, c.nutcracker_version, c.wall_seconds
    );
    s
}

/// The stationarity section: failures, or why the window is stationary; a table of runs.
fn md_stationarity(s: &mut String, c: &Comparison) {
    let _ = writeln!(s, "## Stationarity\n");
    if c.stationarity_failures.is_empty() {
        let _ = writeln!(s, "The DEM's window is stationary: its runs pass their drift tests and the EDMD replicas of its protocol agree with the EDMD's steady state.\n");
        for e in c
            .runs
            .iter()
            .filter(|e| e.replicas > 1 && !e.drifting.is_empty())
        {
            let _ = writeln!(
                s,
                "The mean of the {} {} replicas still drifts within the window ({}): a residual transient, smaller than the protocol check resolves in the mean over the window (below).\n",
                e.replicas,
                e.label,
                e.drifting.join(", ")
            );
        }
    } else {
        for f in &c.stationarity_failures {
            let _ = writeln!(s, "- **{f}**");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "| run | replicas | window | stationary | drifting |\n|---|---|---|---|---|"
    );
    for e in &c.runs {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {} | {} |",
            e.label,
            e.replicas,
            e.sampling_time,
            if e.stationary { "yes" } else { "**no**" },
            if e.drifting.is_empty() {
                "–".to_string()
            } else {
                e.drifting.join(", ")
            }
        );
    }
    s.push('\n');
}

/// What the comparison can detect: the minimal detectable differences by engine.
fn md_power(s: &mut String, c: &Comparison) {
    if !c.mdd.is_empty() {
        let mut engines: Vec<&str> = Vec::new();
        for m in &c.mdd {
            if !engines.contains(&m.engine.as_str()) {
                engines.push(&m.engine);
            }
        }
        let _ = writeln!(
            s,
            "## What this comparison can detect\n\nMinimal detectable difference against the matched EDMD ({}σ, 80 % power), relative to the EDMD's value (profiles: a uniform relative offset of every tested bin).\n",
            c.tolerance
        );
        let mut h = "| quantity |".to_string();
        let mut sep = "|---|".to_string();
        for e in &engines {
            let _ = write!(h, " {e} |");
            sep.push_str("---|");
        }
        let _ = writeln!(s, "{h}\n{sep}");
        let mut qs: Vec<&str> = Vec::new();
        for m in &c.mdd {
            if !qs.contains(&m.quantity.as_str()) {
                qs.push(&m.quantity);
            }
        }
        for q in qs {
            let _ = write!(s, "| {q} |");
            for e in &engines {
                match c.mdd.iter().find(|m| m.quantity == q && m.engine == *e) {
                    Some(m) if m.abs.is_finite() => {
                        let _ = write!(s, " {} ({:.4}) |", pct(m.rel), m.abs);
                    }
                    Some(m) => {
                        let _ = write!(s, " {} |", pct(m.rel));
                    }
                    None => s.push_str(" – |"),
                }
            }
            s.push('\n');
        }
        s.push('\n');
    }
}

/// The discrepancies, and those the soft-contact bias explains.
fn md_discrepancies(s: &mut String, c: &Comparison) {
    let _ = writeln!(s, "## Discrepancies\n");
    if c.discrepancies.is_empty() {
        let _ = writeln!(s, "None.\n");
    } else {
        let _ = writeln!(s, "| kind | pair | quantity | detail |\n|---|---|---|---|");
        for d in &c.discrepancies {
            let _ = writeln!(s, "| {} | {} | {} | {} |", d.kind, d.pair, d.what, d.detail);
        }
        s.push('\n');
    }
}

/// Each run's segregation verdict.
fn md_verdicts(s: &mut String, c: &Comparison) {
    let _ = writeln!(
        s,
        "## Verdicts\n\n| run | scene | verdict | confidence | detail |\n|---|---|---|---|---|"
    );
    for e in &c.runs {
        match &e.verdict {
            Some(v) => {
                let counts = if e.verdict_counts.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; replicas: {}",
                        e.verdict_counts
                            .iter()
                            .map(|(l, n)| format!("{l} × {n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.3} | {}{} |",
                    e.label,
                    role(e.role),
                    v.label,
                    v.confidence,
                    v.detail,
                    counts
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "| {} | {} | – | – | one species |",
                    e.label,
                    role(e.role)
                );
            }
        }
    }
}

/// Every quantity of every run, value ± error and interval.
fn md_results(s: &mut String, c: &Comparison, data: &[RunData]) {
    let _ = writeln!(s, "\n## Results (value ± standard error, 95% interval)\n");
    let mut h = "| quantity |".to_string();
    let mut sep = "|---|".to_string();
    for e in &c.runs {
        let _ = write!(h, " {} ({}) |", e.label, role(e.role));
        sep.push_str("---|");
    }
    let _ = writeln!(s, "{h}\n{sep}");
    for (name, vals) in quantities(c, data) {
        let _ = write!(s, "| {name} |");
        for v in vals {
            match v {
                Some(e) => {
                    let _ = write!(s, " {} {} |", pm(&e), ci(&e));
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s.push('\n');
}

/// The pair tables: twin check, matched protocol, protocol check, steady state.
fn md_pairs(s: &mut String, c: &Comparison) {
    if let Some(t) = &c.twin_check {
        let _ = writeln!(
            s,
            "\n## Twin check (EDMD on the scene vs EDMD on the twin: {})\n",
            c.twin_sets.join(", ")
        );
        let _ = writeln!(
            s,
            "{}",
            if t.agree() {
                "The twin reproduces the scene within the tolerance: the DEM runs on the twin speak for the scene."
            } else {
                "**The twin does not reproduce the scene**: DEM results speak for the twin only."
            }
        );
        s.push('\n');
        s.push_str(&pair_table_md(t, c.tolerance));
    }
    if !c.matched.is_empty() {
        let _ = writeln!(
            s,
            "## Matched protocol (the verdict)\n\nEach DEM run against EDMD replicas of its exact protocol; errors are the replicas' run-to-run spread.\n"
        );
        for p in &c.matched {
            s.push_str(&pair_table_md(p, c.tolerance));
        }
    }
    if let Some(p) = &c.protocol_check {
        let _ = writeln!(
            s,
            "## Protocol check (the DEM's window against the steady state)\n\nThe matched EDMD ensemble against the long EDMD run: a difference means the DEM's warm-up and window still hold the transient.\n"
        );
        s.push_str(&pair_table_md(p, c.tolerance));
    }
    let _ = writeln!(s, "## Steady state (information)\n\nThe DEM runs against the long EDMD run, with each run's own errors (lower bounds for windows shorter than 50 correlation times).\n");
    for p in &c.pairs {
        s.push_str(&pair_table_md(p, c.tolerance));
    }
}

/// The runs (engine, scene, overrides, time, deck), what DEM precision costs, the method
/// and the notes.
fn md_runs_and_method(s: &mut String, c: &Comparison) {
    let _ = writeln!(s, "## Runs\n\n| run | engine | scene | overrides | sampling | wall time | reused | deck |\n|---|---|---|---|---|---|---|---|");
    for e in &c.runs {
        let _ = writeln!(
            s,
            "| {} | {} | {} ({}) | {} | {:.0} | {:.1} s | {} | {} |",
            e.label,
            e.engine_version,
            role(e.role),
            e.scene_hash,
            if e.sets.is_empty() {
                "–".into()
            } else {
                e.sets.join(" ")
            },
            e.sampling_time,
            e.wall_seconds,
            if e.reused { "yes" } else { "no" },
            e.deck.as_ref().map(deck_line).unwrap_or_default()
        );
    }
    let costs = cost_to_match(c);
    if !costs.is_empty() {
        let _ = writeln!(s, "\n### What the DEM precision costs\n");
        for l in costs {
            let _ = writeln!(s, "- {l}");
        }
    }
    let _ = writeln!(s, "\n## Method\n\n{}\n", c.method);
    for n in &c.notes {
        let _ = writeln!(s, "- {n}");
    }
    for e in &c.runs {
        if !e.stored_energy_fraction.is_empty() {
            let _ = writeln!(
                s,
                "- {}: temperatures count the elastic energy its contacts hold at the sample instants (the hard-disk limit keeps it kinetic), per species {} of the kinetic energy",
                e.label,
                pct_list(&e.stored_energy_fraction, 2)
            );
        }
        if !e.floor_energy_deficit.is_empty() {
            let _ = writeln!(
                s,
                "- {}: predicted floor energy deficit of the soft contact per species: {}",
                e.label,
                pct_list(&e.floor_energy_deficit, 3)
            );
        }
        if let Some(k) = e.tc_kept_dissipation {
            let _ = writeln!(
                s,
                "- {}: TC's elastic collisions kept {} of the collisional dissipation (temperatures about {} high)",
                e.label,
                pct_list(&[k], 2),
                pct_list(&[crate::compare::record::TC_BIAS_PER_KEPT * k], 2)
            );
        }
    }
}

/// A temperature bin is drawn when it rests on enough samples: at least
/// [`MIN_T_SAMPLES`] effective samples N_eff = (T/σ_T)² (the kinetic energy of one disk
/// in 2D is exponentially distributed, relative spread 1, so σ_T/T = 1/√N_eff), i.e. a
/// relative error ≤ 20 %. Bins without an error (one sample, or empty: NaN) are left out.
pub const MIN_T_SAMPLES: f64 = 25.0;

/// `t` if it rests on enough samples (see [`MIN_T_SAMPLES`]), NaN otherwise.
pub fn mask_few_samples(t: Estimate) -> Estimate {
    let ok = t.value.is_finite()
        && t.stderr.is_finite()
        && t.stderr > 0.0
        && (t.value / t.stderr).powi(2) >= MIN_T_SAMPLES;
    if ok {
        t
    } else {
        Estimate::new(f64::NAN, f64::NAN)
    }
}

const NAN: Estimate = Estimate {
    value: f64::NAN,
    stderr: f64::NAN,
};

/// The bins the profile tests use: at least [`MIN_DENSITY_FRACTION`] of the species'
/// peak density. Temperatures are drawn only there (and where [`mask_few_samples`]
/// keeps them): above, a handful of disks make the bands reach below zero.
fn tested_bins(n: &[Estimate]) -> Vec<bool> {
    let peak = n
        .iter()
        .map(|e| e.value)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    n.iter()
        .map(|e| peak > 0.0 && e.value >= MIN_DENSITY_FRACTION * peak)
        .collect()
}

/// The highest bin centre where some run holds at least [`MIN_DENSITY_FRACTION`] of a
/// species' peak density (the bins the profile tests use): the x axis ends there.
fn data_top(data: &[RunData]) -> f64 {
    let mut top = 0.0f64;
    for d in data {
        for col in &d.profiles.density {
            let peak = col
                .iter()
                .map(|e| e.value)
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            for (z, e) in d.profiles.z.iter().zip(col) {
                if e.value >= MIN_DENSITY_FRACTION * peak && peak > 0.0 {
                    top = top.max(*z);
                }
            }
        }
    }
    top
}

/// The pairs whose per-bin deviates go in the residual panels: the matched comparisons
/// with the EDMD (the verdict), else the steady-state pairs, else the twin check.
fn residual_pairs(c: &Comparison) -> Vec<&PairComparison> {
    let edmd_first = |p: &&PairComparison| p.a.starts_with("edmd");
    let m: Vec<&PairComparison> = c.matched.iter().filter(edmd_first).collect();
    if !m.is_empty() {
        return m;
    }
    if !c.pairs.is_empty() {
        return c.pairs.iter().collect();
    }
    c.twin_check.iter().collect()
}

fn profile_plots(c: &Comparison, data: &[RunData]) -> Vec<String> {
    let mut plots = Vec::new();
    let top = data_top(data);
    let z_axis = || {
        let a = Axis::linear(Label::unit("z", "σ_A"));
        if top > 0.0 {
            a.range(0.0, top * 1.04)
        } else {
            a
        }
    };
    let color = |label: &str| {
        c.runs
            .iter()
            .position(|e| e.label == label)
            .map_or("#000", |k| COLORS[k % COLORS.len()])
    };
    let series = |f: &dyn Fn(&RunData) -> Option<Vec<Estimate>>| -> Vec<Series> {
        data.iter()
            .zip(&c.runs)
            .filter_map(|(d, e)| {
                let p = f(d)?;
                // The EDMD on the original scene is dashed, drawn over the twin's line.
                let dashed =
                    e.role == Role::Scene && e.engine == EngineId::Edmd && !c.twin_sets.is_empty();
                Some(
                    Series::new(
                        e.label.clone(),
                        color(&e.label),
                        if dashed { Style::Dashed } else { Style::Line },
                    )
                    .points(
                        d.profiles
                            .z
                            .iter()
                            .zip(&p)
                            .map(|(z, e)| (*z, e.value, e.stderr)),
                    ),
                )
            })
            .collect()
    };
    let pairs = residual_pairs(c);
    // (DEM − EDMD)/σ per tested bin, one marker series per pair.
    let residual = |name: &str| -> Option<Panel> {
        let series: Vec<Series> = pairs
            .iter()
            .filter_map(|p| {
                let d = p.profiles.iter().find(|x| x.name == name)?;
                Some(
                    Series::new(format!("{} − {}", p.b, p.a), color(&p.b), Style::Points).xy(
                        d.per_bin.iter().map(|b| b.0).collect(),
                        d.per_bin.iter().map(|b| -b.1).collect(),
                    ),
                )
            })
            .filter(|s| !s.x.is_empty())
            .collect();
        if series.is_empty() {
            return None;
        }
        let mut p = Panel::new(Axis::linear(Label::unit("per-bin z", "σ")), series);
        p.shade = Some((-c.tolerance, c.tolerance));
        p.height = 110.0;
        Some(p)
    };
    let t_unit = "m_A (Aω)²";
    let mut push = |title: String, y: Label, s: Vec<Series>, res: Option<Panel>| {
        let mut plot = Plot::new(title, z_axis(), Panel::new(Axis::linear(y), s)).width(575.0);
        if let Some(r) = res {
            plot = plot.under(r);
        }
        plots.push(plot.render());
    };
    for (s, n) in c.species.iter().enumerate() {
        push(
            format!("density of {n}"),
            Label::unit(&format!("n_{n}"), "1/σ_A²"),
            series(&|d| d.profiles.density.get(s).cloned()),
            residual(&format!("n_{n}(z)")),
        );
    }
    for (s, n) in c.species.iter().enumerate() {
        push(
            format!("temperature of {n}"),
            Label::unit(&format!("T_{n}"), t_unit),
            series(&|d| {
                let t = d.profiles.temperature.get(s)?;
                let tested = tested_bins(&d.profiles.density[s]);
                Some(
                    t.iter()
                        .zip(tested)
                        .map(|(t, ok)| if ok { mask_few_samples(*t) } else { NAN })
                        .collect(),
                )
            }),
            residual(&format!("T_{n}(z)")),
        );
    }
    if c.species.len() >= 2 {
        push(
            format!("T_{}/T_{}", c.species[1], c.species[0]),
            Label::dimensionless(&format!("T_{}/T_{}", c.species[1], c.species[0])),
            series(&|d| {
                let r = d.profiles.temperature_ratio.first()?;
                let (a, b) = (
                    tested_bins(&d.profiles.density[0]),
                    tested_bins(&d.profiles.density[1]),
                );
                Some(
                    r.iter()
                        .zip(a.into_iter().zip(b))
                        .map(|(t, (a, b))| if a && b { mask_few_samples(*t) } else { NAN })
                        .collect(),
                )
            }),
            None,
        );
    }
    // g(r) of the first pair column.
    let gr: Vec<Series> = data
        .iter()
        .zip(&c.runs)
        .filter(|(d, _)| !d.gr.g.is_empty())
        .map(|(d, e)| {
            Series::new(
                format!("{} {}", e.label, d.gr.names[0]),
                color(&e.label),
                Style::Line,
            )
            .xy(d.gr.r.clone(), d.gr.g[0].clone())
        })
        .collect();
    if !gr.is_empty() {
        plots.push(
            Plot::new(
                "pair correlation g(r)",
                Axis::linear(Label::unit("r", "σ_A")),
                Panel::new(Axis::linear(Label::dimensionless("g(r)")), gr),
            )
            .width(575.0)
            .render(),
        );
    }
    plots
}

#[derive(Serialize)]
struct Page<'a> {
    name: &'a str,
    file: &'a str,
    hash: &'a str,
    version: &'a str,
    n_runs: usize,
    engine_wall: String,
    reused: usize,
    wall: String,
    cls: &'static str,
    banner: String,
    before: Vec<Block>,
    plots_note: String,
    plots: Vec<String>,
    after: Vec<Block>,
    scene: &'a str,
}

/// The HTML report: a banner, the Markdown report's sections, the plots (each profile
/// with a residual panel) after the results table.
pub fn html(c: &Comparison, data: &[RunData], scene_text: &str) -> Result<String, OutputError> {
    let md = markdown(c, data);
    let mut all = blocks(&md);
    // The banner says the headline already.
    if let Some(i) = all
        .iter()
        .position(|b| matches!(b, Block::P { text } if text.first().is_some_and(|s| s.bold)))
    {
        all.remove(i);
    }
    let split = all
        .iter()
        .position(|b| {
            matches!(b, Block::H2 { text } if text.first().is_some_and(|s| {
                ["Twin check", "Matched protocol", "Steady state"].iter().any(|h| s.text.starts_with(h))
            }))
        })
        .unwrap_or(all.len());
    let after = all.split_off(split);
    let mut note = format!(
        "Bands: ±1 standard error. Temperatures only in the tested bins (≥ {:.0} % of the species' peak density) with at least {MIN_T_SAMPLES:.0} effective samples (T/σ_T ≥ {:.0}). Residual panels: (DEM − EDMD)/σ in each tested bin, grey: ±{} σ.",
        100.0 * MIN_DENSITY_FRACTION,
        MIN_T_SAMPLES.sqrt(),
        c.tolerance
    );
    if !c.twin_sets.is_empty() {
        note.push_str(" Dashed: the EDMD on the original scene; the others ran the twin.");
    }
    if data.iter().all(|d| d.gr.g.is_empty()) {
        note.push_str(" No g(r): the runs' gr.csv were not available.");
    }
    let (cls, banner) = if c.agree {
        ("ok", c.headline.clone())
    } else {
        let (count, rest) = discrepancy_phrase(c);
        (
            "bad",
            if c.stationary {
                format!("{count} {rest}. {}", c.headline)
            } else {
                c.headline.clone()
            },
        )
    };
    html::render(
        "report",
        include_str!("templates/compare.html"),
        Page {
            name: &c.scene_name,
            file: &c.scene_file,
            hash: &c.scene_hash,
            version: &c.nutcracker_version,
            n_runs: c.runs.len(),
            engine_wall: format!("{:.0}", c.runs.iter().map(|r| r.wall_seconds).sum::<f64>()),
            reused: c.runs.iter().filter(|r| r.reused).count(),
            wall: format!("{:.0}", c.wall_seconds),
            cls,
            banner,
            before: all,
            plots_note: note,
            plots: profile_plots(c, data),
            after,
            scene: scene_text,
        },
    )
}

/// Profiles of every run on one CSV: `z`, then per run and species n, n_err, T, T_err.
pub fn profiles_csv(c: &Comparison, data: &[RunData]) -> String {
    let mut zs: Vec<f64> = data
        .iter()
        .flat_map(|d| d.profiles.z.iter().copied())
        .collect();
    zs.sort_by(f64::total_cmp);
    zs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut s = String::from("z");
    for e in &c.runs {
        for n in &c.species {
            let _ = write!(
                s,
                ",{0}:n_{n},{0}:n_{n}_err,{0}:T_{n},{0}:T_{n}_err",
                e.label
            );
        }
    }
    s.push('\n');
    for z in zs {
        let _ = write!(s, "{z}");
        for d in data {
            let i = d.profiles.z.iter().position(|x| (x - z).abs() < 1e-9);
            for k in 0..c.species.len() {
                match i {
                    Some(i) => {
                        let (n, t) = (d.profiles.density[k][i], d.profiles.temperature[k][i]);
                        let _ = write!(s, ",{},{},{},{}", n.value, n.stderr, t.value, t.stderr);
                    }
                    None => s.push_str(",,,,"),
                }
            }
        }
        s.push('\n');
    }
    s
}

/// Write `comparison.json`, `report.md`, `report.html` and `comparison-profiles.csv`.
pub fn write(
    out: &Path,
    c: &Comparison,
    data: &[RunData],
    scene_text: &str,
) -> Result<(), OutputError> {
    std::fs::create_dir_all(out).map_err(|e| OutputError::io(out, e))?;
    atomic_write(
        &out.join("comparison-profiles.csv"),
        profiles_csv(c, data).as_bytes(),
    )?;
    atomic_write(&out.join("report.md"), markdown(c, data).as_bytes())?;
    atomic_write(
        &out.join("report.html"),
        html(c, data, scene_text)?.as_bytes(),
    )?;
    write_json(&out.join("comparison.json"), c)
}

/// ("N discrepancies", "beyond T standard errors"), for the Markdown and HTML headlines.
fn discrepancy_phrase(c: &Comparison) -> (String, String) {
    let n = c.discrepancies.len();
    (
        format!("{n} discrepanc{}", if n == 1 { "y" } else { "ies" }),
        format!("beyond {} standard errors", c.tolerance),
    )
}

/// What a re-render of a comparison from its checked-in files could not do.
#[derive(Debug, thiserror::Error)]
pub enum RerenderError {
    #[error("{path}: {msg}")]
    Read { path: String, msg: String },
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Write `report.md` and `report.html` into `out` again from a comparison's
/// `comparison.json` and `comparison-profiles.csv` in `dir`, without the run
/// directories: no engine runs, no physics number changes. What those two files do not
/// hold is missing or derived: no g(r); T_B/T_A from T_B and T_A with independent errors;
/// each run's scalars from the first pair table that lists the run (steady state, twin
/// check, protocol check, matched), as in the results table of the original report.
pub fn rerender(dir: &Path, out: &Path) -> Result<(), RerenderError> {
    let read = |name: &str| {
        let p = dir.join(name);
        std::fs::read_to_string(&p).map_err(|e| RerenderError::Read {
            path: p.display().to_string(),
            msg: e.to_string(),
        })
    };
    let bad = |name: &str, msg: String| RerenderError::Read {
        path: dir.join(name).display().to_string(),
        msg,
    };
    let c: Comparison = serde_json::from_str(&read("comparison.json")?)
        .map_err(|e| bad("comparison.json", e.to_string()))?;
    let csv = read("comparison-profiles.csv")?;
    let mut lines = csv
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad("comparison-profiles.csv", "no header".into()))?
        .split(',')
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.trim().parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let mut tables: Vec<&PairComparison> = c.pairs.iter().collect();
    tables.extend(c.twin_check.iter());
    tables.extend(c.protocol_check.iter());
    tables.extend(c.matched.iter());
    let scalar = |label: &str, name: &str| {
        tables.iter().find_map(|p| {
            let x = p.scalars.iter().find(|x| x.name == name)?;
            if p.a == label {
                Some(x.a)
            } else if p.b == label {
                Some(x.b)
            } else {
                None
            }
        })
    };
    let nan = Estimate::new(f64::NAN, f64::NAN);
    let mut data = vec![];
    for e in &c.runs {
        let mut prof = crate::compare::data::Profiles::default();
        let est = |r: &[f64], v: Option<usize>, s: Option<usize>| match (v, s) {
            (Some(v), Some(s)) => Estimate::new(r[v], r[s]),
            _ => nan,
        };
        for r in &rows {
            prof.z.push(r[0]);
        }
        for n in &c.species {
            let l = &e.label;
            let (nv, ns) = (col(&format!("{l}:n_{n}")), col(&format!("{l}:n_{n}_err")));
            let (tv, ts) = (col(&format!("{l}:T_{n}")), col(&format!("{l}:T_{n}_err")));
            prof.density
                .push(rows.iter().map(|r| est(r, nv, ns)).collect());
            prof.temperature
                .push(rows.iter().map(|r| est(r, tv, ts)).collect());
        }
        for s in 1..c.species.len() {
            let (a, b) = (&prof.temperature[0], &prof.temperature[s]);
            prof.temperature_ratio.push(
                a.iter()
                    .zip(b)
                    .map(|(a, b)| {
                        let r = b.value / a.value;
                        let e = ((b.stderr / a.value).powi(2)
                            + (b.value * a.stderr / (a.value * a.value)).powi(2))
                        .sqrt();
                        Estimate::new(r, e)
                    })
                    .collect(),
            );
        }
        let sp = |f: &dyn Fn(&str) -> String| -> Vec<Estimate> {
            c.species
                .iter()
                .map(|n| scalar(&e.label, &f(n)).unwrap_or(nan))
                .collect()
        };
        data.push(RunData {
            dir: dir.join(&e.dir),
            engine: e.engine,
            engine_version: e.engine_version.clone(),
            scene_name: c.scene_name.clone(),
            scene_hash: e.scene_hash.clone(),
            seed: 0,
            wall_seconds: e.wall_seconds,
            sampling_time: e.sampling_time,
            n_samples: 0,
            n_blocks: 0,
            species: c.species.clone(),
            z_cm: sp(&|n| format!("Z_{n}")),
            plateau: vec![None; c.species.len()],
            mean_temperature: sp(&|n| format!("T_{n} (mean)")),
            z_ratio: c
                .species
                .get(1)
                .and_then(|b| scalar(&e.label, &format!("Z_{b}/Z_{}", c.species[0]))),
            delta: scalar(&e.label, "δ"),
            profiles: prof,
            gr: Default::default(),
            stored_fraction: e.stored_energy_fraction.clone(),
            tc_kept: e.tc_kept_dissipation,
            tc: None,
            deck: e.deck.clone(),
            error_inflation: e.error_inflation.clone(),
            replicas: e.replicas,
            dof: f64::NAN,
            stationarity: vec![],
        });
    }
    let scene_text = std::fs::read_to_string(&c.scene_file)
        .unwrap_or_else(|_| format!("({} not found from here)", c.scene_file));
    std::fs::create_dir_all(out).map_err(|e| OutputError::io(out, e))?;
    atomic_write(&out.join("report.md"), markdown(&c, &data).as_bytes())?;
    atomic_write(
        &out.join("report.html"),
        html(&c, &data, &scene_text)?.as_bytes(),
    )?;
    Ok(())
}
