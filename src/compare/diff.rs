//! What a comparison of two runs finds: per-scalar and per-profile differences, the
//! combined test, and the pair's record. Shared by the pairwise tests (the folder's face)
//! and the matched-replica tests (`matched.rs`), so it sits below both.

use crate::observe::stats::Estimate;
use serde::{Deserialize, Serialize};

/// Bins with less than this fraction of a species' peak density are left out of the
/// profile tests: their few samples give unreliable block errors.
pub const MIN_DENSITY_FRACTION: f64 = 0.02;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScalarDiff {
    pub name: String,
    pub a: Estimate,
    pub b: Estimate,
    /// (a − b)/sqrt(σa² + σb²): a Student t, since both errors are estimated from blocks.
    pub t: f64,
    /// Effective degrees of freedom of that t (Welch–Satterthwaite).
    pub dof: f64,
    /// The normal deviate with the same tail probability as `t` (what is tested).
    pub z: f64,
    pub beyond: bool,
    /// Minimal detectable difference at the tolerance's false-alarm rate and 80 % power,
    /// absolute and relative to the value.
    pub mdd: f64,
    pub mdd_rel: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProfileDiff {
    pub name: String,
    pub bins: usize,
    pub chi2: f64,
    #[serde(deserialize_with = "crate::base::io::nan_if_null")]
    pub z_chi2: f64,
    #[serde(deserialize_with = "crate::base::io::nan_if_null")]
    pub max_abs_z: f64,
    #[serde(deserialize_with = "crate::base::io::nan_if_null")]
    pub z_of_max: f64,
    pub bins_beyond: usize,
    pub beyond: bool,
    /// χ² far below its median (z_χ < −tol): the errors are overstated and the test has
    /// lost its power.
    pub overstated: bool,
    /// Smallest uniform relative offset of the profile the test detects at 80 % power.
    pub mdd_rel: f64,
    /// (z, per-bin normal deviate) of every tested bin, for the residual panel.
    pub per_bin: Vec<(f64, f64)>,
    /// χ² was referred to c·χ²_ν (correlated bins, [`super::matched::bin_correlation`]); c = 1,
    /// ν = bins when the bins are treated as independent.
    pub chi2_scale: f64,
    pub chi2_dof: f64,
}

/// `a` against `b`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairComparison {
    pub a: String,
    pub b: String,
    pub scalars: Vec<ScalarDiff>,
    pub profiles: Vec<ProfileDiff>,
    /// Every species' Z and T tested at once (matched pairs only; informative, not in
    /// the verdict).
    #[serde(default)]
    pub combined: Option<CombinedTest>,
}

impl PairComparison {
    pub fn agree(&self) -> bool {
        self.scalars.iter().all(|s| !s.beyond) && self.profiles.iter().all(|p| !p.beyond)
    }
    pub fn worst_z(&self) -> f64 {
        self.scalars
            .iter()
            .map(|s| s.z.abs())
            .chain(self.profiles.iter().map(|p| p.z_chi2))
            .fold(0.0, f64::max)
    }
}

/// Hotelling's T² of every species' Z and T at once.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CombinedTest {
    pub quantities: Vec<String>,
    /// T² = dᵀ S⁻¹ d / (1/K_a + 1/K_b), S the replicas' covariance of one run.
    pub t2: f64,
    /// F = (K − p)/(p (K − 1)) T², F(p, K − p) under the null.
    pub f: f64,
    pub dof: (f64, f64),
    pub p_value: f64,
    /// The normal deviate with the same (two-sided) tail probability.
    pub z: f64,
    pub beyond: bool,
}

/// A bin position as an exact key (bins of two runs match when their centres agree to
/// 1e-6).
pub(crate) fn key(z: f64) -> i64 {
    (z * 1e6).round() as i64
}
