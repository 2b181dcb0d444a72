//! Linear response against the reference packings and against direct relaxation.

use std::collections::HashMap;
use std::path::PathBuf;

use faer::Par;
use jamkit_core::hessian::hessian_entries;
use jamkit_core::{contacts, rattler_analysis, Cell, Harmonic, NeighborList, Packing, Real};
use jamkit_sim::newton::{Newton, NewtonParams};
use jamkit_sim::response::{
    dense_modes, first_root, linear_response, refine_event, ResponseError, ResponseParams,
};

/// Relax `p` at fixed box with the contact-change search's relaxer.
fn relax(p: &mut Packing) {
    let mut nl = NeighborList::new(0.3);
    let r = Newton::new()
        .relax(p, &mut nl, &Harmonic::default(), &NewtonParams::default())
        .unwrap();
    assert!(r.outcome.converged(), "{r:?}");
}

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

/// A reference packing, read with jamkit-io.
fn read_reference(name: &str) -> Packing {
    jamkit_io::read_reference(data_dir().join("packings").join(name))
        .unwrap()
        .packing
}

/// reference.csv as maps from column name to value (test-only).
fn reference_rows() -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(data_dir().join("reference.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn params() -> ResponseParams {
    ResponseParams {
        par: Par::Seq,
        ..Default::default()
    }
}

#[test]
fn exactly_two_zero_modes_on_reference_packings() {
    for row in reference_rows() {
        let p = read_reference(&row["file"]);
        let m = dense_modes(&p, &Harmonic::default(), 4096).unwrap();
        assert_eq!(
            m.zero_modes,
            2,
            "{}: particle Hessian eigenvalues {:?}",
            row["file"],
            &m.values[..4]
        );
        assert_eq!(
            m.extended_zero_modes,
            2,
            "{}: extended {:?}",
            row["file"],
            &m.extended_values[..4]
        );
        let lmax = m.values[m.values.len() - 1];
        assert!(
            m.values[2] > 1e-8 * lmax && m.extended_values[2] > 1e-8 * lmax,
            "{}",
            row["file"]
        );
        assert_eq!(
            m.particles.len(),
            p.n() - row["rattlers"].parse::<usize>().unwrap(),
            "{}",
            row["file"]
        );
    }
}

#[test]
fn moduli_match_reference_and_routes_agree() {
    let mut worst_ref: Real = 0.0;
    for row in reference_rows() {
        let p = read_reference(&row["file"]);
        let r = linear_response(&p, &Harmonic::default(), &params()).unwrap();
        assert!(
            r.stable,
            "{}: ε_all^+ packings are stable, C eigenvalues {:?}",
            row["file"], r.elastic_eigenvalues
        );
        assert_eq!(
            r.network_contacts,
            row["contacts"].parse::<usize>().unwrap(),
            "{}",
            row["file"]
        );
        let rel = |a: Real, b: Real| (a - b).abs() / b.abs();
        assert!(
            rel(r.g, r.g_stress) < 1e-8,
            "{}: G {} vs {}",
            row["file"],
            r.g,
            r.g_stress
        );
        assert!(
            rel(r.bulk, r.bulk_stress) < 1e-8,
            "{}: K {} vs {}",
            row["file"],
            r.bulk,
            r.bulk_stress
        );
        assert!(
            rel(r.pure_shear, r.pure_shear_stress) < 1e-8,
            "{}: μ {} vs {}",
            row["file"],
            r.pure_shear,
            r.pure_shear_stress
        );
        assert!(
            r.residual < 1e-10,
            "{}: residual {}",
            row["file"],
            r.residual
        );
        let g0: Real = row["G0_per_gamma"].parse().unwrap();
        worst_ref = worst_ref.max(rel(r.g, g0));
        assert!(
            rel(r.g, g0) < 1e-4,
            "{}: G {} vs reference slope {}",
            row["file"],
            r.g,
            g0
        );
    }
    eprintln!("largest relative difference to the reference G0_per_gamma: {worst_ref:.2e}");
    let r = linear_response(
        &read_reference("N16~P1e-3~0001.txt"),
        &Harmonic::default(),
        &params(),
    )
    .unwrap();
    assert!((r.g - 0.1088011).abs() < 1e-7, "G = {}", r.g);
}

fn network(p: &Packing) -> Vec<bool> {
    let mut nl = NeighborList::new(0.3);
    nl.build(p).unwrap();
    rattler_analysis(p.n(), &contacts(p, &nl))
        .rattler
        .iter()
        .map(|&r| !r)
        .collect()
}

/// σ_xy of the network contacts (rattler contacts carry no load and are not relaxed here).
fn sigma_xy(p: &Packing, active: &[bool]) -> Real {
    let mut nl = NeighborList::new(0.3);
    nl.build(p).unwrap();
    let ent = hessian_entries(p, &nl, &Harmonic::default(), Some(active));
    ent.contacts
        .iter()
        .map(|b| b.g * b.r[0] * b.r[1])
        .sum::<Real>()
        / p.cell.area()
}

#[test]
fn modulus_and_displacements_match_newton_relaxation() {
    for name in [
        "N16~P1e-3~0001.txt",
        "N64~P1e-3~0002.txt",
        "N128~P1e-4~0001.txt",
    ] {
        let p = read_reference(name);
        let r = linear_response(&p, &Harmonic::default(), &params()).unwrap();
        let active = network(&p);
        let mut base = p.clone();
        relax(&mut base);
        let sheared = |gamma: Real| {
            let mut q = base.clone();
            q.set_cell_affine(q.cell.sheared(gamma));
            relax(&mut q);
            q
        };
        // stress slope: central difference at γ = ±1e-7 (the quadratic term cancels)
        let h = 1e-7;
        let (qp, qm) = (sheared(h), sheared(-h));
        let slope = (sigma_xy(&qp, &active) - sigma_xy(&qm, &active)) / (2.0 * h);
        assert!(
            (slope - r.g).abs() < 1e-6 * r.g,
            "{name}: simulated {slope} vs G {}",
            r.g
        );
        let one_sided = (sigma_xy(&qp, &active) - sigma_xy(&base, &active)) / h;
        eprintln!(
            "{name}: G = {:.10}, central slope {:.10}, one-sided σxy/γ {:.10}",
            r.g, slope, one_sided
        );
        // displacements at γ = ±1e-8: relative motion, compared up to a common translation
        let h = 1e-8;
        let (qp, qm) = (sheared(h), sheared(-h));
        let mut du: Vec<[Real; 2]> = (0..p.n())
            .map(|i| {
                let (a, b) = (qp.pos(i), qm.pos(i));
                [(a[0] - b[0]) / (2.0 * h), (a[1] - b[1]) / (2.0 * h)]
            })
            .collect();
        let mut shift = [0.0; 2];
        let na = active.iter().filter(|&&a| a).count() as Real;
        for i in (0..p.n()).filter(|&i| active[i]) {
            for a in 0..2 {
                shift[a] += (du[i][a] - r.shear_velocity[i][a]) / na;
            }
        }
        let mut worst: Real = 0.0;
        let umax = r
            .shear_velocity
            .iter()
            .map(|u| u[0].hypot(u[1]))
            .fold(0.0, Real::max);
        for i in (0..p.n()).filter(|&i| active[i]) {
            for a in 0..2 {
                du[i][a] -= shift[a];
                worst = worst.max((du[i][a] - r.shear_velocity[i][a]).abs());
            }
        }
        eprintln!("{name}: max |u_sim − u_LR| = {worst:.2e} (max |u| = {umax:.3})");
        assert!(
            worst < 1e-5 * umax,
            "{name}: displacement mismatch {worst} (max |u| {umax})"
        );
    }
}

/// The reference packings whose first change is a single break: linear response names the
/// broken pair; its strain is off by the nonlinearity of the path (the paper reports a spread
/// of about 5% for N = 16), measured and bounded here.
#[test]
fn first_break_matches_reference_single_breaks() {
    let (mut total, mut pair_right, mut within_1pc, mut within_6pc, mut refined_1pc) =
        (0, 0, 0, 0, 0);
    for row in reference_rows() {
        if !(row["cc1_made"] == "0" && row["cc1_broken"] == "1") {
            continue;
        }
        total += 1;
        let p = read_reference(&row["file"]);
        let r = linear_response(&p, &Harmonic::default(), &params()).unwrap();
        let want: Vec<u32> = row["cc1_broken_pairs"]
            .split('-')
            .map(|x| x.parse().unwrap())
            .collect();
        let sim: Real = row["cc1_post_gamma"].parse().unwrap();
        let fb = r.first_break.unwrap();
        let pair_ok = fb.pair == [want[0], want[1]] && r.first_change() == Some(fb);
        let dev = (fb.strain / sim - 1.0).abs();
        eprintln!(
            "{}: predicted break {:?} at γ = {:.6e}, simulated {:?} at {:.6e} (ratio {:.5}); first make at {:?}",
            row["file"],
            fb.pair,
            fb.strain,
            want,
            sim,
            fb.strain / sim,
            r.first_make.map(|m| m.strain),
        );
        // followed along the relaxed path, the same pair's strain matches the simulation
        let refined = refine_event(&p, &Harmonic::default(), &params(), &r, fb, 20).unwrap();
        eprintln!(
            "    refined on the relaxed path: γ = {:.6e} (ratio {:.6}, {} iterations, first {})",
            refined.strain,
            refined.strain / sim,
            refined.iterations,
            refined.first
        );
        refined_1pc +=
            (pair_ok && refined.first && (refined.strain / sim - 1.0).abs() < 0.01) as usize;
        pair_right += pair_ok as usize;
        within_1pc += (pair_ok && dev < 0.01) as usize;
        within_6pc += (pair_ok && dev < 0.06) as usize;
    }
    eprintln!(
        "{total} single breaks: pair right {pair_right}, linear strain within 1% {within_1pc}, within 6% {within_6pc}; \
         refined within 1% {refined_1pc}"
    );
    assert!(total >= 10);
    assert!(
        pair_right * 10 >= total * 9,
        "{pair_right} of {total} first-break pairs predicted"
    );
    assert!(
        within_1pc * 4 >= total * 3,
        "{within_1pc} of {total} strains within 1%"
    );
    assert_eq!(within_6pc, total, "every strain within 6%");
    assert!(
        refined_1pc * 10 >= total * 9,
        "{refined_1pc} of {total} refined strains within 1%"
    );
}

#[test]
fn pair_roots() {
    // a contact separating along x: |(1.9 + γ, 0)| = 2 at γ = 0.1
    assert!((first_root([1.9, 0.0], [1.0, 0.0], 2.0).unwrap() - 0.1).abs() < 1e-15);
    // a contact approaching still breaks on the far side
    assert!((first_root([1.9, 0.0], [-1.0, 0.0], 2.0).unwrap() - 3.9).abs() < 1e-12);
    // a gap closing, a gap opening, a gap missing
    assert!((first_root([2.1, 0.0], [-1.0, 0.0], 2.0).unwrap() - 0.1).abs() < 1e-15);
    assert_eq!(first_root([2.1, 0.0], [1.0, 0.0], 2.0), None);
    assert_eq!(first_root([2.1, 0.0], [-0.01, 1.0], 2.0), None);
    assert_eq!(first_root([1.9, 0.0], [0.0, 0.0], 2.0), None);
}

#[test]
fn bad_input_gives_errors() {
    // a dilute gas: no network at all
    let cell = Cell::square(30.0).unwrap();
    let frac = (0..16)
        .map(|k| [(k % 4) as Real / 4.0, (k / 4) as Real / 4.0])
        .collect();
    let p = Packing::new(cell, frac, vec![1.0; 16], 1e-3).unwrap();
    assert!(matches!(
        linear_response(&p, &Harmonic::default(), &params()),
        Err(ResponseError::NoNetwork(0))
    ));
    // a box too small for the interaction range
    let cell = Cell::square(4.0).unwrap();
    let p = Packing::new(cell, vec![[0.0, 0.0], [0.5, 0.5]], vec![1.4, 1.4], 0.0).unwrap();
    assert!(matches!(
        linear_response(&p, &Harmonic::default(), &params()),
        Err(ResponseError::Core(_))
    ));
    // an invalid packing handed in without validation
    let mut p = read_reference("N16~P1e-3~0001.txt");
    p.frac[3][0] = Real::NAN;
    assert!(linear_response(&p, &Harmonic::default(), &params()).is_err());
}

/// A packing made at fixed box (P₀ = 0, so P ≠ P₀): the (P − P₀) terms that relate the
/// Schur complement to K and μ are exercised, and the two routes must still agree.
#[test]
fn routes_agree_away_from_the_target_pressure() {
    let p = jamkit_sim::response::benchmark_packing(256, 7).unwrap();
    let r = linear_response(&p, &Harmonic::default(), &params()).unwrap();
    assert!(
        r.pressure > 1e-3,
        "a jammed packing above φ_J: P = {}",
        r.pressure
    );
    let rel = |a: Real, b: Real| (a - b).abs() / b.abs();
    assert!(rel(r.g, r.g_stress) < 1e-8, "G {} vs {}", r.g, r.g_stress);
    assert!(
        rel(r.bulk, r.bulk_stress) < 1e-8,
        "K {} vs {}",
        r.bulk,
        r.bulk_stress
    );
    assert!(
        rel(r.pure_shear, r.pure_shear_stress) < 1e-8,
        "μ {} vs {}",
        r.pure_shear,
        r.pure_shear_stress
    );
    assert!(r.residual < 1e-10 && r.lambda_min > 0.0);
    // no listed gap makes contact below the bound; the listed first make is exact if below it
    assert!(r.make_search_bound > 0.0);
}
