//! Tests that run the real engines. Each skips with a printed reason when the engine is
//! missing and `CI` is unset, and fails when `CI` is set.

use super::testutil::*;
use super::*;
use std::time::Duration;

/// Periodic box (no floor, no gravity) with species A (σ = 1, m = 1) and B (σ = 1.5,
/// m = 2), all restitutions `alpha`.
fn pair_scene(alpha: f64, steps_per_contact: f64) -> Scene {
    scene(&format!(
        r#"
version = 1
name = "heads"
[box]
width = 20.0
height = 12.0
top = "periodic"
[[species]]
name = "A"
count = 3
diameter = 1.0
mass = 1.0
restitution = {alpha}
[[species]]
name = "B"
count = 3
diameter = 1.5
mass = 2.0
restitution = {alpha}
[init]
temperature = 0.0
[run]
warmup = 0.0
sampling = 0.5
interval = 0.025
blocks = 2
[dem]
kn = 1e5
steps_per_contact = {steps_per_contact}
"#
    ))
}

/// Three head-on collisions along x, one per species pair, in rows far apart:
/// A–A at y = 2, B–B at y = 5, A–B at y = 8; each pair approaches at relative speed 2
/// from a gap of 0.2.
fn heads_on(scene: &Scene) -> (Frame, Vec<(usize, usize)>) {
    heads_on_gap(scene, 0.2)
}

fn heads_on_gap(scene: &Scene, gap: f64) -> (Frame, Vec<(usize, usize)>) {
    let r = |k: usize| 0.5 * scene.species[k].diameter;
    let mut f = Frame::default();
    let mut pairs = Vec::new();
    for (row, (a, b)) in [(0usize, 0usize), (1, 1), (0, 1)].into_iter().enumerate() {
        let y = 2.0 + 3.0 * row as f64;
        let x0 = 5.0;
        let x1 = x0 + r(a) + r(b) + gap;
        for (sp, x, v) in [(a, x0, 1.0), (b, x1, -1.0)] {
            f.species.push(sp as u8);
            f.x.push(x);
            f.z.push(y);
            f.vx.push(v);
            f.vz.push(0.0);
        }
        pairs.push((2 * row, 2 * row + 1));
    }
    (f, pairs)
}

fn opts<'a>() -> RunOptions<'a> {
    RunOptions {
        timeout: Duration::from_secs(60),
        ..RunOptions::default()
    }
}

#[test]
fn two_disk_restitution_both_engines() {
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        for alpha in [0.5, 0.7, 0.9, 0.98] {
            let s = pair_scene(alpha, 50.0);
            let (state, pairs) = heads_on(&s);
            let res = run_with_state(engine, &s, &state, opts()).unwrap();
            let (first, last) = (&res.frames[0], res.frames.last().unwrap());
            assert_eq!(first.t, 0.0);
            for &(i, j) in &pairs {
                let m = |k: usize| s.species[first.species[k] as usize].mass;
                let e = -(last.vx[j] - last.vx[i]) / (first.vx[j] - first.vx[i]);
                eprintln!(
                    "{engine} alpha {alpha} pair {}-{}: e = {e:.4}",
                    s.species[first.species[i] as usize].name,
                    s.species[first.species[j] as usize].name
                );
                assert!(
                    (e - alpha).abs() < 0.01,
                    "{engine}: alpha {alpha}, species {}-{}: measured {e}",
                    first.species[i],
                    first.species[j]
                );
                // Masses are what the scene says: momentum is conserved with them.
                let p0 = m(i) * first.vx[i] + m(j) * first.vx[j];
                let p1 = m(i) * last.vx[i] + m(j) * last.vx[j];
                assert!((p1 - p0).abs() < 1e-6, "{engine}: momentum {p0} -> {p1}");
                // Head-on and frictionless: no motion out of the line.
                assert!(last.vz[i].abs() < 1e-12 && last.vz[j].abs() < 1e-12);
            }
            assert!(res.meta.engine_version.starts_with(match engine {
                Engine::Lammps => "LAMMPS",
                Engine::Liggghts => "LIGGGHTS",
            }));
            assert!(res.meta.dir.is_none(), "the temporary directory is removed");
        }
    }
}

