//! Created packings meet the design guide's criteria over a grid of (N, P0).

use jamkit_core::{contacts, evaluate, rattler_analysis, Harmonic, NeighborList, Observables};
use jamkit_sim::create::{create, CreateParams};

#[test]
fn created_packings_meet_criteria_on_grid() {
    for &n in &[16usize, 64, 256] {
        for &p0 in &[1e-2, 1e-4, 1e-6] {
            let c = create(&CreateParams::new(n, p0, 7, 0)).unwrap();
            assert!(c.relax.converged(), "N={n} P={p0}: {:?}", c.relax);
            let p = &c.packing;
            let mut nl = NeighborList::new(0.3);
            nl.build(p).unwrap();
            let e = evaluate(p, &nl, &Harmonic::default());
            let obs = Observables::from_evaluation(p, &e);
            let ra = rattler_analysis(n, &contacts(p, &nl));
            let tol = c.relax.tolerance;
            // re-evaluated from scratch (fresh list, wrapped positions), not the minimiser's numbers
            let fmean = e.force_sum / e.contacts as f64;
            let fmax = ra.max_forces(&e.forces).0;
            assert!(
                fmax / fmean < tol * 1.01,
                "N={n} P={p0}: force {} tol {tol}",
                fmax / fmean
            );
            assert!(
                (obs.pressure - p0).abs() / p0 < tol * 1.01,
                "N={n} P={p0}: P = {}",
                obs.pressure
            );
            assert!(
                obs.stress[1].abs() / p0 < tol * 1.01,
                "N={n} P={p0}: σxy = {}",
                obs.stress[1]
            );
            assert!(
                obs.tau.abs() / p0 < tol * 1.01,
                "N={n} P={p0}: τ = {}",
                obs.tau
            );
            assert!(
                ra.excess_contacts() >= 0,
                "N={n} P={p0}: N_c = {} < 2N'+1 with N' = {}",
                ra.contacts,
                ra.n_nonrattlers()
            );
            assert!(
                obs.phi > 0.80 && obs.phi < 0.90,
                "N={n} P={p0}: φ = {}",
                obs.phi
            );
            // shear-stabilised: every box deformation costs energy (positive-definite elastic
            // constants from linear response), and the simple-shear modulus is positive
            let r =
                jamkit_sim::response::linear_response(p, &Harmonic::default(), &Default::default())
                    .unwrap();
            assert!(
                r.stable,
                "N={n} P={p0}: not ε_all^+, eigenvalues {:?}",
                r.elastic_eigenvalues
            );
            assert!(r.g > 0.0);
        }
    }
}

#[test]
fn creation_is_reproducible_and_members_differ() {
    let a = create(&CreateParams::new(32, 1e-3, 11, 4)).unwrap();
    let b = create(&CreateParams::new(32, 1e-3, 11, 4)).unwrap();
    assert_eq!(
        a.packing, b.packing,
        "same (N, P, seed, index) must give the same bits"
    );
    let c = create(&CreateParams::new(32, 1e-3, 11, 5)).unwrap();
    assert_ne!(a.packing.frac, c.packing.frac);
}

#[test]
fn creation_is_independent_of_thread_count() {
    use rayon::prelude::*;
    let one: Vec<_> = (0..4)
        .map(|k| create(&CreateParams::new(16, 1e-2, 3, k)).unwrap().packing)
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let two: Vec<_> = pool.install(|| {
        (0..4u64)
            .into_par_iter()
            .map(|k| create(&CreateParams::new(16, 1e-2, 3, k)).unwrap().packing)
            .collect()
    });
    assert_eq!(one, two);
}

#[test]
fn bad_parameters_are_errors() {
    for (n, p) in [
        (15usize, 1e-3),
        (2, 1e-3),
        (8, 1e-1),
        (16, 0.0),
        (16, -1.0),
        (16, f64::NAN),
        (16, f64::INFINITY),
    ] {
        let e = create(&CreateParams::new(n, p, 0, 0)).unwrap_err();
        assert!(e.to_string().contains("invalid parameter"), "{e}");
    }
}

#[test]
fn reminimising_reference_packings_leaves_them_in_place() {
    use jamkit_sim::{minimize, BoxMode, FireParams};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/reference/packings");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with("log"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 21);
    for f in files {
        let start = jamkit_io::read_reference(&f).unwrap().packing;
        let mut p = start.clone();
        let mut nl = NeighborList::new(0.3);
        let out = minimize(
            &mut p,
            &mut nl,
            &Harmonic::default(),
            BoxMode::Free,
            &FireParams::default(),
        )
        .unwrap();
        assert!(out.converged(), "{}: {:?}", f.display(), out);
        let mut worst: f64 = 0.0;
        for i in 0..p.n() {
            let (a, b) = (start.pos(i), p.pos(i));
            worst = worst.max((a[0] - b[0]).hypot(a[1] - b[1]));
        }
        assert!(
            worst < 1e-9,
            "{}: moved {worst:e} in {} iterations",
            f.display(),
            out.iterations
        );
    }
}

