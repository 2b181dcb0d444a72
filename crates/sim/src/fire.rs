//! FIRE energy minimisation over particle positions and, optionally, the box.
//!
//! The Fast Inertial Relaxation Engine (Bitzek, Koskinen, Gähler, Moseler & Gumbsch,
//! PRL 97, 170201 (2006)) runs damped molecular dynamics with unit masses and mixes the
//! velocity towards the force direction while the power F·v stays positive; on an uphill
//! step it halves the time step, steps back half a step and stops. We integrate with
//! semi-implicit Euler and the half step back, the improvements of FIRE 2.0 (Guénolé et al.,
//! Comput. Mater. Sci. 175, 109584 (2020)).
//!
//! With [`BoxMode::Free`] the enthalpy H = U + P0·A is minimised over positions and the three
//! box degrees of freedom. The box moves by strains h → (I+ε)h with ε = [[εxx, εxy], [0, εyy]]
//! and particles follow affinely (fractional coordinates fixed). The generalised coordinates
//! of the box are ξ = L·ε (L = √A, units of length) with unit mass, and their force is
//! −∂H/∂ξ = −M/L with M = W + P0·A·I (virial W = A·σ), which vanishes exactly when
//! σ = −P0·I. With [`BoxMode::Fixed`] only the particles move (energy minimisation).
//!
//! **Convergence is decided on forces and stresses** (never on changes of H): the largest net
//! force on a non-rattler relative to the mean contact force, and for a free box |P−P0|/P0,
//! |σxy|/P0 and |τ|/P0, must each fall below the tolerance — or below the round-off floor
//! c·ε·L/δ̄ (ε the machine epsilon, L the box size, δ̄ the mean overlap: positions carry an
//! absolute error ε·L, overlaps inherit it) when that is larger. The floor used is reported.

use crate::SimError;
use jamkit_core::{
    contacts, evaluate_forces_with, evaluate_with, observables::strain_gradient, rattler_analysis,
    Evaluation, NeighborList, Packing, PairPotential, RattlerAnalysis, Real,
};

/// Whether the box relaxes with the particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxMode {
    /// Fixed box: minimise U over positions.
    Fixed,
    /// Free box: minimise H = U + P0·A over positions and (Lxx, Lyx, Lyy).
    Free,
}

/// The free box directions of a shear boundary condition, for [`minimize_boundary`]: the
/// isotropic scale s (ln s, at the target pressure P0 = `p.p0`) and/or the lab-frame pure shear
/// η (at the deviatoric stress `tau0`), in the parametrisation h = s·D(η)·S(γ)·h₀ of
/// [`crate::boundary`]; the simple shear γ stays imposed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxDirections {
    /// Whether ln s relaxes (at P0).
    pub area: bool,
    /// Whether η relaxes (at `tau0`).
    pub aspect: bool,
    /// Target deviatoric stress τ0 = (σxx − σyy)/2 (k).
    pub tau0: Real,
    /// Largest excursion of ln s or of η from the start of the run (dimensionless); beyond
    /// it the run stops with [`Termination::Unbounded`].
    pub max_excursion: Real,
}

/// What moves besides the particles: internal form of [`BoxMode`] and [`BoxDirections`].
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Fixed,
    Free,
    Partial(BoxDirections),
}

/// FIRE parameters. Defaults follow Bitzek et al. (2006): N_min = 5, f_inc = 1.1,
/// f_dec = 0.5, α_start = 0.1, f_α = 0.99, Δt_max = 10·Δt_start; time in units of
/// √(m/k) with m = 1, k = 1, where the stiffest pair mode has ω ≈ 2√k (Δt_max = 0.5 keeps
/// the integrator stable at Z ≈ 6).
#[derive(Clone, Debug, PartialEq)]
pub struct FireParams {
    /// Initial time step Δt (√(m/k)).
    pub dt_start: Real,
    /// Largest time step.
    pub dt_max: Real,
    /// Smallest time step after repeated uphill steps.
    pub dt_min: Real,
    /// Steps with positive power before Δt grows (N_min, the "delay").
    pub n_delay: usize,
    /// Δt growth factor.
    pub f_inc: Real,
    /// Δt shrink factor on an uphill step.
    pub f_dec: Real,
    /// Initial mixing α.
    pub alpha_start: Real,
    /// α decay factor.
    pub f_alpha: Real,
    /// Iteration budget.
    pub max_iter: usize,
    /// Target of the largest non-rattler net force relative to the mean contact force.
    pub force_tol: Real,
    /// Target of |P−P0|, |σxy|, |τ| relative to P0 (free box only).
    pub stress_tol: Real,
    /// c in the round-off floor c·ε·L/δ̄.
    pub floor_factor: Real,
    /// Largest move of each box coordinate ξ = L·ε in one iteration (R_s; [`BoxMode::Free`]
    /// only), or `None` for no cap. The reference code caps |Δ(Lα)|, |Δ(Lδ)|, |ΔL| at 1e-5
    /// per iteration: a slow box, a slower quench (denser packings near jamming). Only the
    /// step is capped, not the box velocity.
    pub box_step_cap: Option<Real>,
}

