//! Validation by size: bounds that keep a run finishable, and the memory a run will
//! need, estimated before anything is allocated.
//!
//! Bounds are ratios of the scene's own scales (σ, g, ω, the floor period, T/m, N), so
//! that a scene written in other units passes as long as it is physically the same.
//! Only where double precision itself sets the limit (squares that under- or overflow)
//! is a bound absolute. When a ratio is out of range, the key blamed is the one whose
//! value is the most extreme (largest |log₁₀|): among `box.width = 1e8` and
//! `diameter = 1`, the width is the mistake. That choice only names the key; the bound
//! itself stays scale-free.

use super::{Scene, Top};

/// Largest simulated work N·(warm-up + sampling)/τ, in units of the scene's shortest
/// time scale τ: fig1a needs 9·10⁸; 10¹² is days of event-driven simulation.
pub const MAX_WORK: f64 = 1e12;
/// Largest number of disk-samples N·(warm-up + sampling)/interval the observer takes
/// (fig1a: 1.1·10⁸); each costs a pass over the frame.
pub const MAX_DISK_SAMPLES: f64 = 1e11;
/// Lowest restitution: below it the DEM decks clamp their damping (1e-6) and the
/// event-driven post-collision speeds vanish (Zeno stall).
pub const MIN_RESTITUTION: f64 = 1e-6;
/// Largest ratio of the largest to the smallest diameter: cells are σ_max wide, so a
/// cell holds up to (σ_max/σ_min)² small disks, all scanned at every event.
pub const MAX_DIAMETER_RATIO: f64 = 100.0;
/// Largest mass ratio between species: beyond it a collision changes the heavy disk's
/// velocity by less than 10⁻⁶ of the light one's, and energy sums mix scales that
/// double precision cannot add.
pub const MAX_MASS_RATIO: f64 = 1e6;
/// Largest floor period in units of the run's duration: a floor that does not move
/// within a million runs is a static floor, and its phase arithmetic (t·ω) underflows.
pub const MAX_PERIODS_PER_RUN: f64 = 1e6;
/// Most g(r) bins: each is a histogram column per species pair and frame.
pub const MAX_GR_BINS: f64 = 1e6;
/// Memory guard: a profile never spans more bins than this. Disks beyond (only possible
/// with corrupt coordinates, e.g. 1e300) are counted in `Observables::out_of_range`.
pub const MAX_BINS: usize = 1 << 16;
/// Diameters whose squares stay normal doubles (collision times solve |Δr|² = σ²).
pub const DIAMETER_RANGE: (f64, f64) = (1e-150, 1e150);
/// Masses whose energies stay finite doubles: ½ m v² and m g z are summed over up to 10⁸
/// disks, and 1e308 overflowed to inf (issue 18); with 10⁵⁰ of headroom each way for the
/// speeds, heights and gravity the other bounds allow.
pub const MASS_RANGE: (f64, f64) = (1e-100, 1e100);
/// Without `--force`, a run may need at most this much memory.
pub const MEMORY_LIMIT: f64 = 4.0 * GIB;
/// Even with `--force`: no machine holds this; estimates beyond it are refused while
/// the scene is validated, before any allocation can overflow.
pub const MEMORY_HARD_LIMIT: f64 = 1024.0 * GIB;
/// Without `--force`, a `--dump` file may grow to at most this.
pub const DUMP_LIMIT: f64 = 64.0 * GIB;
/// Most points a sweep may expand to (each holds a validated scene, a few kB).
pub const MAX_SWEEP_POINTS: f64 = 100_000.0;
/// Bytes a sweep point holds (scene, raw scene, overrides), measured order of magnitude.
pub const BYTES_PER_SWEEP_POINT: f64 = 8192.0;

const GIB: f64 = (1u64 << 30) as f64;

