//! The `nutcracker` command line. Errors are printed once, as one message, with exit
//! code 2; the library never panics on bad input.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use nutcracker::engine::{QueueKind, SimOptions};
use nutcracker::engines::{self, Engine, GenOptions};
use nutcracker::run::{self, Which};
use nutcracker::scene::Scene;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "nutcracker",
    version,
    about = "Inelastic hard disks vs LAMMPS and LIGGGHTS: segregation in vibrated granular mixtures"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scene with the event-driven simulator or a DEM engine and write its observables.
    Run {
        scene: PathBuf,
        #[arg(long, short)]
        out: PathBuf,
        /// Override a scene key by its dotted path, e.g. --set species.B.restitution=0.6
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// edmd (default), lammps or liggghts
        #[arg(long, default_value = "edmd")]
        engine: String,
        /// Write every EVERY-th sample to DIR/dump.lammpstrj (LAMMPS dump format, for OVITO)
        #[arg(long, value_name = "EVERY", default_value_t = 0)]
        dump: usize,
        /// Check all invariants every N events and fail on a violation
        #[arg(long, value_name = "N", default_value_t = 0)]
        check: u64,
        /// Event queue: tree (default) or heap
        #[arg(long, default_value = "tree")]
        queue: String,
        /// Generate a DEM deck even if it cannot resolve the floor or the contacts
        #[arg(long)]
        force: bool,
        /// No progress bar, no summary on stdout
        #[arg(long, short)]
        quiet: bool,
        /// Kill a DEM engine that runs longer than this many seconds
        #[arg(long, value_name = "SECONDS", default_value_t = 6.0 * 3600.0)]
        timeout: f64,
        /// Run LAMMPS on N MPI ranks (`mpirun -np N lmp`)
        #[arg(long, value_name = "N", default_value_t = 1)]
        mpi: u32,
        /// Run K independent replicas (seeds init.seed, init.seed + 1, …) into
        /// OUT/replicas/rNN and write their ensemble to OUT: errors from the spread of
        /// the replicas (Student t, K − 1 degrees of freedom)
        #[arg(long, value_name = "K", default_value_t = 1)]
        replicas: usize,
        /// Replicas run at once (0 = one per core, divided by --mpi)
        #[arg(long, value_name = "N", default_value_t = 0)]
        jobs: usize,
    },
    /// Measure the comparison's false-alarm rate and its power: run `compare` over many
    /// seeds, as it is and with errors injected into the DEM runs (restitution, mass of
    /// the second species, floor amplitude); writes calibration.json, power.csv, power.svg.
    Calibrate {
        /// Scene file with a [compare] section naming a DEM engine
        scene: PathBuf,
        /// Output directory (trials under OUT/trials, reused when complete)
        #[arg(long, short)]
        out: PathBuf,
        /// Seeds per setting
        #[arg(long, default_value_t = 20)]
        seeds: usize,
        /// Seeds for one setting, ID=N (repeatable), e.g. --seeds-for none=40
        #[arg(long = "seeds-for", value_name = "ID=N")]
        seeds_for: Vec<String>,
        /// Comma-separated setting ids (none, restitution-0.02, mass_B-0.1, …); default all
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Comparisons at once (0 = one per core)
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Kill a DEM engine that runs longer than this many seconds
        #[arg(long, value_name = "SECONDS", default_value_t = 3600.0)]
        timeout: f64,
        /// No progress lines
        #[arg(long, short)]
        quiet: bool,
    },
    /// Benchmark the event loop (collisions/s, bytes per disk) and write a CSV.
    Bench {
        #[arg(long, short, default_value = "bench.csv")]
        out: PathBuf,
        /// Largest N of the periodic elastic cases
        #[arg(long, default_value_t = 1_000_000)]
        max_n: usize,
        /// Repetitions per point (the median is reported)
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Only the cases whose label (`fig1b`, `elastic-periodic-0.7/1000000`, `…/heap`)
        /// contains this text; the CSV then holds only them
        #[arg(long, value_name = "TEXT")]
        only: Option<String>,
    },
    /// Run the EDMD, LAMMPS and LIGGGHTS on one scene, compare them and write a report.
    /// Exit code 0: all agree; 1: a discrepancy; 2: an error.
    Compare {
        scene: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Comma-separated engines (default: the scene's compare.engines, else all three)
        #[arg(long, value_delimiter = ',')]
        engines: Option<Vec<String>>,
        #[arg(long, short)]
        out: PathBuf,
        /// Rerun engines even when a complete run of the same scene hash exists in OUT
        #[arg(long)]
        fresh: bool,
        /// Discrepancy threshold in standard errors (default: compare.tolerance, else 3)
        #[arg(long)]
        tolerance: Option<f64>,
        /// Runs at once (default: the number of cores)
        #[arg(long)]
        jobs: Option<usize>,
        /// Print comparison.json on stdout
        #[arg(long)]
        json: bool,
        #[arg(long)]
        force: bool,
        #[arg(long, short)]
        quiet: bool,
    },
    /// What accuracy costs in time: EDMD errors vs sampling, DEM distance vs kn and dt,
    /// the frontier, a recommended (kn, dt) and the speed headline; writes OUT/cost.html.
    Cost(CostArgs),
    /// Long strict run of the event loop (not for CI): N collisions on a collapse-prone
    /// scene, checking all invariants every K events; reports overlaps and stalls.
    Soak {
        /// Scene (default: reference/scenes/stress-collapse.toml)
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 1_000_000_000)]
        collisions: u64,
        /// Strict invariant check every this many events
        #[arg(long, value_name = "K", default_value_t = 10_000_000)]
        check_every: u64,
        /// Also write the report as JSON here
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Write the equivalent LAMMPS or LIGGGHTS deck of a scene.
    Gen {
        /// lammps or liggghts
        engine: String,
        scene: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        #[arg(short = 'o', long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
    },
    /// Run a grid of scenes (resumable; in parallel, or as a Slurm job array).
    Sweep {
        sweep: PathBuf,
        #[arg(long, short)]
        out: PathBuf,
        /// Points run at once (default: all cores)
        #[arg(long, short, default_value_t = 0)]
        jobs: usize,
        /// Write DIR/sweep.slurm (a job array, one point per task) instead of running
        #[arg(long)]
        slurm: bool,
        /// Run only point I (0-based; what a Slurm array task does)
        #[arg(long, value_name = "I")]
        point: Option<usize>,
        /// Stop after starting N points, as if interrupted
        #[arg(long, value_name = "N", hide = true)]
        max_points: Option<usize>,
        /// Override a scene key for every point, after the sweep file's `set`
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        #[arg(long, short)]
        quiet: bool,
    },
    /// Merge the points written by Slurm array tasks into DIR/points.csv.
    Gather { dir: PathBuf },
    /// Run the paper's claims (reference/paper-claims.toml) and write DIR/report.md.
    Reproduce {
        #[arg(long, short)]
        out: PathBuf,
        /// Few points' worth of sampling, baseline reading only (minutes, for CI)
        #[arg(long)]
        quick: bool,
        /// Points run at once (default: all cores)
        #[arg(long, short, default_value_t = 0)]
        jobs: usize,
        /// The claims file
        #[arg(long, value_name = "FILE")]
        claims: Option<PathBuf>,
        /// Run no new points: judge what has finished and rewrite the report
        #[arg(long)]
        report_only: bool,
        #[arg(long, short)]
        quiet: bool,
    },
}

