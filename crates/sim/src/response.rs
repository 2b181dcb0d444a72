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
//! Linear trajectories ignore the curvature of the relaxed path; for small, stiff packings
//! this shifts the predicted strain by a few per cent (the pair is almost always right).
//! [`refine_event`] follows a predicted event along the Newton-relaxed path to the strain where
//! the pair's gap vanishes.
//!
//! # Other tools
//!
//! [`dense_modes`] (eigenmodes and zero-mode counts for small N), [`relax_network_newton`]
//! (fixed-box Newton relaxation of the network), [`benchmark_packing`] and [`benchmark`]
//! (phase times and peak memory; see the ignored test `benchmark_response`).

use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use jamkit_core::hessian::{dof_map, hessian_entries, HessianEntries, N_STRAIN, STRAIN_AB};
use jamkit_core::{
    contacts, rattler_analysis, CoreError, NeighborList, Packing, PairPotential, Real,
};
use serde::Serialize;
use thiserror::Error;

/// Why a linear response could not be computed.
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
    /// The sparse solver failed for a reason other than a non-positive pivot.
    #[error("sparse solver: {0}")]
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
}

/// The pinned, factorised particle Hessian H_yy of the non-rattlers.
///
/// Solves H_yy·x = b in the Moore–Penrose sense for right-hand sides with zero net force.
pub struct ParticleSolver {
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
    values: Vec<Real>,
    n_dof: usize,
    par: Par,
}

impl ParticleSolver {
    /// Factorise the particle block of `ent` over the rows of `dof` (n_dof rows), pinning the
    /// first two rows. Returns the solver and the symbolic and numeric times (s).
    pub fn new(
        ent: &HessianEntries,
        dof: &[Option<usize>],
        n_dof: usize,
        par: Par,
    ) -> Result<(Self, f64, f64), ResponseError> {
        let m = n_dof - 2;
        let mut trip = Vec::with_capacity(10 * ent.contacts.len() + m);
        ent.for_each_particle_entry(dof, |r, c, v| {
            if r >= 2 && c >= 2 && r >= c {
                trip.push(Triplet::new(r - 2, c - 2, v));
            }
        });
        let h = SparseColMat::<usize, Real>::try_new_from_triplets(m, m, &trip)
            .map_err(|e| ResponseError::Solver(format!("assembly: {e:?}")))?;
        drop(trip);
        let t = Instant::now();
        let symbolic = factorize_symbolic_cholesky(
            h.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| ResponseError::Solver(format!("symbolic analysis: {e:?}")))?;
        let t_sym = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut values = vec![0.0; symbolic.len_val()];
        let mut buf =
            MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<Real>(par, Default::default()));
        symbolic
            .factorize_numeric_llt(
                &mut values,
                h.as_ref(),
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .map_err(|e| {
                ResponseError::NotRigid(format!(
                    "the pinned particle Hessian is not positive definite ({e:?}): a floppy mode besides the translations"
                ))
            })?;
        let t_num = t.elapsed().as_secs_f64();
        Ok((
            Self {
                symbolic,
                values,
                n_dof,
                par,
            },
            t_sym,
            t_num,
        ))
    }

    /// Solve for the columns of `rhs` (n_dof × k) in place: each column is projected to zero
    /// net force, solved with the first particle pinned, and shifted to zero mean displacement.
    pub fn solve_in_place(&self, rhs: &mut Mat<Real>) {
        let (n, k) = (self.n_dof, rhs.ncols());
        let np = (n / 2) as Real;
        for c in 0..k {
            for a in 0..2 {
                let mean = (0..n / 2).map(|p| rhs[(2 * p + a, c)]).sum::<Real>() / np;
                for p in 0..n / 2 {
                    rhs[(2 * p + a, c)] -= mean;
                }
            }
        }
        let mut red = Mat::<Real>::from_fn(n - 2, k, |r, c| rhs[(r + 2, c)]);
        let llt = faer::sparse::linalg::cholesky::LltRef::new(&self.symbolic, &self.values);
        let mut buf = MemBuffer::new(self.symbolic.solve_in_place_scratch::<Real>(k, self.par));
        llt.solve_in_place_with_conj(Conj::No, red.as_mut(), self.par, MemStack::new(&mut buf));
        for c in 0..k {
            rhs[(0, c)] = 0.0;
            rhs[(1, c)] = 0.0;
            for r in 0..n - 2 {
                rhs[(r + 2, c)] = red[(r, c)];
            }
            for a in 0..2 {
                let mean = (0..n / 2).map(|p| rhs[(2 * p + a, c)]).sum::<Real>() / np;
                for p in 0..n / 2 {
                    rhs[(2 * p + a, c)] -= mean;
                }
            }
        }
    }
}

