//! LAMMPS (29Sep2021) deck: true 2D (`dimension 2`, `fix enforce2d` last), `atom_style
//! sphere`, `pair_style granular` with an explicit `hooke` + `damping velocity` +
//! frictionless `linear_nohistory` coefficient for every species pair (LAMMPS mixes the
//! damping of a left-out i≠j pair geometrically), a floor that is a `wall/gran` plane
//! (static) or a `region plane` moved by a variable with the scene's waveform under
//! `wall/gran/region` (one fix per distinct floor damping). Commands and keywords as in the
//! LAMMPS manual (pair_style granular, fix wall/gran, fix wall/gran/region, region move);
//! each verified by running LAMMPS 29Sep2021 (the deck tests in `engine_tests.rs`).

use super::deck::{data_file, fnum, header, run_section, sim_box, DeckParams};
use super::{DATA, INPUT};
use crate::base::Frame;
use crate::scene::{Scene, Top, Waveform};

/// `hooke kn η damping velocity tangential linear_nohistory 0 0`: the contact model of a
/// frictionless linear spring–dashpot whose damping force is η v_n.
fn model(kn: f64, eta: f64) -> String {
    format!(
        "hooke {} {} damping velocity tangential linear_nohistory 0 0",
        fnum(kn),
        fnum(eta)
    )
}

/// The floor-motion variables: `floor_y` is the displacement of the floor at `time`.
/// Bi-parabolic with s = frac(t/T), h = floor(2s): y = (1 − 2h) A [1 − (4s − 1 − 2h)²],
/// whose speed is a triangle wave of peak 8A/T; sine: y = A sin(ωt).
pub(crate) fn floor_position_variables(
    w: Waveform,
    a: f64,
    omega: f64,
    period: f64,
) -> Vec<String> {
    match w {
        Waveform::Static => vec![],
        Waveform::Biparabolic => vec![
            format!(
                "variable floor_s equal time/{T}-floor(time/{T})",
                T = fnum(period)
            ),
            "variable floor_h equal floor(2*v_floor_s)".into(),
            format!(
                "variable floor_y equal (1-2*v_floor_h)*{}*(1-(4*v_floor_s-1-2*v_floor_h)^2)",
                fnum(a)
            ),
        ],
        Waveform::Sine => vec![format!(
            "variable floor_y equal {}*sin({}*time)",
            fnum(a),
            fnum(omega)
        )],
    }
}

