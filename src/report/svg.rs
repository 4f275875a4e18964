//! Small hand-written SVG line plots with error bands, inlined in the HTML report (no
//! scripts, no network, readable without a plotting library).

use std::fmt::Write;

pub struct Series {
    pub label: String,
    pub color: &'static str,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// One standard error per point (empty = no band).
    pub err: Vec<f64>,
    pub dashed: bool,
}

pub const COLORS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// "Nice" tick positions covering [lo, hi].
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(hi > lo) {
        return vec![lo];
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Plot geometry: canvas size and margins (left, right, top, bottom).
#[derive(Clone, Copy)]
struct Frame {
    w: f64,
    h: f64,
    ml: f64,
    mr: f64,
    mt: f64,
    mb: f64,
}

impl Frame {
    /// The SVG up to the opened, clipped plotting group: canvas, title, box, grid lines
    /// with tick labels at the given pixel positions, axis labels. Close with
    /// [`Frame::close`] after the legend.
    fn open(
        &self,
        title: &str,
        labels: (&str, &str),
        xticks: &[(f64, String)],
        yticks: &[(f64, String)],
        clip: &str,
    ) -> String {
        let Frame {
            w,
            h,
            ml,
            mr,
            mt,
            mb,
        } = *self;
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
            (ml + w - mr) / 2.0,
            esc(title)
        );
        let _ = write!(
            s,
            r##"<rect x="{ml}" y="{mt}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            w - ml - mr,
            h - mt - mb
        );
        for (x, label) in xticks {
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{mt}" x2="{x:.1}" y2="{}" stroke="#ddd"/><text x="{x:.1}" y="{}" text-anchor="middle">{label}</text>"##,
                h - mb,
                h - mb + 15.0,
            );
        }
        for (y, label) in yticks {
            let _ = write!(
                s,
                r##"<line x1="{ml}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{label}</text>"##,
                w - mr,
                ml - 5.0,
                y + 4.0,
            );
        }
        let mid = (mt + h - mb) / 2.0;
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text><text x="14" y="{mid}" text-anchor="middle" transform="rotate(-90 14 {mid})">{}</text>"#,
            (ml + w - mr) / 2.0,
            h - 8.0,
            esc(labels.0),
            esc(labels.1)
        );
        let _ = write!(
            s,
            r#"<clipPath id="{clip}"><rect x="{ml}" y="{mt}" width="{}" height="{}"/></clipPath><g clip-path="url(#{clip})">"#,
            w - ml - mr,
            h - mt - mb
        );
        s
    }
}

/// One polyline through the pixel points `pts`.
fn polyline(s: &mut String, pts: impl Iterator<Item = (f64, f64)>, color: &str, dashed: bool) {
    let mut line = String::new();
    for (x, y) in pts {
        let _ = write!(line, "{x:.1},{y:.1} ");
    }
    let dash = if dashed {
        r#" stroke-dasharray="6 3""#
    } else {
        ""
    };
    let _ = write!(
        s,
        r#"<polyline points="{line}" fill="none" stroke="{color}" stroke-width="1.6"{dash}/>"#
    );
}

