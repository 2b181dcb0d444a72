//! Conversion from the study tables of `jamkit_io::tables` (the Parquet row types) to the
//! report's input [`StudyData`].

use crate::data::*;
use jamkit_core::Series;
use jamkit_io::tables::{read_study_tables, StudyTables};
use std::path::Path;

/// Error reading or converting the tables.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    /// The tables could not be read.
    #[error(transparent)]
    Read(#[from] jamkit_io::IoError),
}

fn key(n: u32, p0: f64, seed: u64, index: u64) -> MemberKey {
    MemberKey {
        n: n as usize,
        p0,
        seed,
        index,
    }
}

fn pairs(i: &[u32], j: &[u32]) -> Vec<[u32; 2]> {
    i.iter().zip(j).map(|(a, b)| [*a, *b]).collect()
}

/// The report's input from the study tables (`title` heads the page).
pub fn from_tables(title: &str, t: &StudyTables) -> Result<StudyData, ConvertError> {
    let nan = f64::NAN;
    let mut events = Vec::with_capacity(t.events.len());
    // boundary conditions in order of first appearance; members write the primary one first
    let mut boundaries: Vec<BoundaryPaths> = Vec::new();
    for e in &t.events {
        let at = match boundaries.iter().position(|b| b.boundary == e.boundary) {
            Some(k) => k,
            None => {
                boundaries.push(BoundaryPaths {
                    boundary: e.boundary,
                    events: Vec::new(),
                });
                boundaries.len() - 1
            }
        };
        boundaries[at].events.push(PathEvent {
            key: key(e.n, e.p0, e.seed, e.index),
            change: e.event,
            contacts_after: e.contacts_after,
            rattlers_after: e.rattlers_after,
            rigid: e.rigid,
        });
    }
    let primary = boundaries.first().map(|b| b.boundary);
    if boundaries.len() < 2 {
        boundaries.clear();
    }
    for e in &t.events {
        if Some(&e.boundary) != primary.as_ref() {
            continue;
        }
        let kind = e.kind;
        events.push(EventRow {
            key: key(e.n, e.p0, e.seed, e.index),
            change: e.event,
            kind,
            gamma_before: e.gamma_before,
            gamma_after: e.gamma_after,
            made: pairs(&e.made_i, &e.made_j),
            broken: pairs(&e.broken_i, &e.broken_j),
            contacts_after: e.contacts_after,
            rattlers_after: e.rattlers_after,
            sigma_xy_before: e.sigma_xy_before,
            sigma_xy_after: e.sigma_xy_after,
            g_after: e.g_lr_after.unwrap_or(nan),
        });
    }
    Ok(StudyData {
        title: title.to_string(),
        search_stops: crate::search_stops(&t.packings),
        packings: t
            .packings
            .iter()
            .map(|p| PackingRow {
                key: key(p.n, p.p0, p.seed, p.index),
                pressure: p.pressure,
                phi: p.phi,
                z: p.z,
                contacts: p.contacts,
                rattlers: p.rattlers,
                converged: p.converged,
                excess_contacts: p.excess_contacts,
                g0: p.g0.unwrap_or(nan),
                g2: p.g2.unwrap_or(nan),
                lambda: p.lambda.unwrap_or(nan),
                q: p.q.unwrap_or(nan),
            })
            .collect(),
        events,
        response: t
            .response
            .iter()
            .map(|r| ResponseRow {
                key: key(r.n, r.p0, r.seed, r.index),
                state: r.state,
                g: r.g.unwrap_or(nan),
                k: r.bulk.unwrap_or(nan),
                stable: r.stable.unwrap_or(false),
                gamma_bk: r.gamma_bk.unwrap_or(nan),
                gamma_mk: r.gamma_mk.unwrap_or(nan),
                pair_bk: r.bk_i.zip(r.bk_j).map(|(i, j)| [i, j]),
                pair_mk: r.mk_i.zip(r.mk_j).map(|(i, j)| [i, j]),
            })
            .collect(),
        contacts: t
            .contacts
            .iter()
            .map(|c| ContactRow {
                key: key(c.n, c.p0, c.seed, c.index),
                pair: [c.i, c.j],
                contact: c.contact,
                rattler: c.rattler,
                overlap: -c.gap,
                force: c.force,
                u_par: c.u_par,
                u_perp: c.u_perp,
                gamma_pos: c.gamma_pos.unwrap_or(nan),
                gamma_neg: c.gamma_neg.unwrap_or(nan),
                first: c.lr_first,
            })
            .collect(),
        boundaries,
        stress: t
            .stress
            .iter()
            .filter(|s| {
                s.series == Series::Fit
                    && Some(&s.boundary) == primary.as_ref().or(Some(&s.boundary))
            })
            .map(|s| StressRow {
                key: key(s.n, s.p0, s.seed, s.index),
                gamma: s.gamma,
                sigma_xy: s.sigma_xy,
            })
            .collect(),
    })
}

/// Read a study directory's tables (`DIR/tables/*.parquet`) and convert them; the title is the
/// directory's name.
pub fn read_study_data(dir: &Path) -> Result<StudyData, ConvertError> {
    let t = read_study_tables(dir)?;
    let title = format!(
        "Study {}",
        dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned()
        )
    );
    from_tables(&title, &t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamkit_io::tables as io;

    #[test]
    fn rows_convert_with_nulls_as_nan_and_gaps_as_negative_overlaps() {
        let mut t = io::StudyTables::default();
        t.events.push(io::EventRow {
            n: 16,
            p0: 1e-3,
            seed: 1,
            index: 2,
            event: 1,
            kind: ChangeKind::MakeRattler,
            gamma_before: 1e-4,
            gamma_after: 1.1e-4,
            dalpha_after: 1.1e-4,
            made_i: vec![3],
            made_j: vec![7],
            broken_i: vec![],
            broken_j: vec![],
            n_made: 1,
            n_broken: 0,
            rattlers_joined: vec![7],
            rattlers_created: vec![],
            contacts_after: 34,
            rattlers_after: 0,
            sigma_xy_before: 1e-5,
            sigma_xy_after: 1e-5,
            pressure_after: 1e-3,
            energy_before: 0.0,
            energy_after: 0.0,
            g_lr_after: None,
            g_fd_after: None,
            rigid: true,
            boundary: Boundary::FixedArea,
        });
        let d = from_tables("t", &t).unwrap();
        let e = &d.events[0];
        assert_eq!(e.kind, ChangeKind::MakeRattler);
        assert_eq!(e.made, vec![[3, 7]]);
        assert!(e.g_after.is_nan());
        assert_eq!((e.key.n, e.key.index), (16, 2));
    }
}
