//! The `nutcracker` command line. Errors are printed once, as one message, with exit
//! code 2; the library never panics on bad input.

use anyhow::{Context, Result};
use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use nutcracker::engine::{QueueKind, SimOptions};
use nutcracker::engines::{self, Engine, GenOptions};
use nutcracker::run::{self, Which};
use nutcracker::scene::Scene;
use std::path::PathBuf;

/// `--version`: which commit, and for which CPU (a `target-cpu=native` build may not
/// run on an older one), from build.rs.
const LONG_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("NUTCRACKER_GIT_COMMIT"),
    ", ",
    env!("NUTCRACKER_TARGET"),
    ", target-cpu ",
    env!("NUTCRACKER_TARGET_CPU"),
    ")"
);

const EXAMPLES: &str = "\
Examples:
  nutcracker run reference/scenes/fig1b.toml --out runs/fig1b
  nutcracker run reference/scenes/fig1b.toml --engine lammps --set dem.kn=1e5 --out runs/lmp
  nutcracker compare reference/scenes/fig1b.toml --out cmp/fig1b
  nutcracker reproduce --quick --out repro
  nutcracker completions bash > ~/.local/share/bash-completion/completions/nutcracker";

#[derive(Parser)]
#[command(
    name = "nutcracker",
    version = LONG_VERSION,
    about = "Inelastic hard disks vs LAMMPS and LIGGGHTS: segregation in vibrated granular mixtures",
    after_help = EXAMPLES
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Engines that can run a scene.
#[derive(Clone, Copy, ValueEnum)]
enum EngineArg {
    /// The event-driven hard-disk simulator (this program)
    Edmd,
    /// LAMMPS (`lmp` on PATH)
    #[value(alias = "lmp")]
    Lammps,
    /// LIGGGHTS (`liggghts` on PATH)
    Liggghts,
}

/// DEM engines that have decks.
#[derive(Clone, Copy, ValueEnum)]
enum DemArg {
    /// LAMMPS (`lmp` on PATH)
    #[value(alias = "lmp")]
    Lammps,
    /// LIGGGHTS (`liggghts` on PATH)
    Liggghts,
}

/// DEM engines of a cost study.
#[derive(Clone, Copy, ValueEnum)]
enum CostEngineArg {
    /// LAMMPS (`lmp` on PATH)
    #[value(alias = "lmp")]
    Lammps,
    /// LIGGGHTS (`liggghts` on PATH)
    Liggghts,
    /// No DEM engine: the EDMD only
    None,
}

/// Event queues of the EDMD (results are the same; speed differs).
#[derive(Clone, Copy, ValueEnum)]
enum QueueArg {
    /// Tournament tree
    Tree,
    /// Binary heap
    Heap,
}

/// The name clap shows for a value, which the library's parsers take too.
fn value_name<T: ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_string())
        .unwrap_or_default()
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scene with the event-driven simulator or a DEM engine and write its observables.
    #[command(after_help = "\
Writes OUT/summary.json (values, errors, provenance, the --set overrides), OUT/profiles.csv,
OUT/gr.csv, and OUT/dump.lammpstrj with --dump.

Examples:
  nutcracker run reference/scenes/fig1b.toml --out runs/fig1b
  nutcracker run reference/scenes/fig1b.toml --set species.B.restitution=0.6 --replicas 8 --out runs/b06
  nutcracker run reference/scenes/fig1b.toml --engine lammps --mpi 4 --out runs/lmp")]
    Run(RunArgs),
    /// Measure the comparison's false-alarm rate and its power: run `compare` over many
    /// seeds, as it is and with errors injected into the DEM runs (restitution, mass of
    /// the second species, floor amplitude); writes calibration.json, power.csv, power.svg.
    #[command(after_help = "\
Example:
  nutcracker calibrate reference/scenes/calib-small.toml --seeds 20 --out calib")]
    Calibrate(CalibrateArgs),
    /// Benchmark the event loop (collisions/s, bytes per disk) and write a CSV.
    #[command(after_help = "\
