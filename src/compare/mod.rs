//! Compare stage: statistics between runs of different engines on one scene, segregation
//! verdicts, and the list of discrepancies that decides the exit code.
//!
//! Method (stated in every report):
//! - Scalars (Z_i, Z_B/Z_A, δ, mean T_i): z = (a − b)/sqrt(σa² + σb²) with block-averaged
//!   errors; a discrepancy when |z| > tolerance (default 3).
//! - Profiles (n_i(z), T_i(z)): per-bin z-scores on the bins where both runs have at
//!   least 2% of the species' peak density; χ² = Σ z², turned into an equivalent normal
//!   deviate by Wilson & Hilferty (1931), z_χ = ((χ²/k)^{1/3} − (1 − 2/9k)) / sqrt(2/9k);
//!   a discrepancy when z_χ > tolerance. One bin beyond 3σ among 60 is expected by chance,
//!   a whole profile off is not.
//! - Short runs: when a run's blocks are shorter than the correlation time (its own
//!   block-size analysis did not reach a plateau) and a long EDMD run of the same scene
//!   exists, its errors are inflated by the EDMD's ratio of plateau error to the error
//!   at the same block duration ([`calibrate_errors`]; conservative for profiles).

pub mod bias;
pub mod data;
mod diff;
pub mod matched;
pub mod record;
pub mod verdict;

pub use data::RunData;
pub use diff::{CombinedTest, PairComparison, ProfileDiff, ScalarDiff, MIN_DENSITY_FRACTION};
pub use verdict::{verdict, Verdict, VerdictKind};

use crate::observe::stats::{z_score, Estimate};
use diff::key;

/// Welch–Satterthwaite degrees of freedom of σa² + σb² when σa² and σb² were estimated
/// with `nu_a` and `nu_b` degrees of freedom (infinite for an exact error).
pub fn welch_dof(sa: f64, nu_a: f64, sb: f64, nu_b: f64) -> f64 {
    let (va, vb) = (sa * sa, sb * sb);
    let den = va * va / nu_a + vb * vb / nu_b;
    if den > 0.0 {
        (va + vb).powi(2) / den
    } else {
        f64::INFINITY
    }
}

pub use crate::observe::stats::dist::{chi2_to_z, t_to_z};

/// Degrees of freedom of a block error from `n_blocks` blocks (∞ when unknown).
pub fn block_dof(n_blocks: u64) -> f64 {
    if n_blocks >= 2 {
        (n_blocks - 1) as f64
    } else {
        f64::INFINITY
    }
}

/// Per-bin comparison of profile `pa` on bins `za` with `pb` on `zb`, restricted to bins
/// where both densities `da`, `db` exceed [`MIN_DENSITY_FRACTION`] of their peaks. Each
/// bin's t (errors with `nu` = (ν_a, ν_b) degrees of freedom) is turned into its normal
/// deviate before squaring.
#[allow(clippy::too_many_arguments)]
pub fn compare_profile(
    name: &str,
    za: &[f64],
    pa: &[Estimate],
    da: &[Estimate],
    zb: &[f64],
    pb: &[Estimate],
    db: &[Estimate],
    nu: (f64, f64),
    z_min: f64,
    tol: f64,
    reps: &[std::collections::HashMap<i64, f64>],
) -> ProfileDiff {
    let peak = |d: &[Estimate]| d.iter().map(|e| e.value).fold(0.0, f64::max);
    let (ma, mb) = (peak(da), peak(db));
    let index_b: std::collections::HashMap<i64, usize> =
        zb.iter().enumerate().map(|(i, &z)| (key(z), i)).collect();
    let mut chi2 = 0.0;
    let mut bins = 0;
    let mut max_abs = 0.0f64;
    let mut z_of_max = f64::NAN;
    let mut beyond = 0;
    let mut snr = Vec::new();
    let mut per_bin = Vec::new();
    for (i, &z) in za.iter().enumerate() {
        let Some(&j) = index_b.get(&key(z)) else {
            continue;
        };
        if z < z_min {
            continue;
        }
        if da[i].value < MIN_DENSITY_FRACTION * ma || db[j].value < MIN_DENSITY_FRACTION * mb {
            continue;
        }
        if !(pa[i].stderr > 0.0 || pb[j].stderr > 0.0) {
            continue;
        }
        let t = z_score(pa[i], pb[j]);
        if !t.is_finite() {
            continue;
        }
        let s = t_to_z(t, welch_dof(pa[i].stderr, nu.0, pb[j].stderr, nu.1));
        chi2 += s * s;
        bins += 1;
        per_bin.push((z, s));
        snr.push(pa[i].value / (pa[i].stderr.powi(2) + pb[j].stderr.powi(2)).sqrt());
        if s.abs() > max_abs {
            max_abs = s.abs();
            z_of_max = z;
        }
        if s.abs() > tol {
            beyond += 1;
        }
    }
    matched::finish_profile(
        name,
        chi2,
        bins,
        max_abs,
        z_of_max,
        beyond,
        &snr,
        per_bin.clone(),
        if reps.is_empty() {
            (1.0, bins as f64)
        } else {
            matched::scale_for(&per_bin.iter().map(|p| p.0).collect::<Vec<_>>(), reps)
        },
        tol,
    )
}

