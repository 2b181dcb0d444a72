//! `jamkit bench`: timings of the engines on fixed cases, for comparison with the reference
//! code and LAMMPS (see the issue notes). Prints one line per case: wall time, iterations and
//! the per-particle cost of a FIRE iteration.

use anyhow::Result;
use jamkit_core::{contacts, rattler_analysis, Harmonic, NeighborList, Packing, Real};
use jamkit_sim::create::{create, CreateParams, Created, Protocol};
use jamkit_sim::shear::{
    find_changes, ChangeEvent, NoObserver, Phase, SearchMode, ShearObserver, ShearParams,
    StepRecord,
};
use jamkit_sim::{minimize, BoxMode, FireParams};
use std::time::Instant;

/// A group of benchmark cases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Group {
    /// Every group below but `fast` and `large` (minutes each).
    All,
    /// Packing creation (both FIRE stages).
    Create,
    /// Creation by the fast path (`--protocol fast`) against FIRE alone (`direct`), side by
    /// side on the same members, at the issue-18 targets (N = 256, P0 = 1e-3 and 1e-7;
    /// N = 1024, P0 = 1e-6), with the cost ratio of P0 = 1e-7 over 1e-3 at N = 256.
    Fast,
    /// One fixed-box FIRE iteration per particle.
    Fire,
    /// The contact-change search.
    Shear,
    /// The contact-change search both ways on the same packings: stepping and event-driven
    /// (`--search event`), relaxations per change and times of each, and their ratios.
    Event,
    /// The full linear response.
    Response,
    /// The HTML report of a synthetic 20,000-member study (target: under a minute).
    Report,
    /// Creation, first contact change and response at N = 16384 (and 65536 with `--full`),
    /// with within-packing parallelism on `--threads` threads and peak memory.
    Large,
}

/// Arguments of `jamkit bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Which group of cases (`all` runs every group but `fast` and `large`).
    #[arg(long, value_enum, default_value_t = Group::All)]
    only: Group,
    /// Packings per creation and shear case (the figure printed is the mean; 1 to 1000).
    #[arg(long, default_value_t = 3, allow_hyphen_values = true, value_parser = crate::values::repeat)]
    repeat: u64,
    /// Also run the slow cases (creation at N = 1024, P = 1e-5 … 1e-7 and N = 256, P = 1e-7 side
    /// by side with FIRE alone; shear at N = 256, P = 1e-4 and N = 1024; event at N = 256,
    /// P = 1e-5 and N = 1024; response at
    /// N = 65536; with `--only large` creation, first contact change and response at
    /// N = 16384 and 65536).
    #[arg(long)]
    full: bool,
    /// Threads of the `large` group (within-packing parallelism).
    #[arg(long, default_value_t = 2, allow_hyphen_values = true, value_parser = crate::values::threads)]
    threads: usize,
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

/// CPU time of the whole process, all threads (s), from /proc/self/stat (Linux; 10 ms
/// ticks): the cost of a multi-threaded case, beside its wall time.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Run the benchmarks.
pub fn run(args: Args) -> Result<()> {
    let slow = |g: Group| g == Group::Large || g == Group::Fast;
    let wants = |g: Group| (args.only == Group::All && !slow(g)) || args.only == g;
    println!("jamkit bench (release build, single thread per case; the large group on --threads)");
    if wants(Group::Create) {
        bench_create(&args)?;
    }
    if wants(Group::Fast) {
        bench_fast(&args)?;
    }
    if wants(Group::Fire) {
        bench_fire()?;
        bench_fire_free(&args)?;
    }
    if wants(Group::Shear) {
        bench_shear(&args)?;
    }
    if wants(Group::Event) {
        bench_event(&args)?;
    }
    if wants(Group::Response) {
        bench_response(&args)?;
    }
    if wants(Group::Report) {
        bench_report()?;
    }
    if args.only == Group::Large {
        bench_large(&args)?;
    }
    Ok(())
}

