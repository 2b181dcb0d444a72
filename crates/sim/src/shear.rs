//! Quasistatic simple shear and the search for contact changes.
//!
//! **Deformation.** Simple shear, by default at fixed area and aspect ratio
//! ([`Boundary::FixedArea`]): the box L1 = (Lxx, 0), L2 = (Lyx, Lyy) of the starting packing
//! becomes L2 = (Lyx + γ·Lyy, Lyy) at geometric strain γ (dimensionless). The reference
//! code's strain is Δα = (1 + δ₀)·γ with δ₀ = √(Lyy/Lxx) − 1 of the starting box; both are
//! reported. Under the other boundary conditions ([`ShearParams::boundary`], see
//! [`crate::boundary`]) the box is s·D(η)·S(γ)·h₀: γ is still the imposed simple shear, and
//! the area (s) and/or the aspect (η) relax with the particles at P = P₀ and/or τ = τ₀; every
//! state records P, τ, A and δ.
//!
//! **Relaxation.** Every strain is reached from an already relaxed state: the box is set on
//! that state's fractional coordinates (an affine displacement of the particles by the strain
//! increment) and the particles relax at fixed box with [`crate::newton`] to the design
//! guide's force criterion. Which relaxed state a strain starts from:
//! * stepping up: the previous step;
//! * a bisection probe: the highest relaxed strain below it that shows no change (the lower
//!   end of the bracket), so that every probe is approached from below, along the path the
//!   forward shear takes, and its network is judged on the state relaxed at that strain. The
//!   reference code does the same: before every probe it restores the last relaxed state
//!   below the change (after a probe that shows a change it goes back to the pre-step
//!   state);
//! * the next search: the first state with the previous change (the upper end of its
//!   bracket), at strains x_after·10^(k/16) — what the reference code does, so the step
//!   sequence matches its files.
//!
//! The starting packing itself is first relaxed at γ = 0 with the same criterion.
//!
//! **Contact changes.** The network is the set of contacts between non-rattlers
//! ([`jamkit_core::rattler_analysis`]; for a state the relaxer accepted as an unresolved
//! tipping point, with its loaded particles held: [`crate::newton::network`]). A search
//! compares every relaxed state with the network at its start and brackets the first strain
//! at which it differs:
//! 1. step x → x·f, starting at x₀ (the first search: x₀ = 1e-8, f = 10, i.e.
//!    x = 1e-9·10^ζ, ζ = 1, 2, …; later searches: from the post-change strain x_after of
//!    the previous change with f = 10^(1/16), x = x_after·10^(k/16), k = 1, 2, …);
//! 2. bisect in log x, x_mid = √(x_lo·x_hi), until x_hi/x_lo ≤ 1 + 1e-6.
//!
//! **Event-driven search** ([`SearchMode::Event`], module [`event`]). Instead of stepping, each
//! search probes around the strain at which the linear response of the current relaxed state
//! predicts the next change (the earliest of all pairs, within the prediction's completeness
//! bound), predicting again from every new unchanged state, and bisects whenever a probe
//! already shows a change. Every probe is still relaxed from the lower end of the bracket and
//! the bracket ends at the same x_hi/x_lo ≤ 1 + bracket_tol, so the changes, their classes and
//! their brackets are the stepping search's (differences in rare cases come from the stepping
//! search jumping over a change that comes and goes within one step, see the `event_compare`
//! example); it takes far fewer relaxations. Its steps are streamed with [`Phase::Predict`]
//! (bisection probes [`Phase::Bisect`], fallback steps [`Phase::Step`]). The G0 probe is the
//! same; the modulus after each change is the linear response's (the tangent of the post-change
//! state, from the response that predicts the next change, see [`ChangeEvent::modulus_after`])
//! instead of a probe's finite difference; the G2/λ fit uses the first search's unchanged states as in stepping,
//! which are fewer here (typically two or three besides the G0 probe).
//!
//! By default x is Δα, as in the reference code (its schedule is in its own strain variable);
//! [`StrainUnits::Gamma`] runs the same schedule in γ. The change is reported between the
//! states at x_lo (before) and x_hi (after). Its class ([`ChangeKind`]): *break* (contacts
//! lost — a particle losing its third contact turns rattler and takes its other contacts out
//! of the network: still one break), *make* (contacts gained), *make_rattler* (contacts gained
//! and a former rattler joins the network), *mixed* (both gained and lost). Successive
//! searches are each referenced to the network just after the previous change.
//!
//! **Moduli** (units k, per unit γ). G0 = (σxy(γ₀) − σxy(0))/γ₀ at the small strain
//! Δα₀ = 1e-7 — the reference's "G0_per_gamma" (if the network already differs there, at
//! Δα₀/10, Δα₀/100, … down to Δα₀·1e-5; NaN if it still does). After each change,
//! G = (σxy(γ_a(1 + ε)) − σxy(γ_a))/(γ_a·ε) with ε = 1e-4 from the post-change state γ_a,
//! reported only if the network does not change again within that step. Before the first
//! change, σxy(γ) − σxy(0) = G2·γ + λ·γ² is fitted by least squares to all relaxed states
//! without change, and Q = λ·γ*/G2 (γ* the last strain before the change; the paper's
//! Sec. V).
//!
//! **Rigidity.** At fixed box N' non-rattlers have 2N' − 2 degrees of freedom (translations
//! removed); a state of self-stress needs N_c ≥ 2N' − 1 contacts between them. Each free box
//! coordinate adds a degree of freedom, and a free area supplies the load that a fixed area
//! needs a self-stress for, so the threshold is 2N' − 1 at fixed pressure too and 2N' when
//! the aspect is free ([`Boundary::min_rigid_contacts`], derived in [`crate::boundary`]). A
//! change that leaves fewer contacts has lost rigidity: the search records the event (flagged
//! not rigid) and stops. A step whose relaxation ends without any contact (the packing unjammed) is
//! bracketed like any change: its network is empty.
//!
//! Results stream to a [`ShearObserver`] as they are produced, so that a killed run keeps what
//! it had written.

pub mod cage;
pub mod event;

use crate::boundary::{Boundary, BoxRelaxer};
use crate::fire::Outcome;
use crate::newton::{Newton, NewtonParams, Relaxation};
use crate::SimError;
use jamkit_core::{
    evaluate, Cell, NeighborList, Observables, Packing, Potential, RattlerAnalysis, Real,
    Termination,
};
pub use jamkit_core::{ChangeKind, Phase, SearchMode, StopReason, StrainUnits};

/// The contact-change search schedule (defaults: the reference code's).
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// Variable the numbers below are in.
    pub units: StrainUnits,
    /// First strain of the first search (1e-8).
    pub first_strain: Real,
    /// Step factor of the first search (10).
    pub first_factor: Real,
    /// Step factor of later searches, relative to the previous change's post-change strain
    /// (10^(1/16)).
    pub later_factor: Real,
    /// Bisection stops once x_hi/x_lo ≤ 1 + this (1e-6).
    pub bracket_tol: Real,
    /// No strain beyond this is tried (1.0).
    pub max_strain: Real,
    /// Strain of the G0 probe (1e-7: the reference's G0 at Δα = 1e-7).
    pub g0_strain: Real,
    /// Relative strain step ε of the stepping search's modulus probe after each change (1e-4;
    /// the event search takes no probe, see [`ChangeEvent::modulus_after`]).
    pub modulus_step: Real,
}

impl Default for Schedule {
    fn default() -> Self {
        Self {
            units: StrainUnits::DAlpha,
            first_strain: 1e-8,
            first_factor: 10.0,
            later_factor: (10.0 as Real).powf(1.0 / 16.0),
            bracket_tol: 1e-6,
            max_strain: 1.0,
            g0_strain: 1e-7,
            modulus_step: 1e-4,
        }
    }
}

