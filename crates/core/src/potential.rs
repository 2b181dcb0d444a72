//! Pair potentials: one scalar kernel used by energies, forces, stresses and Hessians.
//!
//! A potential is a function of the centre distance r and the contact distance d = R_i + R_j,
//! non-zero only for overlap δ = d − r > 0.

use crate::Real;

/// A finite-range repulsive pair potential U(r; d), zero for r ≥ d.
pub trait PairPotential: Sync + Send {
    /// For 0 < r ≤ d: (U, dU/dr, d²U/dr²). Units: energy k·R_s², force k·R_s, stiffness k.
    /// U and dU/dr must vanish at r = d (callers evaluate out-of-range pairs at r = d to
    /// stay branch-free); d²U/dr² there is the one-sided limit from inside.
    fn eval(&self, r: Real, d: Real) -> (Real, Real, Real);
}

/// Harmonic repulsion U = ½ k δ², δ = d − r (the paper's model).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Harmonic {
    /// Spring constant k (units of k; the model uses k = 1).
    pub k: Real,
}

impl Default for Harmonic {
    /// k = 1, the unit of stiffness.
    fn default() -> Self {
        Self { k: 1.0 }
    }
}

impl PairPotential for Harmonic {
    #[inline(always)]
    fn eval(&self, r: Real, d: Real) -> (Real, Real, Real) {
        let delta = d - r;
        (0.5 * self.k * delta * delta, -self.k * delta, self.k)
    }
}

/// Hertzian repulsion U = (2/5) k δ^{5/2}.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hertzian {
    /// Prefactor k.
    pub k: Real,
}

impl Default for Hertzian {
    fn default() -> Self {
        Self { k: 1.0 }
    }
}

impl PairPotential for Hertzian {
    #[inline(always)]
    fn eval(&self, r: Real, d: Real) -> (Real, Real, Real) {
        let delta = d - r;
        let sq = delta.sqrt();
        (
            0.4 * self.k * delta * delta * sq,
            -self.k * delta * sq,
            1.5 * self.k * sq,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives<P: PairPotential>(p: &P) {
        let d = 2.4;
        for &r in &[2.0, 2.2, 2.39] {
            let h = 1e-6;
            let (_, du, ddu) = p.eval(r, d);
            let fd1 = (p.eval(r + h, d).0 - p.eval(r - h, d).0) / (2.0 * h);
            let fd2 = (p.eval(r + h, d).1 - p.eval(r - h, d).1) / (2.0 * h);
            assert!((du - fd1).abs() < 1e-8 * du.abs().max(1e-3), "{du} {fd1}");
            assert!(
                (ddu - fd2).abs() < 1e-6 * ddu.abs().max(1e-3),
                "{ddu} {fd2}"
            );
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        check_derivatives(&Harmonic::default());
        check_derivatives(&Hertzian { k: 2.0 });
    }
}
