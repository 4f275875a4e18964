//! The cost report: `cost.json` (everything), `cost.csv` (one row per run, done or
//! planned), `cost.md` and `cost.html` (the same tables; the HTML adds inline SVG plots).

use super::{CostStudy, Entry, Status, Study};
use crate::observe::output::{atomic_write, write_json, OutputError};
use crate::report::svg::{line_plot, loglog_plot, LogSeries, Series, Style, COLORS};
use std::fmt::Write;
use std::path::Path;

fn f(x: Option<f64>, d: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.d$}"),
        _ => "".into(),
    }
}

fn g(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) {
        format!("{x:.2e}")
    } else if x.abs() >= 100.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}

fn pm(v: f64, e: f64) -> String {
    format!("{} ± {}", g(v), g(e))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A table rendered both as Markdown and as HTML.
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
    fn html(&self) -> String {
        let mut s = String::from("<table><tr>");
        for h in &self.head {
            let _ = write!(s, "<th>{}</th>", esc(h));
        }
        s.push_str("</tr>");
        for r in &self.rows {
            s.push_str("<tr>");
            for c in r {
                let _ = write!(s, "<td>{}</td>", esc(c));
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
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
        (_, _, Some(tc)) => format!("tc {tc:e}"),
        _ => String::new(),
    }
}

/// Markdown and HTML bodies of the report (sections in the same order).
fn sections(c: &CostStudy) -> Vec<(String, Table, Option<String>)> {
    let rname = super::ratio_name(&c.species);
    let mut out = Vec::new();

    // Headline.
    let mut t = Table::new(&[
        "engine",
        "DEM (kn, dt)",
        "ε on ratio",
        "DEM sampling",
        "DEM CPU s",
        "EDMD CPU s",
        "DEM / EDMD",
        "per time unit",
    ]);
    for h in &c.headline {
        t.rows.push(vec![
            h.engine.clone(),
            format!("{:e}, t_c/{}", h.kn, h.steps_per_contact),
            g(h.accuracy),
            g(h.dem_sampling),
            g(h.dem_cpu),
            g(h.edmd_cpu),
            format!("{:.0}×", h.ratio),
            format!("{:.0}×", h.per_time_unit_ratio),
        ]);
    }
    out.push((
        format!("Speed headline: cost to reach the reference's error on {rname}"),
        t,
        c.headline.first().map(|h| h.how.clone()),
    ));

    // Frontier table.
    let mut head = vec!["ε on ratio".to_string(), "EDMD".to_string()];
    let engines: Vec<String> = c
        .frontier
        .first()
        .map(|r| r.dem.iter().map(|d| d.engine.clone()).collect())
        .unwrap_or_default();
    head.extend(engines.iter().cloned());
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
                g(r.edmd_cpu),
                g(r.edmd_sampling)
            ),
        ];
        for d in &r.dem {
            row.push(format!(
                "(kn {:e}, t_c/{}) {} s ({} time units, bias ≤ {})",
                d.kn,
                d.steps_per_contact,
                d.cpu_seconds.map(g).unwrap_or_else(|| "?".into()),
                g(d.sampling),
                g(d.bias_bound)
            ));
        }
        t.rows.push(row);
    }
    out.push((
        format!("Frontier: to reach error ε on {rname} you need (CPU seconds)"),
        t,
        c.frontier
            .first()
            .and_then(|r| r.dem.first())
            .map(|d| d.how.clone()),
    ));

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
            r.engine.clone(),
            g(r.accuracy),
            format!("{:e}", r.kn),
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
    out.push(("Recommended (kn, dt) for --accuracy".into(), t, None));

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
    out.push((
        "EDMD: standard error against sampling time (the 1/sqrt(t) law)".into(),
        t,
        Some(format!(
            "Block errors of each prefix; C from the prefixes whose blocks are at least the reference's correlation time (t ≥ blocks × plateau block duration). * = more than {:.0}% off the law: below the correlation time the block errors underestimate the true error.",
            100.0 * super::fit::LAW_TOLERANCE
        )),
    ));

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
            x.method.clone(),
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
    out.push((
        "DEM extrapolated to kn → ∞".into(),
        t,
        Some("Weighted straight-line fit of each quantity against x = sqrt(kn_base/kn) (∝ the contact time), at the base steps per contact; the intercept is kn → ∞. Meets: |z| ≤ 3 against the EDMD reference.".into()),
    ));

    // Every run.
    let mut t = Table::new(&[
        "run",
        "study",
        "method",
        "config",
        "N",
        "sampling",
        "CPU s",
        "wall s",
        "Z ratio",
        "distance (ratio)",
        "distance Z_A",
        "coll/CPU s",
        "status",
    ]);
    for e in &c.entries {
        let q = e
            .quantity(&rname)
            .map(|q| pm(q.value.value, q.value.stderr));
        let d = e.dist(&rname).map(|q| pm(q.value.value, q.value.stderr));
        let da = e
            .distance
            .first()
            .map(|q| pm(q.value.value, q.value.stderr));
        t.rows.push(vec![
            e.label.clone(),
            format!("{:?}", e.study).to_lowercase(),
            e.method.clone(),
            config(e),
            e.n.to_string(),
            g(e.sampling),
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
    out.push(("Every run".into(), t, None));
    out
}

fn plots(c: &CostStudy) -> Vec<String> {
    let rname = super::ratio_name(&c.species);
    let mut v = Vec::new();
    let pre: Vec<&Entry> = c
        .entries
        .iter()
        .filter(|e| e.study == Study::Sampling && e.status.done())
        .collect();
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
        series.push(LogSeries {
            label: l.quantity.clone(),
            color,
            x: pre.iter().map(|e| e.sampling).collect(),
            y: ys,
            err: vec![],
            style: Style::Points,
        });
        if let Some(law) = &l.law {
            let xs: Vec<f64> = pre.iter().map(|e| e.sampling).collect();
            series.push(LogSeries {
                label: format!("{:.3}/sqrt(t)", law.c),
                color,
                y: xs.iter().map(|t| law.c / t.sqrt()).collect(),
                x: xs,
                err: vec![],
                style: Style::Dashed,
            });
        }
    }
    v.push(loglog_plot(
        "EDMD: standard error vs sampling time",
        "sampling time",
        "standard error (profile: median relative)",
        &series,
    ));
    // Frontier.
    let mut series = Vec::new();
    series.push(LogSeries {
        label: "EDMD (prefixes)".into(),
        color: COLORS[0],
        x: pre
            .iter()
            .map(|e| e.cpu_seconds.unwrap_or(f64::NAN))
            .collect(),
        y: pre
            .iter()
            .map(|e| e.quantity(&rname).map_or(f64::NAN, |q| q.value.stderr))
            .collect(),
        err: vec![],
        style: Style::Line,
    });
    for (k, m) in ["lammps", "liggghts"].iter().enumerate() {
        let runs: Vec<&Entry> = c
            .entries
            .iter()
            .filter(|e| {
                e.method == *m && matches!(e.study, Study::Kn | Study::Dt) && e.status.done()
            })
            .collect();
        if runs.is_empty() {
            continue;
        }
        series.push(LogSeries {
            label: format!("{m} runs"),
            color: COLORS[1 + k],
            x: runs
                .iter()
                .map(|e| e.cpu_seconds.unwrap_or(f64::NAN))
                .collect(),
            y: runs
                .iter()
                .map(|e| e.quantity(&rname).map_or(f64::NAN, |q| q.value.stderr))
                .collect(),
            err: vec![],
            style: Style::Points,
        });
    }
    // The frontier rows as lines: cost against ε per method.
    let eps: Vec<f64> = c.frontier.iter().map(|r| r.accuracy).collect();
    if !eps.is_empty() {
        series.push(LogSeries {
            label: "EDMD C/sqrt(t)".into(),
            color: COLORS[0],
            x: c.frontier.iter().map(|r| r.edmd_cpu).collect(),
            y: eps.clone(),
            err: vec![],
            style: Style::Dashed,
        });
        let engines: Vec<String> = c.frontier[0].dem.iter().map(|d| d.engine.clone()).collect();
        for (k, name) in engines.iter().enumerate() {
            series.push(LogSeries {
                label: format!("{name} recommended"),
                color: COLORS[1 + k % 5],
                x: c.frontier
                    .iter()
                    .map(|r| {
                        r.dem
                            .iter()
                            .find(|d| d.engine == *name)
                            .and_then(|d| d.cpu_seconds)
                            .unwrap_or(f64::NAN)
                    })
                    .collect(),
                y: eps.clone(),
                err: vec![],
                style: Style::Dashed,
            });
        }
    }
    v.push(loglog_plot(
        &format!("Frontier: error on {rname} vs cost"),
        "CPU seconds",
        &format!("standard error of {rname}"),
        &series,
    ));
    // Distance against t_c.
    for q in [
        rname.clone(),
        format!("Z_{}", c.species.first().cloned().unwrap_or_default()),
    ] {
        let mut series = Vec::new();
        for (k, m) in ["lammps", "liggghts"].iter().enumerate() {
            let mut runs: Vec<&Entry> = c
                .entries
                .iter()
                .filter(|e| e.method == *m && e.study == Study::Kn && e.status.done())
                .collect();
            runs.sort_by(|a, b| b.kn.unwrap_or(0.0).total_cmp(&a.kn.unwrap_or(0.0)));
            let kn0 = c
                .entries
                .iter()
                .find(|e| e.study == Study::Probe && e.kn.is_some())
                .and_then(|e| e.kn)
                .unwrap_or(1.0);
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
            series.push(Series {
                label: m.to_string(),
                color: COLORS[1 + k],
                x: pts.iter().map(|p| p.0).collect(),
                y: pts.iter().map(|p| p.1).collect(),
                err: pts.iter().map(|p| p.2).collect(),
                dashed: false,
            });
        }
        if !series.is_empty() {
            let xmax = series
                .iter()
                .flat_map(|s| s.x.iter().copied())
                .fold(0.0, f64::max);
            series.push(Series {
                label: "EDMD".into(),
                color: COLORS[0],
                x: vec![0.0, xmax],
                y: vec![0.0, 0.0],
                err: vec![],
                dashed: true,
            });
            v.push(line_plot(
                &format!("DEM − EDMD: {q} vs contact time"),
                "t_c / t_c(base kn) = sqrt(kn_base / kn)",
                &format!("{q} distance"),
                &series,
                Some((0.0, xmax * 1.05)),
            ));
        }
    }
    // Cost per time unit against N.
    let mut series = Vec::new();
    for (k, m) in ["edmd", "lammps", "liggghts"].iter().enumerate() {
        let mut pts: Vec<(f64, f64)> = c
            .entries
            .iter()
            .filter(|e| {
                e.method == *m && matches!(e.study, Study::Size | Study::Probe) && e.status.done()
            })
            .filter_map(|e| Some((e.n as f64, e.cpu_per_time_unit()?)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pts.is_empty() {
            continue;
        }
        series.push(LogSeries {
            label: m.to_string(),
            color: COLORS[k],
            x: pts.iter().map(|p| p.0).collect(),
            y: pts.iter().map(|p| p.1).collect(),
            err: vec![],
            style: Style::Line,
        });
    }
    v.push(loglog_plot(
        "Cost per simulated time unit vs N (base kn, dt)",
        "N",
        "CPU seconds per time unit",
        &series,
    ));
    v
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
        ("command --set".into(), c.command_sets.join(" ")),
        (
            "EDMD reference".into(),
            format!("{} (hash {})", c.reference_sets.join(" "), c.reference_hash),
        ),
        (
            "DEM scene".into(),
            format!("{} (hash {})", c.dem_sets.join(" "), c.dem_hash),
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
    let secs = sections(c);
    let prov = provenance(c);
    let mut md = format!("# What accuracy costs: {}\n\n", c.scene_name);
    for (k, v) in &prov {
        let _ = writeln!(md, "- {k}: {v}");
    }
    md.push('\n');
    for (title, t, note) in &secs {
        let _ = write!(md, "## {title}\n\n{}\n", t.md());
        if let Some(n) = note {
            let _ = write!(md, "{n}\n\n");
        }
    }
    md.push_str("## Notes\n\n");
    for n in &c.notes {
        let _ = writeln!(md, "- {n}");
    }
    atomic_write(&dir.join("cost.md"), md.as_bytes())?;
    let mut h = format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>cost: {}</title><style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse;font-size:13px;margin:8px 0}}td,th{{border:1px solid #bbb;padding:3px 6px}}th{{background:#eee}}</style></head><body><h1>What accuracy costs: {}</h1><ul>",
        esc(&c.scene_name),
        esc(&c.scene_name)
    );
    for (k, v) in &prov {
        let _ = write!(h, "<li>{}: {}</li>", esc(k), esc(v));
    }
    h.push_str("</ul>");
    for p in plots(c) {
        h.push_str(&p);
    }
    for (title, t, note) in &secs {
        let _ = write!(h, "<h2>{}</h2>{}", esc(title), t.html());
        if let Some(n) = note {
            let _ = write!(h, "<p>{}</p>", esc(n));
        }
    }
    h.push_str("<h2>Notes</h2><ul>");
    for n in &c.notes {
        let _ = write!(h, "<li>{}</li>", esc(n));
    }
    h.push_str("</ul></body></html>\n");
    atomic_write(&dir.join("cost.html"), h.as_bytes())
}
