//! `nutcracker soak`: a long run of the event loop (10⁹ collisions by default) on a
//! collapse-prone scene with the strict invariant checker at a sparse interval, to show
//! that nothing overlaps and nothing stalls over far more events than tests can afford.
//! Not run in CI; figures go to reference/robustness.md.

use crate::engine::{self, SimOptions};
use crate::scene::init::initial_state;
use crate::scene::Scene;
use serde::Serialize;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    #[error(transparent)]
    Engine(#[from] engine::EngineError),
    #[error(
        "stalled: simulated time stayed at {t} over {events} events ({collisions} collisions so far)"
    )]
    Stalled {
        t: f64,
        events: u64,
        collisions: u64,
    },
    #[error(
        "interrupted by a signal after {} collisions: simulated time {:.1}, max overlap {:.3e}, {:.0} s",
        .0.collisions, .0.simulated_time, .0.max_overlap, .0.wall_seconds
    )]
    Interrupted(Box<SoakReport>),
}

#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub scene: String,
    pub scene_hash: String,
    pub n_disks: usize,
    pub collisions: u64,
    pub events: u64,
    pub simulated_time: f64,
    pub events_per_time_unit: f64,
    pub collisions_per_time_unit: f64,
    pub max_overlap: f64,
    pub checks: u64,
    pub tc_elastic_collisions: u64,
    pub wall_seconds: f64,
    pub collisions_per_second: f64,
    pub code_path: String,
}

pub struct SoakOptions {
    pub collisions: u64,
    /// Full strict check (overlaps, finite state) every this many events.
    pub check_every: u64,
}

/// Events per slice between progress reports and interrupt checks.
const SLICE: u64 = 1_000_000;
/// Slices without any advance of simulated time that count as a stall.
const STALL_SLICES: u32 = 20;

/// Run `scene` from its initial state until `opts.collisions` collisions; `progress` is
/// called after every slice of events.
pub fn run(
    scene: &Scene,
    opts: &SoakOptions,
    progress: &mut dyn FnMut(&SoakReport),
) -> Result<SoakReport, SoakError> {
    let start = Instant::now();
    let sim_opts = SimOptions {
        check_every: opts.check_every.max(1),
        strict: true,
        ..SimOptions::default()
    };
    let mut sim = engine::build(scene, &initial_state(scene), sim_opts)?;
    let mut checks = 0u64;
    let mut still = 0u32;
    let report = |sim: &dyn engine::Simulation, checks: u64, start: &Instant| {
        let st = sim.stats();
        let t = st.sim_time.max(f64::MIN_POSITIVE);
        let wall = start.elapsed().as_secs_f64();
        SoakReport {
            scene: scene.name.clone(),
            scene_hash: scene.hash.clone(),
            n_disks: scene.n_total(),
            collisions: st.collisions,
            events: st.events.total(),
            simulated_time: st.sim_time,
            events_per_time_unit: st.events.total() as f64 / t,
            collisions_per_time_unit: st.collisions as f64 / t,
            max_overlap: st.max_overlap,
            checks,
            tc_elastic_collisions: st.tc_elastic,
            wall_seconds: wall,
            collisions_per_second: st.collisions as f64 / wall.max(1e-9),
            code_path: sim.variant(),
        }
    };
    while sim.stats().collisions < opts.collisions {
        let t0 = sim.time();
        sim.run_events(SLICE)?;
        // The loop checks every check_every events itself; count them for the report.
        checks = sim.stats().events.total() / opts.check_every.max(1);
        if sim.time() > t0 {
            still = 0;
        } else {
            still += 1;
            if still >= STALL_SLICES {
                return Err(SoakError::Stalled {
                    t: sim.time(),
                    events: STALL_SLICES as u64 * SLICE,
                    collisions: sim.stats().collisions,
                });
            }
        }
        if crate::interrupt::requested() {
            return Err(SoakError::Interrupted(Box::new(report(
                sim.as_ref(),
                checks,
                &start,
            ))));
        }
        progress(&report(sim.as_ref(), checks, &start));
    }
    // One last full check of the final state.
    sim.check()?;
    Ok(report(sim.as_ref(), checks + 1, &start))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_soak_reports_consistent_figures() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("reference/scenes/stress-collapse.toml");
        let s = Scene::load(&path, &[]).unwrap();
        let mut calls = 0;
        let opts = SoakOptions {
            collisions: 200_000,
            check_every: 50_000,
        };
        let r = run(&s, &opts, &mut |_| calls += 1).unwrap();
        assert!(r.collisions >= 200_000, "{r:?}");
        assert!(r.events >= r.collisions && calls >= 1);
        assert!(r.max_overlap <= 1e-9, "{r:?}");
        assert!(r.checks >= r.events / 50_000, "{r:?}");
        assert!(r.simulated_time > 0.0);
        let rate = r.events as f64 / r.simulated_time;
        assert!((r.events_per_time_unit - rate).abs() <= 1e-9 * rate);
        assert_eq!(r.n_disks, 680);
    }
}