/// Elastic head-on contacts sampled every 4 steps through the contact: the kinetic energy
/// dips by up to the whole relative part while the spring holds it, and kinetic plus the
/// frames' `stored` energy stays the initial energy (to the Verlet error), so the
/// temperatures that count `stored` see a contact as the hard-disk limit does.
#[test]
fn stored_energy_closes_the_energy_of_contacts_both_engines() {
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        let mut s = pair_scene(1.0, 50.0);
        s.run.interval = 5e-4;
        s.run.sampling = 0.2;
        let (state, pairs) = heads_on(&s);
        let res = run_with_state(engine, &s, &state, opts()).unwrap();
        for &(i, j) in &pairs {
            let m = |k: usize| s.species[state.species[k] as usize].mass;
            let kin = |f: &Frame, k: usize| 0.5 * m(k) * (f.vx[k].powi(2) + f.vz[k].powi(2));
            let e0 = kin(&state, i) + kin(&state, j);
            let (mut worst, mut held) = (0.0f64, 0.0f64);
            for f in &res.frames {
                let k = kin(f, i) + kin(f, j);
                let st = f.stored[i] + f.stored[j];
                held = held.max(st / e0);
                worst = worst.max(((k + st) - e0).abs() / e0);
            }
            eprintln!("{engine} pair {i}-{j}: stored up to {held:.3} of E, |K + stored − E| ≤ {worst:.2e} E");
            assert!(
                held > 0.3,
                "{engine}: the contact was sampled (stored {held})"
            );
            assert!(
                worst < 2e-3,
                "{engine}: kinetic + stored off by {worst} of E"
            );
        }
        // The run's record: A's and B's mean stored fraction is positive.
        assert!(res.meta.stored_fraction.iter().all(|&f| f > 0.0));
    }
}

/// Two disks of unequal mass dropped (no gravity) on a static floor of restitution 0.7.
fn floor_scene(waveform: &str) -> Scene {
    scene(&floor_scene_text(waveform))
}

fn floor_scene_text(waveform: &str) -> String {
    let amp = if waveform == "static" {
        ""
    } else {
        "amplitude = 0.01\nomega = 100.0\n"
    };
    format!(
        r#"
version = 1
name = "drop"
[box]
width = 12.0
[floor]
waveform = "{waveform}"
{amp}restitution = 0.7
[[species]]
name = "A"
count = 1
diameter = 1.0
mass = 1.0
restitution = 1.0
[[species]]
name = "B"
count = 1
diameter = 1.5
mass = 2.0
restitution = 1.0
[init]
temperature = 0.0
[run]
warmup = 0.0
sampling = 0.5
interval = 0.025
blocks = 2
[dem]
kn = 1e6
steps_per_contact = 50
"#
    )
}

#[test]
fn floor_restitution_per_species_both_engines() {
    let s = floor_scene("static");
    let mut st = Frame::default();
    for (sp, x) in [(0u8, 3.0), (1u8, 8.0)] {
        st.species.push(sp);
        st.x.push(x);
        st.z.push(0.5 * s.species[sp as usize].diameter + 0.1);
        st.vx.push(0.0);
        st.vz.push(-1.0);
    }
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        let res = run_with_state(engine, &s, &st, opts()).unwrap();
        let last = res.frames.last().unwrap();
        for k in 0..2 {
            let e = last.vz[k];
            eprintln!("{engine} floor, species {k}: e = {e:.4}");
            assert!(
                (e - 0.7).abs() < 0.01,
                "{engine}: species {k}: floor e = {e}"
            );
        }
    }
}

