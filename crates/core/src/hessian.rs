//! Entries of the extended Hessian: particle coordinates and the three box strains.
//!
//! # Coordinates
//!
//! The box is deformed as h → (I + ε)·h₀ with the upper-triangular strain
//! ε = [[ε_xx, ε_xy], [0, ε_yy]], which keeps the cell lower-triangular in the sense of
//! [`Cell`](crate::Cell) (see [`Cell::deformed`](crate::Cell::deformed)). The strain vector is
//! ordered e = (ε_xx, ε_xy, ε_yy). Simple shear by γ (Lyx → Lyx + γ·Lyy) is exactly
//! ε_xy = γ; pure shear is (ε, 0, −ε) and compression (e, 0, e).
//!
//! The particle coordinates are y_i = h₀·s_i, the Cartesian positions *in the reference box*
//! (fractional coordinates s_i fixed while ε changes). The actual position is
//! x_i = (I + ε)·y_i, so a change of y is the non-affine displacement and ε carries the affine
//! one. A pair vector is r_ij = (I + ε)·(y_i − y_j + h₀·n_ij).
//!
//! # Entries
//!
//! With u(r) the pair potential, g = u'(r)/r and the pair stiffness
//! K = u''·r̂r̂ᵀ + g·(I − r̂r̂ᵀ) (units k), the second derivatives at ε = 0 are
//!
//! * particle–particle: ∂²U/∂y_i∂y_i = K, ∂²U/∂y_i∂y_j = −K (summed over the contacts of i);
//! * particle–strain, for strain component s = (a, b) and Cartesian component c:
//!   ∂²U/∂y_{i,c}∂ε_ab = K_ca·r_b + g·r_a·δ_bc, and the negative for particle j
//!   (units k·R_s);
//! * strain–strain: ∂²U/∂ε_ab∂ε_cd = Σ_contacts K_ac·r_b·r_d (units k·R_s²), plus the term of
//!   P₀·A in the enthalpy H = U + P₀·A: A = A₀(1 + ε_xx)(1 + ε_yy), so
//!   ∂²(P₀A)/∂ε_xx∂ε_yy = P₀·A₀, its only second derivative.
//!
//! The gradient in the same coordinates is ∂U/∂y_i = −(I+ε)ᵀ·f_i and
//! ∂H/∂ε_ab = [W·(I+ε)⁻ᵀ]_ab + P₀·∂A/∂ε_ab, with W the virial (see
//! [`observables`](crate::observables)); at ε = 0 these are −f_i and
//! [`strain_gradient`](crate::observables::strain_gradient).
//!
//! Only contacts (r < d) contribute. Contacts with a particle that is not *active* (a rattler)
//! are dropped entirely: rattlers carry no load, and the Hessian is the one of the
//! load-bearing network. The entries come from the same [`PairPotential`] kernel as the forces.

use crate::{NeighborList, Packing, PairPotential, Real};

/// Number of box strain degrees of freedom (ε_xx, ε_xy, ε_yy).
pub const N_STRAIN: usize = 3;

/// Names of the strain components, in the order of the strain vector.
pub const STRAIN_NAMES: [&str; N_STRAIN] = ["exx", "exy", "eyy"];

/// Cartesian index pair (a, b) of each strain component ε_ab.
pub const STRAIN_AB: [(usize, usize); N_STRAIN] = [(0, 0), (0, 1), (1, 1)];

/// The Hessian entries of one contact i < j.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactBlock {
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Pair vector r_ij = x_i − x_j + h·n (R_s).
    pub r: [Real; 2],
    /// Image shift n of the pair (whole numbers).
    pub shift: [Real; 2],
    /// g = u'(r)/r (k); negative for a repulsive contact.
    pub g: Real,
    /// u''(r) (k).
    pub ddu: Real,
    /// Pair stiffness K = u''·r̂r̂ᵀ + g·(I − r̂r̂ᵀ) (k), symmetric.
    pub k: [[Real; 2]; 2],
    /// Mixed entries m\[c\]\[s\] = ∂²U/∂y_{i,c}∂ε_s (k·R_s); particle j has −m.
    pub mixed: [[Real; N_STRAIN]; 2],
}

