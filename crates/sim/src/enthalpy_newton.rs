//! Newton / trust-region minimisation of the enthalpy H = U + P0·A over the particles *and*
//! the three box degrees of freedom, and the FIRE + Newton hybrid used to finish the creation
//! of packings near jamming.
//!
//! # What it gains, and what it cannot
//!
//! FIRE converges linearly in the final digits, at a rate set by the softest modes of the
//! nearly isostatic network (eigenvalues of order P0); Newton steps on a fixed contact network
//! converge quadratically, in a handful of steps, from residuals of 1e-3 down to the
//! round-off floor. The hybrid ([`relax_hybrid`]) lets FIRE do everything else and hands the
//! tail to Newton once the residuals are small. It returns to FIRE whenever a Newton step
//! changes the contact network (the step is undone), the matrix is not positive definite (an
//! instability, which FIRE's dynamics must resolve) or a step fails, with a ten times stricter
//! hand-over threshold, so in the worst case it is FIRE alone. The minimum is then FIRE's.
//!
//! Measured (N = 256, P0 = 1e-5 … 1e-7): most of FIRE's iterations go into a densification
//! creep at P ≈ P0 *during which the contact network keeps changing* (tens of contacts made
//! and broken while φ rises by ~0.01), and the network settles only in the last ~10% of the
//! run. Newton cannot take that part over without choosing different rearrangements, i.e. a
//! different minimum: with [`HybridParams::through_changes`] Newton goes on through network
//! changes (trust region, Levenberg–Marquardt shift), but in our trials it ended in other
//! minima and was not faster. The default keeps the paper's minima.
//!
//! [`HybridParams::creep_start`] hands over inside the creep instead (|P − P0|/P0 and the
//! cheap residual below their thresholds), with Newton going on through contact changes,
//! and falls back to the tail hybrid's rounds if that phase fails. Where the creep starts
//! (|P/P0 − 1| < 5 %) the packing is still unjammed — the load-bearing network forms late in
//! the creep — so the hand-over also waits for the force residual (`creep_force`).
//!
//! # Coordinates and model
//!
//! The coordinates are those of [`jamkit_core::hessian`]: the Cartesian positions y_i in the
//! current (reference) box of the particles that carry a contact, and the box strain ε for
//! h → (I+ε)·h, scaled to lengths ξ = L·ε (L = √A) so that a trust radius and a diagonal shift
//! mean the same for both (as in [`crate::fire`]). The gradient is exact: ∂H/∂y_i = −f_i
//! from all contacts, ∂H/∂ξ = (W + P0·A·I)/L. The Hessian is the exact extended Hessian of
//! the load-bearing network (rattlers removed, [`jamkit_core::hessian_entries`]), with the
//! strain block scaled by 1/L² and the particle–strain block by 1/L. Contacts that touch a
//! rattler get the Gauss–Newton block u''·n̂n̂ᵀ (their tangential term u'/r < 0 would make the
//! Hessian indefinite) and rattler rows a small shift, so rattlers are pushed straight out of
//! their overlaps. One network particle is pinned (the two translations); the reduced matrix
//! (sparse rows for the particles, three dense rows for the box) is factorised by faer's
//! supernodal LLᵀ with AMD ordering; a failed factorisation (the state is not in a convex
//! region) is retried with a Levenberg–Marquardt shift λ·I, growing ×10.
//!
//! # Step control
//!
//! The step is scaled so that no particle moves further than `max_step` (a trust radius),
//! then a backtracking line search on H. Near the minimum, differences of H are round-off:
//! H = U + P0·A is uncertain by about c·ε·(L·Σ|u′| + P0·A) (each overlap carries an absolute
//! error ε·L; the area a relative error ε), so a step is also accepted when H rises by no more
//! than that while the gradient norm falls. Convergence is decided exactly as in
//! [`crate::fire`] (the same residuals, tolerances and round-off floor); the hybrid's last act
//! is a call of [`fire::minimize`], which verifies the criteria at its first iteration (and
//! finishes the job if they are not met), so the returned [`Outcome`] is FIRE's own verdict.

