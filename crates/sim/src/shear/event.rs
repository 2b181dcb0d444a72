//! The event-driven contact-change search ([`SearchMode::Event`]): instead of stepping through
//! strain, each search jumps towards the strain at which the linear response of the current
//! relaxed state predicts the next contact change, re-predicting from every new relaxed state
//! on the way.
//!
//! **Prediction.** From a relaxed state at strain x_lo with the search's network,
//! [`linear_response_under`] gives the earliest predicted change of any pair, Δγ after that state
//! (γ, converted to the schedule's units: x_p = x_lo + scale·Δγ). Under a free box
//! ([`ShearParams::boundary`]) its pair trajectories and gap slopes include the box's linear
//! response along the free directions (the Schur complement of the elastic constants, as for
//! the boundary's modulus) and the particles' non-affine response to it, per unit γ of the
//! box s·D(η)·S(γ)·h₀ (dε_xy/dγ = e^{2η}); at fixed area they are simple shear's. Pairs beyond the response's
//! gap cutoff are covered by its completeness bound ([`Response::make_search_bound`]): when the
//! predicted change lies beyond the bound, the bound itself is probed first (it is no
//! prediction of a change, only the point up to which nothing unlisted can close).
//!
//! **Pair potential.** The responses are of the run's potential ([`ShearParams::potential`]).
//! For U ∝ δ^a a contact is followed by its force −δ^{a−1} rather than its overlap
//! (`force_gap`): the force vanishes linearly at a break, the Hertzian overlap as its 2/3
//! power, whose slope diverges there, so a straight-line break strain of the overlap is a − 1
//! times too far. For the harmonic potential the two are the same. On Hertzian packings the
//! search is 2.1× cheaper than stepping (`tests/hertzian.rs`; 1.0× with a harmonic response).
//!
//! **Modulus after a change.** The response of the state just after a change, which
//! predicts the next one, also gives its tangent modulus under the boundary
//! ([`Sample::modulus`]); the event search takes no
//! finite-difference modulus probe (see [`super::ChangeEvent::modulus_after`]).
//!
//! **Second-order first prediction** ([`path_curvature`], [`predict_quadratic`]; at fixed
//! area, see below). The first prediction of each search (from its first relaxed state, which has no earlier state to
//! re-predict with) is of second order: every listed gap's curvature d²h/dx² along the
//! relaxed path comes from the difference of the gap slopes of the state and of the state
//! displaced by [`CURVATURE_STEP`]·Δ along the path's tangent ([`gap_curvature`] with
//! [`CURVATURE_DIFFERENCE`], forward: one response solve, no relaxation; a smaller step when
//! the displaced state's network differs),
//! and the prediction is the earliest first root of h + h′s + h″s²/2 over the pairs, up to
//! [`QUADRATIC_RANGE`] times the linear distance and never beyond the completeness bound
//! (without such a root, or without curvatures, the linear prediction stands). On the
//! reference packings its error is a median 2e-4 of Δ (the linear one's 5e-3) and below 0.3
//! of its second-order correction (the distance to the same pair's linear root) in 95 % of
//! the searches; its margin is that fraction ([`CORRECTION_MARGIN`]) of the correction, at
//! least [`QUADRATIC_MARGIN`]·Δ, so that the approach probe lies about 0.99 of the way and
//! the re-prediction from it closes the bracket with one below and one end probe in seven
//! searches of ten (an error model c₃·Δ³ from the search's own history, like the linear
//! one's, was measured too: its margins were larger, its ratio lower — 4.05 against 4.13 on
//! the reference packings, 3.99 against 4.05 on 20 created ones, both with the central
//! difference). [`ProbeCounts::curvature_solves`] counts the extra solves: the central
//! difference (two solves) gave the same ratios within noise (reference packings 4.13
//! against 4.09, 20 created 4.05 and 4.05, 100 created 3.91 against 3.92).
//!
//! At fixed area only: under a free box (fixed pressure, 20 created packings) the approach
//! probes fell as at fixed area (1.36 → 1.25 per change) but the brackets dropped after a
//! long jump onto another branch rose more (19 → 28 searches, their bisections 1.17 → 1.44
//! per change), and the ratio fell from 3.11 to 2.93; free boxes keep the linear first
//! prediction.
//!
//! **Re-prediction from two states** ([`refine`]). Every relaxed state of the search also gives
//! each listed network pair's gap h and its slope dh/dx along the relaxed path (the linear
//! response is the path's tangent). From the second unchanged state of a search on, each pair
//! listed at both follows the cubic through both gaps and slopes (Hermite), trusted up to
//! [`REFINE_RANGE`] times the states' distance ahead; the earliest root wins. Its error is
//! extrapolated from the lower orders (linear, and quadratic with the slopes' difference as
//! curvature: e₃ ≈ e₂²/e₁). Measured on the reference packings, the re-prediction from a probe
//! at 0.8 of the way is typically within 1e-9 … 1e-6 (relative) of the change.
//!
//! **Former rattlers joining** ([`super::cage`]). The response lists only pairs between
//! non-rattlers, so a rattler joining the network is no pair's root. A rattler stays where it
//! is (fractional coordinates) unless pushed, so it joins when its cage — the positions where
//! it overlaps none of its neighbours — shrinks to a point: each rattler whose cage is closed
//! by non-rattlers gives a pseudo-gap, the cage's largest clearance c and its rate dc/dx under
//! the same linear response, kept in the [`Sample`] under the key (r, r). It takes part like a
//! pair's gap: in the first prediction (x = −c/ċ), in the two-state re-prediction ([`refine`])
//! and in the in-bracket root when the change joins r (`bracket_root`, with the clearance of
//! the same three neighbours' vertex at the upper end). Rattlers whose cage is defined by
//! another rattler (a pair of rattlers joining together) form a cluster whose cage lives in
//! all their positions ([`cage::cluster_cages`]); each member carries the cluster's
//! pseudo-gap.
//!
//! **Error model of a linear prediction.** A linear prediction made at distance Δ = x_p − x_lo
//! is off by about c·Δ² (the path's curvature). c is estimated from the search's own history
//! (a re-prediction of the same pair from a closer state, the bracketed change against every
//! earlier prediction of one of its pairs: c = |error|/Δ²; the largest of the recent
//! [`HISTORY`] observations; [`FIRST_ERROR`]·Δ before any). The margin is [`SAFETY`] times the
//! estimated error e, and for a linear prediction at least [`LINEAR_MARGIN`]·Δ: linear errors
//! reach tens of per cent of Δ, while the re-prediction from a probe 0.8 of the way is precise
//! enough for the two closing probes in about two searches of three.
//!
//! **Probes** (all relaxed from the lower end of the bracket, like every probe of the stepping
//! search; [`Purpose`] names them, [`ProbeCounts`] counts them), with t = bracket_tol. At
//! fixed area a probe at x starts from the lower end moved along its linear response, each
//! particle by (x − x_lo) times its non-affine velocity ([`Sample::start_for`]; the box applies
//! the affine part), not from the lower end's positions: the relaxation starts on the path's
//! tangent. On 20 created packings this took event relaxations per change from 4.39 to 3.91
//! and the event search's time from 6.9 s to 4.4 s, with 181 of 182 changes agreeing (179 of
//! 181 before); the relaxed states are the same (`tests/shear_event.rs`):
//! * *end*: when x_p + margin ≤ x_lo·(1 + t), probe x_lo·(1 + t): a change there closes the
//!   bracket;
//! * *below*: when the margin fits in half the bracket (margin ≤ t·x_p/2), probe x_p/√(1 + t),
//!   just below the prediction, so that the end probe from there lies just above it;
//! * *approach*: otherwise probe x_p − margin (at least halfway from x_lo to x_p) and predict
//!   again from there.
//!
//! A search thus takes three probes when the first re-prediction is precise (approach, below,
//! end), four when it needs a second approach. The second-order prediction's error (about
//! 1e-4 of Δ) is far above the bracket tolerance (1e-6 of x), so the approach is never
//! skipped in practice, though the rules above would allow it.
//!
//! **Fallbacks.** A probe that already shows a change closes a bracket with the last unchanged
//! state. Inside it, the search takes (at most [`BRACKET_PREDICTIONS`] times) the root of a
//! changed network pair's gap — the quadratic through its gap and slope at the lower end and
//! its gap at the upper end (`bracket_root`) — or a prediction that falls inside, and
//! otherwise bisects (geometric midpoints, as the stepping search). Once a bisection probe
//! was unchanged, one probe just below the upper end ([`Purpose::Creep`]) tests whether the
//! upper end is a change at all: an upper end relaxed from far below can have jumped onto
//! another branch while the path from closer below stays on the old one up to that strain;
//! then the creep probe and the re-probe of the upper end's strain drop it after two probes,
//! not after a bisection all the way up (about 17). A prediction that fails
//! (the state is not rigid to the linear response, a solver error, no pair predicted to
//! change, an unusable bound) gives the stepping search's step for that search, x_lo·f (or its
//! first strain from γ = 0). More than [`MAX_PREDICTED`] predicted probes without a bracket
//! (predictions that keep falling short, as for a pair that only grazes) also give one
//! stepping step.
//!
//! **Closing.** A bracket closes only against a changed state relaxed from its own lower end:
//! when the lower end has crept up to within t below a changed state relaxed from an earlier,
//! farther state, that strain is probed again from the lower end, and a changed state that the
//! path from closer below no longer shows (a long jump across a bistable window lands on the
//! other branch) is dropped and the search goes on. The first change is never skipped: every
//! probe lies between the last unchanged state and the first changed one, so the event search
//! brackets the first strain at which the relaxed path shows a change, at the same tolerance
//! and with the same classification as the stepping search.
//!
//! **Where the relaxations go** (the reference packings, five changes each; `cargo test
//! --profile ci -p jamkit-sim --test shear_event -- --nocapture` prints the table): about 3.2
//! probes per change for the approach/below/end sequence (3.5 with a linear first
//! prediction), and about 0.5 per change for the searches whose change no prediction sees (a
//! multi-contact rearrangement, a loss of stability, a bracket dropped) and which are bisected
//! like the stepping search; the start and G0 relaxations (0.4 per change) are the same in
//! both searches, and the event search takes no modulus probe (the stepping search's 1 per
//! change). Every bracket that took bisection probes is classified ([`Unpredicted`], counted
//! in [`ProbeCounts::unpredicted`]): on the reference packings and on 20 created ones, before
//! the creep probe about half of the bisections went to former rattlers joining and nearly as
//! many to brackets that were dropped (a long jump that the path from closer below does not
//! reproduce), the rest to continuous crossings and rare losses of stability; the creep probe
//! cut the dropped ones' share from 0.75–0.86 to 0.1–0.3 bisections per change, and the
//! rattlers' cages cut the former rattlers' from 0.77–0.89 to 0.11–0.19 (single rattlers'
//! cages; what was left were mostly pairs of rattlers joining together) and, with the
//! clusters' cages, to none on the reference packings.

