//! Trace the shear of one created packing (N = 16, P0 = 1e-6, seed 11, index K) under one
//! boundary condition: every relaxed step (strain, P, τ, A, δ, N_c, rattlers, N_c − 2N′, the
//! relaxation's reason and residuals) and every event, for diagnosing relaxer failures.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example boundary_trace -- K BOUNDARY [CHANGES] [quiet]
//! ```
//! (`quiet`: only steps that did not converge, and the events).
use jamkit_core::Packing;
use jamkit_core::Real;
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::shear::{find_changes, ChangeEvent, ShearObserver, ShearParams, StepRecord};
use jamkit_sim::{Boundary, SimError};

struct Log {
    n: usize,
    quiet: bool,
}
impl ShearObserver for Log {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let st = &s.state;
        let o = &s.relaxation.outcome;
        if !self.quiet || !o.converged() {
            println!(
            "k={} {:?} g={:.9e} P={:.6e} tau={:.3e} A={:.9} d={:.6e} Nc={} Nr={} ex={} mk={} bk={} {:?} res=({:.2e},{:.2e},{:.2e}) tol={:.2e} it={} fire={}",
            s.search, s.phase, st.gamma, st.pressure, st.tau, st.area, st.delta, st.contacts, st.rattlers,
            st.contacts as i64 - 2 * (self.n as i64 - st.rattlers as i64), s.made, s.broken, o.reason,
            o.residuals.force, o.residuals.pressure, o.residuals.tau, o.tolerance, o.iterations, s.relaxation.fire_fallback
        );
        }
        Ok(())
    }
    fn event(&mut self, e: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        println!(
            "EVENT {} {:?} rigid={} made={:?} broken={:?} after Nc={} P={:.3e}",
            e.index,
            e.change.kind,
            e.rigid,
            e.change.made,
            e.change.broken,
            e.after.contacts,
            e.after.pressure
        );
        Ok(())
    }
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let k: u64 = a[0].parse().unwrap();
    let b: Boundary = a[1].parse().unwrap();
    let changes: usize = a.get(2).map_or(25, |s| s.parse().unwrap());
    let quiet = a.get(3).is_some();
    let (n, p0): (usize, Real) = (16, 1e-6);
    let p = create(&CreateParams::new(n, p0, 11, k)).unwrap().packing;
    let params = ShearParams {
        changes,
        boundary: b,
        ..Default::default()
    };
    let run = find_changes(&p, &params, &mut Log { n, quiet }).unwrap();
    println!(
        "STOP {:?} events {} relax {}",
        run.stop,
        run.events.len(),
        run.relaxations
    );
}
