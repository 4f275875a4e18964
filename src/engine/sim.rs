//! The event loop. `Sim` is generic over compile-time switches for every optional
//! effect, so a scene without gravity, a static floor, elastic disks or one species runs
//! code in which those branches do not exist:
//!
//! - `G`: gravity (parabolic flight) or straight flight;
//! - `W`: z boundary — [`W_PERIODIC`], [`W_STATIC`], [`W_SINE`], [`W_BIPARABOLIC`];
//! - `MIX`: species of different sizes or masses (per-pair lookups of σ_ij and masses
//!   for every candidate pair); species that differ only in restitution (fig1b) look
//!   α_ij up at collisions only;
//! - `INEL`: some restitution below 1; `TC`: the TC collapse cure (Luding & McNamara);
//! - `REST`: disks may come to rest on an inelastic floor (exact treatment); on a
//!   static floor also on two resting disks (stacked rest, [`Sim::sleep`]).
//!
//! Events: pair collisions, floor and ceiling hits, cell crossings, floor phase switches
//! (bi-parabolic), samples and the end. Each disk keeps one pair event and one non-pair
//! event (Smallenburg, Eur. Phys. J. E 45 (2022): one event per disk); the queue holds
//! their minimum. Disks carry their own time (Lubachevsky 1991) and are moved only when
//! an event touches them; a pair event is stale when the partner's counter moved on.

use super::mem::{big_vec, prefetch};
use super::outcome::{EngineError, RestStats, RunStats};
use super::queue::{Queue, QueueKind};
use crate::base::Frame;
use crate::physics::roots::{self, Earliest, NEVER};
use crate::physics::{pair_impulse, FloorMotion};
use crate::scene::{Scene, Top};

#[cfg(test)]
thread_local! {
    /// (on, frames compared, frames that differed) of `Sim::compare_frame_with_reference`.
    pub(crate) static FRAME_CHECK: std::cell::Cell<(bool, u64, u64)> =
        const { std::cell::Cell::new((false, 0, 0)) };
}

/// Samples between two overlap scans (see `Sim::sample`).
const OVERLAP_EVERY: u64 = 10;

/// `x.rem_euclid(l)` without the libm `fmod` call (1 % of a fig1b run) for the usual
/// case of a coordinate at most one length outside [0, l): there x − l and x + l are
/// what `rem_euclid` computes (x % l is exact and equals x, or x − l by Sterbenz's
/// lemma), so the result is bit for bit the same.
#[inline(always)]
fn wrap(x: f64, l: f64) -> f64 {
    if (0.0..l).contains(&x) {
        x
    } else if x >= l && x < 2.0 * l {
        x - l
    } else if x < 0.0 && x > -l {
        // (x = −l itself goes to rem_euclid, which gives −0.)
        x + l
    } else {
        x.rem_euclid(l)
    }
}

/// Fewest cells along a periodic direction for which the minimum image of every
/// neighbouring-cell partner is the partner itself.
pub const MIN_PERIODIC_CELLS: usize = 5;

pub const W_PERIODIC: u8 = 0;
pub const W_STATIC: u8 = 1;
pub const W_SINE: u8 = 2;
pub const W_BIPARABOLIC: u8 = 3;

const NONE: u32 = u32::MAX;

/// Events between two polls of the interrupt flag and the stall detector (about 10⁶:
/// a fraction of a second at any event rate, and a counter's cost per event). A sample
/// counts as N events (it visits every disk), so that a run spinning on samples polls
/// as often in wall time.
const POLL_EVERY: u32 = 1 << 20;
/// The run has stalled when this many polls in a row (about 10⁷ events) find the clock
/// advanced by less than `STALL_SPAN` times the time scale (the larger of |t| and
/// σ_min / v at the start). A healthy run is 8 orders of magnitude away: even 10⁶ dense
/// disks advance by about 10⁻⁴ σ/v over 10⁷ events; inelastic collapse by nothing.
const STALL_POLLS: u32 = 10;
const STALL_SPAN: f64 = 1e-12;
/// Polls over which the event-rate bound measures the rate (about 8·10⁶ events): long
/// enough that a burst (a bed's first impact on the floor) averages out, short enough
/// that a run past the bound ends within seconds.
const RATE_POLLS: usize = 8;

/// The event-rate bound (issue 18): the events per disk per unit of simulated time over
/// the last [`RATE_POLLS`] polls at which the clock advanced, against
/// `collapse.max_events_per_tc / collapse.tc`. Under TC a collision is elastic when
/// either disk collided less than t_c ago; a disk with M events within t_c is in the
/// regime TC is meant to cure and does not — a jammed or settled bed rattling
/// elastically at ever higher rates (`tests/scenes/hard/settle.toml` reaches 10⁸–10⁹
/// events per time unit), which would run for hours. Healthy scenes stay at least 200
/// times below the default, vibrated ones 1 500 times (reference/robustness.md). Without TC there is no
/// such bound: a high rate is then either inelastic collapse, which the zero-advance
/// detector catches, or a dense near-elastic gas, whose rate is its physics.
#[derive(Clone, Debug)]
pub(crate) struct RateWindow {
    /// (clock, events) at the last `RATE_POLLS` polls, oldest at `next`.
    ring: [(f64, u64); RATE_POLLS],
    next: usize,
    filled: usize,
    /// Disks, and the bound in events per disk per time unit (∞ when not applied).
    n: f64,
    bound: f64,
}

impl RateWindow {
    pub(crate) fn new(n: usize, bound: f64) -> Self {
        RateWindow {
            ring: [(0.0, 0); RATE_POLLS],
            next: 0,
            filled: 0,
            n: n.max(1) as f64,
            bound,
        }
    }

    /// Record a poll at clock `t` with `events` events so far; the rate over the
    /// window (events per disk per time unit, and the events in it) if it exceeds the
    /// bound.
    pub(crate) fn push(&mut self, t: f64, events: u64) -> Option<(f64, u64)> {
        let (t0, e0) = self.ring[self.next];
        self.ring[self.next] = (t, events);
        self.next = (self.next + 1) % RATE_POLLS;
        if self.filled < RATE_POLLS {
            self.filled += 1;
            return None;
        }
        let (dt, de) = (t - t0, events.saturating_sub(e0));
        // dt = 0 is the zero-advance detector's case, with its own message.
        if dt.is_nan() || dt <= 0.0 {
            return None;
        }
        let rate = de as f64 / (self.n * dt);
        (rate > self.bound).then_some((rate, de))
    }
}

/// Members of a cell indexed inline (see [`Slots`]).
const CAP: usize = 4;
/// `Disk::slot` of a disk not in its cell's inline slots.
const OVER: u8 = u8::MAX;
/// Largest grid given inline slots (20 bytes a cell, 100 KB here). Beyond it the slots
/// compete with the disks for the caches and the branches they save no longer pay:
/// measured side by side, η = 0.3 with 10⁴ disks (26 000 cells) ran at 2.40–2.50 M/s
/// with lists against 2.37–2.41 M/s with slots, and 10⁶ disks at 0.84 M/s with slots
/// against 1.15 M/s without.
const SLOTS_MAX_CELLS: usize = 5_000;

/// The first `CAP` members of a cell, beside its linked list (which stays complete and
/// authoritative). A scan gathers a cell's slots with one fixed-size copy and no loop:
/// walking a list per cell mispredicted the loop's exit once per cell, 5.5 times per
/// event in fig1b (callgrind's branch simulation). Equal disks in a σ-cell number at
/// most 4 (a fifth needs a side of √2 σ); a fuller cell is walked as a list.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
struct Slots {
    slot: [u32; CAP],
    count: u32,
}

// Non-pair event kinds.
const K_NONE: u8 = 0;
const K_XM: u8 = 1;
const K_XP: u8 = 2;
const K_ZM: u8 = 3;
const K_ZP: u8 = 4;
const K_FLOOR: u8 = 5;
const K_CEIL: u8 = 6;
const K_RECHECK: u8 = 7;

/// One cache line per disk: a pair scan touches only this line per candidate.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Disk {
    x: f64,
    z: f64,
    vx: f64,
    vz: f64,
    /// Time at which (x, z, vx, vz) hold.
    t: f64,
    /// Collision counter: bumps whenever the trajectory changes.
    ctr: u32,
    /// Absolute cell row (unbounded above with an open top; hashed into `nz` rows).
    row: i32,
    col: u32,
    cell: u32,
    /// Next disk in the same cell (NONE ends the list).
    next: u32,
    sp: u8,
    /// Vertical motion frozen: riding the floor (vx free), or on a static floor also
    /// asleep on the floor or on resting disks (then `asleep` and v = 0).
    resting: bool,
    /// Index in the cell's inline slots, or OVER.
    slot: u8,
    /// At rest with v = 0 on a static floor or on two asleep supports (stacked rest).
    asleep: bool,
}

#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Ev {
    tp: f64,
    to: f64,
    partner: u32,
    pctr: u32,
    kind: u8,
}

/// Options that do not change the physics.
#[derive(Clone, Debug)]
pub struct SimOptions {
    pub queue: QueueKind,
    /// Check all invariants every this many events (0 = only at samples).
    pub check_every: u64,
    /// Fail on an invariant violation (otherwise only record the worst overlap).
    pub strict: bool,
    /// Index the first members of each cell inline (`Some(true)`), walk lists only
    /// (`Some(false)`), or choose by the size of the grid (`None`; tests force each).
    pub cell_slots: Option<bool>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            queue: QueueKind::Tree,
            check_every: 0,
            strict: false,
            cell_slots: None,
        }
    }
}

/// The cell grid of a scene: nx columns of width hx over the box; in z, a periodic box's
/// nz rows of height hz, or rows of hz ≥ σ_max + 2A from z0 = −A hashed modulo nz (sized
/// for the bed plus a dilute layer, or up to the ceiling).
fn cell_grid(
    scene: &Scene,
    init: &Frame,
    amplitude: f64,
    smax: f64,
) -> Result<CellGrid, EngineError> {
    let lx = scene.width;
    let nx = ((lx / smax).floor() as usize).max(1);
    // Partners in neighbouring cells are up to two cells apart; the minimum image is
    // that partner only while two cells are under half the box, i.e. 5 cells or more
    // (with 4, two disks in a 2σ box overlapped by 0.3σ; tests/props.rs).
    if nx < MIN_PERIODIC_CELLS {
        return Err(EngineError::Setup(format!(
            "box.width {lx} must be at least {MIN_PERIODIC_CELLS} largest diameters ({smax}) for the periodic cell grid"
        )));
    }
    let hx = lx / nx as f64;
    let (lz, nz, hz, z0, ceiling) = match scene.top {
        Top::Periodic { height } => {
            let nz = (height / smax).floor() as usize;
            if nz < MIN_PERIODIC_CELLS {
                return Err(EngineError::Setup(format!(
                    "box.height {height} must be at least {MIN_PERIODIC_CELLS} largest diameters ({smax}) for a periodic box"
                )));
            }
            (height, nz, height / nz as f64, 0.0, f64::INFINITY)
        }
        top => {
            let a = amplitude;
            // Row 0 must hold every disk that can touch the floor: hz ≥ σ_max + 2A.
            let hz = smax + 2.0 * a;
            let z0 = -a;
            let top_init = init.z.iter().cloned().fold(0.0, f64::max);
            let ceiling = match top {
                Top::Wall { height } => height,
                _ => f64::INFINITY,
            };
            // The grid is hashed in z (row mod nz), so any height works; size it for
            // the bed plus a dilute layer above.
            let span = if ceiling.is_finite() {
                ceiling - z0
            } else {
                (2.0 * top_init).max(20.0 * smax)
            };
            let nz = ((span / hz).ceil() as usize).max(3);
            (f64::INFINITY, nz, hz, z0, ceiling)
        }
    };
    Ok(CellGrid {
        nx,
        hx,
        lz,
        nz,
        hz,
        z0,
        ceiling,
    })
}