use super::cage::{self, ClusterCage};
use super::{midpoint, Phase, RelaxedState, Search, SearchEnd, SearchMode, ShearParams};
use crate::boundary::box_coords;
use crate::response::{
    gap_curvature, linear_response_under, Difference, Differencing, GapCurvature, Response,
    ResponseParams,
};
use crate::Boundary;
use jamkit_core::{Cell, Packing, Potential, Real};
use std::collections::HashMap;

/// The relative error assumed for a prediction before any has been checked.
pub const FIRST_ERROR: Real = 0.1;
/// Margin in units of the estimated prediction error.
pub const SAFETY: Real = 2.0;
/// Number of recent curvature observations the error estimate takes the largest of.
pub const HISTORY: usize = 3;
/// Predicted probes allowed in one search before a stepping step is taken instead.
pub const MAX_PREDICTED: usize = 12;
/// Predicted probes allowed inside one bracket before plain bisection takes over (5: with 3,
/// N16~P1e-3~0007's third search, a former rattler joining inside a bracket left by an
/// overshooting approach, ran out of them just when the cage's root was precise to 5e-9 and
/// bisected the bracket in 18 probes; on the reference packings 5.69× → 5.82×).
pub const BRACKET_PREDICTIONS: usize = 5;
/// The margin of a linear prediction (one made without an earlier state of the same search)
/// is at least this fraction of its distance: the re-prediction from the probe there, with
/// the gaps of both states, is precise enough to bracket the change with two more probes.
pub const LINEAR_MARGIN: Real = 0.2;
/// The margin of a second-order prediction ([`predict_quadratic`], the first of each
/// search) is at least this fraction of its distance.
pub const QUADRATIC_MARGIN: Real = 0.01;
/// The margin of a second-order prediction is at least this fraction of its second-order
/// correction (the distance from the same pair's linear root): on the reference packings
/// the error of the second-order root is below 0.3 of the correction in 95 % of searches.
pub const CORRECTION_MARGIN: Real = 0.3;
/// A second-order prediction is looked for up to this many times the distance of the linear
/// one (and never beyond the completeness bound); without a root there, the linear
/// prediction stands.
pub const QUADRATIC_RANGE: Real = 2.0;

/// What the linear response of a relaxed state says about the next change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// Strain of the probe target, schedule units.
    pub x: Real,
    /// The pair predicted to change first (i < j, 0-based), or (r, r) for the cage of rattler
    /// r closing (a former rattler joining, [`super::cage`]).
    pub pair: (u32, u32),
    /// Whether `x` is the completeness bound, below the predicted change, not the change.
    pub bounded: bool,
    /// The estimated error of `x` (schedule units) when it comes from the gaps of two relaxed
    /// states ([`refine`]); `None` for a linear prediction, whose error is modelled.
    pub error: Option<Real>,
}