use crate::fire::{self, force_residual};
use crate::{BoxMode, FireParams, Outcome, SimError, Termination};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use jamkit_core::hessian::{dof_map, hessian_entries, HessianEntries, N_STRAIN};
use jamkit_core::observables::strain_gradient;
use jamkit_core::{
    contacts, evaluate_into, rattler_analysis, Contact, Evaluation, NeighborList, Packing,
    PairPotential, RattlerAnalysis, Real,
};

/// Parameters of the hybrid FIRE + Newton relaxation.
#[derive(Clone, Debug, PartialEq)]
pub struct HybridParams {
    /// FIRE settings; also the convergence criteria (force_tol, stress_tol, floor_factor)
    /// and the total FIRE iteration budget.
    pub fire: FireParams,
    /// FIRE hands over to Newton once the largest of the cheap residuals (all-particle force
    /// maximum over the mean contact force, |P−P0|/P0, |σxy|/P0, |τ|/P0) is below this. Each
    /// return to FIRE divides it by 10. The default 1e-3 is where, in our measurements, the
    /// network of a FIRE run has settled (see the ensemble check `hybrid_same_minimum`).
    pub switch_tol: Real,
    /// Newton steps per Newton phase before returning to FIRE.
    pub max_newton: usize,
    /// Trust radius: the largest displacement of a particle, or of a box coordinate ξ = L·ε,
    /// in one Newton step (R_s).
    pub max_step: Real,
    /// Returns to FIRE before the hybrid gives up on Newton and lets FIRE finish.
    pub max_rounds: usize,
    /// Whether Newton steps may change the contact network (the model is rebuilt and the
    /// phase goes on). If false, such a step is undone and FIRE takes over.
    pub through_changes: bool,
    /// Threads of the sparse factorisation (faer's `Par`).
    pub par: Par,
    /// If set, the first hand-over comes in FIRE's creep, once |P − P0|/P0 is below this and
    /// the cheap residual below `creep_force` (instead of at `switch_tol`), and that first
    /// Newton phase goes on through contact changes (as with `through_changes`) for up to
    /// `creep_max_newton` steps. If it fails, the later rounds are those of the tail hybrid
    /// (FIRE to `switch_tol`, then Newton).
    pub creep_start: Option<Real>,
    /// The cheap residual (largest force over the mean contact force, stresses) below which
    /// the creep phase may start: where the creep starts (|P/P0 − 1| < 5 %) the network is
    /// not yet formed (N = 64, P0 = 1e-6: 46 contacts, no non-rattler), and Newton through
    /// contact changes from there does not converge.
    pub creep_force: Real,
    /// Newton steps of the creep phase (`creep_start`) before it counts as failed.
    pub creep_max_newton: usize,
}

impl Default for HybridParams {
    fn default() -> Self {
        Self {
            fire: FireParams::default(),
            switch_tol: 1e-3,
            max_newton: 200,
            max_step: 0.1,
            max_rounds: 8,
            through_changes: false,
            par: Par::Seq,
            creep_start: None,
            creep_force: 1e-2,
            creep_max_newton: 1000,
        }
    }
}