impl Schedule {
    /// Check the schedule once.
    pub fn validate(&self) -> Result<(), SimError> {
        let positive = [
            ("first_strain", self.first_strain),
            ("bracket_tol", self.bracket_tol),
            ("max_strain", self.max_strain),
            ("g0_strain", self.g0_strain),
            ("modulus_step", self.modulus_step),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::InvalidParameter {
                    name,
                    value: v.to_string(),
                    why: "must be positive and finite",
                });
            }
        }
        for (name, v) in [
            ("first_factor", self.first_factor),
            ("later_factor", self.later_factor),
        ] {
            if !(v.is_finite() && v > 1.0) {
                return Err(SimError::InvalidParameter {
                    name,
                    value: v.to_string(),
                    why: "must be finite and greater than 1",
                });
            }
        }
        Ok(())
    }
}

/// Parameters of a shear run.
#[derive(Clone, Debug, PartialEq)]
pub struct ShearParams {
    /// Search schedule.
    pub schedule: Schedule,
    /// How each search approaches the next change (default: the schedule's stepping).
    pub search: SearchMode,
    /// Number of successive contact changes to find (the paper: up to 25).
    pub changes: usize,
    /// Relaxation settings.
    pub relax: NewtonParams,
    /// Verlet skin (R_s).
    pub skin: Real,
    /// The pair potential (harmonic, the paper's model, by default).
    pub potential: Potential,
    /// What the box does under shear (default: fixed area and aspect).
    pub boundary: Boundary,
}

impl Default for ShearParams {
    fn default() -> Self {
        Self {
            schedule: Schedule::default(),
            search: SearchMode::Step,
            changes: 3,
            relax: NewtonParams::default(),
            skin: 0.3,
            potential: Potential::Harmonic,
            boundary: Boundary::FixedArea,
        }
    }
}

/// Mechanical state of one relaxed strain step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSummary {
    /// Geometric strain γ.
    pub gamma: Real,
    /// Reference strain Δα = (1 + δ)·γ.
    pub dalpha: Real,
    /// Stress [σxx, σxy, σyy], tension-positive (k).
    pub stress: [Real; 3],
    /// Pressure P = −(σxx + σyy)/2 (k).
    pub pressure: Real,
    /// Deviatoric stress τ = (σxx − σyy)/2 (k).
    pub tau: Real,
    /// Box area A = Lxx·Lyy (R_s²).
    pub area: Real,
    /// Box aspect δ = √(Lyy/Lxx) − 1 (dimensionless).
    pub delta: Real,
    /// Elastic energy U (k·R_s²).
    pub energy: Real,
    /// N_c: contacts between non-rattlers.
    pub contacts: usize,
    /// Z = 2N_c/N'.
    pub z: Real,
    /// Number of rattlers.
    pub rattlers: usize,
}

/// Serialised flat, as in `jamkit shear --json`: gamma, dalpha, contacts, z, rattlers,
/// sigma_xx, sigma_xy, sigma_yy, pressure, tau, area, delta, energy.
impl serde::Serialize for StateSummary {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut m = s.serialize_struct("StateSummary", 13)?;
        m.serialize_field("gamma", &self.gamma)?;
        m.serialize_field("dalpha", &self.dalpha)?;
        m.serialize_field("contacts", &self.contacts)?;
        m.serialize_field("z", &self.z)?;
        m.serialize_field("rattlers", &self.rattlers)?;
        m.serialize_field("sigma_xx", &self.stress[0])?;
        m.serialize_field("sigma_xy", &self.stress[1])?;
        m.serialize_field("sigma_yy", &self.stress[2])?;
        m.serialize_field("pressure", &self.pressure)?;
        m.serialize_field("tau", &self.tau)?;
        m.serialize_field("area", &self.area)?;
        m.serialize_field("delta", &self.delta)?;
        m.serialize_field("energy", &self.energy)?;
        m.end()
    }
}

/// One relaxed strain step, as streamed to the observer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRecord {
    /// Index of the search (0-based; the number of changes found before it).
    pub search: usize,
    /// What the step was for.
    pub phase: Phase,
    /// The relaxed state.
    pub state: StateSummary,
    /// Contacts made relative to the reference network (the search's start, or for fixed
    /// stepping the previous step).
    pub made: usize,
    /// Contacts broken relative to the same reference.
    pub broken: usize,
    /// How the relaxation went.
    pub relaxation: Relaxation,
}

/// The difference between two networks.
#[derive(Clone, Debug, PartialEq)]
pub struct Classification {
    /// The class.
    pub kind: ChangeKind,
    /// Pairs in the new network only (sorted, i < j, 0-based input indices).
    pub made: Vec<(u32, u32)>,
    /// Pairs in the old network only.
    pub broken: Vec<(u32, u32)>,
    /// Particles that were rattlers and are now in the network.
    pub joined: Vec<u32>,
    /// Particles that were in the network and are now rattlers.
    pub became_rattlers: Vec<u32>,
}

/// Pairs of sorted `a` missing from sorted `b`.
fn missing(a: &[(u32, u32)], b: &[(u32, u32)]) -> Vec<(u32, u32)> {
    a.iter()
        .filter(|x| b.binary_search(x).is_err())
        .copied()
        .collect()
}

/// Classify the change from network `before` to `after`; `None` if they are equal.
pub fn classify(before: &RattlerAnalysis, after: &RattlerAnalysis) -> Option<Classification> {
    if before.network == after.network {
        return None;
    }
    let made = missing(&after.network, &before.network);
    let broken = missing(&before.network, &after.network);
    let flips = |from: bool| -> Vec<u32> {
        (0..before.rattler.len())
            .filter(|&i| before.rattler[i] == from && after.rattler[i] != from)
            .map(|i| i as u32)
            .collect()
    };
    let joined = flips(true);
    let kind = match (made.is_empty(), broken.is_empty()) {
        (false, false) => ChangeKind::Mixed,
        (true, _) => ChangeKind::Break,
        (false, true) if joined.is_empty() => ChangeKind::Make,
        (false, true) => ChangeKind::MakeRattler,
    };
    Some(Classification {
        kind,
        made,
        broken,
        joined,
        became_rattlers: flips(false),
    })
}

/// One contact change found by the search.
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeEvent {
    /// 1 for the first change, 2 for the second, …
    pub index: usize,
    /// Class and pairs.
    pub change: Classification,
    /// The last relaxed state without the change.
    pub before: StateSummary,
    /// The first relaxed state with it.
    pub after: StateSummary,
    /// Shear modulus dσxy/dγ just after the change (k). The stepping search measures it as
    /// the finite-difference slope over its modulus probe at x·(1 + `modulus_step`), `None` if
    /// the probe saw another change or did not converge; the event search, which takes no
    /// probe, gives the linear response's tangent modulus of the post-change state under the
    /// boundary ([`crate::response::Response::shear_modulus`] per unit γ), `None` if that
    /// state is not rigid to the response.
    pub modulus_after: Option<Real>,
    /// Whether the post-change network is still rigid (see the module docs).
    pub rigid: bool,
    /// The strain of the post-change state in the schedule's units, exactly (x_hi of the
    /// bracket: where the next search starts; `after.gamma` is it divided by the scale).
    pub x_after: Real,
    /// Free-box relaxations of the run that took the robust (FIRE) path, up to and including
    /// the search of this change (0 at fixed area).
    pub robust_relaxations: usize,
}