/// Hessian entries of a packing, ready to be assembled by a linear-algebra crate.
#[derive(Clone, Debug, PartialEq)]
pub struct HessianEntries {
    /// Number of particles of the packing (active or not).
    pub n: usize,
    /// One block per contact between active particles, in neighbour-list order.
    pub contacts: Vec<ContactBlock>,
    /// Strain–strain block ∂²H/∂ε∂ε of the enthalpy, P₀·A term included (k·R_s²).
    pub strain: [[Real; N_STRAIN]; N_STRAIN],
}

/// The entries of one contact with pair vector `r`, distance `rr` and kernel values.
#[inline]
fn block(
    i: u32,
    j: u32,
    r: [Real; 2],
    shift: [Real; 2],
    rr: Real,
    du: Real,
    ddu: Real,
) -> ContactBlock {
    let g = du / rr;
    let n = [r[0] / rr, r[1] / rr];
    let c = ddu - g;
    let kxy = c * n[0] * n[1];
    let k = [[c * n[0] * n[0] + g, kxy], [kxy, c * n[1] * n[1] + g]];
    let mut mixed = [[0.0; N_STRAIN]; 2];
    for (s, &(a, b)) in STRAIN_AB.iter().enumerate() {
        for (cc, row) in mixed.iter_mut().enumerate() {
            row[s] = k[cc][a] * r[b] + if b == cc { g * r[a] } else { 0.0 };
        }
    }
    ContactBlock {
        i,
        j,
        r,
        shift,
        g,
        ddu,
        k,
        mixed,
    }
}

/// The Hessian entries of `p` at ε = 0 (see the module docs). `active[i] == false` drops every
/// contact of particle i (pass `None` to keep all). The list must be valid for `p`.
pub fn hessian_entries<P: PairPotential>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    active: Option<&[bool]>,
) -> HessianEntries {
    let cell = p.cell;
    // the contacts of a run of pairs and their strain–strain sums (upper triangle)
    let sweep = |pairs: &[crate::Pair]| {
        let mut contacts = Vec::new();
        let mut strain = [[0.0; N_STRAIN]; N_STRAIN];
        for q in pairs {
            let (i, j) = (q.i as usize, q.j as usize);
            if let Some(act) = active {
                if !(act[i] && act[j]) {
                    continue;
                }
            }
            let (si, sj) = (p.frac[i], p.frac[j]);
            let r = cell.to_cart([si[0] - sj[0] + q.shift()[0], si[1] - sj[1] + q.shift()[1]]);
            let r2 = r[0] * r[0] + r[1] * r[1];
            if r2 >= q.d * q.d {
                continue;
            }
            let rr = r2.sqrt();
            let (_, du, ddu) = pot.eval(rr, q.d);
            let b = block(q.i, q.j, r, q.shift(), rr, du, ddu);
            for (s1, &(a, bb)) in STRAIN_AB.iter().enumerate() {
                for (s2, &(c, d)) in STRAIN_AB.iter().enumerate().skip(s1) {
                    strain[s1][s2] += b.k[a][c] * r[bb] * r[d];
                }
            }
            contacts.push(b);
        }
        (contacts, strain)
    };
    let (contacts, mut strain) = if nl.pair_index().is_some() {
        // large lists: fixed chunks in parallel, joined in order (the same contacts in the
        // same order; the strain sums by chunks, the same bits for any number of threads)
        use rayon::prelude::*;
        let parts: Vec<_> = nl.pairs().par_chunks(4096).map(sweep).collect();
        let mut contacts = Vec::with_capacity(parts.iter().map(|x| x.0.len()).sum());
        let mut strain = [[0.0; N_STRAIN]; N_STRAIN];
        for (c, s) in parts {
            contacts.extend(c);
            for a in 0..N_STRAIN {
                for b in 0..N_STRAIN {
                    strain[a][b] += s[a][b];
                }
            }
        }
        (contacts, strain)
    } else {
        sweep(nl.pairs())
    };
    strain[0][2] += p.p0 * cell.area();
    let upper = strain;
    for (s1, row) in strain.iter_mut().enumerate() {
        for (s2, v) in row.iter_mut().enumerate().take(s1) {
            *v = upper[s2][s1];
        }
    }
    HessianEntries {
        n: p.n(),
        contacts,
        strain,
    }
}

