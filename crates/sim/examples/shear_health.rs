//! Health check of the contact-change search on a study-sized ensemble: creates members with
//! `jamkit_sim::create` over a grid of N and P0, searches a number of contact changes in each
//! under every requested search and boundary condition, and counts how the searches end
//! (issues 9 and 20: searches that stop `not_converged`).
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example shear_health -- \
//!     [--n 16,32,64] [--p 1e-6,1e-5,1e-4,1e-3,1e-2,1e-1] [--count 150] \
//!     [--grid "16:1e-7,1e-6:50;256:1e-2:3"] [--changes 5] [--search step,event] \
//!     [--boundary fixed-area,fixed-pressure,fixed-shear-stress,fixed-pressure-and-shear-stress] \
//!     [--seed 1] [--threads 2] [--ladder]
//! ```
//!
//! `--grid` replaces `--n`, `--p` and `--count` by a list of `N:P0,P0,…:count` groups (so that
//! a scan can weight small N). Every member is sheared under each search × boundary. One line
//! per finished member goes to stderr as it finishes (`done N P0 #index` and its searches'
//! stops), so the counts of an interrupted scan can be read off. Prints, per N and per search
//! and boundary, the stop reasons, the relaxations that needed FIRE and that nudged a loaded
//! rattler, the slowest search, the totals per stop reason, and one line per search that
//! stopped `not_converged` (with the outcome of its last relaxation).

use jamkit_core::{Packing, Real};
use jamkit_sim::create::{create, CreateParams, Protocol};
use jamkit_sim::shear::{
    find_changes, ChangeEvent, SearchMode, ShearObserver, ShearParams, StepRecord, StopReason,
};
use jamkit_sim::{Boundary, SimError};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// Keeps the last relaxation and counts fallbacks.
#[derive(Default)]
struct Watch {
    last: Option<StepRecord>,
    fire: usize,
    nudges: usize,
    steps: usize,
}

impl ShearObserver for Watch {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        self.steps += 1;
        self.fire += s.relaxation.fire_fallback as usize;
        self.nudges += s.relaxation.nudges;
        self.last = Some(*s);
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        Ok(())
    }
}

/// One search of one member.
struct Run {
    n: usize,
    p0: Real,
    index: u64,
    search: SearchMode,
    boundary: Boundary,
    stop: StopReason,
    events: usize,
    seconds: f64,
    watch: Watch,
}

fn list<T: std::str::FromStr>(s: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    s.split(',').map(|x| x.trim().parse().unwrap()).collect()
}

/// `N:P0,P0,…:count` groups separated by `;`.
fn grid(s: &str) -> Vec<(usize, Real, u64)> {
    let mut jobs = Vec::new();
    for group in s.split(';').filter(|g| !g.trim().is_empty()) {
        let parts: Vec<&str> = group.split(':').collect();
        assert_eq!(parts.len(), 3, "grid group {group}: N:P0,P0,…:count");
        let n: usize = parts[0].trim().parse().unwrap();
        let count: u64 = parts[2].trim().parse().unwrap();
        for p in list::<Real>(parts[1]) {
            jobs.extend((0..count).map(|i| (n, p, i)));
        }
    }
    jobs
}

