//! Linear response of a jammed packing to box deformations, from a sparse factorisation of
//! the extended Hessian.
//!
//! # Degrees of freedom
//!
//! Box strains e = (ε_xx, ε_xy, ε_yy) with h → (I + ε)·h₀, and the non-affine displacements
//! v_i of the non-rattlers (Cartesian, measured in the reference box): x_i = (I + ε)(y_i + v_i)
//! (see [`jamkit_core::hessian`]). Simple shear by γ (Lyx → Lyx + γ·Lyy at fixed Lxx, Lyy)
//! is exactly ε_xy = γ; compression is (e, 0, e) and pure shear (e, 0, −e). Rattlers are
//! removed before the Hessian is built; they keep their fractional coordinates (they move
//! affinely), and their contacts are dropped.
//!
//! # Solution
//!
//! With the extended Hessian of the enthalpy H = U + P₀·A split as [[H_yy, H_yε], [H_εy,
//! H_εε]], the relaxed response to a unit strain s is v_s = −H_yy⁺·H_yε[:, s]. H_yy has
//! exactly the two translation modes as null space once rattlers are gone. The two
//! coordinates of one particle are pinned, the reduced SPD matrix is factorised by a sparse
//! supernodal LLᵀ (faer, AMD ordering), the solution is padded with zeros and projected onto
//! zero mean displacement, which is the Moore–Penrose solution H_yy⁺·b for any b with zero net
//! force. The factorisation succeeding is *not* taken as proof of rigidity (round-off can make
//! a zero pivot slightly positive): the residual of every solve is checked against the full
//! H_yy, and the lowest non-zero eigenvalue is estimated by inverse iteration and compared
//! with the largest (Gershgorin bound).
//!
//! # Moduli (units k, i.e. energy per area)
//!
//! * elastic constants C = (H_εε − H_εy·H_yy⁺·H_yε)/A, the relaxed enthalpy stiffness per unit
//!   area on (ε_xx, ε_xy, ε_yy); the packing is stable to every box deformation (ε_all^+)
//!   iff C is positive definite;
//! * simple shear G = C_{xy,xy} = dσ_xy/dγ per unit geometric strain γ, at fixed box shape and
//!   area: the same as the slope σ_xy/γ of a quasistatic shear simulation (the reference
//!   code's G0 per unit γ; per unit Δα divide by 1 + δ);
//! * bulk modulus K = −A·dP/dA = (C_xx,xx + 2C_xx,yy + C_yy,yy)/4 + (P − P₀)/2;
//! * pure shear μ = ½·dτ/de along (e, 0, −e) = (C_xx,xx − 2C_xx,yy + C_yy,yy)/4 − (P − P₀)/2
//!   (the reference analysis halves the pressure term of the box block and so reports
//!   μ + P₀/4).
//!
//! Each modulus is computed twice: from the Schur complement (energy route) and from the
//! derivative of the Born–Huang stress along the solved displacements (stress route):
//! dσ_ab/dε_s = (1/A)·Σ_contacts [(u'' − g)(r̂·u)·r̂_a r_b + g(u_a r_b + r_a u_b)] − σ_ab·∂_s ln A,
//! with g = u'/r and u the pair velocity ∂r_ij/∂ε_s = ε̂_s·r_ij + v_i − v_j.
//!
//! # Predicted contact changes under simple shear
//!
//! Every particle moves linearly, x_i(γ) = x_i + γ·u_i with the total velocity
//! u_i = ∂x_i/∂γ = (y_{i,y}, 0) + v_i. A pair vector then moves with
//! u_ij = u_i − u_j + n_y·Lyy·x̂ = (r_y, 0) + v_i − v_j (the image term comes from L2 tilting).
//! The first positive root of |r_ij + γ·u_ij| = R_i + R_j is γ_ij: the break strain of a
//! contact (always one positive root) or the make strain of a gap (if the pair approaches).
//! γ*_bk is the minimum over contacts, γ*_mk over gaps, γ* over both — all among non-rattlers.
//! Gaps are listed up to [`ResponseParams::gap_cutoff`]; no unlisted pair can close before
//! γ_bound = c/(d_max + c + 2·max|v|) (c the cutoff), reported as
//! [`Response::make_search_bound`].
//!
//! Under a free box ([`linear_response_under`]) the box relaxes along its free directions as
//! the packing is sheared: per unit γ the strain is e = [`box_shear_strain`] (the Schur
//! complement of C over the free directions, as for [`Response::shear_modulus`]), the
//! particles follow Σ_s e_s·v_s, and u_ij = ε(e)·r_ij + v_i − v_j.
//!
//! Linear trajectories ignore the curvature of the relaxed path; for small, stiff packings
//! this shifts the predicted strain by a few per cent (the pair is almost always right).
//! [`refine_event`] follows a predicted event along the relaxed path ([`crate::newton`], as in
//! the contact-change search) to the strain where the pair's gap vanishes.
//!
//! # Other tools
//!
//! [`dense_modes`] (eigenmodes and zero-mode counts for small N) and [`benchmark_packing`]
//! (a jammed packing made at fixed box, P₀ = 0, for benchmarks and tests; the benchmark itself
//! is `jamkit bench --only response`). Fixed-box relaxation is [`crate::newton`]'s, the same
//! relaxer the contact-change search uses.
//!
//! # Layout
//!
//! `solve` (the pinned sparse factorisation and the rigidity estimate), `moduli` (elastic
//! constants and the stress route), `predict` (per-pair contact-change strains), `free_box` (the box's
//! response to shear under a boundary), `curvature` ([`gap_curvature`]: every listed gap's
//! d²h/dx² along the relaxed path, from the responses of two states displaced along its
//! tangent), `linear` ([`linear_response`] and
//! [`linear_response_under`], which string them together), `refine` ([`refine_event`]), `modes`
//! ([`dense_modes`]) and `packing` ([`benchmark_packing`]). Everything public is re-exported
//! here, so `jamkit_sim::response::X` is the path to use.

