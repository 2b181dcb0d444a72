//! Boundary conditions of quasistatic shear: which box degrees of freedom are imposed and
//! which relax with the particles.
//!
//! # Box parametrisation
//!
//! The unstrained box h₀ = [[Lxx₀, Lyx₀], [0, Lyy₀]] (the starting packing's) is mapped to
//!
//! h(γ, s, η) = s · D(η) · S(γ) · h₀,  S(γ) = [[1, γ], [0, 1]],  D(η) = diag(e^η, e^−η),
//!
//! i.e. Lxx = s·e^η·Lxx₀, Lyx = s·e^η·(Lyx₀ + γ·Lyy₀), Lyy = s·e^−η·Lyy₀. γ is the imposed
//! simple-shear strain (dimensionless; at s = 1, η = 0 it is the geometric strain ΔLyx/Lyy of
//! [`Cell::sheared`]), s > 0 an isotropic scale (area A = s²·A₀) and η a lab-frame pure shear
//! at fixed area (the aspect: δ = √(Lyy/Lxx) − 1 = e^−η·(1 + δ₀) − 1). The order matters: with
//! D applied *after* S, a change dη is a pure shear of the current box, dF·F⁻¹ = diag(dη, −dη),
//! whose work is exactly the deviatoric stress. In the strain coordinates of
//! [`jamkit_core::hessian`] (h → (I + ε)·h₀, e = (ε_xx, ε_xy, ε_yy)) the point is
//! e = (s·e^η − 1, s·e^η·γ, s·e^−η − 1): to first order γ·(0, 1, 0) + ln s·(1, 0, 1) +
//! η·(1, 0, −1) — simple shear, compression and pure shear.
//!
//! # Generalised forces (fractional coordinates fixed)
//!
//! With the virial W = A·σ (tension-positive), dU = −2A·P·d(ln s) + 2A·τ·dη + A·e^{2η}·σ_xy·dγ
//! (P = −(σxx + σyy)/2, τ = (σxx − σyy)/2). Hence
//! * fixed pressure: H_P = U + P₀·A is minimised over the particles and ln s (γ, η fixed);
//!   ∂H_P/∂ln s = 2A·(P₀ − P), zero iff P = P₀;
//! * fixed shear stress: H_τ = U − 2τ₀·A·η is minimised over the particles and η (γ, s fixed,
//!   so A is constant); ∂H_τ/∂η = 2A·(τ − τ₀), zero iff τ = τ₀. τ₀ is the deviatoric stress
//!   of the first relaxed state of the path (the start, relaxed at its own box), so it "stays
//!   at its initial value";
//! * both: the two conditions P = P₀ and τ = τ₀ together. No single potential has both as its
//!   stationarity conditions (the form 2A·(P₀ − P)·d ln s + 2A·(τ − τ₀)·dη is not exact when
//!   τ₀ ≠ 0, since A depends on s), so they are imposed as the roots of the two generalised
//!   forces; for τ₀ = 0 the roots are the stationary points of U + P₀·A.
//!
//! These derivatives are checked against finite differences of H in the tests.
//!
//! # Relaxation
//!
//! **Fast path, nested:** for given box coordinates q (ln s and/or η) the particles relax at
//! fixed box with [`crate::newton`] (the same force criterion as everywhere); the box
//! coordinates are then moved by a quasi-Newton root search on the dimensionless residuals
//! r = ((P − P₀)/P₀, (τ − τ₀)/P₀) of the relaxed states: a finite-difference Jacobian (steps
//! 1e-3·P₀ in each coordinate), Broyden updates, steps capped at [`MAX_BOX_STEP`],
//! backtracking when a step does not lower max |r|, the Jacobian refreshed when it fails and
//! kept across strain steps. A state without contacts under a free area is compressed in
//! doubling steps of ln s (from 1e-4) until contacts carry load again; without contacts at
//! fixed area (aspect free) the packing is unjammed — U = 0 is the minimum, and τ₀ (the
//! round-off τ of a shear-stabilised start) cannot hold it — and the relaxation ends with
//! [`Termination::NoContacts`] (the search's empty network: lost rigidity).
//! The Jacobian of r is the relaxed (Schur-complement) stiffness, −2K/P₀ for ln s and 2·2μ/P₀
//! for η; a root is accepted only where it is a stable state (d(P − P₀)/d ln s < 0,
//! d(τ − τ₀)/dη > 0: a minimum of H along the free coordinates).
//!
//! **Robust path:** when the nested iteration fails or ends on an unstable root, FIRE relaxes
//! the same start over the particles and the free box directions
//! ([`crate::fire::minimize_boundary`]: H = U + P₀·A over ln s, H = U − 2τ₀·A·η over η),
//! first to a loose tolerance (1e-6) and then, if the nested polish from there fails, to the
//! full one; the nested iteration polishes each result. FIRE goes downhill, so a floppy
//! state at fixed pressure re-compacts (P₀ pushes the box in until the network carries it
//! again) instead of collapsing, and a floppy state at fixed τ follows its soft mode to the
//! nearest minimum: re-jammed, or unjammed (P → 0). Should a box coordinate run further than
//! [`MAX_BOX_EXCURSION`] from the start, no state holding the stresses is nearby:
//! [`Termination::Unbounded`], the search's `StopReason::NoNearbyMinimum` (a stop reason of
//! its own, not a convergence failure).
//!
//! **Start.** The shear path hands the relaxer its fixed-box relaxation at the new strain in
//! the previous state's box, converged or not: that relaxation is only a start, and when it
//! fails (as at a bisection probe next to a change, where the fixed-box Newton can end on a
//! force-balanced state whose count-rule rattler cascade takes every particle), the nested
//! path's first trial fails with it and the robust path finishes the job — the half-relaxed
//! fixed-box packing is never returned as the free-box state (issue 11).
//!
//! **Converged** when the particles are, and every imposed stress residual is below the
//! stress tolerance of creation or the stresses' round-off floor: max(1e-12,
//! c·ε·L/f̄·P/P₀) — the fixed-box force floor c·ε·L/f̄ scaled by P/P₀, since the absolute
//! stress error is the relative one times P and the residuals are relative to P₀. (At
//! P = P₀ this is creation's criterion; unscaled, the floor of a state that has lost its load
//! grows like 1/P and once accepted a fixed-pressure state "converged" at P ≈ 1e-15 — and at
//! fixed τ, where P rises far above P₀ under shear, rejected round-off τ residuals.)
//!
//! # Rigidity
//!
//! N' non-rattlers have 2N' − 2 degrees of freedom (translations removed), plus one per free
//! box coordinate. A rigid network needs at least as many contacts as degrees of freedom, and
//! one more when no external load sets the stress scale, i.e. when the area is fixed (the
//! pressure must then be carried by a state of self-stress). Hence the minimal contact number
//! N_c^min = 2N' − 1 + [aspect free]:
//!
//! | boundary | free box DOFs | N_c^min |
//! |---|---|---|
//! | fixed area (δ fixed) | none | 2N' − 2 + 1 = 2N' − 1 |
//! | fixed pressure | area | 2N' − 1 (load external) |
//! | fixed shear stress | aspect | 2N' − 1 + 1 = 2N' |
//! | fixed pressure and shear stress | area, aspect | 2N' |
//!
//! The same count with all three box coordinates free at P₀ gives the 2N' + 1 of
//! shear-stabilised packings. The paper (van Deen, Tighe & van Hecke) reports 2N' − 1 at fixed
//! pressure and 2N' at fixed τ.
//!
//! Measured (`cargo run --profile ci -p jamkit-sim --example boundary_experiment -- 100 25`:
//! N = 16, P0 = 1e-6, 100 packings, up to 25 changes each, every step's invariants checked):
//! the minimum of N_c − 2N' over the start and the rigid post-change states is −1 for 97
//! packings at fixed area (0: 2, +1: 1) and 98 at fixed pressure (0: 2), and 0 for 98 at
//! fixed τ (+2: 1, +3: 1): the paper's 2N' − 1, 2N' − 1 and 2N'. No search ends not
//! converged. At fixed τ 80 of the 81 states that fall below 2N' are unjammed (P < 1e-13);
//! the other (N_c = 2N' − 1 at P = 3.4e-5) unjams at the next strain.
//!
//! # Linear response
//!
//! [`linear_shear_modulus`]: with the elastic constants C (k; the relaxed enthalpy stiffness
//! per area on e, the P₀·A term included, as in [`crate::response`]) and the stress σ₀ of the
//! state, the first-order changes along δe = (a, b, c) are, exactly,
//! * δ(W_xx + W_yy + 2P₀A)/A₀ = (C₀ + C₂)·δe + P₀(a + c) + σxx₀·a + σyy₀·c + σxy₀·b,
//! * δ(W_xx − W_yy − 2τ₀A)/A₀ = (C₀ − C₂)·δe + (P₀ + σyy₀)·a − (P₀ + σxx₀)·c + σxy₀·b,
//! * δσ_xy = C₁·δe − σxy₀·a,
//!
//! (C_k the rows of C). The free directions (compression (1, 0, 1) for fixed pressure, pure
//! shear (1, 0, −1) for fixed τ) take the amplitudes that keep their conditions; the modulus
//! dσ_xy/dγ is the σ_xy row along δe = (0, 1, 0) + Σ x_k·f_k — the Schur complement of C over
//! the free directions, with the pre-stress terms above. At σ₀ = −P₀·I: fixed pressure
//! G_P = C₁₁ − (C₀₁ + C₂₁)²/(cᵀCc), fixed τ G_τ = C₁₁ − (C₀₁ − C₂₁)²/(dᵀCd).

