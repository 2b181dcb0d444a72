//! # jamkit-analysis
//!
//! Ensemble statistics and the study report, computed from a study's stored tables
//! ([`jamkit_io::tables::StudyTables`]) only: nothing here re-simulates.
//!
//! Per ensemble (N, P0): means with standard errors of φ, Z, excess contacts, the shear
//! modulus G0 from simulation and G from linear response, the first contact-change strain γ*
//! and its class fractions, and how well linear response predicts the first change (same pair,
//! and the ratio γ*_LR/γ*). The scaling variable N²P of the paper is listed with each ensemble.

pub mod data;
pub mod figures;
pub mod plot;
pub mod report;
pub mod stats;
pub mod summary;
pub mod synth;
pub mod tables;

pub use report::write_html_report;
pub use tables::{from_tables, read_study_data};

use jamkit_core::{Boundary, ChangeKind, StopReason};
use jamkit_io::tables::{EventRow, PackingRow, ResponseRow, StudyTables};
use serde::Serialize;
use std::collections::HashMap;
use std::fmt::Write as _;

/// Mean and standard error of the mean of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Sample mean.
    pub mean: f64,
    /// Standard error of the mean (NaN for fewer than two values).
    pub sem: f64,
    /// Sample size.
    pub count: usize,
}

impl Estimate {
    /// The estimate of `values` (NaN mean for an empty sample).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                sem: f64::NAN,
                count: 0,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sem = if n > 1 {
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        } else {
            f64::NAN
        };
        Self {
            mean,
            sem,
            count: n,
        }
    }
}

/// Statistics of one (N, P0) ensemble.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnsembleStats {
    /// Number of disks.
    pub n: usize,
    /// Target pressure (k).
    pub p0: f64,
    /// The paper's scaling variable N²·P0.
    pub n2p: f64,
    /// Members.
    pub members: usize,
    /// Members whose creation converged.
    pub converged: usize,
    /// Packing fraction.
    pub phi: Estimate,
    /// Contact number among non-rattlers.
    pub z: Estimate,
    /// Excess contacts N_c − (2N'+1).
    pub excess_contacts: Estimate,
    /// Simulated G0 (k, per unit γ).
    pub g0: Estimate,
    /// Linear-response G (k, per unit γ).
    pub g_lr: Estimate,
    /// Members stable to all box deformations (linear response).
    pub stable: usize,
    /// First contact-change strain γ* (simulation).
    pub gamma_first: Estimate,
    /// Fractions of first changes by class: break, make, make_rattler, mixed.
    pub first_kind_fractions: [f64; 4],
    /// Mean number of changes found per member.
    pub changes: Estimate,
    /// Members with a simulated first change and a prediction.
    pub predicted: usize,
    /// Of those, the predicted first change is the simulated pair.
    pub predicted_pair_correct: usize,
    /// γ*_LR / γ*_sim for those.
    pub prediction_ratio: Estimate,
    /// Members with a recorded problem (a stage without result).
    pub with_problems: usize,
}

const KINDS: &[ChangeKind] = ChangeKind::ALL;

/// A member's keys with P0 as bits (hashable).
type Key = (u32, u64, u64, u64);

fn key_of(n: u32, p0: f64, seed: u64, index: u64) -> Key {
    (n, p0.to_bits(), seed, index)
}

/// Per member: its first event and its unstrained response.
struct Lookup<'a> {
    first: HashMap<Key, &'a EventRow>,
    response0: HashMap<Key, &'a ResponseRow>,
}

impl<'a> Lookup<'a> {
    fn new(t: &'a StudyTables) -> Self {
        Self {
            first: t
                .events
                .iter()
                .filter(|e| e.event == 1)
                .map(|e| (key_of(e.n, e.p0, e.seed, e.index), e))
                .collect(),
            response0: t
                .response
                .iter()
                .filter(|r| r.state == 0)
                .map(|r| (key_of(r.n, r.p0, r.seed, r.index), r))
                .collect(),
        }
    }
}