/// The key whose value is the most extreme, |log₁₀ v| largest (see the module docs).
pub fn odd<'a>(cands: &[(&'a str, f64)]) -> &'a str {
    let score = |v: f64| {
        if v == 0.0 || !v.is_finite() {
            f64::INFINITY
        } else {
            v.abs().log10().abs()
        }
    };
    cands
        .iter()
        .fold((cands[0].0, f64::NEG_INFINITY), |best, &(k, v)| {
            if score(v) > best.1 {
                (k, score(v))
            } else {
                best
            }
        })
        .0
}

/// `1.2e9` style for messages.
pub fn sci(x: f64) -> String {
    if x.is_finite() && x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) {
        format!("{x:.2e}")
    } else if x.is_finite() {
        format!("{}", (x * 1e4).round() / 1e4)
    } else {
        format!("{x}")
    }
}

pub fn bytes(b: f64) -> String {
    if !b.is_finite() {
        return "unbounded bytes".into();
    }
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if v >= 1024.0 {
        return format!("{} B", sci(b));
    }
    format!("{v:.1} {}", units[u])
}

/// Simulated duration of a run: the longest warm-up it may take plus the sampling.
fn duration(s: &Scene) -> (f64, &'static str, f64) {
    let (wkey, w) = match s.run.auto_warmup {
        Some(m) => (s.run.ceiling_key, m),
        None => ("run.warmup", s.run.warmup),
    };
    // The value shown is the key's own (a default ceiling of 10·run.warmup is blamed on
    // run.warmup, whose value the user wrote).
    let shown = if wkey == "run.warmup" {
        s.run.warmup
    } else {
        w
    };
    let d = w + s.run.sampling;
    if w > s.run.sampling {
        (d, wkey, shown)
    } else {
        (d, "run.sampling", s.run.sampling)
    }
}

/// The scene's time scales, each with the key that sets it and that key's value.
fn time_scales(s: &Scene) -> Vec<(f64, &'static str, f64, String)> {
    let smin = s
        .species
        .iter()
        .map(|x| x.diameter)
        .fold(f64::INFINITY, f64::min);
    let mmin = s
        .species
        .iter()
        .map(|x| x.mass)
        .fold(f64::INFINITY, f64::min);
    let mut v = Vec::new();
    if let Some(f) = s.floor.as_ref().filter(|f| f.moving()) {
        let tp = f.period();
        let tv = smin / f.peak_speed();
        if tp <= tv {
            v.push((tp, "floor.omega", f.omega, "the floor period 2π/ω".into()));
        } else {
            v.push((
                tv,
                "floor.amplitude",
                f.amplitude,
                "σ over the peak floor speed".into(),
            ));
        }
    }
    if s.gravity > 0.0 {
        v.push((
            (s.max_diameter() / s.gravity).sqrt(),
            "gravity",
            s.gravity,
            "the free-fall time √(σ/g)".into(),
        ));
    }
    if s.init.temperature > 0.0 {
        v.push((
            smin / (s.init.temperature / mmin).sqrt(),
            "init.temperature",
            s.init.temperature,
            "the thermal time σ/√(T/m)".into(),
        ));
    }
    v
}

/// Height the disks can occupy above the floor's lowest point: the box height with a
/// ceiling; with an open top, the initial lattice plus 20 gravity heights of the
/// largest energy the scene gives a disk (initial temperature, floor speed) — the
/// density there is e⁻²⁰ of the bed's. Infinite without gravity in an open box.
pub fn bed_span(s: &Scene) -> f64 {
    let a = s.floor.as_ref().map_or(0.0, |f| f.amplitude);
    let smax = s.max_diameter();
    match s.top {
        Top::Periodic { height } => height,
        Top::Wall { height } => height + a,
        Top::Open => {
            if s.gravity <= 0.0 {
                return f64::INFINITY;
            }
            let sp = s.init.spacing * smax;
            let cols = (s.width / sp).floor().max(1.0);
            let rows = (s.n_total() as f64 / cols).ceil();
            let h0 = s.init.height.unwrap_or(0.0).max(rows * sp) + 2.0 * a + smax;
            let mmin = s
                .species
                .iter()
                .map(|x| x.mass)
                .fold(f64::INFINITY, f64::min);
            let vf = s.floor.as_ref().map_or(0.0, |f| f.peak_speed());
            let lift = (s.init.temperature / (mmin * s.gravity))
                .max(vf * vf / s.gravity)
                .max(smax);
            h0 + 20.0 * lift
        }
    }
}

