//! Newton relaxation of the particles at fixed box, for quasistatic protocols.
//!
//! Quasistatic shear relaxes a packing that is already at a minimum after a tiny affine
//! strain. FIRE needs thousands of iterations to bring the force residual from ~1e-6 down to
//! the 1e-12 target at low pressure; Newton's method converges quadratically from such a
//! start and needs two or three linear solves.
//!
//! **Model.** With pair vectors r_ij = x_i − x_j (nearest image), n̂ = r/|r| and the pair
//! potential's u'(r), u''(r), the Hessian block of a contact is
//! K_ij = u''·n̂n̂ᵀ + (u'/r)·(I − n̂n̂ᵀ) (units k), with ∂²U/∂x_i∂x_i ∋ K_ij and
//! ∂²U/∂x_i∂x_j = −K_ij. Each iteration solves H·Δx = f (f the net forces) by preconditioned
//! conjugate gradients (2×2 block-Jacobi, matrix-free products over the contacts), removes
//! the mean of Δx over the non-rattlers from every particle (the two translations are null
//! modes) and takes the step with a backtracking line search. At the end the centroid of the
//! network is put back where it started, so a relaxation never translates the network, even
//! when rattlers moved or FIRE finished the job.
//!
//! **Rattlers.** The tangential term u'/r < 0 makes the Hessian of a particle held by fewer
//! than three contacts indefinite. For contacts that touch a rattler (from the current
//! rattler analysis) the tangential term is dropped, a Gauss–Newton model that pushes rattlers
//! straight out of their overlaps; the network itself gets the exact Hessian.
//!
//! **Convergence** uses the same criterion as [`crate::fire`]: the largest net force on a
//! non-rattler divided by the mean contact force must fall below max(force_tol, c·ε·L/f̄),
//! the round-off floor (f̄ the mean contact force, L the larger box edge, ε the machine
//! epsilon). Near convergence energy differences are pure round-off (U is uncertain by about
//! ε·L·Σ_contacts|u'|, since each overlap carries an absolute error ε·L), so a line-search
//! step is also accepted when it lowers the force norm while the energy rises by no more than
//! that. Whenever Newton fails (iteration budget, negative curvature of the network — an
//! instability —, or a line search that cannot make progress) the relaxation hands over to
//! FIRE, which is slow but robust, and reports that in [`Relaxation::fire_fallback`].

use crate::{fire, BoxMode, FireParams, Outcome, Residuals, SimError, Termination};
use jamkit_core::{
    contacts, evaluate_into, rattler_analysis, Contact, Evaluation, NeighborList, Packing,
    PairPotential, RattlerAnalysis, Real,
};

/// Parameters of the Newton relaxation.
#[derive(Clone, Debug, PartialEq)]
pub struct NewtonParams {
    /// Newton iterations before handing over to FIRE.
    pub max_iter: usize,
    /// Target of the largest non-rattler net force relative to the mean contact force
    /// (the design guide's 1e-12).
    pub force_tol: Real,
    /// c in the round-off floor c·ε·L/f̄ (4, as in [`FireParams`]).
    pub floor_factor: Real,
    /// Largest displacement of any particle in one Newton step (R_s); longer steps are
    /// scaled down. 0.1 R_s keeps a step well inside the Verlet skin's reach.
    pub max_step: Real,
    /// The fallback minimiser's settings.
    pub fire: FireParams,
}

impl Default for NewtonParams {
    fn default() -> Self {
        let fire = FireParams::default();
        Self {
            max_iter: 40,
            force_tol: fire.force_tol,
            floor_factor: fire.floor_factor,
            max_step: 0.1,
            fire,
        }
    }
}

impl NewtonParams {
    /// Check the parameters once.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, v) in [
            ("force_tol", self.force_tol),
            ("floor_factor", self.floor_factor),
            ("max_step", self.max_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::InvalidParameter {
                    name,
                    value: v.to_string(),
                    why: "must be positive and finite",
                });
            }
        }
        self.fire.validate()
    }
}

