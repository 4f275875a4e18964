//! The cost report: `cost.json` (everything), `cost.csv` (one row per run, done or
//! planned), `cost.md` and `cost.html` (the same tables; the HTML adds inline SVG plots).

use super::fmt::{g, secs};
use super::{CostStudy, Entry, Status, Study};
use crate::base::io::{atomic_write, write_json, OutputError};
use crate::base::EngineId;
use crate::plot::{Axis, Label, Panel, Plot, Series, Style, COLORS};
use crate::report::html;
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

/// The DEM engines, in the plots' colour order.
const DEM: [EngineId; 2] = [EngineId::Lammps, EngineId::Liggghts];

fn f(x: Option<f64>, d: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.d$}"),
        _ => "".into(),
    }
}

fn pm(v: f64, e: f64) -> String {
    format!("{} ± {}", g(v), g(e))
}

/// One format for a whole column: whole numbers as such, else three significant digits
/// of the smallest magnitude for every cell (no "200" beside "2.000").
fn column(xs: &[f64]) -> Vec<String> {
    let fin: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    let whole = fin
        .iter()
        .all(|x| (x - x.round()).abs() < 1e-9 && x.abs() < 1e9);
    let small = fin
        .iter()
        .map(|x| x.abs())
        .filter(|x| *x > 0.0)
        .fold(f64::INFINITY, f64::min);
    let dec = if whole || !small.is_finite() {
        0
    } else {
        (2 - small.log10().floor() as i32).max(0) as usize
    };
    xs.iter()
        .map(|x| {
            if x.is_finite() {
                format!("{x:.dec$}")
            } else {
                "–".into()
            }
        })
        .collect()
}

/// A run's label for people: `edmd-tc7.024814731040727e-3` → `edmd-tc7.02e-3` (the
/// label itself names the run's directory and stays as it is).
pub fn display_label(l: &str) -> String {
    let Some(i) = l.rfind("-tc") else {
        return l.to_string();
    };
    match l[i + 3..].parse::<f64>() {
        Ok(v) if v != 0.0 => format!("{}-tc{}", &l[..i], short_e(v)),
        _ => l.to_string(),
    }
}

/// `--set` overrides with each key once, the last value winning (as the scene reads
/// them), in order of first appearance.
pub fn distinct_sets(sets: &[String]) -> Vec<String> {
    let key = |s: &String| s.split('=').next().unwrap_or("").to_string();
    let mut out: Vec<String> = vec![];
    for s in sets {
        match out.iter().position(|o| key(o) == key(s)) {
            Some(i) => out[i] = s.clone(),
            None => out.push(s.clone()),
        }
    }
    out
}