/// Size checks of a validated scene; Err((key, message)).
pub fn check(s: &Scene) -> Result<(), (String, String)> {
    let n = s.n_total() as f64;
    let (d, dkey, dval) = duration(s);
    let scales = time_scales(s);
    // Work: N disks over the run in units of its shortest time scale.
    if let Some((tau, tkey, tval, what)) = scales.iter().cloned().min_by(|a, b| a.0.total_cmp(&b.0))
    {
        let work = n * d / tau;
        if !(work <= MAX_WORK) {
            let ckey = count_key(s);
            let key = odd(&[(tkey, tval), (dkey, dval), (&ckey, n)]);
            let v = match key {
                k if k == tkey => tval,
                k if k == dkey => dval,
                _ => n,
            };
            return Err((
                key.to_string(),
                format!(
                    "{key} = {}: the run would span N·(warm-up + sampling)/τ = {} · {} / {} = {} \
                     units of the scene's shortest time scale τ ({what}, set by {tkey}); at most {} \
                     (days of event-driven simulation)",
                    sci(v),
                    n,
                    sci(d),
                    sci(tau),
                    sci(work),
                    sci(MAX_WORK)
                ),
            ));
        }
        if s.tc > tau {
            return Err((
                "collapse.tc".into(),
                format!(
                    "{} is longer than the scene's shortest time scale τ = {} ({what}): the TC model \
                     makes a collision elastic when a partner collided less than tc ago, so nearly \
                     every collision would be elastic and the driven bed would heat without bound \
                     (at most τ)",
                    sci(s.tc),
                    sci(tau)
                ),
            ));
        }
    }
    if let Some(f) = s.floor.as_ref().filter(|f| f.moving()) {
        let periods = f.period() / d;
        if !(periods <= MAX_PERIODS_PER_RUN) {
            let key = odd(&[("floor.omega", f.omega), (dkey, dval)]);
            return Err((
                key.to_string(),
                format!(
                    "the floor period 2π/ω = {} (floor.omega = {}) is {} times the run (warm-up + \
                     sampling = {}): at most {}; such a floor does not move within the run and its \
                     phase arithmetic loses all precision (use waveform = \"static\")",
                    sci(f.period()),
                    sci(f.omega),
                    sci(periods),
                    sci(d),
                    sci(MAX_PERIODS_PER_RUN)
                ),
            ));
        }
    }
    let samples = d / s.run.interval;
    if !(n * samples <= MAX_DISK_SAMPLES) {
        let key = odd(&[("run.interval", s.run.interval), (dkey, dval)]);
        return Err((
            key.to_string(),
            format!(
                "run.interval = {} over warm-up + sampling = {} gives {} samples of {} disks = {} \
                 disk-samples; at most {} (each sample is a pass over the frame)",
                sci(s.run.interval),
                sci(d),
                sci(samples),
                n,
                sci(n * samples),
                sci(MAX_DISK_SAMPLES)
            ),
        ));
    }
    // Profiles: never more bins than a profile holds (else disks above the cap would be
    // dropped from them).
    let span = bed_span(s);
    let bins = span / s.run.bin_width;
    if span.is_finite() && !(bins <= MAX_BINS as f64) {
        let key = match s.top {
            Top::Open => "run.bin_width",
            _ => odd(&[("run.bin_width", s.run.bin_width), ("box.height", span)]),
        };
        return Err((
            key.into(),
            format!(
                "run.bin_width = {}: the disks can occupy a height of about {} ({}), {} bins of this width, beyond \
                 the {} a profile holds; use run.bin_width ≥ {}",
                sci(s.run.bin_width),
                sci(span),
                match s.top {
                    Top::Open => "the initial bed plus 20 gravity heights of its largest energy",
                    _ => "the box height",
                },
                sci(bins),
                MAX_BINS,
                sci(span / MAX_BINS as f64)
            ),
        ));
    }
    let rmax = gr_rmax(s);
    let grbins = rmax / s.run.gr_bin;
    if !(grbins <= MAX_GR_BINS) {
        return Err((
            odd(&[("run.gr_bin", s.run.gr_bin), ("run.gr_rmax", rmax)]).into(),
            format!(
                "run.gr_bin = {} up to r_max = {} gives {} g(r) bins; at most {}",
                sci(s.run.gr_bin),
                sci(rmax),
                sci(grbins),
                sci(MAX_GR_BINS)
            ),
        ));
    }
    let e = estimate(s, &Demand::default());
    if !(e.total() <= MEMORY_HARD_LIMIT) {
        let (key, what, b) = e.largest();
        return Err((
            key.to_string(),
            format!(
                "the run would need about {} of memory ({what}: {}), beyond what any machine holds ({})",
                bytes(e.total()),
                bytes(b),
                bytes(MEMORY_HARD_LIMIT)
            ),
        ));
    }
    Ok(())
}

