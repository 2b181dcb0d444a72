//! The packing: plain state data (box, particle positions, radii, target pressure).

use crate::{Cell, CoreError, Real, R_LARGE, R_SMALL};

/// N disks in a periodic box. Positions are fractional coordinates (x = h·s); they are not
/// required to lie in [0, 1): algorithms leave them unwrapped between neighbour-list rebuilds
/// and writers wrap them.
#[derive(Clone, Debug, PartialEq)]
pub struct Packing {
    /// The periodic box.
    pub cell: Cell,
    /// Fractional coordinates of the disk centres.
    pub frac: Vec<[Real; 2]>,
    /// Disk radii (R_s).
    pub radii: Vec<Real>,
    /// Target pressure P0 of the enthalpy H = U + P0·A (units k): the pressure the packing was
    /// made at. Zero for a packing made at fixed box.
    pub p0: Real,
}

impl Packing {
    /// A checked packing: matching lengths, at least two disks, finite positions, positive
    /// finite radii, finite non-negative P0.
    pub fn new(
        cell: Cell,
        frac: Vec<[Real; 2]>,
        radii: Vec<Real>,
        p0: Real,
    ) -> Result<Self, CoreError> {
        let p = Self {
            cell,
            frac,
            radii,
            p0,
        };
        p.validate()?;
        Ok(p)
    }

    /// Checks the invariants listed at [`Packing::new`].
    pub fn validate(&self) -> Result<(), CoreError> {
        // the box holds its own invariant (`Cell`'s fields are private)
        if self.frac.len() != self.radii.len() {
            return Err(CoreError::InvalidPacking(format!(
                "{} positions but {} radii",
                self.frac.len(),
                self.radii.len()
            )));
        }
        if self.frac.len() < 2 {
            return Err(CoreError::InvalidPacking(format!(
                "{} particles; need at least 2",
                self.frac.len()
            )));
        }
        for (i, s) in self.frac.iter().enumerate() {
            if !(s[0].is_finite() && s[1].is_finite()) {
                return Err(CoreError::InvalidPacking(format!(
                    "particle {i}: position not finite"
                )));
            }
        }
        for (i, &r) in self.radii.iter().enumerate() {
            if !(r.is_finite() && r > 0.0) {
                return Err(CoreError::InvalidPacking(format!(
                    "particle {i}: radius {r} must be positive and finite"
                )));
            }
        }
        if !(self.p0.is_finite() && self.p0 >= 0.0) {
            return Err(CoreError::InvalidPacking(format!(
                "target pressure P0 = {} must be finite and >= 0",
                self.p0
            )));
        }
        Ok(())
    }

    /// Number of disks.
    #[inline]
    pub fn n(&self) -> usize {
        self.frac.len()
    }

    /// The paper's bidisperse radii: the first N/2 disks small (R_s = 1), the rest large (1.4).
    pub fn bidisperse_radii(n: usize) -> Vec<Real> {
        (0..n)
            .map(|i| if i < n / 2 { R_SMALL } else { R_LARGE })
            .collect()
    }

    /// Total disk area Σ π R_i² (R_s²).
    pub fn disk_area(&self) -> Real {
        self.radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum()
    }

    /// Packing fraction φ = Σ π R_i² / A.
    pub fn phi(&self) -> Real {
        self.disk_area() / self.cell.area()
    }

    /// Largest radius (R_s).
    pub fn max_radius(&self) -> Real {
        self.radii.iter().cloned().fold(0.0, Real::max)
    }

    /// Cartesian position of particle `i` in the current box (R_s).
    #[inline]
    pub fn pos(&self, i: usize) -> [Real; 2] {
        self.cell.to_cart(self.frac[i])
    }

    /// Positions wrapped into [0, 1) fractional coordinates (a periodic image of the same state).
    pub fn wrap(&mut self) {
        for s in &mut self.frac {
            s[0] -= s[0].floor();
            s[1] -= s[1].floor();
            // floor can leave exactly 1.0 through rounding of tiny negatives
            if s[0] >= 1.0 {
                s[0] -= 1.0;
            }
            if s[1] >= 1.0 {
                s[1] -= 1.0;
            }
        }
    }

    /// Replace the box and keep fractional coordinates: an affine deformation of the packing.
    pub fn set_cell_affine(&mut self, cell: Cell) {
        self.cell = cell;
    }

    /// Replace the box and keep Cartesian positions fixed (non-affine).
    pub fn set_cell_fixed_positions(&mut self, cell: Cell) {
        let old = self.cell;
        for s in &mut self.frac {
            *s = cell.to_frac(old.to_cart(*s));
        }
        self.cell = cell;
    }

    /// Largest distance (R_s) between a particle's place in `self` and in `other` once the
    /// mean translation of the compared particles is removed (nearest image, Cartesian in
    /// `self`'s box): how far two relaxations of one packing ended apart. Particles with
    /// `skip[i]` (e.g. rattlers, whose place is arbitrary) are left out; 0 if none is compared,
    /// infinite if the particle counts differ. The boxes are not compared.
    pub fn max_displacement_from(&self, other: &Packing, skip: &[bool]) -> Real {
        if self.n() != other.n() {
            return Real::INFINITY;
        }
        let ds: Vec<[Real; 2]> = (0..self.n())
            .filter(|&i| !skip.get(i).copied().unwrap_or(false))
            .map(|i| {
                let d = [
                    self.frac[i][0] - other.frac[i][0],
                    self.frac[i][1] - other.frac[i][1],
                ];
                self.cell
                    .to_cart([d[0] - d[0].round(), d[1] - d[1].round()])
            })
            .collect();
        let k = ds.len().max(1) as Real;
        let mean = ds
            .iter()
            .fold([0.0, 0.0], |m, d| [m[0] + d[0] / k, m[1] + d[1] / k]);
        ds.iter()
            .map(|d| (d[0] - mean[0]).hypot(d[1] - mean[1]))
            .fold(0.0, Real::max)
    }
}

#[cfg(test)]
mod displacement_tests {
    use super::*;
    use crate::Cell;

    #[test]
    fn displacement_ignores_translation_and_skipped_particles() {
        let cell = Cell::new(5.0, 0.5, 4.0).unwrap();
        let frac = vec![[0.1, 0.2], [0.6, 0.3], [0.4, 0.9], [0.95, 0.5]];
        let a = Packing::new(cell, frac.clone(), vec![1.0; 4], 1e-3).unwrap();
        // a translation across the periodic boundary: no displacement
        let shifted: Vec<[Real; 2]> = frac.iter().map(|s| [s[0] + 0.3, s[1] - 0.45]).collect();
        let mut b = Packing::new(cell, shifted, vec![1.0; 4], 1e-3).unwrap();
        b.wrap();
        assert!(a.max_displacement_from(&b, &[]) < 1e-12);
        // one particle moved by (0.2, 0) in Cartesian units: it ends 0.2·(1 − 1/4) from the
        // others' mean
        let mut c = a.clone();
        c.frac[3] = cell.to_frac([a.pos(3)[0] + 0.2, a.pos(3)[1]]);
        assert!((a.max_displacement_from(&c, &[]) - 0.15).abs() < 1e-12);
        // skipped, it does not count
        assert!(a.max_displacement_from(&c, &[false, false, false, true]) < 1e-12);
        let d = Packing::new(cell, frac[..2].to_vec(), vec![1.0; 2], 1e-3).unwrap();
        assert_eq!(a.max_displacement_from(&d, &[]), Real::INFINITY);
    }
}
