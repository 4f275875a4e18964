//! The shared physics of the DEM mapping: from a scene's restitutions to the damping of a
//! frictionless linear spring–dashpot, the contact time, the timestep and the checks that
//! refuse a deck that cannot resolve its contacts or its floor.
//!
//! Formulas (standard linear spring–dashpot, e.g. the LAMMPS `pair_style granular` manual
//! and the LIGGGHTS `gran model hooke/stiffness` manual for the force laws; the closed form
//! is the damped harmonic oscillator, checked against single-disk rebounds of both engines
//! in `engine_tests.rs`):
//! - damping ratio from the restitution e: β = −ln e / sqrt(π² + ln² e), so that
//!   e = exp(−π β / sqrt(1 − β²));
//! - force = η v_n (LAMMPS `damping velocity`): η = 2 β sqrt(kn · m_eff);
//! - force = γ m_eff v_n (LAMMPS `damping mass_velocity`, LIGGGHTS `gamman`):
//!   γ = 2 β sqrt(kn / m_eff);
//! - m_eff = m_i m_j / (m_i + m_j) for a pair, m_i against a wall;
//! - contact time t_c = π sqrt(m_eff / kn) / sqrt(1 − β²);
//! - peak overlap ≤ v_n sqrt(m_eff / kn) (the undamped value bounds the damped one).

use super::{Engine, EngineError};
use crate::base::Frame;
use crate::scene::Scene;
use serde::Serialize;
use std::f64::consts::PI;
use std::fmt;

/// Smallest number of steps per contact accepted without `force`.
pub const MIN_STEPS_PER_CONTACT: f64 = 20.0;
/// Largest wall contact time, relative to the floor period, accepted without `force`.
pub const MAX_TC_OVER_PERIOD: f64 = 0.1;

/// Damping ratio β of a linear spring–dashpot giving the normal restitution `e` ∈ (0, 1].
pub fn damping_ratio(e: f64) -> f64 {
    let l = e.ln();
    // `+ 0.0` turns the −0 of e = 1 into +0.
    -l / (PI * PI + l * l).sqrt() + 0.0
}

/// Restitution of a linear spring–dashpot of damping ratio β ∈ [0, 1).
pub fn restitution_from_ratio(beta: f64) -> f64 {
    (-PI * beta / (1.0 - beta * beta).sqrt()).exp()
}

/// η for a force η v_n (LAMMPS `damping velocity`).
pub fn eta_velocity(e: f64, kn: f64, m_eff: f64) -> f64 {
    2.0 * damping_ratio(e) * (kn * m_eff).sqrt()
}

/// γ for a force γ m_eff v_n (LAMMPS `damping mass_velocity`, LIGGGHTS `gamman`).
pub fn gamma_mass_velocity(e: f64, kn: f64, m_eff: f64) -> f64 {
    2.0 * damping_ratio(e) * (kn / m_eff).sqrt()
}

/// Duration of a contact (while the spring is compressed).
pub fn contact_time(e: f64, kn: f64, m_eff: f64) -> f64 {
    let b = damping_ratio(e);
    PI * (m_eff / kn).sqrt() / (1.0 - b * b).sqrt()
}

/// Reduced mass of a pair.
pub fn reduced_mass(mi: f64, mj: f64) -> f64 {
    mi * mj / (mi + mj)
}

/// The DEM parameters of one kind of contact: a species pair or a species against a wall.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Contact {
    /// Species index (0-based).
    pub i: usize,
    /// Partner species, or `None` for a wall (the floor or the ceiling).
    pub j: Option<usize>,
    /// `"floor"` or `"ceiling"` for a wall, empty for a pair.
    pub wall: &'static str,
    pub restitution: f64,
    pub m_eff: f64,
    pub beta: f64,
    /// η of a force η v_n.
    pub eta: f64,
    /// γ of a force γ m_eff v_n.
    pub gamma: f64,
    pub t_c: f64,
    /// Characteristic normal speed of this contact (see [`DeckParams::v_char`]).
    pub v_n: f64,
    /// Expected peak overlap v_n sqrt(m_eff / kn).
    pub overlap: f64,
}

impl Contact {
    fn new(
        i: usize,
        j: Option<usize>,
        wall: &'static str,
        e: f64,
        kn: f64,
        m_eff: f64,
        v_n: f64,
    ) -> Contact {
        Contact {
            i,
            j,
            wall,
            restitution: e,
            m_eff,
            beta: damping_ratio(e),
            eta: eta_velocity(e, kn, m_eff),
            gamma: gamma_mass_velocity(e, kn, m_eff),
            t_c: contact_time(e, kn, m_eff),
            v_n,
            overlap: v_n * (m_eff / kn).sqrt(),
        }
    }
}

