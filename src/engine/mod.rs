//! Engine stage: the event-driven simulation of smooth inelastic hard disks. [`build`]
//! reads the scene once and picks the monomorphised event loop whose compile-time
//! switches match the effects the scene asks for; [`run_scene`] drives it through
//! warm-up and sampling.

mod mem;
mod outcome;
pub mod queue;
pub mod sim;

use crate::base::Frame;
use crate::scene::{Scene, Top, Waveform};
pub use outcome::{EngineError, EventCounts, RestStats, RunStats};
pub use queue::QueueKind;
pub use sim::{SimOptions, Simulation};

/// Kept for callers outside the library; the initial state is the scene's, shared by
/// every engine.
pub use crate::scene::init;

macro_rules! pick_rule {
    ($g:expr, $w:expr, $mix:expr, $inel:expr, $tc:expr, $rest:expr, $scene:expr, $init:expr, $opts:expr) => {{
        pick_rule!(@g $g, $w, $mix, $inel, $tc, $rest, $scene, $init, $opts)
    }};
    (@g $g:expr, $w:expr, $mix:expr, $inel:expr, $tc:expr, $rest:expr, $s:expr, $i:expr, $o:expr) => {
        if $g { pick_rule!(@w true, $w, $mix, $inel, $tc, $rest, $s, $i, $o) }
        else { pick_rule!(@w false, $w, $mix, $inel, $tc, $rest, $s, $i, $o) }
    };
    (@w $g:tt, $w:expr, $mix:expr, $inel:expr, $tc:expr, $rest:expr, $s:expr, $i:expr, $o:expr) => {
        match $w {
            sim::W_PERIODIC => pick_rule!(@m $g, 0, $mix, $inel, $tc, false, $s, $i, $o),
            sim::W_STATIC => if $rest { pick_rule!(@m $g, 1, $mix, $inel, $tc, true, $s, $i, $o) }
                             else { pick_rule!(@m $g, 1, $mix, $inel, $tc, false, $s, $i, $o) },
            sim::W_SINE => pick_rule!(@m $g, 2, $mix, $inel, $tc, false, $s, $i, $o),
            _ => if $rest { pick_rule!(@m $g, 3, $mix, $inel, $tc, true, $s, $i, $o) }
                 else { pick_rule!(@m $g, 3, $mix, $inel, $tc, false, $s, $i, $o) },
        }
    };
    (@m $g:tt, $w:tt, $mix:expr, $inel:expr, $tc:expr, $rest:tt, $s:expr, $i:expr, $o:expr) => {
        if $mix { pick_rule!(@r $g, $w, true, $inel, $tc, $rest, $s, $i, $o) }
        else { pick_rule!(@r $g, $w, false, $inel, $tc, $rest, $s, $i, $o) }
    };
    (@r $g:tt, $w:tt, $mix:tt, $inel:expr, $tc:expr, $rest:tt, $s:expr, $i:expr, $o:expr) => {
        match ($inel, $tc) {
            (false, _) => Box::new(sim::Sim::<$g, $w, $mix, false, false, $rest>::new($s, $i, $o)?) as Box<dyn Simulation>,
            (true, false) => Box::new(sim::Sim::<$g, $w, $mix, true, false, $rest>::new($s, $i, $o)?) as Box<dyn Simulation>,
            (true, true) => Box::new(sim::Sim::<$g, $w, $mix, true, true, $rest>::new($s, $i, $o)?) as Box<dyn Simulation>,
        }
    };
}

/// Build the event loop for a scene from a given state. The code path is chosen here,
/// once: gravity, floor kind, number of species, inelasticity, TC, resting.
pub fn build(
    scene: &Scene,
    init: &Frame,
    opts: SimOptions,
) -> Result<Box<dyn Simulation>, EngineError> {
    let g = scene.gravity > 0.0;
    let w = match (&scene.top, &scene.floor) {
        (Top::Periodic { .. }, _) => sim::W_PERIODIC,
        (_, Some(f)) if f.moving() => match f.waveform {
            Waveform::Sine => sim::W_SINE,
            _ => sim::W_BIPARABOLIC,
        },
        _ => sim::W_STATIC,
    };
    // Sizes or masses differ: every candidate pair looks up σ_ij. (Species that differ
    // only in restitution, as in fig1b, look α_ij up at collisions only.)
    let mix = scene.species.len() > 1
        && scene.species.iter().any(|s| {
            let s0 = &scene.species[0];
            s.diameter != s0.diameter || s.mass != s0.mass
        });
    let inel = !scene.all_elastic() || scene.floor.as_ref().is_some_and(|f| f.restitution < 1.0);
    let tc = inel && scene.tc > 0.0;
    let rest = g && scene.floor.as_ref().is_some_and(|f| f.restitution < 1.0) && w != sim::W_SINE;
    Ok(pick_rule!(g, w, mix, inel, tc, rest, scene, init, opts))
}

/// Result of [`run_scene`].
pub struct RunOutcome {
    pub stats: RunStats,
    pub wall_seconds: f64,
    pub variant: String,
    pub bytes: usize,
    /// The warm-up the run used (`run.warmup`, or what the automatic one took).
    pub warmup: f64,
    /// With `run.equilibrate = "auto"`: whether every Z_i and T_i passed its
    /// stationarity test before the ceiling.
    pub equilibrated: Option<bool>,
}

/// Per-species centre of mass and temperature of the warm-up probes.
struct Probe {
    masses: Vec<f64>,
    z: Vec<Vec<f64>>,
    t: Vec<Vec<f64>>,
}

