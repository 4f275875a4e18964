//! SVG plots for every report (comparison, reproduction, cost, calibration): one tick
//! algorithm, one escaping function, self-contained SVG (no scripts, fonts or links),
//! so a report is one file that any browser shows.
//!
//! The bottom layer of the reports: it knows numbers and labels, nothing of runs. Every
//! axis carries a [`Label`] with a unit in brackets or the word "dimensionless", and
//! non-finite values are gaps in lines and bands, never zeros.

use std::fmt::Write;

/// Escape text for HTML and SVG content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// Colours of successive series (matplotlib's "tab10").
pub const COLORS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

/// What an axis label says after the name of a dimensionless quantity.
pub const DIMENSIONLESS: &str = "(dimensionless)";

/// An axis label: a quantity and its unit, or a declared dimensionless quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Label(String);

impl Label {
    /// `name [unit]`.
    pub fn unit(name: &str, unit: &str) -> Label {
        Label(format!("{name} [{unit}]"))
    }
    /// `name (dimensionless)`.
    pub fn dimensionless(name: &str) -> Label {
        Label(format!("{name} {DIMENSIONLESS}"))
    }
    pub fn text(&self) -> &str {
        &self.0
    }
}

/// How a series is drawn. Lines get a ±1σ band, points get ±1σ bars.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    Points,
    /// Points with bars joined by a thin line (a sweep's curve).
    Joined,
}

impl Style {
    fn markers(self) -> bool {
        matches!(self, Style::Points | Style::Joined)
    }
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: &'static str,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// One standard error per point (empty = none).
    pub err: Vec<f64>,
    pub style: Style,
}

impl Series {
    pub fn new(label: impl Into<String>, color: &'static str, style: Style) -> Series {
        Series {
            label: label.into(),
            color,
            x: vec![],
            y: vec![],
            err: vec![],
            style,
        }
    }
    /// Points (x, y, stderr).
    pub fn points(mut self, pts: impl IntoIterator<Item = (f64, f64, f64)>) -> Series {
        for (x, y, e) in pts {
            self.x.push(x);
            self.y.push(y);
            self.err.push(e);
        }
        self
    }
    /// Points without errors.
    pub fn xy(mut self, x: Vec<f64>, y: Vec<f64>) -> Series {
        self.x = x;
        self.y = y;
        self.err.clear();
        self
    }
}

/// A reference drawn in black over the data (the paper's values, a fitted law's end).
#[derive(Debug, Clone)]
pub enum Mark {
    /// Horizontal dotted line at y.
    HLine { y: f64, label: String },
    /// Vertical dotted line at x.
    VLine { x: f64, label: String },
    /// A hollow diamond at (x, y).
    Point { x: f64, y: f64, label: String },
}

#[derive(Debug, Clone)]
pub struct Axis {
    pub label: Label,
    pub log: bool,
    /// Fixed range; `None` = the data's.
    pub range: Option<(f64, f64)>,
}

impl Axis {
    pub fn linear(label: Label) -> Axis {
        Axis {
            label,
            log: false,
            range: None,
        }
    }
    pub fn log(label: Label) -> Axis {
        Axis {
            label,
            log: true,
            range: None,
        }
    }
    pub fn range(mut self, lo: f64, hi: f64) -> Axis {
        self.range = Some((lo, hi));
        self
    }
}

/// One panel: a y axis and what is drawn against it. Panels of a plot share the x axis.
#[derive(Debug, Clone)]
pub struct Panel {
    pub y: Axis,
    pub series: Vec<Series>,
    pub marks: Vec<Mark>,
    /// A grey band between two y values (e.g. ±tolerance on a residual panel).
    pub shade: Option<(f64, f64)>,
    /// Height of the plotting area in pixels.
    pub height: f64,
}

