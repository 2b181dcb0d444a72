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
//! pressure of the states that lost rigidity. Every relaxed step is checked against the
//! boundary's invariants (P = P₀ with a free area, τ = τ₀ with a free aspect, area and aspect
//! fixed otherwise, each to the step's tolerance; converged steps only) and every rigid
//! post-change state against the rigidity count; violations are counted and printed.

use jamkit_core::Packing;
use jamkit_core::Real;
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::shear::{find_changes, ChangeEvent, ShearObserver, ShearParams, StepRecord};
use jamkit_sim::{Boundary, SimError};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Checks the invariants of every step and event (module docs).
struct Invariants {
    boundary: Boundary,
    p0: Real,
    n: usize,
    /// (A, δ, τ) of the start.
    start: Option<(Real, Real, Real)>,
    steps: usize,
    violations: Vec<String>,
}

impl ShearObserver for Invariants {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let st = &s.state;
        let (a0, d0, tau0) = *self.start.get_or_insert((st.area, st.delta, st.tau));
        let o = &s.relaxation.outcome;
        if !o.converged() {
            return Ok(());
        }
        self.steps += 1;
        let tol = o.tolerance * self.p0;
        let b = self.boundary;
        let mut bad = Vec::new();
        if b.free_area() && (st.pressure - self.p0).abs() > tol {
            bad.push(format!("P = {:e}", st.pressure));
        }
        if !b.free_area() && b != Boundary::FixedShearStress && (st.area - a0).abs() > 1e-12 * a0 {
            bad.push(format!("A = {}", st.area));
        }
        if b.free_aspect() && (st.tau - tau0).abs() > tol {
            bad.push(format!("τ − τ0 = {:e} (tol {tol:e})", st.tau - tau0));
        }
        if !b.free_aspect() && b != Boundary::FixedPressure && (st.delta - d0).abs() > 1e-12 {
            bad.push(format!("δ = {}", st.delta));
        }
        if b == Boundary::FixedShearStress && (st.area - a0).abs() > 1e-12 * a0 {
            bad.push(format!("A = {}", st.area));
        }
        if b == Boundary::FixedPressure && (st.delta - d0).abs() > 1e-12 {
            bad.push(format!("δ = {}", st.delta));
        }
        if !bad.is_empty() {
            self.violations.push(format!(
                "{b} search {} {:?} γ = {:e}: {}",
                s.search,
                s.phase,
                st.gamma,
                bad.join(", ")
            ));
        }
        Ok(())
    }
    fn event(&mut self, e: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        let nr = self.n - e.after.rattlers;
        let count = e.after.contacts >= self.boundary.min_rigid_contacts(nr) && nr > 0;
        if e.rigid != count {
            self.violations.push(format!(
                "{} event {}: rigid = {} but N_c = {}, N' = {nr}",
                self.boundary, e.index, e.rigid, e.after.contacts
            ));
        }
        Ok(())
    }
}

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
                let mut inv = Invariants {
                    boundary: b,
                    p0,
                    n,
                    start: None,
                    steps: 0,
                    violations: Vec::new(),
                };
                let run = find_changes(p, &params, &mut inv).unwrap();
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
                (run.stop.as_str(), run.events.len(), min, lost, inv)
            })
            .collect();
        let mut stops: BTreeMap<&str, usize> = BTreeMap::new();
        let mut mins: BTreeMap<i64, usize> = BTreeMap::new();
        let mut lost: BTreeMap<i64, usize> = BTreeMap::new();
        let mut lost_p = Vec::new();
        let mut events = 0;
        let mut checked = 0;
        let mut violations = Vec::new();
        for (k, (stop, ne, m, l, inv)) in runs.iter().enumerate() {
            checked += inv.steps;
            violations.extend(inv.violations.iter().map(|v| format!("packing {k}: {v}")));
            if *stop == "not_converged" || *stop == "no_nearby_minimum" {
                println!("  packing {k}: {stop} after {ne} changes");
            }
            if let Some((x, p, nc)) = l {
                if *p > 1e-3 * p0 {
                    println!("  packing {k}: lost rigidity with N_c = {nc}, N_c − 2N' = {x} at P = {p:e}");
                }
            }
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
        println!(
            "  invariants checked on {checked} converged steps: {} violations",
            violations.len()
        );
        for v in violations.iter().take(20) {
            println!("    {v}");
        }
    }
}