use crate::fire::{self, BoxDirections, FireParams, Outcome, Residuals};
use crate::newton::{Newton, NewtonParams, Relaxation};
use crate::{SimError, Termination};
use jamkit_core::{
    evaluate, Cell, CoreError, NeighborList, Observables, Packing, PairPotential, Real,
};

pub use jamkit_core::Boundary;

/// The free box coordinates of the parametrisation in the module docs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BoxCoords {
    /// ln s: A = s²·A₀ (dimensionless).
    pub ln_scale: Real,
    /// η: the pure shear D(η) = diag(e^η, e^−η) (dimensionless).
    pub eta: Real,
}

impl BoxCoords {
    fn get(&self, k: usize) -> Real {
        if k == 0 {
            self.ln_scale
        } else {
            self.eta
        }
    }
    fn set(&mut self, k: usize, v: Real) {
        if k == 0 {
            self.ln_scale = v
        } else {
            self.eta = v
        }
    }
}

/// The box h = s·D(η)·S(γ)·h₀ (module docs) for the unstrained box `cell0`; an error if
/// the coordinates are so large that the box is not finite.
pub fn boundary_cell(cell0: &Cell, gamma: Real, q: BoxCoords) -> Result<Cell, CoreError> {
    let s = q.ln_scale.exp();
    let (ep, em) = (q.eta.exp(), (-q.eta).exp());
    Cell::new(
        s * ep * cell0.lxx(),
        s * ep * (cell0.lyx() + gamma * cell0.lyy()),
        s * em * cell0.lyy(),
    )
}

