//! Whole runs: the paper's Fig. 1b result, stress scenes, determinism, absent effects.

use nutcracker::run::{self, Which};
use nutcracker::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;

fn ref_scene(stem: &str, sets: &[&str]) -> Scene {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("reference/scenes")
        .join(format!("{stem}.toml"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::load(&p, &sets).unwrap_or_else(|e| panic!("{e}"))
}

fn edmd(scene: &Scene) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    run::run_to_dir(scene, Which::Edmd, dir.path(), Default::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .to_value()
}

fn est(v: &serde_json::Value) -> (f64, f64) {
    (v["value"].as_f64().unwrap(), v["stderr"].as_f64().unwrap())
}

/// Fig. 1b (elastic A, N_B = 40 at α_B = 0.5): the inelastic B sink, Z_B < Z_A with the
/// error bars excluding equality.
#[test]
fn fig1b_inelastic_species_sinks() {
    let s = ref_scene("fig1b", &["run.warmup=300", "run.sampling=3000"]);
    let v = edmd(&s);
    let (za, ea) = est(&v["z_cm"]["A"]);
    let (zb, eb) = est(&v["z_cm"]["B"]);
    let gap = (za - zb) / (ea * ea + eb * eb).sqrt();
    println!(
        "fig1b: Z_A = {za:.3} ± {ea:.3}, Z_B = {zb:.3} ± {eb:.3}: {gap:.1} standard errors apart"
    );
    assert!(zb < za && gap > 3.0, "Z_A {za}±{ea}, Z_B {zb}±{eb}");
    assert_eq!(v["max_overlap"].as_f64().unwrap(), 0.0);
    let (d, de) = est(&v["delta"]);
    assert!(d > 0.0 && d < 1.0 && de > 0.0);
}

fn stress(stem: &str, sets: &[&str]) {
    let s = ref_scene(stem, sets);
    let v = edmd(&s);
    let per_t = v["events_per_time_unit"].as_f64().unwrap();
    let n = s.n_total() as f64;
    // A loose, not a general, bound: TC makes a disk's repeat collisions within t_c
    // elastic, which keeps a gas's event rate near a few N / t_c; it does not bound a
    // jammed bed, whose disks rattle TC-elastically far faster (the event-rate bound
    // `collapse.max_events_per_tc` ends those runs; reference/robustness.md). The stress
    // scenes run here stop before they jam.
    let bound = 5.0 * n / s.tc;
    println!(
        "{stem}: {per_t:.3e} events per time unit (bound {bound:.1e}), max overlap {:.2e}, {} TC-elastic, {:.2} s",
        v["max_overlap"].as_f64().unwrap(), v["tc_elastic_collisions"], v["wall_seconds"].as_f64().unwrap()
    );
    assert!(
        v["max_overlap"].as_f64().unwrap() < 1e-9,
        "{stem}: overlap {}",
        v["max_overlap"]
    );
    assert!(per_t < bound, "{stem}: {per_t} events per time unit");
}

#[test]
fn stress_collapse_prone_mixture() {
    stress(
        "stress-collapse",
        &["run.warmup=100", "run.sampling=200", "run.blocks=4"],
    );
}

#[test]
fn stress_large_neutrally_buoyant_intruders() {
    stress(
        "stress-large",
        &["run.warmup=100", "run.sampling=200", "run.blocks=4"],
    );
}

#[test]
fn stress_settling_on_static_floor() {
    stress(
        "stress-settle",
        &["run.warmup=8", "run.sampling=4", "run.blocks=2"],
    );
}

/// The settling bed under the strict checker (every 2000 events): no overlap beyond
/// 1e-9 σ, nobody below the floor, all finite.
#[test]
fn stress_settle_strict_invariants() {
    let s = ref_scene(
        "stress-settle",
        &["run.warmup=2", "run.sampling=1", "run.blocks=2"],
    );
    let dir = tempfile::tempdir().unwrap();
    let opts = run::Options {
        sim: nutcracker::engine::SimOptions {
            check_every: 2000,
            strict: true,
            ..Default::default()
        },
        ..Default::default()
    };
    run::run_to_dir(&s, Which::Edmd, dir.path(), opts).unwrap_or_else(|e| panic!("{e}"));
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_nutcracker")
}

fn run_cli(scene: &Path, out: &Path, sets: &[&str]) {
    let mut c = Command::new(bin());
    c.arg("run")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .arg("--dump")
        .arg("50");
    for s in sets {
        c.arg("--set").arg(s);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Same scene and seed → bit-identical outputs, across two processes (timings aside).
#[test]
fn same_seed_bit_identical_across_processes() {
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/fig1a.toml");
    let sets = ["run.warmup=20", "run.sampling=40", "run.blocks=4"];
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_cli(&scene, a.path(), &sets);
    run_cli(&scene, b.path(), &sets);
    for f in ["profiles.csv", "gr.csv", "dump.lammpstrj"] {
        let (x, y) = (
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
        );
        assert!(!x.is_empty() && x == y, "{f} differs between two runs");
    }
    let strip = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(p.join("summary.json")).unwrap()).unwrap();
        let m = v.as_object_mut().unwrap();
        m.remove("wall_seconds");
        m.remove("collisions_per_second");
        v
    };
    assert_eq!(strip(a.path()), strip(b.path()));
    // A different seed gives a different run.
    let c = tempfile::tempdir().unwrap();
    run_cli(
        &scene,
        c.path(),
        &[
            "run.warmup=20",
            "run.sampling=40",
            "run.blocks=4",
            "init.seed=2",
        ],
    );
    assert_ne!(
        std::fs::read(a.path().join("profiles.csv")).unwrap(),
        std::fs::read(c.path().join("profiles.csv")).unwrap()
    );
}

/// Effects a scene does not ask for create no events and take the plain code path:
/// static floor → no phase switches; elastic → no TC; one species; no gravity.
#[test]
fn absent_effects_create_no_events() {
    let s = ref_scene(
        "fig1b",
        &[
            "floor.waveform=static",
            "floor.amplitude=0",
            "species.B.restitution=1.0",
            "run.warmup=5",
            "run.sampling=5",
            "run.blocks=2",
        ],
    );
    let v = edmd(&s);
    assert_eq!(v["events"]["phase"], 0);
    assert_eq!(v["tc_elastic_collisions"], 0);
    let path = v["code_path"].as_str().unwrap();
    assert!(
        path.contains("floor=static")
            && path.contains("inelastic=false")
            && path.contains("species=one"),
        "{path}"
    );
    let s = ref_scene(
        "fig1b",
        &[
            "gravity=0",
            "run.warmup=5",
            "run.sampling=5",
            "run.blocks=2",
        ],
    );
    let v = edmd(&s);
    assert!(v["code_path"].as_str().unwrap().contains("gravity=false"));
    // With everything present, every kind shows up.
    let v = edmd(&ref_scene(
        "fig1b",
        &["run.warmup=5", "run.sampling=5", "run.blocks=2"],
    ));
    assert!(
        v["events"]["phase"].as_u64().unwrap() > 0 && v["events"]["floor"].as_u64().unwrap() > 0
    );
}

/// Whether a DEM engine can run here: skip locally with a reason, fail under CI.
fn engine_available(e: nutcracker::engines::Engine) -> bool {
    match nutcracker::engines::runner::find_binary(e, None) {
        Ok(_) => true,
        Err(err) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but {e} is missing: {err}"
            );
            eprintln!("skipping {e} run: {err}");
            false
        }
    }
}

