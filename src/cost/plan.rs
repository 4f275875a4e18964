//! The plan of a cost study: which scenes (base, EDMD reference, DEM) and which runs, with
//! their overrides and deck fields, before anything runs. Execution only estimates, runs
//! or skips the planned runs; the analysis reads what they left.

use super::{CostError, Entry, Options, Study};
use crate::base::EngineId;
use crate::engines::{DeckParams, Engine};
use crate::run::Which;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// The three scenes of a comparison of the EDMD with the DEM: the scene as written, the
/// EDMD reference (the twin when the scene has one and DEM engines are asked for) and the
/// DEM scene (the reference with `compare.dem` and the DEM window). `compare` derives the
/// same three from `[compare]`.
pub struct Scenes {
    pub file: PathBuf,
    pub base: Scene,
    pub reference: Scene,
    pub dem: Scene,
    pub use_twin: bool,
    pub ref_sets: Vec<String>,
    pub dem_sets: Vec<String>,
}

impl Scenes {
    pub fn load(
        file: &Path,
        sets: &[String],
        with_dem: bool,
        dem_warmup: Option<f64>,
        dem_sampling: Option<f64>,
    ) -> Result<Scenes, CostError> {
        let base = Scene::load(file, sets)?;
        let spec = base.compare.clone();
        let use_twin = !spec.twin.is_empty() && with_dem;
        let mut ref_sets = sets.to_vec();
        if use_twin {
            ref_sets.extend(spec.twin.iter().cloned());
        }
        let reference = Scene::load(file, &ref_sets)?;
        let mut dem_sets = ref_sets.clone();
        dem_sets.extend(spec.dem.iter().cloned());
        if let Some(w) = dem_warmup {
            dem_sets.push(format!("run.warmup={w}"));
        }
        if let Some(s) = dem_sampling {
            dem_sets.push(format!("run.sampling={s}"));
        }
        let dem = Scene::load(file, &dem_sets)?;
        Ok(Scenes {
            file: file.to_path_buf(),
            base,
            reference,
            dem,
            use_twin,
            ref_sets,
            dem_sets,
        })
    }

    /// The scene file with `base` overrides followed by `extra`, and those overrides.
    pub fn with(
        &self,
        base: &[String],
        extra: &[String],
    ) -> Result<(Scene, Vec<String>), CostError> {
        let mut s = base.to_vec();
        s.extend(extra.iter().cloned());
        Ok((Scene::load(&self.file, &s)?, s))
    }
}

/// One planned run: its entry, its scene and the engine that runs it.
pub struct Planned {
    pub entry: Entry,
    pub scene: Scene,
    pub which: Which,
}

/// Every run of a study, in the groups that execution treats differently.
pub struct Plan {
    pub scenes: Scenes,
    /// The EDMD probe, then one probe per DEM engine (seconds per time unit / per step).
    pub probes: Vec<Planned>,
    /// EDMD sampling times, ascending: prefixes of one run.
    pub prefixes: Vec<Planned>,
    /// DEM stiffness and timestep runs, TC runs, cost against N (run cheapest first).
    pub runs: Vec<Planned>,
    /// The DEM scene's stiffness and steps per contact.
    pub kn0: f64,
    pub spc0: f64,
    pub notes: Vec<String>,
}

/// Fill an entry's deck fields for a DEM scene (planned or not).
pub fn dem_entry(
    label: String,
    study: Study,
    engine: Engine,
    scene: &Scene,
    sets: Vec<String>,
) -> Entry {
    let mut e = Entry::new(label, study, engine.id(), scene, sets);
    e.kn = Some(scene.dem.kn);
    e.steps_per_contact = Some(scene.dem.steps_per_contact);
    let init = crate::scene::init::initial_state(scene);
    if let Ok(p) = DeckParams::new(scene, &init, true) {
        e.dt = Some(p.dt);
        e.t_c_dem = Some(p.t_c_min);
        e.tc_over_period = p.tc_over_period;
        e.dem_steps = Some(p.total_steps);
    }
    e
}

