//! Property tests (proptest): the scene parser, `--set`, and the dump and log parsers
//! never panic on arbitrary or mutated input and report errors in one line; the event
//! engine keeps disks apart, conserves x momentum, and conserves energy when elastic,
//! on random small scenes. Cases are few so that the suite stays fast; a long run is
//! `PROPTEST_CASES=100000 cargo test --test integration props::` (reference/robustness.md).

use nutcracker::engine::{self, SimOptions};
use nutcracker::engines::{self, runner, Engine, GenOptions};
use nutcracker::observe::dump::{parse_dump_str, DumpBox, DumpWriter, ParseOptions};
use nutcracker::observe::Frame;
use nutcracker::scene::Scene;
use proptest::prelude::*;
use proptest::test_runner::Config;

fn cases(default: u32) -> Config {
    let n = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    // A fixed seed, so CI runs the same cases every time (same code → same verdict);
    // PROPTEST_RNG_SEED=<u64> explores other cases, as the long fuzzing runs did.
    let seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_261_212);
    Config {
        cases: n,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        ..Config::default()
    }
}

fn reference_scene_texts() -> Vec<String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    names
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect()
}

/// Fragments that tend to break parsers and validators.
const NASTY: &[&str] = &[
    "-1",
    "0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "1.5",
    "\"x\"",
    "[]",
    "{}",
    "true",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "1e-320",
    "[[species]]",
    "=",
    "\n",
    "#",
    "\"",
    "'''",
    "[box]",
    "[floor]",
    "count = ",
    "ITEM: ",
    "ITEM: ATOMS id type x y vx vy",
    "ITEM: NUMBER OF ATOMS",
    "ITEM: TIMESTEP",
    "1 1 ",
    "Step",
    "Loop time",
    "ERROR",
    "é",
    "\u{0}",
    "\r\n",
    " ",
    "4294967296",
];

#[derive(Clone, Debug)]
enum Edit {
    Delete(f64, usize),
    Insert(f64, usize),
    InsertText(f64, String),
    DropLine(f64),
    DupLine(f64),
    Truncate(f64),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0f64, 1..20usize).prop_map(|(p, n)| Edit::Delete(p, n)),
        (0.0..1.0f64, 0..NASTY.len()).prop_map(|(p, k)| Edit::Insert(p, k)),
        (0.0..1.0f64, "[ -~\n]{0,12}").prop_map(|(p, s)| Edit::InsertText(p, s)),
        (0.0..1.0f64).prop_map(Edit::DropLine),
        (0.0..1.0f64).prop_map(Edit::DupLine),
        (0.0..1.0f64).prop_map(Edit::Truncate),
    ]
}

/// Char-boundary position at fraction `p` of `s`.
fn at(s: &str, p: f64) -> usize {
    let mut i = ((s.len() as f64) * p) as usize;
    i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut s = text.to_string();
    for e in edits {
        match e {
            Edit::Delete(p, n) => {
                let i = at(&s, *p);
                let j = at(&s, ((i + n) as f64 / s.len().max(1) as f64).min(1.0)).max(i);
                s.replace_range(i..j, "");
            }
            Edit::Insert(p, k) => {
                let i = at(&s, *p);
                s.insert_str(i, NASTY[*k]);
            }
            Edit::InsertText(p, t) => {
                let i = at(&s, *p);
                s.insert_str(i, t);
            }
            Edit::DropLine(p) | Edit::DupLine(p) => {
                let mut lines: Vec<&str> = s.lines().collect();
                if !lines.is_empty() {
                    let k = ((lines.len() as f64 * p) as usize).min(lines.len() - 1);
                    if matches!(e, Edit::DropLine(_)) {
                        lines.remove(k);
                    } else {
                        lines.insert(k, lines[k]);
                    }
                }
                s = lines.join("\n");
            }
            Edit::Truncate(p) => {
                let i = at(&s, *p);
                s.truncate(i);
            }
        }
    }
    s
}