Example:
  nutcracker bench --only fig1b --reps 5 --out bench.csv")]
    Bench {
        /// CSV file to write
        #[arg(long, short, value_name = "FILE", default_value = "bench.csv")]
        out: PathBuf,
        /// Largest N of the periodic elastic cases
        #[arg(long, value_name = "N", default_value_t = 1_000_000)]
        max_n: usize,
        /// Repetitions per point (the median is reported)
        #[arg(long, value_name = "N", default_value_t = 3)]
        reps: usize,
        /// Only the cases whose label (`fig1b`, `elastic-periodic-0.7/1000000`, `…/heap`)
        /// contains this text; the CSV then holds only them
        #[arg(long, value_name = "TEXT")]
        only: Option<String>,
    },
    /// Run the EDMD, LAMMPS and LIGGGHTS on one scene, compare them and write a report.
    /// Exit code 0: all agree; 1: a discrepancy; 2: an error.
    #[command(after_help = "\
Writes OUT/report.html, OUT/report.md, OUT/comparison.json, OUT/comparison-profiles.csv,
and each engine's run under OUT/runs/.

Examples:
  nutcracker compare reference/scenes/fig1b.toml --out cmp/fig1b
  nutcracker compare reference/scenes/fig1b.toml --engines edmd,lammps --tolerance 4 --out cmp/lmp")]
    Compare(CompareArgs),
    /// What accuracy costs in time: EDMD errors vs sampling, DEM distance vs kn and dt,
    /// the frontier, a recommended (kn, dt) and the speed headline; writes OUT/cost.html.
    #[command(after_help = "\
Writes OUT/cost.html, OUT/cost.md, OUT/cost.json, OUT/cost.csv, and the runs under OUT/runs/.

Example:
  nutcracker cost reference/scenes/fig1b.toml --budget 600 --accuracy 0.01 --out cost/fig1b")]
    Cost(CostArgs),
    /// Long strict run of the event loop (not for CI): N collisions on a collapse-prone
    /// scene, checking all invariants every K events; reports overlaps and stalls.
    #[command(after_help = "\
Example:
  nutcracker soak --collisions 100000000 --json soak.json")]
    Soak {
        /// Scene (default: reference/scenes/stress-collapse.toml)
        scene: Option<PathBuf>,
        /// Collisions to run before stopping
        #[arg(long, value_name = "N", default_value_t = 1_000_000_000)]
        collisions: u64,
        /// Strict invariant check every this many events
        #[arg(long, value_name = "K", default_value_t = 10_000_000)]
        check_every: u64,
        /// Also write the report as JSON here
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
    },
    /// Write the equivalent LAMMPS or LIGGGHTS deck of a scene.
    #[command(after_help = "\
Example:
  nutcracker gen lammps reference/scenes/fig1b.toml --set dem.kn=1e5 -o decks/fig1b")]
    Gen {
        /// DEM engine whose input deck to write
        #[arg(value_enum)]
        engine: DemArg,
        /// Scene file (TOML)
        scene: PathBuf,
        /// Override a scene key by its dotted path (repeatable; applied in order)
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Directory for the deck (in.*, data files)
        #[arg(short = 'o', long, value_name = "DIR")]
        out: PathBuf,
        /// Write the deck even if it cannot resolve the floor or the contacts
        #[arg(long)]
        force: bool,
    },
    /// Run a grid of scenes (resumable; in parallel, or as a Slurm job array).
    #[command(after_help = "\
Writes OUT/sweep.json (the points), OUT/points/<id>/ (one run each) and OUT/points.csv.

Examples:
  nutcracker sweep reference/sweeps/fig4-delta.toml --out sw/fig4
  nutcracker sweep reference/sweeps/fig4-delta.toml --slurm --out sw/fig4 && sbatch sw/fig4/sweep.slurm")]
    Sweep {
        /// Sweep file (TOML): a scene and the keys to vary
        sweep: PathBuf,
        /// Output directory (created if needed; a rerun resumes it)
        #[arg(long, short, value_name = "DIR")]
        out: PathBuf,
        /// Points run at once; 0 = one per core
        #[arg(long, short, value_name = "N", default_value_t = 0)]
        jobs: usize,
        /// Write OUT/sweep.slurm (a job array, one point per task) instead of running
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
        /// Kill a point's DEM engine after this many seconds (default: the sweep file's
        /// dem_timeout, else 6 h)
        #[arg(long, value_name = "SECONDS", value_parser = seconds)]
        timeout: Option<f64>,
        #[command(flatten)]
        slurm_opts: SlurmArgs,
        /// No progress, no summary on stdout
        #[arg(long, short)]
        quiet: bool,
    },
    /// Merge the points written by Slurm array tasks into DIR/points.csv.
    Gather {
        /// Sweep output directory (the --out of `sweep --slurm`)
        dir: PathBuf,
    },
    /// Run the paper's claims (reference/paper-claims.toml) and judge them: writes
    /// DIR/report.md, DIR/report.html (with plots), DIR/claims.json, DIR/figures/*.svg,
    /// and the sweeps behind them under DIR/sweeps/<sweep>--<reading>/.
    #[command(after_help = "\
