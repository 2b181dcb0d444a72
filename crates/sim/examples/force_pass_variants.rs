//! Variants of the serial force pass, timed against the library's (issue 10, item 2).
//!
//! The library's pass (`jamkit_core::evaluate_with`) visits the neighbour list one pair at a
//! time: geometry, a branch on r² < d², then √r², U′ and U′/r and the sums for contacts. The
//! variants here compute the same expressions in the same order (each is asserted bit for bit
//! against the library on every run), restructured to take √ and ÷ out of the loop's
//! dependency chains:
//!
//! * `branchless`: no contact branch; non-contacts evaluated at r = d (U = U′ = 0) and their
//!   ±0 contributions added (an identity on the sums, which are never −0);
//! * `batched`: blocks of 64 pairs: a gather loop (pair vectors), a branch-free arithmetic loop
//!   over the block (vectorised by LLVM: `sqrtpd`/`divpd`, SSE2), a branch-free compaction of
//!   the contacts, then the sums over the contacts;
//! * `compact`: blocks of 64 pairs: geometry with the contact branch, contacts appended to
//!   structure-of-arrays scratch; √, U, U′/r over the contacts only (contiguous, branch-free);
//!   then the sums.
//!
//! Measured on the shared 2-core Xeon (Skylake-SP, KVM), CPU time per pass, minimum of 25
//! rounds: none is a clear gain, and inside FIRE (`jamkit bench --only fire`, the
//! `fire-free` lines) `compact` in the library was slower at N = 1024 and equal at N = 256, so
//! the library keeps its pass. The branch on r² < d² is cheap: the contact pattern repeats
//! from one pass to the next, so the predictor learns it; the extra loads and stores of a
//! batch cost about what overlapping √ and ÷ saves.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example force_pass_variants
//! ```
use jamkit_core::{
    evaluate_with, Evaluation, NeighborList, Packing, PairPotential, Potential, Real,
};
use jamkit_sim::create::{create, CreateParams};

/// CPU time of this thread (s), from /proc/thread-self/schedstat (ns resolution).
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap();
    s.split_whitespace().next().unwrap().parse::<f64>().unwrap() * 1e-9
}