impl Default for FireParams {
    fn default() -> Self {
        Self {
            dt_start: 0.05,
            dt_max: 0.5,
            dt_min: 1e-4,
            n_delay: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha_start: 0.1,
            f_alpha: 0.99,
            max_iter: 5_000_000,
            force_tol: 1e-12,
            stress_tol: 1e-12,
            floor_factor: 4.0,
            box_step_cap: None,
        }
    }
}

impl FireParams {
    /// Check the parameters once.
    pub fn validate(&self) -> Result<(), SimError> {
        let pos = |name: &'static str, v: Real| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::InvalidParameter {
                    name,
                    value: v.to_string(),
                    why: "must be positive and finite",
                })
            }
        };
        pos("dt_start", self.dt_start)?;
        pos("dt_max", self.dt_max)?;
        pos("dt_min", self.dt_min)?;
        pos("force_tol", self.force_tol)?;
        pos("stress_tol", self.stress_tol)?;
        if let Some(cap) = self.box_step_cap {
            pos("box_step_cap", cap)?;
        }
        if !(self.f_inc > 1.0
            && self.f_dec > 0.0
            && self.f_dec < 1.0
            && self.f_alpha > 0.0
            && self.f_alpha <= 1.0)
        {
            return Err(SimError::InvalidParameter {
                name: "f_inc/f_dec/f_alpha",
                value: format!("{}/{}/{}", self.f_inc, self.f_dec, self.f_alpha),
                why: "need f_inc > 1, 0 < f_dec < 1, 0 < f_alpha <= 1",
            });
        }
        if !(self.alpha_start > 0.0 && self.alpha_start < 1.0) {
            return Err(SimError::InvalidParameter {
                name: "alpha_start",
                value: self.alpha_start.to_string(),
                why: "must lie in (0, 1)",
            });
        }
        Ok(())
    }
}

pub use jamkit_core::Termination;

/// Residuals of a state, each relative as defined in the module docs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Residuals {
    /// Largest net force on a non-rattler / mean contact force.
    pub force: Real,
    /// |P − P0| / P0 (0 for a fixed box).
    pub pressure: Real,
    /// |σxy| / P0 (0 for a fixed box).
    pub shear_stress: Real,
    /// |τ| / P0 (0 for a fixed box).
    pub tau: Real,
}

impl Residuals {
    /// The largest of the four.
    pub fn max(&self) -> Real {
        self.force
            .max(self.pressure)
            .max(self.shear_stress)
            .max(self.tau)
    }
}

/// What a minimisation did: convergence as data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Why it stopped.
    pub reason: Termination,
    /// FIRE iterations.
    pub iterations: usize,
    /// Energy/force evaluations.
    pub evaluations: usize,
    /// Neighbour-list rebuilds.
    pub neighbor_builds: usize,
    /// Final residuals.
    pub residuals: Residuals,
    /// The tolerance actually applied: max(requested, round-off floor).
    pub tolerance: Real,
    /// The round-off floor c·ε·L/δ̄ at the end.
    pub floor: Real,
}

impl Outcome {
    /// Whether the criteria were met.
    pub fn converged(&self) -> bool {
        self.reason == Termination::Converged
    }
}