/// The result of one relaxation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relaxation {
    /// Outcome in the minimisers' common form (reason, iterations = Newton iterations plus
    /// FIRE iterations of a fallback, residuals, tolerance, floor).
    pub outcome: Outcome,
    /// Conjugate-gradient iterations spent in the linear solves.
    pub cg_iterations: usize,
    /// Whether FIRE had to finish the job.
    pub fire_fallback: bool,
}

/// One contact's Hessian block [Kxx, Kxy, Kyy] between particles i and j.
#[derive(Clone, Copy, Debug)]
struct Block {
    i: usize,
    j: usize,
    k: [Real; 3],
}

/// Reusable buffers of the Newton relaxation: create once, call [`Newton::relax`] many times.
#[derive(Default)]
pub struct Newton {
    eval: Evaluation,
    trial: Evaluation,
    blocks: Vec<Block>,
    precond: Vec<[Real; 3]>,
    dx: Vec<[Real; 2]>,
    r: Vec<[Real; 2]>,
    z: Vec<[Real; 2]>,
    d: Vec<[Real; 2]>,
    ad: Vec<[Real; 2]>,
    saved: Vec<[Real; 2]>,
    initial: Vec<[Real; 2]>,
}

#[inline]
fn dot(a: &[[Real; 2]], b: &[[Real; 2]]) -> Real {
    a.iter()
        .zip(b)
        .map(|(x, y)| x[0] * y[0] + x[1] * y[1])
        .sum()
}

#[inline]
fn max_norm(a: &[[Real; 2]]) -> Real {
    a.iter()
        .map(|x| x[0] * x[0] + x[1] * x[1])
        .fold(0.0, Real::max)
        .sqrt()
}

impl Newton {
    /// Fresh buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Relax the particles of `p` at fixed box to the force criterion (module docs).
    pub fn relax<P: PairPotential>(
        &mut self,
        p: &mut Packing,
        nl: &mut NeighborList,
        pot: &P,
        params: &NewtonParams,
    ) -> Result<Relaxation, SimError> {
        params.validate()?;
        p.validate()?;
        let builds0 = nl.builds();
        nl.update(p)?;
        let n = p.n();
        self.initial.clear();
        self.initial.extend_from_slice(&p.frac);
        let mut evaluations = 0usize;
        let mut cg_total = 0usize;
        let mut iter = 0usize;
        let outcome =
            |reason, iterations, evaluations, res: Real, tol: Real, floor, nl: &NeighborList| {
                Outcome {
                    reason,
                    iterations,
                    evaluations,
                    neighbor_builds: nl.builds() - builds0,
                    residuals: Residuals {
                        force: res,
                        ..Default::default()
                    },
                    tolerance: tol,
                    floor,
                }
            };
        evaluate_into(p, nl, pot, &mut self.eval);
        evaluations += 1;
        loop {
            if !self.eval.energy.is_finite() {
                return Ok(Relaxation {
                    outcome: outcome(
                        Termination::NonFinite,
                        iter,
                        evaluations,
                        Real::NAN,
                        Real::NAN,
                        Real::NAN,
                        nl,
                    ),
                    cg_iterations: cg_total,
                    fire_fallback: false,
                });
            }
            if self.eval.contacts == 0 {
                return Ok(Relaxation {
                    outcome: outcome(
                        Termination::NoContacts,
                        iter,
                        evaluations,
                        0.0,
                        0.0,
                        0.0,
                        nl,
                    ),
                    cg_iterations: cg_total,
                    fire_fallback: false,
                });
            }
            let cs = contacts(p, nl);
            let ra = rattler_analysis(n, &cs);
            let (res, floor) = crate::fire::force_residual(p, &ra, &self.eval, params.floor_factor);
            let tol = params.force_tol.max(floor);
            if res < tol {
                pin_centroid(p, &self.initial, &ra);
                return Ok(Relaxation {
                    outcome: outcome(
                        Termination::Converged,
                        iter,
                        evaluations,
                        res,
                        tol,
                        floor,
                        nl,
                    ),
                    cg_iterations: cg_total,
                    fire_fallback: false,
                });
            }
            if iter >= params.max_iter {
                break;
            }
            iter += 1;
            let fmean = self.eval.force_sum / self.eval.contacts as Real;
            // Inexact Newton (Eisenstat & Walker, SIAM J. Sci. Comput. 17, 16 (1996)): the
            // linearisation error after a step is O(|f|²), so solving the linear system much
            // below |f|·(|f|/f̄) is wasted; never below what the final criterion needs.
            let fmax = max_norm(&self.eval.forces);
            let target = (0.05 * tol * fmean).max(fmax * (fmax / fmean).min(1e-2));
            let Some(cg_iters) = self.newton_direction(pot, &cs, &ra, target) else {
                break; // negative curvature: leave it to FIRE
            };
            cg_total += cg_iters;
            if !self.line_search(p, nl, pot, params.max_step, &mut evaluations)? {
                break;
            }
        }
        // Newton could not finish: FIRE from the current (descended) state.
        let mut out = fire::minimize(p, nl, pot, BoxMode::Fixed, &params.fire)?;
        pin_centroid(p, &self.initial, &rattler_analysis(n, &contacts(p, nl)));
        out.iterations += iter;
        out.evaluations += evaluations;
        out.neighbor_builds = nl.builds() - builds0;
        debug_assert_eq!(p.n(), n);
        Ok(Relaxation {
            outcome: out,
            cg_iterations: cg_total,
            fire_fallback: true,
        })
    }