fn scaled_sets(scene: &Scene, k: usize) -> Vec<String> {
    let mut v = vec![format!("box.width={}", scene.width * k as f64)];
    for s in &scene.species {
        v.push(format!("species.{}.count={}", s.name, s.count * k));
    }
    v
}

/// Overrides of the DEM probes (and of the cost-against-N runs): two blocks, a probe
/// measures speed, not physics.
fn probe_sets(dem: &Scene) -> [String; 3] {
    [
        format!("run.warmup={}", 2.0 * dem.run.interval),
        format!("run.sampling={}", (4.0 * dem.run.interval).max(2.0)),
        "run.blocks=2".to_string(),
    ]
}

/// Plan the cost study of scene file `file` with `sets`.
pub fn plan(file: &Path, sets: &[String], opts: &Options) -> Result<Plan, CostError> {
    let sc = Scenes::load(
        file,
        sets,
        !opts.engines.is_empty(),
        opts.dem_warmup,
        opts.dem_sampling,
    )?;
    let reference = &sc.reference;
    // 1. EDMD probe: seconds per time unit.
    let probe_t = (reference.run.sampling / 100.0).clamp(20.0 * reference.run.interval, 200.0);
    let (ps, pset) = sc.with(&sc.ref_sets, &[format!("run.sampling={probe_t}")])?;
    let mut probes = vec![Planned {
        entry: Entry::new("edmd-probe".into(), Study::Probe, EngineId::Edmd, &ps, pset),
        scene: ps,
        which: Which::Edmd,
    }];
    // 2. DEM probes: seconds per step, at the DEM scene's kn.
    let psets = probe_sets(&sc.dem);
    for &eng in &opts.engines {
        let (s, st) = sc.with(&sc.dem_sets, &psets)?;
        let e = dem_entry(format!("{}-probe", eng.name()), Study::Probe, eng, &s, st);
        probes.push(Planned {
            entry: e,
            scene: s,
            which: Which::Dem(eng),
        });
    }
    // 3. The EDMD reference and its prefixes.
    let samplings = samplings(opts, reference.run.sampling)?;
    let mut prefixes = Vec::new();
    for &t in &samplings {
        let (s, st) = sc.with(&sc.ref_sets, &[format!("run.sampling={t}")])?;
        let e = Entry::new(
            format!("edmd-t{t}"),
            Study::Sampling,
            EngineId::Edmd,
            &s,
            st,
        );
        prefixes.push(Planned {
            entry: e,
            scene: s,
            which: Which::Edmd,
        });
    }
    // 4. DEM stiffness and timestep, TC, cost against N.
    let kn0 = sc.dem.dem.kn;
    let spc0 = sc.dem.dem.steps_per_contact;
    let mut runs = dem_runs(&sc, opts, kn0, spc0)?;
    let mut notes = Vec::new();
    let t_c_dem = probes
        .iter()
        .find(|p| p.entry.method.is_dem())
        .and_then(|p| p.entry.t_c_dem)
        .or_else(|| {
            DeckParams::new(&sc.dem, &crate::scene::init::initial_state(&sc.dem), true)
                .ok()
                .map(|p| p.t_c_min)
        });
    let full = reference.run.sampling;
    let tc_sampling = opts.tc_sampling.unwrap_or((full / 4.0).max(samplings[0]));
    runs.extend(tc_runs(&sc, opts, t_c_dem, tc_sampling, &mut notes));
    runs.extend(size_runs(&sc, opts, &psets)?);
    Ok(Plan {
        scenes: sc,
        probes,
        prefixes,
        runs,
        kn0,
        spc0,
        notes,
    })
}

/// EDMD sampling times: the options' or 500 … the reference's sampling; ascending.
fn samplings(opts: &Options, full: f64) -> Result<Vec<f64>, CostError> {
    let mut samplings = opts.samplings.clone().unwrap_or_else(|| {
        [
            500.0, 1000.0, 2000.0, 5000.0, 10_000.0, 20_000.0, 40_000.0, 80_000.0,
        ]
        .into_iter()
        .filter(|&t| t < full)
        .chain([full])
        .collect()
    });
    samplings.sort_by(f64::total_cmp);
    samplings.dedup();
    samplings.retain(|&t| t > 0.0);
    if samplings.is_empty() {
        return Err(CostError::Plan("no EDMD sampling times".into()));
    }
    Ok(samplings)
}