/// Group the members of a study by (N, P0) and compute the statistics, in (N, P0) order.
pub fn ensembles(tables: &StudyTables) -> Vec<EnsembleStats> {
    let look = Lookup::new(tables);
    let mut keys: Vec<(u32, f64)> = tables.packings.iter().map(|r| (r.n, r.p0)).collect();
    keys.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    keys.dedup();
    keys.into_iter()
        .map(|(n, p0)| {
            let rs: Vec<&PackingRow> = tables
                .packings
                .iter()
                .filter(|r| r.n == n && r.p0 == p0)
                .collect();
            stats(n as usize, p0, &rs, &look)
        })
        .collect()
}

fn stats(n: usize, p0: f64, rs: &[&PackingRow], look: &Lookup) -> EnsembleStats {
    let col = |f: &dyn Fn(&PackingRow) -> Option<f64>| -> Estimate {
        Estimate::of(
            &rs.iter()
                .filter_map(|r| f(r))
                .filter(|v| v.is_finite())
                .collect::<Vec<_>>(),
        )
    };
    let key = |r: &PackingRow| key_of(r.n, r.p0, r.seed, r.index);
    let firsts: Vec<&EventRow> = rs
        .iter()
        .filter_map(|r| look.first.get(&key(r)).copied())
        .collect();
    let responses: Vec<&ResponseRow> = rs
        .iter()
        .filter_map(|r| look.response0.get(&key(r)).copied())
        .collect();
    let mut kinds = [0.0; 4];
    for e in &firsts {
        if let Some(k) = KINDS.iter().position(|k| *k == e.kind) {
            kinds[k] += 1.0;
        }
    }
    if !firsts.is_empty() {
        kinds.iter_mut().for_each(|k| *k /= firsts.len() as f64);
    }
    // prediction of the first change: the earlier of the predicted first break and make
    let (mut predicted, mut correct, mut ratios) = (0, 0, Vec::new());
    for r in rs {
        let (Some(ev), Some(lr)) = (look.first.get(&key(r)), look.response0.get(&key(r))) else {
            continue;
        };
        let bk = lr.gamma_bk.zip(lr.bk_i.zip(lr.bk_j));
        let mk = lr.gamma_mk.zip(lr.mk_i.zip(lr.mk_j));
        let pred = [bk, mk]
            .into_iter()
            .flatten()
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((strain, (i, j))) = pred else {
            continue;
        };
        predicted += 1;
        let has = |a: &[u32], b: &[u32]| a.iter().zip(b).any(|(&x, &y)| (x, y) == (i, j));
        if has(&ev.made_i, &ev.made_j) || has(&ev.broken_i, &ev.broken_j) {
            correct += 1;
        }
        if ev.gamma_after > 0.0 {
            ratios.push(strain / ev.gamma_after);
        }
    }
    EnsembleStats {
        n,
        p0,
        n2p: (n * n) as f64 * p0,
        members: rs.len(),
        converged: rs.iter().filter(|r| r.converged).count(),
        phi: col(&|r| Some(r.phi)),
        z: col(&|r| Some(r.z)),
        excess_contacts: col(&|r| Some(r.excess_contacts as f64)),
        g0: col(&|r| r.g0),
        g_lr: Estimate::of(
            &responses
                .iter()
                .filter_map(|r| r.g)
                .filter(|v| v.is_finite())
                .collect::<Vec<_>>(),
        ),
        stable: responses.iter().filter(|r| r.stable == Some(true)).count(),
        gamma_first: Estimate::of(&firsts.iter().map(|e| e.gamma_after).collect::<Vec<_>>()),
        first_kind_fractions: kinds,
        changes: col(&|r| r.shear_stop.as_ref().map(|_| r.changes_found as f64)),
        predicted,
        predicted_pair_correct: correct,
        prediction_ratio: Estimate::of(&ratios),
        with_problems: rs.iter().filter(|r| r.problems.is_some()).count(),
    }
}

/// A number for a table: fixed notation between 1e-3 and 1e4, scientific otherwise, with
/// `digits` significant digits.
fn num(x: f64, digits: usize) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{:.*e}", digits.saturating_sub(1), x)
    } else {
        let mag = if a == 0.0 {
            0
        } else {
            a.log10().floor() as i32
        };
        let decimals = (digits as i32 - 1 - mag).max(0) as usize;
        format!("{x:.decimals$}")
    }
}

