//! Energy, forces, stress and the enthalpy gradient with respect to the box.
//!
//! With pair vectors r_ij = h·(s_i − s_j + n) and U = Σ_pairs u(r_ij):
//! * force on i: f_i = −∂U/∂x_i = −Σ_j u'(r) r̂_ij (units k·R_s);
//! * virial W_ab = Σ_pairs (u'(r)/r) r_a r_b, stress σ = W/A (tension-positive), P = −(σxx+σyy)/2;
//! * at fixed fractional coordinates, ∂U/∂h = W·h⁻ᵀ, and with the enthalpy H = U + P0·A,
//!   ∂H/∂h = M·h⁻ᵀ with M = W + P0·A·I. For the box degrees of freedom (Lxx, Lyx, Lyy):
//!   ∂H/∂Lxx = M_xx/Lxx − M_xy·Lyx/(Lxx·Lyy), ∂H/∂Lyx = M_xy/Lyy, ∂H/∂Lyy = M_yy/Lyy.
//!   For the strain h → (I+ε)h the conjugate force is simply ∂H/∂ε_ab = M_ab.

use crate::{NeighborList, Packing, PairPotential, Real};

/// Raw sums of one pass over the neighbour list.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// Elastic energy U (k·R_s²).
    pub energy: Real,
    /// Net force on each particle, Cartesian (k·R_s).
    pub forces: Vec<[Real; 2]>,
    /// Virial W = [W_xx, W_xy, W_yy] = Σ (u'/r) r_a r_b (k·R_s²); σ = W/A.
    pub virial: [Real; 3],
    /// Number of overlapping pairs (all particles, rattlers included).
    pub contacts: usize,
    /// Σ over contacts of |u'(r)| (k·R_s); mean contact force = this / contacts.
    pub force_sum: Real,
    /// Scratch of the parallel pass: the force of each listed pair on its first particle
    /// (k·R_s; zero for pairs not in contact). Filled only for large lists.
    pub pair_forces: Vec<[Real; 2]>,
}

/// Evaluate energy, forces and virial into `out` (reusing its buffers).
/// The list must be valid for `p` (see [`NeighborList::update`]).
pub fn evaluate_into<P: PairPotential>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
) {
    evaluate_with(p, nl, pot, out, |_, _| {});
}

/// [`evaluate_into`] that also hands each particle's final net force to `finalize(i, f_i)`,
/// once per particle in increasing i, while the pass is still running (so a caller's
/// per-particle reductions need no second pass over the forces).
///
/// Why this is possible: the list is sorted by (i, j) with i < j, so once the pass has moved
/// beyond first index i, no later pair touches any particle k ≤ i.
// inlined into the caller, so that a caller's reductions in `finalize` stay in registers
#[inline(always)]
pub fn evaluate_with<P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    finalize: F,
) {
    pass::<true, P, F>(p, nl, pot, out, finalize);
}

/// [`evaluate_with`] without energy and virial (left at zero): forces, contact count and
/// Σ|u'| only, for minimisation at fixed box, where nothing else is read.
// inlined into the caller, so that a caller's reductions in `finalize` stay in registers
#[inline(always)]
pub fn evaluate_forces_with<P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    finalize: F,
) {
    pass::<false, P, F>(p, nl, pot, out, finalize);
}

/// Pairs per task of the parallel pass. Fixed, so the partial sums, and hence the bits of
/// energy, virial and Σ|u′|, do not depend on the number of threads.
const PAIR_CHUNK: usize = 4096;

/// Per-chunk partial sums of the parallel pass: energy, virial, Σ|u′|, contacts.
type Partial = (Real, Real, Real, Real, Real, usize);

/// The pass behind both: `FULL` adds energy and virial. Large lists (with a pair index, see
/// [`NeighborList::pair_index`]) take the parallel route.
#[inline(always)]
fn pass<const FULL: bool, P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    finalize: F,
) {
    if let Some(index) = nl.pair_index() {
        if index.0.len() == p.n() + 1 {
            return pass_parallel::<FULL, P, F>(p, nl, pot, out, finalize, index);
        }
    }
    pass_serial::<FULL, P, F>(p, nl, pot, out, finalize)
}