Examples:
  nutcracker reproduce --quick --out repro          # minutes, baseline reading only
  nutcracker reproduce --out repro --jobs 8         # the full set (hours)
  nutcracker reproduce --out repro --report-only    # rejudge what has finished")]
    Reproduce {
        /// Output directory (created if needed; a rerun resumes it)
        #[arg(long, short, value_name = "DIR")]
        out: PathBuf,
        /// Few points' worth of sampling, baseline reading only (minutes, for CI)
        #[arg(long)]
        quick: bool,
        /// Points run at once; 0 = one per core
        #[arg(long, short, value_name = "N", default_value_t = 0)]
        jobs: usize,
        /// The claims file (default: reference/paper-claims.toml)
        #[arg(long, value_name = "FILE")]
        claims: Option<PathBuf>,
        /// Run no new points: judge what has finished and rewrite the report
        #[arg(long)]
        report_only: bool,
        /// Kill a point's DEM engine after this many seconds (default 6 h)
        #[arg(long, value_name = "SECONDS", value_parser = seconds)]
        timeout: Option<f64>,
        /// No progress on stderr
        #[arg(long, short)]
        quiet: bool,
    },
    /// Print a shell completion script on stdout.
    #[command(after_help = "\
Examples:
  nutcracker completions bash > ~/.local/share/bash-completion/completions/nutcracker
  nutcracker completions zsh > ~/.zfunc/_nutcracker")]
    Completions {
        /// Shell to complete for
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff) on stdout, or write one page per subcommand into DIR.
    #[command(after_help = "\
