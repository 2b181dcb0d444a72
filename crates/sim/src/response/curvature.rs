//! The curvature of every listed gap along the relaxed shear path ([`gap_curvature`]), from
//! the linear responses of two states displaced along the path's tangent — no relaxation.
//!
//! Along the relaxed path x(γ) (particle coordinates and, under a free box, the box) the force
//! balance H·x′ + F_γ = 0 holds at every γ. Differentiating once more gives
//! H·x″ = −(dH/dγ)·x′ − dF_γ/dγ, the derivatives taken along the tangent x′: x″ is the
//! derivative of the linear response's tangent T(state) = −H⁻¹F_γ along T itself. A central
//! difference of T between the states x₀ ± δ·x′ (the box deformed by ±δ·e, the particles
//! displaced by ±δ·v, e and v the box's and the particles' linear response) gives it to O(δ²);
//! terms that vanish at force balance do not contribute, since the force residual is zero to
//! first order along x′. What is differenced is directly each pair's gap slope
//! dh/dx = u∥·dε_xy/dx (the response's u∥ at the displaced state, per unit of the path
//! parameter x), so the difference is d²h/dx², including the rotation of the pair
//! (u⊥²/r) and, under a free aspect, the change of dε_xy/dx with the box.
//!
//! The harmonic V″ jumps at contact: a pair that makes or breaks within ±δ changes H, and
//! the difference across it is meaningless. Every displaced state's network (its rattlers
//! and its contacts between non-rattlers) is checked against the state's own; if the state
//! behind fails (a change just passed, as right after a bracket), the one-sided difference
//! of x₀, x₀ + δ·x′ and x₀ + 2δ·x′ (also O(δ²)) is taken; if that fails too, δ is divided by
//! [`STEP_REDUCTION`], at most [`STEP_TRIES`] times. [`Difference::Forward`] takes the forward
//! difference of x₀ and x₀ + δ·x′ alone: O(δ), one solve — enough for a prediction whose
//! error is dominated by the truncation of the series at second order. A displaced state whose response fails
//! (not rigid to the solver) counts as one with another network.

use std::collections::HashMap;

use jamkit_core::{Cell, Packing, PairPotential, Real};

use super::free_box::box_shear_strain;
use super::linear::linear_response_under;
use super::{Response, ResponseError, ResponseParams};
use crate::Boundary;

/// Steps δ tried, each [`STEP_REDUCTION`] times smaller than the one before.
pub const STEP_TRIES: usize = 3;
/// Factor by which δ shrinks when a displaced state's network differs.
pub const STEP_REDUCTION: Real = 8.0;

/// Which difference of the displaced states' slopes [`gap_curvature`] takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Difference {
    /// Central, x₀ ± δ·x′: O(δ²), two solves (the one-sided three-point difference of x₀,
    /// x₀ + δ·x′ and x₀ + 2δ·x′, also O(δ²), when the state behind has another network).
    Central,
    /// Forward, x₀ + δ·x′ only: O(δ) (relative error about δ over the distance on which the
    /// curvature changes), one solve.
    Forward,
}

/// The difference [`gap_curvature`] takes: its kind and its step δ (units of the path
/// parameter x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Differencing {
    /// δ (units of x): small against the distance to the first change, large against the
    /// round-off of the solves (a thousandth of the distance to the first predicted change is
    /// safe).
    pub step: Real,
    /// Central or forward.
    pub kind: Difference,
}

/// The gaps of one relaxed state to second order along its path.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GapCurvature {
    /// Per pair (i < j) between non-rattlers listed at the state and at every displaced
    /// state: [h (R_s), dh/dx (R_s per unit x), d²h/dx² (R_s per unit x²)]. Empty if no
    /// step kept the network.
    pub pairs: HashMap<(u32, u32), [Real; 3]>,
    /// The step δ of the difference that was used (units of x; 0 if none kept the network).
    pub step: Real,
    /// Whether the difference was one-sided (forward): asked for, or the state behind had
    /// another network.
    pub one_sided: bool,
    /// Linear responses computed for it (of displaced states; the state's own not counted).
    pub solves: usize,
}

/// The box strain e = (ε_xx, ε_xy, ε_yy) and the particles' non-affine displacements v_i
/// (Cartesian, R_s) per unit ε_xy of the linear response `r` under `boundary`: the tangent of
/// the relaxed path.
pub fn path_tangent(r: &Response, boundary: Boundary) -> ([Real; 3], Vec<[Real; 2]>) {
    let e = box_shear_strain(boundary, &r.elastic, r.stress, r.p0);
    (e, super::free_box::nonaffine_along(e, &r.nonaffine))
}

