//! Small fits of the cost study: the 1/sqrt(t) law of standard errors and the weighted
//! straight line used to extrapolate DEM results to infinite stiffness.

use crate::observe::stats::Estimate;
use serde::{Deserialize, Serialize};

/// Weighted least squares y = a + b x with weights 1/σ².
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Line {
    pub intercept: Estimate,
    pub slope: Estimate,
    /// χ² per degree of freedom (NaN with two points: no degrees of freedom).
    #[serde(deserialize_with = "crate::base::io::nan_if_null")]
    pub chi2_per_dof: f64,
    pub points: usize,
}

/// Fit `y = a + b x` to points with standard errors; None with fewer than two distinct x
/// or a non-positive error.
pub fn weighted_line(x: &[f64], y: &[Estimate]) -> Option<Line> {
    if x.len() != y.len() || x.len() < 2 || y.iter().any(|e| !(e.stderr > 0.0)) {
        return None;
    }
    let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&xi, e) in x.iter().zip(y) {
        let w = 1.0 / (e.stderr * e.stderr);
        s += w;
        sx += w * xi;
        sy += w * e.value;
        sxx += w * xi * xi;
        sxy += w * xi * e.value;
    }
    let d = s * sxx - sx * sx;
    if !(d.abs() > 1e-300) || !(d / (s * s) > 1e-18) {
        return None;
    }
    let a = (sxx * sy - sx * sxy) / d;
    let b = (s * sxy - sx * sy) / d;
    let chi2: f64 = x
        .iter()
        .zip(y)
        .map(|(&xi, e)| ((e.value - a - b * xi) / e.stderr).powi(2))
        .sum();
    let dof = x.len() as f64 - 2.0;
    Some(Line {
        intercept: Estimate::new(a, (sxx / d).sqrt()),
        slope: Estimate::new(b, (s / d).sqrt()),
        chi2_per_dof: if dof > 0.0 { chi2 / dof } else { f64::NAN },
        points: x.len(),
    })
}

/// The law σ(t) = C / sqrt(t) fitted to the points where it is expected to hold.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SqrtLaw {
    /// C = σ sqrt(t) (geometric mean over the points used).
    pub c: f64,
    /// Points used for C (sampling times).
    pub used: Vec<f64>,
    /// Per point: σ sqrt(t) / C (1 where the law holds exactly).
    pub ratio: Vec<f64>,
}

/// Fraction by which a point may deviate from C/sqrt(t) and still "hold": the error of a
/// block error from 10–20 blocks is 15–25%.
pub const LAW_TOLERANCE: f64 = 0.3;

/// Fit C over the points with `t >= t_min` (all of them if none qualifies, then the
/// longest only). `t` and `sigma` are parallel; non-finite or non-positive σ are skipped.
pub fn sqrt_law(t: &[f64], sigma: &[f64], t_min: f64) -> Option<SqrtLaw> {
    let ok: Vec<usize> = (0..t.len())
        .filter(|&i| t[i] > 0.0 && sigma[i] > 0.0 && sigma[i].is_finite())
        .collect();
    if ok.is_empty() {
        return None;
    }
    let mut used: Vec<usize> = ok.iter().copied().filter(|&i| t[i] >= t_min).collect();
    if used.is_empty() {
        let last = *ok
            .iter()
            .max_by(|&&a, &&b| t[a].total_cmp(&t[b]))
            .expect("non-empty");
        used.push(last);
    }
    let mean_log = used
        .iter()
        .map(|&i| (sigma[i] * t[i].sqrt()).ln())
        .sum::<f64>()
        / used.len() as f64;
    let c = mean_log.exp();
    Some(SqrtLaw {
        c,
        used: used.iter().map(|&i| t[i]).collect(),
        ratio: (0..t.len()).map(|i| sigma[i] * t[i].sqrt() / c).collect(),
    })
}

/// Sampling time needed for standard error `eps` under σ = C / sqrt(t).
pub fn time_for(c: f64, eps: f64) -> f64 {
    (c / eps).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_line_recovers_a_known_line_and_its_errors() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y: Vec<Estimate> = x
            .iter()
            .map(|&x| Estimate::new(2.0 - 0.5 * x, 0.1))
            .collect();
        let l = weighted_line(&x, &y).unwrap();
        assert!((l.intercept.value - 2.0).abs() < 1e-12);
        assert!((l.slope.value + 0.5).abs() < 1e-12);
        assert!(l.chi2_per_dof.abs() < 1e-20);
        // Unweighted-equivalent errors: σ_b = σ / sqrt(Σ(x − x̄)²) = 0.1 / sqrt(5).
        assert!((l.slope.stderr - 0.1 / 5f64.sqrt()).abs() < 1e-12);
        // A point with a tiny error pulls the line through itself.
        let mut y2 = y.clone();
        y2[0] = Estimate::new(3.0, 1e-6);
        let l2 = weighted_line(&x, &y2).unwrap();
        assert!((l2.intercept.value - 3.0).abs() < 1e-6);
        assert!(weighted_line(&[1.0, 1.0], &y[..2]).is_none());
        assert!(weighted_line(&[1.0], &y[..1]).is_none());
    }

    #[test]
    fn sqrt_law_uses_only_long_runs_and_flags_short_ones() {
        // Long runs follow 2/sqrt(t); the short ones are below the correlation time and
        // their block errors are too small.
        let t = [100.0, 400.0, 1600.0, 6400.0];
        let s = [0.05, 0.08, 2.0 / 40.0, 2.0 / 80.0];
        let f = sqrt_law(&t, &s, 1000.0).unwrap();
        assert!((f.c - 2.0).abs() < 1e-12, "{f:?}");
        assert_eq!(f.used, vec![1600.0, 6400.0]);
        assert!(f.ratio[0] < 1.0 - LAW_TOLERANCE);
        assert!((f.ratio[3] - 1.0).abs() < 1e-12);
        assert!((time_for(2.0, 0.01) - 40_000.0).abs() < 1e-6);
        // Nothing long enough: the longest point alone.
        assert_eq!(sqrt_law(&t, &s, 1e9).unwrap().used, vec![6400.0]);
        assert!(sqrt_law(&[1.0], &[f64::NAN], 0.0).is_none());
    }
}
