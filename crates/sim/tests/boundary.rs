//! Shear under the four boundary conditions: the relaxer holds its stresses, and the
//! finite-difference shear modulus at small strain matches the linear-response modulus of
//! that boundary condition (the Schur complement over the free box directions).

// the post-change packings' observer (`Tally`); the comparison helpers are not used here
#[allow(dead_code)]
mod common;
use jamkit_core::{Packing, Real};
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::response::{linear_response, ResponseParams};
use jamkit_sim::shear::{
    find_changes, ChangeEvent, ShearObserver, ShearParams, ShearPath, StepRecord, StopReason,
    StrainUnits,
};
use jamkit_sim::{Boundary, SimError};
use std::path::Path;

/// Central-difference slope of σxy at ±γ from the relaxed start, and the LR modulus, for each
/// boundary; also checks the held stresses at every relaxed state.
fn fd_vs_lr(n: usize, p0: Real, seed: u64, gamma: Real, rel_tol: Real) {
    let made = create(&CreateParams::new(n, p0, seed, 0)).unwrap().packing;
    let mut report = Vec::new();
    for &b in Boundary::ALL {
        let mut params = ShearParams {
            boundary: b,
            ..Default::default()
        };
        params.schedule.units = StrainUnits::Gamma;
        let mut path = ShearPath::new(&made, &params);
        let start = path.relax_at(&made, 0.0).unwrap();
        assert!(start.relaxation.outcome.converged(), "{b}: start");
        let lr = linear_response(
            &start.packing,
            &jamkit_core::Harmonic::default(),
            &ResponseParams::default(),
        )
        .unwrap();
        let g_lr = lr.shear_modulus(b);
        let up = path.relax_at(&start.packing, gamma).unwrap();
        let down = path.relax_at(&start.packing, -gamma).unwrap();
        let tau0 = path.tau0().unwrap();
        for s in [&start, &up, &down] {
            let o = &s.relaxation.outcome;
            assert!(o.converged(), "{b}: {o:?}");
            assert_eq!(
                s.analysis.network, start.analysis.network,
                "{b}: network changed"
            );
            let tol = o.tolerance;
            let sum = &s.summary;
            if b.free_area() {
                assert!(
                    (sum.pressure - p0).abs() <= tol * p0,
                    "{b}: P = {}",
                    sum.pressure
                );
            } else {
                assert!((sum.area - made.cell.area()).abs() < 1e-12 * sum.area);
            }
            if b.free_aspect() {
                assert!((sum.tau - tau0).abs() <= tol * p0, "{b}: τ = {}", sum.tau);
            } else {
                assert!((sum.delta - made.cell.delta()).abs() < 1e-12);
            }
        }
        let g_fd = (up.summary.stress[1] - down.summary.stress[1]) / (2.0 * gamma);
        report.push(format!("{b}: FD {g_fd:.9e} LR {g_lr:.9e}"));
        assert!(
            (g_fd - g_lr).abs() < rel_tol * g_lr.abs(),
            "N = {n}, {b}: FD {g_fd:e} vs LR {g_lr:e}\n{}",
            report.join("\n")
        );
    }
    // the free directions soften the response: G_area ≥ G_P, G_τ ≥ G_{P,τ}
    eprintln!("{}", report.join("\n"));
}

#[test]
fn fd_modulus_matches_linear_response_n64() {
    fd_vs_lr(64, 1e-2, 5, 1e-7, 3e-3);
}

/// N = 256 (about 20 s in the ci profile on one core):
/// `cargo test --profile ci -p jamkit-sim --test boundary -- --ignored`.
#[test]
#[ignore]
fn fd_modulus_matches_linear_response_n256() {
    fd_vs_lr(256, 1e-2, 6, 1e-7, 3e-3);
}

