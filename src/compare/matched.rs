//! Matched protocols and power.
//!
//! A DEM run is judged against many EDMD runs of its exact protocol (same scene, initial
//! recipe, warm-up, window and sample interval; seeds init.seed + k), so a window that
//! still holds a transient is compared with windows that hold the same transient. Under
//! the null hypothesis (same physics) the DEM run is one more draw from the EDMD's
//! distribution, so the EDMD replicas' spread s is the run-to-run spread of both:
//!
//!   z = (x̄_a − x̄_b) / (s·sqrt(1/K_a + 1/K_b)),  Student t with K_ref − 1 dof,
//!
//! which for one DEM run (K_a = 1) against K EDMD replicas is the prediction interval
//! m ± t·s·sqrt(1 + 1/K). No correlation time has to be estimated from a short DEM run.
//!
//! Power: the minimal detectable difference at the tolerance's two-sided false-alarm
//! rate α and power 1 − β = 80 % is MDD = (t_{1−α/2,ν} + t_{0.8,ν})·σ_diff; for a
//! profile, the smallest uniform relative offset of every tested bin that the χ² test
//! flags with 80 % probability (non-central χ² by Patnaik's two-moment approximation,
//! Biometrika 36, 202 (1949)).

use super::diff::{
    key, CombinedTest, PairComparison, ProfileDiff, ScalarDiff, MIN_DENSITY_FRACTION,
};
use super::RunData;
use crate::observe::stats::dist::{
    chi2_quantile, chi2_sf, f_sf, normal_cdf, normal_quantile, t_quantile, t_to_z,
};
use crate::observe::stats::{z_score, Estimate};
use std::collections::HashMap;

/// Power at which minimal detectable differences are quoted.
pub const POWER: f64 = 0.8;

/// Two-sided false-alarm rate of a |z| > tol test.
pub fn alpha(tol: f64) -> f64 {
    2.0 * (1.0 - normal_cdf(tol))
}

/// Minimal detectable difference of a two-sided test at tolerance `tol` (in σ) with an
/// error `sigma` estimated on `nu` degrees of freedom.
pub fn mdd(sigma: f64, tol: f64, nu: f64) -> f64 {
    let a = alpha(tol);
    (t_quantile(1.0 - a / 2.0, nu) + t_quantile(POWER, nu)) * sigma
}

/// Smallest uniform relative offset ε of a profile that a χ² test over bins with
/// signal-to-noise ratios `snr[b] = x_b/σ_b` flags (upper tail beyond the normal deviate
/// `tol`) with 80 % probability. ∞ when no bin enters.
pub fn profile_mdd(snr: &[f64], tol: f64) -> f64 {
    profile_mdd_scaled(snr, tol, 1.0, snr.len() as f64)
}