#[test]
fn ladder_protocol_reaches_the_target_pressure() {
    use jamkit_sim::create::Protocol;
    for (n, p0) in [(64usize, 1e-6), (32, 1e-7)] {
        let mut params = CreateParams::new(n, p0, 5, 1);
        params.protocol = Protocol::Ladder { start: 1e-4 };
        let c = create(&params).unwrap();
        assert!(c.relax.converged(), "{:?}", c.relax);
        // 1e-4 → 1e-5 (→ 1e-6) above P0, then P0 itself
        assert!(c.ladder.len() >= 2 && c.ladder.iter().all(|o| o.converged()));
        assert_eq!(c.packing.p0, p0);
        let p = &c.packing;
        let mut nl = NeighborList::new(0.3);
        nl.build(p).unwrap();
        let e = evaluate(p, &nl, &Harmonic::default());
        let obs = Observables::from_evaluation(p, &e);
        assert!((obs.pressure - p0).abs() / p0 < c.relax.tolerance * 1.01);
        let ra = rattler_analysis(n, &contacts(p, &nl));
        assert!(ra.excess_contacts() >= 0);
        let r = jamkit_sim::response::linear_response(p, &Harmonic::default(), &Default::default())
            .unwrap();
        assert!(r.stable);
        // same initial state as the direct protocol (same member seed), different path
        let direct = create(&CreateParams::new(n, p0, 5, 1)).unwrap();
        assert_eq!(direct.resolve.iterations, c.resolve.iterations);
        assert_ne!(direct.packing.frac, c.packing.frac);
    }
}

#[test]
fn newton_protocol_meets_the_criteria() {
    use jamkit_sim::create::Protocol;
    for (n, p0, k) in [
        (16usize, 1e-2, 0u64),
        (64, 1e-4, 1),
        (64, 1e-6, 2),
        (128, 1e-5, 3),
    ] {
        let mut params = CreateParams::new(n, p0, 9, k);
        params.protocol = Protocol::Newton;
        let c = create(&params).unwrap();
        assert!(c.relax.converged(), "N={n} P={p0}: {:?}", c.relax);
        let h = c.hybrid.expect("a Newton run reports its tail");
        assert!(h.newton_phases >= 1, "N={n} P={p0}: {h:?}");
        meets_the_criteria(&c, n, p0);
        // reproducible bit for bit
        assert_eq!(create(&params).unwrap().packing, c.packing);
    }
}

/// The created packing meets the creation criteria at its recorded tolerance (forces,
/// pressure, shear and deviatoric stress), has N_c ≥ 2N' + 1 and is stable to every box
/// deformation (linear response).
fn meets_the_criteria(c: &jamkit_sim::create::Created, n: usize, p0: f64) {
    let p = &c.packing;
    let mut nl = NeighborList::new(0.3);
    nl.build(p).unwrap();
    let e = evaluate(p, &nl, &Harmonic::default());
    let obs = Observables::from_evaluation(p, &e);
    let ra = rattler_analysis(n, &contacts(p, &nl));
    let tol = c.relax.tolerance * 1.01;
    let fmean = e.force_sum / e.contacts as f64;
    assert!(ra.max_forces(&e.forces).0 / fmean < tol, "N={n} P={p0}");
    assert!((obs.pressure - p0).abs() / p0 < tol, "N={n} P={p0}");
    assert!(obs.stress[1].abs() / p0 < tol && obs.tau.abs() / p0 < tol);
    assert!(ra.excess_contacts() >= 0);
    let r = jamkit_sim::response::linear_response(p, &Harmonic::default(), &Default::default())
        .unwrap();
    assert!(r.stable, "N={n} P={p0}");
}

#[test]
fn fast_protocol_meets_the_criteria() {
    use jamkit_sim::create::{CreationRecord, Protocol};
    for (n, p0, k) in [
        (16usize, 1e-2, 0u64),
        (64, 1e-4, 1),
        (64, 1e-6, 2),
        (128, 1e-5, 3),
    ] {
        let mut params = CreateParams::new(n, p0, 9, k);
        params.protocol = Protocol::Fast;
        let c = create(&params).unwrap();
        assert!(c.relax.converged(), "N={n} P={p0}: {:?}", c.relax);
        let h = c.hybrid.expect("a fast run reports its Newton phases");
        // the first phase started inside the creep, before FIRE's own convergence
        assert!(
            h.newton_phases >= 1 && h.creep_fire_iterations > 0,
            "N={n} P={p0}: {h:?}"
        );
        assert!(h.creep_fire_iterations <= h.fire_iterations);
        meets_the_criteria(&c, n, p0);
        // reproducible bit for bit, and the header names the path
        assert_eq!(create(&params).unwrap().packing, c.packing);
        let rec = CreationRecord::from_header(&c.header_record(&params.protocol, 0.0)).unwrap();
        assert_eq!(rec.protocol, Protocol::Fast);
        assert!(rec.converged());
    }
}

