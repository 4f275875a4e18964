//! LIGGGHTS (3.8.0) deck: a quasi-2D slab (3D, spheres at z = 0, `fix setforce NULL NULL
//! 0`, `boundary p fm f`), because in true 2D (`dimension 2`) moving mesh walls abort with
//! an assertion in region_neighbor_list unless the periodic z extent is wide (±25 worked,
//! ±3 failed, LIGGGHTS 3.8.0 on this project's machine); the slab gives the same thermo
//! output as true 2D. Contacts: `pair_style gran model
//! hooke/stiffness tangential no_history` with per-material-pair matrices (`fix
//! property/global ... peratomtypepair`) for kn, kt = 0, gamman, gammat = 0 and
//! coefficientFriction = 0; `gamman` multiplies m_eff v_n (absolute_damping off, the
//! default; LIGGGHTS manual, gran model hooke/stiffness). The floor is an STL mesh of
//! strips about 2σ long (one long strip fails the mesh-quality check) with its own
//! material type, moved by `fix move/mesh ... linear/variable` with the floor velocity.

use super::deck::{data_file, fnum, header, run_section, sim_box, DeckParams};
use super::{DATA, FLOOR_STL, INPUT};
use crate::base::Frame;
use crate::scene::{Scene, Top, Waveform};

/// Half thickness of the slab (z ∈ [−h, h]).
fn slab_half(scene: &Scene) -> f64 {
    0.5 * scene.max_diameter().max(1.0)
}

/// Floor velocity variables: `floor_v` is the velocity of the floor, the derivative of the
/// LAMMPS deck's position: bi-parabolic (triangle wave of peak 8A/T)
/// v = −8A/T (1 − 2h)(4s − 1 − 2h) with s = frac(t/T), h = floor(2s); sine v = Aω cos(ωt).
/// It is evaluated half a step early, at t = time − dt/2: the mesh then moves exactly as
/// the LAMMPS region (whose velocity is the finite difference of its positions, the speed
/// at t − dt/2). Measured: bounces on a bi-parabolic floor agree between the engines to
/// ~1e-5 this way and differ by 2e-3 in height after one bounce with t = time.
fn floor_velocity_variables(w: Waveform, a: f64, omega: f64, period: f64, dt: f64) -> Vec<String> {
    let t = format!("variable floor_t equal time-{}", fnum(0.5 * dt));
    match w {
        Waveform::Static => vec![],
        Waveform::Biparabolic => vec![
            t,
            format!(
                "variable floor_s equal v_floor_t/{T}-floor(v_floor_t/{T})",
                T = fnum(period)
            ),
            "variable floor_h equal floor(2*v_floor_s)".into(),
            format!(
                "variable floor_v equal -{}*(1-2*v_floor_h)*(4*v_floor_s-1-2*v_floor_h)",
                fnum(8.0 * a / period)
            ),
        ],
        Waveform::Sine => vec![
            t,
            format!(
                "variable floor_v equal {}*cos({}*v_floor_t)",
                fnum(a * omega),
                fnum(omega)
            ),
        ],
    }
}

/// ASCII STL of the floor plane y = 0 across the box: `n` strips, each two triangles
/// spanning the slab's thickness, normals +y.
pub fn floor_stl(width: f64, seg_target: f64, zhalf: f64) -> String {
    let n = ((width / seg_target).round() as usize).max(1);
    let mut s = String::from("solid floor\n");
    let z0 = fnum(-zhalf);
    let z1 = fnum(zhalf);
    for k in 0..n {
        let x0 = fnum(width * k as f64 / n as f64);
        let x1 = fnum(width * (k + 1) as f64 / n as f64);
        for tri in [
            [(&x0, &z0), (&x1, &z0), (&x1, &z1)],
            [(&x0, &z0), (&x1, &z1), (&x0, &z1)],
        ] {
            s.push_str("  facet normal 0 1 0\n    outer loop\n");
            for (x, z) in tri {
                s.push_str(&format!("      vertex {x} 0 {z}\n"));
            }
            s.push_str("    endloop\n  endfacet\n");
        }
    }
    s.push_str("endsolid floor\n");
    s
}

