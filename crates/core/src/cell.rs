//! The periodic simulation box.
//!
//! A lower-triangular cell with lattice vectors L1 = (Lxx, 0) and L2 = (Lyx, Lyy). As a matrix
//! acting on fractional coordinates, h = [[Lxx, Lyx], [0, Lyy]], x = h·s. Area A = Lxx·Lyy.
//!
//! Simple shear by γ (the geometric strain of the design guide) maps Lyx → Lyx + γ·Lyy at fixed
//! Lxx and Lyy. The reference code (JamBashBulk) parametrises the same box by
//! L = √A, α = Lyx/L and δ = √(Lyy/Lxx) − 1; its strain is Δα = (1+δ)·γ.

use crate::{CoreError, Real};

/// A lower-triangular periodic box. All lengths in units of the small radius R_s.
///
/// The fields are private so that every `Cell` holds its invariant: all entries finite,
/// Lxx > 0 and Lyy > 0. [`Cell::new`] checks it; [`Cell::deformed`] checks it again;
/// [`Cell::sheared`] keeps it for any finite strain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Length of L1 along x (R_s).
    lxx: Real,
    /// x-component of L2, the tilt (R_s).
    lyx: Real,
    /// y-component of L2 (R_s).
    lyy: Real,
}

/// The inverse box matrix h⁻¹ = [[1/Lxx, −Lyx/(Lxx·Lyy)], [0, 1/Lyy]] (1/R_s), which maps
/// Cartesian displacements to fractional ones; made by [`Cell::inverse`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellInverse {
    ixx: Real,
    ixy: Real,
    iyy: Real,
}

impl CellInverse {
    /// The fractional displacement of the Cartesian displacement t·v (t dimensionless or a
    /// time step, v in R_s or R_s per unit t): [t·(v_x/Lxx − v_y·Lyx/(Lxx·Lyy)), t·v_y/Lyy].
    /// The arithmetic is fixed (t multiplies last in x, first in y), so minimisers that step
    /// with it are reproducible bit for bit.
    #[inline]
    pub fn frac_step(&self, t: Real, v: [Real; 2]) -> [Real; 2] {
        [t * (self.ixx * v[0] + self.ixy * v[1]), t * self.iyy * v[1]]
    }
}

impl Cell {
    /// A checked box: all entries finite, Lxx and Lyy positive.
    pub fn new(lxx: Real, lyx: Real, lyy: Real) -> Result<Self, CoreError> {
        if !(lxx.is_finite() && lyx.is_finite() && lyy.is_finite()) {
            return Err(CoreError::InvalidCell(format!(
                "entries must be finite (Lxx = {lxx}, Lyx = {lyx}, Lyy = {lyy})"
            )));
        }
        if lxx <= 0.0 || lyy <= 0.0 {
            return Err(CoreError::InvalidCell(format!(
                "Lxx and Lyy must be positive (Lxx = {lxx}, Lyy = {lyy})"
            )));
        }
        Ok(Self { lxx, lyx, lyy })
    }

    /// Length of L1 along x, Lxx (R_s; positive).
    #[inline]
    pub fn lxx(&self) -> Real {
        self.lxx
    }

    /// x-component of L2, the tilt Lyx (R_s; finite).
    #[inline]
    pub fn lyx(&self) -> Real {
        self.lyx
    }

    /// y-component of L2, Lyy (R_s; positive).
    #[inline]
    pub fn lyy(&self) -> Real {
        self.lyy
    }

    /// The inverse box matrix h⁻¹, for stepping fractional coordinates by Cartesian
    /// displacements (see [`CellInverse::frac_step`]).
    #[inline]
    pub fn inverse(&self) -> CellInverse {
        let (ixx, iyy) = (1.0 / self.lxx, 1.0 / self.lyy);
        CellInverse {
            ixx,
            ixy: -self.lyx * ixx * iyy,
            iyy,
        }
    }