/// Serialised as one change of `jamkit shear --json`: index, kind, strain_before/after (γ),
/// dalpha_before/after, made and broken ([i, j] pairs), joined, became_rattlers,
/// modulus_after (null if none), rigid, before and after (each a [`StateSummary`]). The
/// resume data (`x_after`, `robust_relaxations`) are not part of it.
impl serde::Serialize for ChangeEvent {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut m = s.serialize_struct("ChangeEvent", 14)?;
        m.serialize_field("index", &self.index)?;
        m.serialize_field("kind", &self.change.kind)?;
        m.serialize_field("strain_before", &self.before.gamma)?;
        m.serialize_field("strain_after", &self.after.gamma)?;
        m.serialize_field("dalpha_before", &self.before.dalpha)?;
        m.serialize_field("dalpha_after", &self.after.dalpha)?;
        m.serialize_field("made", &self.change.made)?;
        m.serialize_field("broken", &self.change.broken)?;
        m.serialize_field("joined", &self.change.joined)?;
        m.serialize_field("became_rattlers", &self.change.became_rattlers)?;
        m.serialize_field("modulus_after", &self.modulus_after)?;
        m.serialize_field("rigid", &self.rigid)?;
        m.serialize_field("before", &self.before)?;
        m.serialize_field("after", &self.after)?;
        m.end()
    }
}

/// Least-squares fit σxy − σxy(0) = G2·γ + λ·γ² before the first change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadraticFit {
    /// Linear coefficient G2 (k).
    pub g2: Real,
    /// Quadratic coefficient λ (k).
    pub lambda: Real,
    /// Q = λ·γ*/G2.
    pub q: Real,
    /// Number of states fitted.
    pub points: usize,
}

/// Receives results as they are produced (writers, loggers). Errors abort the run.
pub trait ShearObserver {
    /// A relaxed strain step.
    fn step(&mut self, step: &StepRecord) -> Result<(), SimError>;
    /// A contact change, with the relaxed packing just after it.
    fn event(&mut self, event: &ChangeEvent, after: &Packing) -> Result<(), SimError>;
}

/// An observer that keeps nothing.
pub struct NoObserver;

impl ShearObserver for NoObserver {
    fn step(&mut self, _: &StepRecord) -> Result<(), SimError> {
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        Ok(())
    }
}

/// Result of [`find_changes`].
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeRun {
    /// The starting packing relaxed at γ = 0.
    pub start: StateSummary,
    /// G0 = (σxy(γ₀) − σxy(0))/γ₀ (k); NaN if every probe saw a change or one did not
    /// converge.
    pub g0: Real,
    /// The quadratic fit before the first change, if there were at least two points.
    pub fit: Option<QuadraticFit>,
    /// The changes, in order.
    pub events: Vec<ChangeEvent>,
    /// Why the run ended.
    pub stop: StopReason,
    /// With [`StopReason::NotConverged`]: how the relaxation that did not converge ended.
    pub failed: Option<Termination>,
    /// Number of relaxations.
    pub relaxations: usize,
    /// Of those, the free-box relaxations whose fast (nested Newton) path failed and that took
    /// the robust path, FIRE over particles and the free box directions
    /// ([`crate::boundary`]); 0 at fixed area.
    pub robust_relaxations: usize,
    /// Number of linear-response predictions of the next change (the event search; 0 for
    /// stepping).
    pub predictions: usize,
    /// The event search's relaxations by purpose (all zero for stepping).
    pub event_probes: event::ProbeCounts,
}

/// A relaxed state on the shear path.
#[derive(Clone, Debug)]
pub struct RelaxedState {
    /// Strain in the schedule's units.
    pub x: Real,
    /// The relaxed packing (box sheared by γ = x/scale).
    pub packing: Packing,
    /// Its contact network.
    pub analysis: RattlerAnalysis,
    /// Its mechanical state.
    pub summary: StateSummary,
    /// How the relaxation went.
    pub relaxation: Relaxation,
}

/// The shear path of one packing: its unstrained box, the relaxer and its buffers.
pub struct ShearPath<'a> {
    cell0: Cell,
    /// x = scale·γ.
    scale: Real,
    one_plus_delta: Real,
    nl: NeighborList,
    newton: Newton,
    params: &'a ShearParams,
    /// The fixed-box relaxer's settings: `params.relax`, without accepting an unresolved
    /// tipping point under a free box (whose robust path resolves it, see
    /// [`NewtonParams::accept_tipping`]).
    relax: NewtonParams,
    relaxations: usize,
    /// The free-box relaxer (`None` at fixed area); its τ₀ is set by the first relaxation.
    free_box: Option<BoxRelaxer>,
    tau0: Option<Real>,
}

impl<'a> ShearPath<'a> {
    /// The path of `p`: strain is measured from `p`'s box.
    pub fn new(p: &Packing, params: &'a ShearParams) -> Self {
        let one_plus_delta = 1.0 + p.cell.delta();
        Self {
            cell0: p.cell,
            scale: match params.schedule.units {
                StrainUnits::Gamma => 1.0,
                StrainUnits::DAlpha => one_plus_delta,
            },
            one_plus_delta,
            nl: NeighborList::new(params.skin),
            newton: Newton::new(),
            params,
            relax: NewtonParams {
                accept_tipping: params.relax.accept_tipping
                    && params.boundary == Boundary::FixedArea,
                ..params.relax.clone()
            },
            relaxations: 0,
            free_box: (params.boundary != Boundary::FixedArea)
                .then(|| BoxRelaxer::new(params.boundary, p.p0, 0.0)),
            tau0: None,
        }
    }

    /// The deviatoric stress τ₀ (k) held under a free aspect: that of the first relaxed state
    /// of the path (`None` before it).
    pub fn tau0(&self) -> Option<Real> {
        self.tau0
    }

    /// Outer (box) iterations of the free-box relaxations so far (0 at fixed area).
    pub fn box_iterations(&self) -> usize {
        self.free_box.as_ref().map_or(0, |b| b.iterations)
    }

    /// Free-box relaxations that took the robust (FIRE) path so far (0 at fixed area).
    pub fn robust_relaxations(&self) -> usize {
        self.free_box.as_ref().map_or(0, |b| b.robust_relaxations)
    }

    /// Number of relaxations so far.
    pub fn relaxations(&self) -> usize {
        self.relaxations
    }

    /// Relax at strain `x` (schedule units), starting from `base` (a packing on this path)
    /// displaced affinely: its fractional coordinates in the box sheared by γ = x/scale (at
    /// fixed area; under a free box, at `base`'s own area and aspect, which then relax — see
    /// [`crate::boundary`]). The first call sets τ₀ from its state relaxed at fixed box.
    pub fn relax_at(&mut self, base: &Packing, x: Real) -> Result<RelaxedState, SimError> {
        let gamma = x / self.scale;
        let (mut p, mut relaxation) = self.affine_relaxed(base, gamma)?;
        if self.tau0.is_none() {
            self.tau0 = Some(self.tau_of(&p));
        }
        let pot = self.params.potential;
        if let Some(fb) = self.free_box.as_mut() {
            fb.tau0 = self.tau0.expect("set above");
            // the fixed-box relaxation is only the free-box relaxer's start: whether or not
            // it converged, the relaxer takes over (its robust path finishes a start that
            // the fixed-box Newton could not)
            let first = relaxation;
            relaxation = fb.relax(
                &mut p,
                &self.cell0,
                gamma,
                &mut self.newton,
                &mut self.nl,
                &pot,
                &self.relax,
            )?;
            relaxation.outcome.iterations += first.outcome.iterations;
            relaxation.outcome.evaluations += first.outcome.evaluations;
            relaxation.cg_iterations += first.cg_iterations;
            relaxation.fire_fallback |= first.fire_fallback;
            relaxation.nudges += first.nudges;
        }
        self.relaxations += 1;
        Ok(self.state(p, x, relaxation))
    }