/// A line plot of `series` (bands of ±1 standard error), `x_range` optional.
pub fn line_plot(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    x_range: Option<(f64, f64)>,
) -> String {
    let (w, h) = (560.0, 330.0);
    let (ml, mr, mt, mb) = (62.0, 14.0, 30.0, 46.0);
    let pts = || {
        series.iter().flat_map(|s| {
            s.x.iter().enumerate().filter_map(move |(i, &x)| {
                let y = s.y[i];
                let e = s.err.get(i).copied().unwrap_or(0.0);
                (x.is_finite() && y.is_finite()).then_some((x, y - e, y + e))
            })
        })
    };
    let (mut x0, mut x1) = x_range.unwrap_or((f64::INFINITY, f64::NEG_INFINITY));
    if x_range.is_none() {
        for (x, _, _) in pts() {
            x0 = x0.min(x);
            x1 = x1.max(x);
        }
    }
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, lo, hi) in pts() {
        if x >= x0 && x <= x1 {
            y0 = y0.min(lo);
            y1 = y1.max(hi);
        }
    }
    if !x0.is_finite() || !x1.is_finite() || x1 <= x0 {
        (x0, x1) = (0.0, 1.0);
    }
    if !y0.is_finite() || !y1.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if y0 > 0.0 && y0 < 0.3 * y1 {
        y0 = 0.0;
    }
    let pad = 0.05 * (y1 - y0).max(1e-12);
    let (y0, y1) = (y0 - if y0 == 0.0 { 0.0 } else { pad }, y1 + pad);
    let sx = |x: f64| ml + (x - x0) / (x1 - x0) * (w - ml - mr);
    let sy = |y: f64| h - mb - (y - y0) / (y1 - y0) * (h - mt - mb);
    let frame = Frame {
        w,
        h,
        ml,
        mr,
        mt,
        mb,
    };
    let xt: Vec<(f64, String)> = ticks(x0, x1, 8)
        .into_iter()
        .map(|t| (sx(t), fmt_tick(t)))
        .collect();
    let yt: Vec<(f64, String)> = ticks(y0, y1, 6)
        .into_iter()
        .map(|t| (sy(t), fmt_tick(t)))
        .collect();
    let clip = format!("c{:x}", crate::scene::fnv1a(title.as_bytes()));
    let mut s = frame.open(title, (xlabel, ylabel), &xt, &yt, &clip);
    for se in series {
        // NaN marks an undefined bin (e.g. T where a species has no samples): left out,
        // never drawn as 0.
        let idx: Vec<usize> = (0..se.x.len())
            .filter(|&i| se.x[i].is_finite() && se.y[i].is_finite())
            .filter(|&i| se.err.get(i).is_none_or(|e| e.is_finite()))
            .collect();
        if !se.err.is_empty() {
            let mut poly = String::new();
            for &i in &idx {
                let _ = write!(poly, "{:.1},{:.1} ", sx(se.x[i]), sy(se.y[i] + se.err[i]));
            }
            for &i in idx.iter().rev() {
                let _ = write!(poly, "{:.1},{:.1} ", sx(se.x[i]), sy(se.y[i] - se.err[i]));
            }
            let _ = write!(
                s,
                r#"<polygon points="{poly}" fill="{}" fill-opacity="0.22" stroke="none"/>"#,
                se.color
            );
        }
        polyline(
            &mut s,
            idx.iter().map(|&i| (sx(se.x[i]), sy(se.y[i]))),
            se.color,
            se.dashed,
        );
    }
    s.push_str("</g>");
    for (k, se) in series.iter().enumerate() {
        let y = mt + 14.0 + 16.0 * k as f64;
        let x = w - mr - 150.0;
        let _ = write!(
            s,
            r#"<line x1="{x}" y1="{}" x2="{}" y2="{}" stroke="{}" stroke-width="3"/><text x="{}" y="{}">{}</text>"#,
            y - 4.0,
            x + 18.0,
            y - 4.0,
            se.color,
            x + 24.0,
            y,
            esc(&se.label)
        );
    }
    s.push_str("</svg>");
    s
}

/// How a series of a log–log plot is drawn.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    /// Markers with ±1σ error bars, no line.
    Points,
}

pub struct LogSeries {
    pub label: String,
    pub color: &'static str,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// One standard error per point (empty = none); drawn as bars for `Points`.
    pub err: Vec<f64>,
    pub style: Style,
}

/// Tick values of a log axis over [lo, hi] (both > 0): decades, with 2 and 5 when the
/// range spans fewer than three decades.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mults: &[f64] = if b - a < 3 { &[1.0, 2.0, 5.0] } else { &[1.0] };
    let mut out = Vec::new();
    for d in a..=b {
        for m in mults {
            let v = m * 10f64.powi(d);
            if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                out.push(v);
            }
        }
    }
    out
}

fn fmt_log_tick(v: f64) -> String {
    if (1e-3..1e5).contains(&v) {
        fmt_tick(v)
    } else {
        let e = v.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        if (m - 1.0).abs() < 1e-9 {
            format!("1e{e}")
        } else {
            format!("{m:.0}e{e}")
        }
    }
}

