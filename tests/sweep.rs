//! Sweeps through the built binary: an interrupted sweep (a point budget, a real
//! SIGTERM) resumes without recomputing finished points, a stale result is recomputed,
//! `--slurm` writes an array script whose tasks run by hand and `gather` merges them,
//! points.csv holds the summaries' numbers, and parallel points are bit-identical to
//! serial ones.

use nutcracker::observe::stats::Estimate;
use nutcracker::sweep::{verdict, Sweep};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant, SystemTime};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_nutcracker")
}

fn cli(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(bin())
        .args(args)
        .output()
        .expect("run nutcracker");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A 2 × 2 sweep of tiny fig1b runs (`sampling` time units each) in a fresh directory.
fn tiny(sampling: f64) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/fig1b.toml");
    std::fs::copy(&scene, dir.path().join("base.toml")).unwrap();
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "version = 1\nname = \"tiny\"\nscene = \"base.toml\"\n[set]\n\"run.warmup\" = 5.0\n\
             \"run.equilibrate\" = \"fixed\"\n\
             \"run.sampling\" = {sampling:?}\n\"run.blocks\" = 4\n[grid]\n\
             \"species.B.restitution\" = [0.5, 0.9]\n\"species.B.mass\" = [0.5, 1.0]\n"
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    (dir, sweep, out)
}

fn summary(out: &Path, id: &str) -> PathBuf {
    out.join("points").join(id).join("summary.json")
}

