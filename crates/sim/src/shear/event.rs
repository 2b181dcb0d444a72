//! The event-driven contact-change search ([`SearchMode::Event`]): instead of stepping through
//! strain, each search jumps towards the strain at which the linear response of the current
//! relaxed state predicts the next contact change, re-predicting from every new relaxed state
//! on the way.
//!
//! **Prediction.** From a relaxed state at strain x_lo with the search's network,
//! [`linear_response`] gives the earliest predicted change of any pair, Δγ after that state
//! (γ, converted to the schedule's units: x_p = x_lo + scale·Δγ). Pairs beyond the response's
//! gap cutoff are covered by its completeness bound ([`Response::make_search_bound`]): when the
//! predicted change lies beyond the bound, the bound itself is probed first (it is no
//! prediction of a change, only the point up to which nothing unlisted can close).
//!
//! **Error model.** A linear prediction made at distance Δ = x_p − x_lo from the change is off
//! by about c·Δ² (the path's curvature). c is estimated from the search's own history: a
//! re-prediction of the same pair from a closer state, and the bracketed change compared with
//! every earlier prediction of one of its pairs, each give c = |error|/Δ²; the estimate is the
//! largest of the recent observations ([`HISTORY`]). Before any observation the error is taken
//! as [`FIRST_ERROR`]·Δ. The margin is [`SAFETY`] times the estimated error e.
//!
//! **Probes** (all relaxed from the lower end of the bracket, like every probe of the stepping
//! search), with t = bracket_tol:
//! * *end*: when x_p + margin ≤ x_lo·(1 + t), probe x_lo·(1 + t): a change there closes the
//!   bracket;
//! * *below*: when the margin fits in half the bracket (margin ≤ t·x_p/2), probe x_p/√(1 + t),
//!   just below the prediction, so that the end probe from there lies just above it;
//! * *approach*: otherwise probe x_p − margin (at least halfway from x_lo to x_p) and predict
//!   again from there: the error shrinks quadratically with the distance.
//!
//! **Fallbacks.** A probe that already shows a change closes a bracket with the last unchanged
//! state: the search then bisects it (geometric midpoints, as the stepping search), taking a
//! predicted probe instead of the midpoint only while the prediction falls inside the bracket,
//! at most [`BRACKET_PREDICTIONS`] times. A prediction that fails (the state is not rigid to
//! the linear response, a solver error, no pair predicted to change, an unusable bound) gives
//! the stepping search's step for that search, x_lo·f (or its first strain from γ = 0). More
//! than [`MAX_PREDICTED`] predicted probes without a bracket (predictions that keep falling
//! short, as for a pair that only grazes) also give one stepping step. The first change is never
//! skipped: every probe lies between the last unchanged state and the first changed one, so
//! the event search brackets the first strain at which the relaxed path shows a change, at the
//! same tolerance and with the same classification as the stepping search.

use super::{midpoint, Phase, RelaxedState, Search, SearchEnd, SearchMode, ShearParams};
use crate::response::{linear_response, Response, ResponseParams};
use jamkit_core::{Harmonic, Real};

/// The relative error assumed for a prediction before any has been checked.
pub const FIRST_ERROR: Real = 0.1;
/// Margin in units of the estimated prediction error.
pub const SAFETY: Real = 2.0;
/// Number of recent curvature observations the error estimate takes the largest of.
pub const HISTORY: usize = 3;
/// Predicted probes allowed in one search before a stepping step is taken instead.
pub const MAX_PREDICTED: usize = 12;
/// Predicted probes allowed inside one bracket before plain bisection takes over.
pub const BRACKET_PREDICTIONS: usize = 3;

/// What the linear response of a relaxed state says about the next change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// Strain of the probe target, schedule units.
    pub x: Real,
    /// The pair predicted to change first (i < j, 0-based).
    pub pair: (u32, u32),
    /// Whether `x` is the completeness bound, below the predicted change, not the change.
    pub bounded: bool,
}

/// Predict the next change from `lo` (at strain `lo.x`, schedule units with x = scale·γ).
///
/// `Ok(None)` if no pair is predicted to change and the bound is unusable.
pub fn predict(
    lo: &RelaxedState,
    scale: Real,
    params: &ResponseParams,
) -> Result<Option<Prediction>, crate::response::ResponseError> {
    let r: Response = linear_response(&lo.packing, &Harmonic::default(), params)?;
    let bound = r.make_search_bound;
    let bound_ok = bound.is_finite() && bound > 0.0;
    let pred = match r.first_change() {
        Some(e) if e.strain.is_finite() && e.strain > 0.0 => {
            if bound_ok && e.strain > bound {
                Some((bound, e.pair, true))
            } else {
                Some((e.strain, e.pair, false))
            }
        }
        _ if bound_ok => Some((bound, [0, 0], true)),
        _ => None,
    };
    Ok(pred.map(|(dg, [i, j], bounded)| Prediction {
        x: lo.x + scale * dg,
        pair: (i, j),
        bounded,
    }))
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
    /// A stepping step (the prediction failed or kept falling short).
    Step,
}