/// The gap h = r − d (R_s) and its derivative along the relaxed path dh/dx (R_s per schedule
/// unit, from the linear response) of every listed pair between non-rattlers of one relaxed
/// state at strain `x`, and the pseudo-gap of every rattler with a cage ([`super::cage`]):
/// its largest clearance c (R_s) and dc/dx, keyed (r, r), zero when the rattler must join.
#[derive(Clone, Debug, Default)]
pub struct Sample {
    /// Strain of the state, schedule units.
    pub x: Real,
    /// (h, dh/dx) per pair (i < j), and (c, dc/dx) per rattler r at (r, r).
    pub gaps: HashMap<(u32, u32), (Real, Real)>,
    /// The three neighbours defining the cage of each rattler with a pseudo-gap of its own.
    pub cages: HashMap<u32, [u32; 3]>,
    /// The cluster of each rattler whose pseudo-gap is its cluster's
    /// ([`cage::cluster_cages`]: every member carries the cluster's clearance and rate).
    pub clusters: HashMap<u32, ClusterCage>,
    /// At fixed area, every particle's non-affine velocity along the path (the response's
    /// non-affine displacement per unit ε_xy times dε_xy/dx; Cartesian, R_s per schedule unit;
    /// zero for rattlers): a probe at x starts from the state displaced by (x − x_lo) times it
    /// ([`Sample::start_for`]). Empty under a free box.
    pub velocity: Vec<[Real; 2]>,
    /// The response's lowest non-zero eigenvalue of the particle Hessian relative to its
    /// largest (its estimate): it falls towards zero as the state nears a loss of stability.
    pub lambda: Real,
    /// The shear modulus dσ_xy/dγ of the state under the search's boundary (k, per unit γ of
    /// the box, as the stepping search's finite-difference probe measures it):
    /// [`Response::shear_modulus`] times dε_xy/dγ.
    pub modulus: Real,
}

impl Sample {
    /// The start of a probe at strain `x` from `lo` (the state this sample is of): `lo` with
    /// every particle moved along its non-affine velocity by x − x_lo (the affine part is the
    /// box's, applied by the relaxation), so that the relaxation starts on the linear response's
    /// tangent instead of at `lo`'s positions; `None` if the sample is not of `lo` or has no
    /// velocities (a free box).
    pub fn start_for(&self, lo: &RelaxedState, x: Real) -> Option<Packing> {
        if self.x != lo.x || self.velocity.len() != lo.packing.n() {
            return None;
        }
        let dx = x - lo.x;
        let mut p = lo.packing.clone();
        for (s, v) in p.frac.iter_mut().zip(&self.velocity) {
            let d = lo.packing.cell.to_frac([dx * v[0], dx * v[1]]);
            s[0] += d[0];
            s[1] += d[1];
        }
        Some(p)
    }
}

/// Predict the next change from `lo` (at strain `lo.x`, schedule units with x = scale·γ), with
/// the gaps of `lo` for [`refine`], for the pair potential `pot` of the run, when the box relaxes as `boundary` prescribes
/// ([`linear_response_under`]: the slopes include the free box directions' response and the
/// particles' non-affine response to it). `shear_per_gamma` is dε_xy/dγ of the box at `lo`
/// (e^{2η} for the box s·D(η)·S(γ)·h₀ of [`crate::boundary`]; 1 at fixed area).
///
/// The prediction is `None` if no pair is predicted to change and the bound is unusable.
pub fn predict(
    lo: &RelaxedState,
    scale: Real,
    pot: &Potential,
    params: &ResponseParams,
    boundary: Boundary,
    shear_per_gamma: Real,
) -> Result<(Option<Prediction>, Sample), crate::response::ResponseError> {
    let r: Response = linear_response_under(&lo.packing, pot, params, boundary)?;
    Ok(predict_with(&r, lo, scale, pot, boundary, shear_per_gamma))
}

/// [`predict`] from the linear response `r` of `lo`.
fn predict_with(
    r: &Response,
    lo: &RelaxedState,
    scale: Real,
    pot: &Potential,
    boundary: Boundary,
    shear_per_gamma: Real,
) -> (Option<Prediction>, Sample) {
    // per unit γ: strains of ε_xy divide by dε_xy/dγ, slopes multiply (exact at 1)
    let f = shear_per_gamma;
    let bound = r.make_search_bound / f;
    let bound_ok = bound.is_finite() && bound > 0.0;
    let a1 = pot.exponent() - 1.0;
    let first = if a1 == 1.0 {
        r.first_change()
    } else {
        // a contact's force vanishes linearly at its break, its overlap as the force to the
        // power 1/(a − 1): the straight-line break strain of the overlap is (a − 1) times
        // the break strain of the force
        r.pairs
            .iter()
            .filter(|q| !q.rattler)
            .filter_map(|q| {
                let s = q.strain?;
                let s = if q.contact { s / a1 } else { s };
                Some(crate::response::Event {
                    strain: s,
                    pair: [q.i, q.j],
                })
            })
            .min_by(|a, b| a.strain.total_cmp(&b.strain))
    };
    let cages = cage::cages(&lo.packing, r, boundary);
    let clusters = cage::cluster_cages(&lo.packing, r, boundary, &cages);
    let first = first
        .filter(|e| e.strain.is_finite() && e.strain > 0.0)
        .map(|e| (e.strain, e.pair));
    let closing = cages
        .iter()
        .map(|c| (c.clearance, c.rate, c.rattler))
        .chain(
            clusters
                .iter()
                .map(|c| (c.clearance, c.rate, c.rattlers[0])),
        );
    let pred = match earlier(first, first_closing(closing)) {
        Some((strain, pair)) => {
            let strain = strain / f;
            if bound_ok && strain > bound {
                Some((bound, pair, true))
            } else {
                Some((strain, pair, false))
            }
        }
        None if bound_ok => Some((bound, [0, 0], true)),
        None => None,
    };
    let mut gaps: HashMap<(u32, u32), (Real, Real)> = r
        .pairs
        .iter()
        .filter(|q| !q.rattler)
        .map(|q| ((q.i, q.j), force_gap(q.gap, q.u_par * f / scale, a1)))
        .collect();
    let mut cage_of = HashMap::new();
    for c in &cages {
        gaps.insert((c.rattler, c.rattler), (c.clearance, c.rate * f / scale));
        cage_of.insert(c.rattler, c.neighbours);
    }
    let mut cluster_of = HashMap::new();
    for c in clusters {
        for &m in &c.rattlers {
            gaps.insert((m, m), (c.clearance, c.rate * f / scale));
            cluster_of.insert(m, c.clone());
        }
    }
    let lambda = r.lambda_min / r.lambda_max_bound;
    let modulus = r.shear_modulus(boundary) * f;
    (
        pred.map(|(dg, [i, j], bounded)| Prediction {
            x: lo.x + scale * dg,
            pair: (i, j),
            bounded,
            error: None,
        }),
        Sample {
            x: lo.x,
            gaps,
            cages: cage_of,
            clusters: cluster_of,
            velocity: if boundary.free_dofs() == 0 {
                r.nonaffine[crate::response::SHEAR]
                    .iter()
                    .map(|v| [v[0] * f / scale, v[1] * f / scale])
                    .collect()
            } else {
                Vec::new()
            },
            lambda,
            modulus,
        },
    )
}

/// A pair's gap h (R_s) and its slope d (per schedule unit) as the search follows them, for a
/// pair potential U ∝ δ^a (`a1` = a − 1): a gap unchanged, an overlap δ = −h as −δ^{a−1} (the
/// contact force, k = 1), whose slope stays finite at a break where δ's does not; the identity
/// for the harmonic potential (a − 1 = 1). The sign, and so every change, is h's.
fn force_gap(h: Real, d: Real, a1: Real) -> (Real, Real) {
    if a1 == 1.0 || h >= 0.0 {
        (h, d)
    } else {
        let delta = -h;
        (-delta.powf(a1), a1 * delta.powf(a1 - 1.0) * d)
    }
}