impl HybridParams {
    /// Check the parameters once.
    pub fn validate(&self) -> Result<(), SimError> {
        let creep = self.creep_start.unwrap_or(1.0);
        for (name, v) in [
            ("switch_tol", self.switch_tol),
            ("max_step", self.max_step),
            ("creep_start", creep),
            ("creep_force", self.creep_force),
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

/// What the hybrid did besides the final outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridReport {
    /// FIRE iterations over all FIRE phases (the final check included).
    pub fire_iterations: usize,
    /// Accepted Newton steps.
    pub newton_steps: usize,
    /// Numeric factorisations (LM retries included).
    pub factorizations: usize,
    /// Newton phases started.
    pub newton_phases: usize,
    /// Newton steps undone because the contact network changed.
    pub network_changes: usize,
    /// Newton phases that ended because a step failed (no acceptable line-search point,
    /// no factorisation, or the step budget).
    pub failed_phases: usize,
    /// Whether a Newton phase reached the convergence criteria.
    pub newton_converged: bool,
    /// FIRE iterations before the creep phase ([`HybridParams::creep_start`]; 0 without one).
    pub creep_fire_iterations: usize,
    /// Whether the creep phase reached the convergence criteria (false without one).
    pub creep_converged: bool,
}

/// What one Newton phase may do.
#[derive(Clone, Copy, Debug)]
struct PhaseMode {
    /// Whether steps may change the contact network.
    through_changes: bool,
    /// Step budget.
    max_newton: usize,
}

/// How a Newton phase ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PhaseEnd {
    /// The criteria are met.
    Converged,
    /// A step changed the contact network; it was undone.
    NetworkChanged,
    /// A step failed or the budget ran out; the state is the last accepted one.
    Failed,
}

/// Relax `p` at its P0 with the box free: FIRE until the residuals fall below
/// `params.switch_tol`, then Newton (see the module docs), back to FIRE when the contact
/// network changes or a step fails. Returns FIRE's verdict on the final state and a report.
pub fn relax_hybrid<P: PairPotential>(
    p: &mut Packing,
    nl: &mut NeighborList,
    pot: &P,
    params: &HybridParams,
) -> Result<(Outcome, HybridReport), SimError> {
    params.validate()?;
    let mut report = HybridReport::default();
    let mut newton = EnthalpyNewton::default();
    let mut switch = params.switch_tol;
    let mut creep = params.creep_start;
    let mut budget = params.fire.max_iter;
    for round in 0..=params.max_rounds {
        let last = round == params.max_rounds;
        let fp = FireParams {
            max_iter: budget,
            ..params.fire.clone()
        };
        let mut calls = 0usize;
        let out = fire::minimize_until(p, nl, pot, BoxMode::Free, &fp, |q, e| {
            calls += 1;
            !last
                && calls.is_multiple_of(16)
                && match creep {
                    Some(c) => {
                        e.contacts > 0
                            && pressure_residual(q, e) < c
                            && cheap_residual(q, e) < params.creep_force
                    }
                    None => cheap_residual(q, e) < switch,
                }
        })?;
        report.fire_iterations += out.iterations;
        budget = budget.saturating_sub(out.iterations);
        if out.reason != Termination::Stopped {
            return Ok((out, report));
        }
        report.newton_phases += 1;
        let mode = match creep {
            Some(_) => {
                report.creep_fire_iterations = report.fire_iterations;
                PhaseMode {
                    through_changes: true,
                    max_newton: params.creep_max_newton,
                }
            }
            None => PhaseMode {
                through_changes: params.through_changes,
                max_newton: params.max_newton,
            },
        };
        match newton.phase(p, nl, pot, params, mode, &mut report)? {
            PhaseEnd::Converged => {
                report.newton_converged = true;
                report.creep_converged = creep.is_some();
                let fp = FireParams {
                    max_iter: budget,
                    ..params.fire.clone()
                };
                let out = fire::minimize(p, nl, pot, BoxMode::Free, &fp)?;
                report.fire_iterations += out.iterations;
                return Ok((out, report));
            }
            PhaseEnd::NetworkChanged => report.network_changes += 1,
            PhaseEnd::Failed => report.failed_phases += 1,
        }
        // a failed creep phase leaves the tail hybrid's rounds
        if creep.take().is_none() {
            switch *= 0.1;
        }
    }
    unreachable!("the last round returns from FIRE")
}

/// The largest of the cheap residuals (all-particle force maximum, stresses), relative.
fn cheap_residual(p: &Packing, e: &Evaluation) -> Real {
    if e.contacts == 0 || p.p0 <= 0.0 {
        return Real::INFINITY;
    }
    let fmean = e.force_sum / e.contacts as Real;
    let fmax2 = e
        .forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1])
        .fold(0.0, Real::max);
    (fmax2.sqrt() / fmean).max(stress_residual(p, e))
}

/// |P−P0|/P0 from an evaluation with the virial.
fn pressure_residual(p: &Packing, e: &Evaluation) -> Real {
    let [wxx, _, wyy] = e.virial;
    let pressure = -0.5 * (wxx + wyy) / p.cell.area();
    (pressure / p.p0 - 1.0).abs()
}

/// max(|P−P0|, |σxy|, |τ|)/P0 from an evaluation with energy and virial.
fn stress_residual(p: &Packing, e: &Evaluation) -> Real {
    let a = p.cell.area();
    let [wxx, wxy, wyy] = e.virial;
    let pressure = -0.5 * (wxx + wyy) / a;
    let r = (pressure - p.p0)
        .abs()
        .max((wxy / a).abs())
        .max((0.5 * (wxx - wyy) / a).abs());
    r / p.p0
}