fn done(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(out.join("points"))
        .map(|r| {
            r.filter_map(|e| {
                let e = e.ok()?;
                let id = e.file_name().to_string_lossy().into_owned();
                summary(out, &id).exists().then_some(id)
            })
            .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn stamp(p: &Path) -> (SystemTime, Vec<u8>) {
    (
        std::fs::metadata(p).unwrap().modified().unwrap(),
        std::fs::read(p).unwrap(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn interrupted_sweep_resumes_without_recomputing_finished_points() {
    let (_d, sweep, out) = tiny(20.0);
    let (code, _, err) = cli(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&out),
        "--jobs",
        "1",
        "--max-points",
        "2",
        "-q",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("interrupted: 2 of 4 points finished"), "{err}");
    let first = done(&out);
    assert_eq!(first.len(), 2, "{first:?}");
    let before: Vec<_> = first.iter().map(|id| stamp(&summary(&out, id))).collect();
    // points.csv is written even when interrupted, with the missing points marked.
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.contains(",done,")).count(),
        2,
        "{csv}"
    );
    assert_eq!(
        csv.lines().filter(|l| l.contains(",missing,")).count(),
        2,
        "{csv}"
    );

    std::thread::sleep(Duration::from_millis(20));
    let (code, stdout, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "1"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        stdout.contains("4 points: 2 already done, 2 run now, 0 missing"),
        "{stdout}"
    );
    assert_eq!(done(&out).len(), 4);
    for (id, b) in first.iter().zip(&before) {
        assert_eq!(&stamp(&summary(&out, id)), b, "{id} was recomputed");
    }

    // A point whose stored scene hash no longer matches is recomputed, and only it.
    let victim = summary(&out, "p0003");
    let text = std::fs::read_to_string(&victim).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let hash = v["scene"]["hash"].as_str().unwrap().to_string();
    v["scene"]["hash"] = "0000000000000000".into();
    std::fs::write(&victim, serde_json::to_string(&v).unwrap()).unwrap();
    let others: Vec<_> = ["p0000", "p0001", "p0002"]
        .iter()
        .map(|id| stamp(&summary(&out, id)))
        .collect();
    let (code, stdout, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "2"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(stdout.contains("3 already done, 1 run now"), "{stdout}");
    let back: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&victim).unwrap()).unwrap();
    assert_eq!(back["scene"]["hash"].as_str(), Some(hash.as_str()));
    for (id, b) in ["p0000", "p0001", "p0002"].iter().zip(&others) {
        assert_eq!(&stamp(&summary(&out, id)), b, "{id} was recomputed");
    }
}

#[test]
fn sigterm_stops_new_points_and_the_rerun_finishes_the_rest() {
    let (_d, sweep, out) = tiny(400.0);
    let child = Command::new(bin())
        .args(["sweep", s(&sweep), "--out", s(&out), "--jobs", "1", "-q"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while done(&out).is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no point finished");
        std::thread::sleep(Duration::from_millis(10));
    }
    let k = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // 130, as a shell reports Ctrl-C: a stopped sweep, not a failed one.
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("sweep interrupted"), "{err}");
    let first = done(&out);
    assert!(
        !first.is_empty() && first.len() < 4,
        "the signal should stop the sweep early: {first:?}"
    );
    // Every point directory without a summary holds no results.
    for e in std::fs::read_dir(out.join("points")).unwrap() {
        let d = e.unwrap().path();
        if !d.join("summary.json").exists() {
            assert!(!d.join("profiles.csv").exists(), "{}", d.display());
        }
    }
    let before: Vec<_> = first.iter().map(|id| stamp(&summary(&out, id))).collect();
    let (code, stdout, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "1"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        stdout.contains(&format!("{} already done", first.len())),
        "{stdout}"
    );
    assert_eq!(done(&out).len(), 4);
    for (id, b) in first.iter().zip(&before) {
        assert_eq!(&stamp(&summary(&out, id)), b, "{id} was recomputed");
    }
}

#[test]
fn slurm_script_tasks_by_hand_and_gather() {
    let (_d, sweep, out) = tiny(10.0);
    let (code, stdout, err) = cli(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&out),
        "--slurm",
        "--binary",
        bin(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert!(stdout.contains("4 points"), "{stdout}");
    assert!(done(&out).is_empty(), "--slurm must not run points");
    let script = std::fs::read_to_string(out.join("sweep.slurm")).unwrap();
    let lines: Vec<&str> = script.lines().collect();
    assert_eq!(lines[0], "#!/bin/bash");
    let sbatch: Vec<&str> = lines
        .iter()
        .copied()
        .filter(|l| l.starts_with("#SBATCH"))
        .collect();
    assert!(sbatch.contains(&"#SBATCH --array=0-3"), "{script}");
    assert!(sbatch.contains(&"#SBATCH --ntasks=1"), "{script}");
    assert!(sbatch
        .iter()
        .any(|l| l.starts_with("#SBATCH --job-name=nutcracker-tiny")));
    // Directives must come before the first command for sbatch to read them.
    let first_cmd = lines
        .iter()
        .position(|l| !l.starts_with('#') && !l.trim().is_empty())
        .unwrap();
    assert!(
        lines
            .iter()
            .rposition(|l| l.starts_with("#SBATCH"))
            .unwrap()
            < first_cmd
    );
    let task = lines.last().unwrap();
    assert!(task.contains(" sweep ") && task.contains("--point \"$SLURM_ARRAY_TASK_ID\""));
    let bash_ok = Command::new("bash")
        .args(["-n", s(&out.join("sweep.slurm"))])
        .status();
    assert!(bash_ok.unwrap().success(), "bash -n rejects the script");

    // Two array tasks, by hand, as Slurm would start them.
    for i in ["0", "2"] {
        let st = Command::new("bash")
            .arg(out.join("sweep.slurm"))
            .env("SLURM_ARRAY_TASK_ID", i)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "task {i}: {}",
            String::from_utf8_lossy(&st.stderr)
        );
    }
    assert_eq!(done(&out), ["p0000", "p0002"]);
    assert!(
        !out.join("points.csv").exists(),
        "tasks must leave points.csv to gather"
    );

    let (code, stdout, err) = cli(&["gather", s(&out)]);
    assert_eq!(code, Some(2), "missing points are reported: {stdout} {err}");
    assert!(stdout.contains("2 of 4 points gathered"), "{stdout}");
    assert!(err.contains("2 point(s) missing: p0001, p0003"), "{err}");
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let status: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(status, ["done", "missing", "done", "missing"]);

    for i in ["1", "3"] {
        let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--point", i, "-q"]);
        assert_eq!(code, Some(0), "{err}");
    }
    let (code, stdout, err) = cli(&["gather", s(&out)]);
    assert_eq!(code, Some(0), "{err}");
    assert!(stdout.contains("4 of 4 points gathered"), "{stdout}");
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--point", "4"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--point 4: the sweep has 4 points"), "{err}");
}