#[test]
fn moving_floor_run_parses_completely() {
    let s = scene(MIX);
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        let mut seen = Vec::new();
        let mut cb = |p: Progress| seen.push(p.step);
        let o = RunOptions {
            progress: Some(&mut cb),
            ..opts()
        };
        let res = run(engine, &s, o).unwrap();
        let p = &res.meta.params;
        assert_eq!(res.frames.len(), p.n_frames);
        assert_eq!(
            seen.last().copied(),
            Some(p.total_steps),
            "{engine} progress"
        );
        let init = crate::scene::init::initial_state(&s);
        let a = s.floor.as_ref().unwrap().amplitude;
        for (k, f) in res.frames.iter().enumerate() {
            assert_eq!(f.len(), s.n_total());
            assert_eq!(f.species, init.species, "species kept in initial order");
            let t = (p.warmup_steps + k as u64 * p.interval_steps) as f64 * p.dt;
            assert!((f.t - t).abs() < 1e-12);
            for i in 0..f.len() {
                let r = 0.5 * s.species[f.species[i] as usize].diameter;
                // Above the floor's lowest position, less the expected overlap.
                assert!(
                    f.z[i] - r > -a - 2.0 * p.expected_overlap,
                    "{engine}: disk {i} at z = {} (r {r})",
                    f.z[i]
                );
                assert!(f.x[i] >= 0.0 && f.x[i] < s.width);
            }
        }
        // The floor feeds energy in: the packing keeps moving.
        let last = res.frames.last().unwrap();
        let ke: f64 = (0..last.len())
            .map(|i| last.vx[i].powi(2) + last.vz[i].powi(2))
            .sum();
        assert!(ke > 0.0 && ke.is_finite());
    }
}

#[test]
fn static_floor_trajectories_agree_between_engines() {
    // With a static floor the two engines integrate the same equations the same way.
    let s = scene_with(
        MIX,
        &["floor.waveform=static", "floor.amplitude=0", "run.warmup=0"],
    );
    if !Engine::ALL.iter().all(|&e| available(e)) {
        return;
    }
    let a = run(Engine::Lammps, &s, opts()).unwrap();
    let b = run(Engine::Liggghts, &s, opts()).unwrap();
    assert_eq!(a.frames.len(), b.frames.len());
    let (fa, fb) = (&a.frames[4], &b.frames[4]);
    let worst = (0..fa.len())
        .map(|i| (fa.z[i] - fb.z[i]).abs().max((fa.vz[i] - fb.vz[i]).abs()))
        .fold(0.0, f64::max);
    eprintln!(
        "static floor: largest difference at t = {}: {worst:.2e}",
        fa.t
    );
    assert!(worst < 1e-5, "engines differ by {worst}");
}

/// How the measured restitution converges with the timestep, over contact-onset phases
/// (run by hand: `cargo test --lib restitution_convergence -- --ignored --nocapture`).
#[test]
#[ignore]
fn restitution_convergence() {
    for spc in [50.0, 100.0, 200.0] {
        for alpha in [0.5, 0.7, 0.9, 0.98] {
            let s = pair_scene(alpha, spc);
            let mut worst: f64 = 0.0;
            for k in 0..10 {
                let (state, pairs) = heads_on_gap(&s, 0.2 + 0.00003 * k as f64);
                let res = run_with_state(Engine::Lammps, &s, &state, opts()).unwrap();
                let (first, last) = (&res.frames[0], res.frames.last().unwrap());
                for &(i, j) in &pairs {
                    let e = -(last.vx[j] - last.vx[i]) / (first.vx[j] - first.vx[i]);
                    worst = worst.max((e - alpha).abs());
                }
            }
            eprintln!("t_c/{spc} alpha {alpha}: worst |e - alpha| over 10 phases = {worst:.4}");
        }
    }
}