#[derive(clap::Args)]
struct CostArgs {
    scene: PathBuf,
    #[arg(long, short)]
    out: PathBuf,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Wall seconds the runs may take; longer runs are planned, not run
    #[arg(long, default_value_t = 1500.0)]
    budget: f64,
    /// Requested standard error on Z_B/Z_A: recommend (kn, dt) for it
    #[arg(long)]
    accuracy: Option<f64>,
    /// Comma-separated DEM engines (default lammps,liggghts; `none` for EDMD only)
    #[arg(long, value_delimiter = ',')]
    engines: Option<Vec<String>>,
    /// EDMD sampling times (prefixes of one run)
    #[arg(long, value_delimiter = ',')]
    samplings: Option<Vec<f64>>,
    /// DEM stiffnesses
    #[arg(long, value_delimiter = ',')]
    kn: Option<Vec<f64>>,
    /// DEM steps per contact (at the DEM scene's kn)
    #[arg(long, value_delimiter = ',')]
    steps: Option<Vec<f64>>,
    /// TC model t_c values
    #[arg(long, value_delimiter = ',')]
    tc: Option<Vec<f64>>,
    #[arg(long)]
    tc_sampling: Option<f64>,
    #[arg(long)]
    dem_sampling: Option<f64>,
    #[arg(long)]
    dem_warmup: Option<f64>,
    /// Scene multiples for cost vs N (0 = none)
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// Rerun even when a complete run of the same scene hash exists in OUT
    #[arg(long)]
    fresh: bool,
    #[arg(long, short)]
    quiet: bool,
}

