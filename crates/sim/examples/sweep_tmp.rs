use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::shear::*;
use jamkit_sim::SimError;
struct Count {
    steps: usize,
    fire: usize,
    notconv: usize,
    maxit: usize,
}
impl ShearObserver for Count {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        self.steps += 1;
        if s.relaxation.fire_fallback {
            self.fire += 1;
        }
        if !s.relaxation.outcome.converged() {
            self.notconv += 1;
        }
        self.maxit = self.maxit.max(s.relaxation.outcome.iterations);
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &jamkit_core::Packing) -> Result<(), SimError> {
        Ok(())
    }
}
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a[1].parse().unwrap();
    let p0: f64 = a[2].parse().unwrap();
    let k: usize = a[3].parse().unwrap();
    for index in 0..a[4].parse().unwrap() {
        let made = create(&CreateParams::new(n, p0, 7, index)).unwrap();
        let params = ShearParams {
            changes: k,
            ..Default::default()
        };
        let mut c = Count {
            steps: 0,
            fire: 0,
            notconv: 0,
            maxit: 0,
        };
        let t = std::time::Instant::now();
        let r = find_changes(&made.packing, &params, &mut c).unwrap();
        let kinds: Vec<&str> = r.events.iter().map(|e| e.change.kind.as_str()).collect();
        println!("N={n} P={p0:e} #{index}: {:.3}s {} events {:?} steps {} fire {} notconv {} maxit {} g0 {:.4e} Q {:?} | {}", t.elapsed().as_secs_f64(), r.events.len(), r.stop, c.steps, c.fire, c.notconv, c.maxit, r.g0, r.fit.map(|f| f.q), kinds.join(","));
    }
}