/// [`profile_mdd`] when the χ² of correlated bins is c·χ²_ν (see [`bin_correlation`]):
/// the offset's non-centrality λ enters as c·χ²_ν(λ/c).
pub fn profile_mdd_scaled(snr: &[f64], tol: f64, c_scale: f64, nu_eff: f64) -> f64 {
    let k = nu_eff;
    let cs = c_scale.max(1e-12);
    let s2: f64 = snr.iter().map(|r| r * r).sum();
    if snr.is_empty() || !(s2 > 0.0) {
        return f64::INFINITY;
    }
    let crit = chi2_quantile(normal_cdf(tol), k);
    // Non-central χ²_k(λ) ≈ c·χ²_ν, c = (k + 2λ)/(k + λ), ν = (k + λ)²/(k + 2λ).
    let power = |lam: f64| {
        let lam = lam / cs;
        let c = (k + 2.0 * lam) / (k + lam);
        let nu = (k + lam) * (k + lam) / (k + 2.0 * lam);
        chi2_sf(crit / c, nu)
    };
    let (mut lo, mut hi) = (0.0, k.max(1.0));
    while power(hi) < POWER {
        hi *= 2.0;
        if hi > 1e12 {
            return f64::INFINITY;
        }
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if power(mid) < POWER {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (hi / s2).sqrt()
}

/// Box's (1954) two-moment approximation for a sum of k squared unit normals with
/// correlation matrix R: χ² ≈ c·χ²_ν with c = tr(R²)/k, ν = k²/tr(R²). The bins of a
/// profile are correlated through the bed's breathing (a hotter run is hotter in every
/// bin), so treating them as independent inflates both tails. R is estimated from the
/// replicas' per-bin values; each squared off-diagonal coefficient is corrected for its
/// sampling noise, E[r̂²] ≈ r² + (1 − r²)²/(K − 1). Returns (c, ν); (1, k) without
/// enough replicas.
pub fn bin_correlation(columns: &[Vec<f64>]) -> (f64, f64) {
    let k = columns.len();
    let reps = columns.first().map_or(0, |c| c.len());
    if k == 0 {
        return (1.0, 0.0);
    }
    if reps < 4 {
        return (1.0, k as f64);
    }
    let std: Vec<Option<Vec<f64>>> = columns
        .iter()
        .map(|c| {
            let m = c.iter().sum::<f64>() / reps as f64;
            let ss: f64 = c.iter().map(|x| (x - m) * (x - m)).sum();
            (ss > 0.0).then(|| c.iter().map(|x| (x - m) / ss.sqrt()).collect())
        })
        .collect();
    let mut tr = k as f64;
    for i in 0..k {
        for j in i + 1..k {
            if let (Some(a), Some(b)) = (&std[i], &std[j]) {
                let r: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
                let r2 = (r * r - (1.0 - r * r).powi(2) / (reps as f64 - 1.0)).max(0.0);
                tr += 2.0 * r2;
            }
        }
    }
    let c = tr / k as f64;
    (c, k as f64 * k as f64 / tr)
}

/// Each replica's density (or temperature) of species `name` per bin, by bin key: the
/// samples from which [`bin_correlation`] estimates how the bins move together.
pub fn replica_bins(replicas: &[RunData], name: &str, temperature: bool) -> Vec<HashMap<i64, f64>> {
    replicas
        .iter()
        .filter_map(|d| {
            let i = d.species.iter().position(|m| m == name)?;
            let p = &d.profiles;
            let v = if temperature {
                &p.temperature[i]
            } else {
                &p.density[i]
            };
            // An undefined T (NaN: too few samples) enters as the 0 ± 0 it was written
            // as before, so that the correlations stay what they were.
            let val = |e: &Estimate| if e.value.is_finite() { e.value } else { 0.0 };
            Some(p.z.iter().zip(v).map(|(z, e)| (key(*z), val(e))).collect())
        })
        .collect()
}

/// The (c, ν) of [`bin_correlation`] for the bins `zs`, from replica bins.
pub fn scale_for(zs: &[f64], reps: &[HashMap<i64, f64>]) -> (f64, f64) {
    let cols: Vec<Vec<f64>> = zs
        .iter()
        .map(|z| {
            reps.iter()
                .map(|m| m.get(&key(*z)).copied().unwrap_or(0.0))
                .collect()
        })
        .collect();
    bin_correlation(&cols)
}

/// The null distribution of a profile's χ², measured on the replicas themselves: each
/// replica is compared with the other K − 1 exactly as a DEM run is compared with all K
/// (per-bin t with K − 2 dof, its normal deviate squared and summed), and c·χ²_ν is
/// fitted to the K values by their mean and variance (Satterthwaite 1946). This takes in
/// the bins' correlation and any non-normality of sparse bins at once. None with fewer
/// than 8 replicas or a degenerate spread.
pub fn loo_scale(columns: &[Vec<f64>], _nu: f64) -> Option<(f64, f64)> {
    let k = columns.first().map_or(0, |c| c.len());
    if k < 8 || columns.is_empty() {
        return None;
    }
    let kf = k as f64;
    let mut chis = Vec::with_capacity(k);
    for r in 0..k {
        let mut chi = 0.0;
        for col in columns {
            let sum: f64 = col.iter().sum::<f64>() - col[r];
            let m = sum / (kf - 1.0);
            let ss: f64 = col
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != r)
                .map(|(_, x)| (x - m) * (x - m))
                .sum();
            let s = (ss / (kf - 2.0)).sqrt();
            if !(s > 0.0) {
                continue;
            }
            let t = (col[r] - m) / (s * (1.0 + 1.0 / (kf - 1.0)).sqrt());
            let z = t_to_z(t, kf - 2.0);
            chi += z * z;
        }
        chis.push(chi);
    }
    let mean = chis.iter().sum::<f64>() / kf;
    let var = chis.iter().map(|c| (c - mean) * (c - mean)).sum::<f64>() / (kf - 1.0);
    if !(mean > 0.0 && var > 0.0) {
        return None;
    }
    Some((var / (2.0 * mean), 2.0 * mean * mean / var))
}

/// Run-to-run spread of one run of the protocol, from an ensemble of K runs whose errors
/// are s/√K.
fn spread(e: Estimate, k: usize) -> f64 {
    e.stderr * (k as f64).sqrt()
}

/// `a` against `b` (each the mean of K_a, K_b runs of one protocol), the run-to-run
/// spread taken from `reference` (EDMD replicas of the same protocol). Profiles on bins
/// where the reference holds at least [`MIN_DENSITY_FRACTION`] of its peak density and
/// both sides have data.
pub fn compare_matched(
    a: &RunData,
    b: &RunData,
    reference: &RunData,
    replicas: &[RunData],
    la: &str,
    lb: &str,
    tol: f64,
) -> PairComparison {
    let kr = reference.replicas.max(1);
    let nu = (kr as f64 - 1.0).max(1.0);
    let f = (1.0 / a.replicas.max(1) as f64 + 1.0 / b.replicas.max(1) as f64).sqrt();
    let (sa, sb, sr) = (a.scalars(), b.scalars(), reference.scalars());
    let mut scalars = Vec::new();
    for (name, x) in &sa {
        let (Some((_, y)), Some((_, r))) = (
            sb.iter().find(|(n, _)| n == name),
            sr.iter().find(|(n, _)| n == name),
        ) else {
            continue;
        };
        let sigma = spread(*r, kr) * f;
        let t = z_score(Estimate::new(x.value, sigma), Estimate::new(y.value, 0.0));
        let z = t_to_z(t, nu);
        let m = mdd(sigma, tol, nu);
        scalars.push(ScalarDiff {
            name: name.clone(),
            a: Estimate::new(x.value, spread(*r, kr) / (a.replicas.max(1) as f64).sqrt()),
            b: Estimate::new(y.value, spread(*r, kr) / (b.replicas.max(1) as f64).sqrt()),
            t,
            dof: nu,
            z,
            beyond: z.abs() > tol,
            mdd: m,
            mdd_rel: m / r.value.abs(),
        });
    }
    let mut profiles = Vec::new();
    for (s, n) in reference.species.iter().enumerate() {
        let (Some(ia), Some(ib)) = (
            a.species.iter().position(|m| m == n),
            b.species.iter().position(|m| m == n),
        ) else {
            continue;
        };
        for (label, pick) in [
            ("n", 0usize), // density
            ("T", 1usize), // temperature
        ] {
            let get = |d: &RunData, i: usize| -> (Vec<f64>, Vec<Estimate>, Vec<Estimate>) {
                let p = &d.profiles;
                let v = if pick == 0 {
                    &p.density[i]
                } else {
                    &p.temperature[i]
                };
                (p.z.clone(), v.clone(), p.density[i].clone())
            };
            let reps = replica_bins(replicas, n, pick == 1);
            let (zr, vr, dr) = get(reference, s);
            let (za, va, da) = get(a, ia);
            let (zb, vb, db) = get(b, ib);
            profiles.push(matched_profile(
                &format!("{label}_{n}(z)"),
                (&zr, &vr, &dr, kr),
                (&za, &va, &da),
                (&zb, &vb, &db),
                &reps,
                f,
                nu,
                tol,
            ));
        }
    }
    let combined = combined_test(a, b, replicas, f, tol);
    PairComparison {
        a: la.into(),
        b: lb.into(),
        scalars,
        profiles,
        combined,
    }
}

/// The species' Z_i and T_i of `a` against `b` in one test, Hotelling's T² (Hotelling,
/// Ann. Math. Stat. 2, 360 (1931)) with the covariance S of one run estimated from the
/// K matched replicas: under the null, (K − p)/(p (K − 1)) T² is F(p, K − p). The
/// quantities move together (a hotter bed is higher), so a change that breaks their
/// joint relation — a heavier B: hotter, yet B lower — stands out here while each
/// quantity alone stays within its own spread. `beyond` at the tolerance's α; the
/// harness reports it without letting it decide the verdict (see there). None with
/// fewer than p + 4 replicas or a singular S.
pub fn combined_test(
    a: &RunData,
    b: &RunData,
    replicas: &[RunData],
    f: f64,
    tol: f64,
) -> Option<CombinedTest> {
    let names: Vec<String> = a
        .species
        .iter()
        .flat_map(|n| [format!("Z_{n}"), format!("T_{n} (mean)")])
        .collect();
    let pick = |d: &RunData| -> Option<Vec<f64>> {
        let sc = d.scalars();
        names
            .iter()
            .map(|n| {
                sc.iter()
                    .find(|(m, _)| m == n)
                    .map(|(_, e)| e.value)
                    .filter(|v| v.is_finite())
            })
            .collect()
    };
    let (xa, xb) = (pick(a)?, pick(b)?);
    let rows: Vec<Vec<f64>> = replicas.iter().filter_map(pick).collect();
    let d: Vec<f64> = xa.iter().zip(&xb).map(|(x, y)| x - y).collect();
    let (t2, fstat, dof, pv) = hotelling(&d, &rows, f)?;
    let z = if pv > 0.0 {
        -normal_quantile(0.5 * pv)
    } else {
        f64::INFINITY
    };
    Some(CombinedTest {
        quantities: names,
        t2,
        f: fstat,
        dof,
        p_value: pv,
        z,
        beyond: z > tol,
    })
}

/// Hotelling's T² of a difference `d` of two means whose runs have the covariance of the
/// `rows` (K runs of p quantities), `f` = sqrt(1/K_a + 1/K_b): returns (T², F, (p, K − p),
/// upper tail of F). None with K < p + 4 or a singular covariance.
pub fn hotelling(d: &[f64], rows: &[Vec<f64>], f: f64) -> Option<(f64, f64, (f64, f64), f64)> {
    let (p, k) = (d.len(), rows.len());
    if p == 0 || k < p + 4 {
        return None;
    }
    let mean: Vec<f64> = (0..p)
        .map(|i| rows.iter().map(|r| r[i]).sum::<f64>() / k as f64)
        .collect();
    let mut cov = vec![vec![0.0; p]; p];
    for r in rows {
        for i in 0..p {
            for j in 0..p {
                cov[i][j] += (r[i] - mean[i]) * (r[j] - mean[j]) / (k as f64 - 1.0);
            }
        }
    }
    let w = solve(cov, d.to_vec())?;
    let t2 = d.iter().zip(&w).map(|(x, y)| x * y).sum::<f64>() / (f * f);
    let (pf, kf) = (p as f64, k as f64);
    let fstat = (kf - pf) / (pf * (kf - 1.0)) * t2;
    Some((t2, fstat, (pf, kf - pf), f_sf(fstat, pf, kf - pf)))
}

/// Solve m x = b by Gaussian elimination with partial pivoting; None when singular.
fn solve(mut m: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    let scale = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
    for c in 0..n {
        let piv = (c..n).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if !(m[piv][c].abs() > 1e-12 * scale) {
            return None;
        }
        m.swap(c, piv);
        b.swap(c, piv);
        for r in c + 1..n {
            let fct = m[r][c] / m[c][c];
            for j in c..n {
                m[r][j] -= fct * m[c][j];
            }
            b[r] -= fct * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|j| m[i][j] * x[j]).sum();
        x[i] = (b[i] - s) / m[i][i];
    }
    Some(x)
}

type Side<'a> = (&'a [f64], &'a [Estimate], &'a [Estimate]);

