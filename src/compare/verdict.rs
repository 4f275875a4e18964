//! Segregation verdicts from one run: B on top (Brazil nut effect / buoyancy wins), B at
//! the bottom (reverse BNE / inelasticity wins), mixed, or sandwich (the paper's
//! coexistence: B accumulates both below and above A's density maximum).

use crate::observe::stats::Estimate;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VerdictKind {
    BOnTop,
    BAtBottom,
    Mixed,
    Sandwich,
}

impl VerdictKind {
    pub fn label(self) -> &'static str {
        match self {
            VerdictKind::BOnTop => "B on top (Brazil nut effect)",
            VerdictKind::BAtBottom => "B at the bottom (reverse Brazil nut effect)",
            VerdictKind::Mixed => "mixed",
            VerdictKind::Sandwich => "sandwich (B below and above A's maximum)",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Verdict {
    pub kind: VerdictKind,
    pub label: String,
    /// Probability-like confidence in the verdict (see `detail` for what it is).
    pub confidence: f64,
    pub detail: String,
}

pub use crate::observe::stats::dist::normal_cdf;

/// Three-bin running mean: single bins are too noisy to locate maxima.
fn smooth(p: &[Estimate]) -> Vec<Estimate> {
    (0..p.len())
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(p.len() - 1);
            let k = (hi - lo + 1) as f64;
            let v = p[lo..=hi].iter().map(|e| e.value).sum::<f64>() / k;
            let e = p[lo..=hi]
                .iter()
                .map(|e| e.stderr * e.stderr)
                .sum::<f64>()
                .sqrt()
                / k;
            Estimate::new(v, e)
        })
        .collect()
}

/// Sandwich test on density profiles on common bins: n_B has a maximum below and one
/// above A's maximum, each exceeding the lowest n_B between them by more than `k`
/// standard errors. Returns the weaker of the two significances (in standard errors)
/// and the heights (z_B_low, z_A_max, z_B_high) when it holds.
pub fn sandwich(
    z: &[f64],
    n_a: &[Estimate],
    n_b: &[Estimate],
    k: f64,
) -> Option<(f64, f64, f64, f64)> {
    if z.len() < 5 || n_a.len() != z.len() || n_b.len() != z.len() {
        return None;
    }
    let sa = smooth(n_a);
    let sb = smooth(n_b);
    let argmax = |r: std::ops::Range<usize>, s: &[Estimate]| {
        r.max_by(|&i, &j| s[i].value.total_cmp(&s[j].value))
    };
    let ia = argmax(0..z.len(), &sa)?;
    let i1 = argmax(0..ia, &sb)?;
    let i2 = argmax(ia + 1..z.len(), &sb)?;
    let im = (i1..=i2).min_by(|&i, &j| sb[i].value.total_cmp(&sb[j].value))?;
    if im == i1 || im == i2 {
        return None;
    }
    let sig = |p: usize| {
        let d = sb[p].value - sb[im].value;
        let s = (sb[p].stderr.powi(2) + sb[im].stderr.powi(2)).sqrt();
        if s > 0.0 {
            d / s
        } else if d > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    };
    let s = sig(i1).min(sig(i2));
    (s > k).then_some((s, z[i1], z[ia], z[i2]))
}