    /// A square box of edge `l`.
    pub fn square(l: Real) -> Result<Self, CoreError> {
        Self::new(l, 0.0, l)
    }

    /// The box from the reference code's parameters L = √A, α = Lyx/L, δ = √(Lyy/Lxx) − 1.
    pub fn from_reference(l: Real, alpha: Real, delta: Real) -> Result<Self, CoreError> {
        Self::new(l / (1.0 + delta), alpha * l, l * (1.0 + delta))
    }

    /// Area A = Lxx·Lyy (R_s²).
    #[inline]
    pub fn area(&self) -> Real {
        self.lxx * self.lyy
    }

    /// Reference-code box size L = √A (R_s).
    pub fn l(&self) -> Real {
        self.area().sqrt()
    }

    /// Reference-code shear parameter α = Lyx / L (dimensionless).
    pub fn alpha(&self) -> Real {
        self.lyx / self.l()
    }

    /// Reference-code aspect parameter δ = √(Lyy/Lxx) − 1 (dimensionless).
    pub fn delta(&self) -> Real {
        (self.lyy / self.lxx).sqrt() - 1.0
    }

    /// Cartesian position of fractional coordinates `s` (R_s).
    #[inline]
    pub fn to_cart(&self, s: [Real; 2]) -> [Real; 2] {
        [self.lxx * s[0] + self.lyx * s[1], self.lyy * s[1]]
    }

    /// Fractional coordinates of a Cartesian position.
    #[inline]
    pub fn to_frac(&self, x: [Real; 2]) -> [Real; 2] {
        let sy = x[1] / self.lyy;
        [(x[0] - self.lyx * sy) / self.lxx, sy]
    }

    /// The nearest-image shift n (integers stored as reals) for a fractional separation `ds`,
    /// so that h·(ds + n) is the shortest image whenever that image is shorter than half of
    /// both Lxx and Lyy. Rounds y first, then x in the tilted frame, so it holds at any tilt.
    #[inline]
    pub fn min_image_shift(&self, ds: [Real; 2]) -> [Real; 2] {
        let ny = -ds[1].round();
        let dx = ds[0] + (ds[1] + ny) * self.lyx / self.lxx;
        [-dx.round(), ny]
    }

    /// The nearest-image Cartesian separation for fractional separation `ds` (R_s).
    #[inline]
    pub fn min_image(&self, ds: [Real; 2]) -> [Real; 2] {
        let n = self.min_image_shift(ds);
        self.to_cart([ds[0] + n[0], ds[1] + n[1]])
    }

    /// The box after simple shear by geometric strain γ: Lyx → Lyx + γ·Lyy. γ must be
    /// finite (every caller passes a validated strain; checked in debug builds), which keeps
    /// the box's invariant.
    pub fn sheared(&self, gamma: Real) -> Self {
        let lyx = self.lyx + gamma * self.lyy;
        debug_assert!(
            lyx.is_finite(),
            "shear strain {gamma} gives a non-finite tilt"
        );
        Self { lyx, ..*self }
    }

    /// The box (I + ε)·h for a small upper-triangular strain ε = [[exx, exy], [0, eyy]],
    /// which keeps the cell lower-triangular. `eps = [exx, exy, eyy]`. An error if the result
    /// is not a valid box (a non-finite entry, or Lxx or Lyy not positive: a minimiser's step
    /// that went too far).
    pub fn deformed(&self, eps: [Real; 3]) -> Result<Self, CoreError> {
        Self::new(
            (1.0 + eps[0]) * self.lxx,
            (1.0 + eps[0]) * self.lyx + eps[1] * self.lyy,
            (1.0 + eps[2]) * self.lyy,
        )
    }

