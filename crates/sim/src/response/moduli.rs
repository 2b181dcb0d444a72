//! Elastic constants and moduli from the solved strain responses: the Schur complement
//! C = (H_εε − H_εy·H_yy⁺·H_yε)/A (energy route) and the derivative of the Born–Huang stress
//! along the solved displacements (stress route); G, K and μ from each (definitions and units
//! in the parent module's docs).

use faer::Mat;
use jamkit_core::hessian::{HessianEntries, N_STRAIN, STRAIN_AB};
use jamkit_core::{Packing, Real};

use super::SHEAR;

/// Moduli of one packing, both routes, and the per-particle strain responses: each field is
/// the same-named field of [`super::Response`], which documents its definition and units
/// (the one place; this is moved into it field by field).
pub(super) struct Moduli {
    pub nonaffine: [Vec<[Real; 2]>; N_STRAIN],
    pub elastic: [[Real; N_STRAIN]; N_STRAIN],
    pub stress_response: [[Real; N_STRAIN]; N_STRAIN],
    pub stress: [Real; 3],
    pub pressure: Real,
    pub g: Real,
    pub g_stress: Real,
    pub bulk: Real,
    pub bulk_stress: Real,
    pub pure_shear: Real,
    pub pure_shear_stress: Real,
    pub elastic_eigenvalues: [Real; N_STRAIN],
    pub stable: bool,
}

/// The moduli of `p` from its network Hessian entries `ent` (rows `dof`, `nd` of them), the
/// mixed columns H_yε (`cols`) and the solved responses v = −H_yy⁺·H_yε (`v`, nd × 3).
pub(super) fn moduli(
    p: &Packing,
    ent: &HessianEntries,
    dof: &[Option<usize>],
    nd: usize,
    cols: &[Vec<Real>],
    v: &Mat<Real>,
) -> Moduli {
    let area = p.cell.area();
    let mut c_abs = ent.strain;
    for s1 in 0..N_STRAIN {
        for s2 in 0..N_STRAIN {
            c_abs[s1][s2] += (0..nd).map(|r| cols[s1][r] * v[(r, s2)]).sum::<Real>();
        }
    }
    let mut elastic = [[0.0; N_STRAIN]; N_STRAIN];
    for s1 in 0..N_STRAIN {
        for s2 in 0..N_STRAIN {
            elastic[s1][s2] = 0.5 * (c_abs[s1][s2] + c_abs[s2][s1]) / area;
        }
    }
    let nonaffine: [Vec<[Real; 2]>; N_STRAIN] = std::array::from_fn(|s| {
        (0..p.n())
            .map(|i| dof[i].map_or([0.0; 2], |r| [v[(r, s)], v[(r + 1, s)]]))
            .collect()
    });
    // network stress and the stress route
    let mut w = [0.0; 3];
    let mut dw = [[0.0; N_STRAIN]; N_STRAIN];
    for b in &ent.contacts {
        let r = b.r;
        for (k, &(a, c)) in STRAIN_AB.iter().enumerate() {
            w[k] += b.g * r[a] * r[c];
        }
        let rr = (r[0] * r[0] + r[1] * r[1]).sqrt();
        let n = [r[0] / rr, r[1] / rr];
        for (s, &(sa, sb)) in STRAIN_AB.iter().enumerate() {
            let (vi, vj) = (nonaffine[s][b.i as usize], nonaffine[s][b.j as usize]);
            let mut u = [vi[0] - vj[0], vi[1] - vj[1]];
            u[sa] += r[sb];
            let un = n[0] * u[0] + n[1] * u[1];
            for (k, &(a, c)) in STRAIN_AB.iter().enumerate() {
                dw[k][s] += (b.ddu - b.g) * un * n[a] * r[c] + b.g * (u[a] * r[c] + r[a] * u[c]);
            }
        }
    }
    let stress = [w[0] / area, w[1] / area, w[2] / area];
    let pressure = -0.5 * (stress[0] + stress[2]);
    let mut stress_response = [[0.0; N_STRAIN]; N_STRAIN];
    for k in 0..N_STRAIN {
        for s in 0..N_STRAIN {
            let dlna = if s == SHEAR { 0.0 } else { 1.0 };
            stress_response[k][s] = dw[k][s] / area - stress[k] * dlna;
        }
    }
    let c = &elastic;
    let sr = &stress_response;
    let dp = pressure - p.p0;
    let g = c[1][1];
    let bulk = 0.25 * (c[0][0] + 2.0 * c[0][2] + c[2][2]) + 0.5 * dp;
    let pure_shear = 0.25 * (c[0][0] - 2.0 * c[0][2] + c[2][2]) - 0.5 * dp;
    let g_stress = sr[1][1];
    let bulk_stress = 0.25 * (sr[0][0] + sr[0][2] + sr[2][0] + sr[2][2]);
    let pure_shear_stress = 0.25 * (sr[0][0] - sr[0][2] - sr[2][0] + sr[2][2]);
    let elastic_eigenvalues = sym3_eigenvalues(&elastic);
    let stable = sym3_positive_definite(&elastic);
    Moduli {
        nonaffine,
        elastic,
        stress_response,
        stress,
        pressure,
        g,
        g_stress,
        bulk,
        bulk_stress,
        pure_shear,
        pure_shear_stress,
        elastic_eigenvalues,
        stable,
    }
}

/// Symmetric 3×3 eigenvalues, ascending (closed form, trigonometric method).
fn sym3_eigenvalues(m: &[[Real; 3]; 3]) -> [Real; 3] {
    let p1 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
    let q = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    if p1 == 0.0 {
        let mut d = [m[0][0], m[1][1], m[2][2]];
        d.sort_by(|a, b| a.total_cmp(b));
        return d;
    }
    let p2 = (m[0][0] - q).powi(2) + (m[1][1] - q).powi(2) + (m[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = |i: usize, j: usize| (m[i][j] - if i == j { q } else { 0.0 }) / p;
    let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
        - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
        + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let e2 = 3.0 * q - e1 - e3;
    [e3, e2, e1]
}

/// Whether a symmetric 3×3 matrix is positive definite (Sylvester's criterion via Cholesky).
fn sym3_positive_definite(m: &[[Real; 3]; 3]) -> bool {
    let l00 = m[0][0];
    if !(l00 > 0.0) {
        return false;
    }
    let l10 = m[1][0] / l00.sqrt();
    let l20 = m[2][0] / l00.sqrt();
    let d1 = m[1][1] - l10 * l10;
    if !(d1 > 0.0) {
        return false;
    }
    let l21 = (m[2][1] - l20 * l10) / d1.sqrt();
    m[2][2] - l20 * l20 - l21 * l21 > 0.0
}