/// The coordinates (ln s, η) of a box `cell` of the form [`boundary_cell`] relative to
/// `cell0` (they do not depend on γ).
pub fn box_coords(cell0: &Cell, cell: &Cell) -> BoxCoords {
    let (rx, ry) = (cell.lxx() / cell0.lxx(), cell.lyy() / cell0.lyy());
    BoxCoords {
        ln_scale: 0.5 * (rx * ry).ln(),
        eta: 0.5 * (rx / ry).ln(),
    }
}

/// Generalised forces ∂H/∂(ln s) = 2A·(P₀ − P) and ∂H_τ/∂η = 2A·(τ − τ₀) (k·R_s², module
/// docs) of a state with stress `stress` ([σxx, σxy, σyy], k) in a box of area `area`.
pub fn box_forces(stress: [Real; 3], area: Real, p0: Real, tau0: Real) -> [Real; 2] {
    let p = -0.5 * (stress[0] + stress[2]);
    let tau = 0.5 * (stress[0] - stress[2]);
    [2.0 * area * (p0 - p), 2.0 * area * (tau - tau0)]
}

/// dσ_xy/dγ (k) of a state with elastic constants `c` (k, on (ε_xx, ε_xy, ε_yy), enthalpy at
/// `p0`), stress `stress` ([σxx, σxy, σyy], k) under `boundary` (module docs: the Schur
/// complement of C over the free box directions with the pre-stress terms).
pub fn linear_shear_modulus(
    boundary: Boundary,
    c: &[[Real; 3]; 3],
    stress: [Real; 3],
    p0: Real,
) -> Real {
    let e = crate::response::box_shear_strain(boundary, c, stress, p0);
    crate::response::free_box::shear_stress_rate(c, stress, e)
}

/// Largest step of a box coordinate (ln s or η) in one quasi-Newton iteration.
pub const MAX_BOX_STEP: Real = 0.02;

/// Outer (box) iterations of one relaxation before it is declared not converged.
const MAX_BOX_ITERATIONS: usize = 60;

/// Halvings of a step that does not lower the residual.
const MAX_HALVINGS: usize = 12;

/// The targets and the reusable state of the free-box relaxation of one shear path.
#[derive(Clone, Debug)]
pub(crate) struct BoxRelaxer {
    /// The free coordinate indices (0 = ln s, 1 = η).
    free: Vec<usize>,
    /// Target pressure P₀ (k).
    p0: Real,
    /// Target deviatoric stress τ₀ (k).
    pub(crate) tau0: Real,
    /// Jacobian of the residuals in the free coordinates (row = residual, column = coord).
    jac: Option<[[Real; 2]; 2]>,
    /// Outer iterations so far.
    pub(crate) iterations: usize,
    /// Relaxations that took the robust (FIRE) path so far.
    pub(crate) robust_relaxations: usize,
}