/// The species with the most disks, as a key.
fn count_key(s: &Scene) -> String {
    let k = (0..s.species.len())
        .max_by_key(|&i| s.species[i].count)
        .unwrap_or(0);
    format!("species[{k}].count")
}

/// The species with the largest diameter, as a key.
fn diameter_key(s: &Scene) -> String {
    let k = (0..s.species.len())
        .max_by(|&i, &j| s.species[i].diameter.total_cmp(&s.species[j].diameter))
        .unwrap_or(0);
    format!("species[{k}].diameter")
}

/// r_max of g(r) as the accumulator clips it (half a periodic length).
fn gr_rmax(s: &Scene) -> f64 {
    let mut r = s.run.gr_rmax.min(0.5 * s.width);
    if let Top::Periodic { height } = s.top {
        r = r.min(0.5 * height);
    }
    r
}

/// What a run asks beyond its scene.
#[derive(Clone, Copy, Debug)]
pub struct Demand {
    /// A DEM engine: its dump frames are read into memory.
    pub dem: bool,
    /// `--dump EVERY` (0: none).
    pub dump_every: usize,
    /// `--replicas K` and how many run at once.
    pub replicas: usize,
    pub jobs: usize,
}

impl Default for Demand {
    fn default() -> Self {
        Demand {
            dem: false,
            dump_every: 0,
            replicas: 1,
            jobs: 1,
        }
    }
}