fn cost(a: CostArgs) -> Result<()> {
    use nutcracker::cost;
    let mut o = cost::Options {
        budget: a.budget,
        accuracy: a.accuracy,
        samplings: a.samplings,
        kns: a.kn,
        tcs: a.tc,
        tc_sampling: a.tc_sampling,
        dem_sampling: a.dem_sampling,
        dem_warmup: a.dem_warmup,
        fresh: a.fresh,
        progress: !a.quiet,
        ..Default::default()
    };
    if let Some(e) = a.engines {
        o.engines = e
            .iter()
            .filter(|e| e.as_str() != "none")
            .map(|e| {
                e.parse::<Engine>()
                    .map_err(|_| anyhow::anyhow!("unknown engine `{e}`"))
            })
            .collect::<Result<_>>()?;
    }
    if let Some(s) = a.steps {
        o.steps = s;
    }
    if let Some(s) = a.sizes {
        o.sizes = s.into_iter().filter(|&k| k > 0).collect();
    }
    let c = cost::study(&a.scene, &a.sets, &a.out, &o)
        .with_context(|| format!("cost study of {}", a.scene.display()))?;
    cost::report::write(&a.out, &c)?;
    if !a.quiet {
        for h in &c.headline {
            println!(
                "{}: DEM (kn {:e}) / EDMD = {:.0}× for error {:.4} on the Z ratio",
                h.engine, h.kn, h.ratio, h.accuracy
            );
        }
        for r in &c.recommendation {
            println!("{} for accuracy {}: {}", r.engine, r.accuracy, r.gen_args);
        }
        println!("report: {}", a.out.join("cost.html").display());
    }
    Ok(())
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => usage_error(e),
    };
    if let Err(e) = nutcracker::interrupt::install() {
        eprintln!("nutcracker: error: cannot install the signal handlers: {e}");
        std::process::exit(2);
    }
    if let Err(e) = real_main(cli) {
        eprintln!("nutcracker: error: {e:#}");
        // 130 (as a shell reports Ctrl-C) tells a stopped run from a failed one.
        let interrupted = nutcracker::interrupt::requested();
        std::process::exit(if interrupted { 130 } else { 2 });
    }
}