#[inline(always)]
fn branchless<P: PairPotential, F: FnMut(usize, [Real; 2])>(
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
    let (mut cur, mut fix, mut fiy) = (usize::MAX, 0.0, 0.0);
    let mut done = 0usize;
    for q in nl.pairs() {
        let (i, j) = (q.i as usize, q.j as usize);
        if i != cur {
            if cur != usize::MAX {
                forces[cur][0] += fix;
                forces[cur][1] += fiy;
            }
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
        #[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN counts as a contact, as in the library
        let touching = !(r2 >= q.d * q.d);
        let r = if touching { r2.sqrt() } else { q.d };
        let (u, du, _) = pot.eval(r, q.d);
        let g = du / r;
        e += u;
        wxx += g * rx * rx;
        wxy += g * rx * ry;
        wyy += g * ry * ry;
        fsum -= du;
        nc += touching as usize;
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

/// Pairs per block of the batched kernel (`Block`): the block's scratch stays in L1.
const BLOCK: usize = 64;

/// Scratch of one block of listed pairs, structure of arrays: the geometry and pair force
/// magnitudes of every pair of the block, and the block-local indices of its contacts.
///
/// The batched kernel computes, for a block of pairs, exactly the expressions of the
/// one-pair-at-a-time pass — r = h·(s_i − s_j + n), r², and for contacts √r², U, U′ and
/// U′/r — in three branch-free loops (gather, arithmetic, compaction), so that the
/// arithmetic loop, free of loads through indices, is vectorised (√ and ÷ are exact per lane
/// in IEEE arithmetic: the bits are those of the scalar code). Non-contacts are evaluated at
/// r = d, where U = U′ = 0 (`PairPotential`), and then dropped by the compaction; the
/// accumulation that follows visits only the contacts, in list order.
struct Block {
    rx: [Real; BLOCK],
    ry: [Real; BLOCK],
    d: [Real; BLOCK],
    /// U′/r (k) of contacts.
    g: [Real; BLOCK],
    /// U (k·R_s²) of contacts.
    u: [Real; BLOCK],
    /// U′ (k·R_s) of contacts.
    du: [Real; BLOCK],
    contact: [bool; BLOCK],
    /// Block-local indices of the contacts, in order; the first `m` are valid.
    idx: [u8; BLOCK],
    m: usize,
}

impl Block {
    fn new() -> Self {
        Self {
            rx: [0.0; BLOCK],
            ry: [0.0; BLOCK],
            d: [0.0; BLOCK],
            g: [0.0; BLOCK],
            u: [0.0; BLOCK],
            du: [0.0; BLOCK],
            contact: [false; BLOCK],
            idx: [0; BLOCK],
            m: 0,
        }
    }

    /// Fill the block from `qs` (at most `BLOCK` pairs).
    #[inline(always)]
    fn fill<P: PairPotential>(
        &mut self,
        qs: &[jamkit_core::Pair],
        frac: &[[Real; 2]],
        (lxx, lyx, lyy): (Real, Real, Real),
        pot: &P,
    ) {
        let len = qs.len();
        debug_assert!(len <= BLOCK);
        // gather: pair vectors (loads through the indices)
        for ((q, rx), (ry, d)) in qs
            .iter()
            .zip(&mut self.rx[..len])
            .zip(self.ry[..len].iter_mut().zip(&mut self.d[..len]))
        {
            let (si, sj) = (frac[q.i as usize], frac[q.j as usize]);
            let dsx = si[0] - sj[0] + q.shift()[0];
            let dsy = si[1] - sj[1] + q.shift()[1];
            *rx = lxx * dsx + lyx * dsy;
            *ry = lyy * dsy;
            *d = q.d;
        }
        // arithmetic: contiguous lanes, no branches
        kernel(self, len, pot);
        // compaction of the contacts, in order
        let mut m = 0;
        for k in 0..len {
            self.idx[m] = k as u8;
            m += self.contact[k] as usize;
        }
        self.m = m;
    }
}

/// The arithmetic of `Block::fill`: r², the contact test, √r², U, U′ and U′/r for the
/// first `len` lanes.
#[inline(always)]
fn kernel<P: PairPotential>(b: &mut Block, len: usize, pot: &P) {
    let lanes = b.rx[..len]
        .iter()
        .zip(&b.ry[..len])
        .zip(&b.d[..len])
        .zip(b.g[..len].iter_mut().zip(&mut b.u[..len]))
        .zip(b.du[..len].iter_mut().zip(&mut b.contact[..len]));
    for ((((&rx, &ry), &d), (g, u)), (du, c)) in lanes {
        let r2 = rx * rx + ry * ry;
        // written as the negation of r² ≥ d², so that a NaN counts as a contact and reaches
        // the sums (as in the one-pair-at-a-time pass: non-finite states are detected there)
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let touching = !(r2 >= d * d);
        // out of contact: r = d, where U = U′ = 0 (no √ of a far pair reaches a result)
        let r = if touching { r2.sqrt() } else { d };
        let (e, de, _) = pot.eval(r, d);
        *g = de / r;
        *u = e;
        *du = de;
        *c = touching;
    }
}

/// The serial pass: blocks of `BLOCK` pairs through the batched kernel (`Block`), then
/// the contacts' sums in list order — the same operations in the same order as one pair at a
/// time, so the same bits.
#[inline(always)]
fn batched<const FULL: bool, P: PairPotential, F: FnMut(usize, [Real; 2])>(
    p: &Packing,
    nl: &NeighborList,
    pot: &P,
    out: &mut Evaluation,
    mut finalize: F,
) {
    let n = p.n();
    out.forces.clear();
    out.forces.resize(n, [0.0; 2]);
    let cell = (p.cell.lxx(), p.cell.lyx(), p.cell.lyy());
    let frac = &p.frac[..];
    let forces = &mut out.forces[..];
    let (mut e, mut wxx, mut wxy, mut wyy, mut fsum) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut nc = 0usize;
    // The force on i is summed in registers and stored once per run of equal i, which keeps
    // the loop free of a store-to-load chain through forces[i].
    let (mut cur, mut fix, mut fiy) = (usize::MAX, 0.0, 0.0);
    let mut done = 0usize; // particles 0..done have been finalised
    let mut b = Block::new();
    for qs in nl.pairs().chunks(BLOCK) {
        b.fill(qs, frac, cell, pot);
        for &k in &b.idx[..b.m] {
            let k = k as usize;
            let q = &qs[k];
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
            let (g, rx, ry) = (b.g[k], b.rx[k], b.ry[k]);
            if FULL {
                e += b.u[k];
                wxx += g * rx * rx;
                wxy += g * rx * ry;
                wyy += g * ry * ry;
            }
            fsum -= b.du[k];
            nc += 1;
            let (fx, fy) = (-g * rx, -g * ry);
            fix += fx;
            fiy += fy;
            forces[j][0] -= fx;
            forces[j][1] -= fy;
        }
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

/// Contacts of one block, compacted in list order (structure of arrays).
struct Contacts {
    i: [u32; BLOCK],
    j: [u32; BLOCK],
    rx: [Real; BLOCK],
    ry: [Real; BLOCK],
    r2: [Real; BLOCK],
    d: [Real; BLOCK],
    g: [Real; BLOCK],
    u: [Real; BLOCK],
    du: [Real; BLOCK],
}

/// Variant "compact": per block, (A) geometry of every pair with the contact test as a branch,
/// contacts appended to SoA arrays; (B) √, U, U′, U′/r over the contacts only, contiguous and
/// branch-free; (C) the sums over the contacts in list order.
#[inline(always)]
fn compact<P: PairPotential, F: FnMut(usize, [Real; 2])>(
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
    let (mut cur, mut fix, mut fiy) = (usize::MAX, 0.0, 0.0);
    let mut done = 0usize;
    let mut c = Contacts {
        i: [0; BLOCK],
        j: [0; BLOCK],
        rx: [0.0; BLOCK],
        ry: [0.0; BLOCK],
        r2: [0.0; BLOCK],
        d: [0.0; BLOCK],
        g: [0.0; BLOCK],
        u: [0.0; BLOCK],
        du: [0.0; BLOCK],
    };
    for qs in nl.pairs().chunks(BLOCK) {
        let mut m = 0;
        for q in qs {
            let si = frac[q.i as usize];
            let sj = frac[q.j as usize];
            let dsx = si[0] - sj[0] + q.shift()[0];
            let dsy = si[1] - sj[1] + q.shift()[1];
            let rx = lxx * dsx + lyx * dsy;
            let ry = lyy * dsy;
            let r2 = rx * rx + ry * ry;
            if r2 >= q.d * q.d {
                continue;
            }
            c.i[m] = q.i;
            c.j[m] = q.j;
            c.rx[m] = rx;
            c.ry[m] = ry;
            c.r2[m] = r2;
            c.d[m] = q.d;
            m += 1;
        }
        for k in 0..m {
            let r = c.r2[k].sqrt();
            let (uu, du, _) = pot.eval(r, c.d[k]);
            c.g[k] = du / r;
            c.u[k] = uu;
            c.du[k] = du;
        }
        for k in 0..m {
            let (i, j) = (c.i[k] as usize, c.j[k] as usize);
            if i != cur {
                if cur != usize::MAX {
                    forces[cur][0] += fix;
                    forces[cur][1] += fiy;
                }
                while done < i {
                    finalize(done, forces[done]);
                    done += 1;
                }
                (cur, fix, fiy) = (i, 0.0, 0.0);
            }
            let (g, rx, ry) = (c.g[k], c.rx[k], c.ry[k]);
            e += c.u[k];
            wxx += g * rx * rx;
            wxy += g * rx * ry;
            wyy += g * ry * ry;
            fsum -= c.du[k];
            nc += 1;
            let (fx, fy) = (-g * rx, -g * ry);
            fix += fx;
            fiy += fy;
            forces[j][0] -= fx;
            forces[j][1] -= fy;
        }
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

fn time<F: FnMut(&mut Evaluation, &[[Real; 2]]) -> Real>(
    name: &str,
    n: usize,
    mut f: F,
) -> Evaluation {
    let vel: Vec<[Real; 2]> = (0..n)
        .map(|k| [(k as Real).sin(), (k as Real).cos()])
        .collect();
    let mut out = Evaluation::default();
    let mut best = f64::INFINITY;
    let mut acc = 0.0;
    let reps = 2_000_000 / n;
    for _ in 0..25 {
        let c0 = cpu();
        for _ in 0..reps {
            acc += f(&mut out, &vel);
        }
        best = best.min((cpu() - c0) / reps as f64 * 1e6);
    }
    println!("{name:<12} N={n:<5} {best:.3} µs/pass  ({acc:e})");
    out
}

/// Create the packings, time every variant, check the bits.
fn main() {
    for (n, p0) in [(256usize, 1e-5), (1024, 1e-4)] {
        let c = create(&CreateParams::new(n, p0, 1, 0)).unwrap();
        let mut p = c.packing;
        for (k, s) in p.frac.iter_mut().enumerate() {
            let a = (k as Real * 0.618_034).fract() - 0.5;
            s[0] += 0.002 * a / p.cell.lxx();
        }
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let pot = Potential::Harmonic;
        let ev = jamkit_core::evaluate(&p, &nl, &pot);
        println!("N={n}: pairs {} contacts {}", nl.pairs().len(), ev.contacts);
        let c = time("batched", n, |out, vel| {
            let (mut power, mut f2) = (0.0, 0.0);
            batched::<true, _, _>(&p, &nl, &pot, out, |i, f| {
                let v = vel[i];
                power += v[0] * f[0] + v[1] * f[1];
                f2 += f[0] * f[0] + f[1] * f[1];
            });
            power + f2
        });
        let cc = time("compact", n, |out, vel| {
            let (mut power, mut f2) = (0.0, 0.0);
            compact(&p, &nl, &pot, out, |i, f| {
                let v = vel[i];
                power += v[0] * f[0] + v[1] * f[1];
                f2 += f[0] * f[0] + f[1] * f[1];
            });
            power + f2
        });
        let a = time("library", n, |out, vel| {
            let (mut power, mut f2) = (0.0, 0.0);
            evaluate_with(&p, &nl, &pot, out, |i, f| {
                let v = vel[i];
                power += v[0] * f[0] + v[1] * f[1];
                f2 += f[0] * f[0] + f[1] * f[1];
            });
            power + f2
        });
        let b = time("branchless", n, |out, vel| {
            let (mut power, mut f2) = (0.0, 0.0);
            branchless(&p, &nl, &pot, out, |i, f| {
                let v = vel[i];
                power += v[0] * f[0] + v[1] * f[1];
                f2 += f[0] * f[0] + f[1] * f[1];
            });
            power + f2
        });
        assert_eq!(a.forces, cc.forces);
        assert_eq!(a.virial.map(f64::to_bits), cc.virial.map(f64::to_bits));
        assert_eq!(a.energy.to_bits(), cc.energy.to_bits());
        assert_eq!(a.forces, c.forces);
        assert_eq!(a.energy.to_bits(), c.energy.to_bits());
        assert_eq!(a.forces, b.forces);
        assert_eq!(a.energy.to_bits(), b.energy.to_bits());
        assert_eq!(a.virial.map(f64::to_bits), b.virial.map(f64::to_bits));
        assert_eq!(a.force_sum.to_bits(), b.force_sum.to_bits());
        assert_eq!(a.contacts, b.contacts);
    }
}
