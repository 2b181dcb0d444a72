//! The contact-change search against the reference code (tests/data/reference): for every
//! packing, the changes up to the first one in which a rattler joins the network come out in
//! the same order, class and pairs, post-change Δα within 1e-5 (single contact) or 1e-3
//! (multi-contact) relative, and G0 within 1e-5 relative.
//!
//! Two kinds of difference were investigated and are checked for what they are rather than
//! passed by looser tolerances: contacts that are exact twins in the input (equal overlaps to
//! round-off, by a symmetry of the packing) change together in f64, and a change across a
//! bistable window (N16~P1e-1~0001 #1), where the new branch already exists at the
//! reference's strain but forward shear from below stays on the old one until it vanishes.
//! The reference restores a relaxed state below the change before every probe, as our
//! search does; starting probes from the last probe instead (a mode jamkit had, removed)
//! happened to land on the new branch there, but reported spurious changes elsewhere.

use jamkit_core::{contacts, NeighborList, Packing, Real};
use jamkit_sim::shear::{
    classify, find_changes, ChangeEvent, ChangeKind, NoObserver, Phase, ShearObserver, ShearParams,
    ShearPath, StepRecord, StopReason,
};
use jamkit_sim::SimError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

fn read_reference_packing(path: &Path) -> Packing {
    jamkit_io::read_reference(path).unwrap().packing
}