/// A short fig1b run through each DEM engine parses into profiles whose integrals give
/// the particle count of each species, through the same observables code as the EDMD.
#[test]
fn fig1b_through_each_engine_gives_the_right_counts() {
    use nutcracker::engines::Engine;
    for e in [Engine::Lammps, Engine::Liggghts] {
        if !engine_available(e) {
            continue;
        }
        let s = ref_scene(
            "fig1b",
            &[
                "run.warmup=0.2",
                "run.sampling=0.4",
                "run.interval=0.05",
                "run.blocks=2",
            ],
        );
        let dir = tempfile::tempdir().unwrap();
        let (obs, info) = run::run(&s, Which::Dem(e), dir.path(), &Default::default())
            .unwrap_or_else(|err| panic!("{e}: {err}"));
        assert_eq!(obs.n_frames, 8, "{e}: samples");
        for (k, sp) in s.species.iter().enumerate() {
            let integral = obs.density_integral(k);
            assert!(
                (integral - sp.count as f64).abs() < 1e-9 * sp.count as f64,
                "{e}: ∫n_{} L dz = {integral}, N = {}",
                sp.name,
                sp.count
            );
        }
        println!(
            "{e}: {} in {:.1} s wall",
            info.engine_version, info.wall_seconds
        );
        assert!(
            info.engine_version
                .to_lowercase()
                .contains(&e.name().to_lowercase())
                || !info.engine_version.is_empty()
        );
    }
}

