use jamkit_sim::create::{create, CreateParams};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args[1].parse().unwrap();
    let p0: f64 = args[2].parse().unwrap();
    let count: u64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1);
    for k in 0..count {
        let t = std::time::Instant::now();
        let c = create(&CreateParams::new(n, p0, 1, k)).unwrap();
        println!(
            "{k}: {:?} it1={} it2={} res={:?} tol={:.2e} builds={} phi={:.4} t={:.3}s",
            c.relax.reason,
            c.resolve.iterations,
            c.relax.iterations,
            c.relax.residuals,
            c.relax.tolerance,
            c.relax.neighbor_builds,
            c.packing.phi(),
            t.elapsed().as_secs_f64()
        );
    }
}
