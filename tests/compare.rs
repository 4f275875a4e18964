//! `nutcracker compare` end to end: the real engines agree on a small scene and the exit
//! code says so; a deliberately wrong DEM deck is caught (exit 1); earlier runs are reused;
//! the HTML report renders in a real browser.

use crate::common::need;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn small() -> PathBuf {
    root().join("tests/scenes/good/compare-small.toml")
}

fn compare(args: &[&str], out: &Path) -> (i32, serde_json::Value, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .arg("compare")
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .output()
        .expect("run nutcracker");
    let code = o.status.code().unwrap_or(-1);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let json = std::fs::read_to_string(out.join("comparison.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    (code, json, err)
}

#[test]
fn three_engines_agree_on_a_small_scene_and_exit_zero() {
    if !(need("lmp", "LAMMPS") && need("liggghts", "LIGGGHTS")) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, c, err) = compare(&[small().to_str().unwrap()], dir.path());
    println!(
        "{}",
        std::fs::read_to_string(dir.path().join("report.md")).unwrap_or_default()
    );
    assert_eq!(code, 0, "stderr: {err}\n{c:#}");
    assert_eq!(c["agree"], true);
    let runs = c["runs"].as_array().unwrap();
    let labels: Vec<&str> = runs.iter().map(|r| r["label"].as_str().unwrap()).collect();
    assert_eq!(labels, ["lammps", "liggghts", "edmd", "edmd-matched"]);
    // Every engine finds the reverse Brazil nut effect (heavier B at the bottom) here.
    for r in runs {
        assert_eq!(r["verdict"]["kind"], "b_at_bottom", "{r:#}");
    }
    // Every single run passes its drift tests. The matched ensemble's mean may still
    // drift (its 16 replicas resolve a residual transient no single run can): the report
    // says so in a note and the protocol check, not the flag, decides (c["stationary"]).
    for r in &runs[..3] {
        assert_eq!(r["stationary"], true, "{r:#}");
    }
    if runs[3]["stationary"] != true {
        let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
        assert!(
            md.contains("replicas still drifts within the window"),
            "{md}"
        );
    }
    assert_eq!(runs[3]["replicas"], 16);
    // The verdict: edmd-matched vs lammps, vs liggghts, lammps vs liggghts; the steady
    // state pairs: the long EDMD run vs each engine.
    assert_eq!(c["matched"].as_array().unwrap().len(), 3);
    assert_eq!(c["pairs"].as_array().unwrap().len(), 2);
    assert_eq!(c["stationary"], true);
    // Power per quantity and engine: finite, positive, and a quantity of every kind.
    let mdd = c["mdd"].as_array().unwrap();
    for q in ["Z_B/Z_A", "T_A (mean)", "n_A(z)", "T_A(z)"] {
        for e in ["lammps", "liggghts"] {
            let m = mdd
                .iter()
                .find(|m| m["quantity"] == q && m["engine"] == e)
                .unwrap_or_else(|| panic!("no MDD for {q}, {e}"));
            let rel = m["rel"].as_f64().unwrap();
            assert!(rel > 0.0 && rel < 1.0, "{q} {e}: {rel}");
        }
    }
    // Every run's summary says how stationary it was and where its errors come from.
    for r in runs {
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(
                dir.path()
                    .join(r["dir"].as_str().unwrap())
                    .join("summary.json"),
            )
            .unwrap(),
        )
        .unwrap();
        for q in ["Z_A", "Z_B", "T_A", "T_B", "Z_B/Z_A", "delta"] {
            let st = &s["stationarity"][q];
            for k in ["t0", "g", "n_eff", "stationary", "tau"] {
                assert!(
                    !st[k].is_null(),
                    "{}: stationarity.{q}.{k} missing",
                    r["label"]
                );
            }
        }
        assert!(s["replicas"]["count"].as_u64().unwrap() >= 1);
    }
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    // The first screen: the headline with its MDDs, then stationarity, then power.
    let head: String = md.lines().take(30).collect::<Vec<_>>().join("\n");
    assert!(
        head.contains("all engines agree") && head.contains("detected at 3σ with 80 % power"),
        "{head}"
    );
    assert!(
        head.contains("## Stationarity") && head.contains("## What this comparison can detect"),
        "{head}"
    );
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("all engines agree") && html.contains("<svg"));
    // Self-contained: no scripts, stylesheets or images fetched from anywhere.
    assert!(!html.contains("<script") && !html.contains("<link") && !html.contains("<img"));
}