/// The verdict of one run of a binary mixture, from Z_B/Z_A (its 95% interval against 1)
/// and, first, the sandwich test on the density profiles.
pub fn verdict(
    ratio: Option<Estimate>,
    z: &[f64],
    n_a: &[Estimate],
    n_b: &[Estimate],
) -> Option<Verdict> {
    if let Some((s, z1, za, z2)) = sandwich(z, n_a, n_b, 2.0) {
        return Some(Verdict {
            kind: VerdictKind::Sandwich,
            label: VerdictKind::Sandwich.label().into(),
            confidence: normal_cdf(s),
            detail: format!(
                "n_B peaks at z = {z1:.2} and z = {z2:.2}, on both sides of A's maximum at z = {za:.2}; \
                 the weaker peak stands {s:.1} standard errors above the dip between them (confidence = Φ of that)"
            ),
        });
    }
    let r = ratio?;
    if !(r.value.is_finite() && r.stderr.is_finite()) {
        return None;
    }
    let lo = r.value - 1.96 * r.stderr;
    let hi = r.value + 1.96 * r.stderr;
    let zs = if r.stderr > 0.0 {
        (r.value - 1.0) / r.stderr
    } else {
        (r.value - 1.0).signum() * f64::INFINITY
    };
    let (kind, confidence, detail) = if lo > 1.0 {
        (
            VerdictKind::BOnTop,
            normal_cdf(zs),
            format!("Z_B/Z_A = {:.4} ± {:.4}, 95% interval [{lo:.4}, {hi:.4}] above 1; confidence = P(Z_B/Z_A > 1)", r.value, r.stderr),
        )
    } else if hi < 1.0 {
        (
            VerdictKind::BAtBottom,
            normal_cdf(-zs),
            format!("Z_B/Z_A = {:.4} ± {:.4}, 95% interval [{lo:.4}, {hi:.4}] below 1; confidence = P(Z_B/Z_A < 1)", r.value, r.stderr),
        )
    } else {
        (
            VerdictKind::Mixed,
            2.0 * (1.0 - normal_cdf(zs.abs())),
            format!("Z_B/Z_A = {:.4} ± {:.4}, 95% interval [{lo:.4}, {hi:.4}] contains 1; confidence = two-sided p-value of Z_B/Z_A = 1", r.value, r.stderr),
        )
    };
    Some(Verdict {
        kind,
        label: kind.label().into(),
        confidence,
        detail,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gauss(z: f64, mu: f64, w: f64, h: f64) -> f64 {
        h * (-(z - mu) * (z - mu) / (2.0 * w * w)).exp()
    }

    fn profile(z: &[f64], f: impl Fn(f64) -> f64, err: f64) -> Vec<Estimate> {
        z.iter().map(|&z| Estimate::new(f(z), err)).collect()
    }

    fn grid() -> Vec<f64> {
        (0..60).map(|i| 0.25 + 0.5 * i as f64).collect()
    }

    #[test]
    fn sandwich_recognised_on_a_bimodal_b_profile() {
        let z = grid();
        let n_a = profile(&z, |z| gauss(z, 10.0, 3.0, 0.6), 0.01);
        let n_b = profile(
            &z,
            |z| gauss(z, 3.0, 1.5, 0.05) + gauss(z, 18.0, 2.0, 0.04),
            0.002,
        );
        let v = verdict(Some(Estimate::new(1.2, 0.05)), &z, &n_a, &n_b).unwrap();
        assert_eq!(v.kind, VerdictKind::Sandwich, "{v:?}");
        assert!(v.confidence > 0.99);
        let (_, z1, za, z2) = sandwich(&z, &n_a, &n_b, 2.0).unwrap();
        assert!((z1 - 3.0).abs() < 0.6 && (za - 10.0).abs() < 0.6 && (z2 - 18.0).abs() < 0.6);
    }

    #[test]
    fn no_sandwich_when_the_upper_bump_is_within_noise() {
        let z = grid();
        let n_a = profile(&z, |z| gauss(z, 10.0, 3.0, 0.6), 0.01);
        // A 0.004 bump above A's maximum with errors of 0.004 per bin: not significant.
        let n_b = profile(
            &z,
            |z| gauss(z, 3.0, 1.5, 0.05) + gauss(z, 18.0, 2.0, 0.004),
            0.004,
        );
        assert!(sandwich(&z, &n_a, &n_b, 2.0).is_none());
        let v = verdict(Some(Estimate::new(0.7, 0.05)), &z, &n_a, &n_b).unwrap();
        assert_eq!(v.kind, VerdictKind::BAtBottom);
    }

    #[test]
    fn monotone_b_profile_is_not_a_sandwich() {
        let z = grid();
        let n_a = profile(&z, |z| gauss(z, 8.0, 3.0, 0.6), 0.001);
        let n_b = profile(&z, |z| 0.05 * (-z / 4.0).exp(), 0.0001);
        assert!(sandwich(&z, &n_a, &n_b, 2.0).is_none());
    }

    #[test]
    fn mixed_when_the_interval_contains_one() {
        let z = grid();
        let n_a = profile(&z, |z| gauss(z, 10.0, 3.0, 0.6), 0.01);
        let n_b = profile(&z, |z| gauss(z, 10.0, 3.0, 0.06), 0.002);
        let v = verdict(Some(Estimate::new(1.03, 0.02)), &z, &n_a, &n_b).unwrap();
        assert_eq!(v.kind, VerdictKind::Mixed, "{v:?}");
        // p-value of a 1.5 sigma offset, two-sided: 0.134.
        assert!((v.confidence - 0.1336).abs() < 1e-3, "{}", v.confidence);
        let v = verdict(Some(Estimate::new(1.05, 0.02)), &z, &n_a, &n_b).unwrap();
        assert_eq!(v.kind, VerdictKind::BOnTop);
        assert!((v.confidence - normal_cdf(2.5)).abs() < 1e-12);
    }

    #[test]
    fn normal_cdf_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.96) - 0.975).abs() < 1e-4);
        assert!((normal_cdf(-3.0) - 0.00135).abs() < 1e-5);
    }
}
