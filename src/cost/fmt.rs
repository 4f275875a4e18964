//! Number formats shared by the cost pages and the headline line (one module, so that
//! `headline` and `report` need not import each other).

/// CPU seconds and time units in one format down a column: three significant digits,
/// and from 100 on whole numbers grouped by thousands ("7 970 s", "412 000 s"), never
/// "4.12e5" beside "7971".
pub(crate) fn secs(x: f64) -> String {
    if !x.is_finite() || x.abs() < 100.0 {
        return g(x);
    }
    let e = x.abs().log10().floor() as i32;
    let unit = 10f64.powi((e - 2).max(0));
    let r = ((x / unit).round() * unit) as u64;
    let digits = r.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push('\u{2009}');
        }
        out.push(ch);
    }
    if x < 0.0 {
        out.insert(0, '−');
    }
    out
}

pub(crate) fn g(x: f64) -> String {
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

/// The ratio and its error as every page prints them (three significant digits), so the
/// headline reads the same in `cost.md`, `compare`'s report and `reference/benchmarks.md`.
pub fn ratio_text(ratio: f64, err: f64) -> String {
    format!("{}× ± {}×", secs(ratio), secs(err))
}
