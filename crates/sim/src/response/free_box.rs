//! The box's part of the linear response to simple shear under a shear boundary
//! ([`crate::Boundary`]): per unit ε_xy the free box directions (compression (1, 0, 1) at fixed
//! pressure, pure shear (1, 0, −1) at fixed τ) take the amplitudes that keep their linearised
//! conditions (the rows of [`crate::boundary`]'s module docs, with the relaxed elastic
//! constants C and the pre-stress terms), so that the strain per unit ε_xy is
//! e = (0, 1, 0) + Σ x_k·f_k. The particles' non-affine response is then Σ_s e_s·v_s
//! ([`super::Response::nonaffine`]), and a pair vector moves as ε(e)·r + v_i − v_j.
//! At fixed area e = (0, 1, 0) exactly.

use crate::Boundary;
use jamkit_core::Real;

/// The strain e = (ε_xx, ε_xy, ε_yy) per unit simple-shear strain ε_xy of a state with elastic
/// constants `c` (k, enthalpy at `p0`) and stress `stress` ([σxx, σxy, σyy], k) when the box
/// relaxes under `boundary` (module docs); dimensionless. Non-finite if the free block is
/// singular.
pub fn box_shear_strain(
    boundary: Boundary,
    c: &[[Real; 3]; 3],
    stress: [Real; 3],
    p0: Real,
) -> [Real; 3] {
    let shear = [0.0, 1.0, 0.0];
    if boundary.free_dofs() == 0 {
        return shear;
    }
    let row_p = |e: [Real; 3]| conditions(c, stress, p0, e)[0];
    let row_tau = |e: [Real; 3]| conditions(c, stress, p0, e)[1];
    let compression = [1.0, 0.0, 1.0];
    let pure = [1.0, 0.0, -1.0];
    let (xp, xt) = match (boundary.free_area(), boundary.free_aspect()) {
        (true, false) => (-row_p(shear) / row_p(compression), 0.0),
        (false, true) => (0.0, -row_tau(shear) / row_tau(pure)),
        _ => {
            let m = [
                [row_p(compression), row_p(pure)],
                [row_tau(compression), row_tau(pure)],
            ];
            let b = [-row_p(shear), -row_tau(shear)];
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            (
                (b[0] * m[1][1] - m[0][1] * b[1]) / det,
                (m[0][0] * b[1] - m[1][0] * b[0]) / det,
            )
        }
    };
    [xp + xt, 1.0, xp - xt]
}

/// The linearised box conditions per unit area A₀ along a box strain `e` = (ε_xx, ε_xy, ε_yy):
/// the change of the pressure condition and of the deviatoric-stress condition (k), each zero
/// along a strain the boundary allows when that condition is imposed.
fn conditions(c: &[[Real; 3]; 3], stress: [Real; 3], p0: Real, e: [Real; 3]) -> [Real; 2] {
    let [sxx, sxy, syy] = stress;
    let dot = |row: usize| c[row][0] * e[0] + c[row][1] * e[1] + c[row][2] * e[2];
    [
        dot(0) + dot(2) + p0 * (e[0] + e[2]) + sxx * e[0] + syy * e[2] + sxy * e[1],
        dot(0) - dot(2) + (p0 + syy) * e[0] - (p0 + sxx) * e[2] + sxy * e[1],
    ]
}

/// The particles' non-affine velocities along a box strain `e` (per unit ε_xy): v_i = Σ_s
/// e_s·v_s,i from the non-affine displacements per unit strain of (ε_xx, ε_xy, ε_yy)
/// (Cartesian, R_s; zero for rattlers).
pub fn nonaffine_along(e: [Real; 3], nonaffine: &[Vec<[Real; 2]>; 3]) -> Vec<[Real; 2]> {
    (0..nonaffine[0].len())
        .map(|i| {
            let mut v = [0.0; 2];
            for (s, es) in e.iter().enumerate() {
                v[0] += es * nonaffine[s][i][0];
                v[1] += es * nonaffine[s][i][1];
            }
            v
        })
        .collect()
}

/// dσ_xy/dγ (k) along the box strain `e` of a state with elastic constants `c` and stress
/// `stress`: the σ_xy row of the linearised stress, with its pre-stress term.
pub(crate) fn shear_stress_rate(c: &[[Real; 3]; 3], stress: [Real; 3], e: [Real; 3]) -> Real {
    c[1][0] * e[0] + c[1][1] * e[1] + c[1][2] * e[2] - stress[1] * e[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strain_holds_the_conditions_and_gives_the_boundary_modulus() {
        let c = [[2.0, 0.3, 0.7], [0.3, 0.5, -0.2], [0.7, -0.2, 1.6]];
        let s = [-1e-3, 2e-4, -1.2e-3];
        let p0 = 1.1e-3;
        for &b in Boundary::ALL {
            let e = box_shear_strain(b, &c, s, p0);
            assert_eq!(e[1], 1.0);
            // the imposed conditions hold along e
            let [dp, dtau] = conditions(&c, s, p0, e);
            if b.free_area() {
                assert!(dp.abs() < 1e-14, "{b}: pressure condition {dp}");
            }
            if b.free_aspect() {
                assert!(dtau.abs() < 1e-14, "{b}: τ condition {dtau}");
            }
            if !b.free_area() && !b.free_aspect() {
                assert_eq!(e, [0.0, 1.0, 0.0]);
            }
            if !b.free_aspect() {
                assert_eq!(e[0], e[2], "{b}: no pure shear");
            }
            if !b.free_area() {
                assert_eq!(e[0], -e[2], "{b}: no compression");
            }
            if b.free_dofs() > 0 {
                assert!(e[0].abs() > 1e-6, "{b}: the box moves");
            }
        }
    }
}