/// Largest excursion of ln s or η in one robust (FIRE) relaxation: beyond it no state that
/// holds the imposed stresses is "nearby" ([`Termination::Unbounded`]).
pub const MAX_BOX_EXCURSION: Real = 0.25;

/// Force and stress tolerance of the first, loose FIRE round of the robust path (relative,
/// as in [`FireParams`]); the nested iteration polishes from there.
const ROBUST_LOOSE_TOL: Real = 1e-6;

/// A relaxed trial state of the outer iteration.
struct Trial {
    p: Packing,
    q: BoxCoords,
    r: [Real; 2],
    /// Pressure P of the relaxed state (k).
    pressure: Real,
    rel: Relaxation,
}

impl Trial {
    fn norm(&self, k: usize) -> Real {
        self.r[..k].iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    /// The tolerance of the stress residuals: the stress tolerance of creation, or the
    /// round-off floor of the stresses — the fixed-box force floor scaled by P/P₀ (an
    /// absolute stress error c·ε·L/δ̄·P, the residuals being relative to P₀), which is the
    /// floor at P₀ for a state at P₀ and does not blow up in a state that lost its load.
    fn stress_tol(&self, stress_tol: Real, p0: Real) -> Real {
        let scaled = self.rel.outcome.floor * (self.pressure / p0).abs();
        if scaled.is_finite() {
            stress_tol.max(scaled)
        } else {
            stress_tol
        }
    }
}

/// Add the work of `extra` to `acc` (iterations, evaluations, builds, CG, nudges).
fn accumulate(acc: &mut Relaxation, extra: &Relaxation) {
    acc.outcome.iterations += extra.outcome.iterations;
    acc.outcome.evaluations += extra.outcome.evaluations;
    acc.outcome.neighbor_builds += extra.outcome.neighbor_builds;
    acc.cg_iterations += extra.cg_iterations;
    acc.fire_fallback |= extra.fire_fallback;
    acc.nudges += extra.nudges;
}

impl BoxRelaxer {
    /// The relaxer of `boundary` at target pressure `p0` and deviatoric stress `tau0`.
    pub(crate) fn new(boundary: Boundary, p0: Real, tau0: Real) -> Self {
        let mut free = Vec::new();
        if boundary.free_area() {
            free.push(0);
        }
        if boundary.free_aspect() {
            free.push(1);
        }
        Self {
            free,
            p0,
            tau0,
            jac: None,
            iterations: 0,
            robust_relaxations: 0,
        }
    }

    /// Residuals ((P − P₀)/P₀, (τ − τ₀)/P₀) of the free coordinates, in order, and P (k).
    fn residuals<P: PairPotential>(
        &self,
        p: &Packing,
        nl: &NeighborList,
        pot: &P,
    ) -> ([Real; 2], Real) {
        let obs = Observables::from_evaluation(p, &evaluate(p, nl, pot));
        let all = [
            (obs.pressure - self.p0) / self.p0,
            (obs.tau - self.tau0) / self.p0,
        ];
        let mut r = [0.0; 2];
        for (k, &c) in self.free.iter().enumerate() {
            r[k] = all[c];
        }
        (r, obs.pressure)
    }

    /// Relax the particles of `base` in the box at coordinates `q`, strain `gamma`.
    #[allow(clippy::too_many_arguments)]
    fn trial<P: PairPotential>(
        &self,
        base: &Packing,
        cell0: &Cell,
        gamma: Real,
        q: BoxCoords,
        newton: &mut Newton,
        nl: &mut NeighborList,
        pot: &P,
        params: &NewtonParams,
    ) -> Result<Trial, SimError> {
        let mut p = base.clone();
        p.set_cell_affine(boundary_cell(cell0, gamma, q)?);
        let rel = newton.relax(&mut p, nl, pot, params)?;
        let (r, pressure) =
            if rel.outcome.converged() || rel.outcome.reason == Termination::NoContacts {
                self.residuals(&p, nl, pot)
            } else {
                ([Real::NAN; 2], Real::NAN)
            };
        Ok(Trial {
            p,
            q,
            r,
            pressure,
            rel,
        })
    }

