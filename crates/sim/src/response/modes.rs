//! Dense eigenmodes of small packings: the particle Hessian and the extended enthalpy
//! Hessian (box rows scaled to units of length), with their zero-mode counts.

use faer::{Mat, Side};
use jamkit_core::hessian::{dof_map, hessian_entries, N_STRAIN};
use jamkit_core::{contacts, rattler_analysis, NeighborList, Packing, PairPotential, Real};

use super::ResponseError;

/// Dense eigen-decomposition of the Hessian of a small packing (rattlers removed).
#[derive(Clone, Debug)]
pub struct Modes {
    /// Particle index of each pair of rows of the eigenvectors (the non-rattlers, ascending).
    pub particles: Vec<u32>,
    /// Eigenvalues of the particle Hessian H_yy, ascending (k).
    pub values: Vec<Real>,
    /// Its orthonormal eigenvectors as columns; rows (x, y) of each non-rattler in turn.
    pub vectors: Mat<Real>,
    /// Number of eigenvalues of H_yy with |λ| ≤ [`ZERO_MODE_TOLERANCE`]·λ_max.
    pub zero_modes: usize,
    /// Eigenvalues of the extended enthalpy Hessian with the strain rows and columns scaled
    /// by 1/L (box coordinates L·ε, units of length, so all entries are in k), ascending.
    pub extended_values: Vec<Real>,
    /// Zero modes of the extended Hessian (2 for a stable ε_all^+ packing).
    pub extended_zero_modes: usize,
}

/// Relative size below which an eigenvalue counts as a zero mode.
pub const ZERO_MODE_TOLERANCE: Real = 1e-10;

/// Dense eigenmodes of the Hessian of `p` without its rattlers. Refuses systems with more than
/// `max_dof` particle coordinates (dense EVD costs O(dof³); a few thousand is fine).
pub fn dense_modes<P: PairPotential>(
    p: &Packing,
    pot: &P,
    max_dof: usize,
) -> Result<Modes, ResponseError> {
    p.validate()?;
    let d_max = 2.0 * p.max_radius();
    let half = 0.5 * p.cell.lxx().min(p.cell.lyy());
    let mut nl = NeighborList::new((0.999 * (half - d_max)).clamp(0.0, 0.3));
    nl.build(p)?;
    let ra = rattler_analysis(p.n(), &contacts(p, &nl));
    let active: Vec<bool> = ra.rattler.iter().map(|&r| !r).collect();
    let (dof, nd) = dof_map(&active);
    if nd < 4 {
        return Err(ResponseError::NoNetwork(nd / 2));
    }
    if nd > max_dof {
        return Err(ResponseError::TooLarge {
            dof: nd,
            limit: max_dof,
        });
    }
    let ent = hessian_entries(p, &nl, pot, Some(&active));
    let m = nd + N_STRAIN;
    let h = ent.dense(&dof, nd);
    let inv_l = 1.0 / p.cell.l();
    let scale = |r: usize| if r < nd { 1.0 } else { inv_l };
    let ext = Mat::<Real>::from_fn(m, m, |r, c| h[r * m + c] * scale(r) * scale(c));
    let hyy = ext.submatrix(0, 0, nd, nd).to_owned();
    let evd = hyy
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ResponseError::Solver(format!("dense eigen-decomposition: {e:?}")))?;
    let values: Vec<Real> = (0..nd).map(|k| evd.S()[k]).collect();
    let extended_values = ext
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| ResponseError::Solver(format!("dense eigenvalues: {e:?}")))?;
    let count = |v: &[Real]| {
        let lmax = v.iter().fold(0.0 as Real, |a, x| a.max(x.abs()));
        v.iter()
            .filter(|x| x.abs() <= ZERO_MODE_TOLERANCE * lmax)
            .count()
    };
    Ok(Modes {
        particles: (0..p.n() as u32).filter(|&i| active[i as usize]).collect(),
        zero_modes: count(&values),
        extended_zero_modes: count(&extended_values),
        values,
        vectors: evd.U().to_owned(),
        extended_values,
    })
}