fn main() {
    let mut ns: Vec<usize> = vec![16, 32, 64];
    let mut ps: Vec<Real> = vec![1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1];
    let (mut count, mut changes, mut seed, mut threads) = (150u64, 5usize, 1u64, 2usize);
    let mut groups: Option<String> = None;
    let mut searches = vec![SearchMode::Step];
    let mut boundaries = vec![Boundary::FixedArea];
    let mut ladder = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut k = 0;
    while k < args.len() {
        let v = args.get(k + 1).map(String::as_str).unwrap_or("");
        match args[k].as_str() {
            "--n" => ns = list(v),
            "--p" => ps = list(v),
            "--count" => count = v.parse().unwrap(),
            "--grid" => groups = Some(v.to_string()),
            "--changes" => changes = v.parse().unwrap(),
            "--seed" => seed = v.parse().unwrap(),
            "--threads" => threads = v.parse().unwrap(),
            "--search" => {
                searches = v
                    .split(',')
                    .map(|s| match s.trim() {
                        "step" => SearchMode::Step,
                        "event" => SearchMode::Event,
                        other => panic!("unknown search {other}"),
                    })
                    .collect()
            }
            "--boundary" => boundaries = list(v),
            "--ladder" => {
                ladder = true;
                k += 1;
                continue;
            }
            a => panic!("unknown argument {a}"),
        }
        k += 2;
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .unwrap();
    let mut jobs: Vec<(usize, Real, u64)> = match &groups {
        Some(g) => grid(g),
        None => ns
            .iter()
            .flat_map(|&n| {
                ps.iter()
                    .flat_map(move |&p| (0..count).map(move |i| (n, p, i)))
            })
            .collect(),
    };
    // the cheap members first (small N, high P0), so that an interrupted scan has counted
    // as many searches as it could
    jobs.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)).then(a.2.cmp(&b.2)));
    let t0 = Instant::now();
    let runs: Vec<Run> = jobs
        .par_iter()
        .flat_map_iter(|&(n, p0, index)| {
            let mut cp = CreateParams::new(n, p0, seed, index);
            if ladder {
                cp.protocol = Protocol::Ladder { start: 1e-4 };
            }
            let made = create(&cp).unwrap();
            assert!(made.relax.converged(), "creation N={n} P={p0} #{index}");
            let mut out = Vec::new();
            for &search in &searches {
                for &boundary in &boundaries {
                    let params = ShearParams {
                        changes,
                        search,
                        boundary,
                        ..Default::default()
                    };
                    let mut watch = Watch::default();
                    let t = Instant::now();
                    let run = find_changes(&made.packing, &params, &mut watch).unwrap();
                    out.push(Run {
                        n,
                        p0,
                        index,
                        search,
                        boundary,
                        stop: run.stop,
                        events: run.events.len(),
                        seconds: t.elapsed().as_secs_f64(),
                        watch,
                    });
                }
            }
            let stops: Vec<String> = out
                .iter()
                .map(|r| format!("{}/{}:{}", r.search.as_str(), r.boundary, r.stop.as_str()))
                .collect();
            eprintln!(
                "done N={n} P={p0:e} #{index} at {:.0} s: {}",
                t0.elapsed().as_secs_f64(),
                stops.join(" ")
            );
            out
        })
        .collect();
    println!(
        "{} searches of {} members (seed {seed}, {changes} changes each) in {:.0} s",
        runs.len(),
        jobs.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut by_n: BTreeMap<(usize, &str, Boundary), Vec<&Run>> = BTreeMap::new();
    for r in &runs {
        by_n.entry((r.n, r.search.as_str(), r.boundary))
            .or_default()
            .push(r);
    }
    println!(
        "{:>5} {:>6} {:>31} {:>8} {:>10} {:>10} {:>13} {:>9} {:>10} {:>8} {:>8} {:>8} {:>10}",
        "N",
        "search",
        "boundary",
        "searches",
        "completed",
        "max_strain",
        "lost_rigidity",
        "not_conv",
        "no_minimum",
        "no_first",
        "fire",
        "nudges",
        "slowest s"
    );
    for ((n, search, boundary), rs) in &by_n {
        let c = |f: &dyn Fn(&Run) -> bool| rs.iter().filter(|r| f(r)).count();
        let slowest = rs.iter().map(|r| r.seconds).fold(0.0, f64::max);
        println!(
            "{:>5} {:>6} {:>31} {:>8} {:>10} {:>10} {:>13} {:>9} {:>10} {:>8} {:>8} {:>8} {:>10.2}",
            n,
            search,
            boundary.as_str(),
            rs.len(),
            c(&|r| r.stop == StopReason::Completed),
            c(&|r| r.stop == StopReason::MaxStrain),
            c(&|r| r.stop == StopReason::LostRigidity),
            c(&|r| matches!(r.stop, StopReason::NotConverged)),
            c(&|r| r.stop == StopReason::NoNearbyMinimum),
            c(&|r| matches!(r.stop, StopReason::NotConverged) && r.events == 0),
            rs.iter().map(|r| r.watch.fire).sum::<usize>(),
            rs.iter().map(|r| r.watch.nudges).sum::<usize>(),
            slowest
        );
    }
    let mut totals: BTreeMap<&str, usize> = BTreeMap::new();
    for r in &runs {
        *totals.entry(r.stop.as_str()).or_default() += 1;
    }
    let line: Vec<String> = totals.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("stops: {}", line.join(", "));
    let total = runs
        .iter()
        .filter(|r| matches!(r.stop, StopReason::NotConverged))
        .count();
    println!("not_converged: {total}");
    for r in &runs {
        if matches!(r.stop, StopReason::NotConverged) {
            let last = r.watch.last.as_ref().unwrap();
            let o = &last.relaxation.outcome;
            println!(
                "  N={} P={:e} #{} {} {}: {:?} after {} events, {:.2} s; last {:?} at Δα \
                 {:.6e}: {:?}, residual {:.3e}, tol {:.3e}, floor {:.3e}, {} iterations, \
                 fire {}, nudges {}",
                r.n,
                r.p0,
                r.index,
                r.search.as_str(),
                r.boundary,
                r.stop,
                r.events,
                r.seconds,
                last.phase,
                last.state.dalpha,
                o.reason,
                o.residuals.force,
                o.tolerance,
                o.floor,
                o.iterations,
                last.relaxation.fire_fallback,
                last.relaxation.nudges
            );
        }
    }
}
