//! Sweep stage: a grid of scene keys (crossed lists or ranges, zip groups, replicas)
//! run as independent EDMD points, in parallel, resumably, locally or as a Slurm job
//! array; `points.csv` gathers the results and [`derive`] turns them into the paper's
//! curves and critical ratios.

pub mod derive;
pub mod exec;
pub mod manifest;
pub mod spec;

pub use exec::{gather, run_sweep, write_slurm, SlurmOptions, SweepOptions, SweepOutcome};
pub use spec::{Point, Sweep, SweepError};

use crate::observe::stats::Estimate;

/// How far outside 1 (in standard errors) Z_B/Z_A must lie for a segregation verdict.
pub const VERDICT_SIGMAS: f64 = 2.0;

/// Which way B went relative to A.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    BOnTop,
    BAtBottom,
    Mixed,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::BOnTop => "B on top",
            Verdict::BAtBottom => "B at bottom",
            Verdict::Mixed => "mixed",
        })
    }
}

/// The segregation verdict of one point from Z_B/Z_A ± stderr: "B on top" when
/// ratio − 2·stderr > 1, "B at bottom" when ratio + 2·stderr < 1, otherwise "mixed"
/// (equal centres of mass within the error). It reads only the centres of mass, so a
/// "sandwich" (B both at the bottom and the top) shows as whatever its mean says; that
/// verdict needs the profiles and belongs to the comparison stage.
pub fn verdict(ratio: Estimate) -> Verdict {
    if ratio.value - VERDICT_SIGMAS * ratio.stderr > 1.0 {
        Verdict::BOnTop
    } else if ratio.value + VERDICT_SIGMAS * ratio.stderr < 1.0 {
        Verdict::BAtBottom
    } else {
        Verdict::Mixed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdict_reads_the_interval_against_one() {
        assert_eq!(verdict(Estimate::new(1.05, 0.02)), Verdict::BOnTop);
        assert_eq!(verdict(Estimate::new(1.05, 0.03)), Verdict::Mixed);
        assert_eq!(verdict(Estimate::new(0.9, 0.04)), Verdict::BAtBottom);
        assert_eq!(verdict(Estimate::new(0.9, 0.06)), Verdict::Mixed);
        assert_eq!(Verdict::BAtBottom.to_string(), "B at bottom");
    }
}