#[test]
fn a_dem_restitution_off_by_0_2_is_a_discrepancy_with_exit_1() {
    if !need("lmp", "LAMMPS") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, c, err) = compare(
        &[
            small().to_str().unwrap(),
            "--engines",
            "edmd,lammps",
            "--set",
            "dem.restitution_offset=-0.2",
        ],
        dir.path(),
    );
    println!(
        "{}",
        std::fs::read_to_string(dir.path().join("report.md")).unwrap_or_default()
    );
    assert_eq!(code, 1, "stderr: {err}");
    assert_eq!(c["agree"], false);
    let d = c["discrepancies"].as_array().unwrap();
    // Less elastic DEM disks: a colder, lower bed — Z_A and T_A far off.
    assert!(
        d.iter()
            .any(|x| x["pair"] == "edmd-matched vs lammps" && x["what"] == "Z_A"),
        "{d:#?}"
    );
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("discrepanc"));
}

/// DEM runs stopped inside the transient (no warm-up, a 30-unit window from the
/// lattice): the report says "DEM too short: not stationary" with exit 1, and raises no
/// physics discrepancy, because EDMD runs of the same protocol show the same transient.
#[test]
fn a_dem_run_inside_its_transient_is_not_stationary_and_matches_its_protocol() {
    if !need("lmp", "LAMMPS") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("tests/scenes/good/compare-transient.toml");
    let (code, c, err) = compare(&[scene.to_str().unwrap()], dir.path());
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap_or_default();
    println!("{md}");
    assert_eq!(code, 1, "stderr: {err}");
    assert_eq!(c["stationary"], false);
    let why = c["stationarity_failures"].as_array().unwrap();
    assert!(
        why.iter().any(|w| w
            .as_str()
            .unwrap()
            .starts_with("DEM too short: not stationary")),
        "{why:#?}"
    );
    // The matched comparison agrees: no physics discrepancy.
    assert_eq!(c["discrepancies"].as_array().unwrap().len(), 0, "{c:#}");
    assert!(c["headline"]
        .as_str()
        .unwrap()
        .starts_with("DEM too short: not stationary"));
    // While the window is not the steady state: the EDMD runs of the DEM's protocol
    // against the long run (the protocol check) find the transient. (The DEM run against
    // the steady state is too short to see it by itself since its temperatures count
    // the energy held in contacts: before, a 30-unit window from the lattice read its
    // gas up to 2σ colder, which looked like a discrepancy.)
    let pc = &c["protocol_check"];
    let beyond = |k: &str| {
        pc[k]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["beyond"] == true)
    };
    assert!(
        beyond("scalars") && beyond("profiles"),
        "protocol check: {pc:#}"
    );
    assert!(md
        .lines()
        .take(12)
        .any(|l| l.contains("DEM too short: not stationary")));
}

/// The report's row of the (only) restitution setting of a calibration.json.
fn restitution_report_row(c: &serde_json::Value) -> serde_json::Value {
    c["power"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["injected"] == "restitution" && r["quantity"] == "report")
        .unwrap()
        .clone()
}

/// A reduced calibration: the harness still sees a 0.05 restitution offset in the DEM
/// and does not raise false alarms on most seeds. The DEM protocol is shortened with
/// `--set` (warm-up 200, window 150: the scene's own 400 + 500 is set for the power of
/// the full calibration and would take ~17 CPU minutes here).
#[test]
fn reduced_calibration_sees_a_restitution_offset_and_few_false_alarms() {
    if !need("lmp", "LAMMPS") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .arg("calibrate")
        .arg(root().join("reference/scenes/calib-small.toml"))
        .args([
            "--set",
            r#"compare.dem=["run.warmup=200", "run.sampling=150", "run.blocks=10", "dem.steps_per_contact=25"]"#,
            "--seeds",
            "3",
            "--only",
            "none,restitution-0.05",
            "--quiet",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("run nutcracker");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("calibration.json")).unwrap(),
    )
    .unwrap();
    println!("{}", String::from_utf8_lossy(&o.stdout));
    assert!(
        c["sets"][0].as_str().unwrap().contains("run.sampling=150"),
        "the --set is recorded: {c:#}"
    );
    let fa = c["false_alarms"].as_u64().unwrap();
    assert!(fa <= 1, "false alarms on {fa} of 3 seeds: {c:#}");
    let row = restitution_report_row(&c);
    assert!(row["detections"].as_u64().unwrap() >= 2, "{row:#}");
    assert!(dir.path().join("power.csv").exists() && dir.path().join("power.svg").exists());
}

