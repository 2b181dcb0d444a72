//! The event-driven search ([`SearchMode::Event`]) against the stepping search: on every
//! reference packing both find the same changes (class, pairs, overlapping brackets at the
//! schedule's tolerance), the event search with far fewer relaxations.
//!
//! Where they differ, the difference is checked for what it is: a multi-contact change across
//! a bistable window (as N16~P1e-1~0001 #1 against the reference code, see
//! `shear_reference.rs`), where the new branch already exists below the strain at which the
//! forward path from just below leaves the old one. The stepping search, jumping from farther
//! below, lands on the new branch early; the event search, whose last probes come from just
//! below, follows the old branch until it ends — the quasistatic path.
//!
//! The larger comparison (100 created packings over N = 16 … 256 and P0 = 1e-6 … 1e-2, ten
//! changes each) is the example `event_compare`:
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example event_compare -- --count 100 --changes 10
//! ```

mod common;

use common::event_compare::{compare, Breakdown, Tally};
use jamkit_core::{Packing, Potential, Real};
use jamkit_sim::shear::{find_changes, Phase, SearchMode, ShearParams, ShearPath};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

fn reference_packings() -> Vec<(String, Packing)> {
    let mut names: Vec<String> = std::fs::read_dir(data_dir().join("packings"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.starts_with('N'))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|f| {
            let p = jamkit_io::read_reference(data_dir().join("packings").join(&f))
                .unwrap()
                .packing;
            (f, p)
        })
        .collect()
}

/// Whether the state just after a change (`changed`, at strain `own_x`), relaxed at the
/// strain `x` (Δα), keeps its network: the changed branch exists at `x` too.
fn persists(p: &Packing, params: &ShearParams, changed: &Packing, own_x: Real, x: Real) -> bool {
    let mut path = ShearPath::new(p, params);
    let at = path.relax_at(changed, x).unwrap();
    let own = path.relax_at(changed, own_x).unwrap();
    at.relaxation.outcome.converged() && at.analysis.network == own.analysis.network
}

#[test]
fn event_search_finds_the_stepping_searchs_changes_on_the_reference_packings() {
    let changes = 5;
    let (mut agreed, mut compared) = (0, 0);
    let (mut relax_step, mut relax_event, mut found) = (0, 0, 0);
    let mut failures = Vec::new();
    let mut explained = Vec::new();
    let mut breakdown = Breakdown::default();
    for (name, p) in reference_packings() {
        let step = ShearParams {
            changes,
            ..Default::default()
        };
        let event = ShearParams {
            search: SearchMode::Event,
            ..step.clone()
        };
        let mut phases = Tally::default();
        let a = find_changes(&p, &event, &mut phases).unwrap();
        let mut after = Tally::default();
        let b = find_changes(&p, &step, &mut after).unwrap();
        breakdown.add(&a, &phases, &b, &after);
        let c = compare(&a.events, &b.events, step.schedule.bracket_tol);
        println!(
            "{name}: {} of {}/{} agree; relaxations event {} ({} predictions; probes predict {} bisect {} step {}), step {}; stops {} / {}{}",
            c.agreed,
            a.events.len(),
            b.events.len(),
            a.relaxations,
            a.predictions,
            phases.of(Phase::Predict),
            phases.of(Phase::Bisect),
            phases.of(Phase::Step),
            b.relaxations,
            a.stop.as_str(),
            b.stop.as_str(),
            c.difference.as_deref().map(|d| format!("\n  {d}")).unwrap_or_default()
        );
        agreed += c.agreed;
        compared += a.events.len().min(b.events.len());
        if let Some(k) = c.at {
            // the same change (class and pairs), found by the stepping search below the event
            // search's last unchanged state: is it a bistable window?
            let (e, s) = (&a.events[k], &b.events[k]);
            let same = e.change.kind == s.change.kind
                && e.change.made == s.change.made
                && e.change.broken == s.change.broken;
            if same
                && s.after.dalpha < e.before.dalpha
                && persists(&p, &step, &after.after[k], s.after.dalpha, e.before.dalpha)
            {
                explained.push(format!(
                    "{name} change {}: bistable window: the stepping search's new branch (from Δα {:.10e}) persists at Δα {:.10e}, where the event search, approaching from just below, is still on the old one (it leaves it at {:.10e})",
                    k + 1,
                    s.after.dalpha,
                    e.before.dalpha,
                    e.after.dalpha
                ));
            } else {
                failures.push(name.clone());
            }
        } else if a.events.len() != b.events.len() || a.stop != b.stop {
            failures.push(name.clone());
        }
        // the same G0 (same probe) and a fit over the first search's unchanged states
        assert_eq!(a.g0.to_bits(), b.g0.to_bits(), "{name}: G0");
        assert_eq!(a.fit.is_some(), b.fit.is_some(), "{name}: fit");
        relax_step += b.relaxations;
        relax_event += a.relaxations;
        found += a.events.len();
    }
    let per = |r: usize| r as Real / found as Real;
    println!(
        "{agreed} of {compared} changes agree; relaxations per change: event {:.2}, step {:.2}, ratio {:.2}",
        per(relax_event),
        per(relax_step),
        relax_step as Real / relax_event as Real
    );
    println!("explained: {explained:#?}");
    print!("{}", breakdown.table());
    assert!(compared >= 90, "only {compared} changes compared");
    assert!(failures.is_empty(), "differences: {failures:?}");
    assert!(
        explained.len() <= 2,
        "more differences than investigated: {explained:#?}"
    );
    // measured: 5.93 (total, every relaxation of both runs; 6.20 search only); 3.77 (4.52)
    // with the linear prediction, a modulus probe and no rattlers' cages
    assert!(
        relax_step as Real >= 5.6 * relax_event as Real,
        "event search: {relax_event} relaxations, stepping {relax_step}"
    );
}

