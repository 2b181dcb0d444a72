//! Shear under the four boundary conditions: the relaxer holds its stresses, and the
//! finite-difference shear modulus at small strain matches the linear-response modulus of
//! that boundary condition (the Schur complement over the free box directions).

use jamkit_core::Real;
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::response::{linear_response, ResponseParams};
use jamkit_sim::shear::{ShearParams, ShearPath, StrainUnits};
use jamkit_sim::Boundary;

/// Central-difference slope of σxy at ±γ from the relaxed start, and the LR modulus, for each
/// boundary; also checks the held stresses at every relaxed state.
fn fd_vs_lr(n: usize, p0: Real, seed: u64, gamma: Real, rel_tol: Real) {
    let made = create(&CreateParams::new(n, p0, seed, 0)).unwrap().packing;
    let mut report = Vec::new();
    for b in Boundary::ALL {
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
