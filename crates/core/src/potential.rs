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

/// The model's pair potential chosen at run time (k = 1 in both cases): harmonic, the paper's
/// model, or Hertzian. Dispatches with one `match` per pair, which the branch predictor
/// makes free; the harmonic results are bit-identical to [`Harmonic`]'s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Potential {
    /// U = ½ δ² ([`Harmonic`] with k = 1).
    #[default]
    Harmonic,
    /// U = (2/5) δ^{5/2} ([`Hertzian`] with k = 1).
    Hertzian,
}

crate::vocab::named!(Potential ("potential") {
    Harmonic = "harmonic",
    Hertzian = "hertzian",
});

impl Potential {
    /// The exponent a of U ∝ δ^a (2 harmonic, 5/2 Hertzian): the force grows as δ^(a−1).
    pub fn exponent(&self) -> Real {
        match self {
            Potential::Harmonic => 2.0,
            Potential::Hertzian => 2.5,
        }
    }
}

impl PairPotential for Potential {
    #[inline(always)]
    fn eval(&self, r: Real, d: Real) -> (Real, Real, Real) {
        match self {
            Potential::Harmonic => Harmonic { k: 1.0 }.eval(r, d),
            Potential::Hertzian => Hertzian { k: 1.0 }.eval(r, d),
        }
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
        check_derivatives(&Potential::Hertzian);
    }

    #[test]
    fn potentials_by_name_dispatch_to_their_kernels() {
        for &p in Potential::ALL {
            assert_eq!(p.as_str().parse::<Potential>(), Ok(p));
        }
        assert!("lj".parse::<Potential>().is_err());
        let (r, d) = (2.1, 2.4);
        assert_eq!(
            Potential::Harmonic.eval(r, d),
            Harmonic::default().eval(r, d)
        );
        assert_eq!(
            Potential::Hertzian.eval(r, d),
            Hertzian::default().eval(r, d)
        );
    }
}
