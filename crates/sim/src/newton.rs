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
//! **Loaded rattlers.** The rattler rule assumes force balance, and a particle can balance
//! between two (nearly) collinear loaded contacts — for instance after a break leaves it with
//! those two and a weak third one. The count rule calls it a rattler, but it carries load, and
//! it is unstable sideways (the tangential terms u'/r < 0 of its two contacts); the
//! Gauss–Newton model does not see that. A relaxed state must therefore also have no rattler
//! contact whose force exceeds the force tolerance (relative to f̄; near unjamming, 16 times
//! the round-off floor, since a single overlap is noisier than the mean). While one does, the
//! relaxation goes on; a rattler at such an unstable balance (net force below
//! `RATTLER_FORCE_TOL`·f̄, a negative eigenvalue of the exact Hessian of its loaded contacts
//! with its neighbours held) is nudged by 1e-3 R_s along the unstable direction, and the
//! instability then plays out within the same relaxation (typically an avalanche that FIRE
//! finishes): a contact change of this kind is one event, not a break followed by a second
//! change at the next strain. When a neighbour it does not touch lies closer than that along
//! the direction (a particle caged between near neighbours, as when a symmetric cross of two
//! collinear pairs loses one pair's load), the nudge stops just inside contact with it: the
//! tipped minimum is that contact, within the gap of the saddle, and a full nudge would drive
//! the particle into the neighbour, from where Newton climbs back to the saddle (the last
//! `not_converged` cause of issue 9). Only a network particle blocks: a rattler neighbour
//! carries no load and is pushed aside by the tipping particle, so a nudge stopped at it
//! (by ~1e-11 R_s, where the tipping force 2f·t/r is far below the tolerance) left the
//! particle at its saddle in every round — the `not_converged` of the reference packing
//! N256~P1e-4~0001 (issue 20), where particle 7 balances on two collinear contacts next to a
//! free rattler. [`Relaxation::nudges`] counts the nudges.
//!
//! **Unresolved tipping.** The tilt t of a particle off its two collinear contacts (force f,
//! length r each) is pushed on by 2f·t/r ≈ |λ|·t, λ the negative eigenvalue above: tilts
//! below tol·f̄/|λ| leave forces the criterion does not see. When every way the particle can
//! tip is stopped within that distance — by a neighbour, or by a rattler neighbour that
//! touches one of its own within it (as between two near images of each other under a
//! symmetry of the packing, 5e-9 R_s away, the tipped minimum within 1e-8 R_s of the saddle)
//! — no relaxation at this precision can tell the tipped minimum from the saddle, nudges
//! come back to it, and the count rule's cascade from the particle can take every particle
//! (all contacts then count as loaded rattler contacts). Such a state, reached again after
//! the last round, is accepted as converged ([`Relaxation::tipping`]) if, with every loaded
//! particle held in the network (never a rattler), no net force exceeds the tolerance; its
//! network is [`network`]'s, the count rule with those particles held. Every state that the
//! rounds resolve is judged as before. (Under a free box the shear path turns this off,
//! [`NewtonParams::accept_tipping`]: the free-box relaxer's robust path resolves the state.)
//!
//! **Convergence** uses the same criterion as [`crate::fire`]: the largest net force on a
//! non-rattler divided by the mean contact force must fall below max(force_tol, c·ε·L/f̄),
//! the round-off floor (f̄ the mean contact force, L the larger box edge, ε the machine
//! epsilon). Near convergence energy differences are pure round-off (U is uncertain by about
//! ε·L·Σ_contacts|u'|, since each overlap carries an absolute error ε·L), so a line-search
//! step is also accepted when it lowers the force norm while the energy rises by no more than
//! that. Whenever Newton fails (iteration budget, negative curvature of the network — an
//! instability —, or a line search that cannot make progress) the relaxation hands over to
//! FIRE, which is slow but robust, and reports that in [`Relaxation::fire_fallback`]. FIRE's
//! own criterion bounds rattler forces only loosely, so its result is checked again and, if
//! a rattler is still loaded, relaxed in a further round (at most four rounds).

