//! Stored results of a study: one JSON record per ensemble member.
//!
//! A study writes, per member, the packing (jamkit format) and a record
//! `members/<name>.json` holding what the analysis needs: the creation summary, the shear
//! run's contact changes and the linear-response predictions. Records are written atomically
//! when a member is complete, so a study directory is always consistent; the analysis reads
//! records only, never re-simulates. Strains are geometric γ (ΔLyx/Lyy); pairs are 0-based
//! particle indices.

use crate::{write_atomic, IoError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Version of the record layout.
pub const RECORD_VERSION: u32 = 1;

/// The creation part of a member record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CreateRecord {
    /// Measured pressure P (k).
    pub pressure: f64,
    /// Packing fraction φ.
    pub phi: f64,
    /// Z among non-rattlers.
    pub z: f64,
    /// Contacts between non-rattlers N_c.
    pub contacts: usize,
    /// Rattlers.
    pub rattlers: usize,
    /// N_c − (2N' + 1).
    pub excess_contacts: i64,
    /// FIRE iterations.
    pub iterations: u64,
    /// Whether the minimisation met its criteria.
    pub converged: bool,
    /// Wall time (s).
    pub seconds: f64,
}

/// One contact change of a shear run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    /// 1 for the first change, …
    pub index: usize,
    /// "break", "make", "make_rattler" or "mixed".
    pub kind: String,
    /// Last strain without the change (γ).
    pub gamma_before: f64,
    /// First strain with the change (γ).
    pub gamma_after: f64,
    /// Pairs made.
    pub made: Vec<[u32; 2]>,
    /// Pairs broken.
    pub broken: Vec<[u32; 2]>,
    /// σxy just before and just after (k).
    pub sigma_xy_before: f64,
    /// σxy just after (k).
    pub sigma_xy_after: f64,
    /// Contacts between non-rattlers after the change.
    pub contacts_after: usize,
    /// Shear modulus just after the change (k), when measured.
    pub modulus_after: Option<f64>,
}

/// The shear part of a member record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShearRecord {
    /// G0 = dσxy/dγ at γ → 0 (k).
    pub g0: Option<f64>,
    /// Q = λγ*/G2 of the quadratic fit before the first change.
    pub q: Option<f64>,
    /// The contact changes, in order.
    pub events: Vec<EventRecord>,
    /// Why the run ended.
    pub stop: String,
    /// Wall time (s).
    pub seconds: f64,
}

/// A predicted contact change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionRecord {
    /// Predicted strain γ.
    pub strain: f64,
    /// The pair.
    pub pair: [u32; 2],
}

/// The linear-response part of a member record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResponseRecord {
    /// Simple-shear modulus G per unit γ (k).
    pub g: f64,
    /// Bulk modulus K (k).
    pub bulk_modulus: f64,
    /// Stable to every box deformation (ε_all^+).
    pub stable: bool,
    /// Predicted first break γ*_bk.
    pub first_break: Option<PredictionRecord>,
    /// Predicted first make γ*_mk.
    pub first_make: Option<PredictionRecord>,
    /// Wall time (s).
    pub seconds: f64,
}

/// Everything stored about one ensemble member.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MemberRecord {
    /// Layout version ([`RECORD_VERSION`]).
    pub version: u32,
    /// Number of disks.
    pub n: usize,
    /// Target pressure P0 (k).
    pub p0: f64,
    /// Master seed.
    pub seed: u64,
    /// Member index.
    pub index: u64,
    /// Packing file, relative to the study directory.
    pub packing_file: String,
    /// Creation.
    pub create: CreateRecord,
    /// Shear run, if the study shears.
    pub shear: Option<ShearRecord>,
    /// Linear response, if the study asks for it.
    pub response: Option<ResponseRecord>,
    /// Stages that could not produce a result for this member, with the reason (e.g. a
    /// packing without a rigid network has no linear response). The member still counts.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub problems: Vec<String>,
}

/// Write a record atomically (pretty JSON).
pub fn write_record(path: impl AsRef<Path>, r: &MemberRecord) -> Result<(), IoError> {
    let path = path.as_ref();
    let text = serde_json::to_string_pretty(r).map_err(|e| IoError::Unwritable {
        what: path.display().to_string(),
        message: format!("cannot encode the record as JSON: {e}"),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Read a record, checking its version.
pub fn read_record(path: impl AsRef<Path>) -> Result<MemberRecord, IoError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| IoError::Read {
        path: path.to_owned(),
        cause,
    })?;
    let r: MemberRecord = serde_json::from_str(&text).map_err(|e| IoError::Parse {
        file: name.clone(),
        line: e.line(),
        message: format!("not a member record: {e}"),
    })?;
    if r.version != RECORD_VERSION {
        return Err(IoError::Parse {
            file: name,
            line: 1,
            message: format!(
                "record version {} (this jamkit reads {RECORD_VERSION})",
                r.version
            ),
        });
    }
    Ok(r)
}

/// Read every `*.json` record in a directory, sorted by (N, P0, seed, index).
pub fn read_records(dir: impl AsRef<Path>) -> Result<Vec<MemberRecord>, IoError> {
    let dir = dir.as_ref();
    let entries = std::fs::read_dir(dir).map_err(|cause| IoError::Read {
        path: dir.to_owned(),
        cause,
    })?;
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|cause| IoError::Read {
            path: dir.to_owned(),
            cause,
        })?;
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            out.push(read_record(&p)?);
        }
    }
    out.sort_by(|a, b| {
        (a.n, a.p0, a.seed, a.index)
            .partial_cmp(&(b.n, b.p0, b.seed, b.index))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    Ok(out)
}
