//! The event-driven contact-change search against the stepping search on created packings
//! (issue 11): every member is searched both ways, the changes are compared (class, pairs,
//! overlapping brackets) up to the first difference, and every difference is examined.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example event_compare -- \
//!     [--count 100] [--changes 10] [--n 16,32,64,128,256] [--p 1e-6,1e-5,1e-4,1e-3,1e-2] \
//!     [--seed 1] [--threads 2] [--boundary fixed-area]
//! ```
//!
//! Under a free box (issue 11), 20 members per boundary (`--count 20 --n 16,32,64,128
//! --boundary B`, ten changes each): changes agreeing / compared up to the first difference,
//! ratio step/event of relaxations per change (total, search only), with the prediction's box
//! held fixed (before 410dcd8) and with the box's linear response (`linear_response_under`):
//!
//! | boundary | agree, box held | agree, box response | ratio, box held | ratio, box response |
//! |---|---|---|---|---|
//! | fixed-pressure | 174/179 | 174/179 | 1.24 (1.26) | 3.11 (3.50) |
//! | fixed-shear-stress | 111/120 | 110/120 | 0.58 (0.57) | 3.14 (3.53) |
//! | fixed-pressure-and-shear-stress | 136/146 | 129/140 | 0.54 (0.52) | 2.90 (3.21) |
//!
//! Linear-response predictions per change fell from 8.0 / 24.2 / 28.0 to 4.1 / 4.3 / 4.4,
//! bisections of unpredicted crossings from 6.7 / 12.2 / 10.9 to 0.03 / 0.14 / 0.03 per
//! change. Every difference of the runs with the box response is a bistable window (one
//! search jumped onto the other branch) or, at N 128 P0 1e-5 #0, the same bracket landing on
//! another state after a loss of rigidity; the fixed-pressure differences are the same five.
//!
//! At fixed area (`--count 100 --changes 10`), before and after the rattlers' cages
//! ([`jamkit_sim::shear::cage`]: a former rattler joining predicted like a pair's change):
//!
//! | | agree | ratio (search only) | rattler_join bisections per change |
//! |---|---|---|---|
//! | no cages (1b9f534) | 892/901 | 3.78 (4.43) | 0.906 |
//! | single rattlers' cages | 892/901 | 4.28 (5.19) | 0.188 |
//! | and clusters' cages | 892/901 | 4.39 (5.36) | 0.041 |
//!
//! Under fixed-pressure-and-shear-stress (`--count 20 --n 16,32,64,128`): 129/140 agree both
//! ways, ratio 2.90 (3.21) → 3.25 (3.66), rattler_join bisections 0.970 → 0.183 per change.
//!
//! At fixed area (issue 11), the second-order first prediction of each search (event.rs:
//! the gaps' curvatures from the forward difference of the linear response along the path's
//! tangent, one response solve per search), against the linear one before it (1b9f534),
//! `--count 100 --changes 10` and `--count 20`:
//!
//! | members | agree, linear | agree, second order | ratio, linear | ratio, second order |
//! |---|---|---|---|---|
//! | 100 | 892/901 | 890/899 | 3.78 (4.43) | 3.92 (4.63) |
//! | 20 | 180/181 | 180/181 | 3.90 (4.60) | 4.05 (4.82) |
//!
//! Per change (100 members): approach probes 1.42 → 1.23, searches' relaxations 5.20 → 4.97,
//! 1.00 curvature solve (a response of a displaced state, no relaxation); the ten differences
//! are the same kinds as before (nine of them the same members; N 128 P0 1e-6 #1 change 8 is
//! new, the same bracket landing on another state, and N 256 P0 1e-6 #0 is gone). The central
//! difference (two solves) gave 897/905 and 3.91 (4.62).
//!
//! `--count` members in all, spread round-robin over the (N, P0) grid. Prints one line per
//! member, one per difference with its diagnosis, and the totals: changes compared and
//! agreeing, relaxations per change of each search and their ratio, wall time of each.
//!
//! Diagnosis of a difference at change k (the searches agree before it, so both start from
//! the same network):
//! * *step skipped*: the event search found its change below the stepping search's last
//!   unchanged state. Its changed state, relaxed on from there to that strain, either returns
//!   to the reference network (a change that came and went within one step: the stepping
//!   search stepped over it) or stays changed (the stepping search's jump landed on the
//!   unchanged branch of a bistable window);
//! * *event skipped*: the reverse, with the roles swapped (the prediction jumped over a change
//!   it did not predict);
//! * *same bracket*: the brackets overlap but the pairs or classes differ.