/// Largest net force on a rattler, relative to the mean contact force, that still counts as
/// relaxed. Rattlers carry no load, so the design guide's criterion ignores them; but the
/// geometric rattler rule assumes force balance, and in a state far from it (after an affine
/// step, or early in a minimisation) it can declare much of the network "rattlers" and hide
/// large forces. A loose bound on rattler forces rules such states out.
pub(crate) const RATTLER_FORCE_TOL: Real = 1e-6;

/// The force residual of the design guide and its round-off floor (both relative to the mean
/// contact force, the floor including `floor_factor`): the largest net force on a non-rattler
/// — or the largest of all when a rattler's force exceeds [`RATTLER_FORCE_TOL`] or there is
/// no network. Shared by FIRE and the Newton relaxation.
pub(crate) fn force_residual(
    p: &Packing,
    ra: &RattlerAnalysis,
    e: &Evaluation,
    floor_factor: Real,
) -> (Real, Real) {
    let fmean = e.force_sum / e.contacts.max(1) as Real;
    if !(fmean > 0.0) {
        return (Real::INFINITY, Real::INFINITY);
    }
    let (network, rattlers) = ra.max_forces(&e.forces);
    let (network, rattlers) = (network / fmean, rattlers / fmean);
    let res = if ra.contacts == 0 || rattlers > RATTLER_FORCE_TOL {
        network.max(rattlers)
    } else {
        network
    };
    (res, floor_factor * round_off_floor(p, fmean))
}

/// Residuals of the current evaluation; `exact` judges forces by [`force_residual`] (costs a
/// contact analysis), otherwise by the largest force of all, an upper bound. Also returns the
/// round-off floor (before the factor c).
fn residuals(
    p: &Packing,
    nl: &NeighborList,
    e: &Evaluation,
    mode: Kind,
    exact: bool,
) -> (Residuals, Real) {
    let fmax2 = e
        .forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1])
        .fold(0.0, Real::max);
    let (mut r, floor) = cheap_residuals(p, e, mode, fmax2);
    if exact && e.contacts > 0 {
        let ra = rattler_analysis(p.n(), &contacts(p, nl));
        r.force = force_residual(p, &ra, e, 1.0).0;
    }
    (r, floor)
}

/// Minimise `p` in place with FIRE. `nl` is rebuilt whenever needed. Returns the outcome;
/// errors only for invalid parameters or state (see [`SimError`]).
pub fn minimize<P: PairPotential>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    mode: BoxMode,
    params: &FireParams,
) -> Result<Outcome, SimError> {
    minimize_until(p, nl, pot, mode, params, |_, _| false)
}

/// [`minimize`] with an extra stop condition, called every iteration with the current state
/// and evaluation (used to end early, e.g. once large overlaps are resolved).
pub fn minimize_until<P: PairPotential, S: FnMut(&Packing, &Evaluation) -> bool>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    mode: BoxMode,
    params: &FireParams,
    stop: S,
) -> Result<Outcome, SimError> {
    minimize_observed(p, nl, pot, mode, params, stop, |_, _, _| {})
}

/// The integrator's state at one FIRE iteration, for diagnostics ([`minimize_observed`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FireStep {
    /// Iteration number (1 for the first step).
    pub iter: usize,
    /// The time step about to be taken (√(m/k)).
    pub dt: Real,
    /// The mixing α about to be applied.
    pub alpha: Real,
    /// Power F·v before the step (particles and box), k·R_s/√(m/k).
    pub power: Real,
    /// The box's share Σ w_k·f_k of the power.
    pub box_power: Real,
    /// Σ|v_i|² of the particles before the step (R_s²·k/m).
    pub particle_v2: Real,
    /// Σ w_k² of the three box coordinates ξ = L·ε before the step (same units).
    pub box_v2: Real,
    /// The generalised box forces −∂H/∂ξ (k·R_s).
    pub box_force: [Real; 3],
    /// Whether this iteration was an uphill step (P ≤ 0): velocities were zeroed.
    pub restart: bool,
}

/// [`minimize_until`] with an observer called every iteration (after the convergence and
/// stop tests, before the step) with the state, its evaluation and the integrator's state.
/// On an uphill step the state passed is the one after the half step back.
pub fn minimize_observed<
    P: PairPotential,
    S: FnMut(&Packing, &Evaluation) -> bool,
    O: FnMut(&Packing, &Evaluation, &FireStep),
