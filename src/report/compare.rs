//! The comparison report: `report.html` (one self-contained page, inline SVG),
//! `report.md` (the same tables for terminals and pull requests), `comparison.json` and
//! `comparison-profiles.csv`. Discrepancies come first.

use super::svg::{line_plot, Series, COLORS};
use crate::compare::harness::{Comparison, Role};
use crate::compare::{PairComparison, RunData};
use crate::observe::output::{atomic_write, write_json, OutputError};
use crate::observe::stats::Estimate;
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

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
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
fn cost_to_match(c: &Comparison, data: &[RunData]) -> Vec<String> {
    let Some(r) = c.runs.iter().position(|e| {
        e.engine == "edmd"
            && e.role
                == if c.twin_sets.is_empty() {
                    Role::Scene
                } else {
                    Role::Twin
                }
    }) else {
        return vec![];
    };
    let mut out = Vec::new();
    for (k, e) in c.runs.iter().enumerate() {
        if e.engine == "edmd" {
            continue;
        }
        let (Some(a), Some(b)) = (data[r].z_ratio, data[k].z_ratio) else {
            continue;
        };
        if !(a.stderr > 0.0 && b.stderr > 0.0 && data[k].sampling_time > 0.0) {
            continue;
        }
        let factor = (b.stderr / a.stderr).powi(2);
        if factor <= 1.0 {
            out.push(format!(
                "{}: its error on Z_B/Z_A ({:.4}) is already no larger than the EDMD's ({:.4}); both are single-run errors of windows of different lengths.",
                e.label, b.stderr, a.stderr
            ));
            continue;
        }
        // Wall time covers the warm-up too: divide by all the simulated time.
        let simulated = e
            .deck
            .as_ref()
            .and_then(|d| {
                let steps = d.get("warmup_steps")?.as_f64()? + d.get("sampling_steps")?.as_f64()?;
                Some(steps * d.get("dt")?.as_f64()?)
            })
            .unwrap_or(data[k].sampling_time);
        let per_unit = e.wall_seconds / simulated.max(1e-9);
        out.push(format!(
            "{}: {:.2} s of wall time per simulated time unit; reaching the EDMD's error on Z_B/Z_A ({:.4}) would take ≈ {:.0} time units ≈ {:.1} h, against {:.0} s for the EDMD ({:.0}× faster).",
            e.label,
            per_unit,
            a.stderr,
            data[k].sampling_time * factor,
            per_unit * data[k].sampling_time * factor / 3600.0,
            c.runs[r].wall_seconds,
            per_unit * data[k].sampling_time * factor / c.runs[r].wall_seconds.max(1e-9)
        ));
    }
    out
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
        "{} tests in the matched comparison at {}σ: the chance of at least one false alarm is {:.1} % if they were independent (measured: `reference/calibration/`).\n",
        c.tests,
        c.tolerance,
        100.0 * c.family_false_alarm_rate
    );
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
    if !c.explained.is_empty() {
        let _ = writeln!(
            s,
            "Explained by the known soft-contact bias (not counted):\n"
        );
        for d in &c.explained {
            let _ = writeln!(s, "- {}: {}", d.pair, d.detail);
        }
        s.push('\n');
    }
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
    let costs = cost_to_match(c, data);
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
        if !e.floor_energy_deficit.is_empty() {
            let _ = writeln!(
                s,
                "- {}: predicted floor energy deficit of the soft contact per species: {}",
                e.label,
                e.floor_energy_deficit
                    .iter()
                    .map(|d| format!("{:.3}%", 100.0 * d))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let _ = writeln!(
        s,
        "\nScene `{}` (hash {}), nutcracker {}, comparison wall time {:.0} s.",
        c.scene_file, c.scene_hash, c.nutcracker_version, c.wall_seconds
    );
    s
}

fn profile_plots(c: &Comparison, data: &[RunData]) -> Vec<String> {
    let mut plots = Vec::new();
    let top = data
        .iter()
        .flat_map(|d| {
            let peak = d
                .profiles
                .density
                .iter()
                .flatten()
                .map(|e| e.value)
                .fold(0.0, f64::max);
            d.profiles
                .z
                .iter()
                .zip(0..)
                .filter(move |(_, i)| {
                    d.profiles
                        .density
                        .iter()
                        .any(|p| p[*i].value > 0.005 * peak)
                })
                .map(|(z, _)| *z)
        })
        .fold(0.0, f64::max);
    let xr = Some((0.0, top.max(1.0)));
    let series = |f: &dyn Fn(&RunData) -> Option<Vec<Estimate>>| -> Vec<Series> {
        data.iter()
            .zip(&c.runs)
            .enumerate()
            .filter_map(|(k, (d, e))| {
                let p = f(d)?;
                Some(Series {
                    label: e.label.clone(),
                    color: COLORS[k % COLORS.len()],
                    x: d.profiles.z.clone(),
                    y: p.iter().map(|e| e.value).collect(),
                    err: p.iter().map(|e| e.stderr).collect(),
                    dashed: e.role == Role::Scene && e.engine == "edmd" && !c.twin_sets.is_empty(),
                })
            })
            .collect()
    };
    for (s, n) in c.species.iter().enumerate() {
        plots.push(line_plot(
            &format!("density of {n}"),
            "z [σ_A]",
            &format!("n_{n} [1/σ_A²]"),
            &series(&|d| d.profiles.density.get(s).cloned()),
            xr,
        ));
    }
    for (s, n) in c.species.iter().enumerate() {
        // Temperatures only where the species is present.
        plots.push(line_plot(
            &format!("temperature of {n}"),
            "z [σ_A]",
            &format!("T_{n}"),
            &series(&|d| {
                let peak = d.profiles.density[s]
                    .iter()
                    .map(|e| e.value)
                    .fold(0.0, f64::max);
                Some(
                    d.profiles.temperature[s]
                        .iter()
                        .zip(&d.profiles.density[s])
                        .map(|(t, n)| {
                            if n.value > 0.02 * peak {
                                *t
                            } else {
                                Estimate::new(f64::NAN, 0.0)
                            }
                        })
                        .collect(),
                )
            }),
            xr,
        ));
    }
    if c.species.len() >= 2 {
        plots.push(line_plot(
            &format!("T_{}/T_{}", c.species[1], c.species[0]),
            "z [σ_A]",
            "temperature ratio",
            &series(&|d| {
                let peak = d.profiles.density[1]
                    .iter()
                    .map(|e| e.value)
                    .fold(0.0, f64::max);
                d.profiles.temperature_ratio.first().map(|r| {
                    r.iter()
                        .zip(&d.profiles.density[1])
                        .map(|(t, n)| {
                            if n.value > 0.02 * peak {
                                *t
                            } else {
                                Estimate::new(f64::NAN, 0.0)
                            }
                        })
                        .collect()
                })
            }),
            xr,
        ));
    }
    // g(r) of the first pair column.
    let gr: Vec<Series> = data
        .iter()
        .zip(&c.runs)
        .enumerate()
        .filter(|(_, (d, _))| !d.gr.g.is_empty())
        .map(|(k, (d, e))| Series {
            label: format!("{} {}", e.label, d.gr.names[0]),
            color: COLORS[k % COLORS.len()],
            x: d.gr.r.clone(),
            y: d.gr.g[0].clone(),
            err: vec![],
            dashed: false,
        })
        .collect();
    if !gr.is_empty() {
        plots.push(line_plot(
            "pair correlation g(r)",
            "r [σ_A]",
            "g(r)",
            &gr,
            None,
        ));
    }
    plots
}

fn md_table_to_html(md: &str) -> String {
    // The Markdown tables and lists above, rendered without a Markdown library.
    let mut out = String::new();
    let mut in_table = false;
    let mut in_list = false;
    let inline = |t: &str| {
        let t = esc(t);
        let mut r = String::new();
        let mut bold = false;
        let mut code = false;
        let mut it = t.chars().peekable();
        while let Some(ch) = it.next() {
            if ch == '*' && it.peek() == Some(&'*') {
                it.next();
                r.push_str(if bold { "</b>" } else { "<b>" });
                bold = !bold;
            } else if ch == '`' {
                r.push_str(if code { "</code>" } else { "<code>" });
                code = !code;
            } else {
                r.push(ch);
            }
        }
        r
    };
    for line in md.lines() {
        let l = line.trim();
        if l.starts_with('|') {
            if l.starts_with("|---") {
                continue;
            }
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            if !in_table {
                out.push_str("<table><tr>");
                for c in &cells {
                    let _ = write!(out, "<th>{}</th>", inline(c));
                }
                out.push_str("</tr>\n");
                in_table = true;
            } else {
                let bad = cells.iter().any(|c| c.contains("**beyond**"));
                out.push_str(if bad { "<tr class=\"bad\">" } else { "<tr>" });
                for c in &cells {
                    let _ = write!(out, "<td>{}</td>", inline(c));
                }
                out.push_str("</tr>\n");
            }
            continue;
        }
        if in_table {
            out.push_str("</table>\n");
            in_table = false;
        }
        if let Some(item) = l.strip_prefix("- ") {
            if !in_list {
                out.push_str("<ul>");
                in_list = true;
            }
            let _ = write!(out, "<li>{}</li>", inline(item));
            continue;
        }
        if in_list {
            out.push_str("</ul>\n");
            in_list = false;
        }
        if let Some(h) = l.strip_prefix("### ") {
            let _ = writeln!(out, "<h3>{}</h3>", inline(h));
        } else if let Some(h) = l.strip_prefix("## ") {
            let _ = writeln!(out, "<h2>{}</h2>", inline(h));
        } else if l.starts_with("# ") {
            // The page has its own title.
        } else if !l.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", inline(l));
        }
    }
    if in_table {
        out.push_str("</table>\n");
    }
    if in_list {
        out.push_str("</ul>\n");
    }
    out
}