/// The stepping search once closed its fifth bracket of this packing on the state of a big
/// schedule step that no probe from the bracket's lower end reproduces (a long jump across a
/// bistable window onto another branch, a mixed change near Δα 2.2192e-2); re-probed from the
/// lower end, the change is dropped and the steps go on to the collapse the event search
/// finds (a break of every contact near Δα 2.26988e-2).
#[test]
fn stepping_search_drops_a_step_that_the_path_from_below_does_not_reproduce() {
    let p = jamkit_sim::create::create(&jamkit_sim::create::CreateParams::new(16, 1e-6, 9, 12))
        .unwrap()
        .packing;
    let step = ShearParams {
        changes: 5,
        ..Default::default()
    };
    let event = ShearParams {
        search: SearchMode::Event,
        ..step.clone()
    };
    let (mut ta, mut tb) = (Tally::default(), Tally::default());
    let a = find_changes(&p, &event, &mut ta).unwrap();
    let b = find_changes(&p, &step, &mut tb).unwrap();
    let c = compare(&a.events, &b.events, step.schedule.bracket_tol);
    assert_eq!(b.events.len(), 5, "{:?}", b.stop);
    assert_eq!(c.agreed, 5, "{:?}", c.difference);
    let last = &b.events[4];
    assert!(last.change.made.is_empty() && last.change.broken.len() > 20);
    assert!(
        (last.after.dalpha - 2.26988e-2).abs() < 1e-6,
        "{}",
        last.after.dalpha
    );
}

/// The gap |r_ij| − (R_i + R_j) of a pair in `p` (nearest image, R_s).
fn gap_of(p: &Packing, (i, j): (u32, u32)) -> Real {
    let (a, b) = (p.frac[i as usize], p.frac[j as usize]);
    let r = p.cell.min_image([a[0] - b[0], a[1] - b[1]]);
    r[0].hypot(r[1]) - p.radii[i as usize] - p.radii[j as usize]
}

/// Largest |slope − FD slope| over the network pairs of `lo` (not the rattlers' cages, keyed
/// (r, r)), relative to the largest FD slope.
fn slope_error(
    slopes: &std::collections::HashMap<(u32, u32), (Real, Real)>,
    minus: &Packing,
    plus: &Packing,
    dx: Real,
) -> Real {
    let (mut worst, mut big): (Real, Real) = (0.0, 0.0);
    for (&pair, &(_, s)) in slopes.iter().filter(|(p, _)| p.0 != p.1) {
        let fd = (gap_of(plus, pair) - gap_of(minus, pair)) / (2.0 * dx);
        worst = worst.max((s - fd).abs());
        big = big.max(fd.abs());
    }
    worst / big
}

