//! `jamkit bench`: timings of the engines on fixed cases, for comparison with the reference
//! code and LAMMPS (see the issue notes). Prints one line per case: wall time, iterations and
//! the per-particle cost of a FIRE iteration.

use anyhow::Result;
use jamkit_core::{Harmonic, NeighborList, Real};
use jamkit_sim::create::{create, CreateParams, Protocol};
use jamkit_sim::shear::{find_changes, NoObserver, ShearParams};
use jamkit_sim::{minimize, BoxMode, FireParams};
use std::time::Instant;

/// A group of benchmark cases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Group {
    /// Every group below.
    All,
    /// Packing creation (both FIRE stages).
    Create,
    /// One fixed-box FIRE iteration per particle.
    Fire,
    /// The contact-change search.
    Shear,
    /// The full linear response.
    Response,
}

/// Arguments of `jamkit bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Which group of cases.
    #[arg(long, value_enum, default_value_t = Group::All)]
    only: Group,
    /// Packings per creation and shear case (the figure printed is the mean; 1 to 1000).
    #[arg(long, default_value_t = 3, allow_hyphen_values = true, value_parser = crate::values::repeat)]
    repeat: u64,
    /// Also run the slow cases (creation at N = 1024, P = 1e-5 and N = 256, P = 1e-7; shear at
    /// N = 256, P = 1e-4 and N = 1024; response at N = 65536, whose packing takes minutes to make).
    #[arg(long)]
    full: bool,
}

/// CPU time of the calling thread (s), from /proc/thread-self/stat (Linux; 10 ms ticks).
/// Shown beside wall time because a busy machine inflates wall time but not CPU time.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // fields after the parenthesised command name; utime and stime are fields 14 and 15
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Run the benchmarks.
pub fn run(args: Args) -> Result<()> {
    let wants = |g: Group| args.only == Group::All || args.only == g;
    println!("jamkit bench (release build, single thread per case)");
    if wants(Group::Create) {
        bench_create(&args)?;
    }
    if wants(Group::Fire) {
        bench_fire()?;
    }
    if wants(Group::Shear) {
        bench_shear(&args)?;
    }
    if wants(Group::Response) {
        bench_response(&args)?;
    }
    Ok(())
}

fn bench_create(args: &Args) -> Result<()> {
    let ladder = Protocol::Ladder { start: 1e-4 };
    let mut cases: Vec<(usize, Real, Protocol)> = vec![
        (64, 1e-3, Protocol::Direct),
        (256, 1e-3, Protocol::Direct),
        (256, 1e-5, Protocol::Direct),
        (1024, 1e-3, Protocol::Direct),
        (256, 1e-7, ladder),
    ];
    if args.full {
        cases.extend([
            (1024, 1e-5, Protocol::Direct),
            (256, 1e-7, Protocol::Direct),
            (1024, 1e-7, ladder),
        ]);
    }
    println!(
        "{:<8} {:>6} {:>8} {:>13} {:>10} {:>12} {:>12} {:>10}",
        "case", "N", "P0", "protocol", "seconds", "iterations", "ns/(N·it)", "converged"
    );
    for (n, p0, protocol) in cases {
        let (mut secs, mut iters, mut ok) = (0.0, 0usize, 0u64);
        for k in 0..args.repeat {
            let mut params = CreateParams::new(n, p0, 1, k);
            params.protocol = protocol;
            let t = Instant::now();
            let c = create(&params)?;
            secs += t.elapsed().as_secs_f64();
            iters += c.iterations();
            ok += c.relax.converged() as u64;
        }
        let r = args.repeat as f64;
        println!(
            "{:<8} {:>6} {:>8.0e} {:>13} {:>10.4} {:>12.0} {:>12.1} {:>7}/{}",
            "create",
            n,
            p0,
            protocol.name(),
            secs / r,
            iters as f64 / r,
            secs * 1e9 / (iters as f64 * n as f64),
            ok,
            args.repeat
        );
    }
    Ok(())
}