/// The HTML report: a banner, the Markdown report's sections as HTML, the plots after the
/// results table.
pub fn html(c: &Comparison, data: &[RunData], scene_text: &str) -> String {
    let md = markdown(c, data);
    let mut body = md_table_to_html(&md);
    // The banner says it already.
    if let Some(i) = body.find("<p><b>") {
        if let Some(j) = body[i..].find("</p>\n") {
            body.replace_range(i..i + j + 5, "");
        }
    }
    let plots = profile_plots(c, data);
    let mut figs = String::new();
    figs.push_str("<h2>Profiles</h2><p>Bands: ±1 standard error.");
    if !c.twin_sets.is_empty() {
        figs.push_str(" Dashed: the EDMD on the original scene; the others ran the twin.");
    }
    figs.push_str("</p><div class=\"plots\">");
    for p in plots {
        let _ = write!(figs, "<div class=\"plot\">{p}</div>");
    }
    figs.push_str("</div>");
    // Plots go right after the results table.
    let body = match body
        .find("<h2>Twin check")
        .or_else(|| body.find("<h2>Matched protocol"))
        .or_else(|| body.find("<h2>Steady state"))
    {
        Some(i) => format!("{}{}{}", &body[..i], figs, &body[i..]),
        None => format!("{body}{figs}"),
    };
    let (cls, banner) = if c.agree {
        ("ok", esc(&c.headline))
    } else {
        ("bad", {
            let (count, rest) = discrepancy_phrase(c);
            if c.stationary {
                format!("{count} {rest}. {}", esc(&c.headline))
            } else {
                esc(&c.headline)
            }
        })
    };
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>nutcracker compare: {name}</title>
<style>
body {{ font-family: sans-serif; max-width: 1180px; margin: 1.5em auto; padding: 0 1em; color: #222; }}
h1 {{ margin-bottom: 0.2em; }} h2 {{ border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.4em; }}
.banner {{ padding: 0.7em 1em; border-radius: 6px; font-size: 1.2em; font-weight: bold; }}
.banner.ok {{ background: #e3f5e1; color: #1d5e1a; border: 1px solid #9bd296; }}
.banner.bad {{ background: #fbe4e4; color: #8a1c1c; border: 1px solid #e4a0a0; }}
table {{ border-collapse: collapse; margin: 0.6em 0; font-size: 0.88em; }}
th, td {{ border: 1px solid #ccc; padding: 3px 7px; text-align: left; vertical-align: top; }}
th {{ background: #f2f2f2; }} tr.bad td {{ background: #fdeeee; }}
.plots {{ display: flex; flex-wrap: wrap; gap: 8px; }} .plot {{ border: 1px solid #eee; }}
pre {{ background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }}
code {{ background: #f3f3f3; padding: 0 3px; }}
</style></head><body>
<h1>nutcracker compare: {name}</h1>
<p>Scene <code>{file}</code> · hash {hash} · nutcracker {ver} · {n} runs, {engine_wall:.0} s of engine wall time ({reused} reused) · this comparison {wall:.0} s</p>
<div class="banner {cls}">{banner}</div>
{body}
<h2>Scene</h2><pre>{scene}</pre>
</body></html>
"#,
        name = esc(&c.scene_name),
        file = esc(&c.scene_file),
        hash = c.scene_hash,
        ver = c.nutcracker_version,
        n = c.runs.len(),
        wall = c.wall_seconds,
        engine_wall = c.runs.iter().map(|r| r.wall_seconds).sum::<f64>(),
        reused = c.runs.iter().filter(|r| r.reused).count(),
        scene = esc(scene_text),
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
        html(c, data, scene_text).as_bytes(),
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