/// Memory estimate: (key responsible, what, bytes) per item.
#[derive(Clone, Debug, Default)]
pub struct Estimate {
    pub items: Vec<(String, &'static str, f64)>,
    /// Bytes a `--dump` file would take on disk (not memory).
    pub dump_bytes: f64,
}

impl Estimate {
    pub fn total(&self) -> f64 {
        self.items.iter().map(|i| i.2).sum()
    }
    pub fn largest(&self) -> (String, &'static str, f64) {
        self.items
            .iter()
            .cloned()
            .max_by(|a, b| a.2.total_cmp(&b.2))
            .unwrap_or(("species".into(), "disks", 0.0))
    }
}

/// Estimate the memory a run of `s` needs, in f64 so that absurd sizes cannot overflow.
/// Per disk: the event loop's disk, event, queue and list entries plus a frame copy
/// (~200 B; 1e6 disks measured at ~130 MB in `engine::mem`).
pub fn estimate(s: &Scene, d: &Demand) -> Estimate {
    let n = s.n_total() as f64;
    let ns = s.species.len() as f64;
    let smax = s.max_diameter();
    let a = s.floor.as_ref().map_or(0.0, |f| f.amplitude);
    let span = bed_span(s);
    let (dur, dkey, dval) = duration(s);
    let samples = dur / s.run.interval;
    let mut items = Vec::new();
    let disks = 200.0 * n;
    items.push((count_key(s), "disks", disks));
    let dk = diameter_key(s);
    // Event-loop cell grid: σ_max-wide columns; rows as `Sim::new` sizes them.
    let nx = (s.width / smax).floor().max(1.0);
    let nz = match s.top {
        Top::Periodic { height } => (height / smax).floor(),
        Top::Wall { height } => ((height + a) / (smax + 2.0 * a)).ceil(),
        Top::Open => ((2.0 * bed_span_initial(s)).max(20.0 * smax) / (smax + 2.0 * a))
            .ceil()
            .max(3.0),
    }
    .max(1.0);
    let cells = nx * nz;
    let cell_bytes = cells * if cells <= 5000.0 { 24.0 } else { 4.0 };
    let ckey = match s.top {
        Top::Open => odd(&[("box.width", s.width), (&dk, smax)]),
        _ => odd(&[("box.width", s.width), ("box.height", span), (&dk, smax)]),
    }
    .to_string();
    items.push((ckey, "cell grid", cell_bytes));
    // Profiles: per block, species and bin four moments; the g(r) height histograms.
    let bins = if span.is_finite() {
        (span / s.run.bin_width).ceil()
    } else {
        MAX_BINS as f64
    }
    .min(MAX_BINS as f64);
    let blocks = s.run.blocks as f64;
    let prof = bins * ns * (blocks * 32.0 + 8.0);
    let pkey = if blocks > bins {
        "run.blocks"
    } else {
        "run.bin_width"
    };
    items.push((pkey.into(), "profile bins", prof));
    // Per-frame series for the stationarity tests.
    items.push((
        odd(&[("run.interval", s.run.interval), (dkey, dval)]).into(),
        "sample series",
        samples * (2.0 * ns + 3.0) * 8.0,
    ));
    // g(r): histogram per pair, and its cell grid of r_max-wide cells (rows capped at
    // 4N + 1 by the accumulator).
    let rmax = gr_rmax(s);
    let pairs = ns * (ns + 1.0) / 2.0;
    items.push((
        "run.gr_bin".into(),
        "g(r) bins",
        (rmax / s.run.gr_bin).floor().max(1.0) * pairs * 8.0,
    ));
    let gx = (s.width / rmax).floor().max(1.0);
    let gz = match s.top {
        Top::Periodic { height } => (height / rmax).floor().max(1.0),
        _ => (span.min(1e300) / rmax).floor().min(4.0 * n + 1.0) + 1.0,
    };
    items.push((
        odd(&[("box.width", s.width), ("run.gr_rmax", rmax)]).into(),
        "g(r) cell grid",
        gx * gz * 16.0 + (gx + gz) * 48.0,
    ));
    if d.dem {
        // The DEM's dump is read whole: id, type, x, y, vx, vy per atom and frame.
        items.push((
            odd(&[
                ("run.interval", s.run.interval),
                ("run.sampling", s.run.sampling),
            ])
            .into(),
            "DEM frames read into memory",
            (s.run.sampling / s.run.interval + 1.0) * n * 48.0,
        ));
    }
    let k = d.replicas.max(1) as f64;
    if k > 1.0 {
        // Replicas run `jobs` at once; each keeps its profiles for the ensemble.
        let per_run: f64 = items.iter().map(|i| i.2).sum();
        let at_once = (d.jobs.max(1) as f64).min(k);
        let extra = per_run * (at_once - 1.0) + (k - at_once) * (prof + samples * 8.0);
        items.push(("--replicas".into(), "replicas", extra));
    }
    let dump_bytes = if d.dump_every > 0 {
        (s.run.sampling / s.run.interval / d.dump_every as f64 + 1.0) * (n * 80.0 + 200.0)
    } else {
        0.0
    };
    Estimate { items, dump_bytes }
}

/// Height of the initial lattice above the floor (the event-loop grid is sized for
/// twice it, at least 20 σ).
fn bed_span_initial(s: &Scene) -> f64 {
    let smax = s.max_diameter();
    let sp = s.init.spacing * smax;
    let cols = (s.width / sp).floor().max(1.0);
    let rows = (s.n_total() as f64 / cols).ceil();
    rows * sp
}

/// Refuse a run whose estimate exceeds the limits, unless `force` (then only beyond
/// what the machine holds). One line: the key, the estimate and its largest item.
pub fn check_demand(s: &Scene, d: &Demand, force: bool) -> Result<Estimate, (String, String)> {
    let e = estimate(s, d);
    let limit = if force {
        machine_memory().unwrap_or(MEMORY_HARD_LIMIT)
    } else {
        MEMORY_LIMIT.min(machine_memory().unwrap_or(f64::INFINITY))
    };
    let total = e.total();
    if !(total <= limit) {
        let (key, what, b) = e.largest();
        return Err((
            key.to_string(),
            format!(
                "the run would need about {} of memory ({what}: {}), more than the {} allowed{}",
                bytes(total),
                bytes(b),
                bytes(limit),
                if force {
                    " (this machine's memory)"
                } else {
                    "; --force raises the limit to this machine's memory"
                }
            ),
        ));
    }
    if !force && !(e.dump_bytes <= DUMP_LIMIT) {
        return Err((
            "--dump".into(),
            format!(
                "the dump file would take about {} on disk, more than the {} allowed; dump less \
                 often or pass --force",
                bytes(e.dump_bytes),
                bytes(DUMP_LIMIT)
            ),
        ));
    }
    Ok(e)
}

/// Physical memory of this machine (Linux /proc/meminfo), if known.
pub fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(name: &str) -> Scene {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("reference/scenes")
            .join(format!("{name}.toml"));
        Scene::load(&p, &[]).unwrap()
    }

