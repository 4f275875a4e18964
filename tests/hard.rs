//! Hard scenes (issue 18): each file in `tests/scenes/hard/` states its event budget in
//! a header line `# budget: events <= N` (and, for beds that settle, `# budget: rest_by
//! <= T`: every disk asleep by then). The run must finish within the budget, with the
//! strict checker passing every 10⁵ events (no overlap beyond 10⁻⁹ σ) and no overlap at
//! the end. `collapse.toml` has no budget: it must stall (tests/cli.rs). Scenes marked
//! `# unsolved:` do not finish yet and are kept to measure (reference/robustness.md);
//! `settle.toml`, one of them, must instead end with the event-rate bound's error within
//! its budget.

use nutcracker::engine::{self, init, SimOptions};
use nutcracker::scene::Scene;
use std::path::Path;

fn header(text: &str, key: &str) -> Option<f64> {
    let want = format!("# budget: {key} <= ");
    text.lines()
        .find_map(|l| l.strip_prefix(&want))
        .map(|v| v.trim().parse().expect("a number after the budget"))
}

/// A hard scene's text, its event budget, the scene and its simulation under the strict
/// checker every 10⁵ events.
fn load_hard(name: &str) -> (String, u64, Scene, Box<dyn engine::Simulation>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/scenes/hard")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let budget = header(&text, "events").expect("an event budget") as u64;
    let s = Scene::load(&path, &[]).unwrap();
    let f0 = init::initial_state(&s);
    let opts = SimOptions {
        check_every: 100_000,
        strict: true,
        ..SimOptions::default()
    };
    let sim = engine::build(&s, &f0, opts).unwrap();
    (text, budget, s, sim)
}

fn run_hard(name: &str) {
    let (text, budget, s, mut sim) = load_hard(name);
    let rest_by = header(&text, "rest_by");
    let t_end = s.run.warmup + s.run.sampling;
    let wall = std::time::Instant::now();
    sim.run_until(t_end, &mut |_| {})
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let overlap = sim.check().unwrap_or_else(|e| panic!("{name}: {e}"));
    let st = sim.stats();
    let events = st.events.total();
    println!(
        "{name}: t = {t_end}, {events} events (budget {budget}), {:.3e} per time unit, \
         max overlap {:.1e}, rest {:?}, {:.2} s",
        events as f64 / t_end,
        st.max_overlap.max(overlap),
        st.resting,
        wall.elapsed().as_secs_f64()
    );
    assert_eq!(sim.time(), t_end, "{name}: did not finish");
    assert!(
        events <= budget,
        "{name}: {events} events > budget {budget}"
    );
    assert!(st.max_overlap.max(overlap) <= 1e-9, "{name}: overlap");
    if let Some(t) = rest_by {
        let r = st.resting.expect("a bed on a static floor tracks rest");
        let at = r.first_all_rest_time.unwrap_or_else(|| {
            panic!(
                "{name}: not at rest by t = {t_end} ({} of {} asleep)",
                r.count,
                s.n_total()
            )
        });
        assert!(at <= t, "{name}: at rest at {at} > {t}");
        let (k, _) = sim.energy();
        assert_eq!(k, 0.0, "{name}: at rest with kinetic energy {k}");
    }
}

#[test]
fn every_hard_scene_has_a_budget_or_a_test() {
    for e in
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/hard")).unwrap()
    {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            header(&text, "events").is_some()
                || name == "collapse.toml"
                || text.lines().any(|l| l.starts_with("# unsolved: ")),
            "{name} states no event budget"
        );
    }
}

/// `settle.toml` does not come to rest: from t ≈ 6 the jammed bed rattles TC-elastically
/// at 10⁸–10⁹ events per time unit and would run for hours. The event-rate bound must
/// end it with one line naming the rate, the bound, the key to raise and the likely
/// cause, within the event budget, with no overlap under the strict checker. The run is
/// `run_events(budget + 1)`, not `run_until(60)`: should the bound not fire, the budget
/// still ends the test.
#[test]
fn hard_settle_ends_with_the_event_rate_bound() {
    let (_, budget, s, mut sim) = load_hard("settle.toml");
    let wall = std::time::Instant::now();
    let err = match sim.run_events(budget + 1) {
        Ok(()) => panic!(
            "settle: not ended by the event-rate bound within {budget} events (t = {})",
            sim.time()
        ),
        Err(e) => e.to_string(),
    };
    let overlap = sim.check().unwrap_or_else(|e| panic!("settle: {e}"));
    let st = sim.stats();
    let events = st.events.total();
    println!(
        "settle: ended at t = {:.4} after {events} events (budget {budget}), max overlap \
         {:.1e}, {:.2} s: {err}",
        sim.time(),
        st.max_overlap.max(overlap),
        wall.elapsed().as_secs_f64()
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    for want in [
        "events per disk per time unit at t = ",
        "collapse.max_events_per_tc / collapse.tc = 1e1 / 1e-4 = 1.00e5",
        "jammed or settled bed",
        "raise collapse.max_events_per_tc",
    ] {
        assert!(err.contains(want), "no {want:?} in {err}");
    }
    assert!(
        events <= budget,
        "settle: {events} events > budget {budget}"
    );
    assert!(st.max_overlap.max(overlap) <= 1e-9, "settle: overlap");
    assert!(sim.time() < s.run.warmup + s.run.sampling);
}

#[test]
fn hard_dense_vibrated() {
    run_hard("dense-vibrated.toml");
}
#[test]
fn hard_size_ratio() {
    run_hard("size-ratio.toml");
}
#[test]
fn hard_mass_ratio() {
    run_hard("mass-ratio.toml");
}
#[test]
fn hard_resting_monolayer() {
    run_hard("resting-monolayer.toml");
}
#[test]
fn hard_tiny_gravity() {
    run_hard("tiny-gravity.toml");
}
#[test]
fn hard_resting_monolayer_long() {
    run_hard("resting-monolayer-long.toml");
}