/// The scene parser's contract: no panic; an error is one line; an accepted scene
/// satisfies the documented invariants.
fn check_scene(text: &str, sets: &[String]) -> Result<(), TestCaseError> {
    match Scene::from_str(text, "fuzz.toml", sets) {
        Err(e) => {
            let m = e.to_string();
            prop_assert!(!m.contains('\n'), "multi-line error: {m:?}");
            prop_assert!(!m.is_empty());
        }
        Ok(s) => {
            prop_assert!(!s.species.is_empty());
            prop_assert!(s.species.iter().all(|p| p.count > 0
                && p.diameter > 0.0
                && p.mass > 0.0
                && p.restitution > 0.0
                && p.restitution <= 1.0));
            prop_assert!(s.width.is_finite() && s.width > s.max_diameter());
            prop_assert!(s.n_total() >= s.species.len());
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn scene_parser_survives_arbitrary_text(text in "[\\[\\]a-z_=.\"0-9 \n#-]{0,300}") {
        check_scene(&text, &[])?;
    }

    #[test]
    fn scene_parser_survives_any_string(text in any::<String>()) {
        check_scene(&text, &[])?;
    }

    #[test]
    fn scene_parser_survives_mutated_scenes(k in 0..5usize, edits in prop::collection::vec(edit(), 1..5)) {
        let texts = reference_scene_texts();
        let text = apply(&texts[k % texts.len()], &edits);
        check_scene(&text, &[])?;
    }

    #[test]
    fn set_parsing_survives_anything(
        keys in prop::collection::vec(
            prop::collection::vec(prop_oneof![
                Just("box".to_string()), Just("width".to_string()), Just("species".to_string()),
                Just("A".to_string()), Just("B".to_string()), Just("0".to_string()),
                Just("9".to_string()), Just("mass".to_string()), Just("count".to_string()),
                Just("floor".to_string()), Just("run".to_string()), Just("pair".to_string()),
                Just("".to_string()), "[a-z0-9_\\[\\]]{0,6}",
            ], 1..4),
            1..4),
        vals in prop::collection::vec(prop_oneof![
            (0..NASTY.len()).prop_map(|k| NASTY[k].to_string()),
            "[ -~]{0,10}",
            any::<f64>().prop_map(|v| v.to_string()),
            any::<i64>().prop_map(|v| v.to_string()),
        ], 4),
        sep in prop::bool::ANY,
    ) {
        let texts = reference_scene_texts();
        let sets: Vec<String> = keys
            .iter()
            .zip(&vals)
            .map(|(k, v)| if sep { format!("{}={v}", k.join(".")) } else { k.join(".") + v })
            .collect();
        check_scene(&texts[1], &sets)?;
        if let Err(e) = Scene::from_str(&texts[1], "fuzz.toml", &sets) {
            // The reference scene itself is valid: any failure is an override's.
            let m = e.to_string();
            prop_assert!(m.starts_with("--set "), "not blamed on --set: {m}");
        }
    }
}

/// A valid dump of a few frames of a small scene, as the observe stage writes it.
fn valid_dump() -> (String, Scene) {
    let s = Scene::from_str(
        &reference_scene_texts()[1],
        "fig1b",
        &["species.A.count=5".into(), "species.B.count=2".into()],
    )
    .unwrap();
    let mut f = engine::init::initial_state(&s);
    let mut w = DumpWriter::new(Vec::new(), &s);
    for k in 0..3 {
        f.t = k as f64 * 0.5;
        w.write_frame(k as u64 * 100, &f, &DumpBox::for_scene(&s, &f))
            .unwrap();
    }
    (String::from_utf8(w.into_inner()).unwrap(), s)
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn dump_parsers_survive_mutated_dumps(edits in prop::collection::vec(edit(), 0..5), strict in prop::bool::ANY) {
        let (good, s) = valid_dump();
        let text = apply(&good, &edits);
        let opts = ParseOptions {
            n_atoms: strict.then_some(7),
            n_species: strict.then_some(2),
            dt: Some(0.01),
            ..ParseOptions::default()
        };
        match parse_dump_str(&text, "fuzz.dump", &opts) {
            Err(e) => prop_assert!(!e.to_string().contains('\n'), "{e}"),
            Ok(d) => {
                prop_assert_eq!(d.frames.len(), d.timesteps.len());
                for f in &d.frames {
                    prop_assert!(f.x.len() == f.z.len() && f.z.len() == f.vz.len());
                    if strict {
                        prop_assert_eq!(f.len(), 7);
                    }
                }
            }
        }
        if edits.is_empty() {
            prop_assert!(parse_dump_str(&text, "ok.dump", &opts).is_ok());
        }
        // The runner's reader, on the same text and on the deck's expectations.
        let _ = runner::read_dump(&text);
        let deck = engines::generate(Engine::Lammps, &s, &GenOptions { force: true }).unwrap();
        let _ = runner::frames_from_dump(&text, &deck);
    }

    #[test]
    fn dump_parsers_survive_any_string(text in any::<String>()) {
        if let Err(e) = parse_dump_str(&text, "fuzz.dump", &ParseOptions::default()) {
            prop_assert!(!e.to_string().contains('\n'), "{e}");
        }
        let _ = runner::read_dump(&text);
    }

    #[test]
    fn log_parser_survives_anything(
        lines in prop::collection::vec(prop_oneof![
            (0..NASTY.len()).prop_map(|k| NASTY[k].to_string()),
            "[ -~]{0,30}",
            (any::<u64>(), any::<f64>()).prop_map(|(a, b)| format!("{a} 6 {b}")),
            Just("Step Atoms KinEng".to_string()),
            Just("Loop time of 1 on 1 procs".to_string()),
        ], 0..30),
    ) {
        let text = lines.join("\n");
        let steps = runner::thermo_steps(&text);
        // Every step reported was a line's leading integer.
        for s in &steps {
            prop_assert!(text.contains(&s.to_string()));
        }
    }
}

/// Found by the long property run: a NUMBER OF ATOMS of 10¹² sized an allocation and
/// aborted the process; it must be a short-frame error.
#[test]
fn absurd_atom_count_is_an_error_not_an_abort() {
    let text = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n300647710769\nITEM: BOX BOUNDS pp fm pp\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y vx vy\n1 1 0.5 1 2 3\n";
    let e = parse_dump_str(text, "big.dump", &ParseOptions::default()).unwrap_err();
    assert!(e.to_string().contains("big.dump"), "{e}");
    assert!(runner::read_dump(text).is_err());
}

/// Every input under fuzz/regressions/TARGET/ (crashes the fuzzers found, since fixed)
/// goes through its target's parser again and must fail or pass cleanly.
#[test]
fn fuzz_regressions_stay_fixed() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/regressions");
    let mut seen = 0;
    for target in ["scene", "set", "dump", "log"] {
        let Ok(rd) = std::fs::read_dir(root.join(target)) else {
            continue;
        };
        for e in rd {
            let bytes = std::fs::read(e.unwrap().path()).unwrap();
            let text = String::from_utf8_lossy(&bytes);
            seen += 1;
            match target {
                "scene" => check_scene(&text, &[]).unwrap(),
                "set" => {
                    let sets: Vec<String> = text.split('\n').map(str::to_string).collect();
                    check_scene(&reference_scene_texts()[1], &sets).unwrap()
                }
                "dump" => {
                    if let Err(e) = parse_dump_str(&text, "r.dump", &ParseOptions::default()) {
                        assert!(!e.to_string().contains('\n'));
                    }
                    let _ = runner::read_dump(&text);
                }
                _ => {
                    let _ = runner::thermo_steps(&text);
                }
            }
        }
    }
    assert!(
        seen >= 1,
        "no regression inputs found under {}",
        root.display()
    );
}

// ---- the event engine ------------------------------------------------------------------

#[derive(Clone, Debug)]
struct Sp {
    count: usize,
    diameter: f64,
    mass: f64,
    restitution: f64,
}

fn species() -> impl Strategy<Value = Sp> {
    (
        1..25usize,
        0.5..2.0f64,
        0.2..5.0f64,
        prop_oneof![Just(1.0), 0.2..1.0f64],
    )
        .prop_map(|(count, diameter, mass, restitution)| Sp {
            count,
            diameter,
            mass,
            restitution,
        })
}

fn species_toml(sp: &[Sp]) -> String {
    sp.iter()
        .enumerate()
        .map(|(k, s)| {
            format!(
                "[[species]]\nname = \"S{k}\"\ncount = {}\ndiameter = {}\nmass = {}\nrestitution = {}\n",
                s.count, s.diameter, s.mass, s.restitution
            )
        })
        .collect()
}

fn strict() -> SimOptions {
    SimOptions {
        check_every: 500,
        strict: true,
        ..SimOptions::default()
    }
}

/// Σ m |v| of a frame: the scale momentum round-off is measured against.
fn momentum_scale(s: &Scene, f: &Frame) -> f64 {
    (0..f.len())
        .map(|i| s.species[f.species[i] as usize].mass * f.vx[i].hypot(f.vz[i]))
        .sum::<f64>()
        .max(1e-300)
}

/// Found by the long property run: with 4 cells per side (2 disks of σ = 0.5 in a 2 × 2
/// periodic box) partners in neighbouring cells can be half a box apart, the minimum
/// image picks the wrong copy and the disks overlapped by 0.3σ after ~60 events. Such
/// boxes are now refused with a message; 5 cells per side and more run clean.
/// Robustness finding (3): two inelastic disks alone in a periodic box cool for ever,
/// their collision intervals grow geometrically, and an event-count-limited run drives
/// the clock to ~1e160 where positions have no digits left. The checker must name that,
/// not report the overlap it causes; and to a finite time the same gas runs clean.
#[test]
fn a_cooled_undriven_gas_is_refused_by_the_clock_guard() {
    let text = "version = 1\nname = \"cool\"\n[box]\nwidth = 6.0\nheight = 6.0\ntop = \"periodic\"\n[[species]]\nname = \"A\"\ncount = 2\ndiameter = 1.0\nmass = 1.0\nrestitution = 0.5\n[init]\nseed = 3\ntemperature = 1.0\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n";
    let s = Scene::from_str(text, "cool", &[]).unwrap();
    let f0 = engine::init::initial_state(&s);
    let mut sim = engine::build(&s, &f0, strict()).unwrap();
    let e = sim
        .run_events(50_000)
        .expect_err("50 000 events of a cooling pair should exhaust the clock");
    let msg = e.to_string();
    assert!(msg.contains("lost its precision"), "{msg}");
    let mut sim = engine::build(&s, &f0, strict()).unwrap();
    sim.run_until(1e4, &mut |_| {}).unwrap();
    assert!(sim.check().unwrap() <= 1e-9);
}

#[test]
fn tiny_periodic_boxes_are_refused_and_five_cells_run_clean() {
    let scene = |side: f64, seed: u64| {
        let text = format!(
            "version = 1\nname = \"p\"\n[box]\nwidth = {side}\nheight = {side}\ntop = \"periodic\"\n[[species]]\nname = \"A\"\ncount = 2\ndiameter = 0.5\nmass = 0.2\nrestitution = 1.0\n[init]\nseed = {seed}\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n"
        );
        Scene::from_str(&text, "tiny", &[]).unwrap()
    };
    let opts = || SimOptions {
        check_every: 1,
        strict: true,
        ..SimOptions::default()
    };
    for side in [1.6, 2.0, 2.4] {
        let s = scene(side, 1);
        let e = engine::build(&s, &engine::init::initial_state(&s), opts())
            .err()
            .unwrap_or_else(|| panic!("a {side} box (< 5 cells) was accepted"));
        assert!(
            e.to_string().contains("at least 5 largest diameters"),
            "{e}"
        );
    }
    let mut failing = Vec::new();
    for side in [2.5, 2.8, 3.2] {
        for seed in 1..=10 {
            let s = scene(side, seed);
            let mut sim = engine::build(&s, &engine::init::initial_state(&s), opts()).unwrap();
            if let Err(e) = sim.run_events(20_000) {
                failing.push(format!("side {side} seed {seed}: {e}"));
            }
        }
    }
    assert!(
        failing.is_empty(),
        "{} of 30 runs failed:\n{}",
        failing.len(),
        failing.join("\n")
    );
}

proptest! {
    #![proptest_config(cases(12))]

    /// Periodic box, no gravity, packing fraction up to about 0.6: no overlap; both
    /// momentum components conserved; kinetic energy conserved when all is elastic.
    #[test]
    fn periodic_gas_keeps_disks_apart_and_conserves(
        sp in prop::collection::vec(species(), 1..3),
        phi in 0.05..0.6f64,
        seed in 0..1000u64,
        elastic in prop::bool::ANY,
    ) {
        let mut sp = sp;
        if elastic {
            sp.iter_mut().for_each(|s| s.restitution = 1.0);
        }
        let n: usize = sp.iter().map(|s| s.count).sum();
        let area: f64 = sp.iter().map(|s| s.count as f64 * std::f64::consts::FRAC_PI_4 * s.diameter.powi(2)).sum();
        let dmax = sp.iter().map(|s| s.diameter).fold(0.0, f64::max);
        // At least the lattice the initial state needs (spacing 1.05 σ_max).
        // The engine refuses fewer than 5 cells per side
        // (tiny_periodic_boxes_are_refused_and_five_cells_run_clean).
        let side = (area / phi)
            .sqrt()
            .max(((n as f64).sqrt().ceil() + 1.0) * 1.05 * dmax)
            .max(5.5 * dmax);
        let text = format!(
            "version = 1\nname = \"p\"\n[box]\nwidth = {side}\nheight = {side}\ntop = \"periodic\"\n{}[collapse]\ntc = 1e-4\n[init]\nseed = {seed}\ntemperature = 1.0\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n",
            species_toml(&sp)
        );
        let s = Scene::from_str(&text, "prop", &[]).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let f0 = engine::init::initial_state(&s);
        let mut sim = engine::build(&s, &f0, strict()).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let (px0, pz0) = sim.momentum();
        let (k0, _) = sim.energy();
        let scale = momentum_scale(&s, &f0);
        // To a fixed time, not a fixed event count: an undriven inelastic gas cools, its
        // collision intervals grow geometrically, and after enough events the clock
        // reaches ~1e160 where positions have no digits left (found by the long run).
        sim.run_until(200.0, &mut |_| {}).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let worst = sim.check().map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(worst <= 1e-9 && sim.stats().max_overlap <= 1e-9, "overlap {worst}");
        let (px, pz) = sim.momentum();
        prop_assert!((px - px0).abs() <= 1e-9 * scale, "px {px0} -> {px}");
        prop_assert!((pz - pz0).abs() <= 1e-9 * scale, "pz {pz0} -> {pz}");
        if elastic {
            let (k, _) = sim.energy();
            prop_assert!((k - k0).abs() <= 1e-9 * k0, "kinetic energy {k0} -> {k}");
        }
        if n >= 4 && phi > 0.2 {
            prop_assert!(sim.stats().events.pair > 0, "nothing collided");
        }
    }

    /// Gravity over a static, sine or bi-parabolic floor, inelastic disks: no overlap,
    /// nobody below the floor, x momentum conserved (smooth disks, flat floor).
    #[test]
    fn floor_scenes_keep_disks_apart_and_conserve_x_momentum(
        sp in prop::collection::vec(species(), 1..3),
        width in 8.0..30.0f64,
        waveform in 0..3usize,
        floor_e in prop_oneof![Just(1.0), 0.5..1.0f64],
        amp in 0.005..0.1f64,
        omega in 5.0..100.0f64,
        seed in 0..1000u64,
    ) {
        let wf = ["static", "sine", "biparabolic"][waveform];
        // The periodic x direction needs 5 cells of the largest diameter
        // (tiny_periodic_boxes_are_refused_and_five_cells_run_clean).
        let dmax = sp.iter().map(|s| s.diameter).fold(0.0, f64::max);
        let width = width.max(5.5 * dmax);
        let motion = if wf == "static" { String::new() } else { format!("amplitude = {amp}\nomega = {omega}\n") };
        let text = format!(
            "version = 1\nname = \"f\"\ngravity = 1.0\n[box]\nwidth = {width}\n[floor]\nwaveform = \"{wf}\"\n{motion}restitution = {floor_e}\n{}[collapse]\ntc = 1e-4\n[init]\nseed = {seed}\ntemperature = 1.0\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n",
            species_toml(&sp)
        );
        let s = match Scene::from_str(&text, "prop", &[]) {
            Ok(s) => s,
            // Too many disks for the width is a refusal, not a failure.
            Err(_) => return Err(TestCaseError::reject("the disks do not fit the width")),
        };
        let f0 = engine::init::initial_state(&s);
        let mut sim = engine::build(&s, &f0, strict()).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let (px0, _) = sim.momentum();
        let scale = momentum_scale(&s, &f0);
        sim.run_events(20_000).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let worst = sim.check().map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(worst <= 1e-9, "overlap {worst}");
        let (px, _) = sim.momentum();
        prop_assert!((px - px0).abs() <= 1e-9 * scale, "px {px0} -> {px}");
        let f = sim.frame();
        let a = s.floor.as_ref().unwrap().amplitude;
        for i in 0..f.len() {
            let r = 0.5 * s.species[f.species[i] as usize].diameter;
            prop_assert!(f.z[i] >= -a + r - 1e-9, "disk {i} at z = {} below the floor", f.z[i]);
        }
    }
}

/// The inline cell slots (small grids) and the plain cell lists (large grids) are two
/// indexes of the same cells: both must run clean under the strict checker (which also
/// checks that the index is consistent), here on grids small enough for either. The
/// mixture's 2.5σ cells hold more than four small disks, so the slots' overflow path
/// runs too; the dense box fills σ-cells with up to four.
#[test]
fn cell_slots_and_cell_lists_both_run_clean() {
    let large = Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("reference/scenes/stress-large.toml"),
        &[],
    )
    .unwrap();
    let dense = Scene::from_str(
        "version = 1\nname = \"dense\"\n[box]\nwidth = 26.0\nheight = 26.0\ntop = \"periodic\"\n[[species]]\nname = \"A\"\ncount = 600\ndiameter = 1.0\nmass = 1.0\nrestitution = 1.0\n[init]\nseed = 4\nspacing = 1.0\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n",
        "dense",
        &[],
    )
    .unwrap();
    for s in [&large, &dense] {
        let f0 = engine::init::initial_state(s);
        let mut rates = Vec::new();
        for slots in [true, false] {
            let opts = SimOptions {
                check_every: 1000,
                strict: true,
                cell_slots: Some(slots),
                ..SimOptions::default()
            };
            let mut sim = engine::build(s, &f0, opts).unwrap();
            sim.run_events(200_000)
                .unwrap_or_else(|e| panic!("{} with slots {slots}: {e}", s.name));
            assert!(sim.check().unwrap() <= 1e-9);
            let st = sim.stats();
            rates.push(st.collisions as f64 / st.events.total() as f64);
        }
        // The same dynamics: the same share of the events are collisions.
        assert!(
            (rates[0] / rates[1] - 1.0).abs() < 0.05,
            "{}: collisions per event {rates:?}",
            s.name
        );
    }
}

