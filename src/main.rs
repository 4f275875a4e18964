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
    },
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
        } => {
            let which: Which = engine.parse().map_err(anyhow::Error::msg)?;
            let queue: QueueKind = queue.parse().map_err(anyhow::Error::msg)?;
            let sc = Scene::load(&scene, &sets)?;
            let opts = run::Options {
                sim: SimOptions {
                    queue,
                    check_every: check,
                    strict: check > 0,
                },
                dump_every: dump,
                force,
                progress: !quiet,
                timeout: std::time::Duration::try_from_secs_f64(timeout)
                    .map_err(|e| anyhow::anyhow!("--timeout {timeout}: {e}"))?,
            };
            let s = run::run_to_dir(&sc, which, &out, opts)
                .with_context(|| format!("running {} with {engine}", scene.display()))?;
            if !quiet {
                print_summary(&s);
            }
            Ok(())
        }
        Cmd::Bench { out, max_n, reps } => {
            let fig = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/fig1b.toml");
            let fig = if fig.exists() {
                fig
            } else {
                PathBuf::from("reference/scenes/fig1b.toml")
            };
            let sc = Scene::load(&fig, &[])?;
            let pts = nutcracker::bench::run(&sc, max_n, reps, &out)?;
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
    }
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