/// A plot with logarithmic x and y axes; points with non-positive coordinates are left
/// out.
pub fn loglog_plot(title: &str, xlabel: &str, ylabel: &str, series: &[LogSeries]) -> String {
    let (w, h) = (600.0, 380.0);
    let (ml, mr, mt, mb) = (62.0, 170.0, 30.0, 46.0);
    let good = |x: f64, y: f64| x > 0.0 && y > 0.0 && x.is_finite() && y.is_finite();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for se in series {
        for i in 0..se.x.len() {
            if good(se.x[i], se.y[i]) {
                x0 = x0.min(se.x[i]);
                x1 = x1.max(se.x[i]);
                y0 = y0.min(se.y[i]);
                y1 = y1.max(se.y[i]);
            }
        }
    }
    if !(x0.is_finite() && x1 > 0.0) {
        (x0, x1) = (1.0, 10.0);
    }
    if !(y0.is_finite() && y1 > 0.0) {
        (y0, y1) = (1.0, 10.0);
    }
    // At least a factor 3 on each axis, and a margin of 10%.
    let widen = |lo: f64, hi: f64| {
        let (lo, hi) = if hi / lo < 3.0 {
            let c = (lo * hi).sqrt();
            (c / 3f64.sqrt(), c * 3f64.sqrt())
        } else {
            (lo, hi)
        };
        (lo / 1.1, hi * 1.1)
    };
    let ((x0, x1), (y0, y1)) = (widen(x0, x1), widen(y0, y1));
    let (lx0, lx1, ly0, ly1) = (x0.log10(), x1.log10(), y0.log10(), y1.log10());
    let sx = |x: f64| ml + (x.log10() - lx0) / (lx1 - lx0) * (w - ml - mr);
    let sy = |y: f64| h - mb - (y.max(y0).log10() - ly0) / (ly1 - ly0) * (h - mt - mb);
    let frame = Frame {
        w,
        h,
        ml,
        mr,
        mt,
        mb,
    };
    let xt: Vec<(f64, String)> = log_ticks(x0, x1)
        .into_iter()
        .map(|t| (sx(t), fmt_log_tick(t)))
        .collect();
    let yt: Vec<(f64, String)> = log_ticks(y0, y1)
        .into_iter()
        .map(|t| (sy(t), fmt_log_tick(t)))
        .collect();
    let clip = format!("l{:x}", crate::scene::fnv1a(title.as_bytes()));
    let mut s = frame.open(title, (xlabel, ylabel), &xt, &yt, &clip);
    for se in series {
        let idx: Vec<usize> = (0..se.x.len())
            .filter(|&i| good(se.x[i], se.y[i]))
            .collect();
        match se.style {
            Style::Points => {
                for &i in &idx {
                    let (x, y) = (sx(se.x[i]), sy(se.y[i]));
                    if let Some(&e) = se.err.get(i).filter(|e| **e > 0.0) {
                        let _ = write!(
                            s,
                            r#"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{}"/>"#,
                            sy(se.y[i] + e),
                            sy(se.y[i] - e),
                            se.color
                        );
                    }
                    let _ = write!(
                        s,
                        r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{}"/>"#,
                        se.color
                    );
                }
            }
            Style::Line | Style::Dashed => {
                polyline(
                    &mut s,
                    idx.iter().map(|&i| (sx(se.x[i]), sy(se.y[i]))),
                    se.color,
                    se.style == Style::Dashed,
                );
            }
        }
    }
    s.push_str("</g>");
    for (k, se) in series.iter().enumerate() {
        let y = mt + 10.0 + 16.0 * k as f64;
        let x = w - mr + 8.0;
        let _ = write!(
            s,
            r#"<line x1="{x}" y1="{}" x2="{}" y2="{}" stroke="{}" stroke-width="3"{}/><text x="{}" y="{}" font-size="11">{}</text>"#,
            y - 4.0,
            x + 16.0,
            y - 4.0,
            se.color,
            if se.style == Style::Dashed {
                r#" stroke-dasharray="4 2""#
            } else {
                ""
            },
            x + 20.0,
            y,
            esc(&se.label)
        );
    }
    s.push_str("</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        let t = ticks(0.0, 30.0, 6);
        assert_eq!(t, vec![0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]);
        let t = ticks(0.013, 0.087, 6);
        assert!(t.first().unwrap() >= &0.013 && t.last().unwrap() <= &0.087);
    }

    #[test]
    fn plot_is_one_svg_element_with_every_series() {
        let s = Series {
            label: "a<b".into(),
            color: COLORS[0],
            x: vec![0.0, 1.0, 2.0],
            y: vec![1.0, f64::NAN, 3.0],
            err: vec![0.1, 0.1, 0.1],
            dashed: false,
        };
        let svg = line_plot("t", "x", "y", &[s], None);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("a&lt;b") && svg.contains("<polyline") && svg.contains("<polygon"));
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn loglog_plot_places_decades_evenly_and_skips_non_positive_points() {
        assert_eq!(log_ticks(1.0, 1000.0), vec![1.0, 10.0, 100.0, 1000.0]);
        assert_eq!(log_ticks(1.5, 12.0), vec![2.0, 5.0, 10.0]);
        let s = LogSeries {
            label: "edmd".into(),
            color: COLORS[0],
            x: vec![1.0, 10.0, 100.0, -1.0],
            y: vec![1.0, 0.1, 0.01, 0.5],
            err: vec![0.1, 0.01, 0.001, 0.0],
            style: Style::Points,
        };
        let svg = loglog_plot("f", "s", "err", &[s]);
        assert_eq!(svg.matches("<circle").count(), 3);
        // Equal ratios are equal distances: the three points lie on a straight line.
        let cx: Vec<f64> = svg
            .match_indices("cx=\"")
            .map(|(i, _)| svg[i + 4..].split('"').next().unwrap().parse().unwrap())
            .collect();
        assert!(((cx[1] - cx[0]) - (cx[2] - cx[1])).abs() < 0.2, "{cx:?}");
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }
}