#[test]
fn points_csv_holds_the_summaries_and_parallel_equals_serial() {
    let (_d, sweep, out) = tiny(20.0);
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "2", "-q"]);
    assert_eq!(code, Some(0), "{err}");
    let sw = Sweep::load(&sweep, &[]).unwrap();
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let mut rows = csv.lines();
    assert_eq!(
        rows.next().unwrap(),
        "point,status,species.B.mass,species.B.restitution,seed,Z_A,Z_A_err,Z_B,Z_B_err,\
         Z_B_over_Z_A,Z_B_over_Z_A_err,delta,delta_err,verdict,wall_seconds,stationary,\
         warmup_used,replicas"
    );
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    for (row, p) in rows.zip(&sw.points) {
        let c: Vec<&str> = row.split(',').collect();
        assert_eq!(c.len(), 18, "{row}");
        // A fixed warm-up: stationarity not measured (empty), one replica.
        assert_eq!((c[15], c[17]), ("", "1"), "{row}");
        let sm: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(summary(&out, &p.id)).unwrap()).unwrap();
        let num = |i: usize| c[i].parse::<f64>().unwrap();
        assert_eq!((c[0], c[1]), (p.id.as_str(), "done"));
        assert_eq!(num(2), p.scene.species[1].mass);
        assert_eq!(num(3), p.scene.species[1].restitution);
        assert_eq!(c[4], "1");
        assert_eq!(num(5), f(&sm["z_cm"]["A"]["value"]));
        assert_eq!(num(8), f(&sm["z_cm"]["B"]["stderr"]));
        assert_eq!(num(9), f(&sm["z_ratio"]["value"]));
        assert_eq!(num(11), f(&sm["delta"]["value"]));
        assert_eq!(num(12), f(&sm["delta"]["stderr"]));
        assert_eq!(num(14), f(&sm["wall_seconds"]));
        let r = Estimate::new(num(9), num(10));
        assert_eq!(c[13], verdict(r).to_string());
    }

    // The same points one at a time: identical results (the seed alone decides).
    let serial = out.with_file_name("serial");
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&serial), "--jobs", "1", "-q"]);
    assert_eq!(code, Some(0), "{err}");
    for p in &sw.points {
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(summary(&out, &p.id)).unwrap()).unwrap();
        let b: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(summary(&serial, &p.id)).unwrap())
                .unwrap();
        for k in ["z_cm", "z_ratio", "delta", "collisions", "species"] {
            assert_eq!(a[k], b[k], "{}: {k}", p.id);
        }
        let pa = std::fs::read(out.join("points").join(&p.id).join("profiles.csv")).unwrap();
        let pb = std::fs::read(serial.join("points").join(&p.id).join("profiles.csv")).unwrap();
        assert_eq!(pa, pb, "{}: profiles differ", p.id);
    }
}