    /// Assemble the contact blocks and solve H·Δx = f into `self.dx` by PCG. Returns the
    /// number of CG iterations, or `None` on negative curvature.
    fn newton_direction<P: PairPotential>(
        &mut self,
        pot: &P,
        cs: &[Contact],
        ra: &RattlerAnalysis,
        target: Real,
    ) -> Option<usize> {
        let n = ra.rattler.len();
        self.blocks.clear();
        self.precond.clear();
        self.precond.resize(n, [0.0; 3]);
        for c in cs {
            let (i, j) = (c.i as usize, c.j as usize);
            let r = (c.r[0] * c.r[0] + c.r[1] * c.r[1]).sqrt();
            let d = r + c.overlap;
            let (_, du, ddu) = pot.eval(r, d);
            let (nx, ny) = (c.r[0] / r, c.r[1] / r);
            let kt = if ra.rattler[i] || ra.rattler[j] {
                0.0
            } else {
                du / r
            };
            let k = [
                ddu * nx * nx + kt * (1.0 - nx * nx),
                (ddu - kt) * nx * ny,
                ddu * ny * ny + kt * (1.0 - ny * ny),
            ];
            self.blocks.push(Block { i, j, k });
            for m in [i, j] {
                for (d, ka) in self.precond[m].iter_mut().zip(k) {
                    *d += ka;
                }
            }
        }
        // invert the 2×2 diagonal blocks (identity where a block is singular)
        for b in &mut self.precond {
            let det = b[0] * b[2] - b[1] * b[1];
            let tr = b[0] + b[2];
            *b = if tr > 0.0 && det > 1e-12 * tr * tr {
                [b[2] / det, -b[1] / det, b[0] / det]
            } else {
                [1.0, 0.0, 1.0]
            };
        }
        let f = &self.eval.forces;
        self.dx.clear();
        self.dx.resize(n, [0.0; 2]);
        self.r.clear();
        self.r.extend_from_slice(f);
        self.z.resize(n, [0.0; 2]);
        self.d.resize(n, [0.0; 2]);
        self.ad.resize(n, [0.0; 2]);
        apply_precond(&self.precond, &self.r, &mut self.z);
        self.d.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        let b_norm = dot(f, f).sqrt();
        let max_cg = 20 * n + 200;
        let mut it = 0usize;
        while it < max_cg {
            if max_norm(&self.r) <= target || dot(&self.r, &self.r).sqrt() <= 1e-14 * b_norm {
                break;
            }
            it += 1;
            matvec(&self.blocks, &self.d, &mut self.ad);
            let dad = dot(&self.d, &self.ad);
            if dad.is_nan() || dad <= 0.0 {
                if it == 1 {
                    return None;
                }
                break;
            }
            let a = rz / dad;
            for k in 0..n {
                for c in 0..2 {
                    self.dx[k][c] += a * self.d[k][c];
                    self.r[k][c] -= a * self.ad[k][c];
                }
            }
            apply_precond(&self.precond, &self.r, &mut self.z);
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            for k in 0..n {
                for c in 0..2 {
                    self.d[k][c] = self.z[k][c] + beta * self.d[k][c];
                }
            }
        }
        // remove the translation (null) component of the step, so that the centroid of the
        // network stays put (rattlers moving do not drag it along)
        let mut mean = [0.0; 2];
        let mut count = 0usize;
        for (v, &r) in self.dx.iter().zip(&ra.rattler) {
            if !r || ra.contacts == 0 {
                mean[0] += v[0];
                mean[1] += v[1];
                count += 1;
            }
        }
        let inv = 1.0 / count.max(1) as Real;
        for v in &mut self.dx {
            v[0] -= mean[0] * inv;
            v[1] -= mean[1] * inv;
        }
        Some(it)
    }