    /// Relax `base` at strain `gamma` with the particles and the free box coordinates
    /// (module docs), starting from the coordinates of `base`'s own box. `base` is replaced
    /// by the relaxed packing. The nested quasi-Newton is the fast path; when it does not
    /// converge to a stable root, FIRE over the particles and the free box directions
    /// ([`crate::fire::minimize_boundary`]) relaxes the same start, and the nested iteration
    /// polishes its result. `base` need not be relaxed at its own box (a failed fixed-box
    /// start goes to the robust path).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn relax<P: PairPotential>(
        &mut self,
        base: &mut Packing,
        cell0: &Cell,
        gamma: Real,
        newton: &mut Newton,
        nl: &mut NeighborList,
        pot: &P,
        params: &NewtonParams,
    ) -> Result<Relaxation, SimError> {
        let start = base.clone();
        let fast = self.relax_nested(base, cell0, gamma, newton, nl, pot, params)?;
        let done = match fast.outcome.reason {
            Termination::Converged => self.stable(),
            Termination::NoContacts => true,
            _ => false,
        };
        if done {
            return Ok(fast);
        }
        self.robust_relaxations += 1;
        *base = start;
        let dirs = BoxDirections {
            area: self.free.contains(&0),
            aspect: self.free.contains(&1),
            tau0: self.tau0,
            max_excursion: MAX_BOX_EXCURSION,
        };
        // FIRE to a loose tolerance first (the nested iteration converges fast from there),
        // then to the full one if the polish fails
        let loose = FireParams {
            force_tol: params.fire.force_tol.max(ROBUST_LOOSE_TOL),
            stress_tol: params.fire.stress_tol.max(ROBUST_LOOSE_TOL),
            ..params.fire.clone()
        };
        let mut work = fast;
        let mut last = None;
        for fire_params in [&loose, &params.fire] {
            let fire_out = fire::minimize_boundary(base, nl, pot, dirs, fire_params)?;
            work.outcome.iterations += fire_out.iterations;
            work.outcome.evaluations += fire_out.evaluations;
            work.outcome.neighbor_builds += fire_out.neighbor_builds;
            work.fire_fallback = true;
            last = Some(fire_out);
            if !fire_out.converged() {
                break;
            }
            self.jac = None;
            let fired = base.clone();
            let polished = self.relax_nested(base, cell0, gamma, newton, nl, pot, params)?;
            accumulate(&mut work, &polished);
            if polished.outcome.reason == Termination::Converged
                || polished.outcome.reason == Termination::NoContacts
            {
                let mut rel = polished;
                rel.outcome.iterations = work.outcome.iterations;
                rel.outcome.evaluations = work.outcome.evaluations;
                rel.outcome.neighbor_builds = work.outcome.neighbor_builds;
                rel.cg_iterations = work.cg_iterations;
                rel.fire_fallback = true;
                rel.nudges = work.nudges;
                return Ok(rel);
            }
            *base = fired;
        }
        // FIRE's last state by FIRE's criteria (not converged, or converged by FIRE but not
        // by the polish): reported as such
        let mut rel = work;
        if let Some(out) = last {
            rel.outcome = Outcome {
                iterations: work.outcome.iterations,
                evaluations: work.outcome.evaluations,
                neighbor_builds: work.outcome.neighbor_builds,
                ..out
            };
        }
        Ok(rel)
    }

    /// Whether the last Jacobian (if any) says the root is a stable state: the relaxed
    /// stiffness along each free direction positive, i.e. d(P − P₀)/d ln s < 0 and
    /// d(τ − τ₀)/dη > 0 (both free: the sign-corrected 2×2 Jacobian has positive trace and
    /// determinant). Without a Jacobian the state continues a stable one and counts as stable.
    fn stable(&self) -> bool {
        let Some(j) = self.jac else {
            return true;
        };
        let sign = |c: usize| if c == 0 { -1.0 } else { 1.0 };
        match self.free.as_slice() {
            [c] => sign(*c) * j[0][0] > 0.0,
            [c0, c1] => {
                let m = [
                    [sign(*c0) * j[0][0], sign(*c0) * j[0][1]],
                    [sign(*c1) * j[1][0], sign(*c1) * j[1][1]],
                ];
                m[0][0] + m[1][1] > 0.0 && m[0][0] * m[1][1] - m[0][1] * m[1][0] > 0.0
            }
            _ => true,
        }
    }

