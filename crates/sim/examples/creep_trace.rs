//! Trace of the FIRE creation run near jamming (issue 10): where do the iterations go?
//!
//! Repeats `jamkit_sim::create`'s stages for one member (random state, fixed-box overlap
//! resolution, free-box FIRE at P0) and prints, every `--every` iterations, window aggregates
//! of the free-box run: P/P0, φ, the contact count (all overlapping pairs, and Z of the
//! non-rattler network), the force residual (largest force over mean contact force), FIRE
//! restarts (uphill steps), the mean time step, the particles' and the box's kinetic energy
//! and the box force. A summary splits the run into the approach (|P/P0 − 1| ≥ 5%) and the
//! creep (within 5%).
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example creep_trace -- \
//!     [--n 256] [--p 1e-7] [--seed 1] [--index 0] [--every 20000]
//! ```

use jamkit_core::{contacts, rattler_analysis, Evaluation, Harmonic, NeighborList, Packing, Real};
use jamkit_sim::create::{member_seed, random_packing, CreateParams};
use jamkit_sim::{fire, minimize_observed, BoxMode, FireParams, FireStep};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Aggregates over a window of iterations.
#[derive(Default, Clone)]
struct Window {
    iters: usize,
    restarts: usize,
    dt_sum: Real,
    kp_sum: Real,
    kb_sum: Real,
    fbox_sum: Real,
    creep_iters: usize,
    creep_restarts: usize,
    /// Restarts where the box's power was negative and outweighed the particles'.
    box_led: usize,
}

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = arg(&args, "--n", 256);
    let p0: Real = arg(&args, "--p", 1e-7);
    let seed: u64 = arg(&args, "--seed", 1);
    let index: u64 = arg(&args, "--index", 0);
    let every: usize = arg(&args, "--every", 20_000);
    let cp = CreateParams::new(n, p0, seed, index);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(member_seed(seed, n, p0, index));
    let mut p = random_packing(n, cp.phi_init, p0, &mut rng)?;
    let mut nl = NeighborList::new(cp.skin);
    let pot = Harmonic::default();
    let limit = cp.resolve_overlap;
    let rp = FireParams {
        max_iter: 100_000,
        ..cp.fire.clone()
    };
    let res = fire::minimize_until(&mut p, &mut nl, &pot, BoxMode::Fixed, &rp, |_, e| {
        e.contacts == 0 || e.force_sum / (e.contacts as Real) < limit
    })?;
    println!(
        "# N={n} P0={p0:e} seed={seed} index={index}: resolve {} iterations, phi={:.5}",
        res.iterations,
        p.phi()
    );
    println!(
        "# {:>9} {:>9} {:>8} {:>6} {:>6} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9}",
        "iter",
        "P/P0",
        "phi",
        "pairs",
        "Znet",
        "res_f",
        "restarts",
        "mean_dt",
        "KE_part",
        "KE_box",
        "|f_box|"
    );
    let mut probe = NeighborList::new(cp.skin);
    let mut w = Window::default();
    let mut tot = Window::default();
    let mut approach_end = 0usize;
    let mut line = |q: &Packing, e: &Evaluation, s: &FireStep, w: &mut Window| {
        let a = q.cell.area();
        let pr = -0.5 * (e.virial[0] + e.virial[2]) / a;
        let fmean = e.force_sum / e.contacts.max(1) as Real;
        let fmax = e
            .forces
            .iter()
            .map(|f| f[0].hypot(f[1]))
            .fold(0.0, Real::max);
        let mut qq = q.clone();
        qq.wrap();
        let znet = match probe.build(&qq) {
            Ok(()) => {
                let ra = rattler_analysis(q.n(), &contacts(&qq, &probe));
                ra.z()
            }
            Err(_) => Real::NAN,
        };
        let k = w.iters.max(1) as Real;
        println!(
            "  {:>9} {:>9.5} {:>8.5} {:>6} {:>6.3} {:>9.2e} {:>8} {:>8.4} {:>9.2e} {:>9.2e} {:>9.2e}",
            s.iter,
            pr / q.p0,
            q.phi(),
            e.contacts,
            znet,
            fmax / fmean,
            w.restarts,
            w.dt_sum / k,
            0.5 * w.kp_sum / k,
            0.5 * w.kb_sum / k,
            w.fbox_sum / k
        );
    };
    let fp = cp.fire.clone();
    let t0 = std::time::Instant::now();
    let out = minimize_observed(
        &mut p,
        &mut nl,
        &pot,
        BoxMode::Free,
        &fp,
        |_, _| false,
        |q, e, s| {
            let a = q.cell.area();
            let pr = -0.5 * (e.virial[0] + e.virial[2]) / a;
            let creep = (pr / q.p0 - 1.0).abs() < 0.05;
            if !creep {
                approach_end = s.iter;
            }
            for x in [&mut w, &mut tot] {
                x.iters += 1;
                x.restarts += s.restart as usize;
                x.dt_sum += s.dt;
                x.kp_sum += s.particle_v2;
                x.kb_sum += s.box_v2;
                x.fbox_sum += s.box_force.iter().map(|f| f * f).sum::<Real>().sqrt();
                x.creep_iters += creep as usize;
                x.creep_restarts += (creep && s.restart) as usize;
                x.box_led +=
                    (s.restart && s.box_power < 0.0 && s.power - s.box_power > 0.0) as usize;
            }
            if s.iter.is_multiple_of(every) || s.iter < 2 {
                line(q, e, s, &mut w);
                w = Window::default();
            }
        },
    )?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "# end: {} after {} iterations ({secs:.1} s), phi={:.6}, residuals {:?}",
        out.reason.as_str(),
        out.iterations,
        p.phi(),
        out.residuals
    );
    let k = tot.iters.max(1) as Real;
    println!(
        "# total: {} iterations, {} restarts ({:.2}%, {} caused by the box), mean dt {:.4}, KE box/part {:.2e}",
        tot.iters,
        tot.restarts,
        100.0 * tot.restarts as Real / k,
        tot.box_led,
        tot.dt_sum / k,
        tot.kb_sum / tot.kp_sum.max(Real::MIN_POSITIVE)
    );
    println!(
        "# last iteration with |P/P0-1| >= 5%: {approach_end}; iterations within 5%: {} ({:.1}%), restarts there: {}",
        tot.creep_iters,
        100.0 * tot.creep_iters as Real / k,
        tot.creep_restarts
    );
    Ok(())
}