    /// Backtracking along `self.dx`. On success `self.eval` holds the new evaluation.
    fn line_search<P: PairPotential>(
        &mut self,
        p: &mut Packing,
        nl: &mut NeighborList,
        pot: &P,
        max_step: Real,
        evaluations: &mut usize,
    ) -> Result<bool, SimError> {
        let u0 = self.eval.energy;
        let f0 = dot(&self.eval.forces, &self.eval.forces);
        let slope = dot(&self.eval.forces, &self.dx); // −dU/dα at α = 0
        if slope.is_nan() || slope <= 0.0 {
            return Ok(false);
        }
        let longest = max_norm(&self.dx);
        let mut alpha: Real = if longest > max_step {
            max_step / longest
        } else {
            1.0
        };
        self.saved.clear();
        self.saved.extend_from_slice(&p.frac);
        let c = p.cell;
        let (ixx, iyy) = (1.0 / c.lxx, 1.0 / c.lyy);
        let ixy = -c.lyx * ixx * iyy;
        // Rounding error of U: every overlap carries an absolute error of about ε·L (positions
        // are O(L) numbers), so U = Σ ½δ² is uncertain by about ε·L·Σδ = ε·L·Σ|u'| — far more
        // than ε·U at small overlaps.
        let round_off = 4.0 * Real::EPSILON * c.lxx.max(c.lyy) * self.eval.force_sum;
        for _ in 0..30 {
            for ((s, s0), v) in p.frac.iter_mut().zip(&self.saved).zip(&self.dx) {
                s[0] = s0[0] + alpha * (ixx * v[0] + ixy * v[1]);
                s[1] = s0[1] + alpha * iyy * v[1];
            }
            nl.update(p)?;
            evaluate_into(p, nl, pot, &mut self.trial);
            *evaluations += 1;
            let du = self.trial.energy - u0;
            let armijo = du <= -1e-4 * alpha * slope;
            let noise = du <= round_off && dot(&self.trial.forces, &self.trial.forces) < f0;
            if self.trial.energy.is_finite() && (armijo || noise) {
                std::mem::swap(&mut self.eval, &mut self.trial);
                return Ok(true);
            }
            alpha *= 0.5;
        }
        p.frac.copy_from_slice(&self.saved);
        nl.update(p)?;
        Ok(false)
    }
}

