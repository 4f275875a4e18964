//! A cost study from start to end: plan, execute, analyse, then the headline; the folder's
//! face holds the records every step fills.

use super::{analyse, execute, headline, plan};
use super::{CostError, CostStudy, Options, Status};
use crate::base::machine;
use std::path::Path;
use std::time::Instant;

/// Run the cost study of scene file `file` with `sets`, writing runs under `out/runs/`:
/// plan, execute, analyse. Does not write the report (see [`report::write`]).
pub fn study(
    file: &Path,
    sets: &[String],
    out: &Path,
    opts: &Options,
) -> Result<CostStudy, CostError> {
    let start = Instant::now();
    let date = machine::now_utc();
    // The commit the runs start from (read again at the end it would name whatever was
    // checked out meanwhile, not the code that ran).
    let git_commit = machine::git_commit(file.parent().unwrap_or(Path::new(".")));
    let mach = machine::machine();
    let mut plan = plan::plan(file, sets, opts)?;
    let mut notes = std::mem::take(&mut plan.notes);
    let (kn0, spc0) = (plan.kn0, plan.spc0);
    let (mut ex, ctx) = execute::execute(plan, opts, out, start)?;
    let sc = std::mem::take(&mut ex.scenes).expect("execution hands the scenes back");
    let inputs = analyse::Inputs {
        runs: &ctx.runs,
        opts,
        reference: &sc.reference,
        kn0,
        spc0,
        longest: &ex.longest,
    };
    let a = analyse::analyse(&inputs, &mut ex.entries, &mut notes)?;
    if sc.use_twin {
        notes.push(format!(
            "the EDMD reference and every DEM run use the twin scene ({}), which the EDMD shows equivalent to the scene (`nutcracker compare`)",
            sc.base.compare.twin.join(", ")
        ));
    }
    notes.push("EDMD sampling points are prefixes of one run: their errors are correlated, each is computed from its own samples only".into());
    notes.push("cost = CPU seconds of the run (engine, dump parsing, observation); on an unloaded core it equals wall time — the machine is shared, so wall seconds are listed but not used".into());
    let mut dem_hash = sc.dem.hash.clone();
    if opts.engines.is_empty() {
        dem_hash.clear();
    }
    let mut entries = ex.entries;
    for e in entries.iter_mut() {
        if e.status == Status::Planned && e.note.is_empty() {
            e.note = match e.estimated_cpu {
                Some(c) => format!("planned, not run, estimated {c:.0} s"),
                None => "planned, not run (no rate measured)".into(),
            };
        }
    }
    let mut c = CostStudy {
        nutcracker_version: crate::VERSION.into(),
        git_commit,
        date,
        machine: mach,
        load_average_end: machine::load_average(),
        scene_file: file.display().to_string(),
        scene_name: sc.base.name.clone(),
        scene_hash: sc.base.hash.clone(),
        command_sets: sets.to_vec(),
        reference_sets: sc.ref_sets.clone(),
        dem_sets: sc.dem_sets.clone(),
        reference_hash: sc.reference.hash.clone(),
        dem_hash,
        budget: opts.budget,
        wall_seconds: ctx.spent(),
        species: a.species,
        entries,
        laws: a.laws,
        error_constants: Vec::new(),
        constants: Vec::new(),
        headline_definition: String::new(),
        reference_blocks: sc.reference.run.blocks,
        accuracy: opts.accuracy,
        extrapolations: a.extrapolations,
        frontier: Vec::new(),
        recommendation: Vec::new(),
        headline: Vec::new(),
        engine_versions: a.versions,
        notes,
    };
    headline::refresh(&mut c);
    Ok(c)
}
