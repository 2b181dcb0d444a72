//! [`refine_event`]: a predicted contact change followed along the nonlinear, relaxed shear
//! path, by a safeguarded Newton iteration on the pair's gap.

use jamkit_core::{
    contacts, evaluate, rattler_analysis, NeighborList, Packing, PairPotential, Real,
};
use serde::Serialize;

use super::{linear_response, Event, Response, ResponseError, ResponseParams};
use crate::newton::{Newton, NewtonParams};
use crate::Termination;

/// A predicted contact change followed along the nonlinear, relaxed shear path.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RefinedEvent {
    /// The pair [i, j].
    pub pair: [u32; 2],
    /// Strain γ at which the pair's gap r − d vanishes on the relaxed path.
    pub strain: Real,
    /// The linear-response strain the search started from.
    pub linear_strain: Real,
    /// Newton iterations on γ.
    pub iterations: usize,
    /// |r − d| of the pair in the last relaxed state before the event (R_s).
    pub gap: Real,
    /// Largest net force on a non-rattler in that state (k·R_s).
    pub residual_force: Real,
    /// Whether the contacts just below `strain` (at γ·(1 − 1e-6)) are those of the unsheared
    /// packing, i.e. no other change came first.
    pub first: bool,
}

/// The relaxed state at shear γ: the box sheared by γ, network particles started on their
/// linear trajectories x_i + γ·u_i (rattlers affinely), then relaxed at fixed box by
/// [`crate::newton`] with its default criterion — the relaxer of the contact-change search.
/// Returns the state and its largest net force on a non-rattler (k·R_s). A relaxation that
/// unjams the packing (no contact left) is returned as it is; one that does not converge is
/// an error.
fn relaxed_at<P: PairPotential>(
    p: &Packing,
    pot: &P,
    r: &Response,
    gamma: Real,
) -> Result<(Packing, Real), ResponseError> {
    let mut q = p.clone();
    q.cell = p.cell.sheared(gamma);
    for i in 0..p.n() {
        if !r.rattler[i] {
            let (x, u) = (p.pos(i), r.shear_velocity[i]);
            q.frac[i] = q.cell.to_frac([x[0] + gamma * u[0], x[1] + gamma * u[1]]);
        }
    }
    let mut nl = NeighborList::new(RELAX_SKIN);
    let relaxed = Newton::new().relax(&mut q, &mut nl, pot, &NewtonParams::default())?;
    match relaxed.outcome.reason {
        Termination::Converged | Termination::NoContacts => {}
        reason => {
            return Err(ResponseError::NotConverged {
                stage: "relaxation on the shear path",
                reason,
            })
        }
    }
    let e = evaluate(&q, &nl, pot);
    let ra = rattler_analysis(q.n(), &contacts(&q, &nl));
    Ok((q, ra.max_forces(&e.forces).0))
}

/// Verlet skin of the relaxations (R_s), as in the contact-change search's default.
const RELAX_SKIN: Real = 0.3;

/// The contacts (i, j) of `p` between particles with `active` set, sorted.
fn contact_set(p: &Packing, active: &[bool]) -> Result<Vec<(u32, u32)>, ResponseError> {
    let mut nl = NeighborList::new(0.0);
    nl.build(p)?;
    let mut c: Vec<(u32, u32)> = contacts(p, &nl)
        .iter()
        .filter(|c| active[c.i as usize] && active[c.j as usize])
        .map(|c| (c.i, c.j))
        .collect();
    c.sort_unstable();
    Ok(c)
}