/// Everything a deck's numbers derive from, printable in reports and deck headers.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DeckParams {
    pub kn: f64,
    /// Timestep: min t_c / steps_per_contact, lowered so that the sampling interval is a
    /// whole number of steps.
    pub dt: f64,
    /// Asked steps per contact (scene `dem.steps_per_contact`).
    pub steps_per_contact: f64,
    /// Species pairs i ≤ j (every pair that exists in the scene).
    pub pairs: Vec<Contact>,
    /// Species against the floor (one per species) and, with a ceiling, against it.
    pub walls: Vec<Contact>,
    /// Smallest contact time over pairs and walls.
    pub t_c_min: f64,
    /// Largest floor contact time (None without a floor).
    pub t_c_wall: Option<f64>,
    /// Floor period T = 2π/ω, only for a moving floor.
    pub floor_period: Option<f64>,
    /// t_c_wall / T, only for a moving floor.
    pub tc_over_period: Option<f64>,
    /// Characteristic speed: max(peak floor speed, sqrt(2 g H), fastest initial disk) with
    /// H the top of the initial packing above the floor. A pair's normal speed is taken as
    /// 2 v_char, a wall contact's as v_char + peak floor speed.
    pub v_char: f64,
    /// Largest expected peak overlap over all contacts.
    pub expected_overlap: f64,
    /// expected_overlap / smallest diameter.
    pub expected_overlap_rel: f64,
    /// Steps of the warm-up (warm-up rounded to whole sampling intervals).
    pub warmup_steps: u64,
    /// Steps of the sampling run (rounded to whole sampling intervals).
    pub sampling_steps: u64,
    /// Steps between dumps.
    pub interval_steps: u64,
    pub total_steps: u64,
    /// Frames dumped: one at the start of sampling, then one per interval.
    pub n_frames: usize,
}

impl DeckParams {
    /// Derive the parameters of a scene started from `state`. Refuses (unless `force`) a
    /// deck whose floor contact lasts more than T/10 of a moving floor's period or whose
    /// timestep exceeds t_c/20.
    pub fn new(scene: &Scene, state: &Frame, force: bool) -> Result<DeckParams, EngineError> {
        let kn = scene.dem.kn;
        let ns = scene.species.len();
        let floor = scene.floor.as_ref();
        let v_floor = floor.map_or(0.0, |f| f.peak_speed());
        let h_top = (0..state.len())
            .map(|k| state.z[k] + 0.5 * scene.species[state.species[k] as usize].diameter)
            .fold(0.0, f64::max);
        let v_state = (0..state.len())
            .map(|k| state.vx[k].hypot(state.vz[k]))
            .fold(0.0, f64::max);
        let v_char = v_floor
            .max((2.0 * scene.gravity * h_top).sqrt())
            .max(v_state);
        let mut pairs = Vec::new();
        for i in 0..ns {
            for j in i..ns {
                let (mi, mj) = (scene.species[i].mass, scene.species[j].mass);
                let e = scene.dem_restitution(i, j);
                pairs.push(Contact::new(
                    i,
                    Some(j),
                    "",
                    e,
                    kn,
                    reduced_mass(mi, mj),
                    2.0 * v_char,
                ));
            }
        }
        let mut walls = Vec::new();
        if let Some(f) = floor {
            for (i, s) in scene.species.iter().enumerate() {
                walls.push(Contact::new(
                    i,
                    None,
                    "floor",
                    f.restitution,
                    kn,
                    s.mass,
                    v_char + v_floor,
                ));
            }
        }
        if let crate::scene::Top::Wall { .. } = scene.top {
            for (i, s) in scene.species.iter().enumerate() {
                walls.push(Contact::new(i, None, "ceiling", 1.0, kn, s.mass, v_char));
            }
        }
        let t_c_min = pairs
            .iter()
            .chain(&walls)
            .map(|c| c.t_c)
            .fold(f64::INFINITY, f64::min);
        let t_c_wall = walls
            .iter()
            .filter(|c| c.wall == "floor")
            .map(|c| c.t_c)
            .reduce(f64::max);
        let floor_period = floor.filter(|f| f.moving()).map(|f| f.period());
        let tc_over_period = match (t_c_wall, floor_period) {
            (Some(t), Some(p)) => Some(t / p),
            _ => None,
        };
        let run = &scene.run;
        let dt0 = t_c_min / scene.dem.steps_per_contact;
        let interval_steps = (run.interval / dt0).ceil().max(1.0) as u64;
        let dt = run.interval / interval_steps as f64;
        let warmup_steps = (run.warmup / run.interval).round() as u64 * interval_steps;
        let n_samples = (run.sampling / run.interval).round() as u64;
        let sampling_steps = n_samples * interval_steps;
        let expected_overlap = pairs
            .iter()
            .chain(&walls)
            .map(|c| c.overlap)
            .fold(0.0, f64::max);
        let sigma_min = scene
            .species
            .iter()
            .map(|s| s.diameter)
            .fold(f64::INFINITY, f64::min);
        let p = DeckParams {
            kn,
            dt,
            steps_per_contact: scene.dem.steps_per_contact,
            pairs,
            walls,
            t_c_min,
            t_c_wall,
            floor_period,
            tc_over_period,
            v_char,
            expected_overlap,
            expected_overlap_rel: expected_overlap / sigma_min,
            warmup_steps,
            sampling_steps,
            interval_steps,
            total_steps: warmup_steps + sampling_steps,
            n_frames: n_samples as usize + 1,
        };
        if !force {
            p.check()?;
        }
        Ok(p)
    }

