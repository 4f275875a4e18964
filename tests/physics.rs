//! Physics against known answers, with explicit tolerances.

use crate::common::*;

fn two_species(a: (f64, f64, f64), b: (f64, f64, f64)) -> String {
    format!(
        "[[species]]\nname = \"A\"\ncount = 1\ndiameter = {}\nmass = {}\nrestitution = {}\n[[species]]\nname = \"B\"\ncount = 1\ndiameter = {}\nmass = {}\nrestitution = {}\n",
        a.0, a.1, a.2, b.0, b.1, b.2
    )
}

/// An oblique collision of unequal disks: momentum conserved, normal relative velocity
/// reversed and scaled by α_AB = (α_A + α_B)/2, tangential relative velocity unchanged.
#[test]
fn two_disk_collision_momentum_and_restitution() {
    for &(aa, ab) in &[(0.5, 0.5), (0.9, 0.5), (1.0, 1.0), (0.98, 0.7)] {
        let s = scene(&mini(
            40.0,
            0.0,
            "",
            "[floor]\nwaveform = \"static\"",
            &two_species((1.0, 1.0, aa), (2.0, 3.0, ab)),
            "",
        ));
        let f0 = frame(
            vec![0, 1],
            vec![5.0, 12.0],
            vec![10.0, 10.6],
            vec![1.0, -0.5],
            vec![0.05, -0.02],
        );
        let mut sim = build(&s, &f0);
        while sim.stats().events.pair == 0 {
            sim.run_events(1).unwrap();
        }
        let f = sim.frame();
        let (m1, m2) = (1.0, 3.0);
        let px0 = m1 * f0.vx[0] + m2 * f0.vx[1];
        let pz0 = m1 * f0.vz[0] + m2 * f0.vz[1];
        let px = m1 * f.vx[0] + m2 * f.vx[1];
        let pz = m1 * f.vz[0] + m2 * f.vz[1];
        assert!(
            (px - px0).abs() < 1e-14 && (pz - pz0).abs() < 1e-14,
            "momentum {px0},{pz0} -> {px},{pz}"
        );
        let (dx, dz) = (f.x[1] - f.x[0], f.z[1] - f.z[0]);
        let d = (dx * dx + dz * dz).sqrt();
        assert!((d - 1.5).abs() < 1e-12, "contact distance {d}");
        let (nx, nz) = (dx / d, dz / d);
        let un0 = (f0.vx[1] - f0.vx[0]) * nx + (f0.vz[1] - f0.vz[0]) * nz;
        let un = (f.vx[1] - f.vx[0]) * nx + (f.vz[1] - f.vz[0]) * nz;
        let ut0 = (f0.vx[1] - f0.vx[0]) * nz - (f0.vz[1] - f0.vz[0]) * nx;
        let ut = (f.vx[1] - f.vx[0]) * nz - (f.vz[1] - f.vz[0]) * nx;
        let alpha = 0.5 * (aa + ab);
        assert!(
            (un / un0 + alpha).abs() < 1e-12,
            "restitution {} asked {alpha}",
            -un / un0
        );
        assert!((ut - ut0).abs() < 1e-13, "tangential {ut0} -> {ut}");
    }
}

fn box_scene(n: usize, packing: f64, top: &str) -> (nutcracker::scene::Scene, f64) {
    let w = 50.0;
    let h = n as f64 * std::f64::consts::FRAC_PI_4 / packing / w;
    let text = match top {
        "periodic" => mini(
            w,
            0.0,
            &format!("height = {h}\ntop = \"periodic\""),
            "",
            &species1(n, 1.0),
            "",
        ),
        _ => mini(
            w,
            0.0,
            &format!("height = {}\ntop = \"wall\"", h + 1.0),
            "[floor]\nwaveform = \"static\"",
            &species1(n, 1.0),
            "",
        ),
    };
    (scene(&text), h)
}

/// Elastic disks, no gravity, static walls: total energy drifts by less than 1e-10
/// (relative) over 10⁷ collisions.
#[test]
fn elastic_energy_drift_over_ten_million_collisions() {
    let (s, _) = box_scene(1000, 0.3, "wall");
    let f0 = nutcracker::engine::init::initial_state(&s);
    let mut sim = nutcracker::engine::build(&s, &f0, Default::default()).unwrap();
    let (k0, _) = sim.energy();
    while sim.stats().collisions < 10_000_000 {
        sim.run_events(1_000_000).unwrap();
    }
    let (k1, _) = sim.energy();
    let drift = ((k1 - k0) / k0).abs();
    let st = sim.stats();
    println!(
        "energy drift {drift:.3e} over {} collisions, max overlap {:.2e}",
        st.collisions,
        sim.check().unwrap()
    );
    assert!(drift < 1e-10, "drift {drift}");
    assert!(sim.check().unwrap() < 1e-9);
}

