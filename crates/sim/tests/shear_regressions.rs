//! Contact-change searches that once ended badly, on the packings that showed it
//! (tests/data, see its README for how each was made).

use jamkit_core::Packing;
use jamkit_sim::shear::{
    find_changes, ChangeEvent, ChangeKind, ChangeRun, SearchMode, ShearObserver, ShearParams,
    StepRecord, StopReason,
};
use jamkit_sim::{Boundary, SimError, Termination};
use std::path::Path;

fn data(name: &str) -> Packing {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data")
        .join(name);
    jamkit_io::read_jamkit(&path).unwrap().packing
}

/// A reference-code packing (tests/data/regressions, see its README).
fn reference(name: &str) -> Packing {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/regressions")
        .join(name);
    jamkit_io::read_reference(&path).unwrap().packing
}

/// Three changes of `p` under `search` and `boundary`; the run and what the observer saw.
fn three_changes(p: &Packing, search: SearchMode, boundary: Boundary) -> (ChangeRun, Watch) {
    let params = ShearParams {
        changes: 3,
        search,
        boundary,
        ..Default::default()
    };
    let mut watch = Watch::default();
    let run = find_changes(p, &params, &mut watch).unwrap();
    (run, watch)
}

/// Counts relaxations that did not converge, those that failed (not converged, and not a
/// state without contacts: the packing unjammed) and nudges of loaded rattlers.
#[derive(Default)]
struct Watch {
    unconverged: usize,
    failed: usize,
    nudges: usize,
}

impl ShearObserver for Watch {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let o = &s.relaxation.outcome;
        self.unconverged += !o.converged() as usize;
        self.failed += !(o.converged() || o.reason == Termination::NoContacts) as usize;
        self.nudges += s.relaxation.nudges;
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        Ok(())
    }
}

/// Issue 9's last `not_converged` cause (2 of 350 members at N = 16, P0 = 1e-6): in the
/// second search a bisection probe leaves particle 13 balanced between two collinear loaded
/// contacts, with its sideways (unstable) direction blocked by particles 2 and 7 about
/// 1e-9 R_s away. The nudge along that direction used to be 1e-3 R_s, into a neighbour,
/// and Newton climbed back to the saddle in all four rounds. Now 13 tips into contact with
/// one of them: the second change is the break of the other one, and the search completes.
#[test]
fn a_loaded_rattler_caged_by_near_neighbours_does_not_stop_the_search() {
    let p = data("N16-P1e-6-s9-00123.jamkit");
    let params = ShearParams {
        changes: 5,
        ..Default::default()
    };
    let mut watch = Watch::default();
    let run = find_changes(&p, &params, &mut watch).unwrap();
    assert_eq!(run.stop, StopReason::Completed, "{:?}", run.stop);
    assert_eq!(run.events.len(), 5);
    assert_eq!(watch.unconverged, 0);
    assert!(watch.nudges >= 1, "the case needs a nudge");
    let second = &run.events[1].change;
    assert_eq!(second.kind, ChangeKind::Break, "{second:?}");
    assert!(second.made.is_empty(), "{second:?}");
    assert_eq!(second.broken.len(), 1, "{second:?}");
    let (i, j) = second.broken[0];
    assert!(
        j == 13 && (i == 2 || i == 7),
        "13 loses one of its two near-degenerate contacts: {second:?}"
    );
    // the bracket of that change: its post-change strain, as found when this test was made
    let gamma = run.events[1].after.gamma;
    assert!(
        (gamma / 6.967325127161e-5 - 1.0).abs() < 1e-6,
        "second change at γ = {gamma:e}"
    );
}

/// The one `not_converged` of a 9,000-member study on the code before the blocked-nudge fix
/// (N = 16, 32, 64 × P0 = 1e-6 … 1e-1, 500 each, seed 11, 5 changes): after the first
/// change (a break of six contacts, N_c 32 → 26) a bisection probe of the second search left
/// a rattler carrying 1.05 f̄ after all four nudge rounds. Now the second change is found —
/// a break of four contacts of particle 0, to N_c = 22 — and the network is no longer rigid.
#[test]
fn a_loaded_rattler_after_a_six_contact_break_does_not_stop_the_search() {
    let p = data("N16-P1e-6-s11-00134.jamkit");
    let params = ShearParams {
        changes: 5,
        ..Default::default()
    };
    let mut watch = Watch::default();
    let run = find_changes(&p, &params, &mut watch).unwrap();
    assert_eq!(run.stop, StopReason::LostRigidity, "{:?}", run.stop);
    assert_eq!(run.events.len(), 2);
    assert_eq!(watch.unconverged, 0);
    let second = &run.events[1].change;
    assert_eq!(second.kind, ChangeKind::Break, "{second:?}");
    assert_eq!(second.broken, vec![(0, 8), (0, 9), (0, 11), (0, 14)]);
    let gamma = run.events[1].after.gamma;
    assert!(
        (gamma / 1.028829387285e-5 - 1.0).abs() < 1e-6,
        "second change at γ = {gamma:e}"
    );
}

