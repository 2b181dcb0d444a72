//! # jamkit-analysis
//!
//! Ensemble statistics and the study report, computed from stored member records
//! ([`jamkit_io::study::MemberRecord`]) only: nothing here re-simulates.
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

use jamkit_io::study::MemberRecord;
use serde::Serialize;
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

const KINDS: [&str; 4] = ["break", "make", "make_rattler", "mixed"];

/// Group records by (N, P0) and compute the statistics, in (N, P0) order.
pub fn ensembles(records: &[MemberRecord]) -> Vec<EnsembleStats> {
    let mut keys: Vec<(usize, f64)> = records.iter().map(|r| (r.n, r.p0)).collect();
    keys.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    keys.dedup();
    keys.into_iter()
        .map(|(n, p0)| {
            let rs: Vec<&MemberRecord> =
                records.iter().filter(|r| r.n == n && r.p0 == p0).collect();
            stats(n, p0, &rs)
        })
        .collect()
}

fn stats(n: usize, p0: f64, rs: &[&MemberRecord]) -> EnsembleStats {
    let col = |f: &dyn Fn(&MemberRecord) -> Option<f64>| -> Estimate {
        Estimate::of(
            &rs.iter()
                .filter_map(|r| f(r))
                .filter(|v| v.is_finite())
                .collect::<Vec<_>>(),
        )
    };
    let firsts: Vec<&jamkit_io::study::EventRecord> = rs
        .iter()
        .filter_map(|r| r.shear.as_ref()?.events.first())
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
        let (Some(s), Some(lr)) = (r.shear.as_ref(), r.response.as_ref()) else {
            continue;
        };
        let Some(ev) = s.events.first() else { continue };
        let pred = [lr.first_break.as_ref(), lr.first_make.as_ref()]
            .into_iter()
            .flatten()
            .min_by(|a, b| a.strain.total_cmp(&b.strain));
        let Some(pred) = pred else { continue };
        predicted += 1;
        if ev.made.contains(&pred.pair) || ev.broken.contains(&pred.pair) {
            correct += 1;
        }
        if ev.gamma_after > 0.0 {
            ratios.push(pred.strain / ev.gamma_after);
        }
    }
    EnsembleStats {
        n,
        p0,
        n2p: (n * n) as f64 * p0,
        members: rs.len(),
        converged: rs.iter().filter(|r| r.create.converged).count(),
        phi: col(&|r| Some(r.create.phi)),
        z: col(&|r| Some(r.create.z)),
        excess_contacts: col(&|r| Some(r.create.excess_contacts as f64)),
        g0: col(&|r| r.shear.as_ref()?.g0),
        g_lr: col(&|r| Some(r.response.as_ref()?.g)),
        stable: rs
            .iter()
            .filter(|r| r.response.as_ref().is_some_and(|x| x.stable))
            .count(),
        gamma_first: Estimate::of(&firsts.iter().map(|e| e.gamma_after).collect::<Vec<_>>()),
        first_kind_fractions: kinds,
        changes: col(&|r| Some(r.shear.as_ref()?.events.len() as f64)),
        predicted,
        predicted_pair_correct: correct,
        prediction_ratio: Estimate::of(&ratios),
        with_problems: rs.iter().filter(|r| !r.problems.is_empty()).count(),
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

/// The study report as Markdown.
pub fn report_markdown(title: &str, records: &[MemberRecord]) -> String {
    let ens = ensembles(records);
    let mut s = String::new();
    let _ = writeln!(s, "# {title}\n");
    let _ = writeln!(s, "{} members in {} ensembles. Means ± standard error of the mean. Strains are geometric γ = ΔLyx/Lyy; moduli per unit γ, in units of k.\n", records.len(), ens.len());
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
    let problems: Vec<String> = records
        .iter()
        .flat_map(|r| {
            r.problems
                .iter()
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
    use jamkit_io::study::*;

    fn record(
        n: usize,
        p0: f64,
        index: u64,
        gamma: f64,
        kind: &str,
        pair: [u32; 2],
        pred: f64,
    ) -> MemberRecord {
        MemberRecord {
            version: RECORD_VERSION,
            n,
            p0,
            seed: 1,
            index,
            packing_file: String::new(),
            create: CreateRecord {
                pressure: p0,
                phi: 0.84,
                z: 4.2,
                contacts: 70,
                rattlers: 1,
                excess_contacts: 2,
                iterations: 10,
                converged: true,
                seconds: 0.1,
            },
            shear: Some(ShearRecord {
                g0: Some(0.1),
                q: None,
                events: vec![EventRecord {
                    index: 1,
                    kind: kind.into(),
                    gamma_before: gamma * 0.999999,
                    gamma_after: gamma,
                    made: vec![],
                    broken: vec![pair],
                    sigma_xy_before: 0.0,
                    sigma_xy_after: 0.0,
                    contacts_after: 69,
                    modulus_after: None,
                }],
                stop: "completed".into(),
                seconds: 0.1,
            }),
            response: Some(ResponseRecord {
                g: 0.1,
                bulk_modulus: 0.5,
                stable: true,
                first_break: Some(PredictionRecord {
                    strain: pred,
                    pair: [0, 1],
                }),
                first_make: None,
                seconds: 0.0,
            }),
            problems: Vec::new(),
        }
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
        let rs = vec![
            record(16, 1e-3, 0, 1e-3, "break", [0, 1], 1.1e-3),
            record(16, 1e-3, 1, 2e-3, "break", [2, 3], 1.8e-3),
            record(32, 1e-3, 0, 1e-3, "mixed", [0, 1], 1e-3),
        ];
        let e = ensembles(&rs);
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].n, e[0].members), (16, 2));
        assert_eq!(e[0].predicted_pair_correct, 1);
        assert_eq!(e[0].first_kind_fractions, [1.0, 0.0, 0.0, 0.0]);
        assert!((e[0].prediction_ratio.mean - 1.0).abs() < 1e-12);
        assert!((e[0].n2p - 0.256).abs() < 1e-15);
        assert_eq!(e[1].first_kind_fractions[3], 1.0);
        let md = report_markdown("t", &rs);
        assert!(md.contains("| 16 | 1e-3 |"), "{md}");
        assert!(!md.contains("without a result"));
        let mut rs = rs;
        rs[1].response = None;
        rs[1].problems.push("linear response: not rigid".into());
        let e = ensembles(&rs);
        assert_eq!((e[0].with_problems, e[0].predicted), (1, 1));
        let md = report_markdown("t", &rs);
        assert!(
            md.contains("1 stage(s) without a result")
                && md.contains("member 1: linear response: not rigid"),
            "{md}"
        );
    }
}