/// The parallel pass (rayon), in two sweeps: pair forces by fixed chunks of pairs (with
/// partial sums per chunk, added in chunk order), then each particle's net force from its own
/// pairs. The force on particle k is summed in exactly the order of the serial pass (first
/// −f over the pairs (i, k) in increasing i, then the sum of f over the pairs (k, j) in
/// increasing j, added once), so forces are bit-identical to the serial pass; energy, virial
/// and Σ|u′| are summed by chunks, identical for any number of threads.
fn pass_parallel<const FULL: bool, P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    mut finalize: F,
    (row_start, incoming_start, incoming): (&[u32], &[u32], &[u32]),
) {
    use rayon::prelude::*;
    let n = p.n();
    let (lxx, lyx, lyy) = (p.cell.lxx(), p.cell.lyx(), p.cell.lyy());
    let frac = &p.frac[..];
    let pairs = nl.pairs();
    let mut pf = std::mem::take(&mut out.pair_forces);
    pf.clear();
    pf.resize(pairs.len(), [0.0; 2]);
    let partials: Vec<Partial> = pf
        .par_chunks_mut(PAIR_CHUNK)
        .zip(pairs.par_chunks(PAIR_CHUNK))
        .map(|(fs, qs)| {
            let (mut e, mut wxx, mut wxy, mut wyy, mut fsum, mut nc) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0usize);
            for (f, q) in fs.iter_mut().zip(qs) {
                let (si, sj) = (frac[q.i as usize], frac[q.j as usize]);
                let dsx = si[0] - sj[0] + q.shift()[0];
                let dsy = si[1] - sj[1] + q.shift()[1];
                let rx = lxx * dsx + lyx * dsy;
                let ry = lyy * dsy;
                let r2 = rx * rx + ry * ry;
                if r2 >= q.d * q.d {
                    *f = [0.0; 2];
                    continue;
                }
                let r = r2.sqrt();
                let (u, du, _) = pot.eval(r, q.d);
                let g = du / r;
                if FULL {
                    e += u;
                    wxx += g * rx * rx;
                    wxy += g * rx * ry;
                    wyy += g * ry * ry;
                }
                fsum -= du;
                nc += 1;
                *f = [-g * rx, -g * ry];
            }
            (e, wxx, wxy, wyy, fsum, nc)
        })
        .collect();
    out.forces.clear();
    out.forces.resize(n, [0.0; 2]);
    let pf_ref = &pf[..];
    out.forces
        .par_chunks_mut(PAIR_CHUNK)
        .enumerate()
        .for_each(|(c, fs)| {
            for (o, f) in fs.iter_mut().enumerate() {
                let k = c * PAIR_CHUNK + o;
                let (mut fx, mut fy) = (0.0, 0.0);
                for &q in &incoming[incoming_start[k] as usize..incoming_start[k + 1] as usize] {
                    let g = pf_ref[q as usize];
                    fx -= g[0];
                    fy -= g[1];
                }
                let (a, b) = (row_start[k] as usize, row_start[k + 1] as usize);
                if a < b {
                    let (mut sx, mut sy) = (0.0, 0.0);
                    for g in &pf_ref[a..b] {
                        sx += g[0];
                        sy += g[1];
                    }
                    fx += sx;
                    fy += sy;
                }
                *f = [fx, fy];
            }
        });
    out.pair_forces = pf;
    for (i, f) in out.forces.iter().enumerate() {
        finalize(i, *f);
    }
    let (mut e, mut wxx, mut wxy, mut wyy, mut fsum, mut nc) = (0.0, 0.0, 0.0, 0.0, 0.0, 0usize);
    for t in partials {
        e += t.0;
        wxx += t.1;
        wxy += t.2;
        wyy += t.3;
        fsum += t.4;
        nc += t.5;
    }
    out.energy = if FULL { e } else { 0.0 };
    out.virial = if FULL { [wxx, wxy, wyy] } else { [0.0; 3] };
    out.contacts = nc;
    out.force_sum = fsum;
}