/// Map from particles to the first row of their two coordinates: active particles get rows
/// 0, 2, 4, … in index order, inactive ones `None`. Returns the map and the number of rows.
pub fn dof_map(active: &[bool]) -> (Vec<Option<usize>>, usize) {
    let mut next = 0;
    let map = active
        .iter()
        .map(|&a| {
            a.then(|| {
                next += 2;
                next - 2
            })
        })
        .collect();
    (map, next)
}

impl HessianEntries {
    /// Calls `f(row, col, value)` for every entry of the particle block H_yy (both triangles;
    /// duplicates are to be summed). `dof` maps particles to rows (see [`dof_map`]); contacts
    /// with an unmapped particle are skipped.
    pub fn for_each_particle_entry(
        &self,
        dof: &[Option<usize>],
        mut f: impl FnMut(usize, usize, Real),
    ) {
        for b in &self.contacts {
            let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
                continue;
            };
            for a in 0..2 {
                for c in 0..2 {
                    let v = b.k[a][c];
                    f(ri + a, ri + c, v);
                    f(rj + a, rj + c, v);
                    f(ri + a, rj + c, -v);
                    f(rj + a, ri + c, -v);
                }
            }
        }
    }

    /// The particle–strain block: column s of H_yε, ∂²U/∂y∂ε_s, as dense vectors of length
    /// `n_dof` (units k·R_s).
    pub fn mixed_columns(&self, dof: &[Option<usize>], n_dof: usize) -> [Vec<Real>; N_STRAIN] {
        let mut cols: [Vec<Real>; N_STRAIN] = std::array::from_fn(|_| vec![0.0; n_dof]);
        for b in &self.contacts {
            let (Some(ri), Some(rj)) = (dof[b.i as usize], dof[b.j as usize]) else {
                continue;
            };
            for (s, col) in cols.iter_mut().enumerate() {
                for c in 0..2 {
                    col[ri + c] += b.mixed[c][s];
                    col[rj + c] -= b.mixed[c][s];
                }
            }
        }
        cols
    }

    /// The full extended Hessian as a dense row-major matrix of size (n_dof + 3)², particle
    /// rows first, then the strains (for small systems and tests).
    pub fn dense(&self, dof: &[Option<usize>], n_dof: usize) -> Vec<Real> {
        let m = n_dof + N_STRAIN;
        let mut h = vec![0.0; m * m];
        self.for_each_particle_entry(dof, |r, c, v| h[r * m + c] += v);
        for (s, col) in self.mixed_columns(dof, n_dof).iter().enumerate() {
            for (r, &v) in col.iter().enumerate() {
                h[r * m + n_dof + s] = v;
                h[(n_dof + s) * m + r] = v;
            }
        }
        for s1 in 0..N_STRAIN {
            for s2 in 0..N_STRAIN {
                h[(n_dof + s1) * m + n_dof + s2] = self.strain[s1][s2];
            }
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{evaluate, Cell, Harmonic, Hertzian};
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A random overlapping packing at φ = 1 in a tilted, non-square box.
    fn random_overlapping(n: usize, tilt: Real, seed: u64) -> Packing {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let radii = Packing::bidisperse_radii(n);
        let area: Real = radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<Real>();
        let l = area.sqrt();
        let cell = Cell::new(l * 0.93, tilt * l, l / 0.93).unwrap();
        let frac = (0..n)
            .map(|_| [rng.random::<Real>(), rng.random::<Real>()])
            .collect();
        Packing::new(cell, frac, radii, 3e-2).unwrap()
    }

    /// The gradient of H in the coordinates (y, ε) of the module docs, at the state with
    /// reference-box coordinates `y`, strain `eps` and reference box `p.cell`.
    fn gradient<P: PairPotential>(
        p: &Packing,
        y: &[[Real; 2]],
        eps: [Real; 3],
        pot: &P,
    ) -> Vec<Real> {
        let h0 = p.cell;
        let mut q = p.clone();
        q.frac = y.iter().map(|&yi| h0.to_frac(yi)).collect();
        q.cell = h0.deformed(eps).unwrap();
        let mut nl = NeighborList::new(0.3);
        nl.build(&q).unwrap();
        let e = evaluate(&q, &nl, pot);
        let f = [[1.0 + eps[0], eps[1]], [0.0, 1.0 + eps[2]]];
        let mut g = Vec::with_capacity(2 * p.n() + 3);
        for fi in &e.forces {
            // ∂U/∂y = −Fᵀ f with F = I + ε
            g.push(-(f[0][0] * fi[0] + f[1][0] * fi[1]));
            g.push(-(f[0][1] * fi[0] + f[1][1] * fi[1]));
        }
        // W F^{-T} with F upper-triangular
        let (a, b, d) = (f[0][0], f[0][1], f[1][1]);
        let finv_t = [[1.0 / a, 0.0], [-b / (a * d), 1.0 / d]];
        let w = [[e.virial[0], e.virial[1]], [e.virial[1], e.virial[2]]];
        let wf = |r: usize, c: usize| w[r][0] * finv_t[0][c] + w[r][1] * finv_t[1][c];
        let a0 = h0.area();
        g.push(wf(0, 0) + p.p0 * a0 * (1.0 + eps[2]));
        g.push(wf(0, 1));
        g.push(wf(1, 1) + p.p0 * a0 * (1.0 + eps[0]));
        g
    }

    fn check_fd<P: PairPotential>(pot: &P, n: usize, tilt: Real, seed: u64) {
        let p = random_overlapping(n, tilt, seed);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let ent = hessian_entries(&p, &nl, pot, None);
        let (dof, nd) = dof_map(&vec![true; n]);
        let m = nd + N_STRAIN;
        let h = ent.dense(&dof, nd);
        let y0: Vec<[Real; 2]> = (0..n).map(|i| p.pos(i)).collect();
        // gradient at the reference state equals forces and strain gradient
        let g0 = gradient(&p, &y0, [0.0; 3], pot);
        let e = evaluate(&p, &nl, pot);
        let sg = crate::observables::strain_gradient(&p, e.virial);
        for s in 0..3 {
            assert!((g0[nd + s] - sg[s]).abs() < 1e-12 * sg[s].abs().max(1.0));
        }
        let step = 1e-6;
        let mut worst: Real = 0.0;
        let scale = h.iter().fold(0.0 as Real, |a, v| a.max(v.abs()));
        for col in 0..m {
            let (mut yp, mut ym) = (y0.clone(), y0.clone());
            let (mut ep, mut em) = ([0.0; 3], [0.0; 3]);
            if col < nd {
                yp[col / 2][col % 2] += step;
                ym[col / 2][col % 2] -= step;
            } else {
                ep[col - nd] += step;
                em[col - nd] -= step;
            }
            let gp = gradient(&p, &yp, ep, pot);
            let gm = gradient(&p, &ym, em, pot);
            for row in 0..m {
                let fd = (gp[row] - gm[row]) / (2.0 * step);
                let an = h[row * m + col];
                let tol = 1e-6 * an.abs().max(1.0);
                worst = worst.max((fd - an).abs() / an.abs().max(1.0));
                assert!(
                    (fd - an).abs() < tol,
                    "H[{row}][{col}]: fd {fd} vs analytic {an} (n {n}, tilt {tilt})"
                );
                assert_eq!(an, h[col * m + row], "symmetry at {row},{col}");
            }
        }
        assert!(worst < 1e-6 && scale > 0.0);
        // translations: every column of the particle rows sums to zero in x and in y
        for col in 0..m {
            let (sx, sy) = (0..n).fold((0.0, 0.0), |(a, b), i| {
                (a + h[2 * i * m + col], b + h[(2 * i + 1) * m + col])
            });
            assert!(sx.abs() < 1e-10 * scale && sy.abs() < 1e-10 * scale);
        }
    }

    #[test]
    fn hessian_matches_finite_differences_of_gradient() {
        check_fd(&Harmonic::default(), 16, 0.31, 1);
        check_fd(&Harmonic::default(), 40, -0.45, 2);
        check_fd(&Harmonic::default(), 24, 0.0, 3);
        check_fd(&Hertzian::default(), 20, 0.2, 4);
    }

    #[test]
    fn inactive_particles_drop_their_contacts() {
        let p = random_overlapping(30, 0.1, 5);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let mut active = vec![true; 30];
        active[3] = false;
        let ent = hessian_entries(&p, &nl, &Harmonic::default(), Some(&active));
        assert!(ent.contacts.iter().all(|b| b.i != 3 && b.j != 3));
        let (dof, nd) = dof_map(&active);
        assert_eq!(nd, 58);
        assert_eq!(dof[3], None);
        assert_eq!(dof[4], Some(6));
    }
}