impl Panel {
    pub fn new(y: Axis, series: Vec<Series>) -> Panel {
        Panel {
            y,
            series,
            marks: vec![],
            shade: None,
            height: 230.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Plot {
    pub title: String,
    pub x: Axis,
    /// The main panel first; residual panels under it.
    pub panels: Vec<Panel>,
    /// Width of the whole SVG in pixels.
    pub width: f64,
}

impl Plot {
    pub fn new(title: impl Into<String>, x: Axis, main: Panel) -> Plot {
        Plot {
            title: title.into(),
            x,
            panels: vec![main],
            width: 640.0,
        }
    }
    pub fn under(mut self, p: Panel) -> Plot {
        self.panels.push(p);
        self
    }
    pub fn width(mut self, w: f64) -> Plot {
        self.width = w;
        self
    }
    pub fn render(&self) -> String {
        render(self)
    }
}

/// Tick values: "nice" steps (1, 2, 2.5, 5 × 10ᵏ) on a linear axis, decades (with 2 and
/// 5 between them when the range spans fewer than three) on a log axis.
pub fn ticks(lo: f64, hi: f64, log: bool) -> Vec<f64> {
    if !(hi > lo) || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    if log {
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
        return out;
    }
    let step = linear_step(lo, hi);
    let mut out = Vec::new();
    let mut k = (lo / step - 1e-9).ceil();
    while k * step <= hi + 1e-9 * step {
        let t = k * step;
        out.push(if t.abs() < 1e-9 * step { 0.0 } else { t });
        k += 1.0;
    }
    out
}

fn linear_step(lo: f64, hi: f64) -> f64 {
    let raw = (hi - lo) / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag)
}

/// Labels of the ticks of one axis, in one format: plain decimals with as many places as
/// the step needs, or, when a tick is ≥ 10⁵ or a non-zero one < 10⁻³, every tick as
/// m×10ᵏ (SVG markup with a superscript).
pub fn tick_labels(t: &[f64], log: bool) -> Vec<String> {
    let big = t
        .iter()
        .any(|v| v.abs() >= 1e5 || (*v != 0.0 && v.abs() < 1e-3));
    if big {
        return t.iter().map(|&v| power_label(v)).collect();
    }
    if log {
        // Each its own places (0.01, 0.1, 1): a log axis has no common step.
        return t
            .iter()
            .map(|&v| {
                let dec = (-(v.log10().floor())).max(0.0) as usize;
                format!("{v:.dec$}")
            })
            .collect();
    }
    let step = if t.len() >= 2 {
        t[1] - t[0]
    } else {
        t.first().map_or(1.0, |v| v.abs().max(1.0))
    };
    let mut dec = (-(step.log10().floor())).max(0.0) as usize;
    // 2.5-steps need one place more than their magnitude.
    if ((step / 10f64.powi(-(dec as i32))) - 2.5).abs() < 1e-6 {
        dec += 1;
    }
    t.iter()
        .map(|&v| {
            let s = format!("{v:.dec$}");
            if s.trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                format!("{:.dec$}", 0.0)
            } else {
                s
            }
        })
        .collect()
}

fn power_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    let m = v / 10f64.powi(e);
    let exp = format!(r#"10<tspan dy="-5" font-size="9">{e}</tspan><tspan dy="5"></tspan>"#);
    if (m - 1.0).abs() < 1e-9 {
        exp
    } else if (m + 1.0).abs() < 1e-9 {
        format!("−{exp}")
    } else {
        let m = format!("{m:.1}");
        format!("{}×{exp}", m.trim_end_matches('0').trim_end_matches('.'))
    }
}

/// Maps data to pixels on one axis.
#[derive(Clone, Copy)]
struct Scale {
    lo: f64,
    hi: f64,
    p0: f64,
    p1: f64,
    log: bool,
}

impl Scale {
    fn at(&self, v: f64) -> f64 {
        let f = |x: f64| if self.log { x.log10() } else { x };
        self.p0 + (f(v) - f(self.lo)) / (f(self.hi) - f(self.lo)) * (self.p1 - self.p0)
    }
}

fn usable(v: f64, log: bool) -> bool {
    v.is_finite() && (!log || v > 0.0)
}

/// Range of the data (and errors) on an axis, padded; fixed ranges are kept.
fn data_range(vals: impl Iterator<Item = f64>, axis: &Axis, pad_zero: bool) -> (f64, f64) {
    if let Some(r) = axis.range {
        return r;
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| usable(*v, axis.log)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if axis.log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    if axis.log {
        // At least a factor 3, and 10 % either side.
        if hi / lo < 3.0 {
            let c = (lo * hi).sqrt();
            (lo, hi) = (c / 3f64.sqrt(), c * 3f64.sqrt());
        }
        return (lo / 1.1, hi * 1.1);
    }
    if hi - lo < 1e-12 * hi.abs().max(1.0) {
        let d = 0.5 * hi.abs().max(1e-3);
        return (lo - d, hi + d);
    }
    if pad_zero && lo > 0.0 && lo < 0.3 * hi {
        lo = 0.0;
    }
    let pad = 0.05 * (hi - lo);
    (if lo == 0.0 { 0.0 } else { lo - pad }, hi + pad)
}

/// Runs of consecutive drawable indices (gaps at non-finite values).
fn segments(s: &Series, xs: &Scale, ys: &Scale) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![];
    let mut cur = vec![];
    for i in 0..s.x.len().min(s.y.len()) {
        if usable(s.x[i], xs.log) && usable(s.y[i], ys.log) {
            cur.push(i);
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn err_of(s: &Series, i: usize) -> f64 {
    s.err
        .get(i)
        .copied()
        .filter(|e| e.is_finite() && *e > 0.0)
        .unwrap_or(0.0)
}

fn dash(style: Style) -> &'static str {
    if style == Style::Dashed {
        r#" stroke-dasharray="7 4""#
    } else {
        ""
    }
}

/// Render a plot as one `<svg>` element.
pub fn render(p: &Plot) -> String {
    let legend_w = legend_width(p);
    let (ml, mt, gap, mb) = (66.0, 30.0, 12.0, 46.0);
    let w = p.width;
    let x1p = w - legend_w;
    let heights: f64 = p.panels.iter().map(|q| q.height).sum();
    let h = mt + heights + gap * (p.panels.len().saturating_sub(1)) as f64 + mb;
    let xr = data_range(
        p.panels
            .iter()
            .flat_map(|q| q.series.iter().flat_map(|s| s.x.iter().copied())),
        &p.x,
        false,
    );
    let xs = Scale {
        lo: xr.0,
        hi: xr.1,
        p0: ml,
        p1: x1p,
        log: p.x.log,
    };
    let id = plot_id(p);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" class="plot" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="{w}" height="{h}" fill="white"/>"#
    );
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
        (ml + x1p) / 2.0,
        esc(&p.title)
    );
    let xt = ticks(xs.lo, xs.hi, xs.log);
    let xl = tick_labels(&xt, xs.log);
    let mut top = mt;
    let mut legend: Vec<(String, &'static str, Style)> = vec![];
    let mut marks_legend: Vec<(String, bool)> = vec![];
    for (k, q) in p.panels.iter().enumerate() {
        let bottom = top + q.height;
        let ys = y_scale(q, &xs, k == 0, top, bottom);
        let b = PanelBox {
            ml,
            x1p,
            top,
            bottom,
        };
        frame_and_x_grid(&mut s, q, &xs, b, &xt, &xl, k + 1 == p.panels.len());
        y_grid(&mut s, q, &ys, b);
        let clip = format!("c{id:x}-{k}");
        let _ = write!(
            s,
            r#"<clipPath id="{clip}"><rect x="{ml}" y="{top}" width="{:.1}" height="{}"/></clipPath><g clip-path="url(#{clip})">"#,
            x1p - ml,
            q.height
        );
        shade_and_zero(&mut s, q, &ys, ml, x1p);
        // Bands first, then solid lines, dashed lines over them, points on top: a dashed
        // line drawn last stays visible where it coincides with a solid one.
        draw_bands(&mut s, q, &xs, &ys);
        draw_lines(&mut s, q, &xs, &ys);
        draw_markers(&mut s, q, &xs, &ys);
        draw_marks(&mut s, q, &xs, &ys, b, &mut marks_legend);
        s.push_str("</g>");
        for se in &q.series {
            if !legend
                .iter()
                .any(|(l, c, st)| *l == se.label && *c == se.color && *st == se.style)
            {
                legend.push((se.label.clone(), se.color, se.style));
            }
        }
        top = bottom + gap;
    }
    let _ = write!(
        s,
        r#"<text class="axis-label" x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        (ml + x1p) / 2.0,
        h - 8.0,
        esc(p.x.label.text())
    );
    draw_legend(&mut s, legend, marks_legend, x1p, mt);
    s.push_str("</svg>");
    s
}

/// The legend column's width: it fits the longest entry (about 6.2 px a character at
/// 11 px).
fn legend_width(p: &Plot) -> f64 {
    let longest = p
        .panels
        .iter()
        .flat_map(|q| {
            q.series
                .iter()
                .map(|s| s.label.chars().count())
                .chain(q.marks.iter().map(|m| match m {
                    Mark::HLine { label, .. }
                    | Mark::VLine { label, .. }
                    | Mark::Point { label, .. } => label.chars().count(),
                }))
        })
        .max()
        .unwrap_or(0);
    (36.0 + 6.2 * longest as f64).clamp(120.0, 0.42 * p.width)
}

/// An id for the plot's clip paths, from its title, labels and first values (so that
/// two plots on one page do not share one).
fn plot_id(p: &Plot) -> u64 {
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    std::hash::Hash::hash(&p.title, &mut hasher);
    std::hash::Hash::hash(p.x.label.text(), &mut hasher);
    for q in &p.panels {
        for s in &q.series {
            std::hash::Hash::hash(&s.label, &mut hasher);
            for v in s.y.iter().take(8) {
                std::hash::Hash::hash(&v.to_bits(), &mut hasher);
            }
        }
    }
    std::hash::Hasher::finish(&hasher)
}

/// A panel's y scale: the range of its series (with their errors), marks and shading
/// within the x range.
fn y_scale(q: &Panel, xs: &Scale, first: bool, top: f64, bottom: f64) -> Scale {
    let inx = |x: f64| x >= xs.lo.min(xs.hi) && x <= xs.hi.max(xs.lo);
    let yvals = q
        .series
        .iter()
        .flat_map(|se| {
            (0..se.x.len().min(se.y.len()))
                .filter(|&i| inx(se.x[i]))
                .flat_map(move |i| {
                    let e = err_of(se, i);
                    let lo = if q.y.log && se.y[i] - e <= 0.0 {
                        se.y[i]
                    } else {
                        se.y[i] - e
                    };
                    [lo, se.y[i] + e]
                })
        })
        .chain(q.marks.iter().filter_map(|m| match m {
            Mark::HLine { y, .. } | Mark::Point { y, .. } => Some(*y),
            Mark::VLine { .. } => None,
        }))
        .chain(q.shade.iter().flat_map(|(a, b)| [*a, *b]));
    let yr = data_range(yvals, &q.y, first);
    Scale {
        lo: yr.0,
        hi: yr.1,
        p0: bottom,
        p1: top,
        log: q.y.log,
    }
}

/// A panel's frame and its vertical grid lines; the x tick labels under the last panel.
fn frame_and_x_grid(
    s: &mut String,
    q: &Panel,
    xs: &Scale,
    b: PanelBox,
    xt: &[f64],
    xl: &[String],
    last: bool,
) {
    let (ml, x1p, top, bottom) = b.edges();
    let _ = write!(
        s,
        r##"<rect x="{ml}" y="{top}" width="{:.1}" height="{}" fill="none" stroke="#444"/>"##,
        x1p - ml,
        q.height
    );
    for (t, lab) in xt.iter().zip(xl) {
        let x = xs.at(*t);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{top}" x2="{x:.1}" y2="{bottom}" stroke="#e2e2e2"/>"##
        );
        if last {
            let _ = write!(
                s,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{lab}</text>"#,
                bottom + 15.0
            );
        }
    }
}

/// A panel's horizontal grid lines, y tick labels and y axis label.
fn y_grid(s: &mut String, q: &Panel, ys: &Scale, b: PanelBox) {
    let (ml, x1p, top, bottom) = b.edges();
    let yt = ticks(ys.lo, ys.hi, ys.log);
    let yl = tick_labels(&yt, ys.log);
    // Few ticks on a short panel.
    let every = if q.height < 150.0 && yt.len() > 4 {
        2
    } else {
        1
    };
    for (j, (t, lab)) in yt.iter().zip(&yl).enumerate() {
        let y = ys.at(*t);
        let _ = write!(
            s,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{x1p:.1}" y2="{y:.1}" stroke="#e2e2e2"/>"##
        );
        if j % every == 0 {
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{lab}</text>"#,
                ml - 5.0,
                y + 4.0
            );
        }
    }
    let mid = (top + bottom) / 2.0;
    let _ = write!(
        s,
        r#"<text class="axis-label" x="14" y="{mid:.1}" text-anchor="middle" transform="rotate(-90 14 {mid:.1})">{}</text>"#,
        esc(q.y.label.text())
    );
}