/// Collisional pressure of elastic hard disks vs Henderson's equation of state
/// Z = (1 + η²/8)/(1 − η)² (Mol. Phys. 30, 971 (1975)), within 1%, at η = 0.3 and 0.5.
#[test]
fn hard_disk_pressure_matches_henderson() {
    for &eta in &[0.3, 0.5] {
        let (s, _) = box_scene(2000, eta, "periodic");
        let f0 = nutcracker::engine::init::initial_state(&s);
        let mut sim = nutcracker::engine::build(&s, &f0, Default::default()).unwrap();
        sim.run_events(2_000_000).unwrap();
        let (w0, t0) = (sim.virial(), sim.time());
        sim.run_events(6_000_000).unwrap();
        let (w1, t1) = (sim.virial(), sim.time());
        let (k, _) = sim.energy();
        let n = 2000.0;
        let temp = k / n; // 2D: kinetic energy = N T
        let z = 1.0 + (w1 - w0) / (2.0 * (t1 - t0) * n * temp);
        let henderson = (1.0 + eta * eta / 8.0) / ((1.0 - eta) * (1.0 - eta));
        println!(
            "eta {eta}: Z = {z:.4}, Henderson {henderson:.4}, rel {:.2e}",
            z / henderson - 1.0
        );
        assert!(
            (z / henderson - 1.0).abs() < 0.01,
            "eta {eta}: Z {z} vs {henderson}"
        );
    }
}

/// Momentum is conserved by inelastic collisions in a periodic box (TC on).
#[test]
fn inelastic_momentum_conserved_periodic() {
    let w = 30.0;
    let text = mini(
        w,
        0.0,
        "height = 30.0\ntop = \"periodic\"",
        "",
        &species1(400, 0.8),
        "[collapse]\ntc = 1e-3",
    );
    let s = scene(&text);
    let mut f0 = nutcracker::engine::init::initial_state(&s);
    for v in f0.vx.iter_mut() {
        *v += 0.3;
    }
    let mut sim = build(&s, &f0);
    let (px0, pz0) = sim.momentum();
    sim.run_events(300_000).unwrap();
    let (px, pz) = sim.momentum();
    let (k, _) = sim.energy();
    println!("momentum ({px0:.6}, {pz0:.2e}) -> ({px:.6}, {pz:.2e}); KE {k:.3}");
    assert!((px - px0).abs() < 1e-9 && (pz - pz0).abs() < 1e-9);
}

fn one_disk_floor(e: f64, extra: &str) -> nutcracker::scene::Scene {
    scene(&mini(
        10.0,
        1.0,
        "",
        &format!("[floor]\nwaveform = \"static\"\nrestitution = {e}"),
        &species1(1, 1.0),
        extra,
    ))
}

/// A disk dropped on a static elastic floor under gravity returns to its height.
#[test]
fn elastic_floor_bounce_returns_to_height() {
    let s = one_disk_floor(1.0, "");
    let (z0, r, g): (f64, f64, f64) = (5.5, 0.5, 1.0);
    let period = 2.0 * (2.0 * (z0 - r) / g).sqrt();
    let mut sim = build(
        &s,
        &frame(vec![0], vec![3.0], vec![z0], vec![0.1], vec![0.0]),
    );
    sim.run_until(100.0 * period, &mut |_| {}).unwrap();
    let f = sim.frame();
    println!(
        "after 100 bounces: z = {:.15}, vz = {:.3e}",
        f.z[0], f.vz[0]
    );
    assert!((f.z[0] - z0).abs() < 1e-9, "z {}", f.z[0]);
    assert!(f.vz[0].abs() < 1e-8);
    assert_eq!(sim.stats().events.floor, 100);
}

