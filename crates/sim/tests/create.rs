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