/// A panel's shaded band and its zero line (on a linear axis spanning zero).
fn shade_and_zero(s: &mut String, q: &Panel, ys: &Scale, ml: f64, x1p: f64) {
    if let Some((a, b)) = q.shade {
        let (ya, yb) = (ys.at(a), ys.at(b));
        let _ = write!(
            s,
            r##"<rect x="{ml}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#000" fill-opacity="0.06"/>"##,
            ya.min(yb),
            x1p - ml,
            (ya - yb).abs()
        );
    }
    if !ys.log && ys.lo < 0.0 && ys.hi > 0.0 {
        let y = ys.at(0.0);
        let _ = write!(
            s,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{x1p:.1}" y2="{y:.1}" stroke="#888"/>"##
        );
    }
}

/// The error bands of the series drawn as lines.
fn draw_bands(s: &mut String, q: &Panel, xs: &Scale, ys: &Scale) {
    for se in q.series.iter().filter(|se| !se.style.markers()) {
        for seg in segments(se, &xs, &ys) {
            if seg.iter().all(|&i| err_of(se, i) == 0.0) {
                continue;
            }
            let mut poly = String::new();
            for &i in &seg {
                let _ = write!(
                    poly,
                    "{:.1},{:.1} ",
                    xs.at(se.x[i]),
                    ys.at(se.y[i] + err_of(se, i))
                );
            }
            for &i in seg.iter().rev() {
                let lo = se.y[i] - err_of(se, i);
                let lo = if ys.log && lo <= 0.0 { ys.lo } else { lo };
                let _ = write!(poly, "{:.1},{:.1} ", xs.at(se.x[i]), ys.at(lo));
            }
            let _ = write!(
                s,
                r#"<polygon points="{poly}" fill="{}" fill-opacity="0.2" stroke="none"/>"#,
                se.color
            );
        }
    }
}