pub(crate) fn files(scene: &Scene, state: &Frame, p: &DeckParams) -> Vec<(String, String)> {
    let ns = scene.species.len();
    let b = sim_box(scene, state);
    let mut s = header(super::Engine::Lammps, scene, p);
    let mut l = |line: &str| {
        s.push_str(line);
        s.push('\n');
    };
    l("");
    l("units lj");
    l("dimension 2");
    l("atom_style sphere");
    l(if b.periodic_y {
        "boundary p p p"
    } else {
        "boundary p fm p"
    });
    l("comm_modify vel yes");
    l(&format!("read_data {DATA}"));
    l("# masses explicitly: read_data and set density use 4/3 pi r^3 even in 2D");
    for (k, sp) in scene.species.iter().enumerate() {
        l(&format!("set type {} mass {}", k + 1, fnum(sp.mass)));
    }
    l("");
    l("pair_style granular");
    for c in &p.pairs {
        let j = c.j.expect("pairs have a partner");
        l(&format!(
            "pair_coeff {} {} {}",
            c.i + 1,
            j + 1,
            model(p.kn, c.eta)
        ));
    }
    l(&format!(
        "neighbor {} bin",
        fnum(0.25 * scene.max_diameter())
    ));
    l("neigh_modify delay 0 every 1 check yes");
    l(&format!("timestep {}", fnum(p.dt)));
    l("fix integrate all nve/sphere disc");
    if scene.gravity > 0.0 {
        l(&format!(
            "fix gravity all gravity {} vector 0 -1 0",
            fnum(scene.gravity)
        ));
    }

    if let Some(f) = &scene.floor {
        // Species whose floor damping is the same share one wall fix.
        let floor: Vec<_> = p.walls.iter().filter(|c| c.wall == "floor").collect();
        let shared = floor.iter().all(|c| c.eta == floor[0].eta);
        let groups: Vec<(String, f64)> = if shared {
            vec![("all".into(), floor[0].eta)]
        } else {
            floor
                .iter()
                .map(|c| (format!("species_{}", scene.species[c.i].name), c.eta))
                .collect()
        };
        if !shared {
            for c in &floor {
                l(&format!(
                    "group species_{} type {}",
                    scene.species[c.i].name,
                    c.i + 1
                ));
            }
        }
        if f.moving() {
            l("# floor: a plane moved by floor_y (its velocity enters the damping)");
            for v in floor_position_variables(f.waveform, f.amplitude, f.omega, f.period()) {
                l(&v);
            }
            l("region floor plane 0 0 0 0 1 0 side in units box move NULL v_floor_y NULL");
            for (k, (g, eta)) in groups.iter().enumerate() {
                l(&format!(
                    "fix floor{} {g} wall/gran/region granular {} region floor",
                    k + 1,
                    model(p.kn, *eta)
                ));
            }
        } else {
            for (k, (g, eta)) in groups.iter().enumerate() {
                l(&format!(
                    "fix floor{} {g} wall/gran granular {} yplane 0 NULL",
                    k + 1,
                    model(p.kn, *eta)
                ));
            }
        }
    }
    if let Top::Wall { height } = scene.top {
        l(&format!(
            "fix ceiling all wall/gran granular {} yplane NULL {}",
            model(p.kn, 0.0),
            fnum(height)
        ));
    }
    l("fix planar all enforce2d");
    s.push_str(&run_section(
        p,
        "dump_modify sample sort id format float %.9g",
    ));
    let data = data_file(scene, state, ns, b, 0.5, " # sphere");
    vec![(INPUT.to_string(), s), (DATA.to_string(), data)]
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::super::*;

    fn deck(s: &Scene) -> String {
        generate(Engine::Lammps, s, &GenOptions::default())
            .unwrap()
            .input()
            .to_string()
    }
    fn lines<'a>(d: &'a str, start: &str) -> Vec<&'a str> {
        d.lines().filter(|l| l.starts_with(start)).collect()
    }

    #[test]
    fn general_case_has_every_part() {
        let s = scene(MIX);
        let d = deck(&s);
        assert_eq!(lines(&d, "pair_coeff").len(), 3, "{d}");
        assert!(d.contains("pair_coeff 1 2 hooke"));
        assert_eq!(lines(&d, "set type").len(), 2);
        assert!(d.contains("set type 2 mass 2\n"));
        assert_eq!(lines(&d, "fix gravity").len(), 1);
        assert!(d.contains("region floor plane"));
        // Unequal masses with an inelastic floor: one wall fix per species.
        assert_eq!(lines(&d, "fix floor").len(), 2, "{d}");
        assert!(d.contains("wall/gran/region granular hooke"));
        assert!(d.lines().any(|l| l.starts_with("variable floor_y")));
        let fixes = lines(&d, "fix ");
        assert_eq!(fixes.last().unwrap(), &"fix planar all enforce2d");
        // The dump is defined after the warm-up run.
        let run = d.find("\nrun ").unwrap();
        assert!(d.find("dump sample").unwrap() > run);
        assert!(d.contains("id type x y vx vy"));
        assert!(d.contains("comm_modify vel yes"));
    }

    #[test]
    fn static_floor_has_no_motion() {
        let s = scene_with(MIX, &["floor.waveform=static", "floor.amplitude=0"]);
        let d = deck(&s);
        assert!(!d.contains("variable"), "{d}");
        assert!(!d.contains("move"), "{d}");
        assert!(!d.contains("region"), "{d}");
        assert!(d.contains("wall/gran granular hooke"));
        assert!(d.contains("yplane 0 NULL"));
    }

    #[test]
    fn one_species_one_pair_coeff() {
        let mut text = MIX.to_string();
        let cut = text.find("[[species]]\nname = \"B\"").unwrap();
        let end = text[cut..].find("[init]").unwrap() + cut;
        text.replace_range(cut..end, "");
        let s = scene(&text);
        let d = deck(&s);
        assert_eq!(lines(&d, "pair_coeff").len(), 1, "{d}");
        assert_eq!(lines(&d, "fix floor").len(), 1);
        assert!(!d.contains("group"));
    }

    #[test]
    fn elastic_floor_shares_one_wall_fix() {
        let s = scene_with(MIX, &["floor.restitution=1"]);
        let d = deck(&s);
        assert_eq!(lines(&d, "fix floor").len(), 1, "{d}");
        assert!(d.contains("fix floor1 all wall/gran/region granular hooke 1000000 0 "));
    }

    #[test]
    fn sine_floor_uses_a_sine() {
        let s = scene_with(MIX, &["floor.waveform=sine", "collapse.tc=1e-4"]);
        let d = deck(&s);
        assert!(
            d.contains("variable floor_y equal 0.01*sin(100*time)"),
            "{d}"
        );
        assert!(!d.contains("floor_h"));
    }
}