/// Creation: each case made with FIRE only ([`Protocol::Direct`], the paper's) and with the
/// Newton tail ([`Protocol::Newton`]) on the same members, side by side, with the ratio of
/// CPU times and how many members end in the same minimum (non-rattler positions within
/// 1e-8 R_s after removing the translation). FIRE-only is skipped where it would take hours.
fn bench_create(args: &Args) -> Result<()> {
    let ladder = Protocol::Ladder { start: 1e-4 };
    // (N, P0, the protocol compared with Newton; None: Newton alone)
    let mut cases: Vec<(usize, Real, Option<Protocol>)> = vec![
        (64, 1e-3, Some(Protocol::Direct)),
        (256, 1e-3, Some(Protocol::Direct)),
        (256, 1e-5, Some(Protocol::Direct)),
        (1024, 1e-3, Some(Protocol::Direct)),
        (256, 1e-6, Some(Protocol::Direct)),
        (256, 1e-7, Some(ladder)),
    ];
    if args.full {
        cases.extend([
            (1024, 1e-5, Some(Protocol::Direct)),
            (256, 1e-7, Some(Protocol::Direct)),
            (1024, 1e-6, Some(Protocol::Direct)),
            (1024, 1e-7, Some(Protocol::Direct)),
        ]);
    }
    println!(
        "{:<8} {:>6} {:>8} {:>10} {:>10} {:>12} {:>10} {:>12} {:>8} {:>7} {:>9} {:>6}",
        "case",
        "N",
        "P0",
        "versus",
        "cpu s",
        "iterations",
        "newton s",
        "fire it+nwt",
        "ratio",
        "same",
        "converged",
        "phases"
    );
    for (n, p0, versus) in cases {
        let r = args.repeat as f64;
        let (mut t_other, mut it_other) = (0.0, 0usize);
        let (mut t_newton, mut it_newton, mut steps, mut phases) = (0.0, 0usize, 0usize, 0usize);
        let (mut ok, mut same) = (0u64, 0u64);
        for k in 0..args.repeat {
            let mut params = CreateParams::new(n, p0, 1, k);
            params.protocol = Protocol::Newton;
            let (b, secs) = timed_create(&params)?;
            t_newton += secs;
            it_newton += b.iterations();
            steps += b.newton_steps();
            phases += b.hybrid.map_or(0, |h| h.newton_phases);
            let mut good = b.relax.converged();
            if let Some(other) = versus {
                params.protocol = other;
                let (a, secs) = timed_create(&params)?;
                t_other += secs;
                it_other += a.iterations();
                good &= a.relax.converged();
                same += (same_minimum(&a.packing, &b.packing)? < 1e-8) as u64;
            }
            ok += good as u64;
        }
        let (vs, cpu, its, ratio, same) = match versus {
            Some(v) => (
                v.name(),
                format!("{:.3}", t_other / r),
                format!("{:.0}", it_other as f64 / r),
                format!("{:.1}", t_other / t_newton),
                format!("{same}/{}", args.repeat),
            ),
            None => ("-".into(), "-".into(), "-".into(), "-".into(), "-".into()),
        };
        println!(
            "{:<8} {:>6} {:>8.0e} {:>10} {:>10} {:>12} {:>10.3} {:>12} {:>8} {:>7} {:>7}/{} {:>6.1}",
            "create",
            n,
            p0,
            vs,
            cpu,
            its,
            t_newton / r,
            format!("{:.0}+{:.0}", it_newton as f64 / r, steps as f64 / r),
            ratio,
            same,
            ok,
            args.repeat,
            phases as f64 / r
        );
    }
    Ok(())
}

/// The fast path ([`Protocol::Fast`]) against FIRE alone ([`Protocol::Direct`]) on the same
/// members (mean CPU time of the thread per member, FIRE iterations + Newton steps, how
/// many members' creep phase converged, convergence), and the cost of P0 = 1e-7 over
/// P0 = 1e-3 at N = 256 for each path (issue 18's target: at most 5).
fn bench_fast(args: &Args) -> Result<()> {
    let cases: [(usize, Real); 3] = [(256, 1e-3), (256, 1e-7), (1024, 1e-6)];
    println!(
        "{:<8} {:>6} {:>8} {:>10} {:>12} {:>10} {:>14} {:>8} {:>7} {:>9}",
        "case",
        "N",
        "P0",
        "direct s",
        "direct it",
        "fast s",
        "fast it+nwt",
        "ratio",
        "creep",
        "converged"
    );
    let r = args.repeat as f64;
    let mut at_256 = Vec::new();
    for (n, p0) in cases {
        let (mut t_direct, mut it_direct, mut t_fast, mut it_fast) = (0.0, 0usize, 0.0, 0usize);
        let (mut steps, mut creep, mut ok) = (0usize, 0u64, 0u64);
        for k in 0..args.repeat {
            let mut params = CreateParams::new(n, p0, 1, k);
            let (a, secs) = timed_create(&params)?;
            t_direct += secs;
            it_direct += a.iterations();
            params.protocol = Protocol::Fast;
            let (b, secs) = timed_create(&params)?;
            t_fast += secs;
            it_fast += b.iterations();
            steps += b.newton_steps();
            creep += b.hybrid.is_some_and(|h| h.creep_converged) as u64;
            ok += (a.relax.converged() && b.relax.converged()) as u64;
        }
        if n == 256 {
            at_256.push((t_direct / r, t_fast / r));
        }
        println!(
            "{:<8} {:>6} {:>8.0e} {:>10.3} {:>12.0} {:>10.3} {:>14} {:>8.2} {:>5}/{} {:>7}/{}",
            "fast",
            n,
            p0,
            t_direct / r,
            it_direct as f64 / r,
            t_fast / r,
            format!("{:.0}+{:.0}", it_fast as f64 / r, steps as f64 / r),
            t_direct / t_fast,
            creep,
            args.repeat,
            ok,
            args.repeat
        );
    }
    if let [(d3, f3), (d7, f7)] = at_256[..] {
        println!(
            "fast     cost at N = 256, P0 = 1e-7 over P0 = 1e-3: direct {:.0}, fast {:.0} (target <= 5)",
            d7 / d3,
            f7 / f3
        );
    }
    Ok(())
}

