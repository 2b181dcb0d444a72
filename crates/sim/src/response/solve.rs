//! The pinned, factorised particle Hessian: a sparse supernodal LLᵀ (faer, AMD ordering) of
//! H_yy with the first particle pinned, projected so that it solves H_yy·x = b in the
//! Moore–Penrose sense; the residual check's matrix-free product; the rigidity estimate
//! (inverse iteration for the lowest non-zero eigenvalue, Gershgorin for the largest).

use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use jamkit_core::hessian::HessianEntries;
use jamkit_core::Real;

use super::ResponseError;

/// The pinned, factorised particle Hessian H_yy of the non-rattlers.
///
/// Solves H_yy·x = b in the Moore–Penrose sense for right-hand sides with zero net force.
pub struct ParticleSolver {
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
    values: Vec<Real>,
    n_dof: usize,
    par: Par,
}

impl ParticleSolver {
    /// Factorise the particle block of `ent` over the rows of `dof` (n_dof rows), pinning the
    /// first two rows. Returns the solver and the symbolic and numeric times (s).
    pub fn new(
        ent: &HessianEntries,
        dof: &[Option<usize>],
        n_dof: usize,
        par: Par,
    ) -> Result<(Self, f64, f64), ResponseError> {
        let m = n_dof - 2;
        let mut trip = Vec::with_capacity(10 * ent.contacts.len() + m);
        ent.for_each_particle_entry(dof, |r, c, v| {
            if r >= 2 && c >= 2 && r >= c {
                trip.push(Triplet::new(r - 2, c - 2, v));
            }
        });
        let h = SparseColMat::<usize, Real>::try_new_from_triplets(m, m, &trip)
            .map_err(|e| ResponseError::Solver(format!("assembly: {e:?}")))?;
        drop(trip);
        let t = Instant::now();
        let symbolic = factorize_symbolic_cholesky(
            h.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| ResponseError::Solver(format!("symbolic analysis: {e:?}")))?;
        let t_sym = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut values = vec![0.0; symbolic.len_val()];
        let mut buf =
            MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<Real>(par, Default::default()));
        symbolic
            .factorize_numeric_llt(
                &mut values,
                h.as_ref(),
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .map_err(|e| {
                ResponseError::NotRigid(format!(
                    "the pinned particle Hessian is not positive definite ({e:?}): a floppy mode besides the translations"
                ))
            })?;
        let t_num = t.elapsed().as_secs_f64();
        Ok((
            Self {
                symbolic,
                values,
                n_dof,
                par,
            },
            t_sym,
            t_num,
        ))
    }

    /// Solve for the columns of `rhs` (n_dof × k) in place: each column is projected to zero
    /// net force, solved with the first particle pinned, and shifted to zero mean displacement.
    pub fn solve_in_place(&self, rhs: &mut Mat<Real>) {
        let (n, k) = (self.n_dof, rhs.ncols());
        let np = (n / 2) as Real;
        for c in 0..k {
            for a in 0..2 {
                let mean = (0..n / 2).map(|p| rhs[(2 * p + a, c)]).sum::<Real>() / np;
                for p in 0..n / 2 {
                    rhs[(2 * p + a, c)] -= mean;
                }
            }
        }
        let mut red = Mat::<Real>::from_fn(n - 2, k, |r, c| rhs[(r + 2, c)]);
        let llt = faer::sparse::linalg::cholesky::LltRef::new(&self.symbolic, &self.values);
        let mut buf = MemBuffer::new(self.symbolic.solve_in_place_scratch::<Real>(k, self.par));
        llt.solve_in_place_with_conj(Conj::No, red.as_mut(), self.par, MemStack::new(&mut buf));
        for c in 0..k {
            rhs[(0, c)] = 0.0;
            rhs[(1, c)] = 0.0;
            for r in 0..n - 2 {
                rhs[(r + 2, c)] = red[(r, c)];
            }
            for a in 0..2 {
                let mean = (0..n / 2).map(|p| rhs[(2 * p + a, c)]).sum::<Real>() / np;
                for p in 0..n / 2 {
                    rhs[(2 * p + a, c)] -= mean;
                }
            }
        }
    }
}

/// y = H_yy·x for the particle block, straight from the contact blocks.
pub(super) fn apply_particle_block(
    ent: &HessianEntries,
    dof: &[Option<usize>],
    x: &[Real],
    y: &mut [Real],
) {
    y.iter_mut().for_each(|v| *v = 0.0);
    for b in &ent.contacts {
        let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
            continue;
        };
        let d = [x[ri] - x[rj], x[ri + 1] - x[rj + 1]];
        for a in 0..2 {
            let f = b.k[a][0] * d[0] + b.k[a][1] * d[1];
            y[ri + a] += f;
            y[rj + a] -= f;
        }
    }
}

pub(super) fn norm(v: &[Real]) -> Real {
    v.iter().map(|x| x * x).sum::<Real>().sqrt()
}

/// Inverse iteration on the projected H_yy⁺ (8 steps from a fixed pseudo-random start):
/// returns (an upper bound on the lowest non-zero eigenvalue, the Gershgorin bound on the
/// largest). A spurious near-zero mode dominates H⁺ by orders of magnitude and shows at once.
pub(super) fn rigidity_estimate(
    ent: &HessianEntries,
    dof: &[Option<usize>],
    nd: usize,
    solver: &ParticleSolver,
) -> (Real, Real) {
    let mut row_abs = vec![0.0; nd];
    for b in &ent.contacts {
        let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
            continue;
        };
        for a in 0..2 {
            let s = 2.0 * (b.k[a][0].abs() + b.k[a][1].abs());
            row_abs[ri + a] += s;
            row_abs[rj + a] += s;
        }
    }
    let lmax = row_abs.iter().cloned().fold(0.0, Real::max);
    // a deterministic, non-symmetric start vector (splitmix-style hash of the row)
    let mut x = Mat::<Real>::from_fn(nd, 1, |r, _| {
        let mut z = (r as u64)
            .wrapping_add(0x9E37_79B9_7F4A_7C15)
            .wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z ^= z >> 31;
        (z % 1_000_003) as Real / 1_000_003.0 - 0.5
    });
    let mut lambda = Real::INFINITY;
    for _ in 0..8 {
        let n0 = x.col(0).iter().map(|v| v * v).sum::<Real>().sqrt();
        if !(n0 > 0.0) {
            break;
        }
        x.col_mut(0).iter_mut().for_each(|v| *v /= n0);
        solver.solve_in_place(&mut x);
        let n1 = x.col(0).iter().map(|v| v * v).sum::<Real>().sqrt();
        lambda = 1.0 / n1;
    }
    (lambda, lmax)
}
