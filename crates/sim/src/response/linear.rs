//! [`linear_response`]: network, assembly, factorisation, the three strain solves, moduli
//! and per-pair predictions, timed phase by phase.

use std::time::Instant;

use crate::Boundary;
use faer::Mat;
use jamkit_core::hessian::{dof_map, hessian_entries, N_STRAIN};
use jamkit_core::{contacts, rattler_analysis, NeighborList, Packing, PairPotential, Real};

use super::free_box::box_shear_strain;
use super::moduli::moduli;
use super::predict::predictions;
use super::solve::{apply_particle_block, norm, rigidity_estimate, ParticleSolver};
use super::{Response, ResponseError, ResponseParams, Timings, SHEAR};

/// The linear response of `p` (see the module docs), its per-pair predictions under simple
/// shear at fixed area.
pub fn linear_response<P: PairPotential>(
    p: &Packing,
    pot: &P,
    params: &ResponseParams,
) -> Result<Response, ResponseError> {
    linear_response_under(p, pot, params, Boundary::FixedArea)
}

/// The linear response of `p` with its per-pair predictions ([`Response::pairs`], the first
/// break and make, the completeness bound, [`Response::shear_velocity`]) under simple shear
/// with the box relaxing as `boundary` prescribes: the strain per unit γ is
/// [`box_shear_strain`] of the state's elastic constants and stress, the non-affine response
/// the same combination of the three strain responses. Identical to [`linear_response`] at
/// fixed area; the moduli do not depend on `boundary`.
pub fn linear_response_under<P: PairPotential>(
    p: &Packing,
    pot: &P,
    params: &ResponseParams,
    boundary: Boundary,
) -> Result<Response, ResponseError> {
    p.validate()?;
    let t0 = Instant::now();
    let d_max = 2.0 * p.max_radius();
    let half = 0.5 * p.cell.lxx().min(p.cell.lyy());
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
    let m = moduli(p, &ent, &dof, nd, &cols, &v);
    let pr = if boundary.free_dofs() == 0 {
        predictions(
            p,
            &nl,
            &ra,
            [0.0, 1.0, 0.0],
            &m.nonaffine[SHEAR],
            gap_cutoff,
            d_max,
        )
    } else {
        let e = box_shear_strain(boundary, &m.elastic, m.stress, p.p0);
        if e.iter().any(|x| !x.is_finite()) {
            return Err(ResponseError::NonFinite("box response to shear"));
        }
        let vs = super::free_box::nonaffine_along(e, &m.nonaffine);
        predictions(p, &nl, &ra, e, &vs, gap_cutoff, d_max)
    };
    let t_pred = t.elapsed().as_secs_f64();

    Ok(Response {
        n: p.n(),
        network_contacts: ent.contacts.len(),
        rattler: ra.rattler,
        nonaffine: m.nonaffine,
        shear_velocity: pr.shear_velocity,
        elastic: m.elastic,
        stress_response: m.stress_response,
        stress: m.stress,
        pressure: m.pressure,
        p0: p.p0,
        g: m.g,
        g_stress: m.g_stress,
        bulk: m.bulk,
        bulk_stress: m.bulk_stress,
        pure_shear: m.pure_shear,
        pure_shear_stress: m.pure_shear_stress,
        elastic_eigenvalues: m.elastic_eigenvalues,
        stable: m.stable,
        residual,
        lambda_min,
        lambda_max_bound,
        gap_cutoff,
        pairs: pr.pairs,
        first_break: pr.first_break,
        first_make: pr.first_make,
        make_search_bound: pr.make_search_bound,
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