#[test]
fn reproduce_judges_claims_and_writes_the_report() {
    let (d, _sweep, _) = tiny(20.0);
    let sweeps = d.path().join("sweeps");
    std::fs::create_dir(&sweeps).unwrap();
    std::fs::rename(d.path().join("s.toml"), sweeps.join("tiny.toml")).unwrap();
    std::fs::rename(d.path().join("base.toml"), sweeps.join("base.toml")).unwrap();
    let claims = d.path().join("claims.toml");
    std::fs::write(
        &claims,
        r#"version = 1
sigmas = 2.0
sweeps_dir = "sweeps"
[[reading]]
name = "baseline"
text = "as is"
[[reading]]
name = "soft"
text = "inelastic floor"
sets = ["floor.restitution=0.8"]
[mode.full]
sets = []
[mode.quick]
sets = ["run.sampling=10"]
readings = ["baseline"]
[[claim]]
id = "delta-positive"
text = "δ > 0"
source = "test"
sweep = "tiny"
paper = "δ > 0"
readings = ["baseline", "soft"]
check = { kind = "all_above", quantity = "delta", value = 0.0 }
[[claim]]
id = "impossible"
text = "δ > 2"
source = "test"
sweep = "tiny"
paper = "δ > 2"
check = { kind = "all_above", quantity = "delta", value = 2.0 }
"#,
    )
    .unwrap();
    let out = d.path().join("rep");
    let (code, stdout, err) = cli(&[
        "reproduce",
        "--quick",
        "--out",
        s(&out),
        "--claims",
        s(&claims),
        "--jobs",
        "2",
        "-q",
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert!(stdout.contains("impossible"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    // One line per claim, its verdict after the paper's value; counts per claim.
    assert!(
        md.contains("| **impossible**: “δ > 2” (test) | δ > 2 | not reproduced |"),
        "{md}"
    );
    assert!(
        md.contains(" 1 not reproduced, ") && md.contains("of 2 measured claims"),
        "{md}"
    );
    // Quick mode keeps only the baseline reading.
    assert!(!md.contains("soft:") && !out.join("sweeps/tiny--soft").exists());
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("claims.json")).unwrap()).unwrap();
    assert_eq!(j["rows"].as_array().unwrap().len(), 2);
    assert_eq!(j["points_finished"], 4);
    assert_eq!(j["rows"][1]["verdict"], "not reproduced");
    crate::reports::check_page(&std::fs::read_to_string(out.join("report.html")).unwrap());
    let csv = std::fs::read_to_string(out.join("sweeps/tiny--baseline/points.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
}

/// Issue 6: "LAMMPS points can run as `mpirun -np N lmp` when asked". A two-point sweep
/// of the small comparison scene with `engine = "lammps"`, `mpi_ranks = 2`: every point
/// ran through LAMMPS on two ranks (its summary says so), a rerun reuses them, and the
/// SLURM script asks for two tasks per array task.
#[test]
fn lammps_sweep_points_run_on_mpi_ranks() {
    if !crate::common::need("lmp", "LAMMPS") || !crate::common::need("mpirun", "Open MPI") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-small.toml");
    std::fs::copy(&scene, dir.path().join("base.toml")).unwrap();
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        "version = 1\nname = \"mpi\"\nscene = \"base.toml\"\nengine = \"lammps\"\nmpi_ranks = 2\n\
         [set]\n\"run.warmup\" = 5.0\n\"run.sampling\" = 10.0\n\"run.blocks\" = 2\n[grid]\n\
         \"species.B.restitution\" = [0.5, 0.9]\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "1", "-q"]);
    assert_eq!(code, Some(0), "{err}");
    let sw = Sweep::load(&sweep, &[]).unwrap();
    assert_eq!(sw.points.len(), 2);
    let mut stamps = Vec::new();
    for p in &sw.points {
        let path = summary(&out, &p.id);
        let sm: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(sm["engine"], "lammps", "{}", p.id);
        assert_eq!(sm["mpi_ranks"], 2, "{}", p.id);
        assert!(sm["engine_version"].as_str().unwrap().starts_with("LAMMPS"));
        stamps.push(stamp(&path));
    }
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.contains(",done,")).count(),
        2,
        "{csv}"
    );
    // Resumed: nothing recomputed.
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "1", "-q"]);
    assert_eq!(code, Some(0), "{err}");
    for (p, st) in sw.points.iter().zip(&stamps) {
        assert_eq!(&stamp(&summary(&out, &p.id)), st, "{} was recomputed", p.id);
    }
    let slurm = dir.path().join("slurm");
    let (code, _, err) = cli(&["sweep", s(&sweep), "--out", s(&slurm), "--slurm"]);
    assert_eq!(code, Some(0), "{err}");
    let script = std::fs::read_to_string(slurm.join("sweep.slurm")).unwrap();
    assert!(script.contains("#SBATCH --ntasks=2"), "{script}");
}