/// The earliest strain (per unit ε_xy) at which one of `cages` (clearance c, its rate ċ per
/// unit ε_xy and a rattler r) closes on its linear response, −c/ċ over the open cages whose
/// clearance shrinks, with the pair (r, r).
fn first_closing(cages: impl Iterator<Item = (Real, Real, u32)>) -> Option<(Real, [u32; 2])> {
    cages
        .filter(|&(c, rate, _)| c > 0.0 && rate < 0.0)
        .map(|(c, rate, r)| (-c / rate, [r, r]))
        .filter(|(s, _)| s.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// The earlier of two predicted (strain, pair) changes.
fn earlier(a: Option<(Real, [u32; 2])>, b: Option<(Real, [u32; 2])>) -> Option<(Real, [u32; 2])> {
    match (a, b) {
        (Some(x), Some(y)) => Some(if y.0 < x.0 { y } else { x }),
        (x, y) => x.or(y),
    }
}

/// How far beyond the later of two samples (in units of their distance) [`refine`] trusts
/// their cubic.
pub const REFINE_RANGE: Real = 2.0;

/// The first root s ∈ (0, limit] of h(s) = h + d·s + a·s² + b·s³ (a sign change from h's),
/// if any.
fn first_root_cubic(h: Real, d: Real, a: Real, b: Real, limit: Real) -> Option<Real> {
    let f = |s: Real| h + s * (d + s * (a + s * b));
    let pos = h > 0.0;
    let crossed = |v: Real| if pos { v <= 0.0 } else { v >= 0.0 };
    const SCAN: usize = 24;
    let mut prev = 0.0;
    for k in 1..=SCAN {
        let s = limit * k as Real / SCAN as Real;
        if crossed(f(s)) {
            let (mut lo, mut hi) = (prev, s);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if crossed(f(mid)) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(hi);
        }
        prev = s;
    }
    None
}

/// Refine `linear` (the prediction from `cur`) with the gaps of an earlier unchanged state of
/// the same search `prev`: every pair listed at both (with the same sign of its gap) follows
/// the cubic through its gaps and slopes at both (Hermite), trusted up to [`REFINE_RANGE`]
/// times their distance beyond `cur`; its first root there is the pair's predicted change.
/// The earliest over the pairs wins, with its error extrapolated from the roots of the lower
/// orders (linear r₁, quadratic with the slopes' finite difference as curvature r₂, cubic r₃:
/// e = |r₃ − r₂|²/|r₂ − r₁|, or |r₃ − r₂| if that is not smaller). If no pair closes within
/// the range, `linear` when it lies beyond the range, else the end of the range as a bound
/// (a probe there, predicting again, is safe). `linear` unchanged if it is a bound, or no pair
/// is listed at both states.
pub fn refine(prev: &Sample, cur: &Sample, linear: Prediction) -> Prediction {
    let dist = cur.x - prev.x;
    if !(dist > 0.0) || linear.bounded {
        return linear;
    }
    let range = REFINE_RANGE * dist;
    let mut best: Option<(Real, (u32, u32), Real)> = None;
    let mut refined_pairs = 0usize;
    for (&pair, &(h1, d1)) in &cur.gaps {
        let Some(&(h0, d0)) = prev.gaps.get(&pair) else {
            continue;
        };
        // the two states lie on one side of the change: same sign of the gap
        if (h0 > 0.0) != (h1 > 0.0) {
            continue;
        }
        refined_pairs += 1;
        let big_a = (h0 - h1 + d1 * dist) / (dist * dist);
        let big_b = (d1 - d0) / dist;
        let a = 3.0 * big_a - big_b;
        let b = (2.0 * big_a - big_b) / dist;
        let limit = best.map_or(range, |(s, _, _)| s.min(range));
        if let Some(s) = first_root_cubic(h1, d1, a, b, limit) {
            // the roots of the lower orders: linear, and quadratic with the slopes' finite
            // difference as curvature; the cubic's error is extrapolated from their
            // differences (each order gaining the same factor)
            let far = 4.0 * range;
            let sl = if d1 != 0.0 && -h1 / d1 > 0.0 {
                -h1 / d1
            } else {
                far
            };
            let sq = first_root_cubic(h1, d1, 0.5 * big_b, 0.0, far).unwrap_or(far);
            let (eq, el) = ((s - sq).abs(), (sq - sl).abs());
            let err = if el > eq { eq * eq / el } else { eq };
            best = Some((s, pair, err));
        }
    }
    if refined_pairs == 0 {
        return linear;
    }
    match best {
        // the cubic's root lies within its range, so before any unrefined prediction
        Some((s, pair, err)) => Prediction {
            x: cur.x + s,
            pair,
            bounded: false,
            error: Some(err),
        },
        // no pair closes within the cubic's range: the linear prediction, if beyond it
        None if linear.x - cur.x > range => linear,
        // else the end of the range, probed as a bound (nothing closes before it)
        None => Prediction {
            x: cur.x + range,
            pair: linear.pair,
            bounded: true,
            error: None,
        },
    }
}

/// The pairs made and broken in `c`, and (r, r) for every former rattler r that joined (the
/// key of its cage's pseudo-gap in a [`Sample`]).
fn changed_pairs(c: &super::Classification) -> Vec<(u32, u32)> {
    let mut pairs = [c.made.clone(), c.broken.clone()].concat();
    pairs.extend(c.joined.iter().map(|&r| (r, r)));
    pairs
}

/// The gap |r_ij| − (R_i + R_j) of a pair in `p` (nearest image, R_s).
fn pair_gap(p: &Packing, (i, j): (u32, u32)) -> Real {
    let (a, b) = (p.frac[i as usize], p.frac[j as usize]);
    let r = p.cell.min_image([a[0] - b[0], a[1] - b[1]]);
    r[0].hypot(r[1]) - p.radii[i as usize] - p.radii[j as usize]
}

/// The strain inside a bracket where the first of `pairs` (the pairs that changed between
/// `lo` and `hi`, and (r, r) for a former rattler r that joined) changes, with its estimated
/// error (schedule units): the root of the quadratic through the pair's gap and slope at `lo`
/// (from `lo_sample`) and its gap at `hi`, its error estimated as the distance to the secant's
/// root. A joined rattler's gap is its cage's clearance, at `hi` that of the vertex of the
/// same three neighbours ([`cage::triple_clearance`], negative once they overlap it) or of
/// the same cluster ([`cage::cluster_clearance`]). Only
/// pairs with a slope at `lo` (network pairs and cages listed there) whose gap changes sign,
/// and roots at least a bracket tolerance `tol` above `lo` and below `hi`, count; `None` if
/// there is none (a rattler created without a contact lost).
fn bracket_root(
    lo: &RelaxedState,
    hi: &RelaxedState,
    lo_sample: Option<&Sample>,
    pairs: &[(u32, u32)],
    tol: Real,
    a1: Real,
) -> Option<(Real, Real)> {
    let w = hi.x - lo.x;
    let sample = lo_sample.filter(|s| s.x == lo.x)?;
    let mut best: Option<(Real, Real)> = None;
    for &pair in pairs {
        let Some(&(h0, d0)) = sample.gaps.get(&pair) else {
            continue;
        };
        let (g0, g1) = if pair.0 == pair.1 {
            let g1 = match (sample.cages.get(&pair.0), sample.clusters.get(&pair.0)) {
                (Some(&t), _) => cage::triple_clearance(&hi.packing, pair.0, t),
                (None, Some(c)) => cage::cluster_clearance(&hi.packing, &c.rattlers, c.cutoff),
                (None, None) => None,
            };
            let Some(g1) = g1 else {
                continue;
            };
            (h0, g1)
        } else {
            let gap = |p: &Packing| force_gap(pair_gap(p, pair), 0.0, a1).0;
            (gap(&lo.packing), gap(&hi.packing))
        };
        if !(g0.is_finite() && g1.is_finite()) || (g0 > 0.0) == (g1 > 0.0) {
            continue;
        }
        let secant = w * g0 / (g0 - g1);
        let a = (g1 - g0 - d0 * w) / (w * w);
        let Some(s) = first_root_cubic(g0, d0, a, 0.0, w) else {
            continue;
        };
        let x = lo.x + s;
        if x > lo.x * (1.0 + tol) && x < hi.x / (1.0 + tol) && best.is_none_or(|(b, _)| x < b) {
            best = Some((x, (s - secant).abs()));
        }
    }
    best
}

/// The class of a change bracketed by bisection: `lo` (with its response `r`) and `hi` the
/// final bracket, `change` the change (reference network to `hi`'s), `scale` x per γ.
fn unpredicted(
    lo: &RelaxedState,
    hi: &RelaxedState,
    change: &super::Classification,
    r: Option<&Response>,
    start_lambda: Real,
    scale: Real,
) -> Unpredicted {
    if !change.joined.is_empty() {
        return Unpredicted::RattlerJoin;
    }
    let Some(r) = r else {
        return Unpredicted::Instability;
    };
    if r.lambda_min / r.lambda_max_bound < 0.1 * start_lambda {
        return Unpredicted::Instability;
    }
    let listed: HashMap<(u32, u32), (Real, Real)> = r
        .pairs
        .iter()
        .map(|q| ((q.i, q.j), (q.gap, q.u_par / scale)))
        .collect();
    let w = hi.x - lo.x;
    let mut continuous = false;
    for pair in change.made.iter().chain(&change.broken) {
        let Some(&(g0, d0)) = listed.get(pair) else {
            return Unpredicted::Unlisted;
        };
        if g0.abs() <= 10.0 * d0.abs() * w {
            continuous = true;
        }
    }
    if continuous {
        Unpredicted::Crossing
    } else {
        Unpredicted::Jump
    }
}

/// What an event-search probe was for (one relaxation each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// Just below a prediction precise enough to bracket it with one more probe.
    Below,
    /// At x_lo·(1 + bracket_tol): the probe that closes the bracket above.
    End,
    /// Short of an imprecise prediction, to predict again from there.
    Approach,
    /// The completeness bound of the prediction (nothing unlisted closes below it).
    Bound,
    /// A predicted probe inside a bracket (after a probe showed a change).
    InBracket,
    /// A bisection probe (geometric midpoint of the bracket).
    Bisect,
    /// Just below the upper end of a bracket, once a bisection probe below it was unchanged:
    /// an upper end that came from a long jump onto another branch is then dropped after this
    /// probe and the re-probe of its strain, not after a bisection all the way up.
    Creep,
    /// A stepping step (the prediction failed or kept falling short).
    Step,
}

/// What a change that the search had to bisect was (the changes no prediction bracketed),
/// judged from the final bracket [x_lo, x_hi] and the linear response of its lower end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unpredicted {
    /// A changed state relaxed from farther below that the path from closer below does not
    /// show at that strain (a long jump across a bistable window): the bracket was dropped.
    Dropped,
    /// The lowest eigenvalue of the particle Hessian at x_lo has fallen to less than a tenth
    /// of its value at the search's start, or the response of x_lo fails (its Hessian is
    /// singular to the solver): a loss of stability (saddle node).
    Instability,
    /// A former rattler joins the network (its pairs are not network pairs at x_lo).
    RattlerJoin,
    /// A changed pair is not listed by the response of x_lo (beyond its gap cutoff).
    Unlisted,
    /// Every changed pair is listed, none crosses continuously: at x_lo each of their gaps is
    /// far (more than ten times its slope times the bracket width) from zero — the relaxed
    /// state jumps (loss of stability, a saddle node).
    Jump,
    /// A listed network pair's gap crosses zero continuously inside the bracket (a change the
    /// root finding should have caught).
    Crossing,
}