use crate::{fire, BoxMode, FireParams, Outcome, Residuals, SimError, Termination};
use jamkit_core::{
    contacts, evaluate_into, rattler_analysis, rattler_analysis_holding, Contact, Evaluation,
    NeighborList, Packing, PairPotential, RattlerAnalysis, Real,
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
    /// Whether an unresolved tipping point is accepted after the last round (module docs;
    /// true). The free-box relaxer of [`crate::boundary`] turns it off: there a failed
    /// fixed-box trial hands over to its robust path, which relaxes box and particles
    /// together and resolves such a state.
    pub accept_tipping: bool,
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
            accept_tipping: true,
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
    /// How many times a loaded rattler at an unstable point was nudged along its unstable
    /// direction (module docs).
    pub nudges: usize,
    /// Whether the state was accepted as an unresolved tipping point (module docs): a loaded
    /// rattler whose tipping the force criterion cannot resolve, held in the network with
    /// the other loaded particles ([`network`]).
    pub tipping: bool,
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
        let mut fire_iterations = 0usize;
        let mut cg_total = 0usize;
        let mut iter = 0usize;
        let mut nudges = 0usize;
        let mut fire_fallback = false;
        let mut tipping = false;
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
        // Rounds: Newton iterations, then (if Newton could not finish) FIRE; a round that ends
        // with a loaded rattler at an unstable point nudges it and starts another.
        let mut round = 0usize;
        loop {
            round += 1;
            evaluate_into(p, nl, pot, &mut self.eval);
            evaluations += 1;
            let mut round_iter = 0usize;
            let mut nudged = false;
            loop {
                if !self.eval.energy.is_finite() {
                    let out = outcome(
                        Termination::NonFinite,
                        iter + fire_iterations,
                        evaluations,
                        Real::NAN,
                        Real::NAN,
                        Real::NAN,
                        nl,
                    );
                    return Ok(relaxation(out, cg_total, fire_fallback, nudges));
                }
                // no contact carrying force (see `Termination::NoContacts`): unjammed
                if self.eval.contacts == 0 || !(self.eval.force_sum > 0.0) {
                    let out = outcome(
                        Termination::NoContacts,
                        iter + fire_iterations,
                        evaluations,
                        0.0,
                        0.0,
                        0.0,
                        nl,
                    );
                    return Ok(relaxation(out, cg_total, fire_fallback, nudges));
                }
                let cs = contacts(p, nl);
                let ra = rattler_analysis(n, &cs);
                let (res, floor) = fire::force_residual(p, &ra, &self.eval, params.floor_factor);
                let tol = params.force_tol.max(floor);
                let fmean = self.eval.force_sum / self.eval.contacts as Real;
                if res < tol {
                    let load = rattler_load(pot, &cs, &ra) / fmean;
                    let load_tol = tol.max(LOAD_FLOOR_FACTOR * floor);
                    if load < load_tol {
                        pin_centroid(p, &self.initial, &ra);
                        let out = outcome(
                            Termination::Converged,
                            iter + fire_iterations,
                            evaluations,
                            res,
                            tol,
                            floor,
                            nl,
                        );
                        return Ok(relaxation(out, cg_total, fire_fallback, nudges));
                    }
                    // a rattler still carries load: at an unstable point it is nudged off
                    // it; otherwise Newton goes on and pushes it out of its overlaps
                    if !nudged && nudge_unstable_rattler(p, nl, pot, &cs, &ra, &self.eval, load_tol)
                    {
                        nudges += 1;
                        nudged = true;
                        nl.update(p)?;
                        evaluate_into(p, nl, pot, &mut self.eval);
                        evaluations += 1;
                        continue;
                    }
                }
                if round_iter >= params.max_iter {
                    break;
                }
                iter += 1;
                round_iter += 1;
                // Inexact Newton (Eisenstat & Walker, SIAM J. Sci. Comput. 17, 16 (1996)): the
                // linearisation error after a step is O(|f|²), so solving the linear system
                // much below |f|·(|f|/f̄) is wasted; never below what the final criterion needs.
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
            let out = fire::minimize(p, nl, pot, BoxMode::Fixed, &params.fire)?;
            fire_fallback = true;
            fire_iterations += out.iterations;
            evaluations += out.evaluations;
            if !out.converged() || round >= MAX_ROUNDS {
                // FIRE's criterion bounds rattler forces only loosely: the state is accepted
                // as converged by the last round only if no rattler carries load either
                let mut out = out;
                if out.converged() {
                    evaluate_into(p, nl, pot, &mut self.eval);
                    evaluations += 1;
                    let cs = contacts(p, nl);
                    let ra = rattler_analysis(n, &cs);
                    let fmean = self.eval.force_sum / self.eval.contacts.max(1) as Real;
                    let load = rattler_load(pot, &cs, &ra) / fmean;
                    let load_tol = out.tolerance.max(LOAD_FLOOR_FACTOR * out.floor);
                    let held = || {
                        let e = &self.eval;
                        unresolved_tipping(p, nl, pot, &cs, &ra, e, out.tolerance, load_tol)
                    };
                    if !(load < load_tol) {
                        if params.accept_tipping && held() {
                            tipping = true;
                        } else {
                            out.reason = Termination::MaxIterations;
                            out.residuals.force = out.residuals.force.max(load);
                        }
                    }
                }
                pin_centroid(p, &self.initial, &rattler_analysis(n, &contacts(p, nl)));
                out.iterations = iter + fire_iterations;
                out.evaluations = evaluations;
                out.neighbor_builds = nl.builds() - builds0;
                let mut r = relaxation(out, cg_total, fire_fallback, nudges);
                r.tipping = tipping;
                return Ok(r);
            }
            // FIRE converged: the next round checks the rattlers' load (and polishes)
        }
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
        let inv = c.inverse();
        // Rounding error of U: every overlap carries an absolute error of about ε·L (positions
        // are O(L) numbers), so U = Σ ½δ² is uncertain by about ε·L·Σδ = ε·L·Σ|u'| — far more
        // than ε·U at small overlaps.
        let round_off = 4.0 * Real::EPSILON * c.lxx().max(c.lyy()) * self.eval.force_sum;
        for _ in 0..30 {
            for ((s, s0), v) in p.frac.iter_mut().zip(&self.saved).zip(&self.dx) {
                let ds = inv.frac_step(alpha, *v);
                s[0] = s0[0] + ds[0];
                s[1] = s0[1] + ds[1];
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

/// Rounds of Newton (and FIRE) a relaxation may take; a new round starts after a FIRE
/// fallback whose result still has a loaded rattler (each round may nudge it once). After
/// the last, a loaded rattler is accepted only at an unresolved tipping point.
const MAX_ROUNDS: usize = 4;

/// The load of a rattler is one contact's force, not a mean: near unjamming, when the mean
/// contact force approaches the round-off of the positions, single overlaps carry several
/// times the mean's floor of noise. A rattler contact counts as loaded only above this times
/// the (relative) floor, as well as above the tolerance.
const LOAD_FLOOR_FACTOR: Real = 16.0;

/// Displacement of a nudge along a rattler's unstable direction (R_s): far above round-off,
/// far below the particle size; the instability does the rest.
const NUDGE: Real = 1e-3;

fn relaxation(
    outcome: Outcome,
    cg_iterations: usize,
    fire_fallback: bool,
    nudges: usize,
) -> Relaxation {
    Relaxation {
        outcome,
        cg_iterations,
        fire_fallback,
        nudges,
        tipping: false,
    }
}

/// The contact network of a relaxed state `p` (`nl` valid for it, `e` its evaluation): the
/// count rule's ([`rattler_analysis`]); for a state accepted as an unresolved tipping point
/// (`tipping`, [`Relaxation::tipping`]), the count rule with every loaded particle held in
/// the network ([`rattler_analysis_holding`]; loads judged as the relaxation judges them,
/// with the tolerance and floor of `params`).
pub fn network<P: PairPotential>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    e: &Evaluation,
    params: &NewtonParams,
    tipping: bool,
) -> RattlerAnalysis {
    let cs = contacts(p, nl);
    let ra = rattler_analysis(p.n(), &cs);
    if !tipping || e.contacts == 0 || !(e.force_sum > 0.0) {
        return ra;
    }
    let fmean = e.force_sum / e.contacts as Real;
    let (_, floor) = fire::force_residual(p, &ra, e, params.floor_factor);
    let load_tol = params.force_tol.max(floor).max(LOAD_FLOOR_FACTOR * floor);
    let held = loaded_particles(p.n(), pot, &cs, load_tol * fmean);
    rattler_analysis_holding(p.n(), &cs, &held)
}

/// Particles with a contact force |u'| of at least `load` (k·R_s).
fn loaded_particles<P: PairPotential>(n: usize, pot: &P, cs: &[Contact], load: Real) -> Vec<bool> {
    let mut held = vec![false; n];
    for c in cs {
        let r = c.r[0].hypot(c.r[1]);
        if pot.eval(r, r + c.overlap).1.abs() >= load {
            held[c.i as usize] = true;
            held[c.j as usize] = true;
        }
    }
    held
}

/// A force-balanced state (`cs`, `ra` its contacts and count-rule analysis, `e` its
/// evaluation; `tol`, `load_tol` relative to f̄) whose count-rule rattlers carry load, tested
/// for an unresolved tipping point (module docs): with every loaded particle held, the
/// network has contacts and no net force above `tol`, and every loaded rattler at an unstable
/// balance (a negative eigenvalue λ of the Hessian of its loaded contacts, neighbours held)
/// is stopped both ways along its eigenvector within tol·f̄/|λ| — the tilt whose restoring
/// force the criterion cannot see — by a neighbour, or by a rattler neighbour that touches
/// one of its own within that distance ([`reach`]).
#[allow(clippy::too_many_arguments)]
fn unresolved_tipping<P: PairPotential>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    cs: &[Contact],
    ra: &RattlerAnalysis,
    e: &Evaluation,
    tol: Real,
    load_tol: Real,
) -> bool {
    let n = p.n();
    let fmean = e.force_sum / e.contacts.max(1) as Real;
    let load = load_tol * fmean;
    let held = loaded_particles(n, pot, cs, load);
    let ra_held = rattler_analysis_holding(n, cs, &held);
    let (res, _) = fire::force_residual(p, &ra_held, e, 1.0);
    if ra_held.contacts == 0 || !(res < tol) {
        return false;
    }
    // the Hessians of the loaded rattlers' loaded contacts
    let mut h = vec![[0.0 as Real; 3]; n];
    for c in cs {
        let r = c.r[0].hypot(c.r[1]);
        let (_, du, ddu) = pot.eval(r, r + c.overlap);
        if du.abs() < load {
            continue;
        }
        let nh = [c.r[0] / r, c.r[1] / r];
        let kt = du / r;
        for m in [c.i as usize, c.j as usize] {
            h[m][0] += ddu * nh[0] * nh[0] + kt * (1.0 - nh[0] * nh[0]);
            h[m][1] += (ddu - kt) * nh[0] * nh[1];
            h[m][2] += ddu * nh[1] * nh[1] + kt * (1.0 - nh[1] * nh[1]);
        }
    }
    for m in (0..n).filter(|&m| ra.rattler[m] && held[m]) {
        let (lambda, v) = softest(h[m]);
        if !(lambda < 0.0) {
            continue; // a rattler only by the cascade: held, and stable on its own
        }
        let resolved = tol * fmean / -lambda;
        for u in [v, [-v[0], -v[1]]] {
            if !(reach(p, nl, pot, &ra_held, m, u, load) <= resolved) {
                return false;
            }
        }
    }
    true
}

/// How far particle `m` can move along the unit vector `u` (R_s) before it is stopped: the
/// first neighbour ahead it touches (at once if it touches one already through a contact
/// that carries less than `load`, k·R_s), plus, if that neighbour is a rattler of `ra`, how
/// far the neighbour itself can move along `u` before it touches one of its own. Infinite if
/// nothing lies ahead.
fn reach<P: PairPotential>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    ra: &RattlerAnalysis,
    m: usize,
    u: [Real; 2],
    load: Real,
) -> Real {
    let ahead = |k: usize, skip: usize| -> Vec<(usize, Real)> {
        let c = p.cell;
        let mut out = Vec::new();
        for q in nl.pairs() {
            let (i, j) = (q.i as usize, q.j as usize);
            let (sign, other) = if i == k {
                (1.0, j)
            } else if j == k {
                (-1.0, i)
            } else {
                continue;
            };
            if other == skip {
                continue;
            }
            let (si, sj) = (p.frac[i], p.frac[j]);
            let r = c.to_cart([si[0] - sj[0] + q.shift()[0], si[1] - sj[1] + q.shift()[1]]);
            let r2 = r[0] * r[0] + r[1] * r[1];
            let gap2 = r2 - q.d * q.d;
            let b = sign * (r[0] * u[0] + r[1] * u[1]);
            if !(b < 0.0) {
                continue; // moving apart or sideways
            }
            if gap2 <= 0.0 {
                let rr = r2.sqrt();
                if pot.eval(rr, q.d).1.abs() < load {
                    out.push((other, 0.0)); // touching already
                }
                continue;
            }
            if b * b < gap2 {
                continue; // passing by
            }
            out.push((other, gap2 / (-b + (b * b - gap2).sqrt())));
        }
        out
    };
    let mut best = Real::INFINITY;
    for (o, t) in ahead(m, usize::MAX) {
        let t = if ra.rattler[o] {
            t + ahead(o, m)
                .into_iter()
                .map(|(_, s)| s)
                .fold(Real::INFINITY, Real::min)
        } else {
            t
        };
        best = best.min(t);
    }
    best
}

/// The largest contact force |u'| on a rattler (k·R_s; 0 if no rattler touches anything).
/// In a relaxed state a rattler carries no load: with fewer than three contacts, or three
/// that do not surround it, its contact forces cannot balance unless they vanish — or unless
/// two of them are collinear, an unstable balance.
pub(crate) fn rattler_load<P: PairPotential>(
    pot: &P,
    cs: &[Contact],
    ra: &RattlerAnalysis,
) -> Real {
    cs.iter()
        .filter(|c| ra.rattler[c.i as usize] || ra.rattler[c.j as usize])
        .map(|c| {
            let r = c.r[0].hypot(c.r[1]);
            pot.eval(r, r + c.overlap).1.abs()
        })
        .fold(0.0, Real::max)
}

/// The lower eigenvalue of the symmetric 2×2 block [[a, b], [b, d]] (`h = [a, b, d]`, k) and
/// its unit eigenvector: a particle's softest direction.
fn softest([a, b, d]: [Real; 3]) -> (Real, [Real; 2]) {
    let lambda = 0.5 * (a + d) - (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let v = if b.abs() > 0.0 {
        [lambda - d, b]
    } else if a <= d {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let len = v[0].hypot(v[1]);
    (lambda, [v[0] / len, v[1] / len])
}

/// Nudge every rattler that sits at an unstable balance: its net force is below
/// [`fire::RATTLER_FORCE_TOL`]·f̄, it carries load (a contact force of at least `tol`·f̄) and
/// the exact 2×2 Hessian of its loaded contacts (neighbours held fixed),
/// Σ u''·n̂n̂ᵀ + (u'/r)·(I − n̂n̂ᵀ), has a negative eigenvalue — two (nearly) collinear loaded
/// contacts, whose tangential terms u'/r < 0 make it tip sideways. It moves along the
/// eigenvector, towards its net force, or else away from its unloaded contacts, by [`NUDGE`]
/// — or, if a network particle it does not touch blocks that way sooner, just into contact with it
/// ([`blocked_at`]): the tipped minimum is then that contact, and a longer nudge would only
/// drive the particle into the neighbour, from where Newton climbs back to the saddle.
/// Returns whether any rattler moved.
fn nudge_unstable_rattler<P: PairPotential>(
    p: &mut Packing,
    nl: &NeighborList,
    pot: &P,
    cs: &[Contact],
    ra: &RattlerAnalysis,
    e: &Evaluation,
    tol: Real,
) -> bool {
    let n = p.n();
    let fmean = e.force_sum / e.contacts.max(1) as Real;
    // per particle: loaded-contact Hessian, loaded flag, direction away from weak contacts
    let mut h = vec![[0.0 as Real; 3]; n];
    let mut loaded = vec![false; n];
    let mut away = vec![[0.0 as Real; 2]; n];
    for c in cs {
        let (i, j) = (c.i as usize, c.j as usize);
        if !(ra.rattler[i] || ra.rattler[j]) {
            continue;
        }
        let r = c.r[0].hypot(c.r[1]);
        let (_, du, ddu) = pot.eval(r, r + c.overlap);
        let nh = [c.r[0] / r, c.r[1] / r]; // from j to i
        for (m, sign) in [(i, 1.0), (j, -1.0)] {
            if !ra.rattler[m] {
                continue;
            }
            if du.abs() >= tol * fmean {
                let kt = du / r;
                h[m][0] += ddu * nh[0] * nh[0] + kt * (1.0 - nh[0] * nh[0]);
                h[m][1] += (ddu - kt) * nh[0] * nh[1];
                h[m][2] += ddu * nh[1] * nh[1] + kt * (1.0 - nh[1] * nh[1]);
                loaded[m] = true;
            } else {
                away[m][0] += sign * nh[0];
                away[m][1] += sign * nh[1];
            }
        }
    }
    let c = p.cell;
    // overshoot past the blocking contact: a small overlap that Newton relaxes, well above
    // the positions' round-off ε·L
    let round_off = Real::EPSILON * c.lxx().max(c.lyy());
    let mut moves = Vec::new();
    for m in 0..n {
        let f = e.forces[m];
        if !loaded[m] || f[0].hypot(f[1]) > fire::RATTLER_FORCE_TOL * fmean {
            continue;
        }
        let (lambda, v) = softest(h[m]);
        if !(lambda < 0.0) {
            continue;
        }
        let along = |w: [Real; 2]| w[0] * v[0] + w[1] * v[1];
        let s = if along(f) != 0.0 {
            along(f).signum()
        } else if along(away[m]) != 0.0 {
            along(away[m]).signum()
        } else {
            1.0
        };
        let u = [s * v[0], s * v[1]];
        let step = match blocked_at(p, nl, ra, m, u) {
            Some(t) if t < NUDGE => (t * (1.0 + NUDGE_OVERSHOOT) + 1e3 * round_off).min(NUDGE),
            _ => NUDGE,
        };
        moves.push((m, [step * u[0], step * u[1]]));
    }
    for &(m, dx) in &moves {
        let x = c.to_cart(p.frac[m]);
        p.frac[m] = c.to_frac([x[0] + dx[0], x[1] + dx[1]]);
    }
    !moves.is_empty()
}

/// Relative overshoot of a nudge past the contact that blocks it (see
/// [`nudge_unstable_rattler`]).
const NUDGE_OVERSHOOT: Real = 1e-2;

/// How far particle `m` can move along the unit vector `u` (R_s) before it touches a listed
/// neighbour it does not touch now: the smallest positive root t of |r + t·w| = d over its
/// pairs with a gap (w = ±u by the pair's orientation), or `None` if no neighbour lies ahead.
/// Neighbours that are rattlers of `ra` do not count (they give way), unless `ra` has no
/// network at all (then the count rule says nothing about who is held).
fn blocked_at(
    p: &Packing,
    nl: &NeighborList,
    ra: &RattlerAnalysis,
    m: usize,
    u: [Real; 2],
) -> Option<Real> {
    let c = p.cell;
    let mut first: Option<Real> = None;
    for q in nl.pairs() {
        let (i, j) = (q.i as usize, q.j as usize);
        let sign = if i == m {
            1.0
        } else if j == m {
            -1.0
        } else {
            continue;
        };
        let other = if i == m { j } else { i };
        if ra.rattler[other] && ra.contacts > 0 {
            continue; // a rattler gives way
        }
        let (si, sj) = (p.frac[i], p.frac[j]);
        let r = c.to_cart([si[0] - sj[0] + q.shift()[0], si[1] - sj[1] + q.shift()[1]]);
        let gap2 = r[0] * r[0] + r[1] * r[1] - q.d * q.d;
        let b = sign * (r[0] * u[0] + r[1] * u[1]);
        if !(gap2 > 0.0) || !(b < 0.0) || b * b < gap2 {
            continue; // in contact, moving apart, or passing by
        }
        // t² + 2bt + gap2 = 0, smaller root, in the form without cancellation
        let t = gap2 / (-b + (b * b - gap2).sqrt());
        first = Some(first.map_or(t, |f: Real| f.min(t)));
    }
    first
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

    /// The case, made by hand: in a compressed triangular lattice (rigid, at fixed
    /// box) a smaller particle X sits on a lattice site, held only by its two row neighbours
    /// (collinear, loaded) and touched from above by a tiny particle W (a weak contact). The
    /// count rule makes X a rattler (three contacts, its centre on the edge of their
    /// triangle), and its net force is tiny: the old criterion accepted this state, a tipping
    /// point. The relaxation must instead nudge X off it and let it settle against the
    /// lattice below, leaving no rattler with load.
    #[test]
    fn a_loaded_rattler_between_collinear_contacts_is_nudged_and_relaxed() {
        let with_weak = loaded_rattler_case(true);
        let exact = loaded_rattler_case(false);
        eprintln!("nudges: with weak contact {with_weak}, exactly balanced {exact}");
        assert!(exact >= 1, "the exact tipping point needs a nudge");
    }

    /// Returns the number of nudges.
    fn loaded_rattler_case(weak: bool) -> usize {
        let (ax, ay) = (1.8, 1.732);
        let (nx, ny) = (6usize, 6usize);
        let cell = jamkit_core::Cell::new(nx as Real * ax, 0.0, ny as Real * ay).unwrap();
        let mut cart = Vec::new();
        let mut radii = Vec::new();
        for k in 0..ny {
            for i in 0..nx {
                cart.push([(i as Real + 0.5 * (k % 2) as Real) * ax, k as Real * ay]);
                radii.push(1.0);
            }
        }
        let x = 2 * nx + 2; // row 2, column 2
        radii[x] = 0.85; // overlap 0.05 with its row neighbours, gap 0.1 to the diagonals
                         // W touches X from above (or, without the weak contact, sits out of reach)
        let above = [
            cart[x][0],
            cart[x][1] + 0.85 + 0.1 - if weak { 1e-9 } else { -0.02 },
        ];
        cart.push(above);
        radii.push(0.1);
        let w = radii.len() - 1;
        let frac = cart.iter().map(|&c| cell.to_frac(c)).collect();
        let mut p = Packing::new(cell, frac, radii, 0.0).unwrap();
        let pot = Harmonic::default();
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let cs = contacts(&p, &nl);
        let ra = rattler_analysis(p.n(), &cs);
        let of = |m: usize| {
            cs.iter()
                .filter(|c| c.i as usize == m || c.j as usize == m)
                .count()
        };
        assert!(ra.rattler[x] && ra.rattler[w], "X and W are rattlers");
        assert_eq!((of(x), of(w)), if weak { (3, 1) } else { (2, 0) });
        let y0 = p.pos(x)[1];
        let r = Newton::new()
            .relax(&mut p, &mut nl, &pot, &NewtonParams::default())
            .unwrap();
        assert!(r.outcome.converged(), "{r:?}");
        nl.update(&p).unwrap();
        let cs = contacts(&p, &nl);
        let ra = rattler_analysis(p.n(), &cs);
        let e = jamkit_core::evaluate(&p, &nl, &pot);
        let fmean = e.force_sum / e.contacts as Real;
        let load = rattler_load(&pot, &cs, &ra) / fmean;
        assert!(load < r.outcome.tolerance, "rattler load {load:e}");
        // X tipped away from W, into the lattice below, and joined the network
        let dy = p.cell.min_image([0.0, (p.pos(x)[1] - y0) / p.cell.lyy()])[1];
        assert!(dy.abs() > 0.05 && (!weak || dy < 0.0), "X moved by {dy}");
        assert!(!ra.rattler[x], "X is held by four contacts now");
        // a true minimum: relaxing again changes nothing and needs no nudge
        let again = Newton::new()
            .relax(&mut p, &mut nl, &pot, &NewtonParams::default())
            .unwrap();
        assert!(again.outcome.converged() && again.nudges == 0, "{again:?}");
        assert!(again.outcome.iterations <= 1, "{again:?}");
        r.nudges
    }

    /// A pair whose squared distance is below d² but whose distance rounds to d counts as a
    /// contact without force. A state of only such contacts is unjammed: both relaxers must
    /// say so at once (FIRE used to run its whole budget on it, 0/0 residual and all — the
    /// shear searches of small packings that ended `not_converged`).
    #[test]
    fn zero_force_contacts_are_unjammed() {
        let cell = jamkit_core::Cell::square(10.0).unwrap();
        let pot = Harmonic::default();
        // particle 1 just inside contact distance along x, then lifted a little at a time in
        // y until r² is within the last ulps below fl(d²) (d = 2.4, whose square rounds up),
        // where √(r²) ≥ d: a contact by the r² test, without force
        let d: Real = 1.0 + 1.4;
        let mut sx: Real = 0.24;
        while (10.0 * sx) * (10.0 * sx) >= d * d {
            sx = sx.next_down();
        }
        let mut t: Real = 0.0;
        let p = loop {
            let p =
                Packing::new(cell, vec![[0.0, 0.5], [sx, 0.5 + t]], vec![1.0, 1.4], 0.0).unwrap();
            let mut nl = NeighborList::new(0.3);
            nl.build(&p).unwrap();
            let e = jamkit_core::evaluate(&p, &nl, &pot);
            assert_eq!(e.contacts, 1, "lifted out of contact at t = {t:e}");
            if !(e.force_sum > 0.0) {
                break p;
            }
            t += 1e-10;
        };
        let mut a = p.clone();
        let mut nl = NeighborList::new(0.3);
        let r = Newton::new()
            .relax(&mut a, &mut nl, &pot, &NewtonParams::default())
            .unwrap();
        assert_eq!(r.outcome.reason, Termination::NoContacts, "{r:?}");
        assert_eq!(r.outcome.iterations, 0);
        let mut b = p.clone();
        let f = fire::minimize(
            &mut b,
            &mut nl,
            &pot,
            BoxMode::Fixed,
            &FireParams::default(),
        )
        .unwrap();
        assert_eq!(f.reason, Termination::NoContacts, "{f:?}");
        assert_eq!(f.iterations, 0);
    }
}