/// Issue 17: the job script takes the cluster's settings (`--time`, `--mem`,
/// `--partition`, `--account`, `--max-parallel`, repeated `--sbatch`), a DEM timeout for
/// the points, and the binary to run; bash accepts it; bad settings are refused with one
/// line and no script.
#[test]
fn slurm_script_carries_the_job_settings() {
    let (d, sweep, out) = tiny(10.0);
    let (code, _, err) = cli(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&out),
        "--slurm",
        "--time",
        "1-00:00:00",
        "--mem",
        "4G",
        "--partition",
        "long",
        "--account",
        "proj-42",
        "--max-parallel",
        "3",
        "--sbatch=--qos=long",
        "--sbatch",
        "--mail-type=END",
        "--timeout",
        "72000",
        "--binary",
        "/opt/nutcracker/bin/nutcracker",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let path = out.join("sweep.slurm");
    let script = std::fs::read_to_string(&path).unwrap();
    let sbatch: Vec<&str> = script
        .lines()
        .filter(|l| l.starts_with("#SBATCH"))
        .collect();
    for want in [
        "#SBATCH --array=0-3%3",
        "#SBATCH --ntasks=1",
        "#SBATCH --time=1-00:00:00",
        "#SBATCH --mem=4G",
        "#SBATCH --partition=long",
        "#SBATCH --account=proj-42",
        "#SBATCH --qos=long",
        "#SBATCH --mail-type=END",
    ] {
        assert!(sbatch.contains(&want), "no `{want}` in\n{script}");
    }
    assert!(
        script.contains("NUTCRACKER='/opt/nutcracker/bin/nutcracker'"),
        "{script}"
    );
    let task = script.lines().last().unwrap();
    assert!(task.contains("--timeout 72000"), "{task}");
    assert!(
        !script.contains(bin()),
        "the build's own path is not used: {script}"
    );
    let st = Command::new("bash")
        .args(["-n", s(&path)])
        .status()
        .unwrap();
    assert!(st.success(), "bash -n rejects the script");

    // The sweep file's dem_timeout reaches the points (and the script's header).
    let keyed = d.path().join("keyed.toml");
    let text = std::fs::read_to_string(&sweep).unwrap();
    std::fs::write(
        &keyed,
        text.replace("name = \"tiny\"", "name = \"tiny\"\ndem_timeout = 90000"),
    )
    .unwrap();
    let out2 = d.path().join("out2");
    let (code, _, err) = cli(&[
        "sweep",
        s(&keyed),
        "--out",
        s(&out2),
        "--slurm",
        "--binary",
        "nutcracker",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let script = std::fs::read_to_string(out2.join("sweep.slurm")).unwrap();
    assert!(script.contains("DEM timeout 90000 s"), "{script}");
    assert!(script.contains("NUTCRACKER='nutcracker'"), "{script}");

    // Refused: one line, exit 2, no script.
    let bad_key = d.path().join("bad.toml");
    std::fs::write(
        &bad_key,
        text.replace("name = \"tiny\"", "name = \"tiny\"\ndem_timeout = -1"),
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, &str, &Path)> = vec![
        (vec!["--slurm", "--time", "1 day"], "--time", &sweep),
        (vec!["--slurm", "--time", "12:00:00:00"], "--time", &sweep),
        (vec!["--slurm", "--mem", "lots"], "--mem", &sweep),
        (
            vec!["--slurm", "--partition", "a\nb"],
            "--partition",
            &sweep,
        ),
        (
            vec!["--slurm", "--max-parallel", "0"],
            "--max-parallel",
            &sweep,
        ),
        (vec!["--slurm", "--sbatch", "qos=long"], "--sbatch", &sweep),
        (vec!["--slurm", "--timeout", "0"], "--timeout", &sweep),
        (vec!["--time", "1:00:00"], "--slurm", &sweep),
        (vec!["--slurm"], "dem_timeout", &bad_key),
    ];
    for (extra, want, file) in cases {
        let o = d.path().join("refused");
        let mut args = vec!["sweep", s(file), "--out", s(&o), "--binary", "nutcracker"];
        if !extra.contains(&"--slurm") {
            args.retain(|a| *a != "--binary" && *a != "nutcracker");
        }
        args.extend(&extra);
        let (code, stdout, err) = cli(&args);
        assert_eq!(code, Some(2), "{extra:?}: {stdout} {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{extra:?}: {err}");
        assert!(err.contains(want), "{extra:?}: {err}");
        assert!(!o.join("sweep.slurm").exists(), "{extra:?} wrote a script");
    }
}

/// Issue 18: sweep.json held the sweep file relative to the directory `sweep` ran in,
/// so `gather` from anywhere else failed. It is now absolute.
#[test]
fn gather_works_from_another_directory() {
    let (d, _sweep, _) = tiny(10.0);
    let st = Command::new(bin())
        .current_dir(d.path())
        .args([
            "sweep",
            "s.toml",
            "--out",
            "out",
            "--slurm",
            "--binary",
            "nutcracker",
        ])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let m = nutcracker::sweep::manifest::Manifest::load(&d.path().join("out")).unwrap();
    let file = &m.sweep_file;
    assert!(Path::new(file).is_absolute(), "{file}");
    let elsewhere = tempfile::tempdir().unwrap();
    let o = Command::new(bin())
        .current_dir(elsewhere.path())
        .arg("gather")
        .arg(d.path().join("out"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    // Nothing has run: gathered, with every point missing (exit 2), not "cannot read".
    assert!(
        stdout.contains("0 of 4 points gathered"),
        "{stdout} {stderr}"
    );
    assert!(stderr.contains("4 point(s) missing"), "{stderr}");
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), &t).unwrap();
        }
    }
}