    /// The refusals: floor unresolved (t_c > T/10) or contacts unresolved (dt > t_c/20).
    pub fn check(&self) -> Result<(), EngineError> {
        if let (Some(t_c), Some(period), Some(ratio)) =
            (self.t_c_wall, self.floor_period, self.tc_over_period)
        {
            if ratio > MAX_TC_OVER_PERIOD {
                return Err(EngineError::FloorUnresolved {
                    t_c,
                    period,
                    ratio,
                    kn: self.kn,
                });
            }
        }
        if self.dt > self.t_c_min / MIN_STEPS_PER_CONTACT {
            return Err(EngineError::ContactsUnresolved {
                dt: self.dt,
                t_c: self.t_c_min,
                steps: self.t_c_min / self.dt,
            });
        }
        Ok(())
    }

    /// Header lines (without comment markers) for a deck.
    pub fn header_lines(&self) -> Vec<String> {
        let mut v = vec![
            format!("kn = {}", fnum(self.kn)),
            format!(
                "contact time t_c = {} (smallest over pairs and walls)",
                fnum(self.t_c_min)
            ),
            format!(
                "dt = {} = t_c / {:.2} (asked t_c / {})",
                fnum(self.dt),
                self.t_c_min / self.dt,
                fnum(self.steps_per_contact)
            ),
            format!(
                "expected peak overlap <= {} = {:.3e} of the smallest diameter (v_char = {})",
                fnum(self.expected_overlap),
                self.expected_overlap_rel,
                fnum(self.v_char)
            ),
        ];
        match (self.t_c_wall, self.floor_period, self.tc_over_period) {
            (Some(t), Some(p), Some(r)) => v.push(format!(
                "floor contact time {} = {:.4} of the floor period T = {}",
                fnum(t),
                r,
                fnum(p)
            )),
            (Some(t), _, _) => v.push(format!(
                "floor contact time {} (static floor: no period)",
                fnum(t)
            )),
            _ => v.push("no floor".to_string()),
        }
        v.push(format!(
            "steps: warm-up {} + sampling {} (dump every {}) = {}",
            self.warmup_steps, self.sampling_steps, self.interval_steps, self.total_steps
        ));
        v
    }
}

impl fmt::Display for DeckParams {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for l in self.header_lines() {
            writeln!(f, "{l}")?;
        }
        for c in self.pairs.iter().chain(&self.walls) {
            let who = match c.j {
                Some(j) => format!("pair {}-{}", c.i + 1, j + 1),
                None => format!("{} {}", c.wall, c.i + 1),
            };
            writeln!(
                f,
                "{who}: e = {}, m_eff = {}, beta = {:.6}, eta = {:.6e}, gamma = {:.6e}, t_c = {:.6e}, overlap <= {:.3e}",
                c.restitution, c.m_eff, c.beta, c.eta, c.gamma, c.t_c, c.overlap
            )?;
        }
        Ok(())
    }
}

/// Simulation box in the scene frame (x periodic on [0, width); y from below the floor's
/// lowest position to above the initial packing, or [0, height) in a periodic box).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBox {
    pub ylo: f64,
    pub yhi: f64,
    /// z is periodic in y too (no floor).
    pub periodic_y: bool,
}