impl Unpredicted {
    /// Every class, in the order of [`ProbeCounts::unpredicted`].
    pub const ALL: [Unpredicted; 6] = [
        Unpredicted::Dropped,
        Unpredicted::Instability,
        Unpredicted::RattlerJoin,
        Unpredicted::Unlisted,
        Unpredicted::Jump,
        Unpredicted::Crossing,
    ];

    /// Lower-case name for tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            Unpredicted::Dropped => "dropped",
            Unpredicted::Instability => "instability",
            Unpredicted::RattlerJoin => "rattler_join",
            Unpredicted::Unlisted => "unlisted",
            Unpredicted::Jump => "jump",
            Unpredicted::Crossing => "crossing",
        }
    }

    /// The array index of `self` in [`Unpredicted::ALL`].
    pub fn index(&self) -> usize {
        Self::ALL
            .iter()
            .position(|q| q == self)
            .expect("every class is listed")
    }
}

/// The relaxations of the event search by [`Purpose`], with how many of each showed the change.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProbeCounts {
    /// Probes per purpose, indexed by [`ProbeCounts::index`].
    pub probes: [usize; 8],
    /// Of those, the probes that showed a change (closed or narrowed a bracket).
    pub changed: [usize; 8],
    /// Searches that ended with a bracket.
    pub searches: usize,
    /// Brackets closed or dropped after bisection probes, by [`Unpredicted`] class (indexed
    /// by [`Unpredicted::index`]).
    pub unpredicted: [usize; 6],
    /// Their bisection probes, by class.
    pub unpredicted_bisections: [usize; 6],
    /// Linear responses of displaced states for the second-order predictions
    /// ([`path_curvature`]): no relaxations, one per second-order prediction with the
    /// forward difference (more when a displaced state's network differs).
    pub curvature_solves: usize,
}

impl ProbeCounts {
    /// Every purpose, in the order of the arrays.
    pub const PURPOSES: [Purpose; 8] = [
        Purpose::Below,
        Purpose::End,
        Purpose::Approach,
        Purpose::Bound,
        Purpose::InBracket,
        Purpose::Bisect,
        Purpose::Creep,
        Purpose::Step,
    ];

    /// The array index of `p`.
    pub fn index(p: Purpose) -> usize {
        Self::PURPOSES
            .iter()
            .position(|&q| q == p)
            .expect("every purpose is listed")
    }

