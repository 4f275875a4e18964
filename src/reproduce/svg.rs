//! A small hand-written SVG line plot (markers, error bars, legend) for the report:
//! enough to show curves in the manner of the paper's figures, with no dependency.

use std::fmt::Write;

pub struct Curve {
    pub label: String,
    /// (x, y, stderr of y)
    pub pts: Vec<(f64, f64, f64)>,
    pub dashed: bool,
    /// Markers with error bars at the points (sweep results), or a bare line (profiles).
    pub markers: bool,
}

const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

fn nice_step(span: f64) -> f64 {
    let raw = span / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Render curves as an SVG document. Non-finite points are skipped.
pub fn plot(title: &str, xlabel: &str, ylabel: &str, curves: &[Curve]) -> String {
    let (w, h) = (560.0, 360.0);
    let (l, r, t, b) = (64.0, 150.0, 30.0, 46.0);
    let finite = |p: &&(f64, f64, f64)| p.0.is_finite() && p.1.is_finite();
    let all: Vec<(f64, f64, f64)> = curves
        .iter()
        .flat_map(|c| c.pts.iter().filter(finite).copied())
        .collect();
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = write!(
        s,
        r#"<rect width="{w}" height="{h}" fill="white"/><text x="{}" y="18" text-anchor="middle" font-size="13">{}</text>"#,
        l + (w - l - r) / 2.0,
        esc(title)
    );
    if all.is_empty() {
        s.push_str(r#"<text x="200" y="180">no data</text></svg>"#);
        return s;
    }
    let err = |p: &(f64, f64, f64)| if p.2.is_finite() { p.2 } else { 0.0 };
    let (mut x0, mut x1) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (mut y0, mut y1) = all.iter().fold((f64::MAX, f64::MIN), |a, p| {
        (a.0.min(p.1 - err(p)), a.1.max(p.1 + err(p)))
    });
    if x1 <= x0 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    if y1 <= y0 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let pad = (y1 - y0) * 0.05;
    y0 -= pad;
    y1 += pad;
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - t - b);
    let _ = write!(
        s,
        r#"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="black"/>"#,
        w - l - r,
        h - t - b
    );
    for (lo, hi, horizontal) in [(x0, x1, true), (y0, y1, false)] {
        let step = nice_step(hi - lo);
        let mut v = (lo / step).ceil() * step;
        while v <= hi + 1e-12 * step.abs() {
            // As many decimals as the step needs: 0.1-steps print 0.3, not 0.30000000000000004.
            let dec = (-step.log10().floor()).max(0.0) as usize;
            let lab = format!("{:.dec$}", (v / step).round() * step);
            let lab = if lab
                .trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                "0".to_string()
            } else {
                lab
            };
            if horizontal {
                let x = px(v);
                let _ = write!(
                    s,
                    r#"<line x1="{x}" y1="{}" x2="{x}" y2="{}" stroke="black"/><text x="{x}" y="{}" text-anchor="middle">{lab}</text>"#,
                    h - b,
                    h - b + 4.0,
                    h - b + 16.0
                );
            } else {
                let y = py(v);
                let _ = write!(
                    s,
                    r#"<line x1="{}" y1="{y}" x2="{l}" y2="{y}" stroke="black"/><text x="{}" y="{}" text-anchor="end">{lab}</text>"#,
                    l - 4.0,
                    l - 6.0,
                    y + 4.0
                );
            }
            v += step;
        }
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text><text x="14" y="{}" text-anchor="middle" transform="rotate(-90 14 {})">{}</text>"#,
        l + (w - l - r) / 2.0,
        h - 10.0,
        esc(xlabel),
        t + (h - t - b) / 2.0,
        t + (h - t - b) / 2.0,
        esc(ylabel)
    );
    for (i, c) in curves.iter().enumerate() {
        let col = COLOURS[i % COLOURS.len()];
        let pts: Vec<&(f64, f64, f64)> = c.pts.iter().filter(finite).collect();
        let path: Vec<String> = pts
            .iter()
            .map(|p| format!("{:.2},{:.2}", px(p.0), py(p.1)))
            .collect();
        let dash = if c.dashed {
            r#" stroke-dasharray="5,3""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{col}" stroke-width="1.5"{dash} points="{}"/>"#,
            path.join(" ")
        );
        if c.markers {
            for p in &pts {
                let (x, y) = (px(p.0), py(p.1));
                let e = err(p);
                if e > 0.0 {
                    let _ = write!(
                        s,
                        r#"<line x1="{x:.2}" y1="{:.2}" x2="{x:.2}" y2="{:.2}" stroke="{col}"/>"#,
                        py(p.1 - e),
                        py(p.1 + e)
                    );
                }
                let _ = write!(s, r#"<circle cx="{x:.2}" cy="{y:.2}" r="3" fill="{col}"/>"#);
            }
        }
        let ly = t + 12.0 + 16.0 * i as f64;
        let lx = w - r + 10.0;
        let _ = write!(
            s,
            r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{col}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
            lx + 18.0,
            lx + 22.0,
            ly + 4.0,
            esc(&c.label)
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_is_well_formed_and_places_points() {
        let c = Curve {
            label: "δ, N_B<40>".into(),
            pts: vec![(0.0, 0.0, 0.1), (1.0, 1.0, 0.1), (2.0, f64::NAN, 0.0)],
            dashed: false,
            markers: true,
        };
        let s = plot("t", "x", "y", &[c]);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<circle").count(), 2, "the NaN point is skipped");
        assert!(s.contains("N_B&lt;40&gt;"));
        assert!(!s.contains("NaN"));
        // Tick labels are short even for steps like 0.1 (no 0.30000000000000004).
        let c = Curve {
            label: "c".into(),
            pts: vec![(0.3, 0.0, 0.0), (0.9, 0.25, 0.0)],
            dashed: false,
            markers: true,
        };
        let s = plot("t", "x", "y", &[c]);
        assert!(s.contains(">0.3<") && s.contains(">0.05<"), "{s}");
        assert!(!s.contains("0000001"), "{s}");
        assert!(plot("t", "x", "y", &[]).contains("no data"));
    }
}