/// Translate all particles so that the centroid of the network (the non-rattlers of `ra`, or
/// all particles if there are none) is where it was in `initial`: a relaxation never moves
/// the network as a whole (translations are null modes), whatever its rattlers or a FIRE
/// fallback did.
fn pin_centroid(p: &mut Packing, initial: &[[Real; 2]], ra: &RattlerAnalysis) {
    let mut shift = [0.0; 2];
    let mut count = 0usize;
    for ((s, s0), &r) in p.frac.iter().zip(initial).zip(&ra.rattler) {
        if !r || ra.contacts == 0 {
            shift[0] += s[0] - s0[0];
            shift[1] += s[1] - s0[1];
            count += 1;
        }
    }
    let inv = 1.0 / count.max(1) as Real;
    for s in &mut p.frac {
        s[0] -= shift[0] * inv;
        s[1] -= shift[1] * inv;
    }
}

/// z = M⁻¹ r with the inverted 2×2 diagonal blocks.
#[inline]
fn apply_precond(m: &[[Real; 3]], r: &[[Real; 2]], z: &mut [[Real; 2]]) {
    for ((zi, ri), b) in z.iter_mut().zip(r).zip(m) {
        *zi = [b[0] * ri[0] + b[1] * ri[1], b[1] * ri[0] + b[2] * ri[1]];
    }
}

/// y = H·v from the contact blocks.
#[inline]
fn matvec(blocks: &[Block], v: &[[Real; 2]], y: &mut [[Real; 2]]) {
    y.iter_mut().for_each(|x| *x = [0.0; 2]);
    for b in blocks {
        let dv = [v[b.i][0] - v[b.j][0], v[b.i][1] - v[b.j][1]];
        let t = [
            b.k[0] * dv[0] + b.k[1] * dv[1],
            b.k[1] * dv[0] + b.k[2] * dv[1],
        ];
        y[b.i][0] += t[0];
        y[b.i][1] += t[1];
        y[b.j][0] -= t[0];
        y[b.j][1] -= t[1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::create::{create, CreateParams};
    use jamkit_core::Harmonic;

    #[test]
    fn newton_relaxes_a_sheared_packing_like_fire() {
        let made = create(&CreateParams::new(32, 1e-2, 5, 0)).unwrap().packing;
        let pot = Harmonic::default();
        let mut a = made.clone();
        a.set_cell_affine(a.cell.sheared(1e-5));
        let mut b = a.clone();
        let mut nl = NeighborList::new(0.3);
        let r = Newton::new()
            .relax(&mut a, &mut nl, &pot, &NewtonParams::default())
            .unwrap();
        assert!(r.outcome.converged(), "{r:?}");
        assert!(!r.fire_fallback);
        assert!(r.outcome.iterations <= 6, "{r:?}");
        let mut nl2 = NeighborList::new(0.3);
        let f = fire::minimize(
            &mut b,
            &mut nl2,
            &pot,
            BoxMode::Fixed,
            &FireParams::default(),
        )
        .unwrap();
        assert!(f.converged());
        // same minimum up to a translation (rattlers may end elsewhere and shift the mean)
        let ra = rattler_analysis(a.n(), &contacts(&a, &nl));
        let network: Vec<usize> = (0..a.n()).filter(|&i| !ra.rattler[i]).collect();
        let diff = |i: usize| {
            a.cell
                .min_image([a.frac[i][0] - b.frac[i][0], a.frac[i][1] - b.frac[i][1]])
        };
        let mut mean = [0.0; 2];
        for &i in &network {
            let d = diff(i);
            mean[0] += d[0] / network.len() as Real;
            mean[1] += d[1] / network.len() as Real;
        }
        for &i in &network {
            let d = diff(i);
            let e = (d[0] - mean[0]).hypot(d[1] - mean[1]);
            assert!(e < 1e-8, "particle {i}: {e}");
        }
    }
}