/// Create one packing; returns it and the CPU time of the calling thread (s; wall time if
/// the CPU clock is unavailable). With several threads the CPU time of the pool is not
/// counted, so multi-threaded cases report wall time instead ([`bench_large`]).
fn timed_create(params: &CreateParams) -> Result<(Created, f64)> {
    let t = Instant::now();
    let cpu0 = thread_cpu_seconds();
    let c = create(params)?;
    let secs = match (cpu0, thread_cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => t.elapsed().as_secs_f64(),
    };
    Ok((c, secs))
}

/// Largest distance (R_s) between the non-rattlers of two packings of the same members after
/// removing the mean translation (nearest image, in the first box), plus the largest change of
/// a box entry; infinite when the rattler sets differ.
fn same_minimum(a: &Packing, b: &Packing) -> Result<Real> {
    let rattlers = |p: &Packing| -> Result<Vec<bool>> {
        let mut nl = NeighborList::new(0.3);
        nl.build(p)?;
        Ok(rattler_analysis(p.n(), &contacts(p, &nl)).rattler)
    };
    let ra = rattlers(a)?;
    if ra != rattlers(b)? {
        return Ok(Real::INFINITY);
    }
    let d: Vec<[Real; 2]> = (0..a.n())
        .filter(|&i| !ra[i])
        .map(|i| {
            let ds = [a.frac[i][0] - b.frac[i][0], a.frac[i][1] - b.frac[i][1]];
            a.cell
                .to_cart([ds[0] - ds[0].round(), ds[1] - ds[1].round()])
        })
        .collect();
    let k = d.len().max(1) as Real;
    let mean = d
        .iter()
        .fold([0.0, 0.0], |m, x| [m[0] + x[0] / k, m[1] + x[1] / k]);
    let worst = d
        .iter()
        .map(|x| (x[0] - mean[0]).hypot(x[1] - mean[1]))
        .fold(0.0, Real::max);
    let dbox = (a.cell.lxx() - b.cell.lxx())
        .abs()
        .max((a.cell.lyx() - b.cell.lyx()).abs())
        .max((a.cell.lyy() - b.cell.lyy()).abs());
    Ok(worst.max(dbox))
}

