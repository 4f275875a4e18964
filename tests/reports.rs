//! Issue 17, "the reports contain no empty table and no unitless axis": the comparison
//! and cost pages re-rendered from their checked-in data (`nutcracker report DIR`, no
//! engine runs), and the reproduction page of a tiny reproduce run (tests/sweep.rs),
//! parsed: every `<table>` has a body row, every axis label names a unit in brackets or
//! says it is dimensionless, every plot is one self-contained `<svg>`.

use std::path::Path;
use std::process::Command;

/// The checks every report page passes. Returns the number of axis labels seen.
pub fn check_page(html: &str) -> usize {
    assert!(
        html.starts_with("<!DOCTYPE html>"),
        "{}",
        &html[..80.min(html.len())]
    );
    let mut tables = 0;
    for t in html.split("<table").skip(1) {
        let t = &t[..t.find("</table>").expect("closed table")];
        let body = t.split("<tbody>").nth(1).unwrap_or(t);
        assert!(
            body.contains("<tr"),
            "a table without a body row: <table{t}"
        );
        tables += 1;
    }
    assert!(tables > 0, "no table at all");
    let mut labels = 0;
    for l in html.split(r#"class="axis-label""#).skip(1) {
        let text = &l[l.find('>').unwrap() + 1..l.find("</text>").unwrap()];
        let unit = text.ends_with(']') && text.contains(" [") && !text.ends_with("[]");
        assert!(
            unit || text.ends_with("(dimensionless)"),
            "axis label without a unit: {text:?}"
        );
        labels += 1;
    }
    // Self-contained: nothing fetched, nothing run.
    for bad in ["<script", "<img", "<link", "href=\"http", "src=\"http"] {
        assert!(!html.contains(bad), "the page holds {bad}");
    }
    assert!(
        !html.contains("NaN") && !html.contains("inf\""),
        "a non-finite number"
    );
    labels
}

fn render(dir: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_nutcracker"))
        .current_dir(root)
        .args(["report", dir, "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = out.path().to_path_buf();
    (out, p)
}

#[test]
fn the_comparison_page_has_no_empty_table_and_no_unitless_axis() {
    let (_t, out) = render("reference/fig1b/compare");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // Two axes per panel label: density, temperature (each with a residual panel) per
    // species and T_B/T_A.
    assert!(check_page(&html) >= 2 * 4 + 4 + 2, "too few axes");
    assert!(html.contains("T_A [m_A (Aω)²]") && html.contains("per-bin z [σ]"));
    // The re-render changes no number: the Markdown is the checked-in one.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let old = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/fig1b/compare/report.md"),
    )
    .unwrap();
    let trim = |s: &str| s.lines().map(str::trim_end).collect::<Vec<_>>().join("\n");
    assert_eq!(trim(&md), trim(&old));
}

#[test]
fn the_cost_page_has_no_empty_table_and_no_unitless_axis() {
    let (_t, out) = render("reference/cost/fig1b");
    let html = std::fs::read_to_string(out.join("cost.html")).unwrap();
    assert!(check_page(&html) >= 8, "too few axes");
    // No --accuracy: the section says why instead of showing an empty table.
    assert!(html.contains("Not computed: --accuracy was not given"));
    assert!(!html.contains("7.024814731040727e-3") && html.contains("edmd-tc7.02e-3"));
    // Once per key: the DEM scene line does not repeat run.warmup.
    let dem = html.split("DEM scene:").nth(1).unwrap();
    let dem = &dem[..dem.find("</li>").unwrap()];
    assert_eq!(dem.matches("run.warmup").count(), 1, "{dem}");
}