    #[test]
    fn odd_names_the_most_extreme_value() {
        assert_eq!(odd(&[("a", 50.0), ("b", 1e8)]), "b");
        assert_eq!(odd(&[("a", 5e-324), ("b", 1e8)]), "a");
        assert_eq!(odd(&[("a", 0.0), ("b", 1e300)]), "a");
        assert_eq!(odd(&[("a", 20.0), ("b", 0.4)]), "a");
    }

    /// The bounds leave the reference scenes far inside: work at least 100 times under
    /// MAX_WORK, memory under 100 MiB, and a memory estimate that grows with the key
    /// it names.
    #[test]
    fn reference_scenes_sit_well_inside_the_bounds() {
        for name in [
            "fig1a",
            "fig1b",
            "stress-large",
            "stress-settle",
            "calib-small",
        ] {
            let s = reference(name);
            let tau = time_scales(&s)
                .iter()
                .map(|t| t.0)
                .fold(f64::INFINITY, f64::min);
            let work = s.n_total() as f64 * duration(&s).0 / tau;
            assert!(work < MAX_WORK / 100.0, "{name}: work {work:e}");
            let e = estimate(&s, &Demand::default());
            assert!(e.total() < 100.0 * 1024.0 * 1024.0, "{name}: {e:?}");
            assert!(check_demand(&s, &Demand::default(), false).is_ok());
        }
        let s = reference("fig1b")
            .with_sets(&["box.width=1e8".into()])
            .unwrap();
        let (key, msg) = check_demand(&s, &Demand::default(), false).unwrap_err();
        assert_eq!(key, "box.width", "{msg}");
        assert!(estimate(&s, &Demand::default()).total() > 10.0 * GIB);
    }
}