/// `p` displaced by `t` (units of ε_xy) along the tangent (`e`, `v`) of [`path_tangent`]:
/// the box (I + t·ε(e))·h, the particles x_i = (I + t·ε(e))(y_i + t·v_i), i.e. their
/// fractional coordinates shifted by h⁻¹·t·v_i (rattlers, with v = 0, move affinely).
pub fn displaced_along(
    p: &Packing,
    e: [Real; 3],
    v: &[[Real; 2]],
    t: Real,
) -> Result<Packing, ResponseError> {
    let mut q = p.clone();
    q.cell = p.cell.deformed([t * e[0], t * e[1], t * e[2]])?;
    for (s, vi) in q.frac.iter_mut().zip(v) {
        let d = p.cell.to_frac([t * vi[0], t * vi[1]]);
        s[0] += d[0];
        s[1] += d[1];
    }
    Ok(q)
}

/// The network of a response: its rattlers and its contacts between non-rattlers.
fn network(r: &Response) -> (Vec<bool>, Vec<(u32, u32)>) {
    let mut c: Vec<(u32, u32)> = r
        .pairs
        .iter()
        .filter(|q| q.contact && !q.rattler)
        .map(|q| (q.i, q.j))
        .collect();
    c.sort_unstable();
    (r.rattler.clone(), c)
}

/// (h, dh/dx) per pair (i < j).
type Slopes = HashMap<(u32, u32), (Real, Real)>;

/// (h, dh/dx) of every listed pair between non-rattlers of `r`, with dε_xy/dx = `rate`.
fn slopes(r: &Response, rate: Real) -> Slopes {
    r.pairs
        .iter()
        .filter(|q| !q.rattler)
        .map(|q| ((q.i, q.j), (q.gap, q.u_par * rate)))
        .collect()
}

/// The gaps h, slopes dh/dx and curvatures d²h/dx² along the relaxed path of every listed
/// pair between non-rattlers of the relaxed state `p` (module docs), given its linear
/// response `base` under `boundary` (from [`linear_response_under`] with the same `pot` and
/// `params`). The path parameter x has dε_xy/dx = `rate(cell)` at a box `cell` (1/scale at
/// fixed area; under a free aspect it changes with the box, which the difference takes into
/// account). `differencing` is the difference and its step δ (units of x).
///
/// [`GapCurvature::pairs`] is empty (and its step 0) if every step tried changes the network
/// of a displaced state (a displaced state whose response fails, or whose box is invalid,
/// counts as one).
pub fn gap_curvature<P: PairPotential>(
    p: &Packing,
    pot: &P,
    params: &ResponseParams,
    boundary: Boundary,
    base: &Response,
    rate: &dyn Fn(&Cell) -> Real,
    differencing: Differencing,
) -> GapCurvature {
    let Differencing {
        step,
        kind: difference,
    } = differencing;
    if !(step.is_finite() && step > 0.0) {
        return GapCurvature::default();
    }
    let rate0 = rate(&p.cell);
    let (e, v) = path_tangent(base, boundary);
    let own = network(base);
    let s0 = slopes(base, rate0);
    let mut solves = 0usize;
    let mut delta = step;
    for _ in 0..STEP_TRIES {
        let t = delta * rate0;
        // the response of the state displaced by k·δ along the tangent, if its network is
        // the state's own
        let mut at = |k: Real| -> Option<Slopes> {
            // an invalid displaced box (only for an absurd step) counts as another network
            let q = displaced_along(p, e, &v, k * t).ok()?;
            solves += 1;
            // so does a displaced state that is not rigid to the solver
            let r = linear_response_under(&q, pot, params, boundary).ok()?;
            (network(&r) == own).then(|| slopes(&r, rate(&q.cell)))
        };
        let Some(ahead) = at(1.0) else {
            delta /= STEP_REDUCTION;
            continue;
        };
        // the second state: behind (central), twice ahead (three-point), none (forward)
        let (other, one_sided) = match difference {
            Difference::Forward => (None, true),
            Difference::Central => match at(-1.0) {
                Some(behind) => (Some(behind), false),
                None => match at(2.0) {
                    Some(far) => (Some(far), true),
                    None => {
                        delta /= STEP_REDUCTION;
                        continue;
                    }
                },
            },
        };
        let pairs = s0
            .iter()
            .filter_map(|(pair, &(h, d0))| {
                let &(_, d1) = ahead.get(pair)?;
                let curv = match &other {
                    None => (d1 - d0) / delta,
                    Some(o) => {
                        let &(_, d2) = o.get(pair)?;
                        if one_sided {
                            (4.0 * d1 - 3.0 * d0 - d2) / (2.0 * delta)
                        } else {
                            (d1 - d2) / (2.0 * delta)
                        }
                    }
                };
                Some((*pair, [h, d0, curv]))
            })
            .collect();
        return GapCurvature {
            pairs,
            step: delta,
            one_sided,
            solves,
        };
    }
    GapCurvature {
        solves,
        ..Default::default()
    }
}