/// The series drawn as lines, solid before dashed (a lone point as a dot).
fn draw_lines(s: &mut String, q: &Panel, xs: &Scale, ys: &Scale) {
    for style in [Style::Joined, Style::Line, Style::Dashed] {
        for se in q.series.iter().filter(|se| se.style == style) {
            for seg in segments(se, &xs, &ys) {
                let pts: String = seg
                    .iter()
                    .map(|&i| format!("{:.1},{:.1} ", xs.at(se.x[i]), ys.at(se.y[i])))
                    .collect();
                if seg.len() == 1 && style != Style::Joined {
                    let i = seg[0];
                    let _ = write!(
                        s,
                        r#"<circle cx="{:.1}" cy="{:.1}" r="1.8" fill="{}"/>"#,
                        xs.at(se.x[i]),
                        ys.at(se.y[i]),
                        se.color
                    );
                    continue;
                }
                let _ = write!(
                    s,
                    r#"<polyline points="{pts}" fill="none" stroke="{}" stroke-width="{}"{}/>"#,
                    se.color,
                    match style {
                        Style::Dashed => 2.2,
                        Style::Joined => 1.0,
                        _ => 1.6,
                    },
                    dash(style)
                );
            }
        }
    }
}

/// The series drawn as markers, with their error bars.
fn draw_markers(s: &mut String, q: &Panel, xs: &Scale, ys: &Scale) {
    for se in q.series.iter().filter(|se| se.style.markers()) {
        for seg in segments(se, &xs, &ys) {
            for i in seg {
                let (x, y) = (xs.at(se.x[i]), ys.at(se.y[i]));
                let e = err_of(se, i);
                if e > 0.0 {
                    let lo = se.y[i] - e;
                    let lo = if ys.log && lo <= 0.0 { ys.lo } else { lo };
                    let _ = write!(
                        s,
                        r#"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{}" stroke-width="1.2"/>"#,
                        ys.at(se.y[i] + e),
                        ys.at(lo),
                        se.color
                    );
                }
                let _ = write!(
                    s,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.2" fill="{}"/>"#,
                    se.color
                );
            }
        }
    }
}