/// The event search's gap slopes dh/dγ under a free box (the box's linear response along its
/// free directions and the particles' non-affine response to it) against central finite
/// differences of the gaps between two relaxed states under the boundary; the fixed-area
/// slopes (box held) miss the box's part by far more. The same for the rattlers' cages
/// (their clearance rates, [`jamkit_sim::shear::cage`]).
#[test]
fn free_box_gap_slopes_match_finite_differences_of_relaxed_states() {
    use jamkit_sim::boundary::box_coords;
    use jamkit_sim::response::ResponseParams;
    use jamkit_sim::shear::cage::triple_clearance;
    use jamkit_sim::shear::event::predict;
    use jamkit_sim::shear::StrainUnits;
    use jamkit_sim::Boundary;
    let mut cages = 0;
    // the third has rattlers with cages
    for (seed, index, p0) in [(7, 0, 1e-3), (7, 1, 1e-2), (5, 0, 1e-3)] {
        let packing =
            jamkit_sim::create::create(&jamkit_sim::create::CreateParams::new(32, p0, seed, index))
                .unwrap()
                .packing;
        for b in [
            Boundary::FixedPressure,
            Boundary::FixedShearStress,
            Boundary::FixedPressureAndShearStress,
        ] {
            let mut params = ShearParams {
                boundary: b,
                ..Default::default()
            };
            params.schedule.units = StrainUnits::Gamma;
            let mut path = ShearPath::new(&packing, &params);
            let start = path.relax_at(&packing, 0.0).unwrap();
            let (x0, dx) = (1e-6, 1e-7);
            let lo = path.relax_at(&start.packing, x0).unwrap();
            let minus = path.relax_at(&lo.packing, x0 - dx).unwrap();
            let plus = path.relax_at(&lo.packing, x0 + dx).unwrap();
            for s in [&lo, &minus, &plus] {
                assert!(s.relaxation.outcome.converged(), "{b}: not relaxed");
                assert_eq!(s.analysis.network, start.analysis.network, "{b}: a change");
            }
            let f = (2.0 * box_coords(&packing.cell, &lo.packing.cell).eta).exp();
            let rp = ResponseParams::default();
            let (_, free) = predict(&lo, 1.0, &Potential::Harmonic, &rp, b, f).unwrap();
            let (_, held) = predict(
                &lo,
                1.0,
                &Potential::Harmonic,
                &rp,
                Boundary::FixedArea,
                1.0,
            )
            .unwrap();
            assert_eq!(free.gaps.len(), held.gaps.len());
            assert!(free.gaps.len() > 32, "{b}: {} pairs", free.gaps.len());
            let e_free = slope_error(&free.gaps, &minus.packing, &plus.packing, dx);
            let e_held = slope_error(&held.gaps, &minus.packing, &plus.packing, dx);
            println!("seed {seed} #{index} P0 {p0:.0e} {b}: relative slope error free box {e_free:.2e}, box held {e_held:.2e}");
            assert!(e_free < 1e-5, "{b}: free-box slopes off by {e_free:.2e}");
            assert!(e_held > 10.0 * e_free, "{b}: {e_held:.2e} vs {e_free:.2e}");
            // the rattlers' cages (pseudo-gaps (r, r)): clearance rates against the vertex
            // clearance of the same three neighbours in the two relaxed states
            for (&r, &triple) in &free.cages {
                let (c, rate) = free.gaps[&(r, r)];
                let at = |p: &Packing| triple_clearance(p, r, triple).unwrap();
                assert!((at(&lo.packing) - c).abs() < 1e-12, "{b}: rattler {r}");
                let fd = (at(&plus.packing) - at(&minus.packing)) / (2.0 * dx);
                let held_rate = held.gaps[&(r, r)].1;
                println!("  rattler {r}: c {c:.3e}, dc/dγ {rate:.6e}, FD {fd:.6e}, box held {held_rate:.6e}");
                assert!(
                    (rate - fd).abs() < 1e-4 * rate.abs().max(0.1),
                    "{b}: rattler {r}: dc/dγ {rate} vs FD {fd}"
                );
                cages += 1;
            }
        }
    }
    assert!(cages >= 3, "only {cages} cages checked");
}