    /// Relaxations of the searches themselves (every purpose).
    pub fn total(&self) -> usize {
        self.probes.iter().sum()
    }

    /// Add another run's counts.
    pub fn add(&mut self, o: &ProbeCounts) {
        for k in 0..8 {
            self.probes[k] += o.probes[k];
            self.changed[k] += o.changed[k];
        }
        for k in 0..6 {
            self.unpredicted[k] += o.unpredicted[k];
            self.unpredicted_bisections[k] += o.unpredicted_bisections[k];
        }
        self.searches += o.searches;
        self.curvature_solves += o.curvature_solves;
    }
}

impl Purpose {
    /// Lower-case name for tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            Purpose::Below => "below",
            Purpose::End => "end",
            Purpose::Approach => "approach",
            Purpose::Bound => "bound",
            Purpose::InBracket => "in_bracket",
            Purpose::Bisect => "bisect",
            Purpose::Creep => "creep",
            Purpose::Step => "step",
        }
    }
}

/// dε_xy/dγ of the box of `lo` on `path`: e^{2η} when the aspect is free (the box
/// s·D(η)·S(γ)·h₀ of [`crate::boundary`]), else exactly 1.
fn shear_per_gamma(path: &super::ShearPath, lo: &RelaxedState) -> Real {
    shear_per_gamma_of(path, &lo.packing.cell)
}

/// dε_xy/dγ of a box `cell` on `path` (as [`shear_per_gamma`]).
fn shear_per_gamma_of(path: &super::ShearPath, cell: &Cell) -> Real {
    if path.params.boundary.free_aspect() {
        (2.0 * box_coords(&path.cell0, cell).eta).exp()
    } else {
        1.0
    }
}

/// The distance δ of [`gap_curvature`]'s difference, in units of the distance to the first
/// predicted change (or to the completeness bound, if nearer).
pub const CURVATURE_STEP: Real = 1e-3;

/// The difference the search's curvatures take: forward (one response solve; its O(δ) error,
/// about 1e-3 of the curvature, moves the second-order root by far less than the series'
/// truncation does).
pub const CURVATURE_DIFFERENCE: Difference = Difference::Forward;

/// Every listed gap of the relaxed state `lo` on `path` to second order along the path:
/// h, dh/dx and d²h/dx² per schedule unit ([`gap_curvature`] with dε_xy/dx = dε_xy/dγ/scale
/// at each box: e^{2η}/scale under a free aspect, else 1/scale), from its linear response `r`
/// (under the path's boundary, harmonic pairs) and the responses of the states displaced by
/// `step` (schedule units) along the path's tangent for `difference`.
pub fn path_curvature(
    lo: &RelaxedState,
    path: &super::ShearPath,
    params: &ResponseParams,
    r: &Response,
    step: Real,
    difference: Difference,
) -> GapCurvature {
    let rate = |c: &Cell| shear_per_gamma_of(path, c) / path.scale;
    gap_curvature(
        &lo.packing,
        &path.params.potential,
        params,
        path.params.boundary,
        r,
        &rate,
        Differencing {
            step,
            kind: difference,
        },
    )
}

/// The first root s > 0 of h + d·s + c·s²/2 (a sign change from h's), if any, up to `limit`.
fn first_root_quadratic(h: Real, d: Real, c: Real, limit: Real) -> Option<Real> {
    let a = 0.5 * c;
    // roots of a·s² + d·s + h, in the stable form
    let roots: Vec<Real> = if a == 0.0 || (a.abs() * limit * limit) < 1e-12 * d.abs() * limit {
        if d == 0.0 {
            vec![]
        } else {
            vec![-h / d]
        }
    } else {
        let disc = d * d - 4.0 * a * h;
        if disc <= 0.0 {
            vec![]
        } else {
            let q = -0.5 * (d + d.signum() * disc.sqrt());
            let q = if q == 0.0 { -0.5 * disc.sqrt() } else { q };
            vec![q / a, h / q]
        }
    };
    roots
        .into_iter()
        .filter(|&s| s.is_finite() && s > 0.0 && s <= limit)
        .reduce(Real::min)
}

/// The quadratic prediction from `lo` (at `lo_x`): the earliest first root over the pairs of
/// `curv` of h + h′s + h″s²/2, up to `limit` beyond `lo_x` (schedule units), with its pair.
pub fn predict_quadratic(
    lo_x: Real,
    curv: &GapCurvature,
    limit: Real,
) -> Option<(Real, (u32, u32))> {
    let mut best: Option<(Real, (u32, u32))> = None;
    for (&pair, &[h, d, c]) in &curv.pairs {
        let lim = best.map_or(limit, |(s, _)| s);
        if let Some(s) = first_root_quadratic(h, d, c, lim) {
            if best.is_none_or(|(b, q)| s < b || (s == b && pair < q)) {
                best = Some((s, pair));
            }
        }
    }
    best.map(|(s, pair)| (lo_x + s, pair))
}

/// What [`EventSearch::predict_from`] gives: the prediction, the sample of the state, and the
/// size of the second-order correction if the prediction is second order.
type Predicted = (Option<Prediction>, Option<Sample>, Option<Real>);

/// Whether the first prediction of a search on `path` is second order: at fixed area with the
/// harmonic potential (module docs: under a free box the closer approach lands on other
/// branches more often than it saves; the curvatures are of the gaps, not of the Hertzian
/// contacts' forces the search follows).
fn second_order_under(path: &super::ShearPath) -> bool {
    path.params.boundary.free_dofs() == 0 && path.params.potential == Potential::Harmonic
}

/// A prediction made during the current search, kept to learn the error model.
#[derive(Clone, Copy, Debug)]
struct Made {
    from: Real,
    pred: Prediction,
    /// Whether `pred` is second order (then it does not feed the linear error model).
    quadratic: bool,
}

/// The state of the event search across the searches of one run: its response settings and
/// the curvature history.
pub struct EventSearch {
    response: ResponseParams,
    /// Recent curvature observations c (per unit x: error = c·Δ²).
    curvature: Vec<Real>,
    /// Number of predictions made (linear responses computed).
    pub predictions: usize,
    /// Number of predictions that failed (fell back to a stepping step).
    pub failed: usize,
    /// The search's relaxations by purpose.
    pub counts: ProbeCounts,
    /// The prediction made from the state just after the last change (for its modulus), kept
    /// for the first prediction of the next search, which starts there: its strain, the
    /// prediction and the sample.
    ahead: Option<(Real, Predicted)>,
}

impl EventSearch {
    /// The event search of a run with `params` (its mode must be [`SearchMode::Event`]).
    pub fn new(params: &ShearParams) -> Self {
        debug_assert_eq!(params.search, SearchMode::Event);
        Self {
            response: ResponseParams::default(),
            curvature: Vec::new(),
            predictions: 0,
            failed: 0,
            counts: ProbeCounts::default(),
            ahead: None,
        }
    }