mod curvature;
pub(crate) mod free_box;
mod linear;
mod modes;
mod moduli;
mod packing;
mod predict;
mod refine;
mod solve;

pub use curvature::{
    displaced_along, gap_curvature, path_tangent, Difference, Differencing, GapCurvature,
    STEP_REDUCTION, STEP_TRIES,
};
pub use free_box::box_shear_strain;
pub use linear::{linear_response, linear_response_under};
pub use modes::{dense_modes, Modes, ZERO_MODE_TOLERANCE};
pub use packing::benchmark_packing;
pub use predict::first_root;
pub use refine::{refine_event, RefinedEvent};
pub use solve::ParticleSolver;

use crate::Termination;
use faer::Par;
use jamkit_core::hessian::N_STRAIN;
use jamkit_core::{CoreError, Real};
use serde::Serialize;
use thiserror::Error;

/// Why a linear response (or a tool built on it) could not be computed.
#[derive(Debug, Error)]
pub enum ResponseError {
    /// The packing or its box is invalid.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A simulation step (minimiser, packing creation) refused its input.
    #[error(transparent)]
    Sim(#[from] crate::SimError),
    /// Too few non-rattlers for a network.
    #[error("no load-bearing network: {0} non-rattlers")]
    NoNetwork(usize),
    /// The particle Hessian has more zero modes than the two translations.
    #[error("packing is not rigid: {0}")]
    NotRigid(String),
    /// A pair index is out of range or names one particle twice.
    #[error("invalid pair {i}-{j} of a packing with {n} particles")]
    InvalidPair {
        /// First index as given.
        i: usize,
        /// Second index as given.
        j: usize,
        /// Number of particles.
        n: usize,
    },
    /// A pair is not among the contacts and gaps of a response, or does not move under shear.
    #[error("pair {i}-{j} is not listed by the linear response (beyond the gap cutoff, a rattler pair, or not moving)")]
    PairNotListed {
        /// First particle.
        i: usize,
        /// Second particle.
        j: usize,
    },
    /// A minimisation needed on the way ended without meeting its criterion.
    #[error("{stage}: the minimisation did not converge ({})", .reason.as_str())]
    NotConverged {
        /// What was being minimised.
        stage: &'static str,
        /// How it ended.
        reason: Termination,
    },
    /// A dense computation was asked for more coordinates than its limit.
    #[error("{dof} coordinates exceed the dense limit {limit}")]
    TooLarge {
        /// Particle coordinates of the network.
        dof: usize,
        /// The limit given.
        limit: usize,
    },
    /// The sparse or dense solver failed for a reason other than a non-positive pivot.
    #[error("solver: {0}")]
    Solver(String),
    /// A non-finite number appeared.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
}

/// Parameters of [`linear_response`].
#[derive(Clone, Copy, Debug)]
pub struct ResponseParams {
    /// Gaps r − d up to this distance are candidates for contact making (R_s). 0.5 R_s lists
    /// the first neighbour shell (about three pairs per contact); the completeness bound
    /// [`Response::make_search_bound`] tells whether it sufficed. Reduced automatically when
    /// the box is too small for it.
    pub gap_cutoff: Real,
    /// Parallelism of the factorisation and solves (`Par::Seq` for one core).
    pub par: Par,
    /// Largest accepted relative residual ‖H_yy v − b‖/‖b‖ of a solve.
    pub max_residual: Real,
    /// The particle Hessian is declared singular (a mode besides the translations) when its
    /// estimated lowest non-zero eigenvalue is below this times its largest one.
    pub rigidity_tolerance: Real,
}

impl Default for ResponseParams {
    fn default() -> Self {
        Self {
            gap_cutoff: 0.5,
            par: Par::Seq,
            max_residual: 1e-8,
            rigidity_tolerance: 1e-13,
        }
    }
}

/// The index of simple shear ε_xy in strain vectors.
pub const SHEAR: usize = 1;

/// One predicted contact change: the strain γ and the 0-based pair (i < j).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Geometric simple-shear strain γ at which it happens.
    pub strain: Real,
    /// The pair [i, j].
    pub pair: [u32; 2],
}