/// The gap curvatures d²h/dx² of the event search's second-order prediction
/// (`path_curvature`, from the responses of states displaced along the path's tangent, by
/// the central and by the forward difference)
/// against finite differences of the gaps of three relaxed states at nearby strains, on
/// created packings (N = 32 and 64, P0 = 1e-3 and 1e-5) at fixed area, fixed pressure and
/// fixed shear stress (a free aspect, whose dε_xy/dx changes along the path):
/// the slopes and curvatures agree, and the second-order gaps at the outer two states are far
/// closer than the first-order ones.
#[test]
fn gap_curvatures_match_finite_differences_of_relaxed_states() {
    use jamkit_core::Harmonic;
    use jamkit_sim::response::{linear_response_under, Difference, ResponseParams};
    use jamkit_sim::shear::event::{path_curvature, predict, CURVATURE_STEP};
    use jamkit_sim::Boundary;
    for (n, p0, index) in [(32, 1e-3, 0), (64, 1e-5, 1), (64, 1e-3, 2), (32, 1e-5, 3)] {
        let packing =
            jamkit_sim::create::create(&jamkit_sim::create::CreateParams::new(n, p0, 5, index))
                .unwrap()
                .packing;
        for b in [
            Boundary::FixedArea,
            Boundary::FixedPressure,
            Boundary::FixedShearStress,
        ] {
            let params = ShearParams {
                boundary: b,
                ..Default::default()
            };
            let rp = ResponseParams::default();
            let mut path = ShearPath::new(&packing, &params);
            let start = path.relax_at(&packing, 0.0).unwrap();
            // the first predicted change from the start: the three states lie well below it
            let per = 1.0 + packing.cell.delta();
            // dε_xy/dγ of a state's box (e^{2η} under a free aspect)
            let f = |s: &jamkit_sim::shear::RelaxedState| {
                if b.free_aspect() {
                    (2.0 * jamkit_sim::boundary::box_coords(&packing.cell, &s.packing.cell).eta)
                        .exp()
                } else {
                    1.0
                }
            };
            let (first, _) = predict(&start, per, &Potential::Harmonic, &rp, b, f(&start)).unwrap();
            let dist = first.unwrap().x;
            let (x0, eta) = (0.5 * dist, 0.15 * dist);
            let lo = path.relax_at(&start.packing, x0).unwrap();
            let minus = path.relax_at(&lo.packing, x0 - eta).unwrap();
            let plus = path.relax_at(&lo.packing, x0 + eta).unwrap();
            for s in [&lo, &minus, &plus] {
                assert!(s.relaxation.outcome.converged(), "{b}: not relaxed");
                assert_eq!(s.analysis.network, start.analysis.network, "{b}: a change");
            }
            let r = linear_response_under(&lo.packing, &Harmonic::default(), &rp, b).unwrap();
            let (next, _) = predict(&lo, per, &Potential::Harmonic, &rp, b, f(&lo)).unwrap();
            let step = CURVATURE_STEP * (next.unwrap().x - x0);
            for diff in [Difference::Central, Difference::Forward] {
                let curv = path_curvature(&lo, &path, &rp, &r, step, diff);
                assert!(curv.pairs.len() > n, "{b}: {} pairs", curv.pairs.len());
                let central = diff == Difference::Central;
                assert_eq!(curv.one_sided, !central, "{diff:?}");
                assert_eq!(curv.solves, if central { 2 } else { 1 }, "{diff:?}");
                let (mut e_slope, mut e_curv, mut big_slope, mut big_curv): (
                    Real,
                    Real,
                    Real,
                    Real,
                ) = (0.0, 0.0, 0.0, 0.0);
                let (mut e_lin, mut e_quad): (Real, Real) = (0.0, 0.0);
                for (&pair, &[h, d, c]) in &curv.pairs {
                    let (hm, h0, hp) = (
                        gap_of(&minus.packing, pair),
                        gap_of(&lo.packing, pair),
                        gap_of(&plus.packing, pair),
                    );
                    assert!((h - h0).abs() < 1e-12, "{pair:?}: gap {h} vs {h0}");
                    let fd_slope = (hp - hm) / (2.0 * eta);
                    let fd_curv = (hp - 2.0 * h0 + hm) / (eta * eta);
                    e_slope = e_slope.max((d - fd_slope).abs());
                    e_curv = e_curv.max((c - fd_curv).abs());
                    big_slope = big_slope.max(fd_slope.abs());
                    big_curv = big_curv.max(fd_curv.abs());
                    for (s, hs) in [(-eta, hm), (eta, hp)] {
                        e_lin = e_lin.max((h + d * s - hs).abs());
                        e_quad = e_quad.max((h + d * s + 0.5 * c * s * s - hs).abs());
                    }
                }
                let (rs, rc) = (e_slope / big_slope, e_curv / big_curv);
                println!(
                    "N {n} P0 {p0:.0e} {b} {diff:?}: distance {dist:.3e}, step {:.3e}; relative error slope {rs:.2e}, curvature {rc:.2e}; gap error at ±{eta:.2e}: linear {e_lin:.2e}, quadratic {e_quad:.2e}",
                    curv.step
                );
                assert!(rs < 1e-2, "{b} {diff:?}: slopes off by {rs:.2e}");
                assert!(rc < 5e-2, "{b} {diff:?}: curvatures off by {rc:.2e}");
                assert!(
                    e_quad < 0.2 * e_lin,
                    "{b} {diff:?}: {e_quad:.2e} vs {e_lin:.2e}"
                );
            }
        }
    }
}

