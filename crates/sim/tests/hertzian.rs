//! Hertzian disks end to end: the pair potential chosen at run time reaches creation, the
//! contact-change search and linear response.
//!
//! * Creation meets the same criteria as for harmonic disks, and the energy follows the
//!   Hertzian scaling: a contact carries f = δ^{3/2} and energy (2/5)·δ^{5/2} = (2/5)·f·δ, so
//!   U/(P·A) ∝ δ ∝ P^{2/3} (harmonic: ∝ P). Two decades of pressure change U/(P·A) by about
//!   10^{4/3} ≈ 21.5, not by 100.
//! * Exactly: Σ f·δ over contacts = (5/2)·U for Hertzian disks (2·U for harmonic ones).
//! * The shear modulus of linear response (energy route) equals the slope of σxy(γ) that
//!   the shear search measures at its G0 probe, for the Hertzian network: an inconsistent
//!   potential anywhere on the way (a harmonic relaxation of a Hertzian packing, say) would
//!   differ by tens of percent.

use jamkit_core::{
    contacts, evaluate, rattler_analysis, NeighborList, Observables, PairPotential, Potential,
};
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::response::{linear_response, ResponseParams};
use jamkit_sim::shear::{find_changes, NoObserver, ShearParams};

fn hertzian(n: usize, p0: f64, index: u64) -> jamkit_sim::create::Created {
    let mut params = CreateParams::new(n, p0, 5, index);
    params.potential = Potential::Hertzian;
    let c = create(&params).expect("create");
    assert!(c.relax.converged(), "N = {n}, P0 = {p0}: {:?}", c.relax);
    assert_eq!(c.potential, Potential::Hertzian);
    c
}

/// U/(P·A) and Σ f·δ / U of a packing under `pot`.
fn energy_ratios(p: &jamkit_core::Packing, pot: Potential) -> (f64, f64) {
    let mut nl = NeighborList::new(0.3);
    nl.build(p).unwrap();
    let e = evaluate(p, &nl, &pot);
    let obs = Observables::from_evaluation(p, &e);
    let mut f_delta = 0.0;
    for c in contacts(p, &nl) {
        let (i, j) = (c.i as usize, c.j as usize);
        let d = p.radii[i] + p.radii[j];
        let r = (c.r[0] * c.r[0] + c.r[1] * c.r[1]).sqrt();
        f_delta += pot.eval(r, d).1.abs() * (d - r);
    }
    (
        obs.energy / (obs.pressure * p.cell.area()),
        f_delta / obs.energy,
    )
}

#[test]
fn hertzian_creation_meets_the_criteria_and_scales_as_hertz() {
    let (lo, hi) = (1e-4, 1e-2);
    let mut ratio_lo = 0.0;
    let mut ratio_hi = 0.0;
    let count = 3;
    for k in 0..count {
        for (p0, acc) in [(lo, &mut ratio_lo), (hi, &mut ratio_hi)] {
            let c = hertzian(64, p0, k);
            let p = &c.packing;
            let (u_pa, fd_u) = energy_ratios(p, Potential::Hertzian);
            assert!((fd_u - 2.5).abs() < 1e-9, "Σ f·δ / U = {fd_u} (Hertz: 5/2)");
            let mut nl = NeighborList::new(0.3);
            nl.build(p).unwrap();
            let obs = Observables::from_evaluation(p, &evaluate(p, &nl, &Potential::Hertzian));
            assert!(
                (obs.pressure - p0).abs() < 1e-9 * p0,
                "P = {} at P0 = {p0}",
                obs.pressure
            );
            // the same packing read as harmonic is not in balance at P0
            let harm =
                Observables::from_evaluation(p, &evaluate(p, &nl, &Potential::Harmonic)).pressure;
            assert!((harm - p0).abs() > 1e-3 * p0, "harmonic P = {harm}");
            let ra = rattler_analysis(p.n(), &contacts(p, &nl));
            assert!(ra.contacts > 2 * ra.n_nonrattlers(), "shear-stabilised");
            *acc += u_pa / count as f64;
        }
    }
    let growth = ratio_hi / ratio_lo;
    let hertz = 100f64.powf(2.0 / 3.0);
    assert!(
        (growth / hertz - 1.0).abs() < 0.25,
        "U/(P·A) grew by {growth:.2} over two decades (Hertz: {hertz:.2}; harmonic: 100)"
    );
}