/// The linear-response prediction for one pair under simple shear.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PairPrediction {
    /// First particle.
    pub i: u32,
    /// Second particle (i < j).
    pub j: u32,
    /// Whether the pair is in contact (r < d).
    pub contact: bool,
    /// Whether either particle is a rattler (such pairs are left out of the minima).
    pub rattler: bool,
    /// Gap r − d (R_s); negative for a contact (minus the overlap).
    pub gap: Real,
    /// u∥ = u_ij·r̂_ij (R_s per unit γ); positive when the pair separates.
    pub u_par: Real,
    /// u⊥ = √(|u_ij|² − u∥²) ≥ 0 (R_s per unit γ).
    pub u_perp: Real,
    /// First positive strain γ_ij of |r + γu| = d, if any.
    pub strain: Option<Real>,
}

/// Wall-clock seconds per phase of [`linear_response`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Neighbour list, contacts and rattlers.
    pub network: f64,
    /// Hessian entries and sparse assembly.
    pub assembly: f64,
    /// Symbolic analysis (ordering) of the factorisation.
    pub symbolic: f64,
    /// Numeric LLᵀ factorisation.
    pub numeric: f64,
    /// The three strain solves, residual checks and the rigidity estimate.
    pub solve: f64,
    /// Moduli and per-pair predictions.
    pub predictions: f64,
}

impl Timings {
    /// Sum of all phases (s).
    pub fn total(&self) -> f64 {
        self.network + self.assembly + self.symbolic + self.numeric + self.solve + self.predictions
    }
}