pub(crate) fn files(scene: &Scene, state: &Frame, p: &DeckParams) -> Vec<(String, String)> {
    let ns = scene.species.len();
    let b = sim_box(scene, state);
    let zhalf = slab_half(scene);
    let has_floor = scene.floor.is_some();
    let has_ceiling = matches!(scene.top, Top::Wall { .. });
    // Material types: species 1..ns, then the floor, then the ceiling.
    let floor_type = ns + 1;
    let ceiling_type = ns + 1 + usize::from(has_floor);
    let n_types = ns + usize::from(has_floor) + usize::from(has_ceiling);
    // kn and gamman for every material pair (symmetric); wall–wall entries never act.
    let mut kn = vec![vec![p.kn; n_types]; n_types];
    let mut gn = vec![vec![0.0; n_types]; n_types];
    for c in &p.pairs {
        let j = c.j.expect("pairs have a partner");
        for (a, bb) in [(c.i, j), (j, c.i)] {
            kn[a][bb] = p.kn;
            gn[a][bb] = c.gamma;
        }
    }
    for c in &p.walls {
        let w = if c.wall == "floor" {
            floor_type
        } else {
            ceiling_type
        } - 1;
        for (a, bb) in [(c.i, w), (w, c.i)] {
            kn[a][bb] = p.kn;
            gn[a][bb] = c.gamma;
        }
    }
    let matrix = |name: &str, m: &Vec<Vec<f64>>| {
        let vals: Vec<String> = m.iter().flatten().map(|&v| fnum(v)).collect();
        format!(
            "fix m_{name} all property/global {name} peratomtypepair {n_types} {}",
            vals.join(" ")
        )
    };
    let zeros = vec![vec![0.0; n_types]; n_types];

    let mut s = header(super::Engine::Liggghts, scene, p);
    let mut l = |line: &str| {
        s.push_str(line);
        s.push('\n');
    };
    l(&format!(
        "# quasi-2D slab: 3D spheres held at z = 0 between z = +-{}",
        fnum(zhalf)
    ));
    l("");
    l("atom_style sphere");
    l("atom_modify map array");
    l(if b.periodic_y {
        "boundary p p f"
    } else {
        "boundary p fm f"
    });
    l("newton off");
    l("communicate single vel yes");
    l("units lj");
    l(&format!("read_data {DATA}"));
    l("# masses explicitly: read_data's 2D density is not what the scene means");
    for (k, sp) in scene.species.iter().enumerate() {
        l(&format!("set type {} mass {}", k + 1, fnum(sp.mass)));
    }
    l(&format!(
        "neighbor {} bin",
        fnum(0.25 * scene.max_diameter())
    ));
    l("neigh_modify delay 0");
    l("");
    if has_floor || has_ceiling {
        l(&format!(
            "# material types: species 1..{ns}{}{}",
            if has_floor {
                format!(", floor {floor_type}")
            } else {
                String::new()
            },
            if has_ceiling {
                format!(", ceiling {ceiling_type}")
            } else {
                String::new()
            }
        ));
    }
    l(&matrix("kn", &kn));
    l(&matrix("kt", &zeros));
    l(&matrix("gamman", &gn));
    l(&matrix("gammat", &zeros));
    l(&matrix("coefficientFriction", &zeros));
    l("pair_style gran model hooke/stiffness tangential no_history");
    l("pair_coeff * *");
    l(&format!("timestep {}", fnum(p.dt)));
    l("fix integrate all nve/sphere");
    l("fix slab all setforce NULL NULL 0");
    if scene.gravity > 0.0 {
        l(&format!(
            "fix gravity all gravity {} vector 0 -1 0",
            fnum(scene.gravity)
        ));
    }
    if let Some(f) = &scene.floor {
        l(&format!(
            "fix floor all mesh/surface file {FLOOR_STL} type {floor_type}"
        ));
        l("fix floor_wall all wall/gran model hooke/stiffness tangential no_history mesh n_meshes 1 meshes floor");
        if f.moving() {
            l("# floor velocity (the mesh integrates it; it enters the damping)");
            for v in floor_velocity_variables(f.waveform, f.amplitude, f.omega, f.period(), p.dt) {
                l(&v);
            }
            l("variable floor_zero equal 0");
            l("fix floor_move all move/mesh mesh floor linear/variable v_floor_zero v_floor_v v_floor_zero");
        }
    }
    if let Top::Wall { height } = scene.top {
        l(&format!(
            "fix ceiling all wall/gran model hooke/stiffness tangential no_history primitive type {ceiling_type} yplane {}",
            fnum(height)
        ));
    }
    s.push_str(&run_section(
        p,
        "dump_modify sample sort id format \"%d %d %.9g %.9g %.9g %.9g\"",
    ));

    let data = data_file(scene, state, n_types, b, zhalf, "");
    let mut files = vec![(INPUT.to_string(), s), (DATA.to_string(), data)];
    if has_floor {
        files.push((
            FLOOR_STL.to_string(),
            floor_stl(scene.width, 2.0 * scene.max_diameter(), zhalf),
        ));
    }
    files
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::super::*;
    use super::floor_stl;

    fn deck(s: &Scene) -> String {
        generate(Engine::Liggghts, s, &GenOptions::default())
            .unwrap()
            .input()
            .to_string()
    }

    #[test]
    fn general_case_has_every_part() {
        let s = scene(MIX);
        let d = deck(&s);
        assert!(d.contains("fix m_kn all property/global kn peratomtypepair 3 "));
        assert!(d.contains("fix move/mesh") || d.contains("move/mesh mesh floor linear/variable"));
        assert!(d.contains("variable floor_v"));
        assert!(d.contains("fix gravity all gravity 0.15 vector 0 -1 0"));
        assert!(d.contains("set type 2 mass 2\n"));
        assert!(d.contains("mesh/surface file floor.stl type 3"));
    }

    #[test]
    fn static_floor_has_no_motion() {
        let s = scene_with(MIX, &["floor.waveform=static", "floor.amplitude=0"]);
        let d = deck(&s);
        assert!(!d.contains("variable"), "{d}");
        assert!(!d.contains("move"), "{d}");
        assert!(d.contains("mesh/surface"));
    }

    #[test]
    fn stl_strips_about_two_diameters() {
        let stl = floor_stl(12.0, 3.0, 0.75);
        assert_eq!(stl.matches("facet normal").count(), 8);
        assert!(stl.contains("vertex 12 0 0.75"));
        assert!(stl.starts_with("solid floor\n") && stl.ends_with("endsolid floor\n"));
    }

    #[test]
    fn damping_matrix_uses_mass_velocity_form() {
        let s = scene(MIX);
        let d = generate(Engine::Liggghts, &s, &GenOptions::default()).unwrap();
        let line = d
            .input()
            .lines()
            .find(|l| l.starts_with("fix m_gamman"))
            .unwrap();
        let vals: Vec<f64> = line
            .split_whitespace()
            .skip(7)
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(vals.len(), 9);
        // (1,2) = (2,1) = the pair's gamma; (1,3) = species 1 against the floor.
        let p = &d.params;
        assert_eq!(vals[1], p.pairs[1].gamma);
        assert_eq!(vals[3], p.pairs[1].gamma);
        assert_eq!(vals[2], p.walls[0].gamma);
        assert_eq!(vals[8], 0.0);
    }
}