impl Probe {
    fn add(&mut self, f: &Frame) {
        let ns = self.masses.len();
        let mut acc = vec![[0.0f64; 5]; ns];
        for k in 0..f.len() {
            let a = &mut acc[f.species[k] as usize];
            a[0] += 1.0;
            a[1] += f.z[k];
            a[2] += f.vx[k];
            a[3] += f.vz[k];
            a[4] += f.vx[k] * f.vx[k] + f.vz[k] * f.vz[k];
        }
        for (s, a) in acc.iter().enumerate() {
            if a[0] > 0.0 {
                self.z[s].push(a[1] / a[0]);
                let fl = (a[4] - (a[2] * a[2] + a[3] * a[3]) / a[0]).max(0.0);
                self.t[s].push(0.5 * self.masses[s] * fl / a[0]);
            }
        }
    }

    /// Every series has a stationary production part (drift test) holding at least
    /// ten effective samples, so the test had some power.
    fn stationary(&self, dt: f64) -> bool {
        self.z.iter().chain(&self.t).all(|x| {
            let st = crate::stats::series::stationarity(x, 0.0, dt);
            st.stationary && st.n_eff >= 10.0
        })
    }
}

/// Run a scene from its initial state: warm-up, then `sampling / interval` samples, each
/// passed to `on_sample`. `progress` is called with the simulated time now and then.
pub fn run_scene(
    scene: &Scene,
    opts: SimOptions,
    on_sample: &mut dyn FnMut(&Frame),
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutcome, EngineError> {
    let init = init::initial_state(scene);
    let start = std::time::Instant::now();
    let mut sim = build(scene, &init, opts)?;
    let r = &scene.run;
    let mut warmup = r.warmup;
    let mut equilibrated = None;
    if let Some(ceiling) = r.auto_warmup {
        // Warm up in chunks of at least `run.warmup` (and 50 samples), probing Z_i and
        // T_i every interval from t = 0, until the probes are stationary or the ceiling.
        let mut probe = Probe {
            masses: scene.species.iter().map(|s| s.mass).collect(),
            z: vec![Vec::new(); scene.species.len()],
            t: vec![Vec::new(); scene.species.len()],
        };
        let chunk = r.warmup.max(50.0 * r.interval);
        let probes = (ceiling / r.interval).floor() as u64;
        sim.schedule_samples(r.interval, r.interval, probes);
        let mut t = 0.0;
        let ok = loop {
            t = (t + chunk).min(ceiling);
            let mut add = |f: &Frame| probe.add(f);
            sim.run_until(t, &mut add)?;
            progress(t);
            if crate::interrupt::requested() {
                return Err(EngineError::Interrupted);
            }
            if probe.stationary(r.interval) {
                break true;
            }
            if t >= ceiling {
                break false;
            }
        };
        warmup = t;
        equilibrated = Some(ok);
    }
    let count = (r.sampling / r.interval).round() as u64;
    sim.schedule_samples(warmup + r.interval, r.interval, count);
    let t_end = warmup + count as f64 * r.interval;
    // Advance in slices so progress can be shown and a stall is caught.
    let slices = 200;
    for k in 1..=slices {
        // (A fixed warm-up keeps the slices it always had: same stops, same output.)
        let t = match equilibrated {
            None => t_end * k as f64 / slices as f64,
            Some(_) => warmup + (t_end - warmup) * k as f64 / slices as f64,
        };
        sim.run_until(t, on_sample)?;
        progress(t);
        if crate::interrupt::requested() {
            return Err(EngineError::Interrupted);
        }
    }
    Ok(RunOutcome {
        stats: sim.stats(),
        wall_seconds: start.elapsed().as_secs_f64(),
        variant: sim.variant(),
        bytes: sim.bytes(),
        warmup,
        equilibrated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: the overlap scan of the samples (each pair met once) gives the plain
    /// scan's value bit for bit. The states are the engines' after 20 000 events, then
    /// flown on without events for 0 to 1 time units, so pairs interpenetrate and disks
    /// sink into the floor by every amount: open boxes of one and of two sizes (fig1b,
    /// fig1a, stress-large) and a periodic box (pairs only).
    #[test]
    fn fast_overlap_scan_is_bit_identical() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes");
        let scenes = [
            Scene::load(&dir.join("fig1b.toml"), &[]).unwrap(),
            Scene::load(&dir.join("fig1a.toml"), &[]).unwrap(),
            Scene::load(&dir.join("stress-large.toml"), &[]).unwrap(),
            crate::observe::testutil::periodic_scene(40.0, 700, 300),
        ];
        for scene in &scenes {
            let init = init::initial_state(scene);
            let mut sim = build(scene, &init, Default::default()).unwrap();
            sim.run_events(20_000).unwrap();
            let t = sim.time();
            let mut overlapping = 0;
            for k in 0..40 {
                let dt = 1e-3 * 1.2f64.powi(k);
                let (fast, plain) = sim.overlap_scans_at(t + dt.min(1.0));
                assert_eq!(
                    fast.to_bits(),
                    plain.to_bits(),
                    "{}: t + {dt}: {fast} vs {plain}",
                    scene.name
                );
                overlapping += usize::from(fast > 1e-6);
            }
            assert!(overlapping >= 30, "{}: {overlapping} of 40", scene.name);
            assert_eq!(sim.overlap_scans_at(t).0, sim.check().unwrap());
        }
    }
}