Examples:
  nutcracker man | man -l -
  nutcracker man --dir ~/.local/share/man/man1")]
    Man {
        /// Write nutcracker.1 and nutcracker-<subcommand>.1 into this directory
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
    },
    /// Rewrite the HTML and Markdown pages of a finished comparison (DIR/comparison.json
    /// and comparison-profiles.csv) or cost study (DIR/cost.json); runs nothing. For
    /// `reproduce`, use `reproduce --report-only`.
    #[command(hide = true)]
    Report {
        /// Directory holding comparison.json or cost.json
        dir: PathBuf,
        /// Where the pages go (default: DIR)
        #[arg(long, short)]
        out: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scene file (TOML), e.g. reference/scenes/fig1b.toml
    scene: PathBuf,
    /// Output directory (created if needed)
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Override a scene key by its dotted path, e.g. --set species.B.restitution=0.6
    /// (repeatable; applied in order)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Engine that runs the scene
    #[arg(long, value_enum, default_value_t = EngineArg::Edmd)]
    engine: EngineArg,
    /// Write every EVERY-th sample to OUT/dump.lammpstrj (LAMMPS dump format, for
    /// OVITO); 0 = no dump
    #[arg(long, value_name = "EVERY", default_value_t = 0)]
    dump: usize,
    /// Check all invariants every N events and fail on a violation; 0 = never
    #[arg(long, value_name = "N", default_value_t = 0)]
    check: u64,
    /// Event queue of the EDMD
    #[arg(long, value_enum, default_value_t = QueueArg::Tree)]
    queue: QueueArg,
    /// Generate a DEM deck even if it cannot resolve the floor or the contacts
    #[arg(long)]
    force: bool,
    /// No progress bar, no summary on stdout
    #[arg(long, short)]
    quiet: bool,
    /// Kill a DEM engine that runs longer than this many seconds
    #[arg(long, value_name = "SECONDS", default_value_t = 6.0 * 3600.0, value_parser = seconds)]
    timeout: f64,
    /// Run LAMMPS on N MPI ranks (`mpirun -np N lmp`)
    #[arg(long, value_name = "N", default_value_t = 1)]
    mpi: u32,
    /// Run K independent replicas (seeds init.seed, init.seed + 1, …) into
    /// OUT/replicas/rNN and write their ensemble to OUT: errors from the spread of
    /// the replicas (Student t, K − 1 degrees of freedom)
    #[arg(long, value_name = "K", default_value_t = 1)]
    replicas: usize,
    /// Replicas run at once; 0 = one per core, divided by --mpi
    #[arg(long, value_name = "N", default_value_t = 0)]
    jobs: usize,
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// Scene file with a [compare] section naming a DEM engine
    scene: PathBuf,
    /// Override a scene key by its dotted path in every trial (repeatable; applied in
    /// order, before the trial's seed), e.g. a shorter `compare.dem` protocol
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Output directory (trials under OUT/trials, reused when complete)
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Seeds per setting
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// Seeds for one setting, ID=N (repeatable), e.g. --seeds-for none=40
    #[arg(long = "seeds-for", value_name = "ID=N")]
    seeds_for: Vec<String>,
    /// Index of the first seed (init.seed = 1 + 1000 (K + k)): a later calibration
    /// adds seeds that an earlier one did not run
    #[arg(long = "first-seed", value_name = "K", default_value_t = 0)]
    first_seed: u64,
    /// Evaluate only the trials under OUT whose runs are all on disk (run nothing):
    /// re-judge earlier runs, or merge the trials of several calibrations
    #[arg(long)]
    existing: bool,
    /// Comma-separated setting ids (none, restitution-0.02, mass_B-0.1, …); default all
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    only: Vec<String>,
    /// Comparisons at once; 0 = one per core
    #[arg(long, value_name = "N", default_value_t = 0)]
    jobs: usize,
    /// Kill a DEM engine that runs longer than this many seconds
    #[arg(long, value_name = "SECONDS", default_value_t = 3600.0, value_parser = seconds)]
    timeout: f64,
    /// Run the EDMD in place of every DEM engine (its protocol, injections and seeds):
    /// the null hypothesis holds exactly, so this measures the harness's statistics
    /// alone, hundreds of seeds in minutes
    #[arg(long = "stand-in")]
    stand_in: bool,
    /// No progress lines
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Args)]
struct CompareArgs {
    /// Scene file (TOML), usually with a [compare] section
    scene: PathBuf,
    /// Override a scene key by its dotted path (repeatable; applied in order)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Comma-separated engines (default: the scene's compare.engines, else all three)
    #[arg(long, value_enum, value_delimiter = ',')]
    engines: Option<Vec<EngineArg>>,
    /// Output directory (created if needed)
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Rerun engines even when a complete run of the same scene hash exists in OUT
    #[arg(long)]
    fresh: bool,
    /// Discrepancy threshold in standard errors (default: compare.tolerance, else 3)
    #[arg(long, value_name = "SIGMAS")]
    tolerance: Option<f64>,
    /// Runs at once (default: the number of cores)
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Print comparison.json on stdout
    #[arg(long)]
    json: bool,
    /// Generate DEM decks even if they cannot resolve the floor or the contacts
    #[arg(long)]
    force: bool,
    /// Kill a DEM engine that runs longer than this many seconds
    #[arg(long, value_name = "SECONDS", default_value_t = 6.0 * 3600.0, value_parser = seconds)]
    timeout: f64,
    /// No progress, no summary on stdout
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Args)]
struct CostArgs {
    /// Scene file (TOML)
    scene: PathBuf,
    /// Output directory (runs are reused from OUT/runs when complete)
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Override a scene key by its dotted path (repeatable; applied in order)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Wall-clock seconds the runs may take; longer runs are planned, not run
    #[arg(long, value_name = "SECONDS", default_value_t = 1500.0)]
    budget: f64,
    /// Requested standard error on Z_B/Z_A: recommend (kn, dt) for it
    #[arg(long, value_name = "STDERR")]
    accuracy: Option<f64>,
    /// Comma-separated DEM engines (default lammps,liggghts)
    #[arg(long, value_enum, value_delimiter = ',')]
    engines: Option<Vec<CostEngineArg>>,
    /// EDMD sampling times (prefixes of one run), comma-separated
    #[arg(long, value_delimiter = ',', value_name = "TIMES")]
    samplings: Option<Vec<f64>>,
    /// DEM stiffnesses, comma-separated
    #[arg(long, value_delimiter = ',', value_name = "KNS")]
    kn: Option<Vec<f64>>,
    /// DEM steps per contact (at the DEM scene's kn), comma-separated
    #[arg(long, value_delimiter = ',', value_name = "STEPS")]
    steps: Option<Vec<f64>>,
    /// TC model t_c values, comma-separated
    #[arg(long, value_delimiter = ',', value_name = "TCS")]
    tc: Option<Vec<f64>>,
    /// Sampling time of the TC-model runs (default: a quarter of the scene's
    /// run.sampling, at least the shortest of --samplings)
    #[arg(long, value_name = "TIME")]
    tc_sampling: Option<f64>,
    /// Sampling time of the DEM runs (default: run.sampling after compare.dem's overrides)
    #[arg(long, value_name = "TIME")]
    dem_sampling: Option<f64>,
    /// Warm-up time of the DEM runs (default: run.warmup after compare.dem's overrides)
    #[arg(long, value_name = "TIME")]
    dem_warmup: Option<f64>,
    /// Scene multiples for cost vs N, comma-separated (0 = none)
    #[arg(long, value_delimiter = ',', value_name = "KS")]
    sizes: Option<Vec<usize>>,
    /// Rerun even when a complete run of the same scene hash exists in OUT
    #[arg(long)]
    fresh: bool,
    /// Kill a DEM run after this many seconds (default: 5 × its estimated wall time,
    /// at least 600 s; 3600 s without an estimate)
    #[arg(long, value_name = "SECONDS", value_parser = seconds)]
    timeout: Option<f64>,
    /// No progress, no summary on stdout
    #[arg(long, short)]
    quiet: bool,
}