/// Command-line mistakes as one line with exit code 2, like every other error; help and
/// version requests print as usual.
fn usage_error(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => e.exit(),
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            eprintln!("nutcracker: error: a subcommand is required; see `nutcracker --help`")
        }
        _ => {
            let text = e.to_string();
            let parts: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:"))
                .filter(|l| !l.is_empty())
                .map(|l| l.strip_prefix("error: ").unwrap_or(l))
                .collect();
            let mut msg = String::new();
            for p in parts {
                if !msg.is_empty() {
                    msg.push_str(if msg.ends_with(':') { " " } else { "; " });
                }
                msg.push_str(p);
            }
            eprintln!("nutcracker: error: {msg}");
        }
    }
    std::process::exit(2)
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Cost(a) => cost(a),
        Cmd::Compare {
            scene,
            sets,
            engines,
            out,
            fresh,
            tolerance,
            jobs,
            json,
            force,
            quiet,
        } => {
            use nutcracker::compare::harness;
            let mut opts = harness::Options {
                engines,
                tolerance,
                fresh,
                progress: !quiet && !json,
                force,
                ..Default::default()
            };
            if let Some(j) = jobs {
                opts.jobs = j;
            }
            let (c, data) = harness::compare(&scene, &sets, &out, &opts)
                .with_context(|| format!("comparing {}", scene.display()))?;
            let text = std::fs::read_to_string(&scene).unwrap_or_default();
            nutcracker::report::compare::write(&out, &c, &data, &text)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&c)?);
            } else if !quiet {
                for e in &c.runs {
                    let v = e.verdict.as_ref().map(|v| v.label.as_str()).unwrap_or("–");
                    println!("{:<10} {:>8.1} s  {v}", e.label, e.wall_seconds);
                }
                println!("{}", c.headline);
                for f in &c.stationarity_failures {
                    println!("NOT STATIONARY {f}");
                }
                for d in &c.discrepancies {
                    println!("DISCREPANCY [{}] {}: {}", d.kind, d.pair, d.detail);
                }
                println!("report: {}", out.join("report.html").display());
            }
            if !c.agree {
                std::process::exit(1);
            }
            Ok(())
        }
        Cmd::Run {
            scene,
            out,
            sets,
            engine,
            dump,
            check,
            queue,
            force,
            quiet,
            timeout,
            mpi,
            replicas,
            jobs,
        } => {
            let which: Which = engine.parse().map_err(anyhow::Error::msg)?;
            if replicas == 0 || replicas > 10_000 {
                anyhow::bail!("--replicas {replicas}: must be between 1 and 10000");
            }
            if replicas > 1 && dump > 0 {
                anyhow::bail!("--dump with --replicas: dump one replica at a time (run it alone with --set init.seed=S)");
            }
            which
                .check_mpi_ranks(mpi)
                .map_err(|m| anyhow::anyhow!("--mpi {mpi}: {m}"))?;
            let queue: QueueKind = queue.parse().map_err(anyhow::Error::msg)?;
            let sc = Scene::load(&scene, &sets)?;
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            // Memory (and dump size) estimated before anything is allocated.
            sc.check_demand(
                &nutcracker::scene::limits::Demand {
                    dem: which != Which::Edmd,
                    dump_every: dump,
                    replicas,
                    jobs: if jobs == 0 { cores } else { jobs },
                },
                force,
            )?;
            let opts = run::Options {
                sim: SimOptions {
                    queue,
                    check_every: check,
                    strict: check > 0,
                    cell_slots: None,
                },
                dump_every: dump,
                force,
                progress: !quiet,
                timeout: std::time::Duration::try_from_secs_f64(timeout)
                    .map_err(|e| anyhow::anyhow!("--timeout {timeout}: {e}"))?,
                mpi_ranks: mpi.max(1),
                ..Default::default()
            };
            let jobs = if jobs == 0 {
                (cores / mpi.max(1) as usize).max(1)
            } else {
                jobs
            };
            let s = run::run_replicas_to_dir(&sc, which, &out, opts, replicas, jobs)
                .with_context(|| format!("running {} with {engine}", scene.display()))?;
            if !quiet {
                print_summary(&s);
                println!("  outputs in {}", out.display());
            }
            Ok(())
        }
        Cmd::Calibrate {
            scene,
            out,
            seeds,
            seeds_for,
            only,
            jobs,
            timeout,
            quiet,
        } => {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let mut per = Vec::new();
            for s in &seeds_for {
                let (id, n) = s
                    .split_once('=')
                    .ok_or_else(|| anyhow::anyhow!("--seeds-for {s}: expected ID=N"))?;
                let n: usize = n
                    .parse()
                    .map_err(|e| anyhow::anyhow!("--seeds-for {s}: {e}"))?;
                per.push((id.to_string(), n));
            }
            let opts = nutcracker::calibrate::Options {
                seeds,
                seeds_for: per,
                only,
                jobs: if jobs == 0 { cores } else { jobs },
                progress: !quiet,
                timeout: std::time::Duration::try_from_secs_f64(timeout)
                    .map_err(|e| anyhow::anyhow!("--timeout {timeout}: {e}"))?,
            };
            let c = nutcracker::calibrate::run(&scene, &out, &opts)
                .with_context(|| format!("calibrating {}", scene.display()))?;
            if let Some(p) = c
                .power
                .iter()
                .find(|p| p.injected == "none" && p.quantity == "report")
            {
                println!(
                    "false alarms at zero injection: {} of {} seeds ({:.0} %; nominal {:.1} %)",
                    p.detections,
                    p.seeds,
                    100.0 * p.detection_rate,
                    100.0 * c.nominal_false_alarm_rate
                );
            }
            for p in c
                .power
                .iter()
                .filter(|p| p.quantity == "report" && p.injected != "none")
            {
                println!(
                    "{} {}: detected on {} of {} seeds ({:.0} %)",
                    p.injected,
                    p.size,
                    p.detections,
                    p.seeds,
                    100.0 * p.detection_rate
                );
            }
            println!("written: {}", out.join("calibration.json").display());
            Ok(())
        }
        Cmd::Bench {
            out,
            max_n,
            reps,
            only,
        } => {
            let fig = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/fig1b.toml");
            let fig = if fig.exists() {
                fig
            } else {
                PathBuf::from("reference/scenes/fig1b.toml")
            };
            if reps == 0 {
                anyhow::bail!("--reps 0: must be at least 1 (the median of no runs is undefined)");
            }
            let sc = Scene::load(&fig, &[])?;
            let pts = nutcracker::bench::run(&sc, max_n, reps, only.as_deref(), &out)?;
            println!("{}", nutcracker::bench::machine());
            for p in pts {
                println!(
                    "{:24} N={:8} {:5?} {:10.3e} coll/s {:10.3e} events/s {:6.1} B/disk",
                    p.case, p.n, p.queue, p.collisions_per_s, p.events_per_s, p.bytes_per_disk
                );
            }
            Ok(())
        }
        Cmd::Soak {
            scene,
            collisions,
            check_every,
            json,
        } => {
            let path = scene.unwrap_or_else(|| {
                let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                    .join("reference/scenes/stress-collapse.toml");
                if p.exists() {
                    p
                } else {
                    PathBuf::from("reference/scenes/stress-collapse.toml")
                }
            });
            let sc = Scene::load(&path, &[])?;
            let opts = nutcracker::soak::SoakOptions {
                collisions,
                check_every,
            };
            let mut last = std::time::Instant::now();
            let r = nutcracker::soak::run(&sc, &opts, &mut |r| {
                if last.elapsed().as_secs() >= 30 {
                    last = std::time::Instant::now();
                    eprintln!(
                        "soak: {:.3e} collisions, t = {:.1}, max overlap {:.2e}, {:.0} s",
                        r.collisions as f64, r.simulated_time, r.max_overlap, r.wall_seconds
                    );
                }
            })?;
            let text = serde_json::to_string_pretty(&r)?;
            if let Some(j) = json {
                nutcracker::observe::atomic_write(&j, format!("{text}\n").as_bytes())?;
            }
            println!("{text}");
            Ok(())
        }
        Cmd::Gen {
            engine,
            scene,
            sets,
            out,
            force,
        } => {
            let e: Engine = engine
                .parse()
                .map_err(|_| anyhow::anyhow!("unknown engine `{engine}` (lammps, liggghts)"))?;
            let sc = Scene::load(&scene, &sets)?;
            let deck = engines::generate(e, &sc, &GenOptions { force })?;
            engines::write_deck(&deck, &out)?;
            println!(
                "{} deck for {} written to {}",
                e.name(),
                sc.name,
                out.display()
            );
            print!("{}", deck.params);
            Ok(())
        }
        Cmd::Sweep {
            sweep,
            out,
            jobs,
            slurm,
            point,
            max_points,
            sets,
            quiet,
        } => {
            let opts = nutcracker::sweep::SweepOptions {
                jobs,
                point,
                max_points,
                progress: !quiet,
                stop: None,
            };
            sweep_cmd(&sweep, &out, opts, slurm, &sets)
        }
        Cmd::Reproduce {
            out,
            quick,
            jobs,
            claims,
            report_only,
            quiet,
        } => reproduce_cmd(&out, quick, jobs, claims, report_only, quiet),
        Cmd::Gather { dir } => {
            let (sw, missing) = nutcracker::sweep::gather(&dir)?;
            let n = sw.points.len();
            println!(
                "{}: {} of {n} points gathered into {}",
                sw.name,
                n - missing.len(),
                dir.join(nutcracker::sweep::exec::POINTS_CSV).display()
            );
            if !missing.is_empty() {
                anyhow::bail!("{} point(s) missing: {}", missing.len(), missing.join(", "));
            }
            Ok(())
        }
    }
}