/// Issue 15: `reference/reproduce/` is what the code says about the checked-in points.
/// Re-judging them (`--report-only`, no point run) must give the checked-in `claims.json`
/// rows exactly; after an intended change of a claim or a rule, rerun
/// `nutcracker reproduce --out reference/reproduce --report-only --claims
/// reference/paper-claims.toml` and commit the result.
#[test]
fn checked_in_reproduction_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("repro");
    copy_tree(&root.join("reference/reproduce"), &dir);
    let claims = root.join("reference/paper-claims.toml");
    let (code, _, err) = cli(&[
        "reproduce",
        "--out",
        dir.to_str().unwrap(),
        "--report-only",
        "-q",
        "--claims",
        claims.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let want = read(&root.join("reference/reproduce/claims.json"));
    let got = read(&dir.join("claims.json"));
    for key in ["rows", "points", "points_finished", "mode"] {
        assert_eq!(
            got[key], want[key],
            "reference/reproduce/claims.json `{key}` is not what the code says about its points"
        );
    }
    // Re-judging keeps the provenance of the run that made the points and records
    // itself beside it.
    for key in ["commit", "date", "jobs", "wall_seconds"] {
        assert_eq!(got[key], want[key], "`{key}` of the run was not kept");
    }
    assert!(
        got["judged_by"]["commit"].is_string(),
        "{}",
        got["judged_by"]
    );
    let rows = want["rows"].as_array().unwrap();
    assert!(rows.len() >= 50, "{} claim rows", rows.len());
}
