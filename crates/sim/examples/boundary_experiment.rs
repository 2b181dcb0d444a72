//! The paper's open question on boundary conditions (issue 11, part 2): packings sheared
//! through many contact changes at fixed area, fixed pressure and fixed shear stress; the
//! minimal contact number N_c − 2N' reached by rigid states, per boundary condition.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example boundary_experiment -- [COUNT] [CHANGES] [N] [P0]
//! ```
//! (defaults 100 packings, 25 changes, N = 16, P0 = 1e-6; seeds (11, N, P0, k) as in a study
//! with seed 11). Prints, per boundary, how the searches ended, the distribution over packings
//! of min(N_c − 2N') over the start and the rigid post-change states, and the N_c − 2N' and
//! pressure of the states that lost rigidity.

use jamkit_core::Real;
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::shear::{find_changes, NoObserver, ShearParams};
use jamkit_sim::Boundary;
use rayon::prelude::*;
use std::collections::BTreeMap;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let count: u64 = args.first().map_or(100, |s| s.parse().expect("COUNT"));
    let changes: usize = args.get(1).map_or(25, |s| s.parse().expect("CHANGES"));
    let n: usize = args.get(2).map_or(16, |s| s.parse().expect("N"));
    let p0: Real = args.get(3).map_or(1e-6, |s| s.parse().expect("P0"));
    let packings: Vec<_> = (0..count)
        .into_par_iter()
        .map(|k| create(&CreateParams::new(n, p0, 11, k)).unwrap().packing)
        .collect();
    println!("N = {n}, P0 = {p0:e}, {count} packings, {changes} changes");
    for b in [
        Boundary::FixedArea,
        Boundary::FixedPressure,
        Boundary::FixedShearStress,
    ] {
        let t = std::time::Instant::now();
        let runs: Vec<_> = packings
            .par_iter()
            .map(|p| {
                let params = ShearParams {
                    changes,
                    boundary: b,
                    ..Default::default()
                };
                let run = find_changes(p, &params, &mut NoObserver).unwrap();
                let ex = |s: &jamkit_sim::shear::StateSummary| {
                    s.contacts as i64 - 2 * (n as i64 - s.rattlers as i64)
                };
                let mut min = ex(&run.start);
                let mut lost = None;
                for e in &run.events {
                    if e.rigid {
                        min = min.min(ex(&e.after));
                    } else {
                        lost = Some((ex(&e.after), e.after.pressure, e.after.contacts));
                    }
                }
                (run.stop.as_str(), run.events.len(), min, lost)
            })
            .collect();
        let mut stops: BTreeMap<&str, usize> = BTreeMap::new();
        let mut mins: BTreeMap<i64, usize> = BTreeMap::new();
        let mut lost: BTreeMap<i64, usize> = BTreeMap::new();
        let mut lost_p = Vec::new();
        let mut events = 0;
        for (stop, ne, m, l) in &runs {
            *stops.entry(stop).or_default() += 1;
            *mins.entry(*m).or_default() += 1;
            events += ne;
            if let Some((x, p, _)) = l {
                *lost.entry(*x).or_default() += 1;
                lost_p.push(*p);
            }
        }
        let lost_p_max = lost_p.iter().cloned().fold(0.0, Real::max);
        println!(
            "{b}: {events} events in {:.1} s; stops {stops:?}\n  min(N_c − 2N') of rigid states: {mins:?}\n  \
             N_c − 2N' after the change that lost rigidity: {lost:?} (largest P there {lost_p_max:.3e})",
            t.elapsed().as_secs_f64()
        );
    }
}