/// Checks every relaxed step of a run against its boundary's invariants: converged (or an
/// unjammed state without contacts), P = P₀ with a free area, τ = τ₀ with a free aspect, area
/// and aspect fixed otherwise, each to the step's tolerance; and the rigidity flag of every
/// event against the count.
struct Invariants {
    boundary: Boundary,
    p0: Real,
    /// (A, δ, τ) of the start.
    start: Option<(Real, Real, Real)>,
    steps: usize,
    problems: Vec<String>,
}

impl ShearObserver for Invariants {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let st = &s.state;
        let (a0, d0, tau0) = *self.start.get_or_insert((st.area, st.delta, st.tau));
        let o = &s.relaxation.outcome;
        let b = self.boundary;
        let at = format!("search {} {:?} γ = {:e}", s.search, s.phase, st.gamma);
        if !o.converged() {
            if o.reason != jamkit_sim::Termination::NoContacts {
                self.problems.push(format!("{at}: {:?}", o.reason));
            }
            return Ok(());
        }
        self.steps += 1;
        let tol = o.tolerance * self.p0;
        if b.free_area() {
            if (st.pressure - self.p0).abs() > tol {
                self.problems.push(format!("{at}: P = {:e}", st.pressure));
            }
        } else if (st.area - a0).abs() > 1e-12 * a0 {
            self.problems.push(format!("{at}: A = {}", st.area));
        }
        if b.free_aspect() {
            if (st.tau - tau0).abs() > tol {
                self.problems
                    .push(format!("{at}: τ − τ₀ = {:e} > {tol:e}", st.tau - tau0));
            }
        } else if (st.delta - d0).abs() > 1e-12 {
            self.problems.push(format!("{at}: δ = {}", st.delta));
        }
        Ok(())
    }
    fn event(&mut self, e: &ChangeEvent, after: &Packing) -> Result<(), SimError> {
        let nr = after.n() - e.after.rattlers;
        let count = nr > 0 && e.after.contacts >= self.boundary.min_rigid_contacts(nr);
        if e.rigid != count {
            self.problems.push(format!(
                "event {}: rigid = {} with N_c = {}, N' = {nr}",
                e.index, e.rigid, e.after.contacts
            ));
        }
        Ok(())
    }
}

/// Shear a stored packing through `changes` changes under `boundary`, checking the
/// invariants of every step; returns the run's stop and its number of events.
fn shear_checked(file: &str, boundary: Boundary, changes: usize) -> (StopReason, usize, usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/boundary")
        .join(file);
    let p = jamkit_io::read_jamkit(&path).unwrap().packing;
    let params = ShearParams {
        changes,
        boundary,
        ..Default::default()
    };
    let mut inv = Invariants {
        boundary,
        p0: p.p0,
        start: None,
        steps: 0,
        problems: Vec::new(),
    };
    let run = find_changes(&p, &params, &mut inv).unwrap();
    assert!(
        inv.problems.is_empty(),
        "{file} {boundary}: {}",
        inv.problems.join("\n")
    );
    (run.stop, run.events.len(), inv.steps)
}

/// Member 1 of the boundary study used to stop not converged at fixed pressure after two
/// changes (a floppy state collapsed to P ≈ 0 and the box root search failed); now the box
/// re-compacts and the run goes through all 25 changes at P = P₀.
#[test]
fn fixed_pressure_recompacts_a_floppy_state() {
    let (stop, events, steps) =
        shear_checked("N16-P1e-6-s11-00001.jamkit", Boundary::FixedPressure, 25);
    assert_eq!(stop, StopReason::Completed, "{events} events");
    assert_eq!(events, 25);
    assert!(steps > 100, "{steps}");
}