>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    mode: BoxMode,
    params: &FireParams,
    stop: S,
    observe: O,
) -> Result<Outcome, SimError> {
    let kind = match mode {
        BoxMode::Fixed => Kind::Fixed,
        BoxMode::Free => Kind::Free,
    };
    minimize_kind(p, nl, pot, kind, params, stop, observe)
}

/// Minimise `p` in place with FIRE over the particles and the free box directions `dirs`
/// of a shear boundary condition ([`BoxDirections`]): with the area free, H = U + P0·A over
/// ln s; with the aspect free, H = U − 2τ0·A·η over η (both: the two generalised forces
/// 2A(P0 − P) and 2A(τ − τ0) of [`crate::boundary`], followed as forces). The box
/// coordinates are ξ = L·(ln s, η) with unit mass, as in [`BoxMode::Free`]. Converged when the
/// force residual and |P − P0|/P0 (area free) and |τ − τ0|/P0 (aspect free) are below their
/// tolerances; the stress floor is the force floor scaled by P/P0 (an absolute stress error
/// of c·ε·L/δ̄·P). At fixed area a state without load is unjammed
/// ([`Termination::NoContacts`]); an excursion beyond `dirs.max_excursion` stops the run
/// ([`Termination::Unbounded`]).
pub fn minimize_boundary<P: PairPotential>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    dirs: BoxDirections,
    params: &FireParams,
) -> Result<Outcome, SimError> {
    if !(dirs.tau0.is_finite() && dirs.max_excursion > 0.0) {
        return Err(SimError::InvalidParameter {
            name: "tau0/max_excursion",
            value: format!("{}/{}", dirs.tau0, dirs.max_excursion),
            why: "need a finite tau0 and a positive excursion",
        });
    }
    let kind = if dirs.area || dirs.aspect {
        Kind::Partial(dirs)
    } else {
        Kind::Fixed
    };
    minimize_kind(p, nl, pot, kind, params, |_, _| false, |_, _, _| {})
}

/// The FIRE loop of [`minimize_observed`] and [`minimize_boundary`].
fn minimize_kind<
    P: PairPotential,
    S: FnMut(&Packing, &Evaluation) -> bool,
    O: FnMut(&Packing, &Evaluation, &FireStep),