/// A table rendered both as Markdown and (by the template) as HTML.
#[derive(Serialize)]
struct Table {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn new(head: &[&str]) -> Table {
        Table {
            head: head.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }
    fn md(&self) -> String {
        let mut s = format!(
            "| {} |\n|{}\n",
            self.head.join(" | "),
            "---|".repeat(self.head.len())
        );
        for r in &self.rows {
            let _ = writeln!(s, "| {} |", r.join(" | "));
        }
        s
    }
}

fn status(e: &Entry) -> String {
    match e.status {
        Status::Run => "run".into(),
        Status::Reused => "reused".into(),
        Status::Planned => e.note.clone(),
        Status::Failed => format!("failed: {}", e.note),
    }
}

fn config(e: &Entry) -> String {
    match (e.kn, e.steps_per_contact, e.tc) {
        (Some(k), Some(s), _) => format!("kn {k:e}, t_c/{s}"),
        (_, _, Some(tc)) => format!("tc {}", short_e(tc)),
        _ => String::new(),
    }
}

/// A section of the report: a table, a note under it, and what to say instead of an
/// empty table.
#[derive(Serialize)]
struct Section {
    title: String,
    table: Table,
    note: Option<String>,
    empty: String,
}

const NO_RUNS: &str = "No run of this study finished within the budget.";

/// Markdown and HTML bodies of the report (sections in the same order).
fn sections(c: &CostStudy) -> Vec<Section> {
    let rname = super::ratio_name(&c.species);
    let mut out = Vec::new();

    // Headline.
    let mut t = Table::new(&[
        "engine",
        "DEM (kn, dt)",
        "ε on ratio (total)",
        "DEM bias bound",
        "DEM sampling",
        "DEM CPU s",
        "EDMD CPU s",
        "DEM / EDMD",
        "per time unit",
    ]);
    for h in &c.headline {
        t.rows.push(vec![
            h.engine.to_string(),
            format!("{:.2e}, t_c/{}", h.kn, h.steps_per_contact),
            g(h.accuracy),
            g(h.bias_bound),
            secs(h.dem_sampling),
            secs(h.dem_cpu),
            secs(h.edmd_cpu),
            super::fmt::ratio_text(h.ratio, h.ratio_err),
            format!("{:.0}×", h.per_time_unit_ratio),
        ]);
    }
    let note = c.headline.first().map(|h| {
        let mut n = format!("{}.", c.headline_definition);
        for h in &c.headline {
            n.push_str(&format!(" {}: {}.", h.engine, h.how));
        }
        n.push_str(&format!(" Reproduce: `{}`, then `nutcracker report DIR` (recomputes this table from DIR/cost.json).", h.command));
        n.push_str(" DEM cost is one process on one MPI rank; on more cores, replicas run side by side at the same CPU seconds per time unit, while a second MPI rank does not pay: on a quiet 2-core machine fig1b's deck ran 10 units in 8.03 s wall on 1 rank and 8.77 s on 2, and two 1-rank replicas side by side 20 units in 9.36 s (`scripts/dem-ranks`, reference/benchmarks.md).");
        n
    });
    out.push(Section {
        title: format!(
            "Speed headline: DEM over EDMD cost to reach the same total error on {rname}"
        ),
        table: t,
        note,
        empty: NO_RUNS.into(),
    });

    // Frontier table.
    let mut head = vec!["ε on ratio".to_string(), "EDMD".to_string()];
    let engines: Vec<EngineId> = c
        .frontier
        .first()
        .map(|r| r.dem.iter().map(|d| d.engine).collect())
        .unwrap_or_default();
    head.extend(engines.iter().map(|e| e.to_string()));
    let mut t = Table {
        head,
        rows: Vec::new(),
    };
    for r in &c.frontier {
        let mut row = vec![
            g(r.accuracy),
            format!(
                "{}{} s ({} time units)",
                if r.edmd_below_correlation { "≥ " } else { "" },
                secs(r.edmd_cpu),
                secs(r.edmd_sampling)
            ),
        ];
        for d in &r.dem {
            row.push(format!(
                "(kn {:.2e}, t_c/{}) {} s ({} time units, bias ≤ {})",
                d.kn,
                d.steps_per_contact,
                d.cpu_seconds.map(secs).unwrap_or_else(|| "?".into()),
                secs(d.sampling),
                g(d.bias_bound)
            ));
        }
        t.rows.push(row);
    }
    out.push(Section {
        title: format!("Frontier: to reach error ε on {rname} you need (CPU seconds)"),
        table: t,
        note: c
            .frontier
            .first()
            .and_then(|r| r.dem.first())
            .map(|d| d.how.clone()),
        empty: NO_RUNS.into(),
    });

    recommendation_sections(c, &rname, &mut out);

    out
}

fn recommendation_sections(c: &CostStudy, rname: &str, out: &mut Vec<Section>) {
    // Recommendation.
    let mut t = Table::new(&[
        "engine",
        "accuracy",
        "kn",
        "dt",
        "sampling",
        "CPU s",
        "nutcracker gen",
    ]);
    for r in &c.recommendation {
        t.rows.push(vec![
            r.engine.to_string(),
            g(r.accuracy),
            format!("{:.2e}", r.kn),
            format!("t_c/{}", r.steps_per_contact),
            g(r.sampling),
            r.cpu_seconds.map(g).unwrap_or_default(),
            format!(
                "nutcracker gen {} {} {} --set run.sampling={:.0} -o deck",
                r.engine,
                c.scene_file,
                c.dem_sets
                    .iter()
                    .map(|s| format!("--set {s}"))
                    .chain([r.gen_args.clone()])
                    .collect::<Vec<_>>()
                    .join(" "),
                r.sampling.ceil()
            ),
        ]);
    }
    out.push(Section {
        title: "Recommended (kn, dt) for --accuracy".into(),
        table: t,
        note: None,
        empty: "Not computed: `--accuracy` was not given (with `--accuracy ε` the study names the softest (kn, dt) and the sampling time that reach error ε, and the command that generates that deck).".into(),
    });

    // Sampling law.
    let mut t = Table::new(&[
        "quantity",
        "C = σ sqrt(t)",
        "from t ≥",
        "used",
        "σ·sqrt(t)/C per sampling",
    ]);
    let pre: Vec<&Entry> = c
        .entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
    for l in &c.laws {
        let Some(law) = &l.law else { continue };
        t.rows.push(vec![
            l.quantity.clone(),
            g(law.c),
            g(l.t_min),
            law.used
                .iter()
                .map(|x| g(*x))
                .collect::<Vec<_>>()
                .join(", "),
            pre.iter()
                .zip(&law.ratio)
                .map(|(e, r)| {
                    let flag = if (r - 1.0).abs() > super::fit::LAW_TOLERANCE {
                        "*"
                    } else {
                        ""
                    };
                    format!("{}: {:.2}{flag}", g(e.sampling), r)
                })
                .collect::<Vec<_>>()
                .join("; "),
        ]);
    }
    out.push(Section {
        title: "EDMD: standard error against sampling time (the 1/sqrt(t) law)".into(),
        table: t,
        empty: NO_RUNS.into(),
        note: Some(format!(
            "Block errors of each prefix; C from the prefixes whose blocks are at least the reference's correlation time (t ≥ blocks × plateau block duration). * = more than {:.0}% off the law: below the correlation time the block errors underestimate the true error.",
            100.0 * super::fit::LAW_TOLERANCE
        )),
    });

    run_sections(c, rname, out);
}

fn run_sections(c: &CostStudy, rname: &str, out: &mut Vec<Section>) {
    // Extrapolation.
    let mut t = Table::new(&[
        "method",
        "quantity",
        "kn used",
        "kn → ∞",
        "slope",
        "χ²/dof",
        "EDMD",
        "z",
        "meets",
    ]);
    for x in &c.extrapolations {
        let Some(l) = x.line else { continue };
        t.rows.push(vec![
            x.method.to_string(),
            x.quantity.clone(),
            x.kn.iter()
                .map(|k| format!("{k:e}"))
                .collect::<Vec<_>>()
                .join(", "),
            pm(l.intercept.value, l.intercept.stderr),
            pm(l.slope.value, l.slope.stderr),
            g(l.chi2_per_dof),
            pm(x.edmd.value, x.edmd.stderr),
            format!("{:.2}", x.z),
            if x.meets { "yes" } else { "no" }.into(),
        ]);
    }
    out.push(Section {
        title: "DEM extrapolated to kn → ∞".into(),
        table: t,
        empty: "No fit: fewer than two DEM stiffnesses finished per engine.".into(),
        note: Some("Weighted straight-line fit of each quantity against x = sqrt(kn_base/kn) (∝ the contact time), at the base steps per contact; the intercept is kn → ∞. Meets: |z| ≤ 3 against the EDMD reference.".into()),
    });

    // Every run.
    let mut t = Table::new(&[
        "run",
        "study",
        "method",
        "config",
        "N",
        "sampling [σ_A/(Aω)]",
        "CPU s",
        "wall s",
        "Z ratio",
        "distance (ratio)",
        "distance Z_A",
        "coll/CPU s",
        "status",
    ]);
    let sampling = column(&c.entries.iter().map(|e| e.sampling).collect::<Vec<_>>());
    for (e, sampling) in c.entries.iter().zip(sampling) {
        let q = e
            .quantity(&rname)
            .map(|q| pm(q.value.value, q.value.stderr));
        let d = e.dist(&rname).map(|q| pm(q.value.value, q.value.stderr));
        let da = e
            .distance
            .first()
            .map(|q| pm(q.value.value, q.value.stderr));
        t.rows.push(vec![
            display_label(&e.label),
            format!("{:?}", e.study).to_lowercase(),
            e.method.to_string(),
            config(e),
            e.n.to_string(),
            sampling,
            e.cpu_seconds
                .map(g)
                .or(e.estimated_cpu.map(|x| format!("(est. {})", g(x))))
                .unwrap_or_default(),
            e.wall_seconds.map(g).unwrap_or_default(),
            q.unwrap_or_default(),
            d.unwrap_or_default(),
            da.unwrap_or_default(),
            e.collisions_per_cpu_second.map(g).unwrap_or_default(),
            status(e),
        ]);
    }
    out.push(Section {
        title: "Every run".into(),
        table: t,
        note: None,
        empty: "No runs.".into(),
    });
}

/// A number in short scientific notation: 7.024814731040727e-3 → 7.02e-3, 1e-5 → 1e-5.
fn short_e(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let s = format!("{v:.2e}");
    let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
    format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
}

/// The blocks per run (`run.blocks` of the DEM scene, 10 when not set): the error of a
/// block standard error is σ/√(2(B − 1)).
/// Blocks of the DEM runs (their `run.blocks` override, else 10).
pub(super) fn blocks_of(c: &CostStudy) -> f64 {
    distinct_sets(&c.dem_sets)
        .iter()
        .find_map(|s| s.strip_prefix("run.blocks=")?.parse::<f64>().ok())
        .unwrap_or(10.0)
}

const TIME: &str = "σ_A/(Aω)";

fn plots(c: &CostStudy) -> Vec<String> {
    let rname = super::ratio_name(&c.species);
    let mut v = Vec::new();
    let pre: Vec<&Entry> = c
        .entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
    let rel_err = 1.0 / (2.0 * (blocks_of(c) - 1.0)).max(1.0).sqrt();
    // σ against sampling time.
    let mut series = Vec::new();
    for (k, l) in c.laws.iter().enumerate() {
        let ys: Vec<f64> = pre
            .iter()
            .map(|e| {
                if l.quantity.starts_with("profile") {
                    e.profile_rel_err.unwrap_or(f64::NAN)
                } else {
                    e.quantity(&l.quantity).map_or(f64::NAN, |q| q.raw_stderr)
                }
            })
            .collect();
        let color = COLORS[k % COLORS.len()];
        let xs: Vec<f64> = pre.iter().map(|e| e.sampling).collect();
        series.push(
            Series::new(l.quantity.clone(), color, Style::Points)
                .points(xs.iter().zip(&ys).map(|(x, y)| (*x, *y, y * rel_err))),
        );
        if let Some(law) = &l.law {
            series.push(
                Series::new(format!("{:.3}/sqrt(t)", law.c), color, Style::Dashed)
                    .xy(xs.clone(), xs.iter().map(|t| law.c / t.sqrt()).collect()),
            );
        }
    }
    v.push(
        Plot::new(
            "EDMD: standard error vs sampling time (n_A: median relative)",
            Axis::log(Label::unit("sampling time t", TIME)),
            Panel::new(Axis::log(Label::dimensionless("standard error")), series),
        )
        .width(575.0)
        .render(),
    );
    // Frontier.
    let mut series = vec![
        Series::new("EDMD (prefixes)", COLORS[0], Style::Points).points(pre.iter().map(|e| {
            let y = e.quantity(&rname).map_or(f64::NAN, |q| q.value.stderr);
            (e.cpu_seconds.unwrap_or(f64::NAN), y, y * rel_err)
        })),
    ];
    for (k, m) in DEM.into_iter().enumerate() {
        let runs: Vec<&Entry> = c
            .entries
            .iter()
            .filter(|e| {
                e.method == m && matches!(e.study, Study::Kn | Study::Dt) && e.status.done()
            })
            .collect();
        if runs.is_empty() {
            continue;
        }
        series.push(
            Series::new(format!("{m} runs"), COLORS[1 + k], Style::Points).points(runs.iter().map(
                |e| {
                    let y = e.quantity(&rname).map_or(f64::NAN, |q| q.value.stderr);
                    (e.cpu_seconds.unwrap_or(f64::NAN), y, y * rel_err)
                },
            )),
        );
    }
    // The frontier rows as lines: cost against ε per method.
    let eps: Vec<f64> = c.frontier.iter().map(|r| r.accuracy).collect();
    if !eps.is_empty() {
        series.push(
            Series::new("EDMD C/sqrt(t)", COLORS[0], Style::Dashed)
                .xy(c.frontier.iter().map(|r| r.edmd_cpu).collect(), eps.clone()),
        );
        let engines: Vec<EngineId> = c.frontier[0].dem.iter().map(|d| d.engine).collect();
        for (k, name) in engines.iter().enumerate() {
            series.push(
                Series::new(
                    format!("{name} recommended"),
                    COLORS[1 + k % 5],
                    Style::Dashed,
                )
                .xy(
                    c.frontier
                        .iter()
                        .map(|r| {
                            r.dem
                                .iter()
                                .find(|d| d.engine == *name)
                                .and_then(|d| d.cpu_seconds)
                                .unwrap_or(f64::NAN)
                        })
                        .collect(),
                    eps.clone(),
                ),
            );
        }
    }
    v.push(
        Plot::new(
            format!("Frontier: error on {rname} vs cost"),
            Axis::log(Label::unit("CPU time", "s")),
            Panel::new(
                Axis::log(Label::dimensionless(&format!("σ({rname})"))),
                series,
            ),
        )
        .width(575.0)
        .render(),
    );
    more_plots(c, &rname, &mut v);

    v
}

fn more_plots(c: &CostStudy, rname: &str, v: &mut Vec<String>) {
    // Distance against t_c.
    let z_unit = |q: &str| {
        if q.starts_with("Z_") && !q.contains('/') {
            Label::unit(&format!("{q}(DEM) − {q}(EDMD)"), "σ_A")
        } else {
            Label::dimensionless(&format!("{q}(DEM) − {q}(EDMD)"))
        }
    };
    for q in [
        rname.to_string(),
        format!("Z_{}", c.species.first().cloned().unwrap_or_default()),
    ] {
        let mut series = Vec::new();
        let kn0 = c
            .entries
            .iter()
            .find(|e| e.study == Study::Probe && e.kn.is_some())
            .and_then(|e| e.kn)
            .unwrap_or(1.0);
        for (k, m) in DEM.into_iter().enumerate() {
            let mut runs: Vec<&Entry> = c
                .entries
                .iter()
                .filter(|e| e.method == m && e.study == Study::Kn && e.status.done())
                .collect();
            runs.sort_by(|a, b| b.kn.unwrap_or(0.0).total_cmp(&a.kn.unwrap_or(0.0)));
            let pts: Vec<(f64, f64, f64)> = runs
                .iter()
                .filter_map(|e| {
                    let d = e.dist(&q)?;
                    Some(((kn0 / e.kn?).sqrt(), d.value.value, d.value.stderr))
                })
                .collect();
            if pts.is_empty() {
                continue;
            }
            series.push(Series::new(m.to_string(), COLORS[1 + k], Style::Points).points(pts));
        }
        if !series.is_empty() {
            let xmax = series
                .iter()
                .flat_map(|s| s.x.iter().copied())
                .fold(0.0, f64::max);
            let mut panel = Panel::new(Axis::linear(z_unit(&q)), series);
            panel.marks.push(crate::plot::Mark::HLine {
                y: 0.0,
                label: "EDMD (no difference)".into(),
            });
            v.push(
                Plot::new(
                    format!("DEM − EDMD: {q} vs contact time"),
                    Axis::linear(Label::dimensionless(
                        "t_c / t_c(base kn) = sqrt(kn_base / kn)",
                    ))
                    .range(0.0, xmax * 1.08),
                    panel,
                )
                .width(575.0)
                .render(),
            );
        }
    }
    // Cost per time unit against N.
    let mut series = Vec::new();
    for (k, m) in EngineId::ALL.into_iter().enumerate() {
        let mut pts: Vec<(f64, f64)> = c
            .entries
            .iter()
            .filter(|e| {
                e.method == m && matches!(e.study, Study::Size | Study::Probe) && e.status.done()
            })
            .filter_map(|e| Some((e.n as f64, e.cpu_per_time_unit()?)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pts.is_empty() {
            continue;
        }
        series.push(Series::new(m.to_string(), COLORS[k], Style::Line).xy(
            pts.iter().map(|p| p.0).collect(),
            pts.iter().map(|p| p.1).collect(),
        ));
    }
    v.push(
        Plot::new(
            "Cost per simulated time unit vs N (base kn, dt)",
            Axis::log(Label::dimensionless("N (disks)")),
            Panel::new(
                Axis::log(Label::unit("CPU time", &format!("s per {TIME}"))),
                series,
            ),
        )
        .width(575.0)
        .render(),
    );
}

fn provenance(c: &CostStudy) -> Vec<(String, String)> {
    let mut v = vec![
        ("nutcracker".into(), c.nutcracker_version.clone()),
        (
            "git commit".into(),
            c.git_commit.clone().unwrap_or_else(|| "unknown".into()),
        ),
        ("date (UTC)".into(), c.date.clone()),
        (
            "scene".into(),
            format!("{} ({}), hash {}", c.scene_name, c.scene_file, c.scene_hash),
        ),
        (
            "command --set".into(),
            if c.command_sets.is_empty() {
                "none".into()
            } else {
                c.command_sets.join(" ")
            },
        ),
        (
            "EDMD reference".into(),
            format!("{} (hash {})", c.reference_sets.join(" "), c.reference_hash),
        ),
        (
            "DEM scene".into(),
            format!(
                "{} (hash {})",
                distinct_sets(&c.dem_sets).join(" "),
                c.dem_hash
            ),
        ),
        (
            "machine".into(),
            format!(
                "{}; nproc {}; {}",
                c.machine.cpu, c.machine.nproc, c.machine.os
            ),
        ),
        (
            "load average".into(),
            format!(
                "start {} / end {}",
                c.machine.load_average, c.load_average_end
            ),
        ),
        (
            "budget".into(),
            format!("{:.0} s wall; used {:.0} s", c.budget, c.wall_seconds),
        ),
    ];
    for (e, ver) in &c.engine_versions {
        v.push((format!("engine {e}"), ver.clone()));
    }
    v
}

fn csv(c: &CostStudy) -> String {
    let rname = super::ratio_name(&c.species);
    let mut names: Vec<String> = c.species.iter().map(|s| format!("Z_{s}")).collect();
    names.push(rname);
    names.push("δ".into());
    let mut s = format!(
        "# nutcracker cost {} — scene {} ({}), {}; {}; nproc {}\n",
        c.nutcracker_version, c.scene_name, c.scene_hash, c.date, c.machine.cpu, c.machine.nproc
    );
    s.push_str("label,study,method,status,n,kn,steps_per_contact,dt,tc,warmup,sampling,cpu_s,wall_s,estimated_cpu_s,estimated_wall_s,collisions_per_cpu_s,inflation,profile_rel_err");
    for n in &names {
        let _ = write!(s, ",{n},{n}_err,{n}_raw_err,dist_{n},dist_{n}_err");
    }
    s.push('\n');
    for e in &c.entries {
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            e.label,
            format!("{:?}", e.study).to_lowercase(),
            e.method,
            format!("{:?}", e.status).to_lowercase(),
            e.n,
            f(e.kn, 0),
            f(e.steps_per_contact, 1),
            e.dt.map(|x| format!("{x:.6e}")).unwrap_or_default(),
            e.tc.map(|x| format!("{x:e}")).unwrap_or_default(),
            e.warmup,
            e.sampling,
            f(e.cpu_seconds, 3),
            f(e.wall_seconds, 3),
            f(e.estimated_cpu, 1),
            f(e.estimated_wall, 1),
            f(e.collisions_per_cpu_second, 0),
            f(Some(e.inflation), 3),
            f(e.profile_rel_err, 5),
        );
        for n in &names {
            let q = e.quantity(n);
            let d = e.dist(n);
            let _ = write!(
                s,
                ",{},{},{},{},{}",
                f(q.map(|q| q.value.value), 6),
                f(q.map(|q| q.value.stderr), 6),
                f(q.map(|q| q.raw_stderr), 6),
                f(d.map(|q| q.value.value), 6),
                f(d.map(|q| q.value.stderr), 6)
            );
        }
        s.push('\n');
    }
    s
}

/// Write cost.json, cost.csv, cost.md and cost.html into `dir`.
pub fn write(dir: &Path, c: &CostStudy) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
    write_json(&dir.join("cost.json"), c)?;
    atomic_write(&dir.join("cost.csv"), csv(c).as_bytes())?;
    write_pages(dir, c)
}

#[derive(Serialize)]
struct Page {
    name: String,
    provenance: Vec<(String, String)>,
    plots: Vec<String>,
    sections: Vec<Section>,
    notes: Vec<String>,
}

/// Write cost.md and cost.html (the pages only: what a re-render from cost.json needs).
pub fn write_pages(dir: &Path, c: &CostStudy) -> Result<(), OutputError> {
    let secs = sections(c);
    let prov = provenance(c);
    let mut md = format!("# What accuracy costs: {}\n\n", c.scene_name);
    for (k, v) in &prov {
        let _ = writeln!(md, "- {k}: {v}");
    }
    md.push('\n');
    for sec in &secs {
        let _ = write!(md, "## {}\n\n", sec.title);
        if sec.table.rows.is_empty() {
            let _ = write!(md, "{}\n\n", sec.empty);
            continue;
        }
        let _ = writeln!(md, "{}", sec.table.md());
        if let Some(n) = &sec.note {
            let _ = write!(md, "{n}\n\n");
        }
    }
    md.push_str("## Notes\n\n");
    for n in &c.notes {
        let _ = writeln!(md, "- {n}");
    }
    atomic_write(&dir.join("cost.md"), md.as_bytes())?;
    let page = html::render(
        "cost",
        include_str!("../report/templates/cost.html"),
        Page {
            name: c.scene_name.clone(),
            provenance: prov,
            plots: plots(c),
            sections: secs,
            notes: c.notes.clone(),
        },
    )?;
    atomic_write(&dir.join("cost.html"), page.as_bytes())
}

#[cfg(test)]
mod secs_tests {
    #[test]
    fn cpu_seconds_share_one_format() {
        assert_eq!(super::secs(7971.0), "7\u{2009}970");
        assert_eq!(super::secs(4.1234e5), "412\u{2009}000");
        assert_eq!(super::secs(48.511), "48.511");
        assert_eq!(super::secs(123.4), "123");
    }
}