/// `sweep --slurm` job settings.
#[derive(clap::Args)]
struct SlurmArgs {
    /// Wall time per array task (#SBATCH --time), e.g. 24:00:00 or 1-12:00:00
    #[arg(long, value_name = "TIME", requires = "slurm")]
    time: Option<String>,
    /// Memory per task's node (#SBATCH --mem), e.g. 4G
    #[arg(long, value_name = "SIZE", requires = "slurm")]
    mem: Option<String>,
    /// Slurm partition (#SBATCH --partition)
    #[arg(long, requires = "slurm")]
    partition: Option<String>,
    /// Slurm account to charge (#SBATCH --account)
    #[arg(long, requires = "slurm")]
    account: Option<String>,
    /// At most N array tasks at once (the array's %N throttle)
    #[arg(long, value_name = "N", requires = "slurm")]
    max_parallel: Option<usize>,
    /// Any further sbatch option, one per use, e.g. --sbatch=--qos=long
    #[arg(
        long = "sbatch",
        value_name = "OPT",
        requires = "slurm",
        allow_hyphen_values = true
    )]
    sbatch: Vec<String>,
    /// The nutcracker the tasks run (default: `nutcracker` on the nodes' PATH if it is
    /// on PATH here, else this binary's path); build it with
    /// RUSTFLAGS="-C target-cpu=x86-64" for a cluster of mixed CPUs
    #[arg(long, value_name = "PATH", requires = "slurm")]
    binary: Option<PathBuf>,
}

/// A `--timeout` value: positive seconds that fit a Duration.
fn seconds(s: &str) -> std::result::Result<f64, String> {
    let t: f64 = s.trim().parse().map_err(|e| format!("{e}"))?;
    if t > 0.0 && std::time::Duration::try_from_secs_f64(t).is_ok() {
        Ok(t)
    } else {
        Err("must be a positive number of seconds".into())
    }
}

fn duration(t: f64) -> std::time::Duration {
    // Checked by `seconds` when parsed.
    std::time::Duration::from_secs_f64(t)
}

use nutcracker::observe::output::shown;