/// The serial pass.
#[inline(always)]
fn pass_serial<const FULL: bool, P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    mut finalize: F,
) {
    let n = p.n();
    out.forces.clear();
    out.forces.resize(n, [0.0; 2]);
    let (lxx, lyx, lyy) = (p.cell.lxx(), p.cell.lyx(), p.cell.lyy());
    let frac = &p.frac[..];
    let forces = &mut out.forces[..];
    let (mut e, mut wxx, mut wxy, mut wyy, mut fsum) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut nc = 0usize;
    // The force on i is summed in registers and stored once per run of equal i, which keeps
    // the loop free of a store-to-load chain through forces[i].
    let (mut cur, mut fix, mut fiy) = (usize::MAX, 0.0, 0.0);
    let mut done = 0usize; // particles 0..done have been finalised
    for q in nl.pairs() {
        let (i, j) = (q.i as usize, q.j as usize);
        if i != cur {
            if cur != usize::MAX {
                forces[cur][0] += fix;
                forces[cur][1] += fiy;
            }
            debug_assert!(cur == usize::MAX || i > cur, "pairs must be sorted by i");
            while done < i {
                finalize(done, forces[done]);
                done += 1;
            }
            (cur, fix, fiy) = (i, 0.0, 0.0);
        }
        let si = frac[i];
        let sj = frac[j];
        let dsx = si[0] - sj[0] + q.shift()[0];
        let dsy = si[1] - sj[1] + q.shift()[1];
        let rx = lxx * dsx + lyx * dsy;
        let ry = lyy * dsy;
        let r2 = rx * rx + ry * ry;
        if r2 >= q.d * q.d {
            continue;
        }
        let r = r2.sqrt();
        let (u, du, _) = pot.eval(r, q.d);
        let g = du / r;
        if FULL {
            e += u;
            wxx += g * rx * rx;
            wxy += g * rx * ry;
            wyy += g * ry * ry;
        }
        fsum -= du;
        nc += 1;
        let (fx, fy) = (-g * rx, -g * ry);
        fix += fx;
        fiy += fy;
        forces[j][0] -= fx;
        forces[j][1] -= fy;
    }
    if cur != usize::MAX {
        forces[cur][0] += fix;
        forces[cur][1] += fiy;
    }
    while done < n {
        finalize(done, forces[done]);
        done += 1;
    }
    out.energy = e;
    out.virial = [wxx, wxy, wyy];
    out.contacts = nc;
    out.force_sum = fsum;
}

/// Convenience wrapper of [`evaluate_into`] allocating a fresh result.
pub fn evaluate<P: PairPotential>(p: &Packing, nl: &NeighborList, pot: &P) -> Evaluation {
    let mut e = Evaluation::default();
    evaluate_into(p, nl, pot, &mut e);
    e
}

/// Derived mechanical observables of a packing at a given target pressure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observables {
    /// Elastic energy U (k·R_s²).
    pub energy: Real,
    /// Enthalpy H = U + P0·A (k·R_s²).
    pub enthalpy: Real,
    /// Stress tensor [σxx, σxy, σyy], tension-positive (k).
    pub stress: [Real; 3],
    /// Pressure P = −(σxx + σyy)/2 (k).
    pub pressure: Real,
    /// Deviatoric stress τ = (σxx − σyy)/2 (k).
    pub tau: Real,
    /// Packing fraction φ.
    pub phi: Real,
    /// Gradient of H with respect to (Lxx, Lyx, Lyy) at fixed fractional coordinates (k·R_s).
    pub box_gradient: [Real; 3],
    /// Largest net force on any particle (k·R_s).
    pub max_force: Real,
    /// Mean contact force Σ|u'|/contacts (k·R_s); 0 without contacts.
    pub mean_contact_force: Real,
}

impl Observables {
    /// Derive the observables of `p` from an evaluation, with the packing's P0.
    pub fn from_evaluation(p: &Packing, e: &Evaluation) -> Self {
        let a = p.cell.area();
        let [wxx, wxy, wyy] = e.virial;
        let stress = [wxx / a, wxy / a, wyy / a];
        let max_force = e
            .forces
            .iter()
            .map(|f| f[0].hypot(f[1]))
            .fold(0.0, Real::max);
        Self {
            energy: e.energy,
            enthalpy: e.energy + p.p0 * a,
            stress,
            pressure: -0.5 * (stress[0] + stress[2]),
            tau: 0.5 * (stress[0] - stress[2]),
            phi: p.phi(),
            box_gradient: box_gradient(p, e.virial),
            max_force,
            mean_contact_force: if e.contacts > 0 {
                e.force_sum / e.contacts as Real
            } else {
                0.0
            },
        }
    }
}