pub fn sim_box(scene: &Scene, state: &Frame) -> SimBox {
    use crate::scene::Top;
    let smax = scene.max_diameter();
    match scene.top {
        Top::Periodic { height } => SimBox {
            ylo: 0.0,
            yhi: height,
            periodic_y: true,
        },
        top => {
            let a = scene.floor.as_ref().map_or(0.0, |f| f.amplitude);
            let z_top = state.z.iter().cloned().fold(0.0, f64::max);
            let yhi = match top {
                Top::Wall { height } => height + 0.5 * smax,
                _ => z_top + smax,
            };
            SimBox {
                ylo: -a - smax,
                yhi,
                periodic_y: false,
            }
        }
    }
}

/// The data file shared by both engines (`atom_style sphere`): ids 1-based in the order of
/// `state`, type = species + 1, diameter, a placeholder density of 1 (masses are set by
/// `set type N mass M` in the script), x, y = z of the scene frame, z = 0.
pub(crate) fn data_file(
    scene: &Scene,
    state: &Frame,
    n_types: usize,
    b: SimBox,
    zhalf: f64,
    atoms_hint: &str,
) -> String {
    let mut d = String::new();
    d.push_str(&format!(
        "nutcracker {} initial state of scene `{}` (hash {})\n\n",
        crate::VERSION,
        scene.name,
        scene.hash
    ));
    d.push_str(&format!(
        "{} atoms\n{} atom types\n\n",
        state.len(),
        n_types
    ));
    d.push_str(&format!("0 {} xlo xhi\n", fnum(scene.width)));
    d.push_str(&format!("{} {} ylo yhi\n", fnum(b.ylo), fnum(b.yhi)));
    d.push_str(&format!("{} {} zlo zhi\n\n", fnum(-zhalf), fnum(zhalf)));
    d.push_str(&format!("Atoms{atoms_hint}\n\n"));
    for k in 0..state.len() {
        let sp = state.species[k] as usize;
        d.push_str(&format!(
            "{} {} {} 1 {} {} 0\n",
            k + 1,
            sp + 1,
            fnum(scene.species[sp].diameter),
            fnum(state.x[k]),
            fnum(state.z[k])
        ));
    }
    d.push_str("\nVelocities\n\n");
    for k in 0..state.len() {
        d.push_str(&format!(
            "{} {} {} 0 0 0 0\n",
            k + 1,
            fnum(state.vx[k]),
            fnum(state.vz[k])
        ));
    }
    d
}

/// The end of every deck, the same in both engines: thermo output, the warm-up run, the
/// sampling dump (`dump_modify` differs: LIGGGHTS needs a whole-line format) and the
/// sampling run.
pub(crate) fn run_section(p: &DeckParams, dump_modify: &str) -> String {
    let mut s = String::from("\nthermo_style custom step atoms ke\n");
    s += &format!("thermo {}\nthermo_modify flush yes\n", thermo_every(p));
    if p.warmup_steps > 0 {
        s += &format!("run {}\n", p.warmup_steps);
    }
    s += &format!(
        "dump sample all custom {} {} id type x y vx vy\n{dump_modify}\nrun {}\n",
        p.interval_steps,
        super::DUMP,
        p.sampling_steps
    );
    s
}

/// Thermo output interval: about a hundred lines per run.
pub(crate) fn thermo_every(p: &DeckParams) -> u64 {
    (p.total_steps / 100).max(1)
}

