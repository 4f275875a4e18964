//! Cooperative interruption by SIGINT / SIGTERM.
//!
//! [`install`] registers a handler that only sets a process-wide flag; long-running code
//! polls [`requested`] at safe points and returns an `Interrupted` error, so that
//! temporary files are dropped and nothing partial is renamed into place. A second
//! signal while the flag is already set exits at once (status 130), for a stuck process.
//!
//! Where it is polled: the EDMD event loop itself (`run_until` and `run_events` of
//! [`crate::engine::Simulation`]) about every 10⁶ events, so that a run that spins inside
//! one slice (inelastic collapse, a tiny sample interval) stops too, and the EDMD driver
//! [`crate::engine::run_scene`] between its 200 slices; the DEM runner [`crate::engines::runner::run_deck`] every 50 ms while the
//! engine runs (the engine is killed and its directory removed), and
//! [`crate::run::run_to_dir`] before the outputs are written. A sweep should call
//! [`install`] once, check [`requested`] between runs, and treat an `Interrupted`
//! error of a run as "stop here, keep what finished" rather than as a failed point.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

fn flag() -> &'static Arc<AtomicBool> {
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false)))
}

/// Route SIGINT and SIGTERM to the flag. Idempotent in effect: later calls add handlers
/// that set the same flag.
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for sig in [SIGINT, SIGTERM] {
        // Before the exit on a second signal: SIGKILL the engines (their sessions), which
        // would otherwise outlive this process (they do not get the terminal's signal).
        let f = Arc::clone(flag());
        // SAFETY: the action only loads atomics and calls kill(2), both async-signal-safe.
        unsafe {
            signal_hook::low_level::register(sig, move || {
                if f.load(Ordering::SeqCst) {
                    super::group::kill_all_now();
                }
            })?;
        }
        // Registered first, so it sees the flag as it was before this signal set it.
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(flag()))?;
        signal_hook::flag::register(sig, Arc::clone(flag()))?;
    }
    Ok(())
}

/// Whether a stop was asked for (by a signal or by [`request`]).
pub fn requested() -> bool {
    flag().load(Ordering::Relaxed)
}

/// Ask for a stop as a signal would (for callers that stop for their own reasons).
pub fn request() {
    flag().store(true, Ordering::Relaxed);
}