fn est(e: &Estimate) -> String {
    if e.count == 0 || !e.mean.is_finite() {
        "–".into()
    } else if e.sem.is_finite() {
        format!("{} ± {}", num(e.mean, 4), num(e.sem, 2))
    } else {
        num(e.mean, 4)
    }
}

/// How the contact-change searches ended, per boundary condition: (boundary, stop, members),
/// sorted, from the typed per-search stops of the packings table (`shear_boundaries`,
/// `shear_stops`; a study with one boundary lists it alone). Used by `report.md` and the HTML
/// report alike.
pub fn search_stops(packings: &[PackingRow]) -> Vec<(Boundary, StopReason, usize)> {
    let mut stops: Vec<(Boundary, StopReason, usize)> = Vec::new();
    for r in packings {
        for (&b, &stop) in r.shear_boundaries.iter().zip(&r.shear_stops) {
            match stops.iter_mut().find(|(x, y, _)| *x == b && *y == stop) {
                Some(e) => e.2 += 1,
                None => stops.push((b, stop, 1)),
            }
        }
    }
    stops.sort();
    stops
}

/// The study report as Markdown.
pub fn report_markdown(title: &str, tables: &StudyTables) -> String {
    let ens = ensembles(tables);
    let mut s = String::new();
    let _ = writeln!(s, "# {title}\n");
    let _ = writeln!(s, "{} members in {} ensembles. Means ± standard error of the mean. Strains are geometric γ = ΔLyx/Lyy; moduli per unit γ, in units of k.\n", tables.packings.len(), ens.len());
    let _ = writeln!(s, "## Packings\n");
    let _ = writeln!(
        s,
        "| N | P0 | N²P | members | converged | φ | Z | N_c − (2N'+1) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for e in &ens {
        let _ = writeln!(
            s,
            "| {} | {:.0e} | {:.3e} | {} | {} | {} | {} | {} |",
            e.n,
            e.p0,
            e.n2p,
            e.members,
            e.converged,
            est(&e.phi),
            est(&e.z),
            est(&e.excess_contacts)
        );
    }
    let problems: Vec<String> = tables
        .packings
        .iter()
        .flat_map(|r| {
            r.problems
                .iter()
                .flat_map(|p| p.split("; "))
                .map(move |m| format!("- N = {}, P0 = {:e}, member {}: {m}", r.n, r.p0, r.index))
        })
        .collect();
    if !problems.is_empty() {
        let _ = writeln!(
            s,
            "\n{} stage(s) without a result:\n\n{}",
            problems.len(),
            problems.join("\n")
        );
    }
    let stops = search_stops(&tables.packings);
    if !stops.is_empty() {
        let _ = writeln!(s, "\n## Contact-change searches\n");
        let _ = writeln!(s, "| boundary | stop | members |");
        let _ = writeln!(s, "|---|---|---|");
        for (b, stop, k) in &stops {
            let _ = writeln!(s, "| {b} | {stop} | {k} |");
        }
    }
    let _ = writeln!(s, "\n## Shear modulus\n");
    let _ = writeln!(
        s,
        "| N | P0 | G0 (simulation) | G (linear response) | stable (ε_all^+) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for e in &ens {
        let _ = writeln!(
            s,
            "| {} | {:.0e} | {} | {} | {}/{} |",
            e.n,
            e.p0,
            est(&e.g0),
            est(&e.g_lr),
            e.stable,
            e.members
        );
    }
    let _ = writeln!(s, "\n## First contact change\n");
    let _ = writeln!(s, "| N | P0 | γ* | break | make | make (rattler) | mixed | changes found | LR pair correct | γ*_LR / γ* |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for e in &ens {
        let f = e.first_kind_fractions;
        let pc = if e.predicted > 0 {
            format!("{}/{}", e.predicted_pair_correct, e.predicted)
        } else {
            "–".into()
        };
        let _ = writeln!(
            s,
            "| {} | {:.0e} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} |",
            e.n,
            e.p0,
            est(&e.gamma_first),
            f[0],
            f[1],
            f[2],
            f[3],
            est(&e.changes),
            pc,
            est(&e.prediction_ratio)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A member with one first change (`kind`, pair broken) at `gamma` and a predicted first
    /// break of pair [0, 1] at `pred`.
    fn member(
        t: &mut StudyTables,
        (n, p0, index): (u32, f64, u64),
        gamma: f64,
        kind: &str,
        pair: [u32; 2],
        pred: f64,
    ) {
        t.packings.push(PackingRow {
            n,
            p0,
            seed: 1,
            index,
            phi: 0.84,
            z: 4.2,
            contacts: 70,
            rattlers: 1,
            excess_contacts: 2,
            converged: true,
            g0: Some(0.1),
            changes_found: 1,
            shear_stop: Some("completed".parse().unwrap()),
            shear_boundaries: vec!["fixed-area".parse().unwrap()],
            shear_stops: vec!["completed".parse().unwrap()],
            ..Default::default()
        });
        t.events.push(EventRow {
            n,
            p0,
            seed: 1,
            index,
            event: 1,
            kind: kind.parse().unwrap(),
            gamma_before: gamma * 0.999999,
            gamma_after: gamma,
            broken_i: vec![pair[0]],
            broken_j: vec![pair[1]],
            n_broken: 1,
            ..Default::default()
        });
        t.response.push(ResponseRow {
            n,
            p0,
            seed: 1,
            index,
            state: 0,
            g: Some(0.1),
            bulk: Some(0.5),
            stable: Some(true),
            gamma_bk: Some(pred),
            bk_i: Some(0),
            bk_j: Some(1),
            ..Default::default()
        });
    }

    #[test]
    fn number_formatting() {
        assert_eq!(num(0.84123, 4), "0.8412");
        assert_eq!(num(4.15, 4), "4.150");
        assert_eq!(num(1.234e-5, 3), "1.23e-5");
        assert_eq!(num(0.0, 2), "0.0");
    }

    #[test]
    fn estimate_mean_and_sem() {
        let e = Estimate::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(e.mean, 2.5);
        // sample variance 5/3, sem = sqrt(5/12)
        assert!((e.sem - (5.0f64 / 12.0).sqrt()).abs() < 1e-15);
        assert!(Estimate::of(&[]).mean.is_nan());
    }

    #[test]
    fn ensembles_group_and_score_predictions() {
        let mut t = StudyTables::default();
        member(&mut t, (16, 1e-3, 0), 1e-3, "break", [0, 1], 1.1e-3);
        member(&mut t, (16, 1e-3, 1), 2e-3, "break", [2, 3], 1.8e-3);
        member(&mut t, (32, 1e-3, 0), 1e-3, "mixed", [0, 1], 1e-3);
        let e = ensembles(&t);
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].n, e[0].members), (16, 2));
        assert_eq!(e[0].predicted_pair_correct, 1);
        assert_eq!(e[0].first_kind_fractions, [1.0, 0.0, 0.0, 0.0]);
        assert!((e[0].prediction_ratio.mean - 1.0).abs() < 1e-12);
        assert!((e[0].n2p - 0.256).abs() < 1e-15);
        assert_eq!(e[1].first_kind_fractions[3], 1.0);
        let md = report_markdown("t", &t);
        assert!(md.contains("| 16 | 1e-3 |"), "{md}");
        assert!(!md.contains("without a result"));
        assert!(md.contains("| fixed-area | completed | 3 |"), "{md}");
        // a second boundary whose search stopped unconverged is counted under its name
        t.packings[2]
            .shear_boundaries
            .push("fixed-pressure".parse().unwrap());
        t.packings[2]
            .shear_stops
            .push("not_converged".parse().unwrap());
        let md = report_markdown("t", &t);
        assert!(
            md.contains("| fixed-pressure | not_converged | 1 |"),
            "{md}"
        );
        // member 1's response failed
        t.response.retain(|r| r.index != 1 || r.n != 16);
        t.packings[1].problems = Some("linear response: not rigid".into());
        let e = ensembles(&t);
        assert_eq!((e[0].with_problems, e[0].predicted), (1, 1));
        let md = report_markdown("t", &t);
        assert!(
            md.contains("1 stage(s) without a result")
                && md.contains("member 1: linear response: not rigid"),
            "{md}"
        );
    }
}