/// Compare two runs of the same species list; profile bins with centres below `z_min`
/// are left out (the floor layer, when the runs' floors differ). Bins are treated as
/// independent; see [`compare_runs_with`].
pub fn compare_runs(
    a: &RunData,
    b: &RunData,
    la: &str,
    lb: &str,
    z_min: f64,
    tol: f64,
) -> PairComparison {
    compare_runs_with(a, b, la, lb, z_min, tol, &[])
}

/// [`compare_runs`], with the profiles' χ² referred to c·χ²_ν for the bin correlation
/// that `replicas` show (none: independent bins).
pub fn compare_runs_with(
    a: &RunData,
    b: &RunData,
    la: &str,
    lb: &str,
    z_min: f64,
    tol: f64,
    replicas: &[RunData],
) -> PairComparison {
    let mut scalars = Vec::new();
    let nu = (a.dof, b.dof);
    let mut push = |name: String, x: Estimate, y: Estimate| {
        let t = z_score(x, y);
        let dof = welch_dof(x.stderr, nu.0, y.stderr, nu.1);
        let z = t_to_z(t, dof);
        let m = matched::mdd((x.stderr.powi(2) + y.stderr.powi(2)).sqrt(), tol, dof);
        scalars.push(ScalarDiff {
            name,
            a: x,
            b: y,
            t,
            dof,
            z,
            beyond: z.abs() > tol,
            mdd: m,
            mdd_rel: m / x.value.abs(),
        });
    };
    for (s, n) in a.species.iter().enumerate() {
        let Some(t) = b.species.iter().position(|m| m == n) else {
            continue;
        };
        push(format!("Z_{n}"), a.z_cm[s], b.z_cm[t]);
        if a.mean_temperature[s].value.is_finite() && b.mean_temperature[t].value.is_finite() {
            push(
                format!("T_{n} (mean)"),
                a.mean_temperature[s],
                b.mean_temperature[t],
            );
        }
    }
    if let (Some(x), Some(y)) = (a.z_ratio, b.z_ratio) {
        let n = &a.species;
        push(format!("Z_{}/Z_{}", n[1], n[0]), x, y);
    }
    if let (Some(x), Some(y)) = (a.delta, b.delta) {
        push("δ".into(), x, y);
    }
    let mut profiles = Vec::new();
    for (s, n) in a.species.iter().enumerate() {
        let Some(t) = b.species.iter().position(|m| m == n) else {
            continue;
        };
        let (pa, pb) = (&a.profiles, &b.profiles);
        // Density, then temperature; both tested on the bins the densities allow.
        for (q, va, vb, temp) in [
            ("n", &pa.density, &pb.density, false),
            ("T", &pa.temperature, &pb.temperature, true),
        ] {
            profiles.push(compare_profile(
                &format!("{q}_{n}(z)"),
                &pa.z,
                &va[s],
                &pa.density[s],
                &pb.z,
                &vb[t],
                &pb.density[t],
                nu,
                z_min,
                tol,
                &matched::replica_bins(replicas, n, temp),
            ));
        }
    }
    PairComparison {
        a: la.into(),
        b: lb.into(),
        scalars,
        profiles,
        combined: None,
    }
}

