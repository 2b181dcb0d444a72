//! How sensitive is the FIRE-only creation ensemble to round-off? (issue 10)
//!
//! The issue asks a faster creation path to end in the *same minimum* as FIRE alone
//! (non-rattler positions within 1e-8 R_s after removing the translation) for ≥ 95% of
//! members. Any path that changes the bits of the trajectory is, to FIRE, a perturbation at
//! the round-off level; this example measures what such a perturbation alone does. For every
//! member of an ensemble it creates the packing as `jamkit_sim::create` does with
//! `Protocol::Direct` (the replica is checked bit for bit against `create` on the first
//! members), and again with one perturbation of relative size ε:
//!
//! * `pos`: every initial fractional coordinate moved by ε·u, u uniform in [−1, 1) from a
//!   stream of its own (so the random initial state is otherwise the same);
//! * `free`: the same kick after the fixed-box overlap resolution, at the start of the
//!   free-box stage (does the free-box FIRE run alone amplify round-off?);
//! * `dt`: FIRE's Δt_max multiplied by 1 + ε (every stage).
//!
//! For each (ensemble, kind, ε) it prints how many members end in the same minimum (distance
//! below 1e-8 R_s, and the same rattler set), the distances by decade, and the two-sample
//! Kolmogorov–Smirnov test of the perturbed ensemble against the original on φ, Z, G (linear
//! response, energy route) and the predicted first contact change γ* (D, the 1% critical value
//! and the asymptotic p-value). The same KS test is printed for an independent ensemble
//! (other seeds) as a scale of what the test can see with this many members.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example roundoff_sensitivity -- \
//!     [--members 50] [--ensembles 64:1e-6,256:1e-5] \
//!     [--perturb pos:1e-15,pos:1e-12,pos:1e-9,dt:1e-15] [--seed 1]   (kinds: pos, free, dt)
//! ```
//! Members run in parallel on rayon's pool (`RAYON_NUM_THREADS=1` for one core).
//!
//! Measured (seed 1; same minimum / members; every KS test passed at 1%, p ≥ 0.15):
//!
//! | N, P0 | members | pos 1e-15 | pos 1e-12 | pos 1e-9 | dt 1e-15 | free 1e-15 |
//! |---|---|---|---|---|---|---|
//! | 64, 1e-6 | 50 | 50 | 48 | 48 | 47 | – |
//! | 64, 1e-5 | 20 | 17 | – | – | – | 17 |
//! | 128, 1e-5 | 20 | 11 | – | – | – | 9 |
//! | 256, 1e-5 | 50 | 1 | 2 | 2 | 0 | – |
//! | 256, 1e-6 | 20 | 0 | – | – | – | 1 |
//!
//! Members either agree to < 1e-8 R_s (mostly < 1e-10) or end at least 1e-3 R_s apart,
//! nearly always with another rattler set (another minimum: φ, Z, G and γ* then differ by
//! about half an ensemble standard deviation); no distance falls in between. So at N ≥ 256 the same-minimum bar cannot be met by any path that changes a bit.

use jamkit_core::{contacts, rattler_analysis, Harmonic, NeighborList, Packing, Potential, Real};
use jamkit_sim::create::{create, member_seed, random_packing, CreateParams};
use jamkit_sim::{fire, BoxMode, FireParams};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

/// A round-off-level perturbation of the creation run.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// Initial fractional positions moved by ε·u, u ∈ [−1, 1).
    Pos,
    /// Δt_max × (1 + ε).
    Dt,
    /// Fractional positions moved by ε·u after the overlap resolution, at the start of the
    /// free-box stage.
    Free,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Pos => "pos",
            Kind::Dt => "dt",
            Kind::Free => "free",
        }
    }
}

/// What the comparison reads of one created packing.
struct Member {
    packing: Packing,
    rattler: Vec<bool>,
    phi: Real,
    z: Real,
    g: Real,
    gamma: Real,
    converged: bool,
    iterations: usize,
}

