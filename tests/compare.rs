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
    let engines: Vec<&str> = runs.iter().map(|r| r["engine"].as_str().unwrap()).collect();
    assert_eq!(engines, ["lammps", "liggghts", "edmd"]);
    // Every engine finds the reverse Brazil nut effect (heavier B at the bottom) here.
    for r in runs {
        assert_eq!(r["verdict"]["kind"], "b_at_bottom", "{r:#}");
    }
    // edmd vs lammps, edmd vs liggghts, lammps vs liggghts.
    assert_eq!(c["pairs"].as_array().unwrap().len(), 3);
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("All engines agree") && html.contains("<svg"));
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
            .any(|x| x["pair"] == "edmd vs lammps" && x["what"] == "Z_A"),
        "{d:#?}"
    );
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("discrepanc"));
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
