//! Health check of the contact-change search on a study-sized ensemble: creates members with
//! `jamkit_sim::create` over a grid of N and P0, searches a number of contact changes in each
//! and counts how the searches end (issue 9: searches that stop `not_converged`).
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example shear_health -- \
//!     [--n 16,32,64] [--p 1e-6,1e-5,1e-4,1e-3,1e-2,1e-1] [--count 150] [--changes 5] \
//!     [--seed 1] [--threads 2] [--ladder]
//! ```
//!
//! Prints, per N, the stop reasons, the number of relaxations that needed FIRE and that
//! nudged a loaded rattler, the slowest member, and one line per member that did not complete
//! (with the outcome of its last relaxation).

use jamkit_core::{Packing, Real};
use jamkit_sim::create::{create, CreateParams, Protocol};
use jamkit_sim::shear::{
    find_changes, ChangeEvent, ShearObserver, ShearParams, StepRecord, StopReason,
};
use jamkit_sim::SimError;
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

struct Member {
    n: usize,
    p0: Real,
    index: u64,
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

fn main() {
    let mut ns: Vec<usize> = vec![16, 32, 64];
    let mut ps: Vec<Real> = vec![1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1];
    let (mut count, mut changes, mut seed, mut threads) = (150u64, 5usize, 1u64, 2usize);
    let mut ladder = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut k = 0;
    while k < args.len() {
        let v = args.get(k + 1).map(String::as_str).unwrap_or("");
        match args[k].as_str() {
            "--n" => ns = list(v),
            "--p" => ps = list(v),
            "--count" => count = v.parse().unwrap(),
            "--changes" => changes = v.parse().unwrap(),
            "--seed" => seed = v.parse().unwrap(),
            "--threads" => threads = v.parse().unwrap(),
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
    let jobs: Vec<(usize, Real, u64)> = ns
        .iter()
        .flat_map(|&n| {
            ps.iter()
                .flat_map(move |&p| (0..count).map(move |i| (n, p, i)))
        })
        .collect();
    let t0 = Instant::now();
    let members: Vec<Member> = jobs
        .par_iter()
        .map(|&(n, p0, index)| {
            let mut cp = CreateParams::new(n, p0, seed, index);
            if ladder {
                cp.protocol = Protocol::Ladder { start: 1e-4 };
            }
            let made = create(&cp).unwrap();
            assert!(made.relax.converged(), "creation N={n} P={p0} #{index}");
            let params = ShearParams {
                changes,
                ..Default::default()
            };
            let mut watch = Watch::default();
            let t = Instant::now();
            let run = find_changes(&made.packing, &params, &mut watch).unwrap();
            Member {
                n,
                p0,
                index,
                stop: run.stop,
                events: run.events.len(),
                seconds: t.elapsed().as_secs_f64(),
                watch,
            }
        })
        .collect();
    println!(
        "{} members (seed {seed}, {changes} changes each) in {:.0} s",
        members.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut by_n: BTreeMap<usize, Vec<&Member>> = BTreeMap::new();
    for m in &members {
        by_n.entry(m.n).or_default().push(m);
    }
    println!(
        "{:>5} {:>7} {:>10} {:>10} {:>13} {:>9} {:>8} {:>8} {:>8} {:>10}",
        "N",
        "members",
        "completed",
        "max_strain",
        "lost_rigidity",
        "not_conv",
        "no_first",
        "fire",
        "nudges",
        "slowest s"
    );
    for (n, ms) in &by_n {
        let c = |f: &dyn Fn(&Member) -> bool| ms.iter().filter(|m| f(m)).count();
        let slowest = ms.iter().map(|m| m.seconds).fold(0.0, f64::max);
        println!(
            "{:>5} {:>7} {:>10} {:>10} {:>13} {:>9} {:>8} {:>8} {:>8} {:>10.2}",
            n,
            ms.len(),
            c(&|m| m.stop == StopReason::Completed),
            c(&|m| m.stop == StopReason::MaxStrain),
            c(&|m| m.stop == StopReason::LostRigidity),
            c(&|m| matches!(m.stop, StopReason::NotConverged)),
            c(&|m| matches!(m.stop, StopReason::NotConverged) && m.events == 0),
            ms.iter().map(|m| m.watch.fire).sum::<usize>(),
            ms.iter().map(|m| m.watch.nudges).sum::<usize>(),
            slowest
        );
    }
    let total = members
        .iter()
        .filter(|m| matches!(m.stop, StopReason::NotConverged))
        .count();
    println!("not_converged: {total}");
    for m in &members {
        if matches!(m.stop, StopReason::NotConverged) {
            let last = m.watch.last.as_ref().unwrap();
            let o = &last.relaxation.outcome;
            println!(
                "  N={} P={:e} #{}: {:?} after {} events, {:.2} s; last {:?} at Δα {:.6e}: {:?}, \
                 residual {:.3e}, tol {:.3e}, floor {:.3e}, {} iterations, fire {}, nudges {}",
                m.n,
                m.p0,
                m.index,
                m.stop,
                m.events,
                m.seconds,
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