/// A probe relaxed from the state moved along its linear response (`Sample::start_for`)
/// reaches the state the probe relaxed from the lower end itself reaches — the same network
/// and positions to the relaxation tolerance — in fewer Newton iterations: here at 0.9 of the
/// way to the predicted first change of three reference packings.
#[test]
fn probes_start_on_the_linear_response_and_reach_the_same_state() {
    use jamkit_sim::response::ResponseParams;
    use jamkit_sim::shear::event::predict;
    use jamkit_sim::Boundary;
    let (mut from_lo, mut from_start) = (0, 0);
    for name in [
        "N64~P1e-3~0001.txt",
        "N128~P1e-4~0001.txt",
        "N16~P1e-3~0002.txt",
    ] {
        let p = jamkit_io::read_reference(data_dir().join("packings").join(name))
            .unwrap()
            .packing;
        let params = ShearParams::default();
        let mut path = ShearPath::new(&p, &params);
        let lo = path.relax_at(&p, 0.0).unwrap();
        let rp = ResponseParams::default();
        let scale = 1.0 + p.cell.delta();
        let (pred, sample) = predict(
            &lo,
            scale,
            &Potential::Harmonic,
            &rp,
            Boundary::FixedArea,
            1.0,
        )
        .unwrap();
        let x = 0.9 * pred.unwrap().x;
        let start = sample.start_for(&lo, x).expect("a start at fixed area");
        let a = path.relax_at(&lo.packing, x).unwrap();
        let b = path.relax_at(&start, x).unwrap();
        assert!(a.relaxation.outcome.converged() && b.relaxation.outcome.converged());
        assert_eq!(a.analysis.network, b.analysis.network, "{name}");
        let d = a
            .packing
            .max_displacement_from(&b.packing, &a.analysis.rattler);
        assert!(d < 1e-8, "{name}: states {d:e} apart");
        from_lo += a.relaxation.outcome.iterations;
        from_start += b.relaxation.outcome.iterations;
    }
    eprintln!("Newton iterations: from the lower end {from_lo}, from its tangent {from_start}");
    assert!(from_start < from_lo, "{from_start} vs {from_lo}");
}