    /// The shear modulus dσ_xy/dγ (k) of `hi`, the state just after a change, from its linear
    /// response under the search's boundary ([`Sample::modulus`]); `None` if the response
    /// fails (the state is not rigid to it). The event search takes no modulus probe: the
    /// response it needs anyway to predict the next change from `hi` gives the tangent
    /// modulus that the stepping search's probe approximates by a finite difference. The
    /// prediction is kept for the next search, which starts from `hi`.
    pub(super) fn modulus_after(
        &mut self,
        hi: &RelaxedState,
        path: &super::ShearPath,
    ) -> Option<Real> {
        let made = self.predict_from(hi, path, second_order_under(path));
        let modulus = made.1.as_ref().map(|s| s.modulus);
        self.ahead = Some((hi.x, made));
        modulus
    }

    fn observe(&mut self, c: Real) {
        if c.is_finite() && c >= 0.0 {
            self.curvature.push(c);
            if self.curvature.len() > HISTORY {
                self.curvature.remove(0);
            }
        }
    }

    /// The estimated error of a linear prediction made at distance `delta` (schedule units).
    fn error(&self, delta: Real) -> Real {
        match self.curvature.iter().copied().reduce(Real::max) {
            Some(c) => c * delta * delta,
            None => FIRST_ERROR * delta,
        }
    }

    /// The second-order prediction from `lo` (with its linear response `r` and its linear
    /// prediction `lin`): the first root of the gaps' quadratics ([`predict_quadratic`]) up to
    /// [`QUADRATIC_RANGE`] times the linear distance and the completeness bound `bound`
    /// (schedule units), with the size of its second-order correction (schedule units: the
    /// distance between the quadratic's root and the linear root of the same pair); `None`
    /// if there is none or the curvature cannot be had.
    fn second_order(
        &mut self,
        lo: &RelaxedState,
        path: &super::ShearPath,
        r: &Response,
        lin: &Prediction,
        bound: Real,
    ) -> Option<(Prediction, Real)> {
        let delta = lin.x - lo.x;
        if !(delta > 0.0) {
            return None;
        }
        let step = CURVATURE_STEP * delta;
        let curv = path_curvature(lo, path, &self.response, r, step, CURVATURE_DIFFERENCE);
        self.counts.curvature_solves += curv.solves;
        if curv.pairs.is_empty() {
            return None;
        }
        let limit = if lin.bounded {
            delta
        } else {
            (QUADRATIC_RANGE * delta).min(bound - lo.x)
        };
        let (x, pair) = predict_quadratic(lo.x, &curv, limit)?;
        // the second-order correction: the distance to the same pair's linear root (the
        // whole distance if the pair does not close to first order)
        let [h, d, _] = curv.pairs[&pair];
        let linear_root = lo.x - h / d;
        let correction = if linear_root > lo.x {
            (linear_root - x).abs()
        } else {
            x - lo.x
        };
        Some((
            Prediction {
                x,
                pair,
                bounded: false,
                error: None,
            },
            correction,
        ))
    }

    /// Predict from `lo`, counting failures as `None`; to second order if `second` (and the
    /// second-order prediction exists: then its correction's size is returned too). The
    /// prediction [`Self::modulus_after`] kept is returned if it was made from `lo`.
    fn predict_from(
        &mut self,
        lo: &RelaxedState,
        path: &super::ShearPath,
        second: bool,
    ) -> Predicted {
        if let Some((x, made)) = self.ahead.take() {
            if x == lo.x {
                return made;
            }
        }
        self.predictions += 1;
        let boundary = path.params.boundary;
        let f = shear_per_gamma(path, lo);
        let pot = &path.params.potential;
        let r = linear_response_under(&lo.packing, pot, &self.response, boundary);
        let Ok(r) = r else {
            self.failed += 1;
            return (None, None, None);
        };
        let (p, sample) = predict_with(&r, lo, path.scale, pot, boundary, f);
        if p.is_none() {
            self.failed += 1;
        }
        let bound = lo.x + path.scale * r.make_search_bound / f;
        // the curvatures cover the listed pairs, not the rattlers' cages: a cage predicted
        // first keeps its linear prediction, and one that closes (to first order) before a
        // pair's second-order root is predicted instead of it
        let quadratic = match &p {
            Some(lin) if second && lin.pair.0 != lin.pair.1 => {
                self.second_order(lo, path, &r, lin, bound)
            }
            _ => None,
        };
        let cage_first = sample
            .gaps
            .iter()
            .filter(|(k, &(h, d))| k.0 == k.1 && h > 0.0 && d < 0.0)
            .map(|(&k, &(h, d))| (lo.x - h / d, k))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match (quadratic, cage_first) {
            (Some((q, _)), Some((x, pair))) if x < q.x => {
                let cage = Prediction {
                    x,
                    pair,
                    bounded: false,
                    error: None,
                };
                (Some(cage), Some(sample), None)
            }
            (Some((q, correction)), _) => (Some(q), Some(sample), Some(correction)),
            (None, _) => (p, Some(sample), None),
        }
    }

    /// The next probe from `lo` (and the bracket's upper end `hi`, once there is one).
    fn next_probe(
        &self,
        search: &Search,
        lo: &RelaxedState,
        hi: Option<&RelaxedState>,
        pred: Option<&Prediction>,
        quadratic: Option<Real>,
        predicted_run: usize,
    ) -> (Real, Purpose) {
        let sch = search.schedule;
        let tol = sch.bracket_tol;
        let stepping = || {
            if lo.x > 0.0 {
                let f = if search.k == 0 {
                    sch.first_factor
                } else {
                    sch.later_factor
                };
                lo.x * f
            } else {
                sch.first_strain
            }
        };
        let Some(p) = pred.filter(|p| p.x > lo.x) else {
            return match hi {
                Some(h) => (midpoint(lo.x, h.x), Purpose::Bisect),
                None => (stepping(), Purpose::Step),
            };
        };
        if hi.is_none() && predicted_run >= MAX_PREDICTED {
            return (stepping(), Purpose::Step);
        }
        let (x, purpose) = if p.bounded {
            (p.x, Purpose::Bound)
        } else {
            let delta = p.x - lo.x;
            let margin = match p.error {
                Some(e) => SAFETY * e,
                None => match quadratic {
                    Some(correction) => {
                        (CORRECTION_MARGIN * correction).max(QUADRATIC_MARGIN * delta)
                    }
                    None => (SAFETY * self.error(delta)).max(LINEAR_MARGIN * delta),
                },
            };
            let end = lo.x * (1.0 + tol);
            if p.x + margin <= end {
                (end, Purpose::End)
            } else if margin <= 0.5 * tol * p.x {
                let below = p.x / (1.0 + tol).sqrt();
                if below > lo.x {
                    (below, Purpose::Below)
                } else {
                    (end, Purpose::End)
                }
            } else {
                ((p.x - margin).max(lo.x + 0.5 * delta), Purpose::Approach)
            }
        };
        match hi {
            Some(h) if !(x > lo.x && x < h.x) => (midpoint(lo.x, h.x), Purpose::Bisect),
            Some(_) if purpose != Purpose::End => (x, Purpose::InBracket),
            _ => (x, purpose),
        }
    }