/// Deterministic number formatting for decks: shortest round-trip digits, plain notation
/// for moderate magnitudes and exponent notation otherwise.
pub fn fnum(x: f64) -> String {
    if x == 0.0 {
        "0".to_string()
    } else if (1e-4..1e7).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The header comment shared by both engines' scripts.
pub(crate) fn header(engine: Engine, scene: &Scene, p: &DeckParams) -> String {
    let mut h = String::new();
    h.push_str(&format!(
        "# {engine} deck generated by nutcracker {} from scene `{}` (hash {})\n",
        crate::VERSION,
        scene.name,
        scene.hash
    ));
    h.push_str(
        "# Frictionless linear spring-dashpot; damping from the restitution by the closed form.\n",
    );
    for l in p.header_lines() {
        h.push_str(&format!("# {l}\n"));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::init::initial_state;

    pub(crate) fn scene(text: &str) -> Scene {
        Scene::from_str(text, "test.toml", &[]).unwrap()
    }

    #[test]
    fn closed_form_inverts() {
        for &e in &[0.05, 0.3, 0.5, 0.7, 0.9, 0.98, 0.999, 1.0] {
            let b = damping_ratio(e);
            assert!((0.0..1.0).contains(&b));
            assert!((restitution_from_ratio(b) - e).abs() < 1e-12, "e = {e}");
        }
        assert_eq!(damping_ratio(1.0), 0.0);
        assert!(damping_ratio(1.0).is_sign_positive());
        // γ m_eff = η, and t_c reduces to π sqrt(m/k) without damping.
        let (kn, m) = (1e5, 0.75);
        let e = 0.7;
        assert!((gamma_mass_velocity(e, kn, m) * m - eta_velocity(e, kn, m)).abs() < 1e-9);
        assert!((contact_time(1.0, kn, m) - PI * (m / kn).sqrt()).abs() < 1e-15);
        assert_eq!(reduced_mass(1.0, 2.0), 2.0 / 3.0);
    }

    #[test]
    fn closed_form_matches_integrated_oscillator() {
        // Integrate m x'' = -k x - η x' through a contact and compare e and t_c.
        for &e in &[0.5, 0.9] {
            let (kn, m) = (1e4, 0.5);
            let eta = eta_velocity(e, kn, m);
            let h = contact_time(e, kn, m) / 1e5;
            let (mut x, mut v, mut t) = (0.0f64, -1.0f64, 0.0);
            // x < 0 is compression; the contact ends when the spring is back to zero.
            loop {
                let a = (-kn * x - eta * v) / m;
                v += a * h;
                x += v * h;
                t += h;
                if x >= 0.0 {
                    break;
                }
            }
            assert!((v - e).abs() < 1e-3, "e {e}: got {v}");
            assert!((t / contact_time(e, kn, m) - 1.0).abs() < 1e-3);
        }
    }

    const ONE: &str = r#"
version = 1
name = "one"
gravity = 1.0
[box]
width = 10.0
[floor]
waveform = "biparabolic"
amplitude = 0.01
omega = 100.0
restitution = 0.9
[[species]]
name = "A"
count = 5
diameter = 1.0
mass = 1.0
restitution = 0.9
[run]
warmup = 1.0
sampling = 2.0
interval = 0.1
[dem]
kn = 1e6
steps_per_contact = 50
"#;

    #[test]
    fn params_of_a_moving_floor() {
        let s = scene(ONE);
        let p = DeckParams::new(&s, &initial_state(&s), false).unwrap();
        assert_eq!(p.pairs.len(), 1);
        assert_eq!(p.walls.len(), 1);
        assert!(p.dt <= p.t_c_min / 50.0 * (1.0 + 1e-12));
        assert_eq!(p.interval_steps as f64 * p.dt, 0.1);
        assert_eq!(p.warmup_steps, 10 * p.interval_steps);
        assert_eq!(p.sampling_steps, 20 * p.interval_steps);
        assert_eq!(p.n_frames, 21);
        let r = p.tc_over_period.unwrap();
        assert!(r > 0.0 && r < 0.1, "{r}");
        // Peak floor speed of a bi-parabolic floor: 8A/T.
        assert!(p.v_char >= 8.0 * 0.01 / (2.0 * PI / 100.0));
        assert!(p.to_string().contains("floor 1"));
    }

    #[test]
    fn refuses_a_soft_floor_unless_forced() {
        let s = Scene::from_str(ONE, "t", &["dem.kn=1e3".into()]).unwrap();
        let st = initial_state(&s);
        let err = DeckParams::new(&s, &st, false).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, EngineError::FloorUnresolved { .. }), "{msg}");
        assert!(msg.contains("T/10") && msg.contains("6.2832e-2"), "{msg}");
        assert!(DeckParams::new(&s, &st, true).is_ok());
        // A static floor has no period: the same soft kn is accepted.
        let s = Scene::from_str(
            ONE,
            "t",
            &[
                "dem.kn=1e3".into(),
                "floor.waveform=static".into(),
                "floor.amplitude=0".into(),
            ],
        )
        .unwrap();
        assert!(DeckParams::new(&s, &initial_state(&s), false).is_ok());
    }

    #[test]
    fn refuses_coarse_steps_unless_forced() {
        let s = Scene::from_str(ONE, "t", &["dem.steps_per_contact=10".into()]).unwrap();
        let st = initial_state(&s);
        let err = DeckParams::new(&s, &st, false).unwrap_err();
        assert!(
            matches!(err, EngineError::ContactsUnresolved { .. }),
            "{err}"
        );
        assert!(err.to_string().contains("t_c/20"), "{err}");
        assert!(DeckParams::new(&s, &st, true).is_ok());
    }

    #[test]
    fn number_format_round_trips() {
        for &x in &[
            0.0,
            1.0,
            0.1,
            1e-5,
            123456.789,
            1e7,
            3.0e-12,
            -2.5,
            1.0 / 3.0,
        ] {
            let s = fnum(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(fnum(1e6), "1000000");
        assert_eq!(fnum(1e-5), "1e-5");
    }
}