#[path = "../tests/common/event_compare.rs"]
mod event_compare;

use event_compare::{compare, Breakdown, Tally};
use jamkit_core::{Packing, Real};
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::shear::{find_changes, ChangeRun, SearchMode, ShearParams, ShearPath};
use rayon::prelude::*;
use std::time::Instant;

struct Member {
    n: usize,
    p0: Real,
    index: u64,
    event: ChangeRun,
    step: ChangeRun,
    event_tally: Tally,
    step_tally: Tally,
    event_secs: f64,
    step_secs: f64,
    packing: Packing,
}

fn list<T: std::str::FromStr>(s: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    s.split(',').map(|x| x.trim().parse().unwrap()).collect()
}

/// Whether the state relaxed from `changed` (a state with change k) on to strain `to` (Δα)
/// has returned to the network before the change.
fn reverts(m: &Member, params: &ShearParams, k: usize, changed: &Packing, to: Real) -> bool {
    let mut path = ShearPath::new(&m.packing, params);
    // the network the search was referenced to: the start, or just after change k − 1
    let reference = if k == 0 {
        path.relax_at(&m.packing, 0.0).unwrap().analysis
    } else {
        let e = &m.step.events[k - 1];
        path.relax_at(&m.step_tally.after[k - 1], e.after.dalpha)
            .unwrap()
            .analysis
    };
    let s = path.relax_at(changed, to).unwrap();
    s.analysis.network == reference.network
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str, d: &str| -> String {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
            .unwrap_or_else(|| d.to_owned())
    };
    let count: usize = get("--count", "100").parse().unwrap();
    let changes: usize = get("--changes", "10").parse().unwrap();
    let ns: Vec<usize> = list(&get("--n", "16,32,64,128,256"));
    let ps: Vec<Real> = list(&get("--p", "1e-6,1e-5,1e-4,1e-3,1e-2"));
    let seed: u64 = get("--seed", "1").parse().unwrap();
    let threads: usize = get("--threads", "2").parse().unwrap();
    let boundary: jamkit_sim::Boundary = match get("--boundary", "fixed-area").parse() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("--boundary: {e}");
            std::process::exit(2);
        }
    };
    let grid: Vec<(usize, Real)> = ns
        .iter()
        .flat_map(|&n| ps.iter().map(move |&p| (n, p)))
        .collect();
    let jobs: Vec<(usize, Real, u64)> = (0..count)
        .map(|k| {
            let (n, p) = grid[k % grid.len()];
            (n, p, (k / grid.len()) as u64)
        })
        .collect();
    let step = ShearParams {
        changes,
        boundary,
        ..Default::default()
    };
    let event = ShearParams {
        search: SearchMode::Event,
        ..step.clone()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let t0 = Instant::now();
    let mut members: Vec<Member> = pool.install(|| {
        jobs.par_iter()
            .map(|&(n, p0, index)| {
                let packing = create(&CreateParams::new(n, p0, seed, index))
                    .unwrap()
                    .packing;
                let (mut ea, mut sa) = (Tally::default(), Tally::default());
                let t = Instant::now();
                let ev = find_changes(&packing, &event, &mut ea).unwrap();
                let event_secs = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let st = find_changes(&packing, &step, &mut sa).unwrap();
                let step_secs = t.elapsed().as_secs_f64();
                Member {
                    n,
                    p0,
                    index,
                    event: ev,
                    step: st,
                    event_tally: ea,
                    step_tally: sa,
                    event_secs,
                    step_secs,
                    packing,
                }
            })
            .collect()
    });
    members.sort_by(|a, b| {
        (a.n, a.p0, a.index)
            .partial_cmp(&(b.n, b.p0, b.index))
            .unwrap()
    });
    let tol = step.schedule.bracket_tol;
    let (mut compared, mut agreed, mut same_runs) = (0, 0, 0);
    let (mut relax_e, mut relax_s, mut found_e, mut found_s) = (0, 0, 0, 0);
    let (mut secs_e, mut secs_s, mut preds) = (0.0, 0.0, 0);
    let mut diffs: Vec<String> = Vec::new();
    let mut breakdown = Breakdown::default();
    for m in &members {
        breakdown.add(&m.event, &m.event_tally, &m.step, &m.step_tally);
        let c = compare(&m.event.events, &m.step.events, tol);
        let both = m.event.events.len().min(m.step.events.len());
        compared += c.at.map_or(both, |k| k + 1);
        agreed += c.agreed;
        relax_e += m.event.relaxations;
        relax_s += m.step.relaxations;
        found_e += m.event.events.len();
        found_s += m.step.events.len();
        secs_e += m.event_secs;
        secs_s += m.step_secs;
        preds += m.event.predictions;
        let same = c.difference.is_none()
            && m.event.events.len() == m.step.events.len()
            && m.event.stop == m.step.stop;
        same_runs += same as usize;
        println!(
            "N {:>4} P0 {:.0e} #{}: {}/{} agree; relaxations event {} step {}; stops {} / {}",
            m.n,
            m.p0,
            m.index,
            c.agreed,
            both,
            m.event.relaxations,
            m.step.relaxations,
            m.event.stop.as_str(),
            m.step.stop.as_str()
        );
        if let (Some(k), Some(d)) = (c.at, c.difference.as_ref()) {
            let (e, s) = (&m.event.events[k], &m.step.events[k]);
            let diagnosis = if e.after.dalpha < s.before.dalpha {
                let back = reverts(m, &step, k, &m.event_tally.after[k], s.before.dalpha);
                if back {
                    "step skipped: the event search's change reverts before the stepping search's last unchanged strain (a change within one step)"
                } else {
                    "step skipped: the event search's change persists at the stepping search's last unchanged strain (bistable window: the step landed on the old branch)"
                }
            } else if s.after.dalpha < e.before.dalpha {
                let back = reverts(m, &step, k, &m.step_tally.after[k], e.before.dalpha);
                if back {
                    "event skipped: the stepping search's change reverts before the event search's last unchanged strain (a change within one predicted jump)"
                } else {
                    "event skipped: the stepping search's change persists at the event search's last unchanged strain (bistable window)"
                }
            } else {
                "same bracket, different pairs or class"
            };
            let line = format!(
                "N {} P0 {:.0e} #{}: {d}\n    {diagnosis}",
                m.n, m.p0, m.index
            );
            println!("  {line}");
            diffs.push(line);
        } else if !same {
            let line = format!(
                "N {} P0 {:.0e} #{}: {} vs {} changes, stops {} / {}",
                m.n,
                m.p0,
                m.index,
                m.event.events.len(),
                m.step.events.len(),
                m.event.stop.as_str(),
                m.step.stop.as_str()
            );
            println!("  {line}");
            diffs.push(line);
        }
    }
    println!(
        "\n{} members, {changes} changes requested each, boundary {}",
        members.len(),
        boundary.as_str()
    );
    println!("identical runs (every change, same stop): {same_runs}");
    println!("changes compared {compared}, agreeing {agreed}");
    println!("differences: {}", diffs.len());
    for d in &diffs {
        println!("  {d}");
    }
    let per = |r: usize, f: usize| r as Real / f.max(1) as Real;
    println!(
        "relaxations per change: event {:.2} ({relax_e} / {found_e}), step {:.2} ({relax_s} / {found_s}), ratio {:.2}",
        per(relax_e, found_e),
        per(relax_s, found_s),
        per(relax_s, found_s) / per(relax_e, found_e)
    );
    println!(
        "linear-response predictions per change (event): {:.2}",
        per(preds, found_e)
    );
    print!("{}", breakdown.table());
    println!(
        "wall time (summed over members): event {secs_e:.1} s, step {secs_s:.1} s, ratio {:.2}; total {:.1} s",
        secs_s / secs_e,
        t0.elapsed().as_secs_f64()
    );
}