/// What the ensemble check reads of one packing.
struct Member {
    packing: jamkit_core::Packing,
    rattler: Vec<bool>,
    phi: f64,
    z: f64,
    g: f64,
    gamma: f64,
    seconds: f64,
}

fn member(n: usize, p0: f64, k: u64, protocol: jamkit_sim::create::Protocol) -> Member {
    let mut params = CreateParams::new(n, p0, 2026, k);
    params.protocol = protocol;
    let t = std::time::Instant::now();
    let c = create(&params).unwrap();
    let seconds = t.elapsed().as_secs_f64();
    assert!(c.relax.converged(), "N={n} P={p0} k={k}: {:?}", c.relax);
    let p = c.packing;
    let mut nl = NeighborList::new(0.3);
    nl.build(&p).unwrap();
    let ra = rattler_analysis(n, &contacts(&p, &nl));
    let r = jamkit_sim::response::linear_response(&p, &Harmonic::default(), &Default::default())
        .unwrap();
    Member {
        phi: p.phi(),
        z: ra.z(),
        g: r.g,
        gamma: r.first_change().map_or(f64::NAN, |e| e.strain),
        rattler: ra.rattler,
        packing: p,
        seconds,
    }
}

/// Largest distance between the non-rattlers of two packings after removing the mean
/// translation (nearest image, Cartesian in the first box), and the relative box difference;
/// infinite if the rattler sets differ.
fn distance(a: &Member, b: &Member) -> (f64, f64) {
    if a.rattler != b.rattler {
        return (f64::INFINITY, f64::INFINITY);
    }
    let (pa, pb) = (&a.packing, &b.packing);
    let ca = pa.cell;
    let cb = pb.cell;
    let dbox =
        ((ca.lxx() - cb.lxx()).abs() + (ca.lyx() - cb.lyx()).abs() + (ca.lyy() - cb.lyy()).abs())
            / ca.lxx();
    let worst = pa.max_displacement_from(pb, &a.rattler);
    (worst, dbox)
}

/// The ensemble check: at (N, P0) = (64, 1e-6), (256, 1e-5), (256, 1e-7), ≥ 50
/// members each, the Newton tail ends in the same minimum as FIRE alone (non-rattler
/// positions within 1e-8 after removing the translation) in ≥ 95% of members, and the
/// ensembles agree in distribution (φ, Z, G, predicted first-change γ*; two-sample KS at 1%).
/// Run with
/// `cargo test --profile ci -p jamkit-sim --test create -- --ignored hybrid_same_minimum --nocapture`
/// (`JAMKIT_MEMBERS` sets the number of members, default 50).
#[test]
#[ignore]
fn hybrid_same_minimum() {
    use jamkit_sim::create::Protocol;
    use rayon::prelude::*;
    let members: u64 = std::env::var("JAMKIT_MEMBERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let mut failed = Vec::new();
    for (n, p0) in [(64usize, 1e-6), (256, 1e-5), (256, 1e-7)] {
        let pairs: Vec<(Member, Member)> = (0..members)
            .into_par_iter()
            .map(|k| {
                (
                    member(n, p0, k, Protocol::Direct),
                    member(n, p0, k, Protocol::Newton),
                )
            })
            .collect();
        let dist: Vec<(f64, f64)> = pairs.iter().map(|(a, b)| distance(a, b)).collect();
        let same = dist.iter().filter(|d| d.0 < 1e-8 && d.1 < 1e-8).count();
        let frac = same as f64 / members as f64;
        let t_fire: f64 = pairs.iter().map(|p| p.0.seconds).sum();
        let t_newton: f64 = pairs.iter().map(|p| p.1.seconds).sum();
        let mut sorted: Vec<f64> = dist.iter().map(|d| d.0).collect();
        sorted.sort_by(f64::total_cmp);
        println!(
            "N={n} P0={p0:e}: same minimum {same}/{members} ({:.0}%), median distance {:.2e}, \
             90% {:.2e}; CPU s FIRE {t_fire:.1}, Newton {t_newton:.1}",
            100.0 * frac,
            sorted[sorted.len() / 2],
            sorted[(sorted.len() * 9) / 10],
        );
        let mut ks_ok = true;
        for (name, get) in [
            ("phi", (|m: &Member| m.phi) as fn(&Member) -> f64),
            ("Z", |m| m.z),
            ("G", |m| m.g),
            ("gamma*", |m| m.gamma),
        ] {
            let a: Vec<f64> = pairs.iter().map(|p| get(&p.0)).collect();
            let b: Vec<f64> = pairs.iter().map(|p| get(&p.1)).collect();
            let ks = jamkit_analysis::stats::ks_two_sample(&a, &b).unwrap();
            let (d, crit) = (ks.d, ks.critical_1pct);
            println!("    KS {name}: D = {d:.3} (critical {crit:.3} at 1%)");
            ks_ok &= d < crit;
        }
        if !(frac >= 0.95 && ks_ok) {
            failed.push((n, p0));
        }
    }
    assert!(failed.is_empty(), "ensembles differ at {failed:?}");
}
