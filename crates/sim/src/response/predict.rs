//! Per-pair contact-change strains under simple shear: every listed contact and gap moves on
//! its linear trajectory r_ij + γ·u_ij, and the first positive root of |r + γu| = d is its
//! break or make strain (definitions in the parent module's docs). Under a free box the
//! strain per unit γ is a general e = (ε_xx, ε_xy, ε_yy) ([`super::box_shear_strain`]) and
//! u_ij = ε(e)·r_ij + v_i − v_j.

use jamkit_core::{NeighborList, Packing, RattlerAnalysis, Real};

use super::{Event, PairPrediction};

/// The predictions of one packing.
pub(super) struct Predictions {
    /// u_i = ∂x_i/∂γ (R_s per unit γ).
    pub shear_velocity: Vec<[Real; 2]>,
    /// Every contact and gap below the cutoff, in list order.
    pub pairs: Vec<PairPrediction>,
    /// First break among non-rattlers.
    pub first_break: Option<Event>,
    /// First make among non-rattlers.
    pub first_make: Option<Event>,
    /// No unlisted pair closes below this strain.
    pub make_search_bound: Real,
}

/// Predictions for the pairs of `nl` (range `gap_cutoff`) of `p`, with rattlers `ra`, from the
/// box strain `e` = (ε_xx, ε_xy, ε_yy) per unit γ and the non-affine response `vs` along it
/// (R_s per unit γ); `d_max` is the largest contact distance.
pub(super) fn predictions(
    p: &Packing,
    nl: &NeighborList,
    ra: &RattlerAnalysis,
    e: [Real; 3],
    vs: &[[Real; 2]],
    gap_cutoff: Real,
    d_max: Real,
) -> Predictions {
    let shear_velocity: Vec<[Real; 2]> = (0..p.n())
        .map(|i| {
            let y = p.pos(i);
            affine(e, y, vs[i])
        })
        .collect();
    let mut pairs = Vec::with_capacity(nl.pairs().len());
    let (mut first_break, mut first_make): (Option<Event>, Option<Event>) = (None, None);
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
        let u = affine(e, r, [vs[i][0] - vs[j][0], vs[i][1] - vs[j][1]]);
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
    // |ε(e)·r| ≤ ‖ε‖_F·|r| (‖ε‖_F = 1 for simple shear)
    let e_norm = if e == [0.0, 1.0, 0.0] {
        1.0
    } else {
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
    };
    let make_search_bound = gap_cutoff / (e_norm * (d_max + gap_cutoff) + 2.0 * v_max);
    Predictions {
        shear_velocity,
        pairs,
        first_break,
        first_make,
        make_search_bound,
    }
}

/// ε(e)·r + v for e = (ε_xx, ε_xy, ε_yy); exactly (r_y + v_x, v_y) for simple shear.
fn affine(e: [Real; 3], r: [Real; 2], v: [Real; 2]) -> [Real; 2] {
    if e == [0.0, 1.0, 0.0] {
        [r[1] + v[0], v[1]]
    } else {
        [e[0] * r[0] + e[1] * r[1] + v[0], e[2] * r[1] + v[1]]
    }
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