/// Refuse an output directory that cannot be one (an existing regular file, a device
/// such as /dev/null) before anything runs, rather than after a long run.
fn check_out_dir(flag: &str, p: &std::path::Path) -> Result<()> {
    // The first part of the path that exists must be a directory (`file/sub` cannot be
    // created either).
    for a in p.ancestors().filter(|a| !a.as_os_str().is_empty()) {
        if let Ok(m) = std::fs::metadata(a) {
            if !m.is_dir() {
                anyhow::bail!(
                    "{flag} {}: {} exists and is not a directory (results are written into a directory)",
                    shown(p),
                    shown(a)
                );
            }
            break;
        }
    }
    Ok(())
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
        timeout: a.timeout.map(duration),
        ..Default::default()
    };
    check_out_dir("--out", &a.out)?;
    if let Some(e) = a.engines {
        o.engines = e
            .iter()
            .filter(|e| !matches!(e, CostEngineArg::None))
            .map(|e| value_name(e).parse::<Engine>().map_err(anyhow::Error::msg))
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
            println!("{}", h.line);
        }
        for r in &c.recommendation {
            println!("{} for accuracy {}: {}", r.engine, r.accuracy, r.gen_args);
        }
        println!(
            "report: {} (also cost.md, cost.json, cost.csv; runs in {})",
            a.out.join("cost.html").display(),
            a.out.join("runs").display()
        );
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
        eprintln!("nutcracker: error: {}", one_message(&e));
        // 130 (as a shell reports Ctrl-C) tells a stopped run from a failed one.
        let interrupted = nutcracker::interrupt::requested();
        std::process::exit(if interrupted { 130 } else { 2 });
    }
}

/// The error and its causes, each once: a cause whose text its parent's message already
/// holds (a `thiserror` message that embeds its `#[source]`) is not repeated.
fn one_message(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if s.is_empty() || msg.contains(&s) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&s);
    }
    msg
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
        Cmd::Completions { shell } => {
            clap_complete::generate(
                shell,
                &mut Cli::command(),
                "nutcracker",
                &mut std::io::stdout(),
            );
            Ok(())
        }
        Cmd::Man { dir } => man(dir),
        Cmd::Compare(a) => compare_cmd(a),
        Cmd::Run(a) => run_cmd(a),
        Cmd::Calibrate(a) => calibrate_cmd(a),
        Cmd::Bench {
            out,
            max_n,
            reps,
            only,
        } => bench_cmd(out, max_n, reps, only),
        Cmd::Soak {
            scene,
            collisions,
            check_every,
            json,
        } => soak_cmd(scene, collisions, check_every, json),
        Cmd::Gen {
            engine,
            scene,
            sets,
            out,
            force,
        } => {
            let e: Engine = value_name(&engine).parse().map_err(anyhow::Error::msg)?;
            check_out_dir("--out", &out)?;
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
            timeout,
            slurm_opts,
            quiet,
        } => {
            check_out_dir("--out", &out)?;
            let opts = nutcracker::sweep::SweepOptions {
                jobs,
                point,
                max_points,
                progress: !quiet,
                stop: None,
                timeout: timeout.map(duration),
            };
            let slurm = slurm.then(|| slurm_options(slurm_opts, timeout));
            sweep_cmd(&sweep, &out, opts, slurm, &sets)
        }
        Cmd::Reproduce {
            out,
            quick,
            jobs,
            claims,
            report_only,
            timeout,
            quiet,
        } => {
            check_out_dir("--out", &out)?;
            reproduce_cmd(&out, quick, jobs, claims, report_only, timeout, quiet)
        }
        Cmd::Report { dir, out } => {
            let out = out.unwrap_or_else(|| dir.clone());
            if dir.join("comparison.json").exists() {
                nutcracker::report::compare::rerender(&dir, &out)?;
            } else {
                let p = dir.join("cost.json");
                let text = std::fs::read_to_string(&p)
                    .map_err(|e| anyhow::anyhow!("{}: {e} (nor comparison.json)", p.display()))?;
                let mut c: nutcracker::cost::CostStudy = serde_json::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
                std::fs::create_dir_all(&out)?;
                // The headline, frontier and recommendation are functions of the runs'
                // results: recomputed, so that a study written before their definition
                // changed reads as today's (cost.json rewritten to match the pages).
                nutcracker::cost::headline::refresh(&mut c);
                nutcracker::cost::report::write(&out, &c)?;
            }
            println!("pages written to {}", out.display());
            Ok(())
        }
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