/// The linear response of a packing (see the module docs for definitions and units).
#[derive(Clone, Debug)]
pub struct Response {
    /// Number of particles.
    pub n: usize,
    /// `rattler[i]` for every particle.
    pub rattler: Vec<bool>,
    /// Contacts between non-rattlers.
    pub network_contacts: usize,
    /// Non-affine displacement v_i per unit strain for each of (ε_xx, ε_xy, ε_yy), Cartesian
    /// (R_s); zero for rattlers.
    pub nonaffine: [Vec<[Real; 2]>; N_STRAIN],
    /// Total velocity u_i = ∂x_i/∂γ under simple shear (R_s per unit γ).
    pub shear_velocity: Vec<[Real; 2]>,
    /// Elastic constants C (k), the relaxed enthalpy stiffness per unit area on (ε_xx, ε_xy, ε_yy).
    pub elastic: [[Real; N_STRAIN]; N_STRAIN],
    /// Stress response dσ_s/dε_t (k), rows σ = (σ_xx, σ_xy, σ_yy), columns ε = (ε_xx, ε_xy, ε_yy).
    pub stress_response: [[Real; N_STRAIN]; N_STRAIN],
    /// Stress [σ_xx, σ_xy, σ_yy] of the network contacts (k).
    pub stress: [Real; 3],
    /// Pressure P of the network contacts (k).
    pub pressure: Real,
    /// Target pressure P₀ (k).
    pub p0: Real,
    /// Simple-shear modulus G = dσ_xy/dγ, energy route (k).
    pub g: Real,
    /// The same from the stress route (k).
    pub g_stress: Real,
    /// Bulk modulus K, energy route (k).
    pub bulk: Real,
    /// The same from the stress route (k).
    pub bulk_stress: Real,
    /// Pure-shear modulus μ, energy route (k).
    pub pure_shear: Real,
    /// The same from the stress route (k).
    pub pure_shear_stress: Real,
    /// Eigenvalues of C, ascending (k).
    pub elastic_eigenvalues: [Real; N_STRAIN],
    /// Whether C is positive definite: stable to every box deformation.
    pub stable: bool,
    /// Largest relative residual of the three solves against the full H_yy.
    pub residual: Real,
    /// Estimated lowest non-zero eigenvalue of H_yy (k), an upper bound from inverse iteration.
    pub lambda_min: Real,
    /// Gershgorin bound on the largest eigenvalue of H_yy (k).
    pub lambda_max_bound: Real,
    /// The gap cutoff actually used (R_s).
    pub gap_cutoff: Real,
    /// Every contact and every gap up to the cutoff, in neighbour-list order.
    pub pairs: Vec<PairPrediction>,
    /// First predicted break γ*_bk.
    pub first_break: Option<Event>,
    /// First predicted make γ*_mk.
    pub first_make: Option<Event>,
    /// No pair beyond the cutoff can make contact below this strain.
    pub make_search_bound: Real,
    /// Wall-clock times per phase.
    pub timings: Timings,
}

impl Response {
    /// The first predicted contact change γ* = min(γ*_bk, γ*_mk).
    pub fn first_change(&self) -> Option<Event> {
        match (self.first_break, self.first_make) {
            (Some(b), Some(m)) => Some(if m.strain < b.strain { m } else { b }),
            (b, m) => b.or(m),
        }
    }

    /// Whether the first make is certainly among the listed gaps (γ*_mk below the bound).
    pub fn make_complete(&self) -> bool {
        self.first_make
            .is_some_and(|m| m.strain < self.make_search_bound)
    }

    /// Number of non-rattlers N'.
    pub fn n_nonrattlers(&self) -> usize {
        self.rattler.iter().filter(|&&r| !r).count()
    }

    /// The simple-shear modulus dσ_xy/dγ (k) under `boundary`: the Schur complement of the
    /// elastic constants over the free box directions, with the pre-stress terms
    /// ([`crate::boundary::linear_shear_modulus`]); [`Response::g`] at fixed area.
    pub fn shear_modulus(&self, boundary: crate::Boundary) -> Real {
        crate::boundary::linear_shear_modulus(boundary, &self.elastic, self.stress, self.p0)
    }
}
