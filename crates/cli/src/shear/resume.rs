//! Where a killed `shear --out DIR` search continues: the last change stored completely —
//! its `change_KKK.jamkit`, its row of `events.csv` and the rows of `steps.csv` of its search
//! (up to its modulus probe under the stepping search). The run so far (start, G0, fit, events, relaxations) is rebuilt from those
//! rows exactly (every float is written in its shortest round-trip form), the rows of the
//! unfinished search after it are dropped, and `jamkit_sim::shear::continue_changes` carries
//! on from the stored post-change packing at its exact strain (the `schedule_strain` line of
//! the change file). Anything that does not fit together is refused with the file named.

use super::{EventRow, StepRow};
use anyhow::Context;
use jamkit_core::Packing;
use jamkit_sim::shear::{
    event::ProbeCounts, fit_quadratic, ChangeEvent, ChangeRun, Classification, Phase, Resume,
    StateSummary, StopReason,
};
use jamkit_sim::Termination;
use std::path::Path;

/// Metadata key of a change file: the post-change strain in the schedule's units.
pub(super) const SCHEDULE_STRAIN: &str = "schedule_strain";
/// Metadata key of a change file: the run's robust free-box relaxations up to that change.
pub(super) const ROBUST_RELAXATIONS: &str = "robust_relaxations";

/// The stored run to continue, and the number of rows of steps.csv and events.csv it keeps.
pub(super) struct StoredRun {
    /// What `continue_changes` continues from.
    pub resume: Resume,
    /// Rows of steps.csv that belong to it (the searches up to its last change).
    pub step_rows: usize,
    /// Rows of events.csv (its changes).
    pub event_rows: usize,
    /// The post-change packings of its changes, in order (for `--predict`).
    pub afters: Vec<Packing>,
}

/// Parse the data lines of a stored table (`path` for messages).
fn rows<T: serde::de::DeserializeOwned>(path: &Path, lines: &[String]) -> anyhow::Result<Vec<T>> {
    lines
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let mut r = csv::ReaderBuilder::new()
                .has_headers(false)
                .from_reader(l.as_bytes());
            r.deserialize()
                .next()
                .unwrap_or_else(|| Err(csv::Error::from(std::io::Error::other("empty line"))))
                .with_context(|| {
                    format!(
                        "{} line {}: not a row of a shear run ({l}); the directory is damaged, choose another --out",
                        path.display(),
                        k + 2
                    )
                })
        })
        .collect()
}

fn summary(r: &StepRow) -> StateSummary {
    StateSummary {
        gamma: r.gamma,
        dalpha: r.dalpha,
        stress: [r.sigma_xx, r.sigma_xy, r.sigma_yy],
        pressure: r.pressure,
        tau: r.tau,
        area: r.area,
        delta: r.delta,
        energy: r.energy,
        contacts: r.contacts,
        z: r.z,
        rattlers: r.rattlers,
    }
}

fn parse_pairs(s: &str) -> Option<Vec<(u32, u32)>> {
    if s.is_empty() {
        return Some(Vec::new());
    }
    s.split(';')
        .map(|p| {
            let (i, j) = p.split_once('-')?;
            Some((i.parse().ok()?, j.parse().ok()?))
        })
        .collect()
}

fn parse_indices(s: &str) -> Option<Vec<u32>> {
    if s.is_empty() {
        return Some(Vec::new());
    }
    s.split(';').map(|i| i.parse().ok()).collect()
}