fn parse_pairs(s: &str) -> Vec<(u32, u32)> {
    let mut v: Vec<(u32, u32)> = s
        .split(';')
        .filter(|t| !t.is_empty())
        .map(|t| {
            let (a, b) = t.split_once('-').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    v.sort();
    v
}

/// Overlap of each listed pair in the packing as given (R_s).
fn overlaps(p: &Packing) -> HashMap<(u32, u32), Real> {
    let mut nl = NeighborList::new(0.3);
    nl.build(p).unwrap();
    contacts(p, &nl)
        .iter()
        .map(|c| ((c.i, c.j), c.overlap))
        .collect()
}

/// Whether our pairs are the reference's plus "twins": contacts whose overlap in the input
/// equals that of a reference pair to 1e-12 relative, so that they change at the same strain
/// to within f64 round-off (the reference's long-double run resolves the tie, we cannot).
fn only_degenerate_twins(
    ours: &[(u32, u32)],
    reference: &[(u32, u32)],
    ov: &HashMap<(u32, u32), Real>,
) -> bool {
    reference.iter().all(|q| ours.contains(q))
        && ours.iter().filter(|q| !reference.contains(q)).all(|q| {
            reference.iter().any(|r| {
                let (a, b) = (ov.get(q), ov.get(r));
                matches!((a, b), (Some(a), Some(b)) if (a - b).abs() <= 1e-12 * b.abs())
            })
        })
}

#[test]
fn changes_match_the_reference_code() {
    let csv = std::fs::read_to_string(data_dir().join("reference.csv")).unwrap();
    let mut rows = csv.lines();
    let names: Vec<&str> = rows.next().unwrap().split(',').collect();
    let mut failures = Vec::new();
    let mut explained = Vec::new();
    let mut compared = 0;
    for line in rows {
        let row: HashMap<&str, &str> = names.iter().copied().zip(line.split(',')).collect();
        let file = row["file"];
        let p = read_reference_packing(&data_dir().join("packings").join(file));
        // compare up to the first event in which a rattler joins (it and later ones excluded)
        let comparable = (1..=3)
            .take_while(|k| row[format!("cc{k}_rattler_joins").as_str()] != "1")
            .count();
        let params = ShearParams {
            changes: comparable.max(1),
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let run = find_changes(&p, &params, &mut NoObserver).unwrap();
        let g0_ref: Real = row["G0_per_gamma"].parse().unwrap();
        let g0_err = (run.g0 - g0_ref).abs() / g0_ref.abs();
        println!(
            "{file}: G0 {:.10e} (ref {g0_ref:.10e}, rel {g0_err:.1e}), {} relaxations, {:.3} s",
            run.g0,
            run.relaxations,
            t.elapsed().as_secs_f64()
        );
        if g0_err > 1e-5 {
            failures.push(format!("{file}: G0 {} vs {g0_ref}", run.g0));
        }
        for k in 1..=comparable {
            let col = |c: &str| row[format!("cc{k}_{c}").as_str()];
            let made = parse_pairs(col("made_pairs"));
            let broken = parse_pairs(col("broken_pairs"));
            let post: Real = col("post_dalpha").parse().unwrap();
            let Some(e) = run.events.get(k - 1) else {
                failures.push(format!("{file}: change {k} not found ({:?})", run.stop));
                break;
            };
            let kind = match (made.is_empty(), broken.is_empty()) {
                (false, false) => ChangeKind::Mixed,
                (true, false) => ChangeKind::Break,
                _ => ChangeKind::Make,
            };
            let rel = (e.after.dalpha - post).abs() / post;
            let multi = made.len() + broken.len() > 1;
            let tol = if multi { 1e-3 } else { 1e-5 };
            println!(
                "  cc{k}: {} made {:?} broken {:?} Δα {:.12e} (ref {post:.12e}, rel {rel:.1e})",
                e.change.kind.as_str(),
                e.change.made,
                e.change.broken,
                e.after.dalpha
            );
            compared += 1;
            if e.change.kind != kind || e.change.made != made || e.change.broken != broken {
                let ov = overlaps(&p);
                if e.change.kind == kind
                    && only_degenerate_twins(&e.change.made, &made, &ov)
                    && only_degenerate_twins(&e.change.broken, &broken, &ov)
                    && rel <= 1e-5
                {
                    // later searches start from a different network: stop comparing here
                    explained.push(format!("{file} cc{k}: degenerate twin contacts"));
                    break;
                }
                failures.push(format!(
                    "{file} cc{k}: got {:?} +{:?} -{:?}, reference {:?} +{made:?} -{broken:?}",
                    e.change.kind, e.change.made, e.change.broken, kind
                ));
                break;
            }
            if rel > tol {
                // A change across a bistable window: the new branch already exists at the
                // reference's (smaller) strain, while forward shear from below stays on the old
                // one until it disappears. Which branch a probe lands on then depends on the
                // state it starts from; both branches must exist at the reference's strain.
                let ok = multi
                    && e.after.dalpha > post
                    && post > e.before.dalpha * 0.9
                    && bistable_at(&p, &params, k, post, &made, &broken);
                if ok {
                    explained.push(format!(
                        "{file} cc{k}: bistable window: forward shear leaves the old branch at Δα {:.10e}, the new branch exists at the reference's {post:.10e}",
                        e.after.dalpha
                    ));
                    continue; // same post-change network: later changes stay comparable
                }
                failures.push(format!(
                    "{file} cc{k}: Δα {} vs {post} (rel {rel:.1e})",
                    e.after.dalpha
                ));
            }
        }
    }
    println!("{compared} changes compared; explained: {explained:#?}");
    assert!(compared >= 50, "only {compared} changes compared");
    assert!(
        explained.len() <= 2,
        "more exceptions than investigated: {explained:#?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Keeps the relaxed packing just after each change.
struct AfterStates(Vec<Packing>);

impl ShearObserver for AfterStates {
    fn step(&mut self, _: &StepRecord) -> Result<(), SimError> {
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, after: &Packing) -> Result<(), SimError> {
        self.0.push(after.clone());
        Ok(())
    }
}

/// Whether, at strain `x` (Δα) below our change k, the state relaxed from just above the
/// change (our post-change packing, started at `x`) carries the reference's change relative
/// to the search's network, while the forward path from below (our pre-change state) does
/// not: two relaxed branches at one strain.
fn bistable_at(
    p: &Packing,
    params: &ShearParams,
    k: usize,
    x: Real,
    made: &[(u32, u32)],
    broken: &[(u32, u32)],
) -> bool {
    let mut after = AfterStates(Vec::new());
    let run = find_changes(
        p,
        &ShearParams {
            changes: k,
            ..params.clone()
        },
        &mut after,
    )
    .unwrap();
    let (Some(event), Some(post)) = (run.events.get(k - 1), after.0.get(k - 1)) else {
        return false;
    };
    let mut path = ShearPath::new(p, params);
    // the search's reference network: the start, or just after the previous change
    let reference = if k == 1 {
        path.relax_at(p, 0.0).unwrap().analysis
    } else {
        let prev = &after.0[k - 2];
        path.relax_at(prev, run.events[k - 2].after.dalpha)
            .unwrap()
            .analysis
    };
    let from_above = path.relax_at(post, x).unwrap();
    let new_branch = classify(&reference, &from_above.analysis)
        .is_some_and(|c| c.made == made && c.broken == broken);
    new_branch && event.before.dalpha > x
}

/// A small packing at low pressure unjams under shear after a few changes: the loss of every
/// contact is bracketed like any change, recorded as a break that leaves no rigid network,
/// and the search stops cleanly there.
#[test]
fn unjamming_is_bracketed_and_stops_the_search() {
    let p = read_reference_packing(&data_dir().join("packings/N16~P1e-3~0002.txt"));
    let params = ShearParams {
        changes: 25,
        ..Default::default()
    };
    let run = find_changes(&p, &params, &mut NoObserver).unwrap();
    assert_eq!(run.stop, StopReason::LostRigidity);
    let (last, earlier) = run.events.split_last().unwrap();
    assert!(earlier.iter().all(|e| e.rigid));
    assert!(!last.rigid);
    assert_eq!(last.change.kind, ChangeKind::Break);
    assert_eq!(last.after.contacts, 0);
    assert_eq!(last.change.broken.len(), last.before.contacts);
    assert!(last.after.dalpha <= last.before.dalpha * (1.0 + 1e-6));
    // a marginal network (N_c = 2N' − 1) whose pressure falls continuously to zero
    assert_eq!(last.before.contacts + 1, 2 * (p.n() - last.before.rattlers));
    assert!(last.before.pressure > 0.0 && last.after.pressure < 1e-9 * p.p0);
}

/// Records the strain of every search step and bisection probe.
struct Strains(Vec<Real>);

impl ShearObserver for Strains {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        if matches!(s.phase, Phase::Step | Phase::Bisect) {
            self.0.push(s.state.dalpha);
        }
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, _: &Packing) -> Result<(), SimError> {
        Ok(())
    }
}

/// The schedule is the reference code's, step for step: its shear files list every relaxed
/// strain (Δα, first column) of the three searches, and ours are the same numbers — for every
/// reference packing but the two whose first change differs for the reasons investigated in
/// [`changes_match_the_reference_code`] (a change across a bistable window; degenerate twin contacts).
#[test]
fn schedule_reproduces_the_reference_strain_sequences() {
    let explained = ["N16~P1e-1~0001", "N16~P1e-3~0008"];
    let mut names: Vec<String> = std::fs::read_dir(data_dir().join("packings"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.starts_with('N'))
        .map(|f| f.trim_end_matches(".txt").to_owned())
        .filter(|f| !explained.contains(&f.as_str()))
        .collect();
    names.sort();
    assert_eq!(names.len(), 19);
    for name in &names {
        let p = read_reference_packing(&data_dir().join(format!("packings/{name}.txt")));
        let mut ours = Strains(Vec::new());
        find_changes(&p, &ShearParams::default(), &mut ours).unwrap();
        // packings/N16~P1e-3~0001.txt ↔ shear/dataN16~P1e-3~SR003~step007~0001.txt
        let (ensemble, member) = name.rsplit_once('~').unwrap();
        let data = std::fs::read_to_string(
            data_dir().join(format!("shear/data{ensemble}~SR003~step007~{member}.txt")),
        )
        .unwrap();
        let theirs: Vec<Real> = data
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("gamma"))
            .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
            .filter(|&x: &Real| x > 0.0)
            .collect();
        assert_eq!(
            ours.0.len(),
            theirs.len(),
            "{name}: number of relaxed steps"
        );
        for (k, (a, b)) in ours.0.iter().zip(&theirs).enumerate() {
            assert!((a - b).abs() <= 1e-12 * b, "{name} step {k}: {a} vs {b}");
        }
    }
}