/// Cost of one fixed-box FIRE iteration per particle: a created packing, perturbed, relaxed
/// for a fixed number of iterations with an unreachable tolerance.
fn bench_fire() -> Result<()> {
    println!(
        "{:<8} {:>6} {:>10} {:>10} {:>12} {:>12} {:>14}",
        "case", "N", "seconds", "cpu s", "iterations", "ns/(N·it)", "cpu ns/(N·it)"
    );
    for n in [256usize, 1024, 4096] {
        let mut p = create(&CreateParams::new(n, 1e-2, 2, 0))?.packing;
        for (k, s) in p.frac.iter_mut().enumerate() {
            // deterministic perturbation of about 0.01 R_s
            let a = (k as Real * 0.618_034).fract() - 0.5;
            let b = (k as Real * 0.414_214).fract() - 0.5;
            s[0] += 0.02 * a / p.cell.lxx;
            s[1] += 0.02 * b / p.cell.lyy;
        }
        let iterations = 20_000_000 / n;
        let params = FireParams {
            max_iter: iterations,
            force_tol: 1e-300,
            stress_tol: 1e-300,
            floor_factor: 0.0,
            ..FireParams::default()
        };
        let mut nl = NeighborList::new(0.3);
        let t = Instant::now();
        let cpu0 = thread_cpu_seconds();
        let out = minimize(
            &mut p,
            &mut nl,
            &Harmonic::default(),
            BoxMode::Fixed,
            &params,
        )?;
        let secs = t.elapsed().as_secs_f64();
        let cpu = cpu0
            .and_then(|c0| thread_cpu_seconds().map(|c1| c1 - c0))
            .unwrap_or(f64::NAN);
        anyhow::ensure!(
            out.iterations > 0,
            "FIRE benchmark stopped at once: {:?}",
            out.reason
        );
        let per = |t: f64| t * 1e9 / (out.iterations as f64 * n as f64);
        println!(
            "{:<8} {:>6} {:>10.4} {:>10.2} {:>12} {:>12.1} {:>14.1}",
            "fire",
            n,
            secs,
            cpu,
            out.iterations,
            per(secs),
            per(cpu)
        );
    }
    Ok(())
}

/// The contact-change search with the default schedule (the reference code: about 3.3 s for
/// three changes at N = 16, 1.5 s (N = 64) and 9 s (N = 256) for the first at P = 1e-3).
fn bench_shear(args: &Args) -> Result<()> {
    println!(
        "{:<8} {:>6} {:>8} {:>8} {:>10} {:>12}",
        "case", "N", "P0", "changes", "seconds", "relaxations"
    );
    let mut cases: Vec<(usize, Real, usize)> = vec![(16, 1e-3, 3), (64, 1e-3, 1), (256, 1e-3, 1)];
    if args.full {
        cases.extend([(256, 1e-4, 1), (1024, 1e-3, 1)]);
    }
    for (n, p0, changes) in cases {
        let (mut secs, mut relax) = (0.0, 0usize);
        for k in 0..args.repeat {
            let made = create(&CreateParams::new(n, p0, 1, k))?;
            let params = ShearParams {
                changes,
                ..Default::default()
            };
            let t = Instant::now();
            let run = find_changes(&made.packing, &params, &mut NoObserver)?;
            secs += t.elapsed().as_secs_f64();
            relax += run.relaxations;
        }
        let r = args.repeat as f64;
        println!(
            "{:<8} {:>6} {:>8.0e} {:>8} {:>10.4} {:>12.0}",
            "shear",
            n,
            p0,
            changes,
            secs / r,
            relax as f64 / r
        );
    }
    Ok(())
}

/// The full linear response (network, assembly, factorisation, three deformations, per-pair
/// predictions) on one core, with peak memory; the packing's preparation is not timed.
fn bench_response(args: &Args) -> Result<()> {
    println!(
        "{:<8} {:>6} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "case", "N", "seconds", "assembly", "factor", "solves", "predict", "peak MiB"
    );
    let mut sizes = vec![1024usize, 4096];
    if args.full {
        sizes.push(65536);
    }
    for n in sizes {
        let p = jamkit_sim::response::benchmark_packing(n, 1)?;
        // "5" resets the peak RSS counter to the current RSS (Linux ≥ 4.0); harmless if refused
        let _ = std::fs::write("/proc/self/clear_refs", "5");
        let t = Instant::now();
        let r = jamkit_sim::response::linear_response(
            &p,
            &Harmonic::default(),
            &jamkit_sim::response::ResponseParams {
                par: faer::Par::Seq,
                ..Default::default()
            },
        )?;
        let wall = t.elapsed().as_secs_f64();
        let t = &r.timings;
        println!(
            "{:<8} {:>6} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>12.0}",
            "response",
            n,
            wall,
            t.network + t.assembly,
            t.symbolic + t.numeric,
            t.solve,
            t.predictions,
            proc_status_mib("VmHWM:").unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

/// A memory figure of /proc/self/status in MiB (VmHWM: the peak resident set, since the last
/// reset through /proc/self/clear_refs); `None` off Linux.
fn proc_status_mib(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