fn sweep_cmd(
    file: &std::path::Path,
    out: &std::path::Path,
    opts: nutcracker::sweep::SweepOptions,
    slurm: bool,
    sets: &[String],
) -> Result<()> {
    use nutcracker::sweep;
    let sw = sweep::Sweep::load(file, sets)?;
    if slurm {
        let p = sweep::write_slurm(&sw, out)?;
        println!(
            "{}: {} points; submit with `sbatch {}`, then `nutcracker gather {}`",
            sw.name,
            sw.points.len(),
            p.display(),
            out.display()
        );
        return Ok(());
    }
    let opts = sweep::SweepOptions {
        stop: Some(sweep::exec::install_signal_handlers()?),
        ..opts
    };
    let quiet = !opts.progress;
    let o = sweep::run_sweep(&sw, out, &opts)?;
    if !quiet {
        println!(
            "{}: {} points: {} already done, {} run now, {} missing ({:.1} s)",
            sw.name,
            o.total,
            o.skipped,
            o.ran.len(),
            o.missing.len(),
            o.wall_seconds
        );
    }
    if o.interrupted {
        anyhow::bail!(
            "sweep interrupted: {} of {} points finished; rerun the same command to continue",
            o.total - o.missing.len(),
            o.total
        );
    }
    Ok(())
}