/// y = H_yy·x for the particle block, straight from the contact blocks.
fn apply_particle_block(ent: &HessianEntries, dof: &[Option<usize>], x: &[Real], y: &mut [Real]) {
    y.iter_mut().for_each(|v| *v = 0.0);
    for b in &ent.contacts {
        let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
            continue;
        };
        let d = [x[ri] - x[rj], x[ri + 1] - x[rj + 1]];
        for a in 0..2 {
            let f = b.k[a][0] * d[0] + b.k[a][1] * d[1];
            y[ri + a] += f;
            y[rj + a] -= f;
        }
    }
}

fn norm(v: &[Real]) -> Real {
    v.iter().map(|x| x * x).sum::<Real>().sqrt()
}

/// Symmetric 3×3 eigenvalues, ascending (closed form, trigonometric method).
fn sym3_eigenvalues(m: &[[Real; 3]; 3]) -> [Real; 3] {
    let p1 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
    let q = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    if p1 == 0.0 {
        let mut d = [m[0][0], m[1][1], m[2][2]];
        d.sort_by(|a, b| a.total_cmp(b));
        return d;
    }
    let p2 = (m[0][0] - q).powi(2) + (m[1][1] - q).powi(2) + (m[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = |i: usize, j: usize| (m[i][j] - if i == j { q } else { 0.0 }) / p;
    let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
        - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
        + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let e2 = 3.0 * q - e1 - e3;
    [e3, e2, e1]
}

/// Whether a symmetric 3×3 matrix is positive definite (Sylvester's criterion via Cholesky).
fn sym3_positive_definite(m: &[[Real; 3]; 3]) -> bool {
    let l00 = m[0][0];
    if !(l00 > 0.0) {
        return false;
    }
    let l10 = m[1][0] / l00.sqrt();
    let l20 = m[2][0] / l00.sqrt();
    let d1 = m[1][1] - l10 * l10;
    if !(d1 > 0.0) {
        return false;
    }
    let l21 = (m[2][1] - l20 * l10) / d1.sqrt();
    m[2][2] - l20 * l20 - l21 * l21 > 0.0
}

/// First positive root of |r + γu|² = d², if any (see the module docs).
pub fn first_root(r: [Real; 2], u: [Real; 2], d: Real) -> Option<Real> {
    let a = u[0] * u[0] + u[1] * u[1];
    let b = r[0] * u[0] + r[1] * u[1];
    let c = r[0] * r[0] + r[1] * r[1] - d * d;
    if a == 0.0 {
        return None;
    }
    let disc = b * b - a * c;
    if c < 0.0 {
        // inside: exactly one positive root; the two forms avoid cancellation
        let s = disc.sqrt();
        Some(if b <= 0.0 { (s - b) / a } else { -c / (b + s) })
    } else if b < 0.0 && disc >= 0.0 {
        Some(c / (disc.sqrt() - b))
    } else {
        None
    }
}

/// The linear response of `p` (see the module docs).
pub fn linear_response<P: PairPotential>(
    p: &Packing,
    pot: &P,
    params: &ResponseParams,
) -> Result<Response, ResponseError> {
    p.validate()?;
    let t0 = Instant::now();
    let d_max = 2.0 * p.max_radius();
    let half = 0.5 * p.cell.lxx.min(p.cell.lyy);
    // keep the list range below half the box, with a margin against round-off
    let gap_cutoff = params.gap_cutoff.min(0.999 * (half - d_max)).max(0.0);
    let mut nl = NeighborList::new(gap_cutoff);
    nl.build(p)?;
    let cs = contacts(p, &nl);
    let ra = rattler_analysis(p.n(), &cs);
    let n_act = ra.n_nonrattlers();
    if n_act < 2 {
        return Err(ResponseError::NoNetwork(n_act));
    }
    let active: Vec<bool> = ra.rattler.iter().map(|&r| !r).collect();
    let t_network = t0.elapsed().as_secs_f64();

    let t = Instant::now();
    let ent = hessian_entries(p, &nl, pot, Some(&active));
    if ent
        .contacts
        .iter()
        .any(|b| !(b.g.is_finite() && b.ddu.is_finite()))
    {
        return Err(ResponseError::NonFinite("Hessian entries"));
    }
    let (dof, nd) = dof_map(&active);
    let (solver, t_sym, t_num) = ParticleSolver::new(&ent, &dof, nd, params.par)?;
    let t_assembly = t.elapsed().as_secs_f64() - t_sym - t_num;

    let t = Instant::now();
    let cols = ent.mixed_columns(&dof, nd);
    let mut v = Mat::<Real>::from_fn(nd, N_STRAIN, |r, s| -cols[s][r]);
    solver.solve_in_place(&mut v);
    let mut hv = vec![0.0; nd];
    let mut residual: Real = 0.0;
    for s in 0..N_STRAIN {
        let xs: Vec<Real> = (0..nd).map(|r| v[(r, s)]).collect();
        apply_particle_block(&ent, &dof, &xs, &mut hv);
        let res: Vec<Real> = hv.iter().zip(&cols[s]).map(|(a, b)| a + b).collect();
        let bn = norm(&cols[s]);
        if bn > 0.0 {
            residual = residual.max(norm(&res) / bn);
        }
    }
    if !residual.is_finite() || v.col_iter().any(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(ResponseError::NonFinite("strain response"));
    }
    let (lambda_min, lambda_max_bound) = rigidity_estimate(&ent, &dof, nd, &solver);
    let t_solve = t.elapsed().as_secs_f64();
    if residual > params.max_residual {
        return Err(ResponseError::NotRigid(format!(
            "relative residual {residual:.3e} of the strain solves exceeds {:.1e}",
            params.max_residual
        )));
    }
    if !(lambda_min > params.rigidity_tolerance * lambda_max_bound) {
        return Err(ResponseError::NotRigid(format!(
            "lowest non-zero eigenvalue of the particle Hessian {lambda_min:.3e} is below {:.1e} × {lambda_max_bound:.3e}",
            params.rigidity_tolerance
        )));
    }

    let t = Instant::now();
    let area = p.cell.area();
    let mut c_abs = ent.strain;
    for s1 in 0..N_STRAIN {
        for s2 in 0..N_STRAIN {
            c_abs[s1][s2] += (0..nd).map(|r| cols[s1][r] * v[(r, s2)]).sum::<Real>();
        }
    }
    let mut elastic = [[0.0; N_STRAIN]; N_STRAIN];
    for s1 in 0..N_STRAIN {
        for s2 in 0..N_STRAIN {
            elastic[s1][s2] = 0.5 * (c_abs[s1][s2] + c_abs[s2][s1]) / area;
        }
    }
    let nonaffine: [Vec<[Real; 2]>; N_STRAIN] = std::array::from_fn(|s| {
        (0..p.n())
            .map(|i| dof[i].map_or([0.0; 2], |r| [v[(r, s)], v[(r + 1, s)]]))
            .collect()
    });
    // network stress and the stress route
    let mut w = [0.0; 3];
    let mut dw = [[0.0; N_STRAIN]; N_STRAIN];
    for b in &ent.contacts {
        let r = b.r;
        for (k, &(a, c)) in STRAIN_AB.iter().enumerate() {
            w[k] += b.g * r[a] * r[c];
        }
        let rr = (r[0] * r[0] + r[1] * r[1]).sqrt();
        let n = [r[0] / rr, r[1] / rr];
        for (s, &(sa, sb)) in STRAIN_AB.iter().enumerate() {
            let (vi, vj) = (nonaffine[s][b.i as usize], nonaffine[s][b.j as usize]);
            let mut u = [vi[0] - vj[0], vi[1] - vj[1]];
            u[sa] += r[sb];
            let un = n[0] * u[0] + n[1] * u[1];
            for (k, &(a, c)) in STRAIN_AB.iter().enumerate() {
                dw[k][s] += (b.ddu - b.g) * un * n[a] * r[c] + b.g * (u[a] * r[c] + r[a] * u[c]);
            }
        }
    }
    let stress = [w[0] / area, w[1] / area, w[2] / area];
    let pressure = -0.5 * (stress[0] + stress[2]);
    let mut stress_response = [[0.0; N_STRAIN]; N_STRAIN];
    for k in 0..N_STRAIN {
        for s in 0..N_STRAIN {
            let dlna = if s == SHEAR { 0.0 } else { 1.0 };
            stress_response[k][s] = dw[k][s] / area - stress[k] * dlna;
        }
    }
    let c = &elastic;
    let sr = &stress_response;
    let dp = pressure - p.p0;
    let g = c[1][1];
    let bulk = 0.25 * (c[0][0] + 2.0 * c[0][2] + c[2][2]) + 0.5 * dp;
    let pure_shear = 0.25 * (c[0][0] - 2.0 * c[0][2] + c[2][2]) - 0.5 * dp;
    let g_stress = sr[1][1];
    let bulk_stress = 0.25 * (sr[0][0] + sr[0][2] + sr[2][0] + sr[2][2]);
    let pure_shear_stress = 0.25 * (sr[0][0] - sr[0][2] - sr[2][0] + sr[2][2]);
    let elastic_eigenvalues = sym3_eigenvalues(&elastic);
    let stable = sym3_positive_definite(&elastic);

    // simple-shear predictions
    let shear_velocity: Vec<[Real; 2]> = (0..p.n())
        .map(|i| [p.pos(i)[1] + nonaffine[SHEAR][i][0], nonaffine[SHEAR][i][1]])
        .collect();
    let mut pairs = Vec::with_capacity(nl.pairs().len());
    let (mut first_break, mut first_make): (Option<Event>, Option<Event>) = (None, None);
    let vs = &nonaffine[SHEAR];
    for q in nl.pairs() {
        let (i, j) = (q.i as usize, q.j as usize);
        let (si, sj) = (p.frac[i], p.frac[j]);
        let r = p
            .cell
            .to_cart([si[0] - sj[0] + q.shift()[0], si[1] - sj[1] + q.shift()[1]]);
        let rr = (r[0] * r[0] + r[1] * r[1]).sqrt();
        let gap = rr - q.d;
        if gap >= gap_cutoff {
            continue;
        }
        let u = [r[1] + vs[i][0] - vs[j][0], vs[i][1] - vs[j][1]];
        let u_par = (u[0] * r[0] + u[1] * r[1]) / rr;
        let u_perp = (u[0] * u[0] + u[1] * u[1] - u_par * u_par).max(0.0).sqrt();
        let strain = first_root(r, u, q.d);
        let rattler = ra.rattler[i] || ra.rattler[j];
        let contact = gap < 0.0;
        if let (Some(gm), false) = (strain, rattler) {
            let slot = if contact {
                &mut first_break
            } else {
                &mut first_make
            };
            if slot.is_none_or(|e| gm < e.strain) {
                *slot = Some(Event {
                    strain: gm,
                    pair: [q.i, q.j],
                });
            }
        }
        pairs.push(PairPrediction {
            i: q.i,
            j: q.j,
            contact,
            rattler,
            gap,
            u_par,
            u_perp,
            strain,
        });
    }
    let v_max = vs.iter().map(|x| x[0].hypot(x[1])).fold(0.0, Real::max);
    let make_search_bound = gap_cutoff / (d_max + gap_cutoff + 2.0 * v_max);
    let t_pred = t.elapsed().as_secs_f64();

    Ok(Response {
        n: p.n(),
        network_contacts: ent.contacts.len(),
        rattler: ra.rattler,
        nonaffine,
        shear_velocity,
        elastic,
        stress_response,
        stress,
        pressure,
        p0: p.p0,
        g,
        g_stress,
        bulk,
        bulk_stress,
        pure_shear,
        pure_shear_stress,
        elastic_eigenvalues,
        stable,
        residual,
        lambda_min,
        lambda_max_bound,
        gap_cutoff,
        pairs,
        first_break,
        first_make,
        make_search_bound,
        timings: Timings {
            network: t_network,
            assembly: t_assembly,
            symbolic: t_sym,
            numeric: t_num,
            solve: t_solve,
            predictions: t_pred,
        },
    })
}

/// Inverse iteration on the projected H_yy⁺ (8 steps from a fixed pseudo-random start):
/// returns (an upper bound on the lowest non-zero eigenvalue, the Gershgorin bound on the
/// largest). A spurious near-zero mode dominates H⁺ by orders of magnitude and shows at once.
fn rigidity_estimate(
    ent: &HessianEntries,
    dof: &[Option<usize>],
    nd: usize,
    solver: &ParticleSolver,
) -> (Real, Real) {
    let mut row_abs = vec![0.0; nd];
    for b in &ent.contacts {
        let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
            continue;
        };
        for a in 0..2 {
            let s = 2.0 * (b.k[a][0].abs() + b.k[a][1].abs());
            row_abs[ri + a] += s;
            row_abs[rj + a] += s;
        }
    }
    let lmax = row_abs.iter().cloned().fold(0.0, Real::max);
    // a deterministic, non-symmetric start vector (splitmix-style hash of the row)
    let mut x = Mat::<Real>::from_fn(nd, 1, |r, _| {
        let mut z = (r as u64)
            .wrapping_add(0x9E37_79B9_7F4A_7C15)
            .wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z ^= z >> 31;
        (z % 1_000_003) as Real / 1_000_003.0 - 0.5
    });
    let mut lambda = Real::INFINITY;
    for _ in 0..8 {
        let n0 = x.col(0).iter().map(|v| v * v).sum::<Real>().sqrt();
        if !(n0 > 0.0) {
            break;
        }
        x.col_mut(0).iter_mut().for_each(|v| *v /= n0);
        solver.solve_in_place(&mut x);
        let n1 = x.col(0).iter().map(|v| v * v).sum::<Real>().sqrt();
        lambda = 1.0 / n1;
    }
    (lambda, lmax)
}

/// Dense eigen-decomposition of the Hessian of a small packing (rattlers removed).
#[derive(Clone, Debug)]
pub struct Modes {
    /// Particle index of each pair of rows of the eigenvectors (the non-rattlers, ascending).
    pub particles: Vec<u32>,
    /// Eigenvalues of the particle Hessian H_yy, ascending (k).
    pub values: Vec<Real>,
    /// Its orthonormal eigenvectors as columns; rows (x, y) of each non-rattler in turn.
    pub vectors: Mat<Real>,
    /// Number of eigenvalues of H_yy with |λ| ≤ [`ZERO_MODE_TOLERANCE`]·λ_max.
    pub zero_modes: usize,
    /// Eigenvalues of the extended enthalpy Hessian with the strain rows and columns scaled
    /// by 1/L (box coordinates L·ε, units of length, so all entries are in k), ascending.
    pub extended_values: Vec<Real>,
    /// Zero modes of the extended Hessian (2 for a stable ε_all^+ packing).
    pub extended_zero_modes: usize,
}

/// Relative size below which an eigenvalue counts as a zero mode.
pub const ZERO_MODE_TOLERANCE: Real = 1e-10;

/// Dense eigenmodes of the Hessian of `p` without its rattlers. Refuses systems with more than
/// `max_dof` particle coordinates (dense EVD costs O(dof³); a few thousand is fine).
pub fn dense_modes<P: PairPotential>(
    p: &Packing,
    pot: &P,
    max_dof: usize,
) -> Result<Modes, ResponseError> {
    p.validate()?;
    let d_max = 2.0 * p.max_radius();
    let half = 0.5 * p.cell.lxx.min(p.cell.lyy);
    let mut nl = NeighborList::new((0.999 * (half - d_max)).clamp(0.0, 0.3));
    nl.build(p)?;
    let ra = rattler_analysis(p.n(), &contacts(p, &nl));
    let active: Vec<bool> = ra.rattler.iter().map(|&r| !r).collect();
    let (dof, nd) = dof_map(&active);
    if nd < 4 {
        return Err(ResponseError::NoNetwork(nd / 2));
    }
    if nd > max_dof {
        return Err(ResponseError::Solver(format!(
            "{nd} coordinates exceed the dense limit {max_dof}"
        )));
    }
    let ent = hessian_entries(p, &nl, pot, Some(&active));
    let m = nd + N_STRAIN;
    let h = ent.dense(&dof, nd);
    let inv_l = 1.0 / p.cell.l();
    let scale = |r: usize| if r < nd { 1.0 } else { inv_l };
    let ext = Mat::<Real>::from_fn(m, m, |r, c| h[r * m + c] * scale(r) * scale(c));
    let hyy = ext.submatrix(0, 0, nd, nd).to_owned();
    let evd = hyy
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ResponseError::Solver(format!("dense eigen-decomposition: {e:?}")))?;
    let values: Vec<Real> = (0..nd).map(|k| evd.S()[k]).collect();
    let extended_values = ext
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| ResponseError::Solver(format!("dense eigenvalues: {e:?}")))?;
    let count = |v: &[Real]| {
        let lmax = v.iter().fold(0.0 as Real, |a, x| a.max(x.abs()));
        v.iter()
            .filter(|x| x.abs() <= ZERO_MODE_TOLERANCE * lmax)
            .count()
    };
    Ok(Modes {
        particles: (0..p.n() as u32).filter(|&i| active[i as usize]).collect(),
        zero_modes: count(&values),
        extended_zero_modes: count(&extended_values),
        values,
        vectors: evd.U().to_owned(),
        extended_values,
    })
}