>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    mode: Kind,
    params: &FireParams,
    mut stop: S,
    mut observe: O,
) -> Result<Outcome, SimError> {
    params.validate()?;
    p.validate()?;
    let n = p.n();
    let free = mode == Kind::Free;
    let partial = match mode {
        Kind::Partial(d) => Some(d),
        _ => None,
    };
    // box coordinates (ln s, η) moved so far (partial box only)
    let mut moved = [0.0 as Real; 2];
    let mut eval = Evaluation::default();
    let mut vel = vec![[0.0 as Real; 2]; n];
    let builds0 = nl.builds();
    nl.update(p)?;
    // upper bound on the displacement since the last list build (build-box frame)
    let mut disp = nl.max_displacement(p);
    let mut dt = params.dt_start;
    let mut alpha = params.alpha_start;
    let mut n_pos = 0usize;
    let mut wbox = [0.0 as Real; 3];
    let mut evaluations = 0usize;
    let mut iter = 0usize;
    let finish =
        |p: &Packing, nl: &NeighborList, e: &Evaluation, reason, iterations, evaluations| {
            let (res, floor) = residuals(p, nl, e, mode, true);
            Outcome {
                reason,
                iterations,
                evaluations,
                neighbor_builds: nl.builds() - builds0,
                residuals: res,
                tolerance: params.force_tol.max(params.floor_factor * floor),
                floor: params.floor_factor * floor,
            }
        };
    loop {
        // the power and norms are reduced inside the force pass, as each force is final
        let (mut power, mut f2, mut v2, mut fmax2) = (0.0, 0.0, 0.0, 0.0 as Real);
        let reduce = |i: usize, f: [Real; 2]| {
            let v = vel[i];
            power += v[0] * f[0] + v[1] * f[1];
            let ff = f[0] * f[0] + f[1] * f[1];
            f2 += ff;
            fmax2 = fmax2.max(ff);
            v2 += v[0] * v[0] + v[1] * v[1];
        };
        // at fixed box neither energy nor virial is read
        if free || partial.is_some() {
            evaluate_with(p, nl, pot, &mut eval, reduce);
        } else {
            evaluate_forces_with(p, nl, pot, &mut eval, reduce);
        }
        evaluations += 1;
        let e = &eval;
        if !(e.energy.is_finite() && f2.is_finite()) {
            return Ok(finish(p, nl, e, Termination::NonFinite, iter, evaluations));
        }
        // At fixed box an overlap-free state is an exact minimum; with a free box P0 keeps
        // compressing it, so the run goes on. Pairs whose squared distance is below d² but
        // whose distance rounds to d are counted as contacts with zero force: a state of only
        // such contacts is as unjammed as one without any (its residual is 0/0, and waiting
        // for the last of them to open can take FIRE millions of iterations).
        let compressing = free || partial.is_some_and(|d| d.area);
        if !compressing && (e.contacts == 0 || !(e.force_sum > 0.0)) {
            return Ok(finish(p, nl, e, Termination::NoContacts, iter, evaluations));
        }
        let l = p.cell.area().sqrt();
        let fbox = if free {
            let m = strain_gradient(p, e.virial);
            [-m[0] / l, -m[1] / l, -m[2] / l]
        } else if let Some(d) = partial {
            // −∂H/∂ξ for ξ = L·(ln s, η): 2A(P − P0)/L and −2A(τ − τ0)/L
            let a = p.cell.area();
            let [wxx, _, wyy] = e.virial;
            let fs = if d.area {
                (-(wxx + wyy) - 2.0 * a * p.p0) / l
            } else {
                0.0
            };
            let fe = if d.aspect {
                -((wxx - wyy) - 2.0 * a * d.tau0) / l
            } else {
                0.0
            };
            [fs, fe, 0.0]
        } else {
            [0.0; 3]
        };
        let (particle_v2, particle_power) = (v2, power);
        for k in 0..3 {
            power += wbox[k] * fbox[k];
            f2 += fbox[k] * fbox[k];
            v2 += wbox[k] * wbox[k];
        }
        let (res, floor) = cheap_residuals(p, e, mode, fmax2);
        let ftol = params.force_tol.max(params.floor_factor * floor);
        let stol = params
            .stress_tol
            .max(params.floor_factor * stress_floor(p, e, mode, floor));
        let stress_ok = res.pressure < stol && res.shear_stress < stol && res.tau < stol;
        // the all-particle force maximum bounds the non-rattler one; the exact test (a
        // contact analysis, so only now and then and near convergence) accepts a state held
        // up only by a rattler's small force
        if stress_ok
            && (res.force < ftol
                || (iter.is_multiple_of(64)
                    && res.force < 1e3 * ftol
                    && residuals(p, nl, e, mode, true).0.force < ftol))
        {
            return Ok(finish(p, nl, e, Termination::Converged, iter, evaluations));
        }
        if iter >= params.max_iter {
            return Ok(finish(
                p,
                nl,
                e,
                Termination::MaxIterations,
                iter,
                evaluations,
            ));
        }
        if stop(p, e) {
            return Ok(finish(p, nl, e, Termination::Stopped, iter, evaluations));
        }
        iter += 1;
        let mut vf = power;
        let (power0, box_v2) = (power, v2 - particle_v2);
        if power > 0.0 {
            n_pos += 1;
            if n_pos > params.n_delay {
                dt = (dt * params.f_inc).min(params.dt_max);
                alpha *= params.f_alpha;
            }
        } else {
            n_pos = 0;
            dt = (dt * params.f_dec).max(params.dt_min);
            alpha = params.alpha_start;
            // half a step back along the old velocity, then stop
            let vmax = match partial {
                None => {
                    let back = capped(wbox, 0.5 * dt, params.box_step_cap.map(|c| 0.5 * c));
                    step_positions(p, &vel, back, -0.5 * dt, l)
                }
                Some(_) => {
                    let back = [-0.5 * dt * wbox[0] / l, -0.5 * dt * wbox[1] / l];
                    let vmax = step_positions(p, &vel, [0.0; 3], -0.5 * dt, l);
                    if let Ok(cell) = partial_cell(&p.cell, back) {
                        p.cell = cell;
                        moved[0] += back[0];
                        moved[1] += back[1];
                    }
                    vmax
                }
            };
            disp += 0.5 * dt * vmax / nl.min_stretch(p).min(1.0);
            vel.iter_mut().for_each(|v| *v = [0.0; 2]);
            wbox = [0.0; 3];
            v2 = 0.0;
            vf = 0.0;
        }
        observe(
            p,
            e,
            &FireStep {
                iter,
                dt,
                alpha,
                power: power0,
                box_power: power0 - particle_power,
                particle_v2,
                box_v2,
                box_force: fbox,
                restart: n_pos == 0,
            },
        );
        // semi-implicit Euler v' = v + dt·F, mixed towards F: v'' = (1−α)v' + α|v'|F̂, then
        // x += dt·v''. |v'|² = v² + 2dt v·F + dt² F² needs no extra pass.
        let vnew2 = (v2 + 2.0 * dt * vf + dt * dt * f2).max(0.0);
        let scale = if f2 > 0.0 {
            alpha * (vnew2 / f2).sqrt()
        } else {
            0.0
        };
        let keep = 1.0 - alpha;
        let c = p.cell;
        let inv = c.inverse();
        let mut vmax2: Real = 0.0;
        for ((v, f), s) in vel.iter_mut().zip(&e.forces).zip(p.frac.iter_mut()) {
            let vx = keep * (v[0] + dt * f[0]) + scale * f[0];
            let vy = keep * (v[1] + dt * f[1]) + scale * f[1];
            *v = [vx, vy];
            vmax2 = vmax2.max(vx * vx + vy * vy);
            // s += dt·h⁻¹v
            let ds = inv.frac_step(dt, [vx, vy]);
            s[0] += ds[0];
            s[1] += ds[1];
        }
        if partial.is_some() {
            for k in 0..2 {
                wbox[k] = keep * (wbox[k] + dt * fbox[k]) + scale * fbox[k];
            }
            let step = [dt * wbox[0] / l, dt * wbox[1] / l];
            match partial_cell(&c, step) {
                Ok(cell) => p.cell = cell,
                Err(_) => {
                    return Ok(finish(
                        p,
                        nl,
                        &eval,
                        Termination::NonFinite,
                        iter,
                        evaluations,
                    ))
                }
            }
            moved[0] += step[0];
            moved[1] += step[1];
            let limit = partial.map_or(Real::INFINITY, |d| d.max_excursion);
            if moved[0].abs() > limit || moved[1].abs() > limit {
                return Ok(finish(
                    p,
                    nl,
                    &eval,
                    Termination::Unbounded,
                    iter,
                    evaluations,
                ));
            }
        }
        if free {
            for k in 0..3 {
                wbox[k] = keep * (wbox[k] + dt * fbox[k]) + scale * fbox[k];
            }
            let w = capped(wbox, dt, params.box_step_cap);
            let deformed = c.deformed([dt * w[0] / l, dt * w[1] / l, dt * w[2] / l]);
            if let Ok(cell) = deformed {
                p.cell = cell;
            } else {
                return Ok(finish(
                    p,
                    nl,
                    &eval,
                    Termination::NonFinite,
                    iter,
                    evaluations,
                ));
            }
        }
        // a Cartesian step dt·v moves a particle by at most dt·|v|/σ in the build box
        let sigma = nl.min_stretch(p).min(1.0);
        disp += dt * vmax2.sqrt() / sigma;
        if !disp.is_finite() {
            return Ok(finish(
                p,
                nl,
                &eval,
                Termination::NonFinite,
                iter,
                evaluations,
            ));
        }
        if !nl.is_valid_with(p, disp) {
            disp = nl.max_displacement(p);
            if !nl.is_valid_with(p, disp) {
                nl.build(p)?;
                disp = 0.0;
            }
        }
    }
}