/// `nutcracker compare`: the engines on one scene, the report, exit 1 on a discrepancy.
fn compare_cmd(a: CompareArgs) -> Result<()> {
    let CompareArgs {
        scene,
        sets,
        engines,
        out,
        fresh,
        tolerance,
        jobs,
        json,
        force,
        timeout,
        quiet,
    } = a;
    use nutcracker::harness;
    check_out_dir("--out", &out)?;
    let mut opts = harness::Options {
        engines: engines.map(|v| v.iter().map(value_name).collect()),
        tolerance,
        fresh,
        progress: !quiet && !json,
        force,
        timeout: duration(timeout),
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
        println!(
            "report: {} (also report.md, comparison.json, comparison-profiles.csv; runs in {})",
            out.join("report.html").display(),
            out.join("runs").display()
        );
    }
    if !c.agree {
        std::process::exit(1);
    }
    Ok(())
}

/// `nutcracker run`: one scene, or its replicas, on one engine.
fn run_cmd(a: RunArgs) -> Result<()> {
    let RunArgs {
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
    } = a;
    let engine = value_name(&engine);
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
    check_out_dir("--out", &out)?;
    let queue: QueueKind = value_name(&queue).parse().map_err(anyhow::Error::msg)?;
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
        timeout: duration(timeout),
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
        let dumped = if dump > 0 { ", dump.lammpstrj" } else { "" };
        let reps = if replicas > 1 {
            "; replicas in replicas/"
        } else {
            ""
        };
        println!(
            "  written to {}: summary.json, profiles.csv, gr.csv{dumped}{reps}",
            shown(&out)
        );
    }
    Ok(())
}

/// `nutcracker calibrate`: false alarms and power over seeds.
fn calibrate_cmd(a: CalibrateArgs) -> Result<()> {
    let CalibrateArgs {
        scene,
        sets,
        out,
        seeds,
        seeds_for,
        first_seed,
        existing,
        only,
        jobs,
        timeout,
        stand_in,
        quiet,
    } = a;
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
        first_seed,
        existing,
        only,
        jobs: if jobs == 0 { cores } else { jobs },
        progress: !quiet,
        timeout: duration(timeout),
        sets,
        stand_in,
    };
    check_out_dir("--out", &out)?;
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
    println!(
        "written to {}: calibration.json, power.csv, power.svg; trials in trials/",
        out.display()
    );
    Ok(())
}

/// `nutcracker bench`: the event loop's speed and memory, as a CSV.
fn bench_cmd(out: PathBuf, max_n: usize, reps: usize, only: Option<String>) -> Result<()> {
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
    println!("written: {}", out.display());
    for p in pts {
        println!(
            "{:24} N={:8} {:5?} {:10.3e} coll/s {:10.3e} events/s {:6.1} B/disk computed, {:8.1} B/disk peak RSS measured",
            p.case, p.n, p.queue, p.collisions_per_s, p.events_per_s, p.bytes_per_disk, p.peak_rss_per_disk
        );
    }
    Ok(())
}