/// Error of a long run at block duration `dur`, interpolated in log(block length) on its
/// block-size table; the plateau value beyond the plateau.
fn long_run_error_at(p: &crate::observe::stats::Plateau, interval: f64, dur: f64) -> f64 {
    let pts: Vec<(f64, f64)> = p
        .table
        .iter()
        .map(|&(len, s)| ((len as f64 * interval).ln(), s))
        .collect();
    let x = dur.ln();
    if pts.is_empty() {
        return f64::NAN;
    }
    if x <= pts[0].0 {
        return pts[0].1;
    }
    for w in pts.windows(2) {
        if x <= w[1].0 {
            let f = (x - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + f * (w[1].1 - w[0].1);
        }
    }
    pts.last().map(|p| p.1).unwrap_or(f64::NAN)
}

/// Inflate the errors of a short run whose blocks are shorter than the correlation time,
/// using a long run (`reference`, plateau reached) of the same scene: per species, the
/// factor is the reference's plateau error over its error at the short run's block
/// duration (≥ 1). Applied to that species' Z, mean T and profiles, the largest factor
/// to Z_B/Z_A and δ. For the profiles this is the conservative choice: their bins carry
/// the bed's slow breathing mode too (uninflated, two DEM engines on the 60-disk test
/// scene gave χ²/bin ≈ 2), but local densities also decorrelate faster than Z, so the
/// factor can overshoot (χ²/bin ≈ 0.3 on fig1b). The report prints χ²/bin. Returns a
/// note per inflated species.
pub fn calibrate_errors(short: &mut RunData, reference: &RunData) -> Vec<String> {
    let mut notes = Vec::new();
    if short.n_blocks == 0 || short.sampling_time <= 0.0 {
        return notes;
    }
    let block_dur = short.sampling_time / short.n_blocks as f64;
    let ref_interval = reference.sampling_time / reference.n_samples.max(1) as f64;
    let mut worst = 1.0f64;
    for s in 0..short.species.len() {
        let Some(r) = reference
            .species
            .iter()
            .position(|m| *m == short.species[s])
        else {
            continue;
        };
        let Some(p) = reference.plateau[r].as_ref().filter(|p| p.reached) else {
            continue;
        };
        let plateau_dur = p.block_len as f64 * ref_interval;
        if block_dur >= plateau_dur {
            continue;
        }
        let at = long_run_error_at(p, ref_interval, block_dur);
        if !(at > 0.0) {
            continue;
        }
        let f = (p.stderr / at).max(1.0);
        if f > 1.0 {
            short.error_inflation[s] = f;
            worst = worst.max(f);
            let scale = |v: &mut Vec<Estimate>| v.iter_mut().for_each(|e| e.stderr *= f);
            short.z_cm[s].stderr *= f;
            short.mean_temperature[s].stderr *= f;
            scale(&mut short.profiles.density[s]);
            scale(&mut short.profiles.temperature[s]);
            if s >= 1 {
                scale(&mut short.profiles.temperature_ratio[s - 1]);
            }
            notes.push(format!(
                "{}: blocks of {:.0} time units are shorter than the correlation time of Z_{} \
                 (the long EDMD run reaches its plateau at {:.0}); errors of Z_{}, T_{} (mean and profiles), n_{}(z), Z_B/Z_A and δ multiplied by {:.2}",
                short.engine, block_dur, short.species[s], plateau_dur, short.species[s], short.species[s], short.species[s], f
            ));
        }
    }
    if worst > 1.0 {
        for e in [short.z_ratio.as_mut(), short.delta.as_mut()]
            .into_iter()
            .flatten()
        {
            e.stderr *= worst;
        }
    }
    notes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observe::stats::Plateau;

    #[test]
    fn student_t_maps_to_the_normal_deviate_of_equal_tail() {
        // Equal errors from 9 and 9 dof: 18 dof; an exact error on one side: the other's.
        assert!((welch_dof(1.0, 9.0, 1.0, 9.0) - 18.0).abs() < 1e-12);
        assert!((welch_dof(0.0, 19.0, 1.0, 9.0) - 9.0).abs() < 1e-12);
    }

    fn est(v: &[f64], e: f64) -> Vec<Estimate> {
        v.iter().map(|&x| Estimate::new(x, e)).collect()
    }

    #[test]
    fn profile_test_flags_a_shifted_profile_and_passes_noise() {
        let z: Vec<f64> = (0..40).map(|i| 0.25 + 0.5 * i as f64).collect();
        let d: Vec<f64> = z
            .iter()
            .map(|z| (-(z - 8.0) * (z - 8.0) / 18.0).exp())
            .collect();
        // b = a plus ±1σ alternating noise: χ²/k = 1.
        let noisy: Vec<f64> = d
            .iter()
            .enumerate()
            .map(|(i, x)| x + if i % 2 == 0 { 0.01 } else { -0.01 })
            .collect();
        let p = compare_profile(
            "n",
            &z,
            &est(&d, 0.01 / 2f64.sqrt()),
            &est(&d, 0.0),
            &z,
            &est(&noisy, 0.01 / 2f64.sqrt()),
            &est(&noisy, 0.0),
            (f64::INFINITY, f64::INFINITY),
            f64::NEG_INFINITY,
            3.0,
            &[],
        );
        assert!(p.bins > 20 && !p.beyond, "{p:?}");
        assert!((p.chi2 / p.bins as f64 - 1.0).abs() < 1e-9);
        let shifted: Vec<f64> = z
            .iter()
            .map(|z| (-(z - 9.0) * (z - 9.0) / 18.0).exp())
            .collect();
        let p = compare_profile(
            "n",
            &z,
            &est(&d, 0.01),
            &est(&d, 0.0),
            &z,
            &est(&shifted, 0.01),
            &est(&shifted, 0.0),
            (9.0, 9.0),
            f64::NEG_INFINITY,
            3.0,
            &[],
        );
        assert!(p.beyond && p.z_chi2 > 10.0, "{p:?}");
    }

    fn run(sampling: f64, n_samples: u64, n_blocks: u64, plateau: Option<Plateau>) -> RunData {
        let e = Estimate::new(1.0, 0.1);
        RunData {
            dir: ".".into(),
            engine: crate::base::EngineId::Lammps,
            engine_version: String::new(),
            scene_name: String::new(),
            scene_hash: String::new(),
            seed: 1,
            wall_seconds: 1.0,
            sampling_time: sampling,
            n_samples,
            n_blocks,
            species: vec!["A".into()],
            z_cm: vec![e],
            plateau: vec![plateau],
            mean_temperature: vec![e],
            z_ratio: None,
            delta: None,
            profiles: data::Profiles {
                z: vec![0.25],
                density: vec![vec![e]],
                temperature: vec![vec![e]],
                temperature_ratio: vec![],
            },
            gr: Default::default(),
            stored_fraction: Vec::new(),
            tc_kept: None,
            tc: None,
            deck: None,
            error_inflation: vec![1.0],
            replicas: 1,
            dof: n_blocks.saturating_sub(1).max(1) as f64,
            stationarity: vec![],
        }
    }

    #[test]
    fn short_runs_get_the_long_runs_plateau_ratio() {
        // Long run: interval 1, error doubles from block length 1 to its plateau at 64.
        let p = Plateau {
            table: vec![(1, 0.01), (4, 0.014), (16, 0.018), (64, 0.02), (256, 0.02)],
            table_err: vec![0.0; 5],
            reached: true,
            stderr: 0.02,
            block_len: 64,
        };
        let long = run(10_000.0, 10_000, 20, Some(p.clone()));
        // Blocks of 16 time units: factor 0.02 / 0.018.
        let mut short = run(160.0, 160, 10, None);
        let notes = calibrate_errors(&mut short, &long);
        assert_eq!(notes.len(), 1);
        assert!((short.error_inflation[0] - 0.02 / 0.018).abs() < 1e-12);
        assert!((short.z_cm[0].stderr - 0.1 * 0.02 / 0.018).abs() < 1e-12);
        assert!((short.profiles.density[0][0].stderr - 0.1 * 0.02 / 0.018).abs() < 1e-12);
        // Blocks longer than the plateau: untouched.
        let mut ok = run(1000.0, 1000, 10, None);
        assert!(calibrate_errors(&mut ok, &long).is_empty());
        assert_eq!(ok.z_cm[0].stderr, 0.1);
        // No plateau in the long run: nothing to calibrate with.
        let mut short = run(160.0, 160, 10, None);
        let unreached = run(
            10_000.0,
            10_000,
            20,
            Some(Plateau {
                reached: false,
                ..p
            }),
        );
        assert!(calibrate_errors(&mut short, &unreached).is_empty());
    }
}