/// One benchmark run of [`linear_response`]: phase times and memory.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct BenchmarkReport {
    /// Number of particles.
    pub n: usize,
    /// Non-rattlers.
    pub n_nonrattlers: usize,
    /// Contacts between non-rattlers.
    pub contacts: usize,
    /// Pairs with a prediction (contacts and gaps).
    pub pairs: usize,
    /// Phase times (s).
    pub timings: Timings,
    /// Wall-clock time of the whole call (s).
    pub wall: f64,
    /// Peak resident memory of the process before the call (VmHWM, MiB; `None` off Linux).
    pub peak_rss_before_mib: Option<f64>,
    /// Resident memory when the call started (VmRSS, MiB).
    pub rss_start_mib: Option<f64>,
    /// Peak resident memory during the call (VmHWM after the call, MiB): the peak counter is
    /// reset to the current RSS first where Linux allows it (`/proc/self/clear_refs`), so this
    /// is the response's own peak plus what the process held when it started.
    pub peak_rss_after_mib: Option<f64>,
    /// G (k), as a sanity value.
    pub g: Real,
    /// Largest solve residual.
    pub residual: Real,
}

/// Peak resident set size of this process (VmHWM of /proc/self/status) in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    proc_status_mib("VmHWM:")
}

/// A memory figure of /proc/self/status in MiB.
fn proc_status_mib(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Fixed-box Newton relaxation of the network: y ← y + H_yy⁺·f over the non-rattlers,
/// `steps` times. Each step takes the contacts of its state among the particles of `active`
/// and repeats the rattler analysis on them, so a particle that loses its last stabilising
/// contact drops out (it never joins). Quadratic convergence from a state near a minimum
/// (e.g. after a small affine deformation of a relaxed packing); dropped particles and
/// rattlers keep their fractional coordinates. Returns the largest net force on a non-rattler
/// from the network contacts after the last step (k·R_s).
pub fn relax_network_newton<P: PairPotential>(
    p: &mut Packing,
    pot: &P,
    active: &[bool],
    steps: usize,
) -> Result<Real, ResponseError> {
    let d_max = 2.0 * p.max_radius();
    let half = 0.5 * p.cell.lxx.min(p.cell.lyy);
    let mut nl = NeighborList::new((0.999 * (half - d_max)).clamp(0.0, 0.3));
    let mut fmax = 0.0;
    for step in 0..=steps {
        nl.update(p)?;
        let cs: Vec<_> = contacts(p, &nl)
            .into_iter()
            .filter(|c| active[c.i as usize] && active[c.j as usize])
            .collect();
        let now: Vec<bool> = rattler_analysis(p.n(), &cs)
            .rattler
            .iter()
            .map(|&r| !r)
            .collect();
        let (dof, nd) = dof_map(&now);
        if nd < 4 {
            return Err(ResponseError::NoNetwork(nd / 2));
        }
        let ent = hessian_entries(p, &nl, pot, Some(&now));
        let mut f = Mat::<Real>::zeros(nd, 1);
        for b in &ent.contacts {
            if let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) {
                for a in 0..2 {
                    f[(ri + a, 0)] -= b.g * b.r[a];
                    f[(rj + a, 0)] += b.g * b.r[a];
                }
            }
        }
        fmax = (0..nd / 2)
            .map(|k| f[(2 * k, 0)].hypot(f[(2 * k + 1, 0)]))
            .fold(0.0, Real::max);
        if !fmax.is_finite() {
            return Err(ResponseError::NonFinite("network forces"));
        }
        if step == steps || fmax == 0.0 {
            break;
        }
        let (solver, _, _) = ParticleSolver::new(&ent, &dof, nd, Par::Seq)?;
        solver.solve_in_place(&mut f);
        let cell = p.cell;
        for (s, d) in p.frac.iter_mut().zip(&dof) {
            if let Some(r) = *d {
                let x = cell.to_cart(*s);
                *s = cell.to_frac([x[0] + f[(r, 0)], x[1] + f[(r + 1, 0)]]);
            }
        }
    }
    Ok(fmax)
}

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