/// Move every fractional coordinate by ε·u, u uniform in [−1, 1) from a stream of its own.
fn kick(p: &mut Packing, cp: &CreateParams, eps: Real) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(
        member_seed(cp.seed, cp.n, cp.p0, cp.index) ^ 0x5EED_0F0F_F5E7,
    );
    for s in &mut p.frac {
        for c in s.iter_mut() {
            *c += eps * (2.0 * rng.random::<Real>() - 1.0);
        }
    }
}

/// `create` with `Protocol::Direct`, stage by stage, with the positions perturbed by
/// `eps` (0: none) at the start (`after_resolve` false) or after the overlap resolution.
fn make(
    cp: &CreateParams,
    pos_eps: Real,
    after_resolve: bool,
) -> Result<(Packing, bool, usize), String> {
    let err = |e: jamkit_sim::SimError| e.to_string();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(member_seed(cp.seed, cp.n, cp.p0, cp.index));
    let mut p = random_packing(cp.n, cp.phi_init, cp.p0, &mut rng).map_err(err)?;
    if pos_eps > 0.0 && !after_resolve {
        kick(&mut p, cp, pos_eps);
    }
    let mut nl = NeighborList::new(cp.skin);
    let pot = cp.potential;
    assert_eq!(
        pot,
        Potential::Harmonic,
        "the replica covers harmonic disks"
    );
    let limit = cp.resolve_overlap;
    let rp = FireParams {
        max_iter: 100_000,
        ..cp.fire.clone()
    };
    let res = fire::minimize_until(&mut p, &mut nl, &pot, BoxMode::Fixed, &rp, |_, e| {
        e.contacts == 0 || e.force_sum / (e.contacts as Real) < limit
    })
    .map_err(err)?;
    if pos_eps > 0.0 && after_resolve {
        kick(&mut p, cp, pos_eps);
    }
    let out = fire::minimize(&mut p, &mut nl, &pot, BoxMode::Free, &cp.fire).map_err(err)?;
    p.wrap();
    Ok((p, out.converged(), res.iterations + out.iterations))
}

fn member(cp: &CreateParams, pos_eps: Real, after_resolve: bool) -> Result<Member, String> {
    let (p, converged, iterations) = make(cp, pos_eps, after_resolve)?;
    let mut nl = NeighborList::new(0.3);
    nl.build(&p).map_err(|e| e.to_string())?;
    let ra = rattler_analysis(p.n(), &contacts(&p, &nl));
    let (g, gamma) = match jamkit_sim::response::linear_response(
        &p,
        &Harmonic::default(),
        &Default::default(),
    ) {
        Ok(r) => (r.g, r.first_change().map_or(Real::NAN, |e| e.strain)),
        Err(_) => (Real::NAN, Real::NAN),
    };
    Ok(Member {
        phi: p.phi(),
        z: ra.z(),
        g,
        gamma,
        rattler: ra.rattler,
        packing: p,
        converged,
        iterations,
    })
}

/// Largest distance (R_s) between the non-rattlers of two packings of the same member after
/// removing the mean translation (nearest image, Cartesian in the first box), or the largest
/// change of a box entry if larger; infinite when the rattler sets differ.
fn distance(a: &Member, b: &Member) -> Real {
    if a.rattler != b.rattler {
        return Real::INFINITY;
    }
    let (pa, pb) = (&a.packing, &b.packing);
    let worst = pa.max_displacement_from(pb, &a.rattler);
    let (ca, cb) = (pa.cell, pb.cell);
    let dbox = (ca.lxx() - cb.lxx())
        .abs()
        .max((ca.lyx() - cb.lyx()).abs())
        .max((ca.lyy() - cb.lyy()).abs());
    worst.max(dbox)
}

/// The value of option `name`, or `default`.
fn opt(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default.to_string(), |s| s.clone())
}