    /// Search the next change from `last` (the start, or the state just after the previous
    /// change).
    pub(super) fn search(
        &mut self,
        search: &mut Search,
        last: RelaxedState,
    ) -> Result<SearchEnd, crate::SimError> {
        let sch = search.schedule;
        let tol = sch.bracket_tol;
        let scale = search.path.scale;
        let a1 = search.path.params.potential.exponent() - 1.0;
        let mut made: Vec<Made> = Vec::new();
        let mut lo = last;
        let mut hi: Option<RelaxedState> = None;
        let mut pred: Option<Option<Prediction>> = None;
        // the size of the second-order correction if `pred` is the second-order prediction
        // (the first of the search)
        let mut pred_quadratic: Option<Real> = None;
        let mut prev_sample: Option<Sample> = None;
        let mut lo_sample: Option<Sample> = None;
        let (mut predicted_run, mut in_bracket) = (0usize, 0usize);
        // bisection probes of the current bracket, the stability of the search's start
        let mut bisections = 0usize;
        let mut start_lambda = Real::NAN;
        // in the current bracket: unchanged bisection probes, whether a creep was tried
        let (mut lifted, mut crept) = (0usize, false);
        // the strain of the state each probe was relaxed from, for the upper end's
        let mut hi_base = Real::NAN;
        loop {
            // a bracket closes only against a changed state relaxed from its lower end; a
            // change that the path from closer below no longer shows at that strain (it came
            // from a longer jump, across a bistable window) is dropped
            let mut close_at = None;
            if let Some(h) = &hi {
                if h.x <= lo.x {
                    hi = None;
                    in_bracket = 0;
                    lifted = 0;
                    crept = false;
                    if bisections > 0 {
                        let k = Unpredicted::Dropped.index();
                        self.counts.unpredicted[k] += 1;
                        self.counts.unpredicted_bisections[k] += bisections;
                        bisections = 0;
                    }
                } else if h.x <= lo.x * (1.0 + tol) {
                    if hi_base == lo.x {
                        break;
                    }
                    close_at = Some(h.x);
                }
            }
            let allowed = hi.is_none() || in_bracket < BRACKET_PREDICTIONS;
            if pred.is_none() && allowed {
                // second order at fixed area only (module docs: under a free box the
                // closer approach lands on other branches more often than it saves)
                let second = prev_sample.is_none() && second_order_under(search.path);
                let (lin, sample, quadratic) = self.predict_from(&lo, search.path, second);
                let p = match (lin, &prev_sample, &sample) {
                    (Some(l), Some(a), Some(b)) => Some(refine(a, b, l)),
                    _ => lin,
                };
                pred_quadratic = quadratic;
                if let (true, Some(smp)) = (start_lambda.is_nan(), &sample) {
                    start_lambda = smp.lambda;
                }
                prev_sample = sample.clone();
                lo_sample = sample;
                if let Some(p) = lin.filter(|p| !p.bounded) {
                    // the previous prediction of the same pair, from farther away
                    // (linear predictions only: a second-order one's margin is its correction's)
                    if let Some(m) = made
                        .last()
                        .filter(|m| !m.quadratic && !m.pred.bounded && m.pred.pair == p.pair)
                    {
                        let d = p.x - m.from;
                        if d > 0.0 {
                            self.observe((m.pred.x - p.x).abs() / (d * d));
                        }
                    }
                    made.push(Made {
                        from: lo.x,
                        pred: p,
                        quadratic: quadratic.is_some(),
                    });
                }
                pred = Some(p);
            }
            let mut current = if allowed { pred.flatten() } else { None };
            let inside =
                |p: &Prediction, h: &RelaxedState| p.error.is_some() && p.x > lo.x && p.x < h.x;
            if let (Some(h), true) = (&hi, allowed) {
                let pairs = super::classify(search.reference, &h.analysis)
                    .map(|c| changed_pairs(&c))
                    .unwrap_or_default();
                let refined_inside = current.as_ref().is_some_and(|p| inside(p, h));
                if let Some((x, err)) = bracket_root(&lo, h, lo_sample.as_ref(), &pairs, tol, a1)
                    .filter(|_| !refined_inside)
                {
                    current = Some(Prediction {
                        x,
                        pair: pairs[0],
                        bounded: false,
                        error: Some(err),
                    });
                }
            }
            let (mut x, mut purpose) = match close_at {
                Some(x) => (x, Purpose::End),
                None => self.next_probe(
                    search,
                    &lo,
                    hi.as_ref(),
                    current.as_ref(),
                    pred_quadratic.filter(|_| current == pred.flatten()),
                    predicted_run,
                ),
            };
            if let (Purpose::Bisect, Some(h)) = (purpose, &hi) {
                let near = h.x / (1.0 + tol).sqrt();
                if lifted > 0 && !crept && near > lo.x * (1.0 + tol) {
                    crept = true;
                    (x, purpose) = (near, Purpose::Creep);
                }
            }
            let phase = match purpose {
                Purpose::Bisect | Purpose::Creep => Phase::Bisect,
                Purpose::Step => Phase::Step,
                _ => Phase::Predict,
            };
            if hi.is_none() && x > sch.max_strain {
                if lo.x >= sch.max_strain {
                    return Ok(SearchEnd::Stop(super::StopReason::MaxStrain.into()));
                }
                x = sch.max_strain;
            }
            match phase {
                Phase::Predict if hi.is_some() => in_bracket += 1,
                Phase::Predict => predicted_run += 1,
                Phase::Step => predicted_run = 0,
                _ => {}
            }
            let start = lo_sample.as_ref().and_then(|smp| smp.start_for(&lo, x));
            let s = match search.probe_from(&lo, start.as_ref(), x, phase)? {
                Ok(s) => s,
                Err(reason) => return Ok(SearchEnd::Stop(reason)),
            };
            let k = ProbeCounts::index(purpose);
            self.counts.probes[k] += 1;
            bisections += (purpose == Purpose::Bisect) as usize;
            lifted += (purpose == Purpose::Bisect && !search.changed(&s)) as usize;
            if search.changed(&s) {
                self.counts.changed[k] += 1;
                hi_base = lo.x;
                hi = Some(s);
            } else {
                search.fit_point(&s);
                lo = s;
                pred = None;
            }
        }
        self.counts.searches += 1;
        let hi = hi.expect("the loop ends with a bracket");
        // learn from the predictions of a pair that took part in the change
        let x_star = 0.5 * (lo.x + hi.x);
        let change = super::classify(search.reference, &hi.analysis);
        if let (Some(c), true) = (&change, bisections > 0) {
            let r = linear_response_under(
                &lo.packing,
                &search.path.params.potential,
                &self.response,
                search.path.params.boundary,
            )
            .ok();
            // slopes per schedule unit: u∥ per unit ε_xy times dε_xy/dγ over the scale
            let per = scale / shear_per_gamma(search.path, &lo);
            let class = unpredicted(&lo, &hi, c, r.as_ref(), start_lambda, per);
            self.counts.unpredicted[class.index()] += 1;
            self.counts.unpredicted_bisections[class.index()] += bisections;
        }
        if let Some(c) = change {
            let changed = changed_pairs(&c);
            for m in &made {
                let d = x_star - m.from;
                let pair = m.pred.pair;
                if !m.quadratic && d > 1e3 * tol * x_star && changed.contains(&pair) {
                    self.observe((m.pred.x - x_star).abs() / (d * d));
                }
            }
        }
        Ok(SearchEnd::Bracket { lo, hi })
    }
}