/// The geometry of the cell grid (see [`cell_grid`]).
struct CellGrid {
    nx: usize,
    hx: f64,
    lz: f64,
    nz: usize,
    hz: f64,
    z0: f64,
    ceiling: f64,
}

pub struct Sim<
    const G: bool,
    const W: u8,
    const MIX: bool,
    const INEL: bool,
    const TC: bool,
    const REST: bool,
> {
    n: usize,
    d: Vec<Disk>,
    ev: Vec<Ev>,
    q: Queue,
    prev: Vec<u32>,
    head: Vec<u32>,
    /// Inline slots per cell, for grids of at most SLOTS_MAX_CELLS cells (else empty).
    slots: Vec<Slots>,
    last: Vec<f64>,
    // Species tables (ns × ns flattened) and constants for one species.
    ns: usize,
    mass: Vec<f64>,
    rad: Vec<f64>,
    sig2: Vec<f64>,
    sig: Vec<f64>,
    alpha: Vec<f64>,
    m0: f64,
    r0: f64,
    s20: f64,
    s0: f64,
    a0: f64,
    /// All pairs have restitution a0 (no α lookup at collisions).
    alpha_uniform: bool,
    g: f64,
    tc: f64,
    rest_time: f64,
    /// g · rest_time: slower contacts with an asleep disk do not wake it, and a disk
    /// supported and left slower than this falls asleep (stacked rest).
    wake_speed: f64,
    rest: RestStats,
    floor: FloorMotion,
    floor_e: f64,
    ceiling: f64,
    // Grid.
    lx: f64,
    lz: f64,
    nx: usize,
    nz: usize,
    hx: f64,
    hz: f64,
    z0: f64,
    // Time and system events.
    now: f64,
    phase_k: i64,
    next_phase: f64,
    next_sample: f64,
    sample_dt: f64,
    samples_left: u64,
    t_end: f64,
    frame: Frame,
    pub stats: RunStats,
    virial: f64,
    opts: SimOptions,
    /// Events left before the next [`Sim::poll`].
    poll_left: u32,
    /// Clock, event and sample counts when the clock last advanced by more than the
    /// stall span, and polls since.
    stall_t: f64,
    stall_events: u64,
    stall_samples: u64,
    stall_polls: u32,
    /// The event-rate bound (TC on an inelastic scene only).
    rate: RateWindow,
    max_events_per_tc: f64,
    /// Time scale of the scene, σ_min / v (see [`STALL_EVENTS`]).
    tscale: f64,
    /// Recent events, kept only in strict mode so a violation can be explained.
    trace: std::collections::VecDeque<(f64, u32, u32, u8)>,
}