/// Parse `s`, naming the option on failure.
fn parse<T: std::str::FromStr>(name: &str, s: &str) -> Result<T, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("bad value {s:?} for {name}"))
}

/// Print the KS line of two ensembles over φ, Z, G, γ*.
fn ks_line(label: &str, a: &[Member], b: &[Member]) {
    let mut line = format!("    KS {label:<22}");
    for (name, get) in [
        ("phi", (|m: &Member| m.phi) as fn(&Member) -> Real),
        ("Z", |m| m.z),
        ("G", |m| m.g),
        ("gamma*", |m| m.gamma),
    ] {
        let x: Vec<Real> = a.iter().map(get).collect();
        let y: Vec<Real> = b.iter().map(get).collect();
        match jamkit_analysis::stats::ks_two_sample(&x, &y) {
            Ok(t) => {
                line += &format!(
                    "  {name} D={:.3}{} p={:.2}",
                    t.d,
                    if t.d < t.critical_1pct { "" } else { "*" },
                    t.p_value
                )
            }
            Err(e) => line += &format!("  {name} ({e})"),
        }
    }
    println!("{line}");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let members: u64 = parse("--members", &opt(&args, "--members", "50"))?;
    let seed: u64 = parse("--seed", &opt(&args, "--seed", "1"))?;
    let perturbations: Vec<(Kind, Real)> =
        opt(&args, "--perturb", "pos:1e-15,pos:1e-12,pos:1e-9,dt:1e-15")
            .split(',')
            .map(|s| {
                let (k, e) = s
                    .split_once(':')
                    .ok_or(format!("bad value {s:?} for --perturb (KIND:EPS)"))?;
                let kind = match k.trim() {
                    "pos" => Kind::Pos,
                    "dt" => Kind::Dt,
                    "free" => Kind::Free,
                    other => {
                        return Err(format!(
                            "unknown kind {other:?} for --perturb (pos, free or dt)"
                        ))
                    }
                };
                Ok((kind, parse("--perturb", e)?))
            })
            .collect::<Result<_, String>>()?;
    let ensembles: Vec<(usize, Real)> = opt(&args, "--ensembles", "64:1e-6,256:1e-5")
        .split(',')
        .map(|s| {
            let (n, p) = s
                .split_once(':')
                .ok_or(format!("bad value {s:?} for --ensembles (N:P0)"))?;
            Ok::<_, String>((parse("--ensembles", n)?, parse("--ensembles", p)?))
        })
        .collect::<Result<_, _>>()?;
    if members < 2 {
        return Err("--members must be at least 2".into());
    }
    println!(
        "# round-off sensitivity of FIRE-only creation: {members} members per ensemble, seed {seed}; \
         KS at 1% (* = rejected)"
    );
    for (n, p0) in ensembles {
        let t = std::time::Instant::now();
        let params = |k: u64, s: u64| CreateParams::new(n, p0, s, k);
        let base: Vec<Member> = (0..members)
            .into_par_iter()
            .map(|k| member(&params(k, seed), 0.0, false))
            .collect::<Result<_, _>>()?;
        // the replica is the library's protocol, bit for bit
        for k in 0..members.min(3) {
            let c = create(&params(k, seed))?;
            assert_eq!(
                c.packing, base[k as usize].packing,
                "replica differs from create() at member {k}"
            );
        }
        let other: Vec<Member> = (0..members)
            .into_par_iter()
            .map(|k| member(&params(k, seed + 1000), 0.0, false))
            .collect::<Result<_, _>>()?;
        let unconverged = base.iter().filter(|m| !m.converged).count();
        let mean_it = base.iter().map(|m| m.iterations).sum::<usize>() as Real / members as Real;
        println!(
            "N={n} P0={p0:e}: {members} members, mean FIRE iterations {mean_it:.0}, unconverged {unconverged}, {:.0} s",
            t.elapsed().as_secs_f64()
        );
        let mut line = "    original: mean ± sd".to_string();
        for (name, get) in [
            ("phi", (|m: &Member| m.phi) as fn(&Member) -> Real),
            ("Z", |m| m.z),
            ("G", |m| m.g),
            ("gamma*", |m| m.gamma),
        ] {
            let v: Vec<Real> = base.iter().map(get).filter(|x| x.is_finite()).collect();
            let mean = v.iter().sum::<Real>() / v.len() as Real;
            let sd = (v.iter().map(|x| (x - mean) * (x - mean)).sum::<Real>()
                / (v.len() - 1) as Real)
                .sqrt();
            line += &format!("  {name} {mean:.5e} ± {sd:.2e}");
        }
        println!("{line}");
        ks_line("independent seeds", &base, &other);
        println!(
            "    {:<5} {:>7} {:>8} {:>8} | {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
            "kind",
            "eps",
            "same",
            "conv",
            "<1e-12",
            "<1e-10",
            "<1e-8",
            "<1e-6",
            "<1e-3",
            ">=1e-3",
            "rattl."
        );
        for &(kind, e) in &perturbations {
            let pert: Vec<Member> = (0..members)
                .into_par_iter()
                .map(|k| {
                    let mut cp = params(k, seed);
                    match kind {
                        Kind::Pos => member(&cp, e, false),
                        Kind::Free => member(&cp, e, true),
                        Kind::Dt => {
                            cp.fire.dt_max *= 1.0 + e;
                            member(&cp, 0.0, false)
                        }
                    }
                })
                .collect::<Result<_, _>>()?;
            let d: Vec<Real> = base
                .iter()
                .zip(&pert)
                .map(|(a, b)| distance(a, b))
                .collect();
            let same = d.iter().filter(|&&x| x < 1e-8).count();
            let conv = pert.iter().filter(|m| m.converged).count();
            let bins = [1e-12, 1e-10, 1e-8, 1e-6, 1e-3];
            let mut hist = [0usize; 7];
            for &x in &d {
                let b = if x.is_infinite() {
                    6
                } else {
                    bins.iter().position(|&c| x < c).unwrap_or(5)
                };
                hist[b] += 1;
            }
            println!(
                "    {:<5} {:>7.0e} {:>8} {:>8} | {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
                kind.name(),
                e,
                format!("{same}/{members}"),
                format!("{conv}/{members}"),
                hist[0],
                hist[1],
                hist[2],
                hist[3],
                hist[4],
                hist[5],
                hist[6]
            );
            ks_line(
                &format!("{} {e:.0e} vs original", kind.name()),
                &base,
                &pert,
            );
            // the members that moved: how far their observables moved, against the
            // ensemble's spread
            let moved: Vec<usize> = (0..d.len()).filter(|&k| d[k] >= 1e-8).collect();
            if !moved.is_empty() {
                let sd = |get: fn(&Member) -> Real| {
                    let v: Vec<Real> = base.iter().map(get).filter(|x| x.is_finite()).collect();
                    let m = v.iter().sum::<Real>() / v.len() as Real;
                    (v.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (v.len() - 1) as Real)
                        .sqrt()
                };
                let mut line = format!("    moved members ({}):", moved.len());
                for (name, get) in [
                    ("phi", (|m: &Member| m.phi) as fn(&Member) -> Real),
                    ("Z", |m| m.z),
                    ("G", |m| m.g),
                    ("gamma*", |m| m.gamma),
                ] {
                    let mut dv: Vec<Real> = moved
                        .iter()
                        .map(|&k| (get(&base[k]) - get(&pert[k])).abs())
                        .filter(|x| x.is_finite())
                        .collect();
                    dv.sort_by(Real::total_cmp);
                    let med = dv.get(dv.len() / 2).copied().unwrap_or(Real::NAN);
                    line += &format!("  median |d{name}|/sd = {:.2}", med / sd(get));
                }
                println!("{line}");
            }
        }
        println!("    ({:.0} s for the ensemble)", t.elapsed().as_secs_f64());
    }
    Ok(())
}