/// Errors validated against replicas: on the small comparison scene, the Z_B error that
/// one run quotes (blocks scaled up to the τ-based error) is within a factor 1.5 of the
/// spread of 16 independent replicas, and the ensemble's summary says so.
#[test]
fn one_runs_quoted_error_matches_the_spread_of_replicas() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-small.toml");
    let o = std::process::Command::new(bin())
        .arg("run")
        .arg(&scene)
        .args([
            "--replicas",
            "16",
            "--set",
            "run.sampling=10000",
            "-q",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p.join("summary.json")).unwrap()).unwrap()
    };
    let ens = read(dir.path());
    assert_eq!(ens["replicas"]["count"], 16);
    assert_eq!(ens["replicas"]["error_basis"], "replicas");
    assert_eq!(ens["replicas"]["dof"], 15.0);
    let mut quoted = Vec::new();
    let mut values = Vec::new();
    for r in 0..16 {
        let s = read(&dir.path().join("replicas").join(format!("r{r:02}")));
        assert_eq!(s["replicas"]["count"], 1);
        assert_eq!(s["scene"]["seed"], 3 + r);
        let (v, e) = est(&s["z_cm"]["B"]);
        values.push(v);
        quoted.push(e);
        assert!(s["stationarity"]["Z_B"]["tau"].as_f64().unwrap() > 0.0);
    }
    let m = values.iter().sum::<f64>() / 16.0;
    let spread = (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 15.0).sqrt();
    quoted.sort_by(f64::total_cmp);
    let median = 0.5 * (quoted[7] + quoted[8]);
    println!("Z_B: spread of 16 replicas {spread:.4}, median quoted single-run error {median:.4}");
    assert!(
        median / spread < 1.5 && spread / median < 1.5,
        "quoted {median} vs spread {spread}"
    );
    // The ensemble's error is that spread over √16.
    let (_, e) = est(&ens["z_cm"]["B"]);
    assert!(
        (e - spread / 4.0).abs() < 1e-9 * spread.max(1.0),
        "{e} vs {}",
        spread / 4.0
    );
}