fn matched_profile(
    name: &str,
    r: (&[f64], &[Estimate], &[Estimate], usize),
    a: Side,
    b: Side,
    reps: &[HashMap<i64, f64>],
    f: f64,
    nu: f64,
    tol: f64,
) -> ProfileDiff {
    let (zr, vr, dr, kr) = r;
    let peak = dr.iter().map(|e| e.value).fold(0.0, f64::max);
    let ia: HashMap<i64, usize> = a.0.iter().enumerate().map(|(i, &z)| (key(z), i)).collect();
    let ib: HashMap<i64, usize> = b.0.iter().enumerate().map(|(i, &z)| (key(z), i)).collect();
    let (mut chi2, mut bins, mut beyond) = (0.0, 0usize, 0usize);
    let (mut max_abs, mut z_of_max) = (0.0f64, f64::NAN);
    let mut snr = Vec::new();
    let mut per_bin = Vec::new();
    let mut columns: Vec<Vec<f64>> = Vec::new();
    for (k, &z) in zr.iter().enumerate() {
        let (Some(&i), Some(&j)) = (ia.get(&key(z)), ib.get(&key(z))) else {
            continue;
        };
        if dr[k].value < MIN_DENSITY_FRACTION * peak || a.2[i].value <= 0.0 || b.2[j].value <= 0.0 {
            continue;
        }
        let sigma = spread(vr[k], kr) * f;
        if !(sigma > 0.0) {
            continue;
        }
        let t = (a.1[i].value - b.1[j].value) / sigma;
        if !t.is_finite() {
            continue;
        }
        let s = t_to_z(t, nu);
        chi2 += s * s;
        bins += 1;
        per_bin.push((z, s));
        snr.push(vr[k].value / sigma);
        columns.push(
            reps.iter()
                .map(|m| m.get(&key(z)).copied().unwrap_or(0.0))
                .collect(),
        );
        if s.abs() > max_abs {
            max_abs = s.abs();
            z_of_max = z;
        }
        if s.abs() > tol {
            beyond += 1;
        }
    }
    let scale = loo_scale(&columns, nu).unwrap_or_else(|| bin_correlation(&columns));
    finish_profile(
        name, chi2, bins, max_abs, z_of_max, beyond, &snr, per_bin, scale, tol,
    )
}