    /// The nested relaxation (fast path of [`BoxRelaxer::relax`]).
    #[allow(clippy::too_many_arguments)]
    fn relax_nested<P: PairPotential>(
        &mut self,
        base: &mut Packing,
        cell0: &Cell,
        gamma: Real,
        newton: &mut Newton,
        nl: &mut NeighborList,
        pot: &P,
        params: &NewtonParams,
    ) -> Result<Relaxation, SimError> {
        let k = self.free.len();
        let q0 = box_coords(cell0, &base.cell);
        let mut cur = self.trial(base, cell0, gamma, q0, newton, nl, pot, params)?;
        let mut total = cur.rel;
        let stress_tol = params.fire.stress_tol;
        let p0 = self.p0;
        let free = self.free.clone();
        let mut finish = |cur: Trial, total: &mut Relaxation, reason: Option<Termination>| {
            let tol = cur.stress_tol(stress_tol, p0);
            let mut rel = cur.rel;
            let norm = cur.norm(k);
            rel.outcome.reason = match reason {
                Some(r) => r,
                None if !rel.outcome.converged() => rel.outcome.reason,
                None if norm <= tol => Termination::Converged,
                None => Termination::MaxIterations,
            };
            rel.outcome.tolerance = rel.outcome.tolerance.max(tol);
            let mut res = Residuals {
                force: rel.outcome.residuals.force,
                ..Default::default()
            };
            for (kk, &c) in free.iter().enumerate() {
                if c == 0 {
                    res.pressure = cur.r[kk].abs();
                } else {
                    res.tau = cur.r[kk].abs();
                }
            }
            rel.outcome.residuals = res;
            rel.outcome.iterations = total.outcome.iterations;
            rel.outcome.evaluations = total.outcome.evaluations;
            rel.outcome.neighbor_builds = total.outcome.neighbor_builds;
            rel.cg_iterations = total.cg_iterations;
            rel.fire_fallback = total.fire_fallback;
            rel.nudges = total.nudges;
            *base = cur.p;
            Ok(rel)
        };
        let mut fresh = false;
        let mut compress: Real = 0.5e-4;
        for _ in 0..MAX_BOX_ITERATIONS {
            if !(cur.rel.outcome.converged() || cur.rel.outcome.reason == Termination::NoContacts) {
                return finish(cur, &mut total, None);
            }
            // unjammed at fixed area: U = 0 is the minimum, nothing holds a stress
            if cur.rel.outcome.reason == Termination::NoContacts && !self.free.contains(&0) {
                return finish(cur, &mut total, Some(Termination::NoContacts));
            }
            // unjammed under a free area: compress in growing steps until contacts carry load
            if cur.rel.outcome.reason == Termination::NoContacts && self.free.first() == Some(&0) {
                self.iterations += 1;
                compress = (2.0 * compress).min(MAX_BOX_STEP);
                let mut q = cur.q;
                q.ln_scale -= compress;
                let t = self.trial(&cur.p, cell0, gamma, q, newton, nl, pot, params)?;
                accumulate(&mut total, &t.rel);
                cur = t;
                self.jac = None;
                continue;
            }
            let tol = cur.stress_tol(stress_tol, p0);
            if cur.rel.outcome.converged() && cur.norm(k) <= tol {
                return finish(cur, &mut total, None);
            }
            self.iterations += 1;
            if self.jac.is_none() {
                let j =
                    self.fd_jacobian(&cur, cell0, gamma, newton, nl, pot, params, &mut total)?;
                match j {
                    Some(j) => self.jac = Some(j),
                    None => return finish(cur, &mut total, Some(Termination::MaxIterations)),
                }
                fresh = true;
            }
            let j = self.jac.expect("set above");
            let Some(mut dq) = solve(&j, &cur.r, k) else {
                if fresh {
                    return finish(cur, &mut total, Some(Termination::MaxIterations));
                }
                self.jac = None;
                continue;
            };
            let big = dq[..k].iter().fold(0.0, |m: Real, x| m.max(x.abs()));
            if big > MAX_BOX_STEP {
                for x in dq.iter_mut() {
                    *x *= MAX_BOX_STEP / big;
                }
            }
            let mut accepted = false;
            for _ in 0..MAX_HALVINGS {
                let mut q = cur.q;
                for (kk, &c) in self.free.iter().enumerate() {
                    q.set(c, q.get(c) + dq[kk]);
                }
                let t = self.trial(&cur.p, cell0, gamma, q, newton, nl, pot, params)?;
                accumulate(&mut total, &t.rel);
                let usable =
                    t.rel.outcome.converged() || t.rel.outcome.reason == Termination::NoContacts;
                if usable {
                    // Broyden update with the secant of this step
                    let mut jn = self.jac.expect("set above");
                    let dr: Vec<Real> = (0..k).map(|i| t.r[i] - cur.r[i]).collect();
                    let dq2: Real = dq[..k].iter().map(|x| x * x).sum();
                    if dq2 > 0.0 {
                        for i in 0..k {
                            let jdq: Real = (0..k).map(|l| jn[i][l] * dq[l]).sum();
                            for l in 0..k {
                                jn[i][l] += (dr[i] - jdq) * dq[l] / dq2;
                            }
                        }
                        if jn.iter().flatten().all(|x| x.is_finite()) {
                            self.jac = Some(jn);
                        }
                    }
                }
                if usable && t.norm(k) < cur.norm(k) {
                    cur = t;
                    accepted = true;
                    fresh = false;
                    break;
                }
                if !fresh {
                    break; // refresh the Jacobian first
                }
                for x in dq.iter_mut() {
                    *x *= 0.5;
                }
            }
            if !accepted {
                if fresh {
                    return finish(cur, &mut total, Some(Termination::MaxIterations));
                }
                self.jac = None;
            }
        }
        finish(cur, &mut total, None)
    }