/// On an inelastic static floor the disk comes to rest in finite time (the bounce
/// series sums to 2u/(g(1−e))), after finitely many events, and the run goes on.
#[test]
fn inelastic_floor_disk_comes_to_rest() {
    for extra in ["", "[collapse]\ntc = 1e-4"] {
        let s = one_disk_floor(0.5, extra);
        let mut sim = build(
            &s,
            &frame(vec![0], vec![3.0], vec![5.5], vec![0.1], vec![0.0]),
        );
        let u0 = 10f64.sqrt();
        let t_rest = u0 + 2.0 * 0.5 * u0 / 0.5;
        sim.run_until(t_rest * 1.001, &mut |_| {}).unwrap();
        let st = sim.stats();
        assert_eq!(
            st.events.rest, 1,
            "{extra}: not at rest by the exact time {t_rest}: {st:?}"
        );
        sim.run_until(1000.0, &mut |_| {}).unwrap();
        let f = sim.frame();
        let st = sim.stats();
        println!(
            "{extra:?}: floor events {}, total {}",
            st.events.floor,
            st.events.total()
        );
        assert!(st.events.floor < 100, "{st:?}");
        assert_eq!(f.z[0], 0.5);
        assert_eq!(f.vz[0], 0.0);
        assert!((f.x[0] - (3.0 + 0.1 * 1000.0f64).rem_euclid(10.0)).abs() < 1e-9);
    }
}

/// Energy a moving floor gives disks arriving at speed c, uniformly over the phase: the
/// impact time density is ∝ (c + u), so for an elastic floor ⟨v'²⟩ = c² + 8⟨u²⟩ exactly
/// (no gravity, one bounce each): c² + 8U²/3 with U = (4/π)Aω for the bi-parabolic floor, c² + 4(Aω)² for
/// the sine.
#[test]
fn moving_floor_energy_input_matches_exact() {
    for (wave, expect_extra) in [
        (
            "biparabolic",
            8.0 * (8.0 * 0.01 / (std::f64::consts::TAU / 100.0)).powi(2) / 3.0,
        ),
        ("sine", 4.0),
    ] {
        let m = 4000usize;
        // c > 3U so that no disk is caught by the floor a second time.
        let c = 4.0;
        let period = std::f64::consts::TAU / 100.0;
        let s = scene(&mini(
            2.0 * m as f64,
            0.0,
            "",
            &format!("[floor]\nwaveform = \"{wave}\"\namplitude = 0.01\nomega = 100.0"),
            &species1(m, 1.0),
            "",
        ));
        let zb = 2.0;
        let f0 = frame(
            vec![0; m],
            (0..m).map(|k| 2.0 * k as f64 + 1.0).collect(),
            (0..m)
                .map(|k| zb + c * period * (k as f64 + 0.5) / m as f64)
                .collect(),
            vec![0.0; m],
            vec![-c; m],
        );
        let mut sim = build(&s, &f0);
        sim.run_until((zb + c * period) / c + 2.0 * period, &mut |_| {})
            .unwrap();
        let f = sim.frame();
        assert_eq!(
            sim.stats().events.floor,
            m as u64,
            "every disk bounces once"
        );
        let v2 = f.vz.iter().map(|v| v * v).sum::<f64>() / m as f64;
        let exact = c * c + expect_extra;
        println!(
            "{wave}: <v'^2> = {v2:.6}, exact {exact:.6}, rel {:.2e}",
            v2 / exact - 1.0
        );
        assert!((v2 / exact - 1.0).abs() < 1e-6, "{wave}: {v2} vs {exact}");
    }
}

// ---- Resting (issue 18) ----

fn rest_scene(width: f64, n: usize, extra: &str) -> nutcracker::scene::Scene {
    scene(&mini(
        width,
        1.0,
        "",
        "[floor]\nwaveform = \"static\"\nrestitution = 0.5",
        &species1(n, 0.5),
        extra,
    ))
}

/// A disk dropped from height h onto a static floor with restitution e comes to rest at
/// t = √(2h/g)(1+e)/(1−e) (the bounce series), with the energy m g r left. The rest
/// treatment ends the series when the next bounce would last less than t_rest, so the
/// time may be early by at most the rest of the series, t_rest/(1−e).
#[test]
fn rest_single_disk_exact_time_and_energy() {
    for extra in ["", "[collapse]\ntc = 1e-4", "[collapse]\nrest_time = 1e-2"] {
        let s = rest_scene(10.0, 1, extra);
        let (h, e, g, r) = (4.5f64, 0.5, 1.0, 0.5);
        let mut sim = build(
            &s,
            &frame(vec![0], vec![3.0], vec![r + h], vec![0.0], vec![0.0]),
        );
        sim.run_until(50.0, &mut |_| {}).unwrap();
        let exact = (2.0 * h / g).sqrt() * (1.0 + e) / (1.0 - e);
        let rest = sim
            .stats()
            .resting
            .expect("static inelastic floor tracks rest");
        let t = rest.first_all_rest_time.expect("at rest");
        let tol = 2.0 * s.rest_time.max(s.tc) / (1.0 - e) + 1e-9;
        let (k, u) = sim.energy();
        println!(
            "{extra:?}: rest at {t:.9} (exact {exact}, error {:.2e}, bound {tol:.1e}), K {k:e}, U {u}, events {}",
            t - exact,
            sim.stats().events.total()
        );
        assert!((t - exact).abs() <= tol, "{t} vs {exact}");
        assert!(
            t <= exact + 1e-9,
            "rest after the exact time: {t} > {exact}"
        );
        assert_eq!(k, 0.0);
        assert_eq!(u, g * r);
        assert_eq!(rest.count, 1);
    }
}