/// Per DEM engine: kn × 0.1 … 1000 at the base steps per contact, then other steps per
/// contact at the base kn.
fn dem_runs(sc: &Scenes, opts: &Options, kn0: f64, spc0: f64) -> Result<Vec<Planned>, CostError> {
    let mut todo = Vec::new();
    for &eng in &opts.engines {
        let kns = opts.kns.clone().unwrap_or_else(|| {
            [0.1, 1.0, 10.0, 100.0, 1000.0]
                .iter()
                .map(|f| f * kn0)
                .collect()
        });
        let mut add = |kn: f64, spc: f64, study: Study| -> Result<(), CostError> {
            let (s, st) = sc.with(
                &sc.dem_sets,
                &[
                    format!("dem.kn={kn:e}"),
                    format!("dem.steps_per_contact={spc}"),
                ],
            )?;
            let l = format!("{}-kn{kn:e}-s{spc}", eng.name());
            todo.push(Planned {
                entry: dem_entry(l, study, eng, &s, st),
                scene: s,
                which: Which::Dem(eng),
            });
            Ok(())
        };
        for kn in kns {
            add(kn, spc0, Study::Kn)?;
        }
        for &spc in &opts.steps {
            if spc != spc0 {
                add(kn0, spc, Study::Dt)?;
            }
        }
    }
    Ok(todo)
}

/// TC: 0 where the scene allows it, up to the DEM contact time; refused values are noted.
fn tc_runs(
    sc: &Scenes,
    opts: &Options,
    t_c_dem: Option<f64>,
    tc_sampling: f64,
    notes: &mut Vec<String>,
) -> Vec<Planned> {
    let mut tcs = opts.tcs.clone().unwrap_or_else(|| {
        let mut v = vec![0.0, 1e-5, 1e-4, 1e-3];
        v.extend(t_c_dem);
        v
    });
    tcs.sort_by(f64::total_cmp);
    tcs.dedup();
    let mut todo = Vec::new();
    for tc in tcs {
        let extra = [
            format!("collapse.tc={tc:e}"),
            format!("run.sampling={tc_sampling}"),
        ];
        match sc.with(&sc.ref_sets, &extra) {
            Ok((s, st)) => {
                let l = if tc == 0.0 {
                    "edmd-tc0".into()
                } else {
                    format!("edmd-tc{tc:e}")
                };
                todo.push(Planned {
                    entry: Entry::new(l, Study::Tc, EngineId::Edmd, &s, st),
                    scene: s,
                    which: Which::Edmd,
                });
            }
            Err(err) => notes.push(format!(
                "collapse.tc = {tc:e} is refused by the scene: {err}"
            )),
        }
    }
    todo
}

/// Cost against N: short runs of wider copies (cost per time unit, not physics).
fn size_runs(sc: &Scenes, opts: &Options, psets: &[String]) -> Result<Vec<Planned>, CostError> {
    let reference = &sc.reference;
    let mut todo = Vec::new();
    for &k in &opts.sizes {
        let mut es = scaled_sets(reference, k);
        es.push(format!("run.warmup={}", reference.run.warmup.min(50.0)));
        es.push("run.sampling=50".into());
        let (s, st) = sc.with(&sc.ref_sets, &es)?;
        let e = Entry::new(
            format!("edmd-n{}", s.n_total()),
            Study::Size,
            EngineId::Edmd,
            &s,
            st,
        );
        todo.push(Planned {
            entry: e,
            scene: s,
            which: Which::Edmd,
        });
        for &eng in &opts.engines {
            let mut ds = scaled_sets(&sc.dem, k);
            ds.extend(psets.iter().cloned());
            let (s, st) = sc.with(&sc.dem_sets, &ds)?;
            let l = format!("{}-n{}", eng.name(), s.n_total());
            todo.push(Planned {
                entry: dem_entry(l, Study::Size, eng, &s, st),
                scene: s,
                which: Which::Dem(eng),
            });
        }
    }
    Ok(todo)
}
