use nutcracker::engine::{self, SimOptions};
use nutcracker::scene::Scene;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sets: Vec<String> = args[2..].to_vec();
    let scene = Scene::load(std::path::Path::new(&args[1]), &sets).unwrap();
    let mut zs = vec![0.0; scene.species.len()];
    let mut ns = vec![0usize; scene.species.len()];
    let mut on = |f: &nutcracker::observe::Frame| {
        for i in 0..f.len() {
            zs[f.species[i] as usize] += f.z[i];
            ns[f.species[i] as usize] += 1;
        }
    };
    let out = engine::run_scene(
        &scene,
        SimOptions {
            check_every: std::env::var("CHECK")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            strict: std::env::var("CHECK").is_ok(),
            ..Default::default()
        },
        &mut on,
        &mut |_| {},
    )
    .unwrap();
    println!("{}", out.variant);
    println!("{:?}", out.stats);
    println!(
        "wall {:.3}s  coll/s {:.3e}  events/s {:.3e} bytes/disk {}",
        out.wall_seconds,
        out.stats.collisions as f64 / out.wall_seconds,
        out.stats.events.total() as f64 / out.wall_seconds,
        out.bytes / scene.n_total()
    );
    for k in 0..zs.len() {
        println!("Z_{} = {:.4}", k, zs[k] / ns[k] as f64);
    }
}