/// Two disks bouncing on a moving floor under gravity: the LAMMPS region moved by a
/// position variable and the LIGGGHTS mesh moved by the velocity variable must give the
/// same bounces over a few periods (catches a wrong sign or phase in either waveform).
#[test]
fn moving_floor_engines_agree_on_bounces() {
    if !Engine::ALL.iter().all(|&e| available(e)) {
        return;
    }
    for waveform in ["biparabolic", "sine"] {
        let s = scene_with(
            &floor_scene_text(waveform),
            &["gravity=1.0", "run.sampling=1.0", "collapse.tc=1e-4"],
        );
        let mut st = Frame::default();
        for (sp, x) in [(0u8, 3.0), (1u8, 8.0)] {
            st.species.push(sp);
            st.x.push(x);
            st.z.push(0.5 * s.species[sp as usize].diameter + 0.05);
            st.vx.push(0.0);
            st.vz.push(0.0);
        }
        let a = run_with_state(Engine::Lammps, &s, &st, opts()).unwrap();
        let b = run_with_state(Engine::Liggghts, &s, &st, opts()).unwrap();
        let mut worst: f64 = 0.0;
        let mut bounced = false;
        for (fa, fb) in a.frames.iter().zip(&b.frames) {
            for i in 0..2 {
                worst = worst.max((fa.z[i] - fb.z[i]).abs());
                bounced |= fa.vz[i] > 0.05;
            }
        }
        eprintln!("{waveform}: largest LAMMPS-LIGGGHTS height difference {worst:.2e}");
        assert!(bounced, "{waveform}: the floor launched nothing");
        assert!(worst < 1e-4, "{waveform}: engines differ by {worst}");
    }
}

/// A box with a ceiling (`top = "wall"`): an elastic static wall at the box height, in
/// both engines; a disk thrown upwards comes back with its speed.
#[test]
fn ceiling_reflects_elastically() {
    let s = scene_with(
        &floor_scene_text("static"),
        &["box.top=wall", "box.height=3.0", "floor.restitution=1.0"],
    );
    let mut st = Frame::default();
    for (sp, x) in [(0u8, 3.0), (1u8, 8.0)] {
        st.species.push(sp);
        st.x.push(x);
        st.z.push(2.0);
        st.vx.push(0.0);
        st.vz.push(4.0);
    }
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        let d = generate_with_state(engine, &s, &st, &GenOptions::default()).unwrap();
        assert!(d.input().contains("ceiling"));
        let res = run_deck(&d, opts()).unwrap();
        let last = res.frames.last().unwrap();
        for k in 0..2 {
            let r = 0.5 * s.species[k].diameter;
            assert!(
                res.frames.iter().all(|f| f.z[k] + r < 3.0 + 0.01),
                "{engine}"
            );
            // Up at 4, back down from the ceiling, up again off the elastic floor...
            assert!(
                (last.vz[k].abs() - 4.0).abs() < 1e-3,
                "{engine}: vz = {}",
                last.vz[k]
            );
        }
    }
}