/// k disks side by side (spacing 1.1σ) dropped from different heights: each comes to
/// rest at its own exact time; the bed at the latest, with U = k m g r and K = 0.
#[test]
fn rest_monolayer_exact_times_and_energy() {
    let k = 8;
    let s = rest_scene(1.1 * k as f64, k, "");
    let h: Vec<f64> = (0..k).map(|i| 0.5 * (i + 1) as f64).collect();
    let mut sim = build(
        &s,
        &frame(
            vec![0; k],
            (0..k).map(|i| 1.1 * i as f64 + 0.55).collect(),
            h.iter().map(|h| 0.5 + h).collect(),
            vec![0.0; k],
            vec![0.0; k],
        ),
    );
    sim.run_until(50.0, &mut |_| {}).unwrap();
    let exact = (2.0 * h[k - 1]).sqrt() * 3.0;
    let rest = sim.stats().resting.unwrap();
    let t = rest.first_all_rest_time.expect("at rest");
    let (kin, u) = sim.energy();
    println!(
        "monolayer: at rest at {t:.9} (exact {exact:.9}), U {u}, events {}",
        sim.stats().events.total()
    );
    assert!((t - exact).abs() <= 2.0 * s.rest_time / 0.5 + 1e-9);
    assert_eq!(kin, 0.0);
    assert!((u - 0.5 * k as f64).abs() < 1e-12, "{u}");
    assert_eq!(rest.count, k as u64);
}

/// A hexagonal two-layer packing in a box of width kσ: k disks touching on the floor,
/// k more lowered into the pockets from 10⁻⁷ above them (arriving slower than g t_rest,
/// so the floor layer is not woken). At rest with the exact potential energy of the
/// packing, k m g (r + r + σ√3/2), within k m g times the support tolerance
/// (10⁻⁹ σ + 4 g t_rest²), K = 0, and zero overlaps under the strict checker.
#[test]
fn rest_hexagonal_two_layers_exact_energy() {
    let k = 6;
    let s = rest_scene(k as f64, 2 * k, "[collapse]\nrest_time = 1e-3");
    let top = 0.5 + 3f64.sqrt() / 2.0;
    let mut x: Vec<f64> = (0..k).map(|i| i as f64 + 0.5).collect();
    x.extend((0..k).map(|i| i as f64));
    let mut z = vec![0.5; k];
    z.extend(vec![top + 1e-7; k]);
    let mut sim = build(
        &s,
        &frame(vec![0; 2 * k], x, z, vec![0.0; 2 * k], vec![0.0; 2 * k]),
    );
    sim.run_until(5.0, &mut |_| {}).unwrap();
    let rest = sim.stats().resting.unwrap();
    let (kin, u) = sim.energy();
    let exact = k as f64 * (0.5 + top);
    let tol = k as f64 * (1e-9 + 4.0 * 1e-6);
    println!(
        "hexagonal: U {u:.12} exact {exact:.12} (error {:.2e}, bound {tol:.1e}), rest at {:?}, events {}",
        u - exact,
        rest.first_all_rest_time,
        sim.stats().events.total()
    );
    assert!(rest.first_all_rest_time.is_some(), "{rest:?}");
    assert_eq!(kin, 0.0);
    assert!((u - exact).abs() <= tol);
    assert!(sim.check().unwrap() < 1e-9);
}