/// `run.equilibrate = "auto"`: the warm-up lasts until Z_i and T_i are stationary (the
/// small bed starts from a lattice and settles within a few hundred units), and a ceiling
/// too short for that is reported as "not stationary after T".
#[test]
fn automatic_warm_up_runs_until_stationary_or_says_it_did_not() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-small.toml");
    let go = |sets: &[&str]| -> serde_json::Value {
        let dir = tempfile::tempdir().unwrap();
        let mut c = std::process::Command::new(bin());
        c.arg("run")
            .arg(&scene)
            .args(["-q", "--out"])
            .arg(dir.path());
        for s in sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&std::fs::read(dir.path().join("summary.json")).unwrap()).unwrap()
    };
    let s = go(&["run.equilibrate=auto", "run.warmup=0", "run.sampling=1000"]);
    let w = s["warmup_used"].as_f64().unwrap();
    assert_eq!(s["equilibrated"], true, "{s:#}");
    assert!(w >= 25.0 && w <= 2000.0, "warm-up {w}");
    let s = go(&[
        "run.equilibrate=auto",
        "run.warmup=0",
        "run.max_warmup=5",
        "run.sampling=1000",
    ]);
    assert_eq!(s["equilibrated"], false, "{s:#}");
    assert_eq!(s["warmup_used"], 5.0);
    assert!(s["equilibration"]
        .as_str()
        .unwrap()
        .contains("not stationary after 5"));
    // A fixed warm-up is what it was.
    let s = go(&["run.equilibrate=fixed", "run.sampling=1000"]);
    assert_eq!(s["warmup_used"], 50.0);
    assert!(s.get("equilibrated").is_none());
    // Auto is the default on a vibrated bed (session 12), from the same minimum.
    let s = go(&["run.sampling=1000"]);
    assert_eq!(s["equilibrated"], true, "{s:#}");
    assert!(s["warmup_used"].as_f64().unwrap() >= 50.0, "{s:#}");
    // A bed cooling on a static floor has no steady state to wait for: fixed by default.
    let s = go(&[
        "floor.waveform=static",
        "floor.amplitude=0",
        "run.warmup=2",
        "run.sampling=10",
    ]);
    assert_eq!(s["warmup_used"], 2.0, "{s:#}");
    assert!(s.get("equilibrated").is_none(), "{s:#}");
}

/// The TC model's kept dissipation (`tc_kept_dissipation`) predicts how much TC heats
/// the EDMD: calib-small at collapse.tc = 3e-3 against 1e-5 (the hard-disk limit; 1e-4
/// and 1e-6 agree with it within 0.3 %). Measured with 8 × 20 000 units: kept 3.15 %,
/// T_A +4.3 % (ratio 1.37, `compare::record::TC_BIAS_PER_KEPT` = 1.4). Here 4 × 4000
/// units: T_A to ≈ 0.2 %, so the ratio to ≈ ±0.1.
#[test]
fn tc_kept_dissipation_predicts_the_heating_by_tc() {
    let t_a = |tc: &str| {
        let s = ref_scene(
            "calib-small",
            &[
                &format!("collapse.tc={tc}"),
                "run.sampling=4000",
                "run.equilibrate=fixed",
                "run.warmup=100",
            ],
        );
        let dir = tempfile::tempdir().unwrap();
        let v = run::run_replicas_to_dir(&s, Which::Edmd, dir.path(), Default::default(), 4, 2)
            .unwrap_or_else(|e| panic!("{e}"))
            .to_value();
        (
            v["stationarity"]["T_A"]["mean"].as_f64().unwrap(),
            v["tc_kept_dissipation"].as_f64().unwrap_or(0.0),
        )
    };
    let (hot, kept) = t_a("3e-3");
    let (limit, kept_limit) = t_a("1e-5");
    let ratio = (hot / limit - 1.0) / kept;
    println!("T_A {hot:.4} (tc 3e-3, kept {kept:.4}) vs {limit:.4} (tc 1e-5, kept {kept_limit:.2e}): bias / kept = {ratio:.2}");
    assert!((0.02..0.05).contains(&kept), "kept {kept}");
    assert!(kept_limit < 1e-3, "kept at 1e-5: {kept_limit}");
    let k = nutcracker::compare::record::TC_BIAS_PER_KEPT;
    assert!(
        (ratio - k).abs() < 0.35 * k,
        "bias / kept = {ratio}, constant {k}"
    );
}