/// Follow a predicted event of `p` (from [`linear_response`] with the same `params`, passed as
/// `r0`) along the relaxed path. The pair's gap g(γ) = |r_ij| − d_ij in the relaxed state at
/// strain γ (relaxed as the contact-change search does, from the linear trajectory) is driven
/// to zero by Newton's method
/// with g'(γ) = u∥ from the linear response of that state, safeguarded by bisection: an
/// iterate past the event (the gap changed sign, or the state has no rigid network left)
/// bounds the root from above, and the next step restarts from the last state before
/// it. Stops when the step is below 1e-10·γ or after `max_iter` relaxations. This corrects the
/// linear prediction for the curvature of the path; other events are not searched for, but
/// `first` reports whether the network just below the strain is still the initial one.
/// Errors: an invalid or unlisted pair, a relaxation that does not converge, and any failure
/// of the linear response other than a lost network.
pub fn refine_event<P: PairPotential>(
    p: &Packing,
    pot: &P,
    params: &ResponseParams,
    r0: &Response,
    event: Event,
    max_iter: usize,
) -> Result<RefinedEvent, ResponseError> {
    let [i, j] = event.pair.map(|k| k as usize);
    if i >= p.n() || j >= p.n() || i == j {
        return Err(ResponseError::InvalidPair { i, j, n: p.n() });
    }
    let (pi, pj) = (i.min(j) as u32, i.max(j) as u32);
    let d = p.radii[i] + p.radii[j];
    let gap_of = |q: &Packing| {
        let (si, sj) = (q.frac[i], q.frac[j]);
        let r = q.cell.min_image([si[0] - sj[0], si[1] - sj[1]]);
        r[0].hypot(r[1]) - d
    };
    let u_par_of = |r: &Response| {
        r.pairs
            .iter()
            .find(|x| x.i == pi && x.j == pj)
            .map(|x| x.u_par)
            .filter(|&u| u != 0.0)
    };
    let side = gap_of(p).signum();
    let u0 = u_par_of(r0).ok_or(ResponseError::PairNotListed { i, j })?;
    // the last state before the event: (strain, gap, dg/dγ, largest force)
    let mut lo = (0.0, gap_of(p), u0, 0.0);
    // the first state past it: (strain, (gap, dg/dγ) if the relaxation and response succeeded)
    let mut hi: (Real, Option<(Real, Real)>) = (Real::INFINITY, None);
    let mut gamma = event.strain;
    let mut iterations = 0;
    let mut last_side = 0;
    let mut bisect = false;
    loop {
        iterations += 1;
        let (q, f) = relaxed_at(p, pot, r0, gamma)?;
        let g = gap_of(&q);
        // a state without a rigid network is past the event (the contact opened and took
        // the network's rigidity with it); any other failure is an error
        let u = match linear_response(&q, pot, params) {
            Ok(r) => u_par_of(&r),
            Err(ResponseError::NotRigid(_) | ResponseError::NoNetwork(_)) => None,
            Err(e) => return Err(e),
        };
        match u {
            Some(u) if g * side > 0.0 => lo = (gamma, g, u, f),
            _ => hi = (gamma, u.filter(|_| g * side <= 0.0).map(|u| (g, u))),
        }
        // two steps in a row on the same side: bisect once (guards against stagnation)
        let this_side = if lo.0 == gamma { -1 } else { 1 };
        bisect = !bisect && this_side == last_side;
        last_side = this_side;
        // Newton from the last state before the event, or from the first state past it;
        // else bisection (or doubling while no upper bound is known)
        let inside = |x: Real| x > lo.0 && x < hi.0;
        let from_lo = lo.0 - lo.1 / lo.2;
        let from_hi = hi.1.map_or(Real::NAN, |(g, u)| hi.0 - g / u);
        let next = if !bisect && inside(from_lo) {
            from_lo
        } else if !bisect && inside(from_hi) {
            from_hi
        } else if hi.0.is_finite() {
            0.5 * (lo.0 + hi.0)
        } else {
            2.0 * lo.0.max(event.strain)
        };
        let converged =
            next - lo.0 <= 1e-10 * next || (hi.0.is_finite() && hi.0 - lo.0 <= 1e-10 * hi.0);
        gamma = next;
        if converged || iterations >= max_iter {
            break;
        }
    }
    let active: Vec<bool> = r0.rattler.iter().map(|&x| !x).collect();
    let (before, _) = relaxed_at(p, pot, r0, gamma * (1.0 - 1e-6))?;
    let first = contact_set(&before, &active)? == contact_set(p, &active)?;
    Ok(RefinedEvent {
        pair: event.pair,
        strain: gamma,
        linear_strain: event.strain,
        iterations,
        gap: lo.1.abs(),
        residual_force: lo.3,
        first,
    })
}