/// The large cases, on `--threads` threads: creation with the Newton tail, the first contact
/// change under shear (`shear --changes 1`) and the linear response of the packing made, each
/// as wall time and CPU time of the whole process (all threads), and the case's peak resident
/// memory. By default N = 1024 at P0 = 1e-7 (the first contact change near jamming); with
/// `--full` also N = 16384 at P0 = 1e-5 and 1e-6 and N = 65536 at 1e-5.
fn bench_large(args: &Args) -> Result<()> {
    let pool = crate::thread_pool(Some(args.threads))?;
    println!(
        "{:<8} {:>6} {:>8} {:>8} {:>16} {:>12} {:>8} {:>16} {:>12} {:>16} {:>10}",
        "case",
        "N",
        "P0",
        "threads",
        "create wall/cpu",
        "fire it+nwt",
        "conv",
        "shear wall/cpu",
        "first γ",
        "resp. wall/cpu",
        "peak MiB"
    );
    let mut cases: Vec<(usize, Real, bool)> = vec![(1024, 1e-7, true)];
    if args.full {
        cases.extend([
            (16384, 1e-5, true),
            (16384, 1e-6, true),
            (65536, 1e-5, true),
        ]);
    }
    // wall and process CPU seconds (all threads) of one phase
    let phase = |t: Instant, cpu0: Option<f64>| {
        let wall = t.elapsed().as_secs_f64();
        let cpu = cpu0
            .and_then(|c| process_cpu_seconds().map(|d| d - c))
            .unwrap_or(f64::NAN);
        format!("{wall:.2}/{cpu:.2}")
    };
    for (n, p0, shear) in cases {
        // "5" resets the peak RSS counter to the current RSS (Linux ≥ 4.0), so the peak
        // printed is this case's; harmless if refused
        let _ = std::fs::write("/proc/self/clear_refs", "5");
        let mut params = CreateParams::new(n, p0, 1, 0);
        params.protocol = Protocol::Newton;
        let (t, cpu0) = (Instant::now(), process_cpu_seconds());
        let c = pool.install(|| create(&params))?;
        let create_s = phase(t, cpu0);
        let (shear_s, gamma) = if shear {
            let sp = ShearParams {
                changes: 1,
                ..Default::default()
            };
            let (t, cpu0) = (Instant::now(), process_cpu_seconds());
            let run = pool.install(|| find_changes(&c.packing, &sp, &mut NoObserver))?;
            let g = run.events.first().map_or(Real::NAN, |e| e.after.gamma);
            (phase(t, cpu0), g)
        } else {
            ("-".into(), Real::NAN)
        };
        let (t, cpu0) = (Instant::now(), process_cpu_seconds());
        let resp = pool.install(|| {
            jamkit_sim::response::linear_response(
                &c.packing,
                &Harmonic::default(),
                &Default::default(),
            )
        });
        let resp_s = phase(t, cpu0);
        println!(
            "{:<8} {:>6} {:>8.0e} {:>8} {:>16} {:>12} {:>8} {:>16} {:>12.4e} {:>16} {:>10.0}",
            "large",
            n,
            p0,
            args.threads,
            create_s,
            format!("{}+{}", c.iterations(), c.newton_steps()),
            c.relax.converged(),
            shear_s,
            gamma,
            match resp {
                Ok(_) => resp_s,
                Err(e) => format!("err: {e}"),
            },
            proc_status_mib("VmHWM:").unwrap_or(f64::NAN)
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
            s[0] += 0.02 * a / p.cell.lxx();
            s[1] += 0.02 * b / p.cell.lyy();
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

/// Cost of one free-box FIRE iteration of creation near jamming (P0 = 1e-5, the paper's
/// protocol): member 0 created with its free-box stage capped at a fixed number of iterations
/// (so the trajectory, and the work, are the same from run to run), `--repeat` times; thread
/// CPU time per iteration, minimum and median over the runs (µs). The iterations include the
/// overlap resolution, the neighbour-list rebuilds and the convergence checks.
fn bench_fire_free(args: &Args) -> Result<()> {
    println!(
        "{:<10} {:>6} {:>8} {:>12} {:>12} {:>14} {:>7}",
        "case", "N", "P0", "iterations", "cpu µs/it min", "cpu µs/it median", "runs"
    );
    for (n, cap) in [(256usize, 40_000usize), (1024, 15_000)] {
        let p0 = 1e-5;
        let mut params = CreateParams::new(n, p0, 1, 0);
        params.fire.max_iter = cap;
        let mut per = Vec::new();
        let mut iterations = 0;
        for _ in 0..args.repeat {
            let (c, secs) = timed_create(&params)?;
            iterations = c.iterations();
            per.push(secs * 1e6 / iterations as f64);
        }
        per.sort_by(f64::total_cmp);
        println!(
            "{:<10} {:>6} {:>8.0e} {:>12} {:>12.2} {:>14.2} {:>7}",
            "fire-free",
            n,
            p0,
            iterations,
            per[0],
            per[per.len() / 2],
            per.len()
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

/// Counts the relaxations a search spends outside the search itself: the start, the G0
/// probe(s) and (stepping search only; the event search takes the modulus from its linear
/// response) the modulus probe after each change.
#[derive(Default)]
struct SharedWork(usize);

impl ShearObserver for SharedWork {
    fn step(&mut self, s: &StepRecord) -> Result<(), jamkit_sim::SimError> {
        self.0 += matches!(s.phase, Phase::Start | Phase::G0 | Phase::Modulus) as usize;
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &Packing) -> Result<(), jamkit_sim::SimError> {
        Ok(())
    }
}

/// The stepping and the event-driven search on the same packings (`--repeat` per case, seeds
/// 0, 1, …): relaxations per change (every relaxation of the run: start, G0 probe, search
/// probes, modulus probes, over the changes found), mean wall and CPU time per packing of
/// each, and the step/event ratios — of all relaxations (`r ratio`) and of the search's own,
/// without the start, G0 and modulus relaxations (`search r`; only the stepping search takes
/// modulus probes); the last
/// column counts the members whose changes agree (pairs, class, overlapping brackets) out of
/// the members run.
fn bench_event(args: &Args) -> Result<()> {
    println!(
        "{:<8} {:>6} {:>8} {:>8} {:>11} {:>11} {:>9} {:>9} {:>9} {:>9} {:>7} {:>8} {:>7} {:>6}",
        "case",
        "N",
        "P0",
        "changes",
        "step r/cc",
        "event r/cc",
        "step s",
        "event s",
        "step cpu",
        "event cpu",
        "r ratio",
        "search r",
        "t ratio",
        "agree"
    );
    let mut cases: Vec<(usize, Real, usize)> = vec![
        (16, 1e-3, 10),
        (64, 1e-3, 10),
        (64, 1e-5, 10),
        (256, 1e-3, 3),
    ];
    if args.full {
        cases.extend([(256, 1e-5, 10), (1024, 1e-3, 3)]);
    }
    let cpu = || thread_cpu_seconds().unwrap_or(f64::NAN);
    for (n, p0, changes) in cases {
        // [step, event]: relaxations, changes found, wall s, cpu s
        let mut relax = [0usize; 2];
        let mut shared = [0usize; 2];
        let mut found = [0usize; 2];
        let mut wall = [0.0; 2];
        let mut cpus = [0.0; 2];
        let mut agree = 0;
        for k in 0..args.repeat {
            let made = create(&CreateParams::new(n, p0, 1, k))?;
            let mut runs = Vec::new();
            for (m, search) in [SearchMode::Step, SearchMode::Event]
                .into_iter()
                .enumerate()
            {
                let params = ShearParams {
                    changes,
                    search,
                    ..Default::default()
                };
                let mut work = SharedWork::default();
                let (t, c0) = (Instant::now(), cpu());
                let run = find_changes(&made.packing, &params, &mut work)?;
                wall[m] += t.elapsed().as_secs_f64();
                cpus[m] += cpu() - c0;
                relax[m] += run.relaxations;
                shared[m] += work.0;
                found[m] += run.events.len();
                runs.push(run);
            }
            let (a, b) = (&runs[0], &runs[1]);
            let same = a.events.len() == b.events.len()
                && a.events.iter().zip(&b.events).all(|(x, y)| {
                    x.change.made == y.change.made
                        && x.change.broken == y.change.broken
                        && x.change.kind == y.change.kind
                        && x.before.dalpha.max(y.before.dalpha)
                            <= x.after.dalpha.min(y.after.dalpha) * (1.0 + 1e-6)
                });
            agree += same as u64;
        }
        let per = |m: usize| relax[m] as f64 / found[m].max(1) as f64;
        let search_per = |m: usize| (relax[m] - shared[m]) as f64 / found[m].max(1) as f64;
        let r = args.repeat as f64;
        println!(
            "{:<8} {:>6} {:>8.0e} {:>8} {:>11.2} {:>11.2} {:>9.3} {:>9.3} {:>9.2} {:>9.2} {:>7.2} {:>8.2} {:>7.2} {:>6}",
            "event",
            n,
            p0,
            changes,
            per(0),
            per(1),
            wall[0] / r,
            wall[1] / r,
            cpus[0] / r,
            cpus[1] / r,
            per(0) / per(1),
            search_per(0) / search_per(1),
            wall[0] / wall[1],
            format!("{agree}/{}", args.repeat)
        );
    }
    Ok(())
}

/// The full linear response (network, assembly, factorisation, three deformations, per-pair
/// predictions) on one core, with peak memory; the packing's preparation is not timed.
/// The report of a 20,020-member synthetic study (65 ensembles × 308 members, with every
/// table the report reads, ~3.9 M contact rows): generation and rendering timed apart.
fn bench_report() -> Result<()> {
    use jamkit_analysis::synth::{synthetic_study, SynthSpec};
    let spec = SynthSpec::default_grid(308, 11);
    let t0 = Instant::now();
    let data = synthetic_study(&spec);
    let generate = t0.elapsed().as_secs_f64();
    let dir = std::env::temp_dir().join(format!("jamkit-bench-report-{}", std::process::id()));
    let t1 = Instant::now();
    let page = jamkit_analysis::write_html_report(&dir, &data)?;
    let render = t1.elapsed().as_secs_f64();
    println!(
        "report   members {:>6}  contact rows {:>8}  generate {generate:.2} s  render {render:.2} s  ({})",
        data.packings.len(),
        data.contacts.len(),
        page.display()
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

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