/// A panel's reference marks (lines and points), noted for the legend.
fn draw_marks(
    s: &mut String,
    q: &Panel,
    xs: &Scale,
    ys: &Scale,
    b: PanelBox,
    marks_legend: &mut Vec<(String, bool)>,
) {
    let (ml, x1p, top, bottom) = b.edges();
    for m in &q.marks {
        match m {
            Mark::HLine { y, label } if usable(*y, ys.log) => {
                let y = ys.at(*y);
                let _ = write!(
                    s,
                    r#"<line x1="{ml}" y1="{y:.1}" x2="{x1p:.1}" y2="{y:.1}" stroke="black" stroke-width="1.3" stroke-dasharray="2 3"/>"#
                );
                marks_legend.push((label.clone(), false));
            }
            Mark::VLine { x, label } if usable(*x, xs.log) => {
                let x = xs.at(*x);
                let _ = write!(
                    s,
                    r#"<line x1="{x:.1}" y1="{top}" x2="{x:.1}" y2="{bottom}" stroke="black" stroke-width="1.3" stroke-dasharray="2 3"/>"#
                );
                marks_legend.push((label.clone(), false));
            }
            Mark::Point { x, y, label } if usable(*x, xs.log) && usable(*y, ys.log) => {
                diamond(s, xs.at(*x), ys.at(*y), 5.5);
                marks_legend.push((label.clone(), true));
            }
            _ => {}
        }
    }
}