/// The relaxations of the event search by [`Purpose`], with how many of each showed the change.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProbeCounts {
    /// Probes per purpose, indexed by [`ProbeCounts::index`].
    pub probes: [usize; 7],
    /// Of those, the probes that showed a change (closed or narrowed a bracket).
    pub changed: [usize; 7],
    /// Searches that ended with a bracket.
    pub searches: usize,
}

impl ProbeCounts {
    /// Every purpose, in the order of the arrays.
    pub const PURPOSES: [Purpose; 7] = [
        Purpose::Below,
        Purpose::End,
        Purpose::Approach,
        Purpose::Bound,
        Purpose::InBracket,
        Purpose::Bisect,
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
        for k in 0..7 {
            self.probes[k] += o.probes[k];
            self.changed[k] += o.changed[k];
        }
        self.searches += o.searches;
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
            Purpose::Step => "step",
        }
    }
}

/// A prediction made during the current search, kept to learn the error model.
#[derive(Clone, Copy, Debug)]
struct Made {
    from: Real,
    pred: Prediction,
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
        }
    }

    fn observe(&mut self, c: Real) {
        if c.is_finite() && c >= 0.0 {
            self.curvature.push(c);
            if self.curvature.len() > HISTORY {
                self.curvature.remove(0);
            }
        }
    }

    /// The estimated error of a prediction made at distance `delta` (schedule units).
    fn error(&self, delta: Real) -> Real {
        match self.curvature.iter().copied().reduce(Real::max) {
            Some(c) => c * delta * delta,
            None => FIRST_ERROR * delta,
        }
    }

    /// Predict from `lo`, counting failures as `None`.
    fn predict_from(&mut self, lo: &RelaxedState, scale: Real) -> Option<Prediction> {
        self.predictions += 1;
        let p = predict(lo, scale, &self.response).ok().flatten();
        if p.is_none() {
            self.failed += 1;
        }
        p
    }

    /// The next probe from `lo` (and the bracket's upper end `hi`, once there is one).
    fn next_probe(
        &self,
        search: &Search,
        lo: &RelaxedState,
        hi: Option<&RelaxedState>,
        pred: Option<&Prediction>,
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
            let margin = SAFETY * self.error(delta);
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
        let mut made: Vec<Made> = Vec::new();
        let mut lo = last;
        let mut hi: Option<RelaxedState> = None;
        let mut pred: Option<Option<Prediction>> = None;
        let (mut predicted_run, mut in_bracket) = (0usize, 0usize);
        loop {
            if let Some(h) = &hi {
                if h.x <= lo.x * (1.0 + tol) {
                    break;
                }
            }
            let allowed = hi.is_none() || in_bracket < BRACKET_PREDICTIONS;
            if pred.is_none() && allowed {
                let p = self.predict_from(&lo, scale);
                if let Some(p) = p.filter(|p| !p.bounded) {
                    // the previous prediction of the same pair, from farther away
                    if let Some(m) = made
                        .last()
                        .filter(|m| !m.pred.bounded && m.pred.pair == p.pair)
                    {
                        let d = p.x - m.from;
                        if d > 0.0 {
                            self.observe((m.pred.x - p.x).abs() / (d * d));
                        }
                    }
                    made.push(Made {
                        from: lo.x,
                        pred: p,
                    });
                }
                pred = Some(p);
            }
            let current = if allowed { pred.flatten() } else { None };
            let (mut x, purpose) =
                self.next_probe(search, &lo, hi.as_ref(), current.as_ref(), predicted_run);
            let phase = match purpose {
                Purpose::Bisect => Phase::Bisect,
                Purpose::Step => Phase::Step,
                _ => Phase::Predict,
            };
            if hi.is_none() && x > sch.max_strain {
                if lo.x >= sch.max_strain {
                    return Ok(SearchEnd::Stop(super::StopReason::MaxStrain));
                }
                x = sch.max_strain;
            }
            match phase {
                Phase::Predict if hi.is_some() => in_bracket += 1,
                Phase::Predict => predicted_run += 1,
                Phase::Step => predicted_run = 0,
                _ => {}
            }
            let s = match search.probe(&lo, x, phase)? {
                Ok(s) => s,
                Err(reason) => return Ok(SearchEnd::Stop(reason)),
            };
            let k = ProbeCounts::index(purpose);
            self.counts.probes[k] += 1;
            if search.changed(&s) {
                self.counts.changed[k] += 1;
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
        if let Some(c) = change {
            for m in &made {
                let d = x_star - m.from;
                let pair = m.pred.pair;
                if d > 1e3 * tol * x_star && (c.made.contains(&pair) || c.broken.contains(&pair)) {
                    self.observe((m.pred.x - x_star).abs() / (d * d));
                }
            }
        }
        Ok(SearchEnd::Bracket { lo, hi })
    }
}