proptest! {
    #![proptest_config(cases(32))]

    /// Issue 18: the event roots must hold at every scale of gravity and speed, not just
    /// near g ~ v² / σ. g from 1e-30 to 1e6 and speeds from 1e-12 to 1e6 (log-uniform;
    /// the floor's speed Aω and the TC time scale with them) over static, sine and
    /// bi-parabolic floors, elastic or not: the strict checker must find no overlap and
    /// nobody below the floor. The cell-crossing root (v_z + √(v_z² + 2gΔz))/g cancelled
    /// for 2gΔz ≪ v_z²: with g ≤ 1e-18 and v ~ 1 disks never left their cell downwards and
    /// passed through those below (overlaps up to 0.4σ); this property finds that.
    #[test]
    fn event_roots_hold_over_scales_of_gravity_and_speed(
        sp in prop::collection::vec(species(), 1..3),
        log_g in -30.0..6.0f64,
        log_v in -12.0..6.0f64,
        waveform in 0..3usize,
        floor_e in prop_oneof![Just(1.0), 0.5..1.0f64],
        seed in 0..1000u64,
    ) {
        let (g, v) = (10f64.powf(log_g), 10f64.powf(log_v));
        let wf = ["static", "sine", "biparabolic"][waveform];
        let dmax = sp.iter().map(|s| s.diameter).fold(0.0, f64::max);
        let width = (10.0f64).max(5.5 * dmax);
        let amp = 0.01;
        let motion = if wf == "static" {
            String::new()
        } else {
            format!("amplitude = {amp}\nomega = {:e}\n", v / amp)
        };
        // The TC model's t_c as a small part of the shorter of the flight and fall times,
        // so that inelastic disks neither collapse nor turn elastic wholesale.
        let tc = 1e-4 * (1.0 / v).min((1.0 / g).sqrt());
        let text = format!(
            "version = 1\nname = \"scales\"\ngravity = {g:e}\n[box]\nwidth = {width}\n[floor]\nwaveform = \"{wf}\"\n{motion}restitution = {floor_e}\n{}[collapse]\ntc = {tc:e}\n[init]\nseed = {seed}\ntemperature = {:e}\n[run]\nwarmup = 0.0\nsampling = 1.0\ninterval = 0.1\nblocks = 2\n",
            species_toml(&sp),
            v * v
        );
        let s = match Scene::from_str(&text, "prop", &[]) {
            Ok(s) => s,
            Err(_) => return Err(TestCaseError::reject("the disks do not fit the width")),
        };
        let f0 = engine::init::initial_state(&s);
        let mut sim = engine::build(&s, &f0, strict())
            .map_err(|e| TestCaseError::fail(format!("g {g:e} v {v:e} {wf}: {e}")))?;
        sim.run_events(5_000)
            .map_err(|e| TestCaseError::fail(format!("g {g:e} v {v:e} {wf}: {e}")))?;
        let worst = sim.check().map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(worst <= 1e-9 && sim.stats().max_overlap <= 1e-9, "overlap {worst}");
        let f = sim.frame();
        let a = s.floor.as_ref().unwrap().amplitude;
        for i in 0..f.len() {
            let r = 0.5 * s.species[f.species[i] as usize].diameter;
            prop_assert!(f.z[i] >= -a + r - 1e-9, "disk {i} at z = {} below the floor", f.z[i]);
        }
    }
}