/// The legend beside the plot, so it never covers data; each entry drawn as its
/// series is (line, dashed line, or marker with a bar).
fn draw_legend(
    s: &mut String,
    legend: Vec<(String, &'static str, Style)>,
    mut marks_legend: Vec<(String, bool)>,
    x1p: f64,
    mt: f64,
) {
    let lx = x1p + 10.0;
    let mut ly = mt + 10.0;
    marks_legend.dedup();
    for (label, color, style) in &legend {
        if *style == Style::Joined {
            let _ = write!(
                s,
                r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{color}" stroke-width="1"/>"#,
                lx + 18.0
            );
        }
        match style {
            Style::Points | Style::Joined => {
                let _ = write!(
                    s,
                    r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="1.2"/><circle cx="{:.1}" cy="{ly:.1}" r="3.2" fill="{color}"/>"#,
                    lx + 9.0,
                    ly - 6.0,
                    lx + 9.0,
                    ly + 6.0,
                    lx + 9.0
                );
            }
            _ => {
                let _ = write!(
                    s,
                    r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{color}" stroke-width="{}"{}/>"#,
                    lx + 20.0,
                    if *style == Style::Dashed { 2.2 } else { 2.0 },
                    dash(*style)
                );
            }
        }
        legend_text(s, lx, &mut ly, label);
    }
    for (label, is_diamond) in &marks_legend {
        if *is_diamond {
            diamond(s, lx + 10.0, ly, 5.0);
        } else {
            let _ = write!(
                s,
                r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="black" stroke-width="1.3" stroke-dasharray="2 3"/>"#,
                lx + 20.0
            );
        }
        legend_text(s, lx, &mut ly, label);
    }
}

/// Where a panel is drawn, in pixels: the plot area's left and right edges, the panel's
/// top and bottom.
#[derive(Clone, Copy)]
struct PanelBox {
    ml: f64,
    x1p: f64,
    top: f64,
    bottom: f64,
}

impl PanelBox {
    /// (left, right, top, bottom), for the SVG format strings that name them.
    fn edges(self) -> (f64, f64, f64, f64) {
        (self.ml, self.x1p, self.top, self.bottom)
    }
}

/// A hollow diamond of half-width `h` at (x, y): the mark of a paper's value.
fn diamond(s: &mut String, x: f64, y: f64, h: f64) {
    let _ = write!(
        s,
        r#"<path d="M{x:.1},{:.1} L{:.1},{y:.1} L{x:.1},{:.1} L{:.1},{y:.1} Z" fill="white" stroke="black" stroke-width="1.5"/>"#,
        y - h,
        x + h,
        y + h,
        x - h
    );
}

/// One legend entry's label at (lx, ly), and the next entry's row.
fn legend_text(s: &mut String, lx: f64, ly: &mut f64, label: &str) {
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-size="11">{}</text>"#,
        lx + 26.0,
        *ly + 4.0,
        esc(label)
    );
    *ly += 16.0;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_nice_and_share_one_format() {
        assert_eq!(
            ticks(0.0, 30.0, false),
            vec![0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
        );
        let t = ticks(0.013, 0.087, false);
        assert!(t[0] >= 0.013 && *t.last().unwrap() <= 0.087);
        assert_eq!(
            tick_labels(&ticks(0.0, 0.3, false), false),
            ["0.00", "0.05", "0.10", "0.15", "0.20", "0.25", "0.30"]
        );
        let l = tick_labels(&ticks(0.0, 1.0, false), false);
        assert!(l.iter().all(|s| s.len() == 3), "{l:?}");
        assert!(!l.iter().any(|s| s.contains("0000001")));
    }

    #[test]
    fn log_ticks_use_one_notation_per_axis() {
        assert_eq!(ticks(1.0, 1000.0, true), vec![1.0, 10.0, 100.0, 1000.0]);
        assert_eq!(ticks(1.5, 12.0, true), vec![2.0, 5.0, 10.0]);
        // No "1000, 10000, 1e5" mix: once one tick needs a power, all get one.
        let l = tick_labels(&ticks(100.0, 1e6, true), true);
        assert!(l.iter().all(|s| s.starts_with("10<tspan")), "{l:?}");
        let l = tick_labels(&ticks(0.01, 10.0, true), true);
        assert_eq!(l[0], "0.01");
        assert!(l.iter().all(|s| !s.contains('e')));
    }

    #[test]
    fn nan_is_a_gap_not_a_zero_and_text_is_escaped() {
        let s = Series::new("a<b", COLORS[0], Style::Line).points([
            (0.0, 1.0, 0.1),
            (1.0, 2.0, 0.1),
            (2.0, f64::NAN, f64::NAN),
            (3.0, 3.0, 0.1),
            (4.0, 3.5, 0.1),
        ]);
        let svg = Plot::new(
            "t",
            Axis::linear(Label::unit("z", "σ_A")),
            Panel::new(Axis::linear(Label::dimensionless("y")), vec![s]),
        )
        .render();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 2, "split at the NaN");
        assert_eq!(svg.matches("<polygon").count(), 2);
        assert!(svg.contains("a&lt;b") && !svg.contains("NaN"));
        assert!(svg.contains(">z [σ_A]<") && svg.contains(">y (dimensionless)<"));
    }

    #[test]
    fn points_have_bars_and_their_legend_has_no_line() {
        let s = Series::new("dem", COLORS[1], Style::Points).points([
            (1.0, 1.0, 0.1),
            (10.0, 0.1, 0.01),
            (100.0, 0.01, 0.001),
            (-1.0, 0.5, 0.0),
        ]);
        let p = Panel::new(Axis::log(Label::unit("err", "1")), vec![s]);
        let svg = Plot::new("f", Axis::log(Label::unit("t", "τ")), p).render();
        assert_eq!(
            svg.matches("<circle").count(),
            4,
            "3 points + legend marker"
        );
        assert!(!svg.contains("<polyline"));
        // Equal ratios are equal distances.
        let cx: Vec<f64> = svg
            .match_indices("cx=\"")
            .map(|(i, _)| svg[i + 4..].split('"').next().unwrap().parse().unwrap())
            .collect();
        assert!(((cx[1] - cx[0]) - (cx[2] - cx[1])).abs() < 0.2, "{cx:?}");
    }

    #[test]
    fn dashed_lines_are_drawn_after_solid_ones() {
        let d = Series::new("edmd", COLORS[2], Style::Dashed).xy(vec![0.0, 1.0], vec![1.0, 1.0]);
        let l = Series::new("twin", COLORS[3], Style::Line).xy(vec![0.0, 1.0], vec![1.0, 1.0]);
        let svg = Plot::new(
            "o",
            Axis::linear(Label::unit("z", "σ_A")),
            Panel::new(Axis::linear(Label::dimensionless("n")), vec![d, l]),
        )
        .render();
        let a = svg.find(COLORS[3]).unwrap();
        let b = svg
            .find(&format!("stroke=\"{}\" stroke-width=\"2.2\"", COLORS[2]))
            .unwrap();
        assert!(b > a);
    }
}