/// The χ² verdict of a profile, both tails: beyond when z_χ > tol, errors overstated
/// (no power) when z_χ < −tol.
#[allow(clippy::too_many_arguments)]
pub fn finish_profile(
    name: &str,
    chi2: f64,
    bins: usize,
    max_abs: f64,
    z_of_max: f64,
    beyond_bins: usize,
    snr: &[f64],
    per_bin: Vec<(f64, f64)>,
    scale: (f64, f64),
    tol: f64,
) -> ProfileDiff {
    let (c, nu_eff) = scale;
    let zc = if bins == 0 {
        0.0
    } else {
        chi2_to_z_scaled(chi2 / c, nu_eff)
    };
    ProfileDiff {
        name: name.into(),
        bins,
        chi2,
        z_chi2: zc,
        max_abs_z: max_abs,
        z_of_max,
        bins_beyond: beyond_bins,
        beyond: zc > tol,
        overstated: bins > 0 && zc < -tol,
        mdd_rel: profile_mdd_scaled(snr, tol, c, nu_eff),
        per_bin,
        chi2_scale: c,
        chi2_dof: nu_eff,
    }
}

/// Normal deviate of x under χ²_ν with real ν, both tails.
fn chi2_to_z_scaled(x: f64, nu: f64) -> f64 {
    use crate::observe::stats::dist::normal_quantile;
    if !(nu > 0.0) || x.is_nan() {
        return 0.0;
    }
    let upper = chi2_sf(x, nu);
    if upper < 0.5 {
        if upper > 0.0 {
            -normal_quantile(upper)
        } else {
            f64::INFINITY
        }
    } else {
        normal_quantile(1.0 - upper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mdd_of_a_3_sigma_test_is_3_84_sigma() {
        // Normal limit: z_{1 − α/2} + z_{0.8} = 3 + 0.8416.
        assert!((mdd(1.0, 3.0, f64::INFINITY) - 3.8416).abs() < 1e-3);
        // Few degrees of freedom cost power.
        assert!(mdd(1.0, 3.0, 7.0) > 5.0);
        assert!((alpha(3.0) - 0.0027).abs() < 1e-4);
    }

    #[test]
    fn correlated_bins_widen_the_chi2() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut gauss = || {
            let u1: f64 = 1.0 - rng.gen::<f64>();
            let u2: f64 = rng.gen::<f64>();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        // 20 bins, 200 replicas: independent → c ≈ 1; one common mode with weight 0.8
        // (r = 0.64 between bins) → tr(R²) = 20 + 380·0.41 = 175.6, c ≈ 8.8.
        let ind: Vec<Vec<f64>> = (0..20)
            .map(|_| (0..200).map(|_| gauss()).collect())
            .collect();
        let (c, nu) = bin_correlation(&ind);
        assert!((c - 1.0).abs() < 0.2 && (nu - 20.0).abs() < 4.0, "{c} {nu}");
        let common: Vec<f64> = (0..200).map(|_| gauss()).collect();
        let cor: Vec<Vec<f64>> = (0..20)
            .map(|_| common.iter().map(|m| 0.8 * m + 0.6 * gauss()).collect())
            .collect();
        let (c, nu) = bin_correlation(&cor);
        assert!((c / 8.78 - 1.0).abs() < 0.2, "{c}");
        assert!(nu < 4.0);
        assert_eq!(bin_correlation(&[vec![1.0, 2.0]]), (1.0, 1.0));
    }

    #[test]
    fn hotelling_holds_its_false_alarm_rate_and_sees_a_broken_relation() {
        // p = 4 quantities that move together (one common mode, r = 0.64 between each
        // pair), K = 32 replicas, the other side the mean of 3 runs: under the null the
        // test at 2σ (α = 4.55 %) must flag 4.55 % of trials; a shift of 1.5 σ of one
        // run in Z against T — inside each quantity's own 3σ prediction interval,
        // 1.5/sqrt(1/3 + 1/32) = 2.5σ — but against their correlation must be seen.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut gauss = || {
            let u1: f64 = 1.0 - rng.gen::<f64>();
            let u2: f64 = rng.gen::<f64>();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let mut draw = |shift: &[f64; 4]| -> Vec<f64> {
            let c = gauss();
            (0..4).map(|i| 0.8 * c + 0.6 * gauss() + shift[i]).collect()
        };
        let f = (1.0 / 3.0 + 1.0 / 32.0f64).sqrt();
        let tol = 2.0;
        let (trials, mut null_hits, mut shift_hits) = (3000, 0, 0);
        let shift = [1.5, 0.0, -1.5, 0.0];
        for _ in 0..trials {
            let rows: Vec<Vec<f64>> = (0..32).map(|_| draw(&[0.0; 4])).collect();
            let mean = |v: &[Vec<f64>]| -> Vec<f64> {
                (0..4)
                    .map(|i| v.iter().map(|r| r[i]).sum::<f64>() / v.len() as f64)
                    .collect()
            };
            let m = mean(&rows);
            for (s, hits) in [([0.0; 4], &mut null_hits), (shift, &mut shift_hits)] {
                let dem: Vec<Vec<f64>> = (0..3).map(|_| draw(&s)).collect();
                let d: Vec<f64> = mean(&dem).iter().zip(&m).map(|(x, y)| x - y).collect();
                let (_, _, dof, pv) = hotelling(&d, &rows, f).unwrap();
                assert_eq!(dof, (4.0, 28.0));
                *hits += (-normal_quantile(0.5 * pv) > tol) as usize;
            }
        }
        let rate = null_hits as f64 / trials as f64;
        // Binomial sd of the rate over 3000 trials: 0.38 %.
        assert!((rate - alpha(tol)).abs() < 0.012, "null rate {rate}");
        let power = shift_hits as f64 / trials as f64;
        assert!(power > 0.95, "power {power}");
        // Collinear replicas: no test rather than a wrong one.
        let flat: Vec<Vec<f64>> = (0..32).map(|i| vec![i as f64, 2.0 * i as f64]).collect();
        assert!(hotelling(&[1.0, 1.0], &flat, 1.0).is_none());
        assert!(hotelling(&[1.0, 1.0], &flat[..5], 1.0).is_none());
    }

    #[test]
    fn profile_mdd_detects_what_it_promises() {
        // 40 bins of S/N 20: simulate a uniform offset of the quoted MDD and count.
        use rand::{Rng, SeedableRng};
        let snr = vec![20.0; 40];
        let eps = profile_mdd(&snr, 3.0);
        assert!(eps > 0.0 && eps < 0.1, "{eps}");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut gauss = || {
            let u1: f64 = 1.0 - rng.gen::<f64>();
            let u2: f64 = rng.gen::<f64>();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let crit = chi2_quantile(normal_cdf(3.0), 40.0);
        let trials = 4000;
        let mut hit = 0;
        for _ in 0..trials {
            let c: f64 = snr.iter().map(|r| (eps * r + gauss()).powi(2)).sum();
            hit += (c > crit) as usize;
        }
        let rate = hit as f64 / trials as f64;
        assert!((rate - POWER).abs() < 0.03, "detection rate {rate}");
        assert!(profile_mdd(&[], 3.0).is_infinite());
    }
}