/// Residuals from the all-particle force maximum (an upper bound of the non-rattler one).
fn cheap_residuals(p: &Packing, e: &Evaluation, mode: Kind, fmax2: Real) -> (Residuals, Real) {
    let fmean = if e.contacts > 0 {
        e.force_sum / e.contacts as Real
    } else {
        0.0
    };
    let force = if fmean > 0.0 {
        fmax2.sqrt() / fmean
    } else {
        Real::INFINITY
    };
    let mut r = Residuals {
        force,
        ..Default::default()
    };
    stress_residuals(p, e, mode, &mut r);
    (r, round_off_floor(p, fmean))
}

/// The round-off floor of the stress residuals (before the factor c) given the force floor
/// `floor`: the same for a free box (stresses at P0); for a partial box, whose pressure can
/// differ from P0, the force floor scaled by P/P0 (the absolute stress error is
/// ε·L/δ̄·P, and the residuals are relative to P0).
fn stress_floor(p: &Packing, e: &Evaluation, mode: Kind, floor: Real) -> Real {
    match mode {
        Kind::Partial(_) if p.p0 > 0.0 => {
            let pressure = -0.5 * (e.virial[0] + e.virial[2]) / p.cell.area();
            let scaled = floor * (pressure / p.p0).abs();
            if scaled.is_finite() {
                scaled
            } else {
                0.0
            }
        }
        _ => floor,
    }
}