impl<
        const G: bool,
        const W: u8,
        const MIX: bool,
        const INEL: bool,
        const TC: bool,
        const REST: bool,
    > Sim<G, W, MIX, INEL, TC, REST>
{
    /// Stacked rest: only on a static floor, where a resting configuration stays exact
    /// (on a moving floor a bed at rest would have to move with it; there only single
    /// disks ride the floor, as before).
    const STACK: bool = REST && W == W_STATIC;

    pub fn new(scene: &Scene, init: &Frame, opts: SimOptions) -> Result<Self, EngineError> {
        let n = init.len();
        let ns = scene.species.len();
        let mass: Vec<f64> = scene.species.iter().map(|s| s.mass).collect();
        let rad: Vec<f64> = scene.species.iter().map(|s| 0.5 * s.diameter).collect();
        let mut sig = vec![0.0; ns * ns];
        let mut alpha = vec![0.0; ns * ns];
        for a in 0..ns {
            for b in 0..ns {
                sig[a * ns + b] = rad[a] + rad[b];
                alpha[a * ns + b] = scene.pair_restitution[a][b];
            }
        }
        let sig2: Vec<f64> = sig.iter().map(|s| s * s).collect();
        let smax = scene.max_diameter();
        let (floor, floor_e) = match &scene.floor {
            Some(f) => (FloorMotion::new(f), f.restitution),
            None => (FloorMotion::static_floor(), 1.0),
        };
        let lx = scene.width;
        let grid = cell_grid(scene, init, floor.amplitude, smax)?;
        let ncell = grid.nx * grid.nz;
        let mut sim = Sim {
            n,
            d: big_vec(n, Disk::default()),
            ev: big_vec(
                n,
                Ev {
                    tp: NEVER,
                    to: NEVER,
                    partner: NONE,
                    pctr: 0,
                    kind: K_NONE,
                },
            ),
            q: Queue::new(opts.queue, n + 1),
            prev: big_vec(n, NONE),
            head: big_vec(ncell, NONE),
            slots: if opts.cell_slots.unwrap_or(ncell <= SLOTS_MAX_CELLS) {
                big_vec(ncell, Slots::default())
            } else {
                Vec::new()
            },
            last: if TC {
                big_vec(n, f64::NEG_INFINITY)
            } else {
                Vec::new()
            },
            ns,
            m0: mass[0],
            r0: rad[0],
            s20: sig2[0],
            s0: sig[0],
            a0: alpha[0],
            alpha_uniform: alpha.iter().all(|&a| a == alpha[0]),
            mass,
            rad,
            sig2,
            sig,
            alpha,
            g: scene.gravity,
            tc: scene.tc,
            rest_time: scene.rest_time.max(scene.tc),
            wake_speed: scene.gravity * scene.rest_time.max(scene.tc),
            rest: RestStats::default(),
            floor,
            floor_e,
            ceiling: grid.ceiling,
            lx,
            lz: grid.lz,
            nx: grid.nx,
            nz: grid.nz,
            hx: grid.hx,
            hz: grid.hz,
            z0: grid.z0,
            now: init.t,
            phase_k: floor.half_index(init.t),
            next_phase: NEVER,
            next_sample: NEVER,
            sample_dt: 1.0,
            samples_left: 0,
            t_end: NEVER,
            frame: init.clone(),
            stats: RunStats::default(),
            virial: 0.0,
            opts,
            poll_left: POLL_EVERY,
            stall_t: init.t,
            stall_events: 0,
            stall_samples: 0,
            stall_polls: 0,
            rate: RateWindow::new(
                n,
                if TC {
                    scene.max_events_per_tc / scene.tc
                } else {
                    f64::INFINITY
                },
            ),
            max_events_per_tc: scene.max_events_per_tc,
            tscale: time_scale(scene, init),
            trace: Default::default(),
        };
        if W == W_BIPARABOLIC {
            sim.next_phase = (sim.phase_k + 1) as f64 * 0.5 * sim.floor.period;
        }
        sim.place_disks(init)?;
        let mo = sim.max_overlap();
        if mo > 1e-9 {
            return Err(EngineError::Setup(format!(
                "initial state overlaps by {mo:.3e}"
            )));
        }
        for i in 0..n {
            sim.predict_full(i);
        }
        sim.update_sys();
        Ok(sim)
    }

    /// Puts the initial disks into their cells, refusing a non-finite state or an unknown
    /// species.
    fn place_disks(&mut self, init: &Frame) -> Result<(), EngineError> {
        let (n, ns, lx, lz) = (self.n, self.ns, self.lx, self.lz);
        let (nx, hx, nz, hz, z0) = (self.nx, self.hx, self.nz, self.hz, self.z0);
        for i in 0..n {
            let (mut x, mut z) = (init.x[i], init.z[i]);
            x = x.rem_euclid(lx);
            if W == W_PERIODIC {
                z = z.rem_euclid(lz);
            }
            let col = ((x / hx) as usize).min(nx - 1);
            let row = if W == W_PERIODIC {
                ((z / hz) as i32).min(nz as i32 - 1)
            } else {
                (((z - z0) / hz).floor() as i32).max(0)
            };
            self.d[i] = Disk {
                x,
                z,
                vx: init.vx[i],
                vz: init.vz[i],
                t: init.t,
                ctr: 0,
                row,
                col: col as u32,
                cell: 0,
                next: NONE,
                sp: init.species[i],
                resting: false,
                slot: OVER,
                asleep: false,
            };
            if !(x.is_finite() && z.is_finite() && init.vx[i].is_finite() && init.vz[i].is_finite())
            {
                return Err(EngineError::Setup(format!(
                    "disk {i} has a non-finite initial state"
                )));
            }
            if (init.species[i] as usize) >= ns {
                return Err(EngineError::Setup(format!(
                    "disk {i} has unknown species {}",
                    init.species[i]
                )));
            }
            let c = self.cell_of(row, col as u32);
            self.d[i].cell = c;
            self.link(i, c);
        }
        Ok(())
    }

    // ---- species lookups (compile to constants for one species) ----
    #[inline(always)]
    fn mass_of(&self, sp: u8) -> f64 {
        if MIX {
            self.mass[sp as usize]
        } else {
            self.m0
        }
    }
    #[inline(always)]
    fn rad_of(&self, sp: u8) -> f64 {
        if MIX {
            self.rad[sp as usize]
        } else {
            self.r0
        }
    }
    #[inline(always)]
    fn sig2_of(&self, a: u8, b: u8) -> f64 {
        if MIX {
            self.sig2[a as usize * self.ns + b as usize]
        } else {
            self.s20
        }
    }
    #[inline(always)]
    fn sig_of(&self, a: u8, b: u8) -> f64 {
        if MIX {
            self.sig[a as usize * self.ns + b as usize]
        } else {
            self.s0
        }
    }
    #[inline(always)]
    fn alpha_of(&self, a: u8, b: u8) -> f64 {
        if !INEL {
            1.0
        } else if self.alpha_uniform {
            self.a0
        } else {
            self.alpha[a as usize * self.ns + b as usize]
        }
    }

    // ---- cells ----
    #[inline(always)]
    fn cell_of(&self, row: i32, col: u32) -> u32 {
        let hr = row.rem_euclid(self.nz as i32) as usize;
        (hr * self.nx + col as usize) as u32
    }
    fn link(&mut self, i: usize, c: u32) {
        let h = self.head[c as usize];
        self.d[i].next = h;
        self.prev[i] = NONE;
        if h != NONE {
            self.prev[h as usize] = i as u32;
        }
        self.head[c as usize] = i as u32;
        if let Some(sl) = self.slots.get_mut(c as usize) {
            let k = sl.count as usize;
            sl.count += 1;
            self.d[i].slot = if k < CAP {
                sl.slot[k] = i as u32;
                k as u8
            } else {
                OVER
            };
        }
    }
    fn unlink(&mut self, i: usize) {
        let c = self.d[i].cell as usize;
        if !self.slots.is_empty() {
            let k = self.d[i].slot;
            let m = self.slots[c].count as usize;
            if k != OVER {
                // Fill the hole with a member outside the slots, else the last slot's.
                let o = if m > CAP {
                    let mut o = self.head[c];
                    while self.d[o as usize].slot != OVER {
                        o = self.d[o as usize].next;
                    }
                    o
                } else {
                    self.slots[c].slot[m - 1]
                };
                self.slots[c].slot[k as usize] = o;
                self.d[o as usize].slot = k;
            }
            self.slots[c].count -= 1;
        }
        let (p, nx) = (self.prev[i], self.d[i].next);
        if p != NONE {
            self.d[p as usize].next = nx;
        } else {
            self.head[c] = nx;
        }
        if nx != NONE {
            self.prev[nx as usize] = p;
        }
    }

    // ---- floor ----
    /// Floor position, velocity, acceleration at time t in the current half period.
    #[inline(always)]
    fn floor_state(&self, t: f64) -> (f64, f64, f64) {
        match W {
            W_BIPARABOLIC => self.floor.biparabolic_state(t, self.phase_k),
            W_SINE => {
                let (y, v) = self.floor.state(t);
                let a = -self.floor.amplitude
                    * self.floor.omega
                    * self.floor.omega
                    * (self.floor.omega * t).sin();
                (y, v, a)
            }
            _ => (0.0, 0.0, 0.0),
        }
    }

    // ---- flight ----
    /// State of disk i at time t without moving it.
    #[inline(always)]
    fn at(&self, i: usize, t: f64) -> (f64, f64, f64, f64) {
        self.state(&self.d[i], t)
    }
    #[inline(always)]
    fn state(&self, d: &Disk, t: f64) -> (f64, f64, f64, f64) {
        self.state_with(d, t, || {
            let (y, v, _) = self.floor_state(t);
            (y, v)
        })
    }
    /// [`Sim::state`] with the floor's position and velocity at t from `floor` (asked
    /// only for a disk riding a moving floor).
    #[inline(always)]
    fn state_with(
        &self,
        d: &Disk,
        t: f64,
        floor: impl FnOnce() -> (f64, f64),
    ) -> (f64, f64, f64, f64) {
        let tau = t - d.t;
        if REST && d.resting {
            if W == W_STATIC {
                // On the floor (z = r) or asleep on other disks (vx = 0): z is fixed.
                return (d.x + d.vx * tau, d.z, d.vx, 0.0);
            }
            let (y, v) = floor();
            return (d.x + d.vx * tau, y + self.rad_of(d.sp), d.vx, v);
        }
        if G {
            (
                d.x + d.vx * tau,
                d.z + (d.vz - 0.5 * self.g * tau) * tau,
                d.vx,
                d.vz - self.g * tau,
            )
        } else {
            (d.x + d.vx * tau, d.z + d.vz * tau, d.vx, d.vz)
        }
    }
    /// Vertical acceleration of disk i (free: −g; resting: the floor's).
    #[inline(always)]
    fn acc_of(&self, i: usize) -> f64 {
        if REST && self.d[i].resting {
            self.floor_state(self.now).2
        } else if G {
            -self.g
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn advance(&mut self, i: usize) {
        let (x, z, vx, vz) = self.at(i, self.now);
        let d = &mut self.d[i];
        d.x = x;
        d.z = z;
        d.vx = vx;
        d.vz = vz;
        d.t = self.now;
    }

    /// Minimum-image separation (periodic in x; in z too for a periodic box).
    #[inline(always)]
    fn min_image(&self, mut dx: f64, mut dz: f64) -> (f64, f64) {
        if dx > 0.5 * self.lx {
            dx -= self.lx;
        } else if dx < -0.5 * self.lx {
            dx += self.lx;
        }
        if W == W_PERIODIC {
            if dz > 0.5 * self.lz {
                dz -= self.lz;
            } else if dz < -0.5 * self.lz {
                dz += self.lz;
            }
        }
        (dx, dz)
    }

    // ---- prediction ----
    /// Offer the collision of disk i (already at `now`) with disk j to `best`.
    #[inline(always)]
    fn offer(&self, i: usize, di: &Disk, j: u32, best: &mut Earliest) {
        let ju = j as usize;
        debug_assert!(ju < self.n);
        // SAFETY: cell lists only ever hold disk indices < n.
        let dj = unsafe { self.d.get_unchecked(ju) };
        let (xj, zj, vxj, vzj) = self.state(dj, self.now);
        let (dx, dz) = self.min_image(xj - di.x, zj - di.z);
        let s2 = self.sig2_of(di.sp, dj.sp);
        if REST && (di.resting || dj.resting) {
            let q = 0.5 * (self.acc_of(ju) - self.acc_of(i));
            let horizon = if W == W_BIPARABOLIC {
                self.next_phase - self.now
            } else {
                NEVER
            };
            let t = roots::pair_time_accel(dx, dz, vxj - di.vx, vzj - di.vz, q, s2, horizon);
            best.offer_time(t, j);
        } else {
            best.offer_pair(dx, dz, vxj - di.vx, vzj - di.vz, s2, j);
        }
    }

    /// Earliest collision of disk i (already at `now`) with the disks in `cells`, or
    /// `seed` if that is earlier.
    #[inline(always)]
    fn scan_cells<const M: usize>(&self, i: usize, cells: &[u32; M], seed: Earliest) -> Earliest {
        const { assert!(M <= 9) };
        let di = self.d[i];
        let mut best = seed;
        if self.slots.is_empty() {
            // Large grids: the lists' first members are loaded (prefetched) together
            // before any is solved, so their cache misses overlap instead of queueing
            // behind each other's arithmetic.
            for &h in &self.heads_prefetched(cells) {
                self.walk_list(i, &di, h, &mut best);
            }
            return best;
        }
        // Gather the slots of every cell holding at most CAP disks, then solve them in
        // one loop; fuller cells are walked as lists. Disk i itself may be among the
        // gathered and is harmless: at zero separation and relative velocity b = 0, so
        // the pair "recedes" and never collides.
        let mut buf = [0u32; 9 * CAP];
        let mut w = 0;
        let mut full = 0u32;
        for (k, &c) in cells.iter().enumerate() {
            debug_assert!((c as usize) < self.slots.len());
            // SAFETY: cells come from `stencil`, always < nx·nz = slots.len(); w ≤
            // CAP·(cells done) ≤ CAP·(M − 1), so the copy fits.
            unsafe {
                let sl = self.slots.get_unchecked(c as usize);
                buf.get_unchecked_mut(w..w + CAP).copy_from_slice(&sl.slot);
                let small = sl.count as usize <= CAP;
                w += if small { sl.count as usize } else { 0 };
                full |= (!small as u32) << k;
            }
        }
        for &j in &buf[..w] {
            self.offer(i, &di, j, &mut best);
        }
        while full != 0 {
            let k = full.trailing_zeros() as usize;
            full &= full - 1;
            self.scan_list(i, &di, cells[k], &mut best);
        }
        best
    }

    /// The list heads of `cells`, with the first member of each prefetched.
    #[inline(always)]
    fn heads_prefetched<const M: usize>(&self, cells: &[u32; M]) -> [u32; M] {
        let mut heads = [NONE; M];
        for (h, &c) in heads.iter_mut().zip(cells) {
            debug_assert!((c as usize) < self.head.len());
            // SAFETY: cells come from `stencil`, always < nx·nz = head.len().
            *h = unsafe { *self.head.get_unchecked(c as usize) };
            prefetch(self.d.as_ptr().wrapping_add(*h as usize));
        }
        heads
    }

    /// Offer every disk of cell c's list but i.
    #[inline(always)]
    fn scan_list(&self, i: usize, di: &Disk, c: u32, best: &mut Earliest) {
        debug_assert!((c as usize) < self.head.len());
        // SAFETY: cells come from `stencil`, always < nx·nz = head.len().
        let j = unsafe { *self.head.get_unchecked(c as usize) };
        self.walk_list(i, di, j, best);
    }

    /// Offer every disk of the list that starts at j but i.
    #[inline(always)]
    fn walk_list(&self, i: usize, di: &Disk, mut j: u32, best: &mut Earliest) {
        while j != NONE {
            if j as usize != i {
                self.offer(i, di, j, best);
            }
            // SAFETY: cell lists only ever hold disk indices < n.
            j = unsafe { self.d.get_unchecked(j as usize) }.next;
        }
    }

    /// Row offsets (hashed row × nx) and columns of the 3×3 block around disk i's cell,
    /// for Δrow, Δcol = −1, 0, 1. Neighbours differ by one, so a compare replaces the
    /// two `rem_euclid` divisions per cell (they cost ~10% of a fig1b run).
    #[inline(always)]
    fn stencil(&self, i: usize) -> ([u32; 3], [u32; 3]) {
        let (cell, col) = (self.d[i].cell, self.d[i].col);
        let nx = self.nx as u32;
        let last_row = (self.nz as u32 - 1) * nx;
        let base = cell - col;
        let down = if base == 0 { last_row } else { base - nx };
        let up = if base == last_row { 0 } else { base + nx };
        let left = if col == 0 { nx - 1 } else { col - 1 };
        let right = if col + 1 == nx { 0 } else { col + 1 };
        ([down, base, up], [left, col, right])
    }

    /// The nine cells of disk i's 3×3 block.
    #[inline(always)]
    fn block(&self, i: usize) -> [u32; 9] {
        let (rows, cols) = self.stencil(i);
        let mut cells = [0u32; 9];
        for (k, r) in rows.iter().enumerate() {
            for (l, c) in cols.iter().enumerate() {
                cells[3 * k + l] = r + c;
            }
        }
        cells
    }

    fn predict_pairs_all(&self, i: usize) -> Earliest {
        self.scan_cells(i, &self.block(i), Earliest::never())
    }

    /// Earliest non-pair event of disk i (at `now`): cell crossing, floor, ceiling.
    fn predict_other(&self, i: usize) -> (f64, u8) {
        let d = self.d[i];
        // Crossing times are computed without branches: the signs of vx and vz are data
        // the branch predictor cannot learn (vx == 0: never crosses in x).
        let right = d.vx > 0.0;
        let edge = (d.col + right as u32) as f64 * self.hx;
        let tx = ((edge - d.x) / d.vx).max(0.0);
        let mut best = (
            if d.vx == 0.0 { NEVER } else { tx },
            if right { K_XP } else { K_XM },
        );
        if REST && d.resting {
            return best; // rides the floor: stays in row 0, no floor event
        }
        let zlo = if W == W_PERIODIC {
            d.row as f64 * self.hz
        } else {
            self.z0 + d.row as f64 * self.hz
        };
        let zhi = zlo + self.hz;
        let bottom = W != W_PERIODIC && d.row == 0;
        if G {
            // Up: first root of z + vz t − g t²/2 = zhi, if the disk gets there (then it
            // comes before any down crossing); else down: the later root of the same at
            // zlo (always exists). Both are computed, one is kept. Both in the stable form
            // (Numerical Recipes §5.6): the up root as 2·gap/(vz + √D), which adds numbers
            // of one sign for vz > 0 (the only case kept) and never divides by g, the
            // down root by `roots::fall_time` (the textbook (vz + √D)/g cancelled there).
            let gap = zhi - d.z;
            let disc_up = d.vz * d.vz - 2.0 * self.g * gap;
            let t_up = if gap <= 0.0 {
                0.0
            } else {
                2.0 * gap / (d.vz + disc_up.sqrt())
            };
            // `&`/`|`, not `&&`/`||`: no short-circuit branches.
            let up = (d.vz > 0.0) & ((gap <= 0.0) | (disc_up >= 0.0));
            let t_dn = if bottom {
                NEVER
            } else {
                roots::fall_time(d.z - zlo, d.vz, self.g)
            };
            let tz = if up { t_up } else { t_dn };
            best = min_ev(best, (tz, if up { K_ZP } else { K_ZM }));
        } else if d.vz > 0.0 {
            best = min_ev(best, (((zhi - d.z) / d.vz).max(0.0), K_ZP));
        } else if d.vz < 0.0 && !bottom {
            best = min_ev(best, (((zlo - d.z) / d.vz).max(0.0), K_ZM));
        }
        if bottom {
            let r = self.rad_of(d.sp);
            match W {
                W_STATIC => {
                    best = min_ev(
                        best,
                        (roots::gap_time(d.z - r, d.vz, 0.5 * self.g), K_FLOOR),
                    );
                }
                W_BIPARABOLIC => {
                    let (y, u, a) = self.floor_state(self.now);
                    let t = roots::gap_time(d.z - r - y, d.vz - u, 0.5 * (self.g + a));
                    if self.now + t < self.next_phase {
                        best = min_ev(best, (t, K_FLOOR));
                    }
                }
                W_SINE => {
                    let (t, recheck) = roots::sine_floor_time(
                        d.z,
                        d.vz,
                        self.g,
                        r,
                        self.floor.amplitude,
                        self.floor.omega,
                        self.now,
                        best.0,
                    );
                    best = min_ev(best, (t, if recheck { K_RECHECK } else { K_FLOOR }));
                }
                _ => {}
            }
        }
        if self.ceiling.is_finite() && zhi + self.rad_of(d.sp) >= self.ceiling {
            let r = self.rad_of(d.sp);
            let t = roots::gap_time(self.ceiling - r - d.z, -d.vz, -0.5 * self.g);
            best = min_ev(best, (t, K_CEIL));
        }
        best
    }

    /// Floor event of disk i in the current half period only (used at a phase switch).
    fn predict_floor_only(&self, i: usize) -> f64 {
        let (_, z, _, vz) = self.at(i, self.now);
        let r = self.rad_of(self.d[i].sp);
        let (y, u, a) = self.floor_state(self.now);
        let t = roots::gap_time(z - r - y, vz - u, 0.5 * (self.g + a));
        if self.now + t < self.next_phase {
            self.now + t
        } else {
            NEVER
        }
    }

    #[inline]
    fn push(&mut self, i: usize) {
        let e = self.ev[i];
        self.q.set(i, e.tp.min(e.to));
    }

    fn predict_full(&mut self, i: usize) {
        let best = self.predict_pairs_all(i);
        let other = self.predict_other(i);
        self.schedule(i, best, other);
    }

    /// Record disk i's next pair event and next other event (times from now) and queue
    /// their minimum.
    #[inline(always)]
    fn schedule(&mut self, i: usize, pair: Earliest, (to, kind): (f64, u8)) {
        let (now, j) = (self.now, pair.who);
        self.ev[i] = Ev {
            tp: now + pair.time(),
            to: now + to,
            partner: j,
            pctr: if j != NONE { self.d[j as usize].ctr } else { 0 },
            kind,
        };
        self.push(i);
    }

    fn update_sys(&mut self) {
        let t = self.next_phase.min(self.next_sample).min(self.t_end);
        self.q.set(self.n, t);
    }

    // ---- event processing ----
    /// Process one event. Returns false when the end event fired.
    #[inline]
    fn step(&mut self) -> Result<bool, EngineError> {
        let (i, t) = self.q.min();
        if t.is_nan() || t < self.now {
            return Err(EngineError::Stalled(format!(
                "event time {t} before now {} (disk {i})",
                self.now
            )));
        }
        self.now = t;
        if i == self.n {
            return self.system_event();
        }
        self.q.prefetch(i);
        let e = self.ev[i];
        if self.opts.strict {
            let kind = if e.tp <= e.to { 100 } else { e.kind };
            self.trace.push_back((t, i as u32, e.partner, kind));
            if self.trace.len() > 4000 {
                self.trace.pop_front();
            }
        }
        if e.tp <= e.to {
            let j = e.partner as usize;
            if self.d[j].ctr != e.pctr {
                self.stats.events.stale += 1;
                self.advance(i);
                self.predict_full(i);
            } else {
                self.collide(i, j);
            }
        } else {
            self.advance(i);
            match e.kind {
                K_XM | K_XP | K_ZM | K_ZP => self.cross(i, e.kind),
                K_FLOOR => self.floor_hit(i),
                K_CEIL => self.ceiling_hit(i),
                K_RECHECK => {
                    self.stats.events.recheck += 1;
                    self.predict_full(i);
                }
                _ => {
                    return Err(EngineError::Stalled(format!(
                        "disk {i} popped with no event"
                    )));
                }
            }
        }
        if self.opts.check_every > 0
            && self
                .stats
                .events
                .total()
                .is_multiple_of(self.opts.check_every)
        {
            self.check()?;
        }
        Ok(true)
    }

    /// Count one event; every [`POLL_EVERY`] events, [`Sim::poll`].
    #[inline(always)]
    fn tick(&mut self) -> Result<(), EngineError> {
        self.poll_left -= 1;
        if self.poll_left == 0 {
            self.poll()?;
        }
        Ok(())
    }

    /// Inside the event loop, so that a run that spins (inelastic collapse, a sample
    /// interval below the clock's resolution) still stops: on a SIGINT/SIGTERM
    /// ([`crate::interrupt`]) with `Interrupted`, and on a clock that no longer advances
    /// with `Stalled`, naming the likely cause.
    #[cold]
    #[inline(never)]
    fn poll(&mut self) -> Result<(), EngineError> {
        self.poll_left = POLL_EVERY;
        if crate::interrupt::requested() {
            return Err(EngineError::Interrupted);
        }
        let (events, samples) = (self.stats.events.total(), self.stats.events.sample);
        let span = STALL_SPAN * self.tscale.max(self.now.abs());
        if self.now - self.stall_t > span {
            self.stall_t = self.now;
            self.stall_events = events;
            self.stall_samples = samples;
            self.stall_polls = 0;
            return if TC {
                self.rate_poll(events - samples)
            } else {
                Ok(())
            };
        }
        self.stall_polls += 1;
        if self.stall_polls < STALL_POLLS {
            return Ok(());
        }
        let stuck = events - self.stall_events;
        let cause = if 2 * (samples - self.stall_samples) >= stuck {
            format!(
                "the events are samples: run.interval = {:e} is too small for the clock to \
                 advance, raise it",
                self.sample_dt
            )
        } else if INEL && !TC {
            "likely inelastic collapse (infinitely many collisions in finite time): set \
             collapse.tc > 0, e.g. collapse.tc = 1e-4"
                .to_string()
        } else if INEL {
            format!(
                "likely inelastic collapse that collapse.tc = {:e} does not stop: raise it",
                self.tc
            )
        } else {
            "the events no longer advance the clock (please report this scene)".to_string()
        };
        let t = if (1e-3..1e9).contains(&self.now.abs()) {
            format!("{}", self.now)
        } else {
            format!("{:e}", self.now)
        };
        Err(EngineError::Stalled(format!(
            "simulated time stuck at t = {t} for {stuck} events (advanced by {:.1e}, less than \
             {span:.1e}); {cause}",
            self.now - self.stall_t
        )))
    }

    /// The event-rate bound ([`RateWindow`]) at a poll where the clock advanced; `events`
    /// leaves out the samples (a sample is one visit to every disk, not an event of one).
    #[cold]
    #[inline(never)]
    fn rate_poll(&mut self, events: u64) -> Result<(), EngineError> {
        let Some((rate, de)) = self.rate.push(self.now, events) else {
            return Ok(());
        };
        let asleep = if Self::STACK {
            format!(", {} of {} disks asleep", self.rest.count, self.n)
        } else {
            String::new()
        };
        Err(EngineError::Stalled(format!(
            "{rate:.2e} events per disk per time unit at t = {} (over the last {de} events{asleep}) \
             exceed collapse.max_events_per_tc / collapse.tc = {:e} / {:e} = {:.2e}: each disk has \
             {:.0} events within tc, so the TC model makes nearly every collision elastic — likely \
             a jammed or settled bed rattling elastically, which would run for hours; end the run \
             before the bed jams (run.warmup, run.sampling), lower collapse.tc, or raise \
             collapse.max_events_per_tc to pay for it",
            self.now,
            self.max_events_per_tc,
            self.tc,
            self.rate.bound,
            rate * self.tc,
        )))
    }

    fn collide(&mut self, i: usize, j: usize) {
        self.q.prefetch(j);
        self.advance(i);
        self.advance(j);
        let (si, sj) = (self.d[i].sp, self.d[j].sp);
        let (dx, dz) = self.min_image(self.d[j].x - self.d[i].x, self.d[j].z - self.d[i].z);
        let dist = (dx * dx + dz * dz).sqrt();
        let (nx, nz) = (dx / dist, dz / dist);
        let un = (self.d[j].vx - self.d[i].vx) * nx + (self.d[j].vz - self.d[i].vz) * nz;
        let mut alpha = self.alpha_of(si, sj);
        let (mi, mj) = (self.mass_of(si), self.mass_of(sj));
        if TC {
            // The energy this collision dissipates at its own restitution, to measure
            // how much of the dissipation TC's elastic collisions keep (a model error).
            let loss = 0.5 * mi * mj / (mi + mj) * (1.0 - alpha * alpha) * un * un;
            self.stats.tc_dissipation += loss;
            if self.now - self.last[i] < self.tc || self.now - self.last[j] < self.tc {
                if alpha < 1.0 {
                    self.stats.tc_elastic += 1;
                    self.stats.tc_kept += loss;
                }
                alpha = 1.0;
            }
            self.last[i] = self.now;
            self.last[j] = self.now;
        }
        let (ki, kj) = if REST && (self.d[i].resting || self.d[j].resting) {
            if Self::STACK && self.d[i].asleep != self.d[j].asleep {
                let (a, s, sign) = if self.d[j].asleep {
                    (i, j, 1.0)
                } else {
                    (j, i, -1.0)
                };
                if -un <= self.wake_speed {
                    self.bounce_off_sleeper(a, s, sign * nx, sign * nz, -un, alpha);
                    return;
                }
                self.wake(s);
            }
            // A disk pressed onto a resting one meets it at ever smaller normal speeds
            // (the relative acceleration closes the gap): see [`part`].
            let vt = (self.d[j].vx - self.d[i].vx) * -nz + (self.d[j].vz - self.d[i].vz) * nx;
            let (sep, vt2) = part(un, vt, alpha, alpha * self.wake_speed, self.wmin(i, j));
            // Change of the relative velocity, shared by the masses (momentum kept).
            let (dn, dt) = (sep - un, vt2 - vt);
            let (dvx, dvz) = (dn * nx - dt * nz, dn * nz + dt * nx);
            let (fi, fj) = (mj / (mi + mj), mi / (mi + mj));
            self.d[i].vx -= fi * dvx;
            self.d[i].vz -= fi * dvz;
            self.d[j].vx += fj * dvx;
            self.d[j].vz += fj * dvz;
            self.virial += self.sig_of(si, sj) * mi * fi * dvx.hypot(dvz);
            (0.0, 0.0)
        } else {
            pair_impulse(mi, mj, alpha, un)
        };
        self.d[i].vx += ki * nx;
        self.d[i].vz += ki * nz;
        self.d[j].vx += kj * nx;
        self.d[j].vz += kj * nz;
        self.virial += self.sig_of(si, sj) * (ki * mi).abs();
        if REST {
            self.d[i].resting = false;
            self.d[j].resting = false;
        }
        self.d[i].ctr = self.d[i].ctr.wrapping_add(1);
        self.d[j].ctr = self.d[j].ctr.wrapping_add(1);
        self.stats.events.pair += 1;
        // Large grids (lists, no slots): start loading j's neighbours before i's scan.
        let large = self.slots.is_empty();
        if large {
            self.heads_prefetched(&self.block(j));
        }
        self.predict_full(i);
        if large {
            // Withdraw j's void event, so the root shows the next event while j's
            // neighbours are scanned, and start loading that event's records (the first
            // load of an event otherwise waits a full cache miss).
            self.q.set(j, NEVER);
            let (k, _) = self.q.min();
            if k < self.n {
                prefetch(self.ev.as_ptr().wrapping_add(k));
                prefetch(self.d.as_ptr().wrapping_add(k));
            }
        }
        self.predict_full(j);
    }

    fn floor_hit(&mut self, i: usize) {
        let (y, u, a) = self.floor_state(self.now);
        let r = self.rad_of(self.d[i].sp);
        let w = self.d[i].vz - u;
        // Round-off may leave the disk a hair inside the floor: put it on the surface.
        if self.d[i].z < y + r {
            self.d[i].z = y + r;
        }
        let mut e = self.floor_e;
        if TC {
            let loss = 0.5 * self.mass_of(self.d[i].sp) * (1.0 - e * e) * w.min(0.0).powi(2);
            self.stats.tc_dissipation += loss;
            if self.now - self.last[i] < self.tc && e < 1.0 {
                self.stats.tc_elastic += 1;
                self.stats.tc_kept += loss;
                e = 1.0;
            }
            self.last[i] = self.now;
        }
        let mut wout = -e * w.min(0.0);
        let geff = self.g + a;
        if REST && geff > 0.0 && 2.0 * wout < geff * self.rest_time {
            // The remaining bounces take 2 w/(g_eff (1−e)) in all and rise less than
            // w²/(2 g_eff): end them now, on the floor.
            self.d[i].resting = true;
            self.d[i].z = y + r;
            self.d[i].vz = u;
            self.stats.events.rest += 1;
            if Self::STACK && self.d[i].vx.abs() <= self.wake_speed {
                self.sleep(i);
            }
        } else {
            // A grazing contact (w ≈ 0) would be predicted again at once: leave with at
            // least the speed that clears the round-off of the gap, sqrt(4 k ε |z|).
            let wmin = (2.0 * geff.abs() * 1e-14 * (1.0 + self.d[i].z.abs())).sqrt();
            wout = wout.max(w).max(wmin);
            self.d[i].vz = u + wout;
        }
        self.d[i].ctr = self.d[i].ctr.wrapping_add(1);
        self.stats.events.floor += 1;
        self.predict_full(i);
    }

    /// Round-off clearing separation speed of a contact between disks i and j (the
    /// floor's, with the larger height): sqrt(2 g · 10⁻¹⁴ (1 + |z|)).
    #[inline]
    fn wmin(&self, i: usize, j: usize) -> f64 {
        let z = self.d[i].z.abs().max(self.d[j].z.abs());
        (2.0 * self.g * 1e-14 * (1.0 + z)).sqrt()
    }

    // ---- stacked rest (static floor) ----
    //
    // The method is the "sleeping" of rigid-body engines (islands of bodies at rest are
    // frozen, and woken by a contact impulse above a threshold or when a body they rest
    // on moves; e.g. Box2D, Bullet, ODE's auto-disable), applied to event-driven hard
    // disks as the resting-contact treatments of granular EDMD do for the floor
    // (McNamara & Young's and Luding & McNamara's TC papers end a disk's bounce sequence
    // once its collisions come faster than a time scale; DynamO puts particles to
    // "sleep" below a velocity threshold). Here: a disk asleep has v = 0 and a frozen
    // position. A disk falls asleep when it leaves a contact slower than g·t_rest while
    // supported: on the floor, or by two asleep disks below its centre on either side
    // (a smooth disk under gravity is then in equilibrium, the two normal forces
    // balancing its weight). A moving disk that meets an asleep one at a normal speed
    // above g·t_rest wakes it, and with it every asleep disk it supported, recursively;
    // slower, it bounces off the asleep disk as off a fixed wall (inelastic: energy is
    // only removed). Exact to the order of m (g t_rest)² per disk, as the floor rest.
    // Only on a static floor; on a vibrating one the bed would move with the floor.

    /// Contact tolerance for supports: disks asleep in contact sit at σ up to round-off,
    /// and a disk bouncing in a pocket slower than g t_rest is within ~g t_rest² of its
    /// second support.
    #[inline]
    fn support_gap(&self, s: f64) -> f64 {
        1e-9 * s + 4.0 * self.g * self.rest_time * self.rest_time
    }

    /// Disk a (free or riding the floor, at `now`) met asleep disk s slower than the
    /// wake speed: s stays put, a rebounds with restitution alpha from the fixed s
    /// (normal n from a to s, approach speed vn = v_a·n), and falls asleep if it leaves
    /// slowly and is supported.
    fn bounce_off_sleeper(&mut self, a: usize, s: usize, nx: f64, nz: f64, vn: f64, alpha: f64) {
        let wmin = self.wmin(a, s);
        // As a pair (see `collide`), with s fixed: relative velocity −v_a.
        let vt = self.d[a].vx * -nz + self.d[a].vz * nx;
        let (out, vt2) = part(-vn, -vt, alpha, alpha * self.wake_speed, wmin);
        let (dn, dt) = (out + vn, vt2 + vt);
        self.d[a].vx -= dn * nx - dt * nz;
        self.d[a].vz -= dn * nz + dt * nx;
        let dv = dn.hypot(dt);
        let ma = self.mass_of(self.d[a].sp);
        self.virial += self.sig_of(self.d[a].sp, self.d[s].sp) * (ma * dv).abs();
        self.unwedge(a);
        let on_floor = self.d[a].resting;
        self.d[a].resting = false;
        self.d[a].ctr = self.d[a].ctr.wrapping_add(1);
        self.stats.events.pair += 1;
        let speed = self.d[a].vx.hypot(self.d[a].vz);
        if speed <= self.wake_speed.max(4.0 * wmin) && (on_floor || self.supported(a)) {
            self.sleep(a);
        }
        self.predict_full(a);
        // s's trajectory is unchanged (its counter too, so others' events with it hold),
        // but the popped event may have been its own.
        self.predict_full(s);
    }

    /// Disk a (at `now`, just bounced off an asleep disk) in contact with asleep disks
    /// it now approaches would meet them at once, again and again: a disk slid between
    /// two asleep neighbours on the floor, touching both, bounced from one to the other
    /// at the same instant 10⁷ times (TC makes such repeats elastic, and below it `wmin`
    /// keeps them going). The limit of those bounces is the velocity with no approaching
    /// component along any contact normal: project it out (Gauss–Seidel over the
    /// contacts, as a rigid-body solver does for resting contacts), v = 0 if that does
    /// not settle. Only energy is removed.
    fn unwedge(&mut self, a: usize) {
        let mut contacts = [(0.0f64, 0.0f64); 6];
        let mut nc = 0;
        self.for_each_asleep_near(a, |dx, dz, reach| {
            let r2 = dx * dx + dz * dz;
            if r2 <= reach * reach && nc < contacts.len() {
                let r = r2.sqrt();
                contacts[nc] = (dx / r, dz / r);
                nc += 1;
            }
        });
        let (mut vx, mut vz) = (self.d[a].vx, self.d[a].vz);
        let approaching = |vx: f64, vz: f64| {
            contacts[..nc]
                .iter()
                .find(|&&(nx, nz)| vx * nx + vz * nz > 0.0)
                .copied()
        };
        if approaching(vx, vz).is_none() {
            return;
        }
        for _ in 0..8 {
            match approaching(vx, vz) {
                Some((nx, nz)) => {
                    let u = vx * nx + vz * nz;
                    vx -= u * nx;
                    vz -= u * nz;
                }
                None => break,
            }
        }
        if approaching(vx, vz).is_some() {
            (vx, vz) = (0.0, 0.0);
        }
        self.d[a].vx = vx;
        self.d[a].vz = vz;
        self.rest.unwedged += 1;
    }

    /// Whether disk a (at `now`) has asleep supports below its centre on both sides.
    fn supported(&self, a: usize) -> bool {
        let (mut left, mut right) = (false, false);
        self.for_each_asleep_near(a, |dx, dz, reach| {
            if dz < 0.0 && dx * dx + dz * dz <= reach * reach {
                left |= dx < 0.0;
                right |= dx > 0.0;
            }
        });
        left && right
    }

    /// `f(dx, dz, reach)` for every asleep disk in a's 3×3 cell block: its minimum-image
    /// separation from a and the distance within which it supports or wedges a.
    fn for_each_asleep_near(&self, a: usize, mut f: impl FnMut(f64, f64, f64)) {
        let (xa, za, sa) = (self.d[a].x, self.d[a].z, self.d[a].sp);
        for c in self.block(a) {
            let mut k = self.head[c as usize];
            while k != NONE {
                let ku = k as usize;
                let dk = &self.d[ku];
                k = dk.next;
                if ku == a || !dk.asleep {
                    continue;
                }
                let (dx, dz) = self.min_image(dk.x - xa, dk.z - za);
                let s = self.sig_of(sa, dk.sp);
                f(dx, dz, s + self.support_gap(s));
            }
        }
    }

    /// Put disk a (at `now`, supported) to sleep: v = 0, position frozen.
    fn sleep(&mut self, a: usize) {
        let d = &mut self.d[a];
        d.vx = 0.0;
        d.vz = 0.0;
        d.resting = true;
        d.asleep = true;
        self.rest.count += 1;
        self.rest.sleeps += 1;
        if self.rest.count == self.n as u64 && self.rest.first_all_rest_time.is_none() {
            self.rest.first_all_rest_time = Some(self.now);
        }
    }

    /// Wake asleep disk s and, recursively, every asleep disk resting on a woken one
    /// (in contact and above its centre). All but s are re-predicted here (s by the
    /// caller); each woken disk is free at v = 0 and meets its remaining supports at
    /// once, falling asleep again if they still hold it.
    fn wake(&mut self, s: usize) {
        let mut stack = vec![s];
        let mut woken = Vec::new();
        while let Some(k) = stack.pop() {
            if !self.d[k].asleep {
                continue;
            }
            self.advance(k);
            self.d[k].asleep = false;
            self.d[k].resting = false;
            self.d[k].ctr = self.d[k].ctr.wrapping_add(1);
            self.rest.count -= 1;
            self.rest.wakes += 1;
            woken.push(k);
            let (xk, zk, sk) = (self.d[k].x, self.d[k].z, self.d[k].sp);
            for c in self.block(k) {
                let mut q = self.head[c as usize];
                while q != NONE {
                    let qu = q as usize;
                    let dq = &self.d[qu];
                    q = dq.next;
                    if !dq.asleep {
                        continue;
                    }
                    let (dx, dz) = self.min_image(dq.x - xk, dq.z - zk);
                    let sg = self.sig_of(sk, dq.sp);
                    let reach = sg + self.support_gap(sg);
                    if dz > 0.0 && dx * dx + dz * dz <= reach * reach {
                        stack.push(qu);
                    }
                }
            }
        }
        for k in woken {
            if k != s {
                self.predict_full(k);
            }
        }
    }

    fn ceiling_hit(&mut self, i: usize) {
        let r = self.rad_of(self.d[i].sp);
        if self.d[i].z > self.ceiling - r {
            self.d[i].z = self.ceiling - r;
        }
        if self.d[i].vz > 0.0 {
            self.d[i].vz = -self.d[i].vz;
        }
        self.d[i].ctr = self.d[i].ctr.wrapping_add(1);
        self.stats.events.ceiling += 1;
        self.predict_full(i);
    }

    fn cross(&mut self, i: usize, kind: u8) {
        self.stats.events.cell += 1;
        let (mut row, mut col) = (self.d[i].row, self.d[i].col);
        let (dr, dc) = match kind {
            K_XM => (0, -1),
            K_XP => (0, 1),
            K_ZM => (-1, 0),
            _ => (1, 0),
        };
        if dc != 0 {
            let c = col as i32 + dc;
            if c < 0 {
                col = self.nx as u32 - 1;
                self.d[i].x += self.lx;
            } else if c as usize >= self.nx {
                col = 0;
                self.d[i].x -= self.lx;
            } else {
                col = c as u32;
            }
        } else {
            row += dr;
            if W == W_PERIODIC {
                if row < 0 {
                    row = self.nz as i32 - 1;
                    self.d[i].z += self.lz;
                } else if row as usize >= self.nz {
                    row = 0;
                    self.d[i].z -= self.lz;
                }
            }
        }
        self.unlink(i);
        let c = self.cell_of(row, col);
        self.d[i].row = row;
        self.d[i].col = col;
        self.d[i].cell = c;
        self.link(i, c);
        // The trajectory is unchanged: keep a still-valid pair event and scan only the
        // three cells that just became neighbours.
        let e = self.ev[i];
        let valid = e.partner != NONE && self.d[e.partner as usize].ctr == e.pctr;
        let (to, k) = self.predict_other(i);
        let best = if valid || e.partner == NONE {
            let seed = if valid {
                Earliest::at(e.tp - self.now, e.partner)
            } else {
                Earliest::never()
            };
            let (rows, cols) = self.stencil(i);
            let mut cells = [0u32; 3];
            for (s, c) in cells.iter_mut().enumerate() {
                *c = if dc != 0 {
                    rows[s] + cols[(dc + 1) as usize]
                } else {
                    rows[(dr + 1) as usize] + cols[s]
                };
            }
            self.scan_cells(i, &cells, seed)
        } else {
            self.predict_pairs_all(i)
        };
        self.schedule(i, best, (to, k));
    }

    fn system_event(&mut self) -> Result<bool, EngineError> {
        let t = self.now;
        if W == W_BIPARABOLIC && t == self.next_phase {
            self.phase_switch();
            self.update_sys();
            return Ok(true);
        }
        if t == self.next_sample && self.samples_left > 0 {
            self.sample();
            self.samples_left -= 1;
            self.next_sample = if self.samples_left > 0 {
                self.next_sample + self.sample_dt
            } else {
                NEVER
            };
            self.update_sys();
            return Ok(true);
        }
        if t == self.t_end {
            self.t_end = NEVER;
            self.update_sys();
            return Ok(false);
        }
        self.update_sys();
        Ok(true)
    }

    fn phase_switch(&mut self) {
        self.stats.events.phase += 1;
        self.phase_k += 1;
        self.next_phase = (self.phase_k + 1) as f64 * 0.5 * self.floor.period;
        let (_, _, a) = self.floor_state(self.now);
        let can_rest = self.g + a > 0.0;
        // Only disks in the bottom row can meet the floor before crossing into it.
        for col in 0..self.nx {
            let c = self.cell_of(0, col as u32);
            let mut j = self.head[c as usize];
            while j != NONE {
                let i = j as usize;
                j = self.d[i].next;
                if self.d[i].row != 0 {
                    continue;
                }
                if REST && self.d[i].resting {
                    // Acceleration changes: partners' predictions are void either way.
                    self.advance(i);
                    if !can_rest {
                        self.d[i].resting = false;
                        self.stats.events.detach += 1;
                    }
                    self.d[i].ctr = self.d[i].ctr.wrapping_add(1);
                    self.predict_full(i);
                    continue;
                }
                let tf = self.predict_floor_only(i);
                if tf < self.ev[i].to {
                    self.ev[i].to = tf;
                    self.ev[i].kind = K_FLOOR;
                    self.push(i);
                }
            }
        }
    }

    fn sample(&mut self) {
        self.stats.events.sample += 1;
        self.fill_frame();
        #[cfg(test)]
        self.compare_frame_with_reference();
        // The overlap scan cost a fourth of a fig1b run's sampling (1.6 of 7.7 G
        // instructions): every OVERLAP_EVERY-th sample, the first included, is enough
        // for `max_overlap` as a health figure; `--check N` is the strict test.
        if self.stats.samples % OVERLAP_EVERY == 0 {
            self.stats.max_overlap = self.stats.max_overlap.max(self.max_overlap());
            self.stats.overlap_checks += 1;
        }
        self.stats.samples += 1;
    }

    /// The frame at `now`, written in place: the arrays keep their length (set once),
    /// the species once (a disk never changes species), and the floor's state for the
    /// disks riding it once per frame (`state` recomputed it per disk: the same call at
    /// the same t, so the same bits). 0.185 G of a fig1b run's 8.15 G instructions went
    /// to the former push-per-value loop.
    fn fill_frame(&mut self) {
        let t = self.now;
        let n = self.n;
        let mut f = std::mem::take(&mut self.frame);
        f.t = t;
        if f.species.len() != n {
            f.species.clear();
            f.species.extend(self.d[..n].iter().map(|d| d.sp));
            for v in [&mut f.x, &mut f.z, &mut f.vx, &mut f.vz] {
                v.clear();
                v.resize(n, 0.0);
            }
        }
        let fl = if REST && W != W_STATIC && W != W_PERIODIC {
            let (y, v, _) = self.floor_state(t);
            (y, v)
        } else {
            (0.0, 0.0)
        };
        let (lx, lz) = (self.lx, self.lz);
        // Parabolic flight, no resting disks, open top: four disks at a time.
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        let done = if G && !REST && W != W_PERIODIC {
            self.fill_flight_avx2(&mut f)
        } else {
            0
        };
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        let done = 0;
        for ((((d, x), z), vx), vz) in self.d[done..n]
            .iter()
            .zip(&mut f.x[done..])
            .zip(&mut f.z[done..])
            .zip(&mut f.vx[done..])
            .zip(&mut f.vz[done..])
        {
            let (px, pz, ux, uz) = self.state_with(d, t, || fl);
            *x = wrap(px, lx);
            *z = if W == W_PERIODIC { wrap(pz, lz) } else { pz };
            *vx = ux;
            *vz = uz;
        }
        self.frame = f;
    }

    /// `fill_frame`'s loop for free parabolic flight in an open box, four disks per
    /// step in AVX2 lanes: the four 64-byte disk records' (x, z, vx, vz) loaded and
    /// transposed, then [`Sim::state_with`]'s own operations in its order (x + vx τ,
    /// z + (vz − (g/2) τ) τ, vz − g τ; no fused multiply-add), so every value is the
    /// scalar loop's to the bit; an x outside [0, lx) goes through [`wrap`] after the
    /// store. The fill of a fig1b run (100 + 2 000 units) took 63 M instructions in the
    /// scalar loop, 27 M so. Returns how many disks it did (a multiple of four).
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    fn fill_flight_avx2(&self, f: &mut Frame) -> usize {
        use std::arch::x86_64::*;
        debug_assert!(G && !REST && W != W_PERIODIC);
        let n4 = self
            .n
            .min(f.x.len())
            .min(f.z.len())
            .min(f.vx.len())
            .min(f.vz.len())
            / 4
            * 4;
        let (t, lx) = (self.now, self.lx);
        let d = &self.d[..n4];
        let (fx, fz, fvx, fvz) = (
            &mut f.x[..n4],
            &mut f.z[..n4],
            &mut f.vx[..n4],
            &mut f.vz[..n4],
        );
        // SAFETY: AVX2 is enabled for the whole build (the cfg above); loads read disks
        // k .. k + 4 ≤ n4 ≤ d.len() (x, z, vx, vz are the first four f64 of the repr(C)
        // record, read through a pointer to the whole record), stores write k .. k + 4
        // ≤ n4 of slices that long.
        unsafe {
            let vt = _mm256_set1_pd(t);
            let vg = _mm256_set1_pd(self.g);
            let vhg = _mm256_set1_pd(0.5 * self.g);
            let (zero, vlx) = (_mm256_setzero_pd(), _mm256_set1_pd(lx));
            let mut k = 0;
            while k < n4 {
                let p = d.as_ptr().add(k);
                let r0 = _mm256_loadu_pd(p as *const f64);
                let r1 = _mm256_loadu_pd(p.add(1) as *const f64);
                let r2 = _mm256_loadu_pd(p.add(2) as *const f64);
                let r3 = _mm256_loadu_pd(p.add(3) as *const f64);
                let (a0, a1) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
                let (a2, a3) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
                let x = _mm256_permute2f128_pd::<0x20>(a0, a2);
                let vx = _mm256_permute2f128_pd::<0x31>(a0, a2);
                let z = _mm256_permute2f128_pd::<0x20>(a1, a3);
                let vz = _mm256_permute2f128_pd::<0x31>(a1, a3);
                let t0 = _mm256_set_pd((*p.add(3)).t, (*p.add(2)).t, (*p.add(1)).t, (*p).t);
                let tau = _mm256_sub_pd(vt, t0);
                let px = _mm256_add_pd(x, _mm256_mul_pd(vx, tau));
                let pz = _mm256_add_pd(
                    z,
                    _mm256_mul_pd(_mm256_sub_pd(vz, _mm256_mul_pd(vhg, tau)), tau),
                );
                let uz = _mm256_sub_pd(vz, _mm256_mul_pd(vg, tau));
                _mm256_storeu_pd(fx.as_mut_ptr().add(k), px);
                _mm256_storeu_pd(fz.as_mut_ptr().add(k), pz);
                _mm256_storeu_pd(fvx.as_mut_ptr().add(k), vx);
                _mm256_storeu_pd(fvz.as_mut_ptr().add(k), uz);
                let inside = _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GE_OQ>(px, zero),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(px, vlx),
                );
                if _mm256_movemask_pd(inside) != 0xF {
                    for x in &mut fx[k..k + 4] {
                        *x = wrap(*x, lx);
                    }
                }
                k += 4;
            }
        }
        n4
    }

    /// The frame as `fill_frame` wrote it before issue 19 (a push per value, the floor
    /// state per disk), compared bit for bit with `self.frame` when [`FRAME_CHECK`]
    /// is on (the bit-identity test of the sampling speed-ups), and the fast overlap
    /// scan with the plain one.
    #[cfg(test)]
    fn compare_frame_with_reference(&self) {
        if !FRAME_CHECK.with(|c| c.get().0) {
            return;
        }
        let t = self.now;
        let mut f = Frame {
            t,
            ..Frame::default()
        };
        for i in 0..self.n {
            let (x, z, vx, vz) = self.at(i, t);
            f.x.push(wrap(x, self.lx));
            f.z.push(if W == W_PERIODIC { wrap(z, self.lz) } else { z });
            f.vx.push(vx);
            f.vz.push(vz);
            f.species.push(self.d[i].sp);
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        let g = &self.frame;
        let same = self.max_overlap().to_bits() == self.worst_overlap().0.to_bits()
            && f.t.to_bits() == g.t.to_bits()
            && f.species == g.species
            && [(&f.x, &g.x), (&f.z, &g.z), (&f.vx, &g.vx), (&f.vz, &g.vz)]
                .iter()
                .all(|(a, b)| bits(a) == bits(b));
        FRAME_CHECK.with(|c| {
            let (on, n, bad) = c.get();
            c.set((on, n + 1, bad + u64::from(!same)));
        });
    }

    /// Largest overlap (relative to σ_ij) and penetration of the floor at `now`: the
    /// value of [`Sim::worst_overlap`] bit for bit, with half its pair visits (it is the
    /// sampling's health figure). Each pair is met once from one side: disk i's own cell
    /// from i on along the list, and the four cells after it in its 3×3 block (right;
    /// up-left, up, up-right). The block's nine cells are distinct (nx ≥ 5, nz ≥ 3), so
    /// of two neighbouring cells exactly one is after the other: the same pairs as
    /// `worst_overlap`'s "j > i in the block". A pair met from j has the separation
    /// x_i − x_j = −(x_j − x_i) exactly (rounding to nearest is symmetric, and so is the
    /// minimum image by compare), hence the same d² and overlap; the maximum of the same
    /// values is the same.
    fn max_overlap(&self) -> f64 {
        let n = self.n;
        if self.nx < 3 || self.nz < 3 {
            return self.worst_overlap().0;
        }
        let (pos, floor_y) = self.positions_now();
        let mut worst: f64 = 0.0;
        for (i, &(xi, zi)) in pos.iter().enumerate() {
            let (rows, cols) = self.stencil(i);
            let di = &self.d[i];
            let si = di.sp;
            let mut walk = |mut j: u32| {
                while j != NONE {
                    let ju = j as usize;
                    debug_assert!(ju < n);
                    // SAFETY: cell lists only ever hold disk indices < n = pos.len().
                    let ((xj, zj), dj) =
                        unsafe { (*pos.get_unchecked(ju), self.d.get_unchecked(ju)) };
                    let (dx, dz) = self.min_image(xj - xi, zj - zi);
                    let d2 = dx * dx + dz * dz;
                    if d2 < self.sig2_of(si, dj.sp) {
                        let s = self.sig_of(si, dj.sp);
                        let ov = (s - d2.sqrt()) / s;
                        if ov > worst {
                            worst = ov;
                        }
                    }
                    j = dj.next;
                }
            };
            walk(di.next);
            for c in [
                rows[1] + cols[2],
                rows[2] + cols[0],
                rows[2] + cols[1],
                rows[2] + cols[2],
            ] {
                walk(self.head[c as usize]);
            }
            if W != W_PERIODIC {
                let r = self.rad_of(si);
                let ov = (floor_y + r - zi) / (2.0 * r);
                if ov > worst {
                    worst = ov;
                }
            }
        }
        worst
    }

    /// Every disk's position at `now` and the floor's height (0 when periodic): what
    /// both overlap scans measure against.
    fn positions_now(&self) -> (Vec<(f64, f64)>, f64) {
        let pos = (0..self.n)
            .map(|i| {
                let (x, z, _, _) = self.at(i, self.now);
                (x, z)
            })
            .collect();
        let floor_y = if W != W_PERIODIC {
            self.floor_state(self.now).0
        } else {
            0.0
        };
        (pos, floor_y)
    }

    /// Worst overlap and a description of where it is. Runs at every sample, so it is
    /// kept cheap (it was a fifth of a fig1b run): positions computed once per disk, the
    /// 3×3 stencil and minimum image by compare, and a square root only for pairs closer
    /// than contact.
    fn worst_overlap(&self) -> (f64, String) {
        let (pos, floor_y) = self.positions_now();
        let mut worst: f64 = 0.0;
        // (i, j) of the worst pair, or (i, i) for disk i below the floor.
        let mut where_: Option<(usize, usize)> = None;
        for (i, &(xi, zi)) in pos.iter().enumerate() {
            let (rows, cols) = self.stencil(i);
            let si = self.d[i].sp;
            for r in rows {
                for c in cols {
                    let mut j = self.head[(r + c) as usize];
                    while j != NONE {
                        let ju = j as usize;
                        if ju > i {
                            let (xj, zj) = pos[ju];
                            let (dx, dz) = self.min_image(xj - xi, zj - zi);
                            let d2 = dx * dx + dz * dz;
                            let sj = self.d[ju].sp;
                            if d2 < self.sig2_of(si, sj) {
                                let s = self.sig_of(si, sj);
                                let ov = (s - d2.sqrt()) / s;
                                if ov > worst {
                                    worst = ov;
                                    where_ = Some((i, ju));
                                }
                            }
                        }
                        j = self.d[ju].next;
                    }
                }
            }
            if W != W_PERIODIC {
                let r = self.rad_of(si);
                let ov = (floor_y + r - zi) / (2.0 * r);
                if ov > worst {
                    worst = ov;
                    where_ = Some((i, i));
                }
            }
        }
        let what = match where_ {
            None => String::new(),
            Some((i, j)) if i == j => format!("disk {i} below the floor (z {})", pos[i].1),
            Some((i, j)) => format!(
                "disks {i} and {j} (resting {} {}, z {:.6} {:.6})",
                self.d[i].resting, self.d[j].resting, pos[i].1, pos[j].1
            ),
        };
        (worst, what)
    }

    /// The cell index is consistent: every disk is on the list of its cell, and the
    /// inline slots hold exactly the first min(count, CAP) members, each knowing its slot.
    fn check_cells(&self) -> Result<(), EngineError> {
        let bad = |m: String| Err(EngineError::Invariant(format!("cell index: {m}")));
        let mut seen = 0;
        for c in 0..self.head.len() {
            let mut members = Vec::new();
            let mut j = self.head[c];
            while j != NONE {
                if self.d[j as usize].cell as usize != c {
                    return bad(format!("disk {j} on the list of cell {c}"));
                }
                members.push(j);
                j = self.d[j as usize].next;
            }
            seen += members.len();
            if let Some(sl) = self.slots.get(c) {
                if sl.count as usize != members.len() {
                    return bad(format!("cell {c} counts {} of {}", sl.count, members.len()));
                }
                let inline = members.iter().filter(|&&j| self.d[j as usize].slot != OVER);
                if inline.count() != members.len().min(CAP) {
                    return bad(format!("cell {c} has the wrong number in its slots"));
                }
                for &j in &members {
                    let k = self.d[j as usize].slot;
                    if k != OVER && sl.slot[k as usize] != j {
                        return bad(format!("disk {j} is not in slot {k} of cell {c}"));
                    }
                }
            }
        }
        if seen != self.n {
            return bad(format!("{seen} disks on the lists of {}", self.n));
        }
        Ok(())
    }

    /// Full invariant check: finite values, no overlap beyond 1e-9 σ, none below the floor.
    pub fn check(&mut self) -> Result<f64, EngineError> {
        let mut vmax: f64 = 0.0;
        for i in 0..self.n {
            let (x, z, vx, vz) = self.at(i, self.now);
            if !(x.is_finite() && z.is_finite() && vx.is_finite() && vz.is_finite()) {
                return Err(EngineError::Invariant(format!(
                    "disk {i} has a non-finite state at t = {}",
                    self.now
                )));
            }
            vmax = vmax.max(vx.hypot(vz));
        }
        // Positions are x + v τ with τ a difference of clock values, so they move in steps
        // of v · ulp(t). An undriven inelastic system cools for ever: its collision
        // intervals grow geometrically, and an event-count-limited run reaches t ~ 1e160,
        // where those steps are a sizeable part of a diameter and the squared speeds in
        // the pair roots approach the underflow (found by the long property run as a
        // 0.87σ "overlap"). Say so, rather than report a confusing overlap.
        let quantum = vmax * self.now.abs() * f64::EPSILON;
        let smin = (0..self.ns)
            .map(|a| self.sig_of(a as u8, a as u8))
            .fold(f64::INFINITY, f64::min);
        // Speeds that small also square to within ~1e-100 of the underflow in the pair
        // roots (exactly zero is fine: a disk at rest is exact).
        if quantum > 1e-10 * smin || (vmax > 0.0 && vmax < 1e-100) {
            return Err(EngineError::Stalled(format!(
                "the clock has lost its precision: at t = {:.3e} positions move in steps of \
                 {:.1e} σ (fastest disk {vmax:.1e}); the system has cooled to rest without \
                 energy input — run it to a finite time, or drive it",
                self.now,
                quantum / smin
            )));
        }
        if self.opts.strict {
            self.check_cells()?;
        }
        let (mo, what) = self.worst_overlap();
        self.stats.max_overlap = self.stats.max_overlap.max(mo);
        if self.opts.strict && mo > 1e-9 {
            if std::env::var_os("NUTCRACKER_TRACE").is_some() {
                for (t, i, j, k) in &self.trace {
                    eprintln!("trace t={t:.12} i={i} j={} kind={k}", *j as i64);
                }
            }
            return Err(EngineError::Invariant(format!(
                "overlap {mo:.3e} σ ({what}) at t = {} after {} events",
                self.now,
                self.stats.events.total()
            )));
        }
        Ok(mo)
    }
}

/// The stall detector's time scale: the smallest diameter over the fastest of the
/// initial rms speed, the free-fall speed over that diameter and the floor's peak speed
/// (1 if nothing moves).
fn time_scale(scene: &Scene, init: &Frame) -> f64 {
    let n = init.len().max(1) as f64;
    let v2 = (0..init.len())
        .map(|i| init.vx[i] * init.vx[i] + init.vz[i] * init.vz[i])
        .sum::<f64>()
        / n;
    let smin = scene
        .species
        .iter()
        .map(|s| s.diameter)
        .fold(f64::INFINITY, f64::min);
    let floor_v = scene.floor.as_ref().map_or(0.0, |f| f.peak_speed());
    let v = v2.sqrt().max((scene.gravity * smin).sqrt()).max(floor_v);
    if v > 0.0 && v.is_finite() && smin.is_finite() {
        smin / v
    } else {
        1.0
    }
}

/// Relative normal and tangential speeds (u_n < 0 approaching) after a contact with a
/// resting disk: (separation, tangential). A disk pressed onto a resting one meets it
/// at ever smaller normal speeds (the relative acceleration closes the gap), and at zero
/// speed would be predicted again at once. So it leaves with at least `floor_sep`
/// (α g t_rest: the hops last at least ~α t_rest, as the floor's), the extra normal
/// energy taken from the tangential motion, never beyond what the pair had: energy is
/// never created (but for `wmin`, the speed that clears the round-off of the gap). The
/// former rule, separation α max(|u_n|, g t_rest), created up to m (g t_rest)² per
/// contact, which for rest_time = 30 heated a bed to speeds of 3·10⁴.
#[inline]
fn part(un: f64, vt: f64, alpha: f64, floor_sep: f64, wmin: f64) -> (f64, f64) {
    let want = (-alpha * un).max(floor_sep);
    let (un2, vt2) = (un * un, vt * vt);
    let (sep, vt_out) = if want * want <= un2 {
        (want, vt)
    } else if want * want - un2 <= vt2 {
        (
            want,
            vt.signum() * (vt2 - (want * want - un2)).max(0.0).sqrt(),
        )
    } else {
        ((un2 + vt2).sqrt(), 0.0)
    };
    (sep.max(wmin), vt_out)
}

#[inline(always)]
fn min_ev(a: (f64, u8), b: (f64, u8)) -> (f64, u8) {
    if b.0 < a.0 {
        b
    } else {
        a
    }
}

/// The object-safe face of every monomorphised `Sim`.
pub trait Simulation {
    /// Run until `t_end`, calling `on_sample` at every sample (scheduled by
    /// [`Simulation::schedule_samples`]).
    fn run_until(
        &mut self,
        t_end: f64,
        on_sample: &mut dyn FnMut(&Frame),
    ) -> Result<(), EngineError>;
    /// Process exactly `n` events (system events included).
    fn run_events(&mut self, n: u64) -> Result<(), EngineError>;
    fn schedule_samples(&mut self, first: f64, interval: f64, count: u64);
    fn time(&self) -> f64;
    fn frame(&mut self) -> Frame;
    fn stats(&self) -> RunStats;
    fn check(&mut self) -> Result<f64, EngineError>;
    /// Σ σ_ij |Δp| over all pair collisions so far (collisional virial).
    fn virial(&self) -> f64;
    /// Kinetic energy plus gravitational potential energy.
    fn energy(&self) -> (f64, f64);
    fn momentum(&self) -> (f64, f64);
    fn bytes(&self) -> usize;
    fn variant(&self) -> String;
    /// (`max_overlap`, `worst_overlap`'s value) with every disk flown to `t` without
    /// events (so disks overlap and sink into the floor): the bit-identity test of the
    /// fast overlap scan. The cell lists are those of now, the same for both scans.
    #[cfg(test)]
    fn overlap_scans_at(&mut self, t: f64) -> (f64, f64);
}

impl<
        const G: bool,
        const W: u8,
        const MIX: bool,
        const INEL: bool,
        const TC: bool,
        const REST: bool,
    > Simulation for Sim<G, W, MIX, INEL, TC, REST>
{
    fn run_until(
        &mut self,
        t_end: f64,
        on_sample: &mut dyn FnMut(&Frame),
    ) -> Result<(), EngineError> {
        self.t_end = t_end;
        self.update_sys();
        loop {
            let s0 = self.stats.samples;
            if !self.step()? {
                break;
            }
            if self.stats.samples != s0 {
                on_sample(&self.frame);
                self.poll_left = self.poll_left.saturating_sub(self.n as u32).max(1);
            }
            self.tick()?;
        }
        self.stats.sim_time = self.now;
        Ok(())
    }
    fn run_events(&mut self, n: u64) -> Result<(), EngineError> {
        for _ in 0..n {
            // Without samples or an end (run_until has both), a bed wholly asleep has
            // nothing left to happen: every event is at NEVER.
            if self.q.min().1 == NEVER {
                break;
            }
            self.step()?;
            self.tick()?;
        }
        self.stats.sim_time = self.now;
        Ok(())
    }
    fn schedule_samples(&mut self, first: f64, interval: f64, count: u64) {
        self.next_sample = if count > 0 { first } else { NEVER };
        self.sample_dt = interval;
        self.samples_left = count;
        self.update_sys();
    }
    fn time(&self) -> f64 {
        self.now
    }
    fn frame(&mut self) -> Frame {
        self.fill_frame();
        self.frame.clone()
    }
    #[cfg(test)]
    fn overlap_scans_at(&mut self, t: f64) -> (f64, f64) {
        let now = std::mem::replace(&mut self.now, t);
        let r = (self.max_overlap(), self.worst_overlap().0);
        self.now = now;
        r
    }
    fn stats(&self) -> RunStats {
        let mut s = self.stats.clone();
        if Self::STACK {
            s.resting = Some(self.rest.clone());
        }
        s.collisions = s.events.pair;
        s.sim_time = self.now;
        s
    }
    fn check(&mut self) -> Result<f64, EngineError> {
        Sim::check(self)
    }
    fn virial(&self) -> f64 {
        self.virial
    }
    fn energy(&self) -> (f64, f64) {
        let (mut k, mut u) = (0.0, 0.0);
        for i in 0..self.n {
            let (_, z, vx, vz) = self.at(i, self.now);
            let m = self.mass_of(self.d[i].sp);
            k += 0.5 * m * (vx * vx + vz * vz);
            u += m * self.g * z;
        }
        (k, u)
    }
    fn momentum(&self) -> (f64, f64) {
        let (mut px, mut pz) = (0.0, 0.0);
        for i in 0..self.n {
            let (_, _, vx, vz) = self.at(i, self.now);
            let m = self.mass_of(self.d[i].sp);
            px += m * vx;
            pz += m * vz;
        }
        (px, pz)
    }
    fn bytes(&self) -> usize {
        self.d.capacity() * std::mem::size_of::<Disk>()
            + self.ev.capacity() * std::mem::size_of::<Ev>()
            + self.q.bytes()
            + (self.prev.capacity() + self.head.capacity()) * 4
            + self.slots.capacity() * std::mem::size_of::<Slots>()
            + self.last.capacity() * 8
    }
    fn variant(&self) -> String {
        let w = ["periodic", "static", "sine", "biparabolic"][W as usize];
        format!(
            "gravity={G} floor={w} species={} sizes={} inelastic={INEL} tc={TC} rest={REST}",
            if MIX || !self.alpha_uniform {
                "many"
            } else {
                "one"
            },
            if MIX { "mixed" } else { "equal" }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Polls of 2^20 events each at `rate` events per disk per time unit, N disks.
    fn feed(
        w: &mut RateWindow,
        polls: usize,
        n: f64,
        rate: f64,
        t: &mut f64,
        e: &mut u64,
    ) -> Vec<Option<(f64, u64)>> {
        (0..polls)
            .map(|_| {
                *e += 1 << 20;
                *t += (1u64 << 20) as f64 / (n * rate);
                w.push(*t, *e)
            })
            .collect()
    }

    /// The bound fires on a rate above it once the window is full, never on a healthy
    /// rate (fig1a's 3 per disk per time unit against 10 / 10⁻⁴), nor on one poll's burst
    /// that the window averages below it, nor when the clock did not advance (the
    /// zero-advance detector's case).
    #[test]
    fn the_event_rate_bound_fires_on_a_high_rate_only() {
        let (n, bound) = (320.0, 10.0 / 1e-4);
        let (mut t, mut e) = (0.0, 0);
        let mut w = RateWindow::new(320, bound);
        assert!(feed(&mut w, 1000, n, 3.2, &mut t, &mut e)
            .iter()
            .all(Option::is_none));
        // Just below the bound, for as long as it lasts.
        assert!(feed(&mut w, 100, n, 0.99 * bound, &mut t, &mut e)
            .iter()
            .all(Option::is_none));
        // One poll at 5× the bound among healthy ones: the window's mean stays below.
        let mut w = RateWindow::new(320, bound);
        feed(&mut w, 20, n, 1e3, &mut t, &mut e);
        assert!(feed(&mut w, 1, n, 5.0 * bound, &mut t, &mut e)[0].is_none());
        assert!(feed(&mut w, 20, n, 1e3, &mut t, &mut e)
            .iter()
            .all(Option::is_none));
        // A sustained rate of 10× the bound: fires once the window holds only it, with
        // that rate and the window's events.
        let got = feed(&mut w, RATE_POLLS, n, 10.0 * bound, &mut t, &mut e);
        assert!(got[..RATE_POLLS - 1].iter().all(Option::is_none), "{got:?}");
        let (rate, de) = got[RATE_POLLS - 1].expect("fires at a full window of the high rate");
        assert!((rate / (10.0 * bound) - 1.0).abs() < 1e-6, "{rate}");
        assert_eq!(de, (RATE_POLLS as u64) << 20);
        // A fresh window never fires before it is full, whatever the rate.
        let mut w = RateWindow::new(320, bound);
        assert!(feed(&mut w, RATE_POLLS, n, 1e12, &mut t, &mut e)
            .iter()
            .all(Option::is_none));
        // The clock not advancing over the window is not a rate (the other detector's).
        let mut w = RateWindow::new(320, bound);
        for k in 0..3 * RATE_POLLS as u64 {
            assert!(w.push(5.0, k << 20).is_none());
        }
        // Not applied: an infinite bound.
        let mut w = RateWindow::new(320, f64::INFINITY);
        assert!(feed(&mut w, 50, n, 1e15, &mut t, &mut e)
            .iter()
            .all(Option::is_none));
    }
}