/// A sparsity pattern key: the contacts the matrix was built from and its size.
#[derive(Clone, Debug, Default, PartialEq)]
struct PatternKey {
    rows: usize,
    pin: usize,
    pairs: Vec<(u32, u32)>,
}

/// Buffers of the enthalpy Newton method, reused between phases.
#[derive(Default)]
struct EnthalpyNewton {
    eval: Evaluation,
    trial: Evaluation,
    key: PatternKey,
    symbolic: Option<SymbolicCholesky<usize>>,
    values: Vec<Real>,
}

/// The network and model of one state.
struct Model {
    /// Rattler analysis of the state's contacts.
    ra: RattlerAnalysis,
    /// Rows of each particle (2 each) among the unpinned unknowns, or `None`.
    rows: Vec<Option<usize>>,
    /// Rows of each particle before the pinned particle's rows are dropped.
    full_rows: Vec<Option<usize>>,
    /// First row of the pinned particle in `full_rows`.
    pin_row: usize,
    /// Number of particle rows after pinning.
    n_part: usize,
    /// Exact entries of every contact, with Gauss–Newton particle blocks for contacts that
    /// touch a rattler.
    network: HessianEntries,
    /// Particles whose rows get the rattler shift.
    rattler_rows: Vec<usize>,
    /// Key of the sparsity pattern.
    key: PatternKey,
}

impl EnthalpyNewton {
    /// One Newton phase from the current state.
    fn phase<P: PairPotential>(
        &mut self,
        p: &mut Packing,
        nl: &mut NeighborList,
        pot: &P,
        params: &HybridParams,
        mode: PhaseMode,
        report: &mut HybridReport,
    ) -> Result<PhaseEnd, SimError> {
        let fire = &params.fire;
        let PhaseMode {
            through_changes,
            max_newton,
        } = mode;
        nl.update(p)?;
        evaluate_into(p, nl, pot, &mut self.eval);
        let mut model = build_model(p, nl, pot);
        let mut radius = params.max_step;
        let mut flat_steps = 0usize;
        for _ in 0..max_newton {
            if converged(p, &model.ra, &self.eval, fire) {
                return Ok(PhaseEnd::Converged);
            }
            let Some(step) = self.solve(p, &model, params.par, report)? else {
                return Ok(PhaseEnd::Failed);
            };
            let saved = (p.frac.clone(), p.cell);
            if step.shifted && !through_changes {
                // not in a convex basin: an instability that FIRE's dynamics must resolve
                return Ok(PhaseEnd::Failed);
            }
            if !through_changes && model.ra.n_nonrattlers() < p.n() / 2 {
                // the network is gone: no longer near a jammed minimum
                return Ok(PhaseEnd::Failed);
            }
            let Some((alpha, armijo)) = self.line_search(p, nl, pot, &model, step, radius)? else {
                (p.frac, p.cell) = saved;
                nl.update(p)?;
                evaluate_into(p, nl, pot, &mut self.eval);
                return Ok(PhaseEnd::Failed);
            };
            // steps accepted only as round-off (H flat, gradient smaller) must soon converge
            flat_steps = if armijo { 0 } else { flat_steps + 1 };
            if flat_steps > 20 {
                return Ok(PhaseEnd::Failed);
            }
            // trust radius: shrink after a backtracked step, grow after a full one
            radius = if alpha < 1.0 {
                (0.5 * radius).max(1e-6 * params.max_step)
            } else {
                (2.0 * radius).min(params.max_step)
            };
            let next = build_model(p, nl, pot);
            if next.ra.network != model.ra.network && through_changes {
                report.newton_steps += 1;
                report.network_changes += 1;
                model = next;
                continue;
            }
            if next.ra.network != model.ra.network {
                (p.frac, p.cell) = saved;
                nl.update(p)?;
                evaluate_into(p, nl, pot, &mut self.eval);
                return Ok(PhaseEnd::NetworkChanged);
            }
            report.newton_steps += 1;
            model = next;
        }
        Ok(if converged(p, &model.ra, &self.eval, fire) {
            PhaseEnd::Converged
        } else {
            PhaseEnd::Failed
        })
    }