    /// Finite-difference Jacobian of the residuals at `cur` (steps 1e-3·P₀, one-sided towards
    /// the root); `None` if a probe could not be relaxed.
    #[allow(clippy::too_many_arguments)]
    fn fd_jacobian<P: PairPotential>(
        &self,
        cur: &Trial,
        cell0: &Cell,
        gamma: Real,
        newton: &mut Newton,
        nl: &mut NeighborList,
        pot: &P,
        params: &NewtonParams,
        total: &mut Relaxation,
    ) -> Result<Option<[[Real; 2]; 2]>, SimError> {
        let k = self.free.len();
        let mut j = [[0.0; 2]; 2];
        for (col, &c) in self.free.iter().enumerate() {
            // compress (ln s down) when P < P₀, pure-shear towards the residual's sign
            let sign = if cur.r[col] < 0.0 { -1.0 } else { 1.0 };
            let h = sign * 1e-3 * self.p0.min(1.0);
            let mut q = cur.q;
            q.set(c, q.get(c) + h);
            let t = self.trial(&cur.p, cell0, gamma, q, newton, nl, pot, params)?;
            accumulate(total, &t.rel);
            if !(t.rel.outcome.converged() || t.rel.outcome.reason == Termination::NoContacts) {
                return Ok(None);
            }
            for (row, jr) in j.iter_mut().enumerate().take(k) {
                jr[col] = (t.r[row] - cur.r[row]) / h;
            }
        }
        Ok(Some(j))
    }
}