/// Issue 20: on the reference packing N256~P1e-4~0001 the stepping search (fixed area) found
/// change 1 and stopped `not_converged` in the bisection of change 2, the break of 7–160
/// that leaves particle 7 on two collinear loaded contacts (53, 95). Its tipping direction
/// is touched on one side by a network particle (160) and on the other by a free rattler
/// (51); the nudge stopped just into contact with whichever it met first (~1e-11 R_s, where
/// the tipping force is far below the tolerance), and Newton put 7 back on its saddle in all
/// four rounds. A rattler no longer blocks a nudge: 7 tips onto 51, and change 2 is the
/// mixed change the event search finds, in an overlapping bracket.
#[test]
fn a_loaded_rattler_next_to_a_free_rattler_tips() {
    let p = reference("N256~P1e-4~0001.txt");
    let (step, watch) = three_changes(&p, SearchMode::Step, Boundary::FixedArea);
    assert_eq!(step.stop, StopReason::Completed, "{:?}", step.stop);
    assert_eq!(watch.failed, 0);
    let (event, _) = three_changes(&p, SearchMode::Event, Boundary::FixedArea);
    assert_eq!(event.stop, StopReason::Completed, "{:?}", event.stop);
    assert_eq!((step.events.len(), event.events.len()), (3, 3));
    for (a, b) in step.events.iter().zip(&event.events) {
        assert_eq!(a.change, b.change);
    }
    brackets_overlap(&step.events, &event.events);
    let second = &step.events[1].change;
    assert_eq!(second.kind, ChangeKind::Mixed, "{second:?}");
    assert_eq!(second.broken, vec![(7, 160)]);
    assert_eq!(second.made, vec![(7, 51), (51, 115), (51, 248), (57, 135)]);
}

/// The same packing under a free box: three changes under `search` and `boundary`, no
/// relaxation of the stepping search failed.
fn loaded_rattler_packing_completes(search: SearchMode, boundary: Boundary) {
    let p = reference("N256~P1e-4~0001.txt");
    let (run, watch) = three_changes(&p, search, boundary);
    let what = format!("{search:?} {boundary:?}: {:?}", run.stop);
    assert_eq!(run.stop, StopReason::Completed, "{what}");
    assert_eq!(run.events.len(), 3, "{what}");
    if search == SearchMode::Step {
        assert_eq!(watch.failed, 0, "{what}");
    }
}

#[test]
fn the_loaded_rattler_packing_completes_stepping_at_fixed_pressure() {
    loaded_rattler_packing_completes(SearchMode::Step, Boundary::FixedPressure);
}

#[test]
fn the_loaded_rattler_packing_completes_stepping_at_fixed_shear_stress() {
    loaded_rattler_packing_completes(SearchMode::Step, Boundary::FixedShearStress);
}

#[test]
fn the_loaded_rattler_packing_completes_stepping_with_both_free() {
    loaded_rattler_packing_completes(SearchMode::Step, Boundary::FixedPressureAndShearStress);
}

#[test]
fn the_loaded_rattler_packing_completes_event_driven_under_free_boxes() {
    for boundary in [
        Boundary::FixedPressure,
        Boundary::FixedShearStress,
        Boundary::FixedPressureAndShearStress,
    ] {
        loaded_rattler_packing_completes(SearchMode::Event, boundary);
    }
}

/// Issue 20's created case (1 of 1000 members of N = 16, P0 = 1e-6, seed 5): the stepping
/// search stopped `not_converged` after 14 relaxations, before its first change. The change
/// is the break of particle 0's three contacts, after which particle 7 balances on two
/// collinear loaded contacts (3, 4) between 0 and 1 — images of each other under the
/// packing's inversion symmetry, each 5e-9 R_s away and itself 4e-9 from a neighbour. The
/// tipped minimum lies within the distance whose restoring force the criterion resolves
/// (tol·f̄/|λ| ≈ 6e-9 R_s): the nudges come back to the saddle in all four rounds, and the
/// count rule's cascade, started by 7, takes all 16 particles. Such an unresolved tipping
/// point is now converged, with its loaded particles held in the network; the stepping
/// search finds the event search's three changes.
#[test]
fn an_unresolved_tipping_point_whose_cascade_takes_every_particle_converges() {
    let p = data("N16-P1e-6-s5-00029.jamkit");
    let mut fixed_area = Vec::new();
    for search in [SearchMode::Step, SearchMode::Event] {
        for &boundary in Boundary::ALL {
            let (run, watch) = three_changes(&p, search, boundary);
            let what = format!("{search:?} {boundary:?}: {:?}", run.stop);
            assert!(!matches!(run.stop, StopReason::NotConverged), "{what}");
            if search == SearchMode::Step {
                assert_eq!(watch.failed, 0, "{what}");
            }
            if boundary == Boundary::FixedArea {
                fixed_area.push(run);
            }
        }
    }
    let (step, event) = (&fixed_area[0], &fixed_area[1]);
    assert_eq!(step.stop, StopReason::Completed);
    assert_eq!(event.stop, StopReason::Completed);
    let changes = |r: &ChangeRun| {
        r.events
            .iter()
            .map(|e| e.change.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(changes(step), changes(event));
    assert_eq!(step.events[0].change.broken, vec![(0, 5), (0, 7), (0, 14)]);
    brackets_overlap(&step.events, &event.events);
}

/// Each change's bracket [γ before, γ after] of one search overlaps the other's.
fn brackets_overlap(a: &[jamkit_sim::shear::ChangeEvent], b: &[jamkit_sim::shear::ChangeEvent]) {
    for (a, b) in a.iter().zip(b) {
        assert!(
            a.before.gamma <= b.after.gamma && b.before.gamma <= a.after.gamma,
            "{:e}..{:e} vs {:e}..{:e}",
            a.before.gamma,
            a.after.gamma,
            b.before.gamma,
            b.after.gamma
        );
    }
}