/// Issue 3: "a single disk on the moving floor: its bounce statistics agree with the
/// EDMD's". 64 disks, each in its own column (smooth disks on a flat floor never gain x
/// velocity, so they never meet), fall from rest from heights spread over 0.8σ onto a
/// bi-parabolic floor (A = 0.08, ω = 10, restitution 0.7, g = 1: Γ = 32A/(T²g) ≈ 6.5)
/// and meet it at phases spread over 1.5 periods. Compared disk by disk: the energy of
/// the first rebound, E = z + v_z²/(2g) − σ/2 (the apex height of the lowest point).
///
/// Three models of the same rebound: the EDMD's hard wall (exact: v' = u − e (v − u) at
/// the impact), each engine, and [`crate::compare::bias::SoftFloor`], the deck's
/// own contact law (kn δ + η (u − v), velocity Verlet, the deck's dt) integrated for one
/// disk. The engine must match the soft model to 1e-4 for 9 disks in 10 and to 1 % for
/// all (measured: 37 of 40 to the dump's digits, the worst 0.68 %): that checks the deck
/// sharply (waveform, phase, restitution mapping, the floor's velocity in the damping). The soft and hard rebounds differ by the soft-contact bias, large here per
/// phase because the floor accelerates at 6.5 g: during t_c ≈ 0.01 its velocity changes
/// by 0.065, so a rebound in the decelerating half comes out up to 13 % lower and one in
/// the accelerating half up to 6 % higher than the hard wall's. The mean over phases
/// must then agree with the EDMD within the model's mean bias plus 0.5 %.
///
/// Why not long-time averages of one bouncing disk. The first version compared the mean
/// height over 500–2000 time units at A = 0.05 and found the DEM 3–5 % low. The disk
/// often chatters to rest on the floor, and the EDMD's exact rest treatment puts it back
/// into one identical state (on the floor, launched at the phase switch), so every disk
/// falls onto one periodic cycle (e.g. a rest every 23.87 time units at e = 0.5, A =
/// 0.08) whose average is not the chaotic attractor's. At A = 0.05 the EDMD's mean
/// height was 0.724 with rest and 0.686 with the chattering followed bounce by bounce
/// (rest_time below the round-off speed: 2.7·10⁹ floor events), against DEM values of
/// 0.672 and 0.685, whose soft rest is no exact reset. Rests occur at every amplitude
/// from 0.015 to 0.12 and restitution from 0.5 to 0.8 (scanned), so no regime gives a
/// reset-free long-time average; the rebound map is what the models define alike.
#[test]
fn single_disk_bounce_statistics_match_edmd() {
    use crate::compare::bias::SoftFloor;
    use crate::physics::FloorMotion;
    let n = 64;
    let text = format!(
        r#"
version = 1
name = "bouncer"
gravity = 1.0
[box]
width = {w}
[floor]
waveform = "biparabolic"
amplitude = 0.08
omega = 10.0
restitution = 0.7
[[species]]
name = "A"
count = {n}
diameter = 1.0
mass = 1.0
restitution = 1.0
[run]
warmup = 0.0
sampling = 3.0
interval = 0.05
blocks = 2
[dem]
kn = 1e5
steps_per_contact = 50
"#,
        w = 2 * n
    );
    let s = scene(&text);
    let mut st = Frame::default();
    for i in 0..n {
        st.species.push(0);
        // Mid-triangle of the LIGGGHTS floor strips (2σ wide), away from mesh edges.
        st.x.push(2.0 * i as f64 + 0.5);
        st.z.push(0.5 + 0.1 + 0.0125 * i as f64);
        st.vx.push(0.0);
        st.vz.push(0.0);
    }
    let count = (s.run.sampling / s.run.interval).round() as usize;
    let (g, amp) = (1.0, 0.08);
    let energy = |z: f64, vz: f64| z - 0.5 + vz * vz / (2.0 * g);
    // Frame index of each disk's first rebound: one interval after the first frame with
    // v_z > 0 (so a soft contact, t_c ≈ 0.01, is over), if the next frame has the same
    // energy (free flight between them) and the disk is above the floor's reach; None
    // for a rebound too short to be seen in flight on two frames.
    let rebound = |frames: &[Frame], who: &str| -> Vec<Option<(usize, f64)>> {
        (0..n)
            .map(|k| {
                let first = frames
                    .iter()
                    .position(|f| f.vz[k] > 0.0)
                    .unwrap_or_else(|| panic!("{who}: disk {k} never bounced"));
                let (a, b) = (frames.get(first + 1)?, frames.get(first + 2)?);
                let (ea, eb) = (energy(a.z[k], a.vz[k]), energy(b.z[k], b.vz[k]));
                ((ea - eb).abs() < 1e-5 && a.z[k] - 0.5 > amp).then_some((first + 1, ea))
            })
            .collect()
    };

    let sim_opts = crate::engine::SimOptions {
        check_every: 1000,
        strict: true,
        ..Default::default()
    };
    let mut sim = crate::engine::build(&s, &st, sim_opts).unwrap();
    sim.schedule_samples(s.run.interval, s.run.interval, count as u64);
    let mut frames = vec![st.clone()];
    sim.run_until(count as f64 * s.run.interval, &mut |f: &Frame| {
        frames.push(f.clone())
    })
    .unwrap();
    assert_eq!(frames.len(), count + 1);
    let hard = rebound(&frames, "EDMD");
    let seen: Vec<f64> = hard.iter().flatten().map(|h| h.1).collect();
    let (lo, hi) = seen
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    eprintln!(
        "EDMD: first rebounds {lo:.4} … {hi:.4} over the phases ({} of {n} disks seen in flight)",
        seen.len()
    );
    assert!(seen.len() >= n / 2, "too few rebounds seen in flight");
    // The phases must matter, or the test would not see a wrong waveform.
    assert!(hi > 1.5 * lo, "rebounds too alike: {lo} … {hi}");

    let floor = s.floor.as_ref().unwrap();
    let fm = FloorMotion::new(floor);
    for engine in Engine::ALL {
        if !available(engine) {
            continue;
        }
        let deck = generate_with_state(engine, &s, &st, &GenOptions::default()).unwrap();
        let (dt, eta) = (deck.params.dt, deck.params.walls[0].eta);
        let res = run_deck(&deck, opts()).unwrap();
        assert_eq!(res.frames.len(), count + 1);
        let dem = rebound(&res.frames, &engine.to_string());
        let (mut worst_model, mut worst_bias, mut both, mut exact) = (0.0f64, 0.0f64, 0, 0);
        let (mut sum_hard, mut sum_soft, mut sum_dem) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let (Some((fi, e_dem)), Some((_, e_hard))) = (dem[k], hard[k]) else {
                continue;
            };
            let steps = (res.frames[fi].t / dt).round() as u64;
            let soft = SoftFloor {
                floor: &fm,
                g,
                mass: 1.0,
                kn: s.dem.kn,
                eta,
                dt,
            };
            let (y, v) = soft.trajectory(0.0, st.z[k] - 0.5, 0.0, steps);
            let e_soft = energy(y + 0.5, v);
            let rel = (e_dem - e_soft) / e_soft;
            worst_model = worst_model.max(rel.abs());
            worst_bias = worst_bias.max(((e_soft - e_hard) / e_hard).abs());
            if rel.abs() < 1e-4 {
                exact += 1;
            }
            assert!(
                rel.abs() < 0.01,
                "{engine}: disk {k} rebounds to {e_dem:.5}, its own contact law to {e_soft:.5} \
                 ({:+.3} %; hard wall {e_hard:.5})",
                100.0 * rel
            );
            both += 1;
            sum_hard += e_hard;
            sum_soft += e_soft;
            sum_dem += e_dem;
        }
        assert!(both >= n / 2, "{engine}: only {both} rebounds comparable");
        // Most rebounds match the contact law to the dump's 8 digits; a few near a kink
        // of the waveform (the phase switch) differ by up to 0.7 %, where the engine's
        // floor velocity (a finite difference in LAMMPS, an integrated mesh velocity in
        // LIGGGHTS) and the exact one differ for one step.
        assert!(
            exact * 10 >= both * 9,
            "{engine}: only {exact} of {both} rebounds within 1e-4 of the contact law"
        );
        let bias = sum_soft / sum_hard - 1.0;
        let off = sum_dem / sum_hard - 1.0;
        eprintln!(
            "{engine}: {both} rebounds, {exact} within 1e-4 of its contact law, worst {:.3} %; \
             contact law vs hard wall: worst {:.1} %, mean {:+.2} %; engine vs EDMD mean {:+.2} % ({:.1} s wall)",
            100.0 * worst_model,
            100.0 * worst_bias,
            100.0 * bias,
            100.0 * off,
            res.meta.wall_seconds
        );
        assert!(
            (off - bias).abs() < 0.005,
            "{engine}: mean rebound {off:+.4} from the EDMD, soft-contact bias {bias:+.4}"
        );
    }
}