    /// `base` displaced affinely into the box at strain γ (at `base`'s own area and aspect
    /// under a free box) and relaxed there at fixed box.
    fn affine_relaxed(
        &mut self,
        base: &Packing,
        gamma: Real,
    ) -> Result<(Packing, Relaxation), SimError> {
        let mut p = base.clone();
        let q = crate::boundary::box_coords(&self.cell0, &base.cell);
        p.set_cell_affine(crate::boundary::boundary_cell(&self.cell0, gamma, q)?);
        let pot = self.params.potential;
        let relaxation = self.newton.relax(&mut p, &mut self.nl, &pot, &self.relax)?;
        Ok((p, relaxation))
    }

    /// The deviatoric stress τ (k) of `p` (the neighbour list must be valid for it).
    fn tau_of(&self, p: &Packing) -> Real {
        let pot = self.params.potential;
        Observables::from_evaluation(p, &evaluate(p, &self.nl, &pot)).tau
    }

    /// The relaxed state `p` at strain `x` (schedule units): its network and mechanical state
    /// (the neighbour list must be valid for `p`).
    fn state(&self, p: Packing, x: Real, relaxation: Relaxation) -> RelaxedState {
        let gamma = x / self.scale;
        let pot = self.params.potential;
        let e = evaluate(&p, &self.nl, &pot);
        let analysis = crate::newton::network(
            &p,
            &self.nl,
            &pot,
            &e,
            &self.params.relax,
            relaxation.tipping,
        );
        let obs = Observables::from_evaluation(&p, &e);
        let summary = StateSummary {
            gamma,
            dalpha: gamma * self.one_plus_delta,
            stress: obs.stress,
            pressure: obs.pressure,
            tau: obs.tau,
            area: p.cell.area(),
            delta: p.cell.delta(),
            energy: obs.energy,
            contacts: analysis.contacts,
            z: analysis.z(),
            rattlers: analysis.n_rattlers,
        };
        RelaxedState {
            x,
            packing: p,
            analysis,
            summary,
            relaxation,
        }
    }

    /// A stored relaxed state `p` at strain `x` taken up as it is (not relaxed again, not
    /// counted): it was a converged relaxation when it was written, and its outcome says so
    /// with zero iterations.
    fn loaded_state(&mut self, p: Packing, x: Real) -> Result<RelaxedState, SimError> {
        self.nl.update(&p)?;
        let relaxation = Relaxation {
            outcome: Outcome {
                reason: Termination::Converged,
                iterations: 0,
                evaluations: 0,
                neighbor_builds: 0,
                residuals: Default::default(),
                tolerance: self.params.relax.force_tol,
                floor: 0.0,
            },
            cg_iterations: 0,
            fire_fallback: false,
            nudges: 0,
            tipping: false,
        };
        Ok(self.state(p, x, relaxation))
    }

    /// Store the path's relaxation counts in `run`.
    fn count_into(&self, run: &mut ChangeRun) {
        run.relaxations = self.relaxations;
        run.robust_relaxations = self.robust_relaxations();
    }
}

fn record(
    obs: &mut dyn ShearObserver,
    search: usize,
    phase: Phase,
    s: &RelaxedState,
    reference: &RattlerAnalysis,
) -> Result<(), SimError> {
    obs.step(&StepRecord {
        search,
        phase,
        state: s.summary,
        made: missing(&s.analysis.network, &reference.network).len(),
        broken: missing(&reference.network, &s.analysis.network).len(),
        relaxation: s.relaxation,
    })
}

/// How one search ended. (One value per search, moved straight into the caller: the size
/// of the bracket's two states is not worth a box.)
#[allow(clippy::large_enum_variant)]
enum SearchEnd {
    /// The change is bracketed: `lo` has the reference network, `hi` (relaxed from `lo`, at
    /// x_hi ≤ x_lo·(1 + bracket_tol)) does not.
    Bracket {
        /// The last relaxed state without the change.
        lo: RelaxedState,
        /// The first relaxed state with it.
        hi: RelaxedState,
    },
    /// The run stops here.
    Stop(Stop),
}

/// The strain–stress points of the first search's unchanged states (for the G2/λ fit).
struct FitPoints {
    points: Vec<(Real, Real)>,
    /// σxy of the start (k).
    sxy0: Real,
}

/// One search in progress: the path, where results go, and the network it is referenced to.
struct Search<'s, 'p> {
    path: &'s mut ShearPath<'p>,
    schedule: &'s Schedule,
    observer: &'s mut dyn ShearObserver,
    /// Index of the search (0-based).
    k: usize,
    /// The network at the search's start.
    reference: &'s RattlerAnalysis,
    fit: &'s mut FitPoints,
}

impl Search<'_, '_> {
    /// Relax at `x` from `base`, record the step; `Err(reason)` if the state is unusable.
    fn probe(
        &mut self,
        base: &RelaxedState,
        x: Real,
        phase: Phase,
    ) -> Result<Result<RelaxedState, Stop>, SimError> {
        self.probe_from(base, None, x, phase)
    }

    /// [`Self::probe`], the relaxation starting from `start` (`base` moved along its linear
    /// response, see [`event::Sample::start_for`]) instead of `base` itself; if that
    /// relaxation is not usable, the probe is relaxed again from `base` (both are counted).
    fn probe_from(
        &mut self,
        base: &RelaxedState,
        start: Option<&Packing>,
        x: Real,
        phase: Phase,
    ) -> Result<Result<RelaxedState, Stop>, SimError> {
        let mut s = self.path.relax_at(start.unwrap_or(&base.packing), x)?;
        if start.is_some() && !usable(&s.relaxation) {
            // the start moved along the tangent did not relax: from `base`'s own positions
            s = self.path.relax_at(&base.packing, x)?;
        }
        record(self.observer, self.k, phase, &s, self.reference)?;
        if !usable(&s.relaxation) {
            return Ok(Err(not_converged(&s.relaxation)));
        }
        Ok(Ok(s))
    }

    /// Whether `s`'s network differs from the reference.
    fn changed(&self, s: &RelaxedState) -> bool {
        s.analysis.network != self.reference.network
    }

    /// Keep an unchanged state of the first search as a fit point.
    fn fit_point(&mut self, s: &RelaxedState) {
        if self.k == 0 {
            let ds = s.summary.stress[1] - self.fit.sxy0;
            self.fit.points.push((s.summary.gamma, ds));
        }
    }

    /// The stepping search from `last` (the start, or the state just after the previous
    /// change): step x → x·f until the network differs, then bisect. A bracket whose upper
    /// end the path from its lower end does not reproduce is dropped and the steps go on from
    /// there ([`Search::bisect`]).
    fn step(&mut self, last: RelaxedState) -> Result<SearchEnd, SimError> {
        let sch = self.schedule;
        let (mut x, factor) = if self.k == 0 {
            (sch.first_strain, sch.first_factor)
        } else {
            (last.x * sch.later_factor, sch.later_factor)
        };
        let mut lo = last;
        loop {
            let hi = loop {
                if x > sch.max_strain {
                    return Ok(SearchEnd::Stop(StopReason::MaxStrain.into()));
                }
                let s = match self.probe(&lo, x, Phase::Step)? {
                    Ok(s) => s,
                    Err(reason) => return Ok(SearchEnd::Stop(reason)),
                };
                if self.changed(&s) {
                    break s;
                }
                self.fit_point(&s);
                lo = s;
                x *= factor;
            };
            match self.bisect(lo, hi)? {
                Ok(end) => return Ok(end),
                Err(unchanged) => {
                    lo = unchanged;
                    x = lo.x * factor;
                }
            }
        }
    }

