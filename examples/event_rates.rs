//! Per-disk event rates of a scene, as the event-rate stall bound measures them:
//! (events − samples) / (N · Δt) over windows of K polls (2^20 events each), printed
//! with its product with collapse.tc. Usage: event_rates SCENE MAX_EVENTS [--set K=V]…
use nutcracker::engine::{self, init};
use nutcracker::scene::Scene;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = std::path::Path::new(&a[1]);
    let max_events: f64 = a[2].parse().unwrap();
    let sets: Vec<String> = a[3..].to_vec();
    let s = Scene::load(path, &sets).unwrap();
    let f0 = init::initial_state(&s);
    let n = f0.len() as f64;
    let mut sim = engine::build(&s, &f0, Default::default()).unwrap();
    let t_end = s.run.warmup + s.run.sampling;
    let mut pts = vec![(sim.time(), 0u64)];
    let wall = std::time::Instant::now();
    loop {
        let r = sim.run_events(1 << 20);
        let st = sim.stats();
        let e = st.events.total() - st.events.sample;
        pts.push((sim.time(), e));
        if let Err(err) = r {
            println!("error: {err}");
            break;
        }
        if sim.time() >= t_end || e as f64 >= max_events || e == pts[pts.len() - 2].1 {
            break;
        }
    }
    let (t, e) = *pts.last().unwrap();
    println!(
        "{}: N = {n}, tc = {:e}, to t = {t:.4}, {e} events, mean {:.3e} per disk per unit, {:.1} s",
        s.name,
        s.tc,
        e as f64 / n / t,
        wall.elapsed().as_secs_f64()
    );
    for k in [1usize, 4, 8, 16] {
        let mut best = (0.0f64, 0.0);
        for w in pts.windows(k + 1) {
            let (t0, e0) = w[0];
            let (t1, e1) = w[k];
            let r = (e1 - e0) as f64 / n / (t1 - t0);
            if r > best.0 {
                best = (r, t1);
            }
        }
        println!(
            "  K = {k:2}: max {:.3e} per disk per unit (x tc = {:.3e}) at t = {:.4}",
            best.0,
            best.0 * s.tc,
            best.1
        );
    }
    if std::env::var_os("RATES_TRACE").is_some() {
        for w in pts.windows(2) {
            let r = (w[1].1 - w[0].1) as f64 / n / (w[1].0 - w[0].0);
            println!("  t = {:.4}: {:.3e}", w[1].0, r);
        }
    }
}