/// Issue 18: a large rest_time created energy (contacts with resting disks were given
/// the normal speed g·t_rest: Z_A 4.8 → 5·10⁶). Forced past the scene bound (set on the
/// validated scene), contacts still never gain energy: a layer dropped from 0.5 onto a
/// floor layer of a static inelastic floor only loses energy (beyond round-off).
#[test]
fn rest_time_never_creates_energy() {
    for rt in [30.0, 1e6] {
        let k = 6;
        let mut s = rest_scene(k as f64, 2 * k, "[collapse]\ntc = 1e-4");
        s.rest_time = rt;
        let mut x: Vec<f64> = (0..k).map(|i| i as f64 + 0.5).collect();
        x.extend((0..k).map(|i| i as f64 + 0.05));
        let mut z = vec![0.5; k];
        z.extend(vec![2.0; k]);
        let mut sim = build(
            &s,
            &frame(vec![0; 2 * k], x, z, vec![0.0; 2 * k], vec![0.0; 2 * k]),
        );
        let e0 = {
            let (k, u) = sim.energy();
            k + u
        };
        let mut worst = f64::NEG_INFINITY;
        for step in 1..=40 {
            sim.run_until(0.25 * step as f64, &mut |_| {}).unwrap();
            let (k, u) = sim.energy();
            worst = worst.max(k + u - e0);
        }
        println!(
            "rest_time {rt:e}: E0 {e0:.6}, largest rise {worst:.3e}, events {}",
            sim.stats().events.total()
        );
        assert!(worst < 1e-9 * e0, "rest_time {rt}: energy rose by {worst}");
    }
}

/// Smooth disks on a smooth floor: impacts with the floor are vertical, so they take
/// no horizontal momentum or energy. Disks dropped from different heights with one
/// common horizontal speed (they never meet) come to vertical rest on the floor and
/// keep sliding: the kinetic energy left is exactly Σ ½ m v_x², and none is asleep
/// ("at rest" for smooth disks is rest relative to the supports, not a stop).
#[test]
fn rest_on_the_floor_keeps_the_horizontal_motion() {
    let k = 6;
    let s = rest_scene(2.0 * k as f64, k, "[collapse]\ntc = 1e-4");
    let v0 = 0.3;
    let mut sim = build(
        &s,
        &frame(
            vec![0; k],
            (0..k).map(|i| 2.0 * i as f64 + 0.5).collect(),
            (0..k).map(|i| 1.0 + 0.4 * i as f64).collect(),
            vec![v0; k],
            vec![0.0; k],
        ),
    );
    sim.run_until(30.0, &mut |_| {}).unwrap();
    let f = sim.frame();
    let (kin, u) = sim.energy();
    let exact = 0.5 * k as f64 * v0 * v0;
    println!(
        "sliding monolayer: K {kin:e} (exact {exact:e}), U {u}, {:?}",
        sim.stats().resting
    );
    assert!((kin - exact).abs() <= 1e-12 * exact, "{kin} vs {exact}");
    assert!((u - 0.5 * k as f64).abs() < 1e-12, "{u}");
    for i in 0..k {
        assert_eq!(f.vz[i], 0.0);
        assert_eq!(f.vx[i], v0);
    }
    let rest = sim.stats().resting.unwrap();
    assert_eq!(rest.count, 0);
    assert!(rest.first_all_rest_time.is_none());
}

/// Two disks resting on the floor of a periodic box of width 10 (gaps 2 and 6 between
/// them), moving at ±1: one-dimensional inelastic collisions on the floor, with the
/// disks' restitution α = 0.5. The gaps sum to L − 2σ = 8, which each approach after
/// the first closes at relative speed 2α^k: collisions at t = 1, 9, 25, 57, …, each
/// leaving the speeds ±α^k, so K = α^{2k} m exactly, and P_x stays 0.
#[test]
fn floor_resting_disks_collide_in_one_dimension_exactly() {
    let s = rest_scene(10.0, 2, "[collapse]\ntc = 1e-4");
    let mut sim = build(
        &s,
        &frame(
            vec![0, 0],
            vec![2.0, 5.0],
            vec![0.5, 0.5],
            vec![1.0, -1.0],
            vec![0.0, 0.0],
        ),
    );
    // Probe between collisions: (time, collisions before it).
    for (t, k) in [(0.5, 0), (5.0, 1), (12.0, 2), (30.0, 3), (60.0, 4)] {
        sim.run_until(t, &mut |_| {}).unwrap();
        let (kin, _) = sim.energy();
        let exact = 0.5f64.powi(2 * k);
        let f = sim.frame();
        println!(
            "t {t}: K {kin:e} (exact {exact:e}), vx {:?}, z {:?}",
            f.vx, f.z
        );
        assert!((kin - exact).abs() <= 1e-12, "t = {t}: K {kin} vs {exact}");
        assert!((f.vx[0] + f.vx[1]).abs() <= 1e-15, "momentum {:?}", f.vx);
        assert_eq!(f.z, vec![0.5, 0.5]);
        assert_eq!(f.vz, vec![0.0, 0.0]);
    }
}