    /// Smallest singular value of the deformation F = h·h_ref⁻¹ taking `reference` to `self`.
    /// Distances shrink at most by this factor under an affine map.
    pub fn min_stretch_from(&self, reference: &Cell) -> Real {
        // F = h h_r^{-1}, both upper-triangular as matrices.
        let a = self.lxx / reference.lxx;
        let d = self.lyy / reference.lyy;
        let b = (self.lyx - a * reference.lyx) / reference.lyy;
        let fro2 = a * a + b * b + d * d;
        let det = a * d;
        let disc = (fro2 * fro2 - 4.0 * det * det).max(0.0).sqrt();
        (0.5 * (fro2 - disc)).max(0.0).sqrt()
    }

    /// Shortest distance between the two pairs of opposite edges: Lyy (between the lines along
    /// L1) and Lxx·Lyy/|L2| (between the lines along L2) (R_s).
    pub fn min_width(&self) -> Real {
        let l2 = (self.lyx * self.lyx + self.lyy * self.lyy).sqrt();
        self.lyy.min(self.area() / l2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_parameters_round_trip() {
        let c = Cell::from_reference(9.55, 0.0066, 0.00157).unwrap();
        assert!((c.l() - 9.55).abs() < 1e-12);
        assert!((c.alpha() - 0.0066).abs() < 1e-15);
        assert!((c.delta() - 0.00157).abs() < 1e-14);
    }

    #[test]
    fn frac_cart_round_trip_and_min_image_any_tilt() {
        for &tilt in &[-7.3, -0.5, 0.0, 0.3, 12.0] {
            let c = Cell::new(8.0, tilt, 9.0).unwrap();
            let x = [1.25, -3.5];
            let s = c.to_frac(x);
            let y = c.to_cart(s);
            assert!((x[0] - y[0]).abs() < 1e-12 && (x[1] - y[1]).abs() < 1e-12);
            // a short vector plus any lattice vector maps back to itself
            let short = [0.7, -1.1];
            let ss = c.to_frac(short);
            for n1 in -3..=3 {
                for n2 in -3..=3 {
                    let ds = [ss[0] + n1 as f64, ss[1] + n2 as f64];
                    let r = c.min_image(ds);
                    assert!((r[0] - short[0]).abs() < 1e-9 && (r[1] - short[1]).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn inverse_undoes_the_box_and_bad_boxes_are_refused() {
        let c = Cell::new(8.0, -2.5, 9.5).unwrap();
        let v = [1.25, -3.5];
        let s = c.inverse().frac_step(0.5, v);
        let x = c.to_cart(s);
        assert!((x[0] - 0.5 * v[0]).abs() < 1e-15 && (x[1] - 0.5 * v[1]).abs() < 1e-15);
        let t = c.to_frac([0.5 * v[0], 0.5 * v[1]]);
        assert!((s[0] - t[0]).abs() < 1e-16 && (s[1] - t[1]).abs() < 1e-16);
        assert!(Cell::new(0.0, 0.0, 1.0).is_err());
        assert!(Cell::new(1.0, f64::NAN, 1.0).is_err());
        assert!(c.deformed([-1.0, 0.0, 0.0]).is_err());
        assert!(c.deformed([0.0, f64::INFINITY, 0.0]).is_err());
        let d = c.deformed([1e-3, 2e-3, -1e-3]).unwrap();
        assert_eq!((d.lxx(), d.lyy()), (8.0 * 1.001, 9.5 * 0.999));
    }

    #[test]
    fn min_stretch_of_shear_and_rotation_free_scaling() {
        let c = Cell::new(10.0, 1.0, 10.0).unwrap();
        assert!((c.min_stretch_from(&c) - 1.0).abs() < 1e-14);
        let scaled = Cell::new(9.0, 0.9, 9.0).unwrap();
        assert!((scaled.min_stretch_from(&c) - 0.9).abs() < 1e-14);
        let g = 1e-2;
        let s = c.sheared(g).min_stretch_from(&c);
        // singular values of [[1, g], [0, 1]]: sqrt(1 + g²/2 ± g sqrt(1 + g²/4))
        let expect = (1.0 + g * g / 2.0 - g * (1.0 + g * g / 4.0).sqrt()).sqrt();
        assert!((s - expect).abs() < 1e-14);
    }
}