/// `nutcracker soak`: a long strict run, its report on stdout (and in a file).
fn soak_cmd(
    scene: Option<PathBuf>,
    collisions: u64,
    check_every: u64,
    json: Option<PathBuf>,
) -> Result<()> {
    let path = scene.unwrap_or_else(|| {
        let p =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/scenes/stress-collapse.toml");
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
    println!("{text}");
    if let Some(j) = json {
        nutcracker::observe::atomic_write(&j, format!("{text}\n").as_bytes())?;
        eprintln!("written: {}", j.display());
    }
    Ok(())
}

/// The job settings; the binary defaults to `nutcracker` from the nodes' PATH when this
/// machine has one on PATH (a home-directory install, as clusters share), else to this
/// binary's own path, with a warning: a build directory is often node-local or built for
/// this CPU only.
fn slurm_options(a: SlurmArgs, timeout: Option<f64>) -> nutcracker::sweep::SlurmOptions {
    let binary = match a.binary {
        Some(b) => b,
        None if which::which("nutcracker").is_ok() => PathBuf::from("nutcracker"),
        None => {
            let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("nutcracker"));
            eprintln!(
                "nutcracker: warning: `nutcracker` is not on PATH; the job runs {} (it must exist on every node, built with RUSTFLAGS=\"-C target-cpu=x86-64\"; or give --binary)",
                shown(&exe)
            );
            exe
        }
    };
    nutcracker::sweep::SlurmOptions {
        binary,
        time: a.time,
        mem: a.mem,
        partition: a.partition,
        account: a.account,
        max_parallel: a.max_parallel,
        extra: a.sbatch,
        timeout,
    }
}

/// The man page: the top-level page on stdout, or every page into `dir`.
fn man(dir: Option<PathBuf>) -> Result<()> {
    let cmd = Cli::command();
    match dir {
        None => {
            let mut out = Vec::new();
            clap_mangen::Man::new(cmd).render(&mut out)?;
            use std::io::Write;
            std::io::stdout().write_all(&out)?;
        }
        Some(d) => {
            std::fs::create_dir_all(&d).with_context(|| format!("{}", d.display()))?;
            clap_mangen::generate_to(cmd, &d).with_context(|| format!("{}", d.display()))?;
            println!("man pages written to {}", d.display());
        }
    }
    Ok(())
}

fn sweep_cmd(
    file: &std::path::Path,
    out: &std::path::Path,
    opts: nutcracker::sweep::SweepOptions,
    slurm: Option<nutcracker::sweep::SlurmOptions>,
    sets: &[String],
) -> Result<()> {
    use nutcracker::sweep;
    let sw = sweep::Sweep::load(file, sets)?;
    if let Some(so) = slurm {
        let p = sweep::write_slurm(&sw, out, &so)?;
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
        println!(
            "written to {}: points.csv, sweep.json; runs in points/",
            out.display()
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
    timeout: Option<f64>,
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
            timeout: timeout.map(duration),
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
        "report: {} ({:.0} s; also report.html, claims.json, figures/; sweeps in {})",
        out.join("report.md").display(),
        r.wall_seconds,
        out.join("sweeps").display()
    );
    if r.interrupted {
        anyhow::bail!("reproduction interrupted; rerun the same command to continue");
    }
    Ok(())
}

fn print_summary(s: &nutcracker::observe::record::RunSummary) {
    use nutcracker::observe::record::finite;
    // JSON's spelling of a value (strings quoted, 19.0 for a float), as printed before
    // the summary was typed.
    fn j<T: serde::Serialize>(v: &T) -> String {
        serde_json::to_string(v).unwrap_or_default()
    }
    let f = |e: Option<nutcracker::observe::Estimate>| match finite(e) {
        Some(e) => format!("{:.4} ± {:.4}", e.value, e.stderr),
        None => "n/a".into(),
    };
    println!(
        "engine {}  scene {} ({})",
        j(&s.engine),
        j(&s.scene.name),
        j(&s.scene.hash)
    );
    for (k, v) in &s.z_cm {
        println!("  Z_{k} = {}", f(Some(*v)));
    }
    println!("  Z ratio = {}   delta = {}", f(s.z_ratio), f(s.delta));
    if !s.stationarity.is_empty() {
        let line: Vec<String> = s
            .stationarity
            .iter()
            .map(|(k, v)| {
                format!(
                    "{k} {}{} (τ {:.3})",
                    if v.test.stationary {
                        "stationary"
                    } else {
                        "DRIFTS"
                    },
                    if v.error_is_lower_bound {
                        ", error a lower bound"
                    } else {
                        ""
                    },
                    v.test.tau
                )
            })
            .collect();
        println!("  stationarity: {}", line.join("; "));
    }
    if let Some(r) = &s.extra.replicas {
        println!(
            "  errors from: {} ({} replica(s), {} dof)",
            r.error_basis,
            r.count,
            j(&r.dof)
        );
        if !r.error_check.is_empty() {
            println!("  single-run error check (median quoted vs spread of the replicas):");
            for c in &r.error_check {
                println!(
                    "    {:10} {:.4} vs {:.4}  (ratio {:.2})",
                    c.name, c.median_quoted, c.spread, c.ratio
                );
            }
        }
    }
    if let Some(c) = s.extra.collisions {
        let or0 = |v: Option<f64>| v.filter(|x| x.is_finite()).unwrap_or(0.0);
        println!(
            "  {} collisions, {:.3e} collisions/s, {:.2} s wall, max overlap {:.2e}",
            c,
            or0(s.extra.collisions_per_second),
            s.wall_seconds,
            or0(s.extra.max_overlap)
        );
    }
}
