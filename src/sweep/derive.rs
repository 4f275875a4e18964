//! Derived quantities from a sweep's points: curves y(x) grouped by other keys, and
//! critical ratios where Z_A = Z_B, by linear interpolation between the bracketing
//! points with the standard errors propagated.

use super::exec::PointResult;
use crate::observe::stats::Estimate;

/// A curve: y ± err against a swept key, for one value of the grouping keys.
#[derive(Debug, Clone)]
pub struct Series {
    /// `key=value, …` of the grouping keys (empty when there are none).
    pub label: String,
    pub group: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<Estimate>,
}

/// Group `points` by the values of `group_by` and sort each group by `x_key`; `y`
/// picks the quantity (points where it gives None are left out).
pub fn series(
    points: &[PointResult],
    x_key: &str,
    group_by: &[&str],
    y: impl Fn(&PointResult) -> Option<Estimate>,
) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    for p in points {
        let (Some(x), Some(v)) = (p.num(x_key), y(p)) else {
            continue;
        };
        let g: Vec<f64> = group_by
            .iter()
            .map(|k| p.num(k).unwrap_or(f64::NAN))
            .collect();
        let i = match out.iter().position(|s| same(&s.group, &g)) {
            Some(i) => i,
            None => {
                out.push(Series {
                    label: group_by
                        .iter()
                        .zip(&g)
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    group: g,
                    x: vec![],
                    y: vec![],
                });
                out.len() - 1
            }
        };
        out[i].x.push(x);
        out[i].y.push(v);
    }
    for s in &mut out {
        let mut idx: Vec<usize> = (0..s.x.len()).collect();
        idx.sort_by(|&a, &b| s.x[a].total_cmp(&s.x[b]));
        s.x = idx.iter().map(|&i| s.x[i]).collect();
        s.y = idx.iter().map(|&i| s.y[i]).collect();
    }
    out.sort_by(|a, b| {
        a.group
            .iter()
            .zip(&b.group)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Z_B − Z_A with the standard errors added in quadrature (the two centres of mass come
/// from the same run; ignoring their correlation makes the error conservative).
pub fn z_gap(p: &PointResult) -> Option<Estimate> {
    let (a, b) = (p.z.first()?, p.z.get(1)?);
    Some(Estimate::new(
        b.value - a.value,
        (a.stderr.powi(2) + b.stderr.powi(2)).sqrt(),
    ))
}

/// Where a curve crosses zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    pub x: f64,
    /// Total error: the statistical one and the interpolation one in quadrature.
    pub stderr: f64,
    /// Index of the lower bracketing point.
    pub lo: usize,
    /// Part of the error from the points' standard errors.
    pub stat: f64,
    /// Part of the error from the grid: how far a parabola through a neighbouring third
    /// point puts the crossing (0 with only two points, or where the curve is straight).
    pub interp: f64,
}

/// Root of the parabola through three points that lies in [lo, hi] (the closest to
/// `near` if both do), or None.
fn parabola_root(p: [(f64, f64); 3], lo: f64, hi: f64, near: f64) -> Option<f64> {
    let [(x0, y0), (x1, y1), (x2, y2)] = p;
    // Newton's divided differences: y = y0 + d1 (x − x0) + d2 (x − x0)(x − x1).
    let d1 = (y1 - y0) / (x1 - x0);
    let d2 = ((y2 - y1) / (x2 - x1) - d1) / (x2 - x0);
    // a x² + b x + c with u = x − x0.
    let (a, b, c) = (d2, d1 - d2 * (x1 - x0), y0);
    let roots: Vec<f64> = if a.abs() < 1e-12 * (b.abs() + c.abs()) {
        if b == 0.0 {
            vec![]
        } else {
            vec![-c / b]
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            vec![]
        } else {
            let q = -0.5 * (b + b.signum() * disc.sqrt());
            let mut r = vec![q / a];
            if q != 0.0 {
                r.push(c / q);
            }
            r
        }
    };
    roots
        .into_iter()
        .map(|u| u + x0)
        .filter(|x| *x >= lo && *x <= hi)
        .min_by(|a, b| (a - near).abs().total_cmp(&(b - near).abs()))
}

/// Every sign change of y between neighbouring x (sorted ascending), located by linear
/// interpolation x* = x₁ + (x₂ − x₁)·y₁/(y₁ − y₂), with the statistical error
/// σ² = (x₂ − x₁)²·(y₂²σ₁² + y₁²σ₂²)/(y₁ − y₂)⁴ from the two points' errors, and an
/// interpolation error: the largest shift of the crossing when a parabola through one
/// more neighbouring point (below or above the bracket) replaces the straight line —
/// where Z_B jumps between grid points the straight line is no better than that.
/// A point exactly at zero counts as a crossing there.
pub fn crossings(x: &[f64], y: &[Estimate]) -> Vec<Crossing> {
    let mut out = Vec::new();
    for i in 0..x.len().min(y.len()) {
        let y1 = y[i];
        if y1.value == 0.0 {
            out.push(Crossing {
                x: x[i],
                stderr: 0.0,
                lo: i,
                stat: 0.0,
                interp: 0.0,
            });
            continue;
        }
        if i + 1 >= x.len().min(y.len()) {
            break;
        }
        let y2 = y[i + 1];
        if y2.value == 0.0 || (y1.value > 0.0) == (y2.value > 0.0) {
            continue;
        }
        let (x1, x2) = (x[i], x[i + 1]);
        let d = y1.value - y2.value;
        let xs = x1 + (x2 - x1) * y1.value / d;
        let var = (x2 - x1).powi(2)
            * (y2.value.powi(2) * y1.stderr.powi(2) + y1.value.powi(2) * y2.stderr.powi(2))
            / d.powi(4);
        let n = x.len().min(y.len());
        let mut interp: f64 = 0.0;
        for k in [i.checked_sub(1), (i + 2 < n).then_some(i + 2)]
            .into_iter()
            .flatten()
        {
            let mut p = [(x[k], y[k].value), (x1, y1.value), (x2, y2.value)];
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            match parabola_root(p, x1, x2, xs) {
                Some(r) => interp = interp.max((r - xs).abs()),
                // The parabola leaves the bracket without crossing: the grid cannot
                // place the crossing better than the bracket's half width.
                None => interp = interp.max(0.5 * (x2 - x1).abs()),
            }
        }
        let stat = var.sqrt();
        out.push(Crossing {
            x: xs,
            stderr: stat.hypot(interp),
            lo: i,
            stat,
            interp,
        });
    }
    out
}

/// The critical value of `x_key` where Z_A = Z_B for each group: the first crossing of
/// Z_B − Z_A (None for a group whose curve never changes sign).
pub fn critical(
    points: &[PointResult],
    x_key: &str,
    group_by: &[&str],
) -> Vec<(Series, Option<Crossing>)> {
    series(points, x_key, group_by, z_gap)
        .into_iter()
        .map(|s| {
            let c = crossings(&s.x, &s.y).first().copied();
            (s, c)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn e(v: f64, s: f64) -> Estimate {
        Estimate::new(v, s)
    }

    fn point(m: f64, alpha: f64, za: f64, zb: f64) -> PointResult {
        PointResult {
            id: format!("m{m}a{alpha}"),
            keys: vec![
                ("species.B.mass".into(), toml::Value::Float(m)),
                ("species.B.restitution".into(), toml::Value::Float(alpha)),
            ],
            seed: 1,
            z: vec![e(za, 0.03), e(zb, 0.04)],
            ratio: None,
            delta: None,
            verdict: None,
            wall_seconds: 0.0,
            dir: PathBuf::new(),
            stationary: None,
            warmup_used: None,
            replicas: 1,
        }
    }

    #[test]
    fn crossing_of_a_line_is_exact_and_its_error_propagates() {
        // y = 2x − 1 → x* = 0.5; with σ₁ = σ₂ = σ and y₁ = −y₂ the formula gives
        // σ_x = Δx·σ·sqrt(2)·|y|/(2|y|)² = Δx σ / (sqrt(2)·2|y|).
        let x = [0.0, 1.0];
        let y = [e(-1.0, 0.1), e(1.0, 0.1)];
        let c = crossings(&x, &y);
        assert_eq!(c.len(), 1);
        assert!((c[0].x - 0.5).abs() < 1e-15);
        let want = 0.1 * 2f64.sqrt() / 4.0;
        assert!((c[0].stderr - want).abs() < 1e-15, "{}", c[0].stderr);
        // Off-centre: y = 4x − 1 on [0, 0.5, 1] → x* = 0.25, in the first interval.
        let c = crossings(&[0.0, 0.5, 1.0], &[e(-1.0, 0.0), e(1.0, 0.0), e(3.0, 0.0)]);
        assert_eq!((c.len(), c[0].lo), (1, 0));
        assert!((c[0].x - 0.25).abs() < 1e-15 && c[0].stderr == 0.0);
        // No sign change: none; two sign changes: both.
        assert!(crossings(&x, &[e(1.0, 0.1), e(2.0, 0.1)]).is_empty());
        let c = crossings(&[0.0, 1.0, 2.0], &[e(1.0, 0.0), e(-1.0, 0.0), e(1.0, 0.0)]);
        assert_eq!(c.iter().map(|c| c.x).collect::<Vec<_>>(), [0.5, 1.5]);
        // Curved: the parabola through (0, 1), (1, −1), (2, 1) is 2(x − 1)² − 1, whose
        // root in [0, 1] is 1 − 1/√2: the grid error is |0.5 − 0.2929|.
        let want = 0.5 - (1.0 - 0.5f64.sqrt());
        assert!((c[0].interp - want).abs() < 1e-12, "{}", c[0].interp);
        assert!((c[0].stderr - want).abs() < 1e-12);
        // Straight, with errors: no grid error, the statistical one alone.
        let c = crossings(&[0.0, 0.5, 1.0], &[e(-1.0, 0.1), e(1.0, 0.1), e(3.0, 0.1)]);
        assert!(c[0].interp < 1e-12 && c[0].stderr == c[0].stat && c[0].stat > 0.0);
    }

    #[test]
    fn critical_mass_ratio_on_synthetic_points() {
        // Z_B − Z_A = 2(m − m*(α)) with m*(0.5) = 0.6, m*(0.8) = 0.45: shuffled input.
        let mstar = |a: f64| if a < 0.6 { 0.6 } else { 0.45 };
        let mut pts = Vec::new();
        for &m in &[1.0, 0.3, 0.7, 0.5] {
            for &a in &[0.8, 0.5] {
                pts.push(point(m, a, 10.0, 10.0 - 2.0 * (m - mstar(a))));
            }
        }
        let c = critical(&pts, "species.B.mass", &["species.B.restitution"]);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].0.group, [0.5]);
        assert_eq!(c[0].0.x, [0.3, 0.5, 0.7, 1.0]);
        let (c5, c8) = (c[0].1.unwrap(), c[1].1.unwrap());
        assert!((c5.x - 0.6).abs() < 1e-12, "{c5:?}");
        assert!((c8.x - 0.45).abs() < 1e-12, "{c8:?}");
        // Gap error 0.05 at both ends of a 0.2 interval, y = ±0.2 at m* = 0.6 mid-way.
        let want = 0.2 * (2.0f64 * 0.2 * 0.2 * 0.05 * 0.05).sqrt() / 0.4f64.powi(2);
        assert!((c5.stderr - want).abs() < 1e-12, "{} vs {want}", c5.stderr);
        // A group that never crosses gives None.
        let flat: Vec<PointResult> = [0.3, 0.5]
            .iter()
            .map(|&m| point(m, 0.5, 10.0, 9.0))
            .collect();
        assert!(critical(&flat, "species.B.mass", &[])[0].1.is_none());
    }
}