/// The relaxed state at shear γ: the box sheared by γ, particles started on their linear
/// trajectories x_i + γ·u_i, then Newton-relaxed at fixed box (rattlers move affinely).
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
    let active: Vec<bool> = r.rattler.iter().map(|&x| !x).collect();
    let f = relax_network_newton(&mut q, pot, &active, 6)?;
    Ok((q, f))
}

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
/// `r0`) along the relaxed path. The pair's gap g(γ) = |r_ij| − d_ij in the Newton-relaxed
/// state at strain γ (network of `p`, rattlers affine) is driven to zero by Newton's method
/// with g'(γ) = u∥ from the linear response of that state, safeguarded by bisection: an
/// iterate past the event (the gap changed sign, or the network went floppy when the contact
/// opened) bounds the root from above, and the next step restarts from the last state before
/// it. Stops when the step is below 1e-10·γ or after `max_iter` relaxations. This corrects the
/// linear prediction for the curvature of the path; other events are not searched for, but
/// `first` reports whether the network just below the strain is still the initial one.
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
        return Err(ResponseError::NotRigid(format!("invalid pair {i}-{j}")));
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
    let u0 =
        u_par_of(r0).ok_or_else(|| ResponseError::NotRigid(format!("pair {i}-{j} not listed")))?;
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
        match relaxed_at(p, pot, r0, gamma) {
            Ok((q, f)) => {
                let g = gap_of(&q);
                let u = linear_response(&q, pot, params)
                    .ok()
                    .and_then(|r| u_par_of(&r));
                match u {
                    Some(u) if g * side > 0.0 => lo = (gamma, g, u, f),
                    _ => hi = (gamma, u.filter(|_| g * side <= 0.0).map(|u| (g, u))),
                }
            }
            Err(_) => hi = (gamma, None),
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

/// A jammed benchmark packing at fixed box: N bidisperse disks at random positions at
/// φ = 0.86 (above jamming, φ_J ≈ 0.84; P₀ = 0), relaxed by [`crate::fire`] at fixed box to a
/// force residual of 1e-5 of the mean contact force, then polished by four Newton steps on the
/// network. Takes a few minutes at N = 65536 (not timed).
pub fn benchmark_packing(n: usize, seed: u64) -> Result<Packing, ResponseError> {
    use rand::SeedableRng;
    let pot = jamkit_core::Harmonic::default();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(crate::create::member_seed(
        seed, n, 0.0, 0,
    ));
    let mut p = crate::create::random_packing(n, 0.86, 0.0, &mut rng)?;
    let mut nl = NeighborList::new(0.3);
    let fire = crate::FireParams {
        force_tol: 1e-5,
        ..Default::default()
    };
    let out = crate::minimize(&mut p, &mut nl, &pot, crate::BoxMode::Fixed, &fire)?;
    if !out.converged() {
        return Err(ResponseError::NotRigid(format!(
            "benchmark packing: FIRE stopped ({})",
            out.reason.as_str()
        )));
    }
    nl.build(&p)?;
    let active: Vec<bool> = rattler_analysis(n, &contacts(&p, &nl))
        .rattler
        .iter()
        .map(|&r| !r)
        .collect();
    relax_network_newton(&mut p, &pot, &active, 4)?;
    p.wrap();
    Ok(p)
}

/// Time the full response (network, assembly, factorisation, three deformations, per-pair
/// predictions) of `p` with the harmonic potential and `par`.
pub fn benchmark(p: &Packing, par: Par) -> Result<BenchmarkReport, ResponseError> {
    let before = peak_rss_mib();
    // "5" resets the peak RSS counter to the current RSS (Linux ≥ 4.0); harmless if refused
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let rss_start_mib = proc_status_mib("VmRSS:");
    let t = Instant::now();
    let r = linear_response(
        p,
        &jamkit_core::Harmonic::default(),
        &ResponseParams {
            par,
            ..Default::default()
        },
    )?;
    let wall = t.elapsed().as_secs_f64();
    Ok(BenchmarkReport {
        n: p.n(),
        n_nonrattlers: r.n_nonrattlers(),
        contacts: r.network_contacts,
        pairs: r.pairs.len(),
        timings: r.timings,
        wall,
        peak_rss_before_mib: before,
        rss_start_mib,
        peak_rss_after_mib: peak_rss_mib(),
        g: r.g,
        residual: r.residual,
    })
}