    /// Factorise the model's matrix (with a growing shift if needed) and solve for the Newton
    /// step. Returns (Δy per particle, Δξ) or `None` if no shift gives a factorisation.
    fn solve(
        &mut self,
        p: &Packing,
        model: &Model,
        par: Par,
        report: &mut HybridReport,
    ) -> Result<Option<Step>, SimError> {
        let l = p.cell.area().sqrt();
        let m = model.n_part + N_STRAIN;
        let mut trip = Vec::with_capacity(10 * (model.network.contacts.len() + 8) + 4 * m);
        let rows = &model.rows;
        let full = &model.full_rows;
        let pin = model.pin_row;
        // the pinned particle's two rows are dropped; later rows move up by two
        let reduce = |r: usize| -> Option<usize> {
            if r < pin {
                Some(r)
            } else if r >= pin + 2 {
                Some(r - 2)
            } else {
                None
            }
        };
        let mut push = |r: usize, c: usize, v: Real| {
            if r >= c {
                trip.push(Triplet::new(r, c, v));
            }
        };
        let mut push_full = |r: usize, c: usize, v: Real| {
            if let (Some(r), Some(c)) = (reduce(r), reduce(c)) {
                push(r, c, v);
            }
        };
        // particle blocks over all rows, then the pinned ones dropped
        model.network.for_each_particle_entry(full, &mut push_full);
        let cols = model.network.mixed_columns(full, model.n_part + 2);
        for (s, col) in cols.iter().enumerate() {
            for (r, &v) in col.iter().enumerate() {
                if let (Some(r), true) = (reduce(r), v != 0.0) {
                    push(model.n_part + s, r, v / l);
                }
            }
        }
        for s1 in 0..N_STRAIN {
            for s2 in 0..=s1 {
                push(
                    model.n_part + s1,
                    model.n_part + s2,
                    model.network.strain[s1][s2] / (l * l),
                );
            }
        }
        // rattler shift (see the module docs) and an explicit diagonal for the LM shift
        let diag_start = trip.len();
        for r in 0..m {
            trip.push(Triplet::new(r, r, 0.0));
        }
        let shift_r = 1e-6 * mean_stiffness(&model.network);
        for &r in &model.rattler_rows {
            trip[diag_start + r].val += shift_r;
            trip[diag_start + r + 1].val += shift_r;
        }
        let base: Vec<Real> = trip[diag_start..].iter().map(|t| t.val).collect();
        let scale = mean_stiffness(&model.network).max(Real::MIN_POSITIVE);

        let mut rhs = Mat::<Real>::zeros(m, 1);
        for (i, r) in rows.iter().enumerate() {
            if let Some(r) = *r {
                let f = self.eval.forces[i];
                rhs[(r, 0)] = f[0];
                rhs[(r + 1, 0)] = f[1];
            }
        }
        let g = strain_gradient(p, self.eval.virial);
        for s in 0..N_STRAIN {
            rhs[(model.n_part + s, 0)] = -g[s] / l;
        }

        let mut lambda = 0.0;
        for attempt in 0..14 {
            if attempt > 0 {
                lambda = if lambda == 0.0 {
                    1e-8 * scale
                } else {
                    10.0 * lambda
                };
                for (t, b) in trip[diag_start..].iter_mut().zip(&base) {
                    t.val = b + lambda;
                }
            }
            let h = SparseColMat::<usize, Real>::try_new_from_triplets(m, m, &trip)
                .map_err(|e| solver_error(format!("assembly: {e:?}")))?;
            if self.symbolic.is_none() || self.key != model.key {
                let sym = factorize_symbolic_cholesky(
                    h.symbolic(),
                    Side::Lower,
                    SymmetricOrdering::Amd,
                    CholeskySymbolicParams::default(),
                )
                .map_err(|e| solver_error(format!("symbolic analysis: {e:?}")))?;
                self.symbolic = Some(sym);
                self.key = model.key.clone();
            }
            let sym = self.symbolic.as_ref().expect("set above");
            self.values.clear();
            self.values.resize(sym.len_val(), 0.0);
            let mut buf =
                MemBuffer::new(sym.factorize_numeric_llt_scratch::<Real>(par, Default::default()));
            report.factorizations += 1;
            let ok = sym
                .factorize_numeric_llt(
                    &mut self.values,
                    h.as_ref(),
                    Side::Lower,
                    Default::default(),
                    par,
                    MemStack::new(&mut buf),
                    Default::default(),
                )
                .is_ok();
            if !ok {
                continue;
            }
            let mut x = rhs.clone();
            let llt = LltRef::new(sym, &self.values);
            let mut buf = MemBuffer::new(sym.solve_in_place_scratch::<Real>(1, par));
            llt.solve_in_place_with_conj(Conj::No, x.as_mut(), par, MemStack::new(&mut buf));
            if (0..m).any(|r| !x[(r, 0)].is_finite()) {
                continue;
            }
            let dy = rows
                .iter()
                .map(|r| r.map_or([0.0; 2], |r| [x[(r, 0)], x[(r + 1, 0)]]))
                .collect();
            let dxi: [Real; 3] = std::array::from_fn(|s| x[(model.n_part + s, 0)]);
            return Ok(Some(Step {
                dy,
                dxi,
                shifted: lambda > 0.0,
            }));
        }
        Ok(None)
    }