fn reproduce_cmd(
    out: &std::path::Path,
    quick: bool,
    jobs: usize,
    claims: Option<PathBuf>,
    report_only: bool,
    quiet: bool,
) -> Result<()> {
    use nutcracker::reproduce;
    let claims = claims.unwrap_or_else(|| {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/paper-claims.toml");
        if p.exists() {
            p
        } else {
            PathBuf::from("reference/paper-claims.toml")
        }
    });
    let opts = reproduce::Options {
        claims_file: claims,
        quick,
        sweep: nutcracker::sweep::SweepOptions {
            jobs,
            progress: !quiet,
            stop: Some(nutcracker::sweep::exec::install_signal_handlers()?),
            max_points: report_only.then_some(0),
            ..Default::default()
        },
    };
    let r = reproduce::reproduce(out, &opts)?;
    for row in &r.rows {
        println!(
            "{:40} {:16} {:15} {}",
            row.claim.id,
            row.reading,
            row.eval.outcome.to_string(),
            row.eval.ours
        );
    }
    println!(
        "report: {} ({:.0} s)",
        out.join("report.md").display(),
        r.wall_seconds
    );
    if r.interrupted {
        anyhow::bail!("reproduction interrupted; rerun the same command to continue");
    }
    Ok(())
}

fn print_summary(s: &serde_json::Value) {
    let f = |v: &serde_json::Value| -> String {
        match (
            v.get("value").and_then(|x| x.as_f64()),
            v.get("stderr").and_then(|x| x.as_f64()),
        ) {
            (Some(a), Some(b)) => format!("{a:.4} ± {b:.4}"),
            _ => "n/a".into(),
        }
    };
    println!(
        "engine {}  scene {} ({})",
        s["engine"], s["scene"]["name"], s["scene"]["hash"]
    );
    if let Some(m) = s["z_cm"].as_object() {
        for (k, v) in m {
            println!("  Z_{k} = {}", f(v));
        }
    }
    println!(
        "  Z ratio = {}   delta = {}",
        f(&s["z_ratio"]),
        f(&s["delta"])
    );
    if let Some(st) = s["stationarity"].as_object() {
        let line: Vec<String> = st
            .iter()
            .map(|(k, v)| {
                let ok = v["stationary"].as_bool().unwrap_or(false);
                let lb = v["error_is_lower_bound"].as_bool().unwrap_or(false);
                format!(
                    "{k} {}{} (τ {:.3})",
                    if ok { "stationary" } else { "DRIFTS" },
                    if lb { ", error a lower bound" } else { "" },
                    v["tau"].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        println!("  stationarity: {}", line.join("; "));
    }
    if let Some(r) = s.get("replicas") {
        println!(
            "  errors from: {} ({} replica(s), {} dof)",
            r["error_basis"].as_str().unwrap_or("?"),
            r["count"],
            r["dof"]
        );
        if let Some(ch) = r["error_check"].as_array().filter(|c| !c.is_empty()) {
            println!("  single-run error check (median quoted vs spread of the replicas):");
            for c in ch {
                println!(
                    "    {:10} {:.4} vs {:.4}  (ratio {:.2})",
                    c["name"].as_str().unwrap_or("?"),
                    c["median_quoted"].as_f64().unwrap_or(f64::NAN),
                    c["spread"].as_f64().unwrap_or(f64::NAN),
                    c["ratio"].as_f64().unwrap_or(f64::NAN)
                );
            }
        }
    }
    if let Some(c) = s.get("collisions") {
        println!(
            "  {} collisions, {:.3e} collisions/s, {:.2} s wall, max overlap {:.2e}",
            c,
            s["collisions_per_second"].as_f64().unwrap_or(0.0),
            s["wall_seconds"].as_f64().unwrap_or(0.0),
            s["max_overlap"].as_f64().unwrap_or(0.0)
        );
    }
}