/// ∂H/∂(Lxx, Lyx, Lyy) at fixed fractional coordinates from the virial (k·R_s).
pub fn box_gradient(p: &Packing, virial: [Real; 3]) -> [Real; 3] {
    let c = p.cell;
    let pa = p.p0 * c.area();
    let (mxx, mxy, myy) = (virial[0] + pa, virial[1], virial[2] + pa);
    [
        mxx / c.lxx() - mxy * c.lyx() / (c.lxx() * c.lyy()),
        mxy / c.lyy(),
        myy / c.lyy(),
    ]
}

/// ∂H/∂ε for the strain h → (I+ε)h, ε = [[εxx, εxy], [0, εyy]]: M = W + P0·A·I (k·R_s²).
pub fn strain_gradient(p: &Packing, virial: [Real; 3]) -> [Real; 3] {
    let pa = p.p0 * p.cell.area();
    [virial[0] + pa, virial[1], virial[2] + pa]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, Harmonic, Hertzian};
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A random overlapping packing in a tilted, non-square box.
    pub(crate) fn random_overlapping(n: usize, seed: u64) -> Packing {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let radii = Packing::bidisperse_radii(n);
        let area: Real = radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<Real>()
            / 0.95;
        let l = area.sqrt();
        let cell = Cell::new(l * 0.93, 0.27 * l, l / 0.93).unwrap();
        let frac = (0..n)
            .map(|_| [rng.random::<Real>(), rng.random::<Real>()])
            .collect();
        Packing::new(cell, frac, radii, 3e-2).unwrap()
    }

    fn energy_at<P: PairPotential>(p: &Packing, pot: &P) -> Real {
        let mut nl = NeighborList::new(0.3);
        nl.build(p).unwrap();
        evaluate(p, &nl, pot).energy
    }

    fn check_fd<P: PairPotential>(pot: &P, n: usize, seed: u64) {
        let p = random_overlapping(n, seed);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let e = evaluate(&p, &nl, pot);
        let obs = Observables::from_evaluation(&p, &e);
        let h = 1e-6;
        // forces: −∂U/∂x_i, moving particle i in Cartesian space at fixed box
        for i in [0, 3, n / 2, n - 1] {
            for a in 0..2 {
                let mut q = p.clone();
                let mut x = q.pos(i);
                x[a] += h;
                q.frac[i] = q.cell.to_frac(x);
                let up = energy_at(&q, pot);
                x[a] -= 2.0 * h;
                q.frac[i] = q.cell.to_frac(x);
                let um = energy_at(&q, pot);
                let fd = -(up - um) / (2.0 * h);
                assert!(
                    (fd - e.forces[i][a]).abs() < 1e-7,
                    "force {i},{a}: {fd} vs {}",
                    e.forces[i][a]
                );
            }
        }
        // enthalpy gradient w.r.t. each box entry at fixed fractional coordinates
        let hval = |q: &Packing| energy_at(q, pot) + q.p0 * q.cell.area();
        for k in 0..3 {
            let mut up = p.clone();
            let mut dn = p.clone();
            let bump = |c: &mut Cell, v: Real| {
                let mut e = [c.lxx(), c.lyx(), c.lyy()];
                e[k] += v;
                *c = Cell::new(e[0], e[1], e[2]).unwrap();
            };
            bump(&mut up.cell, h);
            bump(&mut dn.cell, -h);
            let fd = (hval(&up) - hval(&dn)) / (2.0 * h);
            assert!(
                (fd - obs.box_gradient[k]).abs() < 1e-7 * fd.abs().max(1.0),
                "box {k}: {fd} vs {}",
                obs.box_gradient[k]
            );
        }
        // stress: σ_ab = (1/A) ∂U/∂ε_ab for h → (I+ε)h at ε = 0 (symmetric part)
        let strain_fd = |eps: [Real; 3]| {
            let mut up = p.clone();
            let mut dn = p.clone();
            up.cell = p.cell.deformed(eps).unwrap();
            dn.cell = p.cell.deformed([-eps[0], -eps[1], -eps[2]]).unwrap();
            (energy_at(&up, pot) - energy_at(&dn, pot)) / (2.0 * h) / p.cell.area()
        };
        let a = p.cell.area();
        let s = obs.stress;
        assert!((strain_fd([h, 0.0, 0.0]) - s[0]).abs() < 1e-7 / a.sqrt());
        assert!((strain_fd([0.0, h, 0.0]) - s[1]).abs() < 1e-7 / a.sqrt());
        assert!((strain_fd([0.0, 0.0, h]) - s[2]).abs() < 1e-7 / a.sqrt());
        // invariants: forces sum to zero
        let sum = e
            .forces
            .iter()
            .fold([0.0, 0.0], |acc, f| [acc[0] + f[0], acc[1] + f[1]]);
        assert!(sum[0].abs() < 1e-12 && sum[1].abs() < 1e-12);
    }

    #[test]
    fn derivatives_match_finite_differences_harmonic() {
        for seed in 0..3 {
            check_fd(&Harmonic::default(), 16, seed);
            check_fd(&Harmonic::default(), 100, seed + 10);
        }
    }

    #[test]
    fn derivatives_match_finite_differences_hertzian() {
        check_fd(&Hertzian::default(), 64, 42);
    }

    #[test]
    fn finalize_sees_every_final_force_once_in_order() {
        for n in [16, 200] {
            let p = random_overlapping(n, 5);
            let mut nl = NeighborList::new(0.3);
            nl.build(&p).unwrap();
            let reference = evaluate(&p, &nl, &Harmonic::default());
            let mut seen = Vec::new();
            let mut out = Evaluation::default();
            evaluate_with(&p, &nl, &Harmonic::default(), &mut out, |i, f| {
                seen.push((i, f))
            });
            assert_eq!(seen.len(), n);
            for (k, (i, f)) in seen.iter().enumerate() {
                assert_eq!(*i, k);
                assert_eq!(
                    *f, reference.forces[k],
                    "particle {k}: force handed out before it was final"
                );
            }
        }
    }

    #[test]
    fn forces_only_pass_matches_the_full_one() {
        let p = random_overlapping(200, 8);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let full = evaluate(&p, &nl, &Harmonic::default());
        let mut out = Evaluation::default();
        let mut seen = 0;
        evaluate_forces_with(&p, &nl, &Harmonic::default(), &mut out, |_, _| seen += 1);
        assert_eq!(seen, 200);
        assert_eq!(out.forces, full.forces);
        assert_eq!(
            (out.contacts, out.force_sum),
            (full.contacts, full.force_sum)
        );
        assert_eq!((out.energy, out.virial), (0.0, [0.0; 3]));
    }

    #[test]
    fn parallel_pass_matches_serial_and_ignores_thread_count() {
        let n = crate::neighbor::PARALLEL_MIN_PARTICLES + 904;
        let p = random_overlapping(n, 21);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        assert!(nl.pair_index().is_some());
        let pot = Harmonic::default();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut seen = Vec::new();
                let mut out = Evaluation::default();
                evaluate_with(&p, &nl, &pot, &mut out, |i, f| seen.push((i, f)));
                (out, seen)
            })
        };
        let (one, seen1) = run(1);
        let (two, seen2) = run(2);
        assert_eq!(one, two, "bits must not depend on the number of threads");
        assert_eq!(seen1, seen2);
        assert!(seen1
            .iter()
            .enumerate()
            .all(|(k, &(i, f))| i == k && f == one.forces[k]));
        let mut serial = Evaluation::default();
        pass_serial::<true, _, _>(&p, &nl, &pot, &mut serial, |_, _| {});
        assert_eq!(
            serial.forces, one.forces,
            "forces are summed in the serial order"
        );
        assert_eq!(serial.contacts, one.contacts);
        assert!((serial.energy - one.energy).abs() <= 1e-12 * serial.energy);
        assert!((serial.force_sum - one.force_sum).abs() <= 1e-12 * serial.force_sum);
        for k in 0..3 {
            assert!((serial.virial[k] - one.virial[k]).abs() <= 1e-12 * serial.energy.max(1.0));
        }
        // and the Hessian entries: the same contacts in the same order
        let par = crate::hessian::hessian_entries(&p, &nl, &pot, None);
        assert_eq!(par.contacts.len(), one.contacts);
    }

    #[test]
    fn energy_invariant_under_translation() {
        let p = random_overlapping(64, 7);
        let mut q = p.clone();
        for s in &mut q.frac {
            s[0] += 0.123;
            s[1] -= 0.377;
        }
        let (a, b) = (
            energy_at(&p, &Harmonic::default()),
            energy_at(&q, &Harmonic::default()),
        );
        assert!((a - b).abs() < 1e-12 * a);
    }
}