    /// Bisect the bracket (`lo` unchanged, `hi` changed: the state of a schedule step from
    /// `lo`) in log strain (arithmetically while the lower end is γ = 0) until
    /// x_hi/x_lo ≤ 1 + bracket_tol.
    ///
    /// When no bisection probe showed the change, so that the lower end has crept up to within
    /// the tolerance of the step's own state (relaxed from the far state before the step), the
    /// step's strain is probed again from the lower end (as the event search closes its
    /// brackets). If the path from there does not show the change (the step's long jump landed
    /// on another branch), `Err` returns that unchanged state, from which the steps go on.
    /// Every other bracket closes as the reference code's does (the upper end relaxed from a
    /// bisection probe's lower end), so the strain schedule stays the reference code's.
    fn bisect(
        &mut self,
        mut lo: RelaxedState,
        mut hi: RelaxedState,
    ) -> Result<Result<SearchEnd, RelaxedState>, SimError> {
        let tol = self.schedule.bracket_tol;
        // the strain of the state the step's upper end was relaxed from, until a bisection
        // probe replaces that end
        let mut step_base = Some(lo.x);
        loop {
            let close = hi.x <= lo.x * (1.0 + tol);
            if close && step_base.is_none_or(|b| b == lo.x) {
                return Ok(Ok(SearchEnd::Bracket { lo, hi }));
            }
            let x = if close { hi.x } else { midpoint(lo.x, hi.x) };
            let s = match self.probe(&lo, x, Phase::Bisect)? {
                Ok(s) => s,
                Err(reason) => return Ok(Ok(SearchEnd::Stop(reason))),
            };
            if self.changed(&s) {
                step_base = None;
                hi = s;
            } else {
                self.fit_point(&s);
                lo = s;
                if close {
                    return Ok(Err(lo));
                }
            }
        }
    }
}

/// The bisection point of a bracket: √(lo·hi), or hi/2 while lo = 0.
fn midpoint(lo: Real, hi: Real) -> Real {
    if lo > 0.0 {
        (lo * hi).sqrt()
    } else {
        0.5 * hi
    }
}

/// How often the G0 probe strain is divided by 10 when the network changes below it.
const G0_RETRIES: usize = 6;

/// Whether a relaxed state can be used by the search: converged, or free of contacts (an
/// exact, trivial minimum at fixed box: the packing unjammed, and its empty network is a
/// change like any other).
fn usable(r: &Relaxation) -> bool {
    r.outcome.converged() || r.outcome.reason == Termination::NoContacts
}

/// The stop reason for a relaxation that did not converge: an overlap-free state at fixed box
/// (no contacts left) means the packing unjammed.
fn not_converged(r: &Relaxation) -> Stop {
    match r.outcome.reason {
        Termination::NoContacts => StopReason::LostRigidity.into(),
        Termination::Unbounded => StopReason::NoNearbyMinimum.into(),
        reason => Stop {
            reason: StopReason::NotConverged,
            failed: Some(reason),
        },
    }
}

/// Why a search stopped: the reason, and with [`StopReason::NotConverged`] the termination of
/// the relaxation that did not converge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Stop {
    reason: StopReason,
    failed: Option<Termination>,
}

impl From<Stop> for (StopReason, Option<Termination>) {
    fn from(s: Stop) -> Self {
        (s.reason, s.failed)
    }
}

impl From<StopReason> for Stop {
    fn from(reason: StopReason) -> Self {
        Stop {
            reason,
            failed: None,
        }
    }
}

/// Whether a network with N' non-rattlers and N_c contacts can hold a state of self-stress at
/// fixed box: N' > 0 and N_c ≥ 2N' − 1 (the fixed-area case of [`is_rigid_under`]).
pub fn is_rigid(a: &RattlerAnalysis) -> bool {
    is_rigid_under(a, Boundary::FixedArea)
}

/// Whether a network is rigid under `boundary`: N' > 0 and N_c ≥
/// [`Boundary::min_rigid_contacts`]`(N')` (2N' − 1, or 2N' with a free aspect; derivation in
/// [`crate::boundary`]).
pub fn is_rigid_under(a: &RattlerAnalysis, boundary: Boundary) -> bool {
    let n = a.n_nonrattlers();
    n > 0 && a.contacts >= boundary.min_rigid_contacts(n)
}

