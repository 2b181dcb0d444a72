use jamkit_core::{Cell, Packing, Real};
use jamkit_sim::shear::*;
use jamkit_sim::SimError;
use std::path::Path;
include!("/tmp/dbg/reader.rs");
struct Print;
impl ShearObserver for Print {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let o = s.relaxation.outcome;
        println!("{} {:>8} da={:.10e} sxy={:.6e} P={:.6e} Nc={} R={} +{} -{} | {:?} it={} cg={} fire={} res={:.1e} tol={:.1e}",
          s.search, s.phase.as_str(), s.state.dalpha, s.state.stress[1], s.state.pressure, s.state.contacts, s.state.rattlers, s.made, s.broken,
          o.reason, o.iterations, s.relaxation.cg_iterations, s.relaxation.fire_fallback, o.residuals.force, o.tolerance);
        Ok(())
    }
    fn event(&mut self, e: &ChangeEvent, p: &Packing) -> Result<(), SimError> {
        println!(
            "EVENT {} {:?} {:?} {:?} joined {:?} became {:?}",
            e.index,
            e.change.kind,
            e.change.made,
            e.change.broken,
            e.change.joined,
            e.change.became_rattlers
        );
        let mut nl = jamkit_core::NeighborList::new(0.3);
        nl.build(p).unwrap();
        for q in nl.pairs() {
            let s = [
                p.frac[q.i as usize][0] - p.frac[q.j as usize][0] + q.shift[0],
                p.frac[q.i as usize][1] - p.frac[q.j as usize][1] + q.shift[1],
            ];
            let r = p.cell.to_cart(s);
            let ov = q.d - r[0].hypot(r[1]);
            if ov.abs() < 1e-3 {
                println!("  pair {}-{} overlap {:e}", q.i, q.j, ov);
            }
        }
        Ok(())
    }
}
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let p = read_reference_packing(Path::new(&a[1]));
    let mut params = ShearParams {
        changes: a[2].parse().unwrap(),
        ..Default::default()
    };
    if a.len() > 3 {
        params.schedule.probe_start = ProbeStart::LastRelaxed;
    }
    let r = find_changes(&p, &params, &mut Print).unwrap();
    println!("{:?} g0={} fit={:?}", r.stop, r.g0, r.fit);
}