/// Solve J·dq = −r in the first `k` coordinates.
fn solve(j: &[[Real; 2]; 2], r: &[Real; 2], k: usize) -> Option<[Real; 2]> {
    let dq = match k {
        1 => [-r[0] / j[0][0], 0.0],
        _ => {
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            [
                -(r[0] * j[1][1] - j[0][1] * r[1]) / det,
                -(j[0][0] * r[1] - j[1][0] * r[0]) / det,
            ]
        }
    };
    dq[..k].iter().all(|x| x.is_finite()).then_some(dq)
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamkit_core::{Harmonic, NeighborList};

    #[test]
    fn names_round_trip_and_bad_names_are_named() {
        for &b in Boundary::ALL {
            assert_eq!(b.as_str().parse::<Boundary>().unwrap(), b);
        }
        let e = "fixed-volume".parse::<Boundary>().unwrap_err();
        assert!(e.to_string().contains("'fixed-volume'"), "{e}");
        assert!(e.to_string().contains("fixed-shear-stress"), "{e}");
    }

    #[test]
    fn rigidity_counts() {
        assert_eq!(Boundary::FixedArea.min_rigid_contacts(10), 19);
        assert_eq!(Boundary::FixedPressure.min_rigid_contacts(10), 19);
        assert_eq!(Boundary::FixedShearStress.min_rigid_contacts(10), 20);
        assert_eq!(
            Boundary::FixedPressureAndShearStress.min_rigid_contacts(10),
            20
        );
        assert_eq!(Boundary::FixedShearStress.min_rigid_contacts(0), 0);
    }

    #[test]
    fn coordinates_round_trip() {
        let c0 = Cell::new(9.0, 1.5, 11.0).unwrap();
        let q = BoxCoords {
            ln_scale: 0.03,
            eta: -0.02,
        };
        let c = boundary_cell(&c0, 0.1, q).unwrap();
        let back = box_coords(&c0, &c);
        assert!((back.ln_scale - q.ln_scale).abs() < 1e-14);
        assert!((back.eta - q.eta).abs() < 1e-14);
        assert!((c.area() - c0.area() * (0.06 as Real).exp()).abs() < 1e-12);
        // s = 1, η = 0 is simple shear
        assert_eq!(
            boundary_cell(&c0, 0.1, BoxCoords::default()).unwrap(),
            c0.sheared(0.1)
        );
    }

    /// A jammed-looking overlapping packing in a tilted box (forces need not balance: the
    /// generalised forces hold at fixed fractional coordinates).
    fn overlapping() -> Packing {
        let n = 24;
        let radii = Packing::bidisperse_radii(n);
        let cell = Cell::new(8.5, 1.3, 9.5).unwrap();
        let mut s: u64 = 7;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as Real / (1u64 << 53) as Real
        };
        let frac = (0..n).map(|_| [next(), next()]).collect();
        Packing::new(cell, frac, radii, 3e-3).unwrap()
    }

    /// ∂H_P/∂ln s = 2A(P₀ − P) and ∂H_τ/∂η = 2A(τ − τ₀) against central differences of H at
    /// fixed fractional coordinates, at a point with γ, s and η all non-zero.
    #[test]
    fn generalised_forces_match_finite_differences() {
        let p = overlapping();
        let cell0 = p.cell;
        let pot = Harmonic::default();
        let gamma = 0.013;
        let q = BoxCoords {
            ln_scale: 0.004,
            eta: -0.006,
        };
        let tau0 = 2e-3;
        let h_of = |q: BoxCoords| {
            let mut pp = p.clone();
            pp.set_cell_affine(boundary_cell(&cell0, gamma, q).unwrap());
            let mut nl = NeighborList::new(0.5);
            nl.update(&pp).unwrap();
            let o = Observables::from_evaluation(&pp, &evaluate(&pp, &nl, &pot));
            let a = pp.cell.area();
            (
                o.energy + pp.p0 * a,
                o.energy - 2.0 * tau0 * a * q.eta,
                o.stress,
                a,
            )
        };
        let (_, _, stress, area) = h_of(q);
        let f = box_forces(stress, area, p.p0, tau0);
        assert!(f[0].abs() > 1e-3 && f[1].abs() > 1e-3, "{f:?}");
        let h = 1e-6;
        let shift = |dl: Real, de: Real| BoxCoords {
            ln_scale: q.ln_scale + dl,
            eta: q.eta + de,
        };
        let fd_p = (h_of(shift(h, 0.0)).0 - h_of(shift(-h, 0.0)).0) / (2.0 * h);
        let fd_t = (h_of(shift(0.0, h)).1 - h_of(shift(0.0, -h)).1) / (2.0 * h);
        assert!(
            (fd_p - f[0]).abs() < 1e-6 * f[0].abs(),
            "{fd_p} vs {}",
            f[0]
        );
        assert!(
            (fd_t - f[1]).abs() < 1e-6 * f[1].abs(),
            "{fd_t} vs {}",
            f[1]
        );
        // the simple-shear force: ∂U/∂γ = A·e^{2η}·σxy
        let u_of = |g: Real| {
            let mut pp = p.clone();
            pp.set_cell_affine(boundary_cell(&cell0, g, q).unwrap());
            let mut nl = NeighborList::new(0.5);
            nl.update(&pp).unwrap();
            evaluate(&pp, &nl, &pot).energy
        };
        let fd_g = (u_of(gamma + h) - u_of(gamma - h)) / (2.0 * h);
        let exact = area * (2.0 * q.eta).exp() * stress[1];
        assert!(
            (fd_g - exact).abs() < 1e-6 * exact.abs(),
            "{fd_g} vs {exact}"
        );
    }

    /// The linear modulus reduces to the Schur complement at an isotropic stress.
    #[test]
    fn modulus_is_the_schur_complement_at_isotropic_stress() {
        let c = [[2.0, 0.3, 0.7], [0.3, 0.5, -0.2], [0.7, -0.2, 1.6]];
        let p0 = 1e-2;
        let s = [-p0, 0.0, -p0];
        let g = |b| linear_shear_modulus(b, &c, s, p0);
        assert_eq!(g(Boundary::FixedArea), 0.5);
        let ctc = 2.0 + 2.0 * 0.7 + 1.6;
        let dtd = 2.0 - 2.0 * 0.7 + 1.6;
        let gp = 0.5 - (0.3 - 0.2 as Real).powi(2) / ctc;
        let gt = 0.5 - (0.3 + 0.2 as Real).powi(2) / dtd;
        assert!((g(Boundary::FixedPressure) - gp).abs() < 1e-15);
        assert!((g(Boundary::FixedShearStress) - gt).abs() < 1e-15);
        // both free: the Schur complement over the 2×2 block (c, d)
        let m = [[ctc, 2.0 - 1.6], [2.0 - 1.6, dtd]];
        let b = [0.3 - 0.2, 0.3 + 0.2];
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let quad = (b[0] * (m[1][1] * b[0] - m[0][1] * b[1])
            + b[1] * (m[0][0] * b[1] - m[1][0] * b[0]))
            / det;
        assert!((g(Boundary::FixedPressureAndShearStress) - (0.5 - quad)).abs() < 1e-15);
    }
}
