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
}