/// The run stored in `dir` (steps.csv `step_lines`, events.csv `event_lines`), up to its last
/// complete change; `None` if it has none (the run starts again). `input` is the sheared
/// packing, `scale` x/γ of the schedule.
pub(super) fn stored_run(
    dir: &Path,
    step_lines: &[String],
    event_lines: &[String],
    input: &Packing,
    scale: f64,
) -> anyhow::Result<Option<StoredRun>> {
    let steps_path = dir.join("steps.csv");
    let events_path = dir.join("events.csv");
    let steps: Vec<StepRow> = rows(&steps_path, step_lines)?;
    let events: Vec<EventRow> = rows(&events_path, event_lines)?;
    let k_done = events.len();
    if k_done == 0 {
        return Ok(None);
    }
    let damaged = |path: &Path, what: String| -> anyhow::Error {
        anyhow::anyhow!(
            "{}: {what}; the directory is damaged or holds another run, choose another --out",
            path.display()
        )
    };
    if steps.first().map(|r| r.phase) != Some(Phase::Start) {
        return Err(damaged(
            &steps_path,
            "the first row is not the start".into(),
        ));
    }
    if steps.windows(2).any(|w| w[1].search < w[0].search) {
        return Err(damaged(&steps_path, "the searches are out of order".into()));
    }
    // the searches up to the last stored change (under the stepping search each ends with
    // its modulus probe, written before the change's row; the event search takes none)
    let step_rows = steps.iter().take_while(|r| r.search < k_done).count();
    if steps[..step_rows].last().map(|r| r.search) != Some(k_done - 1) {
        return Err(damaged(
            &steps_path,
            format!("no rows of the search of change {k_done} of events.csv"),
        ));
    }
    let steps = &steps[..step_rows];
    let start = summary(&steps[0]);
    // G0 and the fit points as the search took them: the first G0 probe that converged
    // without a change, then every unchanged probe of the first search
    let unchanged = |r: &StepRow| r.made == 0 && r.broken == 0;
    let mut g0 = f64::NAN;
    let mut points = Vec::new();
    for r in steps.iter().filter(|r| r.phase == Phase::G0) {
        if r.termination != Termination::Converged {
            break;
        }
        if unchanged(r) {
            let ds = r.sigma_xy - start.stress[1];
            g0 = ds / r.gamma;
            points.push((r.gamma, ds));
            break;
        }
    }
    let probe = |p: Phase| matches!(p, Phase::Step | Phase::Bisect | Phase::Predict);
    points.extend(
        steps
            .iter()
            .filter(|r| r.search == 0 && probe(r.phase) && unchanged(r))
            .map(|r| (r.gamma, r.sigma_xy - start.stress[1])),
    );
    let mut run_events: Vec<ChangeEvent> = Vec::new();
    let mut afters = Vec::new();
    for (k, e) in events.iter().enumerate() {
        let row_name = || format!("row {} (change {})", k + 1, k + 1);
        if e.index != k + 1 {
            return Err(damaged(
                &events_path,
                format!("{} has index {}", row_name(), e.index),
            ));
        }
        let search: Vec<&StepRow> = steps
            .iter()
            .filter(|r| r.search == k && r.phase != Phase::Modulus)
            .collect();
        let after = search
            .iter()
            .rev()
            .find(|r| r.gamma.to_bits() == e.gamma_after.to_bits() && r.made + r.broken > 0)
            .map(|r| summary(r));
        let previous = match run_events.last() {
            Some(p) => p.after,
            None => start,
        };
        let before = search
            .iter()
            .rev()
            .find(|r| r.gamma.to_bits() == e.gamma_before.to_bits() && unchanged(r))
            .map(|r| summary(r))
            .or((previous.gamma.to_bits() == e.gamma_before.to_bits()).then_some(previous));
        let (Some(before), Some(after)) = (before, after) else {
            return Err(damaged(
                &steps_path,
                format!(
                    "no rows for the states before and after change {} of events.csv",
                    k + 1
                ),
            ));
        };
        let (Some(made), Some(broken), Some(joined), Some(became_rattlers)) = (
            parse_pairs(&e.made),
            parse_pairs(&e.broken),
            parse_indices(&e.joined),
            parse_indices(&e.became_rattlers),
        ) else {
            return Err(damaged(
                &events_path,
                format!("{}: unreadable pair lists", row_name()),
            ));
        };
        let path = dir.join(format!("change_{:03}.jamkit", k + 1));
        let file = jamkit_io::read_jamkit(&path).with_context(|| {
            format!(
                "{}: events.csv lists change {} but its packing cannot be read; choose another --out",
                path.display(),
                k + 1
            )
        })?;
        let meta = |key: &str| {
            file.meta
                .extra
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        };
        let gamma: Option<f64> = meta("gamma").and_then(|g| g.parse().ok());
        if file.packing.n() != input.n()
            || meta("change") != Some((k + 1).to_string().as_str())
            || gamma.map(f64::to_bits) != Some(e.gamma_after.to_bits())
        {
            return Err(damaged(
                &path,
                format!(
                    "not the packing after change {} of events.csv (N, change or gamma differ)",
                    k + 1
                ),
            ));
        }
        // files written before the key: the strain from γ (round-off)
        let x_after = match meta(SCHEDULE_STRAIN) {
            Some(v) => v
                .parse()
                .map_err(|_| damaged(&path, format!("{SCHEDULE_STRAIN} = {v} is not a number")))?,
            None => e.gamma_after * scale,
        };
        let robust_relaxations = match meta(ROBUST_RELAXATIONS) {
            Some(v) => v.parse().map_err(|_| {
                damaged(&path, format!("{ROBUST_RELAXATIONS} = {v} is not a count"))
            })?,
            None => 0,
        };
        run_events.push(ChangeEvent {
            index: k + 1,
            change: Classification {
                kind: e.kind,
                made,
                broken,
                joined,
                became_rattlers,
            },
            before,
            after,
            modulus_after: e.modulus_after,
            rigid: e.rigid,
            x_after,
            robust_relaxations,
        });
        afters.push(file.packing);
    }
    let last = run_events.last().expect("at least one change");
    let run = ChangeRun {
        start,
        g0,
        fit: fit_quadratic(&points, run_events[0].before.gamma),
        robust_relaxations: last.robust_relaxations,
        events: run_events,
        stop: StopReason::Completed,
        failed: None,
        relaxations: step_rows,
        predictions: 0,
        event_probes: ProbeCounts::default(),
    };
    Ok(Some(StoredRun {
        resume: Resume {
            after: afters.last().expect("at least one change").clone(),
            run,
        },
        step_rows,
        event_rows: k_done,
        afters,
    }))
}
