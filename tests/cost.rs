//! `nutcracker cost` bookkeeping on the small comparison scene: EDMD errors fall with
//! sampling time, EDMD prefixes are exactly the shorter runs, runs beyond the budget are
//! planned with an estimate and not run, and the DEM distance from the EDMD falls with kn.

use crate::common::need;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn small() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-small.toml")
}

fn nutcracker(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .args(args)
        .output()
        .expect("run nutcracker");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

fn cost(out: &Path, extra: &[&str]) -> Value {
    let scene = small();
    let mut args = vec![
        "cost",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    let (ok, err) = nutcracker(&args);
    assert!(ok, "nutcracker cost failed: {err}");
    serde_json::from_str(&std::fs::read_to_string(out.join("cost.json")).unwrap()).unwrap()
}

fn entry<'a>(c: &'a Value, label: &str) -> &'a Value {
    c["entries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["label"] == label)
        .unwrap_or_else(|| panic!("no entry {label}"))
}

/// (value, calibrated error, own block error) of a quantity of an entry.
fn q(e: &Value, list: &str, name: &str) -> (f64, f64, f64) {
    let q = e[list]
        .as_array()
        .unwrap()
        .iter()
        .find(|q| q["name"] == name)
        .unwrap_or_else(|| panic!("no {name} in {}", e["label"]));
    (
        q["value"]["value"].as_f64().unwrap(),
        q["value"]["stderr"].as_f64().unwrap(),
        q["raw_stderr"].as_f64().unwrap(),
    )
}

#[test]
fn edmd_errors_fall_with_sampling_and_prefixes_equal_separate_runs() {
    let dir = tempfile::tempdir().unwrap();
    let c = cost(
        dir.path(),
        &[
            "--engines",
            "none",
            "--samplings",
            "100,400,12800",
            "--tc",
            "0,1e-3",
            "--tc-sampling",
            "100",
            "--sizes",
            "0",
            "--budget",
            "600",
        ],
    );
    for l in [
        "edmd-t100",
        "edmd-t400",
        "edmd-t12800",
        "edmd-tc0",
        "edmd-tc1e-3",
    ] {
        assert_eq!(entry(&c, l)["status"], "run", "{l}");
    }
    // 32 times the sampling: the block errors shrink by about sqrt(32) ≈ 5.7 once the
    // blocks are longer than the correlation time (measured here: 4.8–6×, while from
    // t = 100 to 800 they stay flat, the blocks being shorter than it); 0.4 is a margin.
    for name in ["Z_A", "Z_B", "Z_B/Z_A"] {
        let short = q(entry(&c, "edmd-t400"), "quantities", name).2;
        let long = q(entry(&c, "edmd-t12800"), "quantities", name).2;
        assert!(long < 0.4 * short, "{name}: {short} → {long}");
    }
    let law = c["laws"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["quantity"] == "Z_A")
        .unwrap();
    assert!(law["law"]["c"].as_f64().unwrap() > 0.0);
    // A prefix is the run of that length: same samples, same numbers.
    let sep = dir.path().join("separate");
    let (ok, err) = nutcracker(&[
        "run",
        small().to_str().unwrap(),
        "-o",
        sep.to_str().unwrap(),
        "-q",
        "--set",
        "run.sampling=400",
    ]);
    assert!(ok, "{err}");
    let read = |p: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (read(&dir.path().join("runs/edmd-t400")), read(&sep));
    assert_eq!(a["scene"]["hash"], b["scene"]["hash"]);
    for k in ["z_cm", "z_ratio", "delta", "n_samples"] {
        assert_eq!(a[k], b[k], "{k}");
    }
    // Reports: a CSV row per entry, inline SVG, provenance.
    let csv = std::fs::read_to_string(dir.path().join("cost.csv")).unwrap();
    let rows = csv.lines().filter(|l| !l.starts_with('#')).count();
    assert_eq!(rows, 1 + c["entries"].as_array().unwrap().len());
    assert!(csv.contains("Z_A_err") && csv.contains("nproc"));
    let html = std::fs::read_to_string(dir.path().join("cost.html")).unwrap();
    assert!(html.contains("<svg") && !html.contains("<script") && html.contains("git commit"));
    assert!(c["machine"]["nproc"].as_u64().unwrap() >= 1);
    assert!(
        entry(&c, "edmd-tc0")["collisions_per_cpu_second"]
            .as_f64()
            .unwrap()
            > 0.0
    );
}

#[test]
fn runs_beyond_the_budget_are_planned_with_an_estimate_not_run() {
    let dir = tempfile::tempdir().unwrap();
    let c = cost(
        dir.path(),
        &[
            "--engines",
            "none",
            "--samplings",
            "100,20000",
            "--tc",
            "1e-3",
            "--tc-sampling",
            "20000",
            "--sizes",
            "0",
            "--budget",
            "0",
        ],
    );
    // The probe and the shortest reference always run.
    assert_eq!(entry(&c, "edmd-probe")["status"], "run");
    assert_eq!(entry(&c, "edmd-t100")["status"], "run");
    for l in ["edmd-t20000", "edmd-tc1e-3"] {
        let e = entry(&c, l);
        assert_eq!(e["status"], "planned", "{l}");
        assert!(e["estimated_cpu"].as_f64().unwrap() > 0.0, "{e:#}");
        assert!(e["cpu_seconds"].is_null());
        assert!(!dir.path().join("runs").join(l).exists(), "{l} ran");
    }
    let md = std::fs::read_to_string(dir.path().join("cost.md")).unwrap();
    assert!(md.contains("planned, not run, estimated"), "{md}");
}

#[test]
fn dem_distance_from_the_edmd_falls_with_stiffness() {
    if !need("lmp", "LAMMPS") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // kn = 100 is so soft (floor contact ≈ 0.7 of the floor period) that the bed sinks:
    // measured Z_A 3.66 against the EDMD's 5.17. kn = 3e3 was tried and differs from
    // 1e5 by less than the noise of these short runs.
    let c = cost(
        dir.path(),
        &[
            "--engines",
            "lammps",
            "--samplings",
            "400,3200",
            "--kn",
            "1e2,1e5",
            "--steps",
            "50",
            "--tc",
            "1e-3",
            "--tc-sampling",
            "100",
            "--sizes",
            "0",
            "--dem-sampling",
            "100",
            "--budget",
            "900",
        ],
    );
    let soft = entry(&c, "lammps-kn1e2-s50");
    let stiff = entry(&c, "lammps-kn1e5-s50");
    assert_eq!(soft["status"], "run");
    assert_eq!(stiff["status"], "run");
    let (ds, es, _) = q(soft, "distance", "Z_A");
    let (dk, ek, _) = q(stiff, "distance", "Z_A");
    assert!(
        ds.abs() > dk.abs() + 3.0 * es.hypot(ek),
        "{ds} ± {es} vs {dk} ± {ek}"
    );
    // The cost bookkeeping: each DEM run's CPU time and steps are recorded, and the
    // stiffer run costs more per time unit.
    let per_tu = |e: &Value| {
        e["cpu_seconds"].as_f64().unwrap()
            / (e["warmup"].as_f64().unwrap() + e["sampling"].as_f64().unwrap())
    };
    assert!(stiff["dem_steps"].as_u64().unwrap() > 10 * soft["dem_steps"].as_u64().unwrap());
    assert!(per_tu(stiff) > per_tu(soft));
    let ex = c["extrapolations"].as_array().unwrap();
    assert!(ex
        .iter()
        .any(|x| x["method"] == "lammps" && x["quantity"] == "Z_A"));
}

/// Issue 19: one headline, printed identically wherever it appears. The checked-in study's
/// ratios, formatted by the one formatter, must be the text of `cost.md`, of `compare`'s
/// report of fig1b and of `reference/benchmarks.md`; a page left behind after the study
/// changed fails here.
#[test]
fn the_cost_headline_reads_the_same_on_every_page() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let study: nutcracker::cost::CostStudy = serde_json::from_str(
        &std::fs::read_to_string(root.join("reference/cost/fig1b/cost.json")).unwrap(),
    )
    .unwrap();
    assert!(study.headline.len() >= 2, "one headline per DEM engine");
    let pages = [
        "reference/cost/fig1b/cost.md",
        "reference/fig1b/compare/report.md",
        "reference/benchmarks.md",
    ];
    for h in &study.headline {
        let text = nutcracker::cost::headline::ratio_text(h.ratio, h.ratio_err);
        assert!(h.line.contains(&text), "{}: line {:?}", h.engine, h.line);
        for p in pages {
            let page = std::fs::read_to_string(root.join(p)).unwrap();
            assert!(
                page.contains(&text),
                "{p} does not print {}'s headline {text}",
                h.engine
            );
        }
    }
}