/// The harness's own statistics, calibrated (issue 14): with the EDMD standing in for
/// the DEM (`calibrate --stand-in`) the null hypothesis holds exactly, so on 30 seeds of
/// the calibration scene's full protocol the report may flag only about its nominal
/// family-wise rate (6.0 %; the checked-in 120 seeds: reference/calibration/), every
/// matched scalar's z must have unit width, and a restitution offset of 0.005 — a
/// quarter of the DEM target's 0.02 — must be seen on most seeds. No engine is needed.
#[test]
fn stand_in_calibration_holds_its_false_alarm_rate_and_sees_a_small_offset() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .arg("calibrate")
        .arg(root().join("reference/scenes/calib-small.toml"))
        .args([
            "--stand-in",
            "--seeds",
            "30",
            "--only",
            "none,restitution-0.005",
            "--seeds-for",
            "restitution-0.005=6",
            "--jobs",
            "2",
            "--quiet",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("run nutcracker");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let c = read(&dir.path().join("calibration.json"));
    assert_eq!(c["stand_in"], true);
    let fa = c["false_alarms"].as_u64().unwrap();
    // Nominal 6.0 %: 1.8 of 30 expected; 6 or more has a probability of 3 % at the
    // nominal rate and of 50 % at 3× it.
    assert!(fa <= 5, "false alarms on {fa} of 30 seeds: {c:#}");
    let row = restitution_report_row(&c);
    assert!(row["detections"].as_u64().unwrap() >= 5, "{row:#}");
    // Unit width of the matched scalar tests over the null seeds (180 z's: the SD of
    // their SD is about 5 %).
    let mut zs = Vec::new();
    for k in 0..30u64 {
        let t = dir
            .path()
            .join(format!("trials/none/seed-{}/comparison.json", 1 + 1000 * k));
        let cmp = read(&t);
        for m in cmp["matched"].as_array().unwrap() {
            if m["a"] == "edmd-matched" {
                for s in m["scalars"].as_array().unwrap() {
                    zs.push(s["z"].as_f64().unwrap());
                }
            }
        }
    }
    assert_eq!(zs.len(), 180);
    let n = zs.len() as f64;
    let mean = zs.iter().sum::<f64>() / n;
    let sd = (zs.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!("matched scalar z over 30 null seeds: mean {mean:+.3}, SD {sd:.3}");
    assert!(
        mean.abs() < 0.3 && (0.8..1.25).contains(&sd),
        "mean {mean}, SD {sd}"
    );
}

#[test]
fn edmd_only_comparison_reuses_complete_runs_and_reports_errors_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let s = small();
    let args = [
        s.to_str().unwrap(),
        "--engines",
        "edmd",
        "--set",
        "run.sampling=2000",
    ];
    let (code, c, err) = compare(&args, dir.path());
    assert_eq!(code, 0, "{err}");
    assert_eq!(c["runs"][0]["reused"], false);
    let (code, c, _) = compare(&args, dir.path());
    assert_eq!(code, 0);
    assert_eq!(
        c["runs"][0]["reused"], true,
        "a complete run of the same hash is reused"
    );
    // A different scene hash is not reused.
    let args2 = [
        s.to_str().unwrap(),
        "--engines",
        "edmd",
        "--set",
        "run.sampling=1000",
    ];
    let (_, c, _) = compare(&args2, dir.path());
    assert_eq!(c["runs"][0]["reused"], false);
    // Errors exit 2 with one message naming the problem.
    let (code, _, err) = compare(
        &[s.to_str().unwrap(), "--engines", "edmd,gromacs"],
        dir.path(),
    );
    assert_eq!(code, 2);
    assert!(err.contains("gromacs"), "{err}");
    let (code, _, err) = compare(
        &[s.to_str().unwrap(), "--set", "compare.tolerance=-1"],
        dir.path(),
    );
    assert_eq!(code, 2);
    assert!(err.contains("compare.tolerance"), "{err}");
}

#[test]
fn the_html_report_renders_in_headless_chromium() {
    if !need("chromium", "Debian package chromium") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let s = small();
    let (code, _, err) = compare(
        &[
            s.to_str().unwrap(),
            "--engines",
            "edmd",
            "--set",
            "run.sampling=2000",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let html = dir.path().join("report.html");
    let png = dir.path().join("shot.png");
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1200,1600",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", html.display()))
        .output()
        .expect("run chromium");
    let bytes = std::fs::read(&png).unwrap_or_else(|e| {
        panic!(
            "no screenshot ({e}); chromium said: {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    assert_eq!(&bytes[1..4], b"PNG");
    // A blank page compresses to a few kB; tables and plots do not.
    assert!(
        bytes.len() > 30_000,
        "screenshot only {} bytes",
        bytes.len()
    );
}

/// The report's detection rate and seed count for `injected` of `size` in a
/// calibration.json.
fn report_row(c: &serde_json::Value, injected: &str, size: f64) -> (f64, u64) {
    let r = c["power"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| {
            r["injected"] == injected
                && r["quantity"] == "report"
                && (r["size"].as_f64().unwrap() - size).abs() < 1e-12
        })
        .unwrap_or_else(|| panic!("no report row for {injected} {size}"));
    (
        r["detection_rate"].as_f64().unwrap(),
        r["seeds"].as_u64().unwrap(),
    )
}

/// Issue 14: the checked-in calibration (`reference/calibration/calib-small/`) is that
/// of the scene as it is now — same physics hash, same DEM protocol and replica counts —
/// with ≥ 20 seeds at zero injection and for a 10 % heavier B, and the harness sees a
/// restitution offset of 0.02 on at least 80 % of its seeds. Changing the scene or its
/// [compare] protocol fails here until the calibration is run again. It also holds the
/// issue's targets against LAMMPS: ≤ 10 % false alarms at zero injection and a 10 %
/// heavier B seen on ≥ 80 % of the seeds (reference/calibration/README.md).
#[test]
fn checked_in_calibration_is_the_scenes_and_sees_a_restitution_offset() {
    let dir = root().join("reference/calibration/calib-small");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calibration.json")).unwrap())
            .unwrap();
    let s = nutcracker::scene::Scene::load(&root().join("reference/scenes/calib-small.toml"), &[])
        .unwrap();
    assert_eq!(
        c["scene_hash"],
        s.hash.as_str(),
        "the scene's physics changed"
    );
    assert_eq!(
        c["dem_protocol"],
        serde_json::json!(s.compare.dem),
        "compare.dem changed"
    );
    assert_eq!(c["dem_replicas"], s.compare.dem_replicas);
    assert_eq!(c["matched_replicas"], s.compare.matched_replicas);
    assert!(
        c["sets"].as_array().is_none_or(|a| a.is_empty()),
        "{}",
        c["sets"]
    );
    let report = |injected: &str, size: f64| report_row(&c, injected, size);
    let (fa, n) = report("none", 0.0);
    assert!(
        n >= 20 && fa <= 0.10,
        "false alarms {fa} over {n} null seeds"
    );
    assert_eq!(c["false_alarm_rate"].as_f64().unwrap(), fa);
    let (p, n) = report("mass_B", 0.1);
    assert!(
        n >= 20 && p >= 0.8,
        "B mass +10 %: detected on {p} of {n} seeds"
    );
    let (p, n) = report("restitution", 0.02);
    assert!(
        n >= 5 && p >= 0.8,
        "restitution 0.02: detected on {p} of {n} seeds"
    );
}

/// Issue 14: the checked-in stand-in calibration (`calib-small-stand-in/`: the EDMD in
/// place of the DEM, so the null hypothesis holds exactly) is that of the scene as it is
/// now, and on it the harness meets the issue's targets: ≤ 10 % false alarms over ≥ 100
/// seeds, a 0.02 restitution offset and a 10 % heavier B each seen on ≥ 80 % of ≥ 20
/// seeds; every matched scalar test has a null SD within 0.8–1.25.
#[test]
fn checked_in_stand_in_calibration_meets_the_targets() {
    let dir = root().join("reference/calibration/calib-small-stand-in");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calibration.json")).unwrap())
            .unwrap();
    let s = nutcracker::scene::Scene::load(&root().join("reference/scenes/calib-small.toml"), &[])
        .unwrap();
    assert_eq!(c["stand_in"], true);
    assert_eq!(
        c["scene_hash"],
        s.hash.as_str(),
        "the scene's physics changed"
    );
    assert_eq!(
        c["dem_protocol"],
        serde_json::json!(s.compare.dem),
        "compare.dem changed"
    );
    assert_eq!(c["matched_replicas"], s.compare.matched_replicas);
    let row = |injected: &str, size: f64| report_row(&c, injected, size);
    let (fa, n) = row("none", 0.0);
    assert!(n >= 100 && fa <= 0.10, "false alarms {fa} over {n} seeds");
    for (kind, size) in [("restitution", 0.02), ("mass_B", 0.1)] {
        let (p, n) = row(kind, size);
        assert!(n >= 20 && p >= 0.8, "{kind} {size}: {p} over {n} seeds");
    }
    let widths = c["null_widths"].as_array().unwrap();
    for name in ["Z_A", "Z_B", "T_A (mean)", "T_B (mean)", "Z_B/Z_A", "δ"] {
        let w = widths
            .iter()
            .find(|w| w["test"] == name)
            .unwrap_or_else(|| panic!("no null width of {name}"));
        let sd = w["sd"].as_f64().unwrap();
        assert!((0.8..1.25).contains(&sd), "{name}: null SD {sd}");
    }
}