/// The box h' = e^{dl}·D(dη)·h of `c` for a step `d` = (d ln s, dη): the area and the
/// aspect change, the simple-shear strain does not ([`crate::boundary`]).
fn partial_cell(c: &jamkit_core::Cell, d: [Real; 2]) -> Result<jamkit_core::Cell, SimError> {
    let (x, y) = ((d[0] + d[1]).exp(), (d[0] - d[1]).exp());
    Ok(jamkit_core::Cell::new(
        c.lxx() * x,
        c.lyx() * x,
        c.lyy() * y,
    )?)
}

/// Fill the stress residuals of a free or partial box.
fn stress_residuals(p: &Packing, e: &Evaluation, mode: Kind, r: &mut Residuals) {
    if let Kind::Partial(d) = mode {
        if p.p0 > 0.0 {
            let a = p.cell.area();
            let [wxx, _, wyy] = e.virial;
            if d.area {
                r.pressure = (-0.5 * (wxx + wyy) / a - p.p0).abs() / p.p0;
            }
            if d.aspect {
                r.tau = (0.5 * (wxx - wyy) / a - d.tau0).abs() / p.p0;
            }
        }
        return;
    }
    if mode == Kind::Free && p.p0 > 0.0 {
        let a = p.cell.area();
        let [wxx, wxy, wyy] = e.virial;
        let pressure = -0.5 * (wxx + wyy) / a;
        r.pressure = (pressure - p.p0).abs() / p.p0;
        r.shear_stress = (wxy / a).abs() / p.p0;
        r.tau = (0.5 * (wxx - wyy) / a).abs() / p.p0;
    }
}

/// The relative round-off floor ε·L/δ̄ (before the factor c): positions carry an absolute
/// error ε·L, and overlaps δ̄ = f̄/k with the mean contact force f̄ and unit stiffness.
pub(crate) fn round_off_floor(p: &Packing, fmean: Real) -> Real {
    if fmean > 0.0 {
        Real::EPSILON * p.cell.lxx().max(p.cell.lyy()) / fmean
    } else {
        Real::INFINITY
    }
}

/// The box velocity `w` with each component cut so that a step of `tau` moves it by at most
/// `cap` (R_s); `w` itself without a cap.
fn capped(w: [Real; 3], tau: Real, cap: Option<Real>) -> [Real; 3] {
    match cap {
        None => w,
        Some(cap) => {
            let limit = cap / tau.abs();
            w.map(|x| x.clamp(-limit, limit))
        }
    }
}

/// x_i += τ·v_i (at the current box), then the box strains by ε = τ·w/L with affine motion.
/// Returns the largest |v_i|.
fn step_positions(p: &mut Packing, vel: &[[Real; 2]], wbox: [Real; 3], tau: Real, l: Real) -> Real {
    let c = p.cell;
    let inv = c.inverse();
    let mut vmax2: Real = 0.0;
    for (s, v) in p.frac.iter_mut().zip(vel) {
        let ds = inv.frac_step(tau, *v);
        s[0] += ds[0];
        s[1] += ds[1];
        vmax2 = vmax2.max(v[0] * v[0] + v[1] * v[1]);
    }
    if wbox != [0.0; 3] {
        // a step back towards a box this run already had: valid in practice; were it not,
        // the box stays where it is and the next step goes on from there
        if let Ok(cell) = c.deformed([tau * wbox[0] / l, tau * wbox[1] / l, tau * wbox[2] / l]) {
            p.cell = cell;
        }
    }
    vmax2.sqrt()
}