/// The least-squares fit σxy − σxy(0) = G2·γ + λ·γ² to `points` (γ, σxy − σxy(0)) (k), with
/// Q = λ·γ*/G2 at `gamma_star`; `None` with fewer than two points or a singular system. The
/// search fits the G0 point and every unchanged probe of the first search, in their order.
pub fn fit_quadratic(points: &[(Real, Real)], gamma_star: Real) -> Option<QuadraticFit> {
    if points.len() < 2 || gamma_star.is_nan() || gamma_star <= 0.0 {
        return None;
    }
    // scaled variable t = γ/γ* keeps the normal equations well conditioned
    let (mut s2, mut s3, mut s4, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(g, s) in points {
        let t = g / gamma_star;
        s2 += t * t;
        s3 += t * t * t;
        s4 += t * t * t * t;
        b1 += t * s;
        b2 += t * t * s;
    }
    let det = s2 * s4 - s3 * s3;
    if det.is_nan() || det.abs() <= 1e-300 {
        return None;
    }
    let a = (b1 * s4 - b2 * s3) / det; // = G2·γ*
    let b = (s2 * b2 - s3 * b1) / det; // = λ·γ*²
    let g2 = a / gamma_star;
    let lambda = b / (gamma_star * gamma_star);
    Some(QuadraticFit {
        g2,
        lambda,
        q: lambda * gamma_star / g2,
        points: points.len(),
    })
}

/// Refuse an invalid schedule, relaxation setting or packing.
fn check_inputs(packing: &Packing, params: &ShearParams) -> Result<(), SimError> {
    params.schedule.validate()?;
    params.relax.validate()?;
    packing.validate()?;
    check_boundary(packing, params.boundary)
}

/// Refuse a free box for a packing without a target pressure: the free directions are held
/// at P0 and τ0 and their residuals are measured relative to P0, so with P0 = 0 (a packing
/// made at fixed box) the box would never move and the fixed-area result would be reported
/// as the free box's.
fn check_boundary(packing: &Packing, boundary: Boundary) -> Result<(), SimError> {
    if boundary != Boundary::FixedArea && packing.p0 <= 0.0 {
        return Err(SimError::InvalidParameter {
            name: "boundary",
            value: format!("{boundary} with P0 = {}", packing.p0),
            why: "a free box needs the packing's target pressure P0 > 0 (its stresses are held and measured relative to P0); shear a packing made at fixed box (P0 = 0) at fixed area",
        });
    }
    Ok(())
}

/// Search `params.changes` successive contact changes of `packing` under simple shear (see
/// the module docs), streaming steps and events to `observer`.
pub fn find_changes(
    packing: &Packing,
    params: &ShearParams,
    observer: &mut dyn ShearObserver,
) -> Result<ChangeRun, SimError> {
    check_inputs(packing, params)?;
    let sch = &params.schedule;
    let mut path = ShearPath::new(packing, params);
    let start = path.relax_at(packing, 0.0)?;
    let mut run = ChangeRun {
        start: start.summary,
        g0: Real::NAN,
        fit: None,
        events: Vec::new(),
        stop: StopReason::Completed,
        failed: None,
        relaxations: 0,
        robust_relaxations: 0,
        predictions: 0,
        event_probes: event::ProbeCounts::default(),
    };
    record(observer, 0, Phase::Start, &start, &start.analysis)?;
    if !start.relaxation.outcome.converged() {
        (run.stop, run.failed) = not_converged(&start.relaxation).into();
        path.count_into(&mut run);
        return Ok(run);
    }
    if !is_rigid_under(&start.analysis, params.boundary) {
        run.stop = StopReason::LostRigidity;
        path.count_into(&mut run);
        return Ok(run);
    }
    // G0 probe; if the network already changes there (γ* below the probe strain, as at very
    // low pressure), retry at strains ten times smaller
    let mut fit_points: Vec<(Real, Real)> = Vec::new();
    let mut g0_x = sch.g0_strain;
    for _ in 0..G0_RETRIES {
        let g0 = path.relax_at(&start.packing, g0_x)?;
        record(observer, 0, Phase::G0, &g0, &start.analysis)?;
        if !g0.relaxation.outcome.converged() {
            break;
        }
        if g0.analysis.network == start.analysis.network {
            let ds = g0.summary.stress[1] - start.summary.stress[1];
            run.g0 = ds / g0.summary.gamma;
            fit_points.push((g0.summary.gamma, ds));
            break;
        }
        g0_x /= 10.0;
    }
    let fit = FitPoints {
        points: fit_points,
        sxy0: run.start.stress[1],
    };
    search_from(&mut path, params, observer, run, fit, start)
}

/// A search run stored up to and including one of its changes, for [`continue_changes`].
#[derive(Clone, Debug)]
pub struct Resume {
    /// The run so far: its start, G0, fit, events (at least one; the last is the change to
    /// continue after), `relaxations` and `robust_relaxations` up to and including the last
    /// event's modulus probe (stepping search). `stop` is ignored; `predictions` and `event_probes` are added
    /// to.
    pub run: ChangeRun,
    /// The relaxed packing just after the last change of `run.events` (the upper end of its
    /// bracket, as handed to [`ShearObserver::event`]).
    pub after: Packing,
}

/// Continue a contact-change search of `packing` after the last change of `resume` (a run of
/// [`find_changes`] with the same `params`, stopped after that change): the remaining
/// searches start from `resume.after` at the event's exact strain
/// ([`ChangeEvent::x_after`]), as in an uninterrupted run, and only their steps and events
/// are streamed to `observer`. The returned run holds the stored events and the new ones.
///
/// At fixed area with the stepping search the continuation is bit-identical to an
/// uninterrupted run. State that an uninterrupted run carries from search to search and a
/// stored run does not keep — the event search's curvature history, the free-box relaxer's
/// box Jacobian — starts afresh, so there the later relaxations agree only to their tolerance
/// and the event search may place its probes differently (the same changes, brackets within
/// the schedule's `bracket_tol`). Under a free box τ₀ is recomputed from `packing` (one
/// fixed-box relaxation, not counted).
pub fn continue_changes(
    packing: &Packing,
    resume: Resume,
    params: &ShearParams,
    observer: &mut dyn ShearObserver,
) -> Result<ChangeRun, SimError> {
    check_inputs(packing, params)?;
    resume.after.validate()?;
    let Some((x, rigid)) = resume.run.events.last().map(|e| (e.x_after, e.rigid)) else {
        return Err(SimError::InvalidParameter {
            name: "resume",
            value: "0 events".into(),
            why: "a search continues after a stored change",
        });
    };
    if resume.after.n() != packing.n() {
        return Err(SimError::InvalidParameter {
            name: "resume.after",
            value: format!("{} particles", resume.after.n()),
            why: "must have the particles of the sheared packing",
        });
    }
    let mut run = resume.run;
    let mut path = ShearPath::new(packing, params);
    if !rigid {
        run.stop = StopReason::LostRigidity;
        return Ok(run);
    }
    if path.free_box.is_some() {
        let (p, _) = path.affine_relaxed(packing, 0.0)?;
        path.tau0 = Some(path.tau_of(&p));
    }
    path.relaxations = run.relaxations;
    if let Some(fb) = path.free_box.as_mut() {
        fb.robust_relaxations = run.robust_relaxations;
    }
    let last = path.loaded_state(resume.after, x)?;
    run.stop = StopReason::Completed;
    let fit = FitPoints {
        points: Vec::new(),
        sxy0: run.start.stress[1],
    };
    search_from(&mut path, params, observer, run, fit, last)
}

/// The searches of a run from `last` (the relaxed start, or the state just after the last of
/// `run.events`) until `params.changes` changes are found or the run stops.
fn search_from(
    path: &mut ShearPath,
    params: &ShearParams,
    observer: &mut dyn ShearObserver,
    mut run: ChangeRun,
    mut fit: FitPoints,
    mut last: RelaxedState,
) -> Result<ChangeRun, SimError> {
    let sch = &params.schedule;
    let mut reference = last.analysis.clone();
    let mut event_search = match params.search {
        SearchMode::Step => None,
        SearchMode::Event => Some(event::EventSearch::new(params)),
    };
    for k in run.events.len()..params.changes {
        let mut search = Search {
            path: &mut *path,
            schedule: sch,
            observer: &mut *observer,
            k,
            reference: &reference,
            fit: &mut fit,
        };
        let end = match event_search.as_mut() {
            None => search.step(last)?,
            Some(ev) => ev.search(&mut search, last)?,
        };
        let (lo, hi) = match end {
            SearchEnd::Bracket { lo, hi } => (lo, hi),
            SearchEnd::Stop(reason) => {
                (run.stop, run.failed) = reason.into();
                break;
            }
        };
        let change = classify(&reference, &hi.analysis)
            .expect("the upper end of the bracket differs from the reference network");
        if k == 0 {
            run.fit = fit_quadratic(&fit.points, lo.summary.gamma);
        }
        // 3. modulus just after the change: the stepping search's finite-difference probe,
        // or the event search's linear response of `hi` (which it predicts the next change
        // with, so no relaxation)
        let modulus_after = match event_search.as_mut() {
            Some(ev) => ev.modulus_after(&hi, path),
            None => {
                let probe_x = hi.x * (1.0 + sch.modulus_step);
                let probe = path.relax_at(&hi.packing, probe_x)?;
                record(observer, k, Phase::Modulus, &probe, &reference)?;
                (probe.relaxation.outcome.converged()
                    && probe.analysis.network == hi.analysis.network)
                    .then(|| {
                        (probe.summary.stress[1] - hi.summary.stress[1])
                            / (probe.summary.gamma - hi.summary.gamma)
                    })
            }
        };
        let rigid = is_rigid_under(&hi.analysis, params.boundary);
        let event = ChangeEvent {
            index: k + 1,
            change,
            before: lo.summary,
            after: hi.summary,
            modulus_after,
            rigid,
            x_after: hi.x,
            robust_relaxations: path.robust_relaxations(),
        };
        observer.event(&event, &hi.packing)?;
        run.events.push(event);
        if !rigid {
            run.stop = StopReason::LostRigidity;
            break;
        }
        reference = hi.analysis.clone();
        last = hi;
    }
    path.count_into(&mut run);
    if let Some(e) = event_search {
        run.predictions += e.predictions;
        run.event_probes.add(&e.counts);
    }
    Ok(run)
}

/// Result of [`shear_steps`].
#[derive(Clone, Debug, PartialEq)]
pub struct StepRun {
    /// The relaxed states, the start (γ = 0) first.
    pub states: Vec<StateSummary>,
    /// Why the run ended.
    pub stop: StopReason,
    /// With [`StopReason::NotConverged`]: how the relaxation that did not converge ended.
    pub failed: Option<Termination>,
}

/// Fixed-strain stepping for stress–strain curves: relax at x_m = x_max·m/M, m = 0 … M (x in
/// `params.schedule.units`), each step from the previous one. Each record's made/broken counts
/// are relative to the previous step.
pub fn shear_steps(
    packing: &Packing,
    to_strain: Real,
    steps: usize,
    params: &ShearParams,
    observer: &mut dyn ShearObserver,
) -> Result<StepRun, SimError> {
    params.relax.validate()?;
    packing.validate()?;
    check_boundary(packing, params.boundary)?;
    if !to_strain.is_finite() || steps == 0 {
        return Err(SimError::InvalidParameter {
            name: "to_strain/steps",
            value: format!("{to_strain}/{steps}"),
            why: "need a finite strain and at least one step",
        });
    }
    let mut path = ShearPath::new(packing, params);
    let mut prev = path.relax_at(packing, 0.0)?;
    record(observer, 0, Phase::Start, &prev, &prev.analysis)?;
    let mut run = StepRun {
        states: vec![prev.summary],
        stop: StopReason::Completed,
        failed: None,
    };
    for m in 0..=steps {
        if !prev.relaxation.outcome.converged() {
            (run.stop, run.failed) = not_converged(&prev.relaxation).into();
            break;
        }
        if m == steps {
            break;
        }
        let x = to_strain * (m + 1) as Real / steps as Real;
        let s = path.relax_at(&prev.packing, x)?;
        record(observer, 0, Phase::Fixed, &s, &prev.analysis)?;
        run.states.push(s.summary);
        prev = s;
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamkit_core::rattler_analysis;

    #[test]
    fn serialised_names_are_the_table_names() {
        let json = |v: &dyn erased::Name| v.json();
        for k in [
            ChangeKind::Break,
            ChangeKind::Make,
            ChangeKind::MakeRattler,
            ChangeKind::Mixed,
        ] {
            assert_eq!(json(&k), format!("\"{}\"", k.as_str()));
            let back: ChangeKind = serde_json::from_str(&json(&k)).unwrap();
            assert_eq!(back, k);
        }
        for ph in [
            Phase::Start,
            Phase::G0,
            Phase::Step,
            Phase::Bisect,
            Phase::Modulus,
            Phase::Fixed,
        ] {
            assert_eq!(json(&ph), format!("\"{}\"", ph.as_str()));
        }
        for t in [
            Termination::Converged,
            Termination::MaxIterations,
            Termination::NoContacts,
            Termination::NonFinite,
            Termination::Stopped,
        ] {
            assert_eq!(json(&t), format!("\"{}\"", t.as_str()));
            let back: Termination = serde_json::from_str(&json(&t)).unwrap();
            assert_eq!(back, t);
        }
        for st in [
            StopReason::Completed,
            StopReason::MaxStrain,
            StopReason::LostRigidity,
            StopReason::NotConverged,
        ] {
            assert_eq!(json(&st), format!("\"{}\"", st.as_str()));
        }
    }

    /// JSON of any of the enums above.
    mod erased {
        pub trait Name {
            fn json(&self) -> String;
        }
        impl<T: serde::Serialize> Name for T {
            fn json(&self) -> String {
                serde_json::to_string(self).unwrap()
            }
        }
    }
    use crate::create::{create, CreateParams};
    use jamkit_core::Contact;

    fn contact(i: u32, j: u32, r: [Real; 2]) -> Contact {
        Contact {
            i,
            j,
            r,
            overlap: 0.01,
            shift: [0.0; 2],
        }
    }

    /// Particles 1..=6 form a clique (5 contacts each: never rattlers); particle 0 touches
    /// 1, 2, 3 from directions 90°, 210°, 330° (centre inside their triangle: not a rattler);
    /// particle 7 touches 4 and 5 only (a rattler).
    fn hand_made() -> Vec<Contact> {
        let dir = |a: Real| [2.0 * a.to_radians().cos(), 2.0 * a.to_radians().sin()];
        let mut cs: Vec<Contact> = [90.0, 210.0, 330.0]
            .iter()
            .enumerate()
            .map(|(k, &a)| {
                let d = dir(a);
                contact(0, k as u32 + 1, [-d[0], -d[1]])
            })
            .collect();
        for a in 1..=6u32 {
            for b in (a + 1)..=6 {
                cs.push(contact(a, b, [1.0, 0.1 * b as Real]));
            }
        }
        cs.push(contact(4, 7, [0.0, 2.0]));
        cs.push(contact(5, 7, [0.0, 2.0]));
        cs
    }

    fn without(cs: &[Contact], i: u32, j: u32) -> Vec<Contact> {
        cs.iter()
            .filter(|c| (c.i, c.j) != (i, j))
            .copied()
            .collect()
    }

    #[test]
    fn classify_break_make_and_no_change() {
        let cs = hand_made();
        let a = rattler_analysis(8, &cs);
        assert!(!a.rattler[0] && a.rattler[7]);
        assert_eq!(classify(&a, &a), None);
        let b = rattler_analysis(8, &without(&cs, 1, 2));
        let c = classify(&a, &b).unwrap();
        assert_eq!(c.kind, ChangeKind::Break);
        assert_eq!((c.made, c.broken), (vec![], vec![(1, 2)]));
        // the reverse is a make among network particles
        let c = classify(&b, &a).unwrap();
        assert_eq!(c.kind, ChangeKind::Make);
        assert_eq!((c.made, c.broken), (vec![(1, 2)], vec![]));
        assert!(c.joined.is_empty());
    }

    #[test]
    fn rattler_creation_is_one_break() {
        let cs = hand_made();
        let a = rattler_analysis(8, &cs);
        // particle 0 loses contact 0-1: its two others leave the network with it
        let b = rattler_analysis(8, &without(&cs, 0, 1));
        let c = classify(&a, &b).unwrap();
        assert_eq!(c.kind, ChangeKind::Break);
        assert_eq!(c.broken, vec![(0, 1), (0, 2), (0, 3)]);
        assert_eq!(c.became_rattlers, vec![0]);
        // a rattler created because its three contacts no longer surround it: no contact is
        // lost at all, still one break of three network contacts
        let mut tilted = cs.clone();
        let dir = |a: Real| [2.0 * a.to_radians().cos(), 2.0 * a.to_radians().sin()];
        for (k, ang) in [10.0, 60.0, 120.0].into_iter().enumerate() {
            let d = dir(ang);
            tilted[k].r = [-d[0], -d[1]];
        }
        let c = classify(&a, &rattler_analysis(8, &tilted)).unwrap();
        assert_eq!((c.kind, c.broken.len()), (ChangeKind::Break, 3));
    }

    #[test]
    fn rattler_joining_and_mixed() {
        let cs = hand_made();
        let a = rattler_analysis(8, &cs);
        // rattler 7 (touching 4 and 5 from above) gains a third contact below it
        let mut joined = cs.clone();
        joined.push(contact(6, 7, [1.0, -1.5]));
        joined.push(contact(3, 7, [-1.0, -1.5]));
        let b = rattler_analysis(8, &joined);
        assert!(!b.rattler[7]);
        let c = classify(&a, &b).unwrap();
        assert_eq!(c.kind, ChangeKind::MakeRattler);
        assert_eq!(c.joined, vec![7]);
        assert_eq!(c.made, vec![(3, 7), (4, 7), (5, 7), (6, 7)]);
        // one contact made and another broken at once
        let mut mixed = without(&cs, 1, 2);
        mixed.push(contact(0, 4, [0.0, 2.0]));
        let c = classify(&a, &rattler_analysis(8, &mixed)).unwrap();
        assert_eq!(c.kind, ChangeKind::Mixed);
        assert_eq!((c.made, c.broken), (vec![(0, 4)], vec![(1, 2)]));
    }

    #[test]
    fn rigidity_count() {
        let a = rattler_analysis(8, &hand_made());
        assert!(is_rigid(&a));
        let chain: Vec<Contact> = (0..5).map(|k| contact(k, k + 1, [2.0, 0.0])).collect();
        assert!(!is_rigid(&rattler_analysis(6, &chain)));
    }

    /// Shearing forward through the schedule to just below the first change and back along
    /// the same strains returns the network particles to where they started.
    #[test]
    fn forward_to_just_below_the_first_change_and_back() {
        let made = create(&CreateParams::new(32, 1e-2, 11, 0)).unwrap().packing;
        let params = ShearParams {
            changes: 1,
            ..Default::default()
        };
        let run = find_changes(&made, &params, &mut NoObserver).unwrap();
        let before = run.events[0].before.dalpha;
        let mut path = ShearPath::new(&made, &params);
        let start = path.relax_at(&made, 0.0).unwrap();
        let mut strains: Vec<Real> = (1..)
            .map(|z| 1e-9 * (10.0 as Real).powi(z))
            .take_while(|&x| x < before)
            .collect();
        strains.push(before);
        let mut state = start.clone();
        for &x in strains
            .iter()
            .chain(strains.iter().rev().skip(1))
            .chain([&0.0])
        {
            state = path.relax_at(&state.packing, x).unwrap();
            assert!(state.relaxation.outcome.converged());
            assert_eq!(state.analysis.network, start.analysis.network, "x = {x}");
        }
        let network: Vec<usize> = (0..made.n())
            .filter(|&i| !start.analysis.rattler[i])
            .collect();
        let disp = |i: usize| {
            let (a, b) = (state.packing.frac[i], start.packing.frac[i]);
            start.packing.cell.min_image([a[0] - b[0], a[1] - b[1]])
        };
        let mut mean = [0.0; 2];
        for &i in &network {
            mean[0] += disp(i)[0] / network.len() as Real;
            mean[1] += disp(i)[1] / network.len() as Real;
        }
        let worst = network
            .iter()
            .map(|&i| disp(i)[0].hypot(disp(i)[1]))
            .fold(0.0, Real::max);
        let worst_rel = network
            .iter()
            .map(|&i| (disp(i)[0] - mean[0]).hypot(disp(i)[1] - mean[1]))
            .fold(0.0, Real::max);
        // relaxations keep the network's centroid fixed: no translation to remove either
        assert!(
            worst_rel < 1e-9,
            "largest displacement relative to the centroid {worst_rel:e}"
        );
        assert!(worst < 1e-9, "largest displacement {worst:e}");
    }

    /// Keeps the packing after each change and the relaxations done by then.
    #[derive(Default)]
    struct Keep {
        steps: usize,
        at: Vec<(Packing, usize)>,
    }

    impl ShearObserver for Keep {
        fn step(&mut self, _: &StepRecord) -> Result<(), SimError> {
            self.steps += 1;
            Ok(())
        }
        fn event(&mut self, _: &ChangeEvent, after: &Packing) -> Result<(), SimError> {
            self.at.push((after.clone(), self.steps));
            Ok(())
        }
    }

    /// An uninterrupted run, and the same run continued after each of its changes but the
    /// last from what a stored run keeps.
    fn whole_and_continued(made: &Packing, params: &ShearParams) -> (ChangeRun, Vec<ChangeRun>) {
        let mut keep = Keep::default();
        let whole = find_changes(made, params, &mut keep).unwrap();
        assert!(whole.events.len() >= 2, "{:?}", whole.stop);
        let continued = (1..whole.events.len())
            .map(|k| {
                let (after, relaxations) = keep.at[k - 1].clone();
                let run = ChangeRun {
                    events: whole.events[..k].to_vec(),
                    relaxations,
                    robust_relaxations: whole.events[k - 1].robust_relaxations,
                    stop: StopReason::MaxStrain,
                    predictions: 0,
                    event_probes: event::ProbeCounts::default(),
                    ..whole.clone()
                };
                continue_changes(made, Resume { run, after }, params, &mut NoObserver).unwrap()
            })
            .collect();
        (whole, continued)
    }

    #[test]
    fn a_continued_stepping_search_is_the_uninterrupted_one() {
        let made = create(&CreateParams::new(32, 1e-2, 11, 0)).unwrap().packing;
        let params = ShearParams {
            changes: 4,
            ..Default::default()
        };
        let (whole, continued) = whole_and_continued(&made, &params);
        for c in continued {
            assert_eq!(c.events, whole.events);
            assert_eq!((c.stop, c.relaxations), (whole.stop, whole.relaxations));
            assert_eq!((c.g0.to_bits(), c.fit), (whole.g0.to_bits(), whole.fit));
        }
    }

    #[test]
    fn a_continued_event_search_under_a_free_box_finds_the_same_changes() {
        let made = create(&CreateParams::new(32, 1e-2, 11, 0)).unwrap().packing;
        let params = ShearParams {
            changes: 4,
            search: SearchMode::Event,
            boundary: Boundary::FixedPressure,
            ..Default::default()
        };
        let tol = params.schedule.bracket_tol;
        let (whole, continued) = whole_and_continued(&made, &params);
        let mut worst: Real = 0.0;
        for c in continued {
            assert_eq!(c.stop, whole.stop);
            assert_eq!(c.events.len(), whole.events.len());
            for (a, b) in c.events.iter().zip(&whole.events) {
                assert_eq!(a.change, b.change);
                let rel = (a.x_after - b.x_after).abs() / b.x_after;
                assert!(
                    rel <= 2.0 * tol,
                    "change {}: x {} vs {}",
                    a.index,
                    a.x_after,
                    b.x_after
                );
                worst = worst.max(rel);
            }
        }
        eprintln!("largest relative difference of a post-change strain: {worst:e}");
    }

    #[test]
    fn fixed_steps_follow_the_modulus() {
        let made = create(&CreateParams::new(16, 1e-2, 3, 1)).unwrap().packing;
        let params = ShearParams::default();
        let run = shear_steps(&made, 1e-6, 4, &params, &mut NoObserver).unwrap();
        assert_eq!(run.stop, StopReason::Completed);
        assert_eq!(run.states.len(), 5);
        let changes = find_changes(
            &made,
            &ShearParams {
                changes: 0,
                ..params
            },
            &mut NoObserver,
        )
        .unwrap();
        let s = &run.states;
        let slope = (s[1].stress[1] - s[0].stress[1]) / (s[1].gamma - s[0].gamma);
        assert!(
            (slope - changes.g0).abs() < 1e-3 * changes.g0,
            "{slope} vs {}",
            changes.g0
        );
        assert!(s.windows(2).all(|w| w[1].stress[1] > w[0].stress[1]));
    }

    #[test]
    fn unjammed_input_stops_cleanly_and_bad_schedules_are_errors() {
        let cell = Cell::square(20.0).unwrap();
        let p = Packing::new(
            cell,
            vec![[0.1, 0.1], [0.5, 0.5], [0.8, 0.2]],
            vec![1.0; 3],
            1e-3,
        )
        .unwrap();
        let run = find_changes(&p, &ShearParams::default(), &mut NoObserver).unwrap();
        assert_eq!(run.stop, StopReason::LostRigidity);
        assert!(run.events.is_empty());
        let mut bad = ShearParams::default();
        bad.schedule.later_factor = 1.0;
        assert!(find_changes(&p, &bad, &mut NoObserver).is_err());
    }

    #[test]
    fn a_free_box_needs_a_target_pressure() {
        let cell = Cell::square(20.0).unwrap();
        let p = Packing::new(cell, vec![[0.1, 0.1], [0.5, 0.5]], vec![1.0; 2], 0.0).unwrap();
        for boundary in [
            Boundary::FixedPressure,
            Boundary::FixedShearStress,
            Boundary::FixedPressureAndShearStress,
        ] {
            let params = ShearParams {
                boundary,
                ..Default::default()
            };
            let e = find_changes(&p, &params, &mut NoObserver)
                .unwrap_err()
                .to_string();
            assert!(e.contains("P0 = 0") && e.contains("target pressure"), "{e}");
            assert!(shear_steps(&p, 0.01, 2, &params, &mut NoObserver).is_err());
        }
        // at fixed area P0 = 0 is fine (the unjammed packing stops as it does)
        let run = find_changes(&p, &ShearParams::default(), &mut NoObserver).unwrap();
        assert_eq!(run.stop, StopReason::LostRigidity);
    }
}