    /// Backtracking line search on H along `step` (scaled to the trust radius first). On
    /// success `p` holds the accepted state and `self.eval` its evaluation.
    fn line_search<P: PairPotential>(
        &mut self,
        p: &mut Packing,
        nl: &mut NeighborList,
        pot: &P,
        model: &Model,
        step: Step,
        max_step: Real,
    ) -> Result<Option<(Real, bool)>, SimError> {
        let l = p.cell.area().sqrt();
        let longest = step
            .dy
            .iter()
            .map(|d| d[0].hypot(d[1]))
            .chain(step.dxi.iter().map(|x| x.abs()))
            .fold(0.0, Real::max);
        let mut alpha = if longest > max_step {
            max_step / longest
        } else {
            1.0
        };
        let alpha0 = alpha;
        let g_box = strain_gradient(p, self.eval.virial);
        // slope = ∇H·Δ = −Σ f·Δy + Σ (M/L)·Δξ
        let mut slope = 0.0;
        for (f, d) in self.eval.forces.iter().zip(&step.dy) {
            slope -= f[0] * d[0] + f[1] * d[1];
        }
        for (g, x) in g_box.iter().zip(&step.dxi) {
            slope += g / l * x;
        }
        if !(slope < 0.0) {
            return Ok(None);
        }
        let h0 = self.eval.energy + p.p0 * p.cell.area();
        let noise = 4.0
            * Real::EPSILON
            * (p.cell.lxx().max(p.cell.lyy()) * self.eval.force_sum + p.p0 * p.cell.area());
        let g0 = grad_norm2(p, &self.eval);
        let (frac0, cell0) = (p.frac.clone(), p.cell);
        let _ = model;
        for _ in 0..40 {
            for ((s, s0), d) in p.frac.iter_mut().zip(&frac0).zip(&step.dy) {
                let x = cell0.to_cart(*s0);
                *s = cell0.to_frac([x[0] + alpha * d[0], x[1] + alpha * d[1]]);
            }
            match cell0.deformed([
                alpha * step.dxi[0] / l,
                alpha * step.dxi[1] / l,
                alpha * step.dxi[2] / l,
            ]) {
                Ok(cell) => p.cell = cell,
                Err(_) => {
                    // the step would invert or break the box: shorten it
                    alpha *= 0.5;
                    continue;
                }
            }
            nl.update(p)?;
            evaluate_into(p, nl, pot, &mut self.trial);
            let h1 = self.trial.energy + p.p0 * p.cell.area();
            if h1.is_finite() {
                let armijo = h1 - h0 <= 1e-4 * alpha * slope;
                let flat = h1 - h0 <= noise && grad_norm2(p, &self.trial) < g0;
                if armijo || flat {
                    std::mem::swap(&mut self.eval, &mut self.trial);
                    return Ok(Some((alpha / alpha0, armijo)));
                }
            }
            alpha *= 0.5;
        }
        p.frac = frac0;
        p.cell = cell0;
        Ok(None)
    }
}

