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
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
        w / 2.0,
        esc(title)
    );
    let _ = write!(
        s,
        r##"<rect x="{ml}" y="{mt}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
        w - ml - mr,
        h - mt - mb
    );
    for t in ticks(x0, x1, 8) {
        let x = sx(t);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{}" stroke="#ddd"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
            mt,
            h - mb,
            h - mb + 15.0,
            fmt_tick(t)
        );
    }
    for t in ticks(y0, y1, 6) {
        let y = sy(t);
        let _ = write!(
            s,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
            w - mr,
            ml - 5.0,
            y + 4.0,
            fmt_tick(t)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        (ml + w - mr) / 2.0,
        h - 8.0,
        esc(xlabel)
    );
    let _ = write!(
        s,
        r#"<text x="14" y="{}" text-anchor="middle" transform="rotate(-90 14 {})">{}</text>"#,
        (mt + h - mb) / 2.0,
        (mt + h - mb) / 2.0,
        esc(ylabel)
    );
    let clip = format!("c{:x}", crate::scene::fnv1a(title.as_bytes()));
    let _ = write!(
        s,
        r#"<clipPath id="{clip}"><rect x="{ml}" y="{mt}" width="{}" height="{}"/></clipPath><g clip-path="url(#{clip})">"#,
        w - ml - mr,
        h - mt - mb
    );
    for se in series {
        let idx: Vec<usize> = (0..se.x.len())
            .filter(|&i| se.x[i].is_finite() && se.y[i].is_finite())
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
        let mut line = String::new();
        for &i in &idx {
            let _ = write!(line, "{:.1},{:.1} ", sx(se.x[i]), sy(se.y[i]));
        }
        let dash = if se.dashed {
            r#" stroke-dasharray="6 3""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<polyline points="{line}" fill="none" stroke="{}" stroke-width="1.6"{dash}/>"#,
            se.color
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
}