/// Member 2 used to stop not converged at fixed shear stress after its first change (a state
/// with 2N' − 1 contacts, no root of τ = τ₀ nearby); now every step holds τ = τ₀ and the
/// run ends on a state that has lost rigidity — never on a relaxation that did not converge.
#[test]
fn fixed_shear_stress_never_ends_unconverged() {
    let (stop, events, _) =
        shear_checked("N16-P1e-6-s11-00002.jamkit", Boundary::FixedShearStress, 25);
    assert!(
        matches!(
            stop,
            StopReason::Completed | StopReason::LostRigidity | StopReason::NoNearbyMinimum
        ),
        "{stop:?} after {events} events"
    );
    assert!(events >= 1);
}

/// Member 97 used to stop not converged with both box coordinates free in its 13th search: a
/// bisection probe's fixed-box pre-relaxation (at the previous state's box) ended on a
/// force-balanced state that the count rule called all rattlers, still "loaded", and the
/// shear path returned that half-relaxed packing without running the free-box relaxer. Now
/// the free-box relaxer finishes it (robust path) and the run gets past that search with every
/// step at P = P₀, τ = τ₀.
#[test]
fn both_free_finishes_a_failed_fixed_box_start() {
    let (stop, events, steps) = shear_checked(
        "N16-P1e-6-s11-00097.jamkit",
        Boundary::FixedPressureAndShearStress,
        25,
    );
    assert!(
        matches!(
            stop,
            StopReason::Completed | StopReason::LostRigidity | StopReason::NoNearbyMinimum
        ),
        "{stop:?} after {events} events"
    );
    assert!(events >= 13, "{events} events");
    assert!(steps > 100, "{steps}");
}

/// The event search reports the post-change modulus from the linear response of the state
/// just after each change (no probe): under every boundary it is the slope dσxy/dγ of the
/// relaxed path from that state, here a Richardson-extrapolated forward difference of two
/// probes (x·(1 + h), x·(1 + 2h), h = 1e-5) relaxed from the stored post-change packing. Under
/// a free aspect the box's η ≠ 0 after a change, so this also checks the factor dε_xy/dγ.
#[test]
fn event_search_modulus_after_a_change_is_the_relaxed_slope() {
    let made = create(&CreateParams::new(32, 1e-3, 4, 0)).unwrap().packing;
    let mut report = Vec::new();
    for &b in Boundary::ALL {
        let params = ShearParams {
            changes: 3,
            boundary: b,
            search: jamkit_sim::shear::SearchMode::Event,
            ..Default::default()
        };
        let mut afters = common::event_compare::Tally::default();
        let run = find_changes(&made, &params, &mut afters).unwrap();
        assert!(!run.events.is_empty(), "{b}: no change");
        let mut path = ShearPath::new(&made, &params);
        path.relax_at(&made, 0.0).unwrap();
        for (e, after) in run.events.iter().zip(&afters.after) {
            if !e.rigid {
                continue;
            }
            let g = e
                .modulus_after
                .unwrap_or_else(|| panic!("{b} change {}: no modulus", e.index));
            let x = e.x_after;
            let here = path.relax_at(after, x).unwrap();
            let slope = |f: Real, path: &mut ShearPath| {
                let s = path.relax_at(after, x * (1.0 + f)).unwrap();
                assert!(s.relaxation.outcome.converged());
                assert_eq!(s.analysis.network, here.analysis.network, "{b}: a change");
                (s.summary.stress[1] - here.summary.stress[1])
                    / (s.summary.gamma - here.summary.gamma)
            };
            let (s1, s2) = (slope(1e-5, &mut path), slope(2e-5, &mut path));
            let fd = 2.0 * s1 - s2;
            let eta = 0.5 * (after.cell.lxx() / after.cell.lyy()).ln()
                - 0.5 * (made.cell.lxx() / made.cell.lyy()).ln();
            report.push(format!(
                "{b} change {}: LR {g:.9e} FD {fd:.9e} (forward {s1:.9e}), η {eta:.2e}",
                e.index
            ));
            assert!((g - fd).abs() < 1e-4 * g.abs(), "{}", report.join("\n"));
        }
    }
    eprintln!("{}", report.join("\n"));
}