#[test]
fn hertzian_linear_response_matches_the_shear_slope() {
    for (p0, index) in [(1e-3, 0), (1e-2, 1)] {
        let c = hertzian(32, p0, index);
        let p = &c.packing;
        let params = ShearParams {
            changes: 1,
            potential: Potential::Hertzian,
            ..Default::default()
        };
        let run = find_changes(p, &params, &mut NoObserver).expect("shear");
        assert!(run.g0.is_finite(), "P0 = {p0}: no G0 ({:?})", run.stop);
        assert_eq!(run.events.len(), 1, "P0 = {p0}: {:?}", run.stop);
        let r =
            linear_response(p, &Potential::Hertzian, &ResponseParams::default()).expect("response");
        let rel = (r.g - run.g0).abs() / run.g0.abs();
        assert!(
            rel < 1e-4,
            "P0 = {p0}: G (linear response) = {:.8e}, G0 (shear) = {:.8e}, relative {rel:.1e}",
            r.g,
            run.g0
        );
        // the harmonic response of the same packing is another modulus altogether
        if let Ok(h) = linear_response(p, &Potential::Harmonic, &ResponseParams::default()) {
            assert!((h.g - run.g0).abs() > 1e-2 * run.g0.abs());
        }
    }
}

/// The event search predicts with the run's potential: on Hertzian packings it finds the
/// stepping search's changes (class and pairs; brackets within the bracket tolerance) in
/// fewer relaxations. Measured on these two packings (10 changes): 2.08× fewer; 1.46× with
/// the Hertzian response but the overlap followed instead of the contact force (whose slope
/// stays finite at a break), 0.97× with the harmonic response. Less than harmonic's 4.4×: the
/// stiffness of a Hertzian contact vanishes as δ^{1/2} at its break, so the whole path bends
/// sharply just before one and the approach probes fall short more often.
#[test]
fn hertzian_event_search_finds_the_stepping_searchs_changes() {
    let (mut step_total, mut event_total, mut changes) = (0, 0, 0);
    for (p0, index) in [(1e-3, 2), (1e-2, 3)] {
        let c = hertzian(32, p0, index);
        let step = ShearParams {
            changes: 5,
            potential: Potential::Hertzian,
            ..Default::default()
        };
        let event = ShearParams {
            search: jamkit_sim::shear::SearchMode::Event,
            ..step.clone()
        };
        let a = find_changes(&c.packing, &event, &mut NoObserver).expect("event search");
        let b = find_changes(&c.packing, &step, &mut NoObserver).expect("stepping search");
        assert_eq!(a.events.len(), b.events.len(), "P0 = {p0}");
        for (e, s) in a.events.iter().zip(&b.events) {
            assert_eq!(e.change.kind, s.change.kind, "P0 = {p0} change {}", e.index);
            assert_eq!(e.change.made, s.change.made, "P0 = {p0} change {}", e.index);
            assert_eq!(
                e.change.broken, s.change.broken,
                "P0 = {p0} change {}",
                e.index
            );
            let tol = 2.0 * step.schedule.bracket_tol * s.after.dalpha;
            assert!(
                (e.after.dalpha - s.after.dalpha).abs() < tol,
                "P0 = {p0} change {}: Δα {} vs {}",
                e.index,
                e.after.dalpha,
                s.after.dalpha
            );
        }
        eprintln!(
            "P0 = {p0}: relaxations event {} ({:?}), stepping {}",
            a.relaxations, a.event_probes, b.relaxations
        );
        step_total += b.relaxations;
        event_total += a.relaxations;
        changes += a.events.len();
    }
    let ratio = step_total as f64 / event_total as f64;
    eprintln!("{changes} changes: relaxations event {event_total}, stepping {step_total}, ratio {ratio:.2}");
    assert!(ratio > 1.9, "ratio {ratio:.2}");
}