/// A Newton step: Cartesian displacement per particle (R_s) and box coordinates Δξ = L·Δε.
struct Step {
    dy: Vec<[Real; 2]>,
    dxi: [Real; N_STRAIN],
    /// Whether the matrix needed a Levenberg–Marquardt shift (not positive definite).
    shifted: bool,
}

/// |∇H|² in the coordinates (y, ξ).
fn grad_norm2(p: &Packing, e: &Evaluation) -> Real {
    let l2 = p.cell.area();
    let g = strain_gradient(p, e.virial);
    e.forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1])
        .sum::<Real>()
        + g.iter().map(|x| x * x).sum::<Real>() / l2
}

/// The mean diagonal stiffness of the network's contacts (k), a scale for shifts.
fn mean_stiffness(ent: &HessianEntries) -> Real {
    if ent.contacts.is_empty() {
        return 1.0;
    }
    ent.contacts
        .iter()
        .map(|b| 0.5 * (b.k[0][0] + b.k[1][1]).abs())
        .sum::<Real>()
        / ent.contacts.len() as Real
}

fn solver_error(msg: String) -> SimError {
    SimError::Solver(format!("enthalpy Newton: {msg}"))
}

/// The criteria of [`crate::fire`] on the current evaluation, and in addition every force
/// (rattlers too) below 1e3 times the tolerance, so that FIRE's check at its first iteration
/// accepts the state.
fn converged(p: &Packing, ra: &RattlerAnalysis, e: &Evaluation, fire: &FireParams) -> bool {
    if e.contacts == 0 {
        return false;
    }
    let (force, floor) = force_residual(p, ra, e, fire.floor_factor);
    let ftol = fire.force_tol.max(floor);
    let stol = fire.stress_tol.max(floor);
    let fmean = e.force_sum / e.contacts as Real;
    let fall = e
        .forces
        .iter()
        .map(|f| f[0].hypot(f[1]))
        .fold(0.0, Real::max)
        / fmean;
    force < ftol && fall < 1e3 * ftol && stress_residual(p, e) < stol
}

/// The network, rows and Hessian entries of the current state (`nl` valid for `p`).
fn build_model<P: PairPotential>(p: &Packing, nl: &NeighborList, pot: &P) -> Model {
    let n = p.n();
    let cs: Vec<Contact> = contacts(p, nl);
    let ra = rattler_analysis(n, &cs);
    let active: Vec<bool> = ra.rattler.iter().map(|&r| !r).collect();
    // exact entries of every contact (strain coupling of rattler contacts included); the
    // particle block of a contact that touches a rattler becomes Gauss–Newton
    let mut network = hessian_entries(p, nl, pot, None);
    let mut has_row = active.clone();
    for b in network.contacts.iter_mut() {
        let (i, j) = (b.i as usize, b.j as usize);
        if active[i] && active[j] {
            continue;
        }
        has_row[i] = true;
        has_row[j] = true;
        let rr = b.r[0].hypot(b.r[1]);
        let nh = [b.r[0] / rr, b.r[1] / rr];
        let c = b.ddu;
        b.k = [
            [c * nh[0] * nh[0], c * nh[0] * nh[1]],
            [c * nh[0] * nh[1], c * nh[1] * nh[1]],
        ];
    }
    // pin the first network particle (or the first particle with a row)
    let pin = (0..n)
        .find(|&i| active[i])
        .or_else(|| (0..n).find(|&i| has_row[i]))
        .unwrap_or(0);
    let (full_rows, _) = dof_map(&has_row);
    let pin_row = full_rows[pin].unwrap_or(0);
    let mut flags = has_row.clone();
    flags[pin] = false;
    let (rows, n_part) = dof_map(&flags);
    let rattler_rows = (0..n)
        .filter(|&i| has_row[i] && !active[i])
        .filter_map(|i| rows[i])
        .collect();
    let pairs: Vec<(u32, u32)> = network.contacts.iter().map(|b| (b.i, b.j)).collect();
    let key = PatternKey {
        rows: n_part,
        pin,
        pairs,
    };
    Model {
        ra,
        rows,
        full_rows,
        pin_row,
        n_part,
        network,
        rattler_rows,
        key,
    }
}
