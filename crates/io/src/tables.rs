//! A study's stored results as tidy Parquet tables: one row per thing, with the study keys
//! (N, P0, seed, index) on every row.
//!
//! Five tables ([`TABLES`]): [`PackingRow`] (`packings`, one row per member: the creation
//! result and the member's shear summary), [`EventRow`] (`events`, one row per contact
//! change), [`ResponseRow`] (`response`, one row per member and linear-response state: the
//! unstrained packing and the packing after each change), [`ContactRow`] (`contacts`, one row
//! per contact and near gap of each unstrained packing) and [`StressRow`] (`stress`, the
//! relaxed stress points before the first change and the fixed-strain steps). Column names,
//! types and units are in `crates/io/TABLES.md`; this module's row types are the definition.
//!
//! **Files.** A table is one Parquet file (snappy, written atomically through
//! [`write_atomic`]) whose key-value metadata holds `jamkit.schema_version`
//! ([`SCHEMA_VERSION`]), `jamkit.table` and the caller's provenance (jamkit version, git
//! commit, study file, seeds, schedule, protocol, tolerances). Readers refuse a file of another
//! schema version or table, a missing column or a column of another type, naming the file and
//! the column; extra columns are ignored, so later versions may add columns.
//!
//! **Study layout.** A study directory stores its tables in `tables/`, one file per table per
//! array task: `tables/{table}.{tag}.parquet` ([`table_path`]). A task's set is complete once
//! its `packings` file exists (it is written last); [`read_study_tables`] reads every
//! complete set, checks that no member appears twice and returns the rows sorted by
//! (N, P0, seed, index), each member's rows in their stored order.
//!
//! Units: lengths R_s, stresses and moduli k (per unit geometric strain γ = ΔLyx/Lyy),
//! energies k·R_s², times s. Particle indices are 0-based.

use crate::{write_atomic, IoError};
use arrow_array::builder::{ListBuilder, StringBuilder, UInt32Builder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, ListArray, RecordBatch, StringArray,
    UInt32Array, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use jamkit_core::{Boundary, ChangeKind, Phase, Protocol, Series, StopReason, Termination};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Version of the table schemas. Readers refuse files of another version.
pub const SCHEMA_VERSION: u32 = 4;

/// Metadata key of the schema version.
pub const KEY_SCHEMA_VERSION: &str = "jamkit.schema_version";
/// Metadata key of the table name.
pub const KEY_TABLE: &str = "jamkit.table";

/// The table names, in the order a task writes them (`packings` last: it completes a set).
pub const TABLES: [&str; 5] = ["events", "response", "contacts", "stress", "packings"];

/// The key-value metadata of a table file besides the schema version and table name:
/// `(key, value)` pairs, keys conventionally prefixed `jamkit.`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// The pairs, in file order.
    pub entries: Vec<(String, String)>,
}

impl Provenance {
    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Add or replace `key`.
    pub fn set(&mut self, key: impl Into<String>, value: impl Into<String>) {
        let (key, value) = (key.into(), value.into());
        match self.entries.iter_mut().find(|(k, _)| *k == key) {
            Some(e) => e.1 = value,
            None => self.entries.push((key, value)),
        }
    }
}

/// A Rust type stored as one Arrow/Parquet column.
pub trait Column: Sized + Clone {
    /// The Arrow type of the column.
    fn data_type() -> DataType;
    /// Whether the column may hold nulls (`Option` types).
    const NULLABLE: bool = false;
    /// The column of `values`.
    fn to_array(values: Vec<Self>) -> ArrayRef;
    /// The values of an array of this column's type; `Err` says what is wrong (another type,
    /// or a null in a non-nullable column).
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String>;
}

fn downcast<'a, T: 'static>(a: &'a dyn Array, what: &str) -> Result<&'a T, String> {
    a.as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| format!("type {} (expected {what})", a.data_type()))
}

fn no_nulls(a: &dyn Array) -> Result<(), String> {
    if a.null_count() > 0 {
        Err(format!(
            "{} null value(s) in a non-nullable column",
            a.null_count()
        ))
    } else {
        Ok(())
    }
}

macro_rules! primitive_column {
    ($t:ty, $arr:ty, $dt:expr, $name:literal) => {
        impl Column for $t {
            fn data_type() -> DataType {
                $dt
            }
            fn to_array(values: Vec<Self>) -> ArrayRef {
                Arc::new(<$arr>::from(values))
            }
            fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
                let x = downcast::<$arr>(a, $name)?;
                no_nulls(a)?;
                Ok(x.values().to_vec())
            }
        }
        impl Column for Option<$t> {
            fn data_type() -> DataType {
                $dt
            }
            const NULLABLE: bool = true;
            fn to_array(values: Vec<Self>) -> ArrayRef {
                Arc::new(<$arr>::from(values))
            }
            fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
                Ok(downcast::<$arr>(a, $name)?.iter().collect())
            }
        }
    };
}

primitive_column!(u32, UInt32Array, DataType::UInt32, "uint32");
primitive_column!(u64, UInt64Array, DataType::UInt64, "uint64");
primitive_column!(i64, Int64Array, DataType::Int64, "int64");
primitive_column!(f64, Float64Array, DataType::Float64, "double");

impl Column for bool {
    fn data_type() -> DataType {
        DataType::Boolean
    }
    fn to_array(values: Vec<Self>) -> ArrayRef {
        Arc::new(BooleanArray::from(values))
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        let x = downcast::<BooleanArray>(a, "bool")?;
        no_nulls(a)?;
        Ok(x.values().iter().collect())
    }
}

impl Column for Option<bool> {
    fn data_type() -> DataType {
        DataType::Boolean
    }
    const NULLABLE: bool = true;
    fn to_array(values: Vec<Self>) -> ArrayRef {
        Arc::new(BooleanArray::from(values))
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        Ok(downcast::<BooleanArray>(a, "bool")?.iter().collect())
    }
}

impl Column for String {
    fn data_type() -> DataType {
        DataType::Utf8
    }
    fn to_array(values: Vec<Self>) -> ArrayRef {
        Arc::new(StringArray::from(values))
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        let x = downcast::<StringArray>(a, "string")?;
        no_nulls(a)?;
        Ok(x.iter().map(|s| s.unwrap_or_default().to_owned()).collect())
    }
}

impl Column for Option<String> {
    fn data_type() -> DataType {
        DataType::Utf8
    }
    const NULLABLE: bool = true;
    fn to_array(values: Vec<Self>) -> ArrayRef {
        Arc::new(StringArray::from(values))
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        Ok(downcast::<StringArray>(a, "string")?
            .iter()
            .map(|s| s.map(str::to_owned))
            .collect())
    }
}

impl Column for Vec<u32> {
    fn data_type() -> DataType {
        DataType::List(Arc::new(Field::new("item", DataType::UInt32, true)))
    }
    fn to_array(values: Vec<Self>) -> ArrayRef {
        let mut b = ListBuilder::new(UInt32Builder::new());
        for v in values {
            b.values().append_slice(&v);
            b.append(true);
        }
        Arc::new(b.finish())
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        let l = downcast::<ListArray>(a, "list<uint32>")?;
        no_nulls(a)?;
        (0..l.len())
            .map(|i| {
                let v = l.value(i);
                let x = downcast::<UInt32Array>(v.as_ref(), "list<uint32>")?;
                no_nulls(x)?;
                Ok(x.values().to_vec())
            })
            .collect()
    }
}

impl Column for Vec<String> {
    fn data_type() -> DataType {
        DataType::List(Arc::new(Field::new("item", DataType::Utf8, true)))
    }
    fn to_array(values: Vec<Self>) -> ArrayRef {
        let mut b = ListBuilder::new(StringBuilder::new());
        for v in values {
            for x in v {
                b.values().append_value(x);
            }
            b.append(true);
        }
        Arc::new(b.finish())
    }
    fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
        let l = downcast::<ListArray>(a, "list<string>")?;
        no_nulls(a)?;
        (0..l.len())
            .map(|i| {
                let v = l.value(i);
                let x = downcast::<StringArray>(v.as_ref(), "list<string>")?;
                no_nulls(x)?;
                Ok(x.iter().map(|s| s.unwrap_or_default().to_owned()).collect())
            })
            .collect()
    }
}

/// Columns of the vocabulary ([`jamkit_core::vocab`]): stored as their names (Utf8), read
/// back as the same type; a name outside the vocabulary is an error naming it.
macro_rules! named_column {
    ($($t:ty),+) => {$(
        impl Column for $t {
            fn data_type() -> DataType {
                DataType::Utf8
            }
            fn to_array(values: Vec<Self>) -> ArrayRef {
                String::to_array(values.iter().map(|v| v.to_string()).collect())
            }
            fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
                parse_names(String::from_array(a)?)
            }
        }
        impl Column for Option<$t> {
            fn data_type() -> DataType {
                DataType::Utf8
            }
            const NULLABLE: bool = true;
            fn to_array(values: Vec<Self>) -> ArrayRef {
                Option::<String>::to_array(
                    values.iter().map(|v| v.as_ref().map(|v| v.to_string())).collect(),
                )
            }
            fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
                Option::<String>::from_array(a)?
                    .into_iter()
                    .map(|v| v.map(|v| v.parse().map_err(|e| format!("{e}"))).transpose())
                    .collect()
            }
        }
        impl Column for Vec<$t> {
            fn data_type() -> DataType {
                Vec::<String>::data_type()
            }
            fn to_array(values: Vec<Self>) -> ArrayRef {
                Vec::<String>::to_array(
                    values
                        .iter()
                        .map(|v| v.iter().map(|v| v.to_string()).collect())
                        .collect(),
                )
            }
            fn from_array(a: &dyn Array) -> Result<Vec<Self>, String> {
                Vec::<String>::from_array(a)?.into_iter().map(parse_names).collect()
            }
        }
    )+};
}

fn parse_names<T: std::str::FromStr>(names: Vec<String>) -> Result<Vec<T>, String>
where
    T::Err: std::fmt::Display,
{
    names
        .iter()
        .map(|v| v.parse().map_err(|e: T::Err| e.to_string()))
        .collect()
}

named_column!(
    Boundary,
    ChangeKind,
    Phase,
    Protocol,
    Series,
    StopReason,
    Termination
);

/// One row type of a stored table.
pub trait TableRow: Sized + Clone {
    /// The table's name (`packings`, `events`, …).
    const TABLE: &'static str;
    /// Column names, Arrow types and nullability, in file order.
    fn columns() -> Vec<(&'static str, DataType, bool)>;
    /// The study keys of the row: (N, P0, seed, index).
    fn key(&self) -> (u32, f64, u64, u64);
    /// The rows as Arrow columns, in [`TableRow::columns`] order.
    fn to_arrays(rows: &[Self]) -> Vec<ArrayRef>;
    /// The rows of a record batch; errors name `file` and the column.
    fn from_batch(batch: &RecordBatch, file: &str) -> Result<Vec<Self>, IoError>;
}

fn table_error(file: &str, message: impl Into<String>) -> IoError {
    IoError::Table {
        file: file.to_owned(),
        message: message.into(),
    }
}

/// The values of column `name` of `batch` as `T`.
fn column<T: Column>(batch: &RecordBatch, name: &str, file: &str) -> Result<Vec<T>, IoError> {
    let a = batch
        .column_by_name(name)
        .ok_or_else(|| table_error(file, format!("missing column `{name}`")))?;
    T::from_array(a.as_ref()).map_err(|m| table_error(file, format!("column `{name}`: {m}")))
}

macro_rules! table {
    (
        $(#[$m:meta])*
        $name:ident = $table:literal {
            $( $(#[$fm:meta])* $f:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[$m])*
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            /// Number of disks N (study key).
            pub n: u32,
            /// Target pressure P0 (k; study key).
            pub p0: f64,
            /// Master seed of the study (study key).
            pub seed: u64,
            /// Member index within the (N, P0) ensemble (study key).
            pub index: u64,
            $( $(#[$fm])* pub $f: $t, )*
        }

        impl TableRow for $name {
            const TABLE: &'static str = $table;
            fn columns() -> Vec<(&'static str, DataType, bool)> {
                vec![
                    ("n", DataType::UInt32, false),
                    ("p0", DataType::Float64, false),
                    ("seed", DataType::UInt64, false),
                    ("index", DataType::UInt64, false),
                    $( (stringify!($f), <$t as Column>::data_type(), <$t as Column>::NULLABLE), )*
                ]
            }
            fn key(&self) -> (u32, f64, u64, u64) {
                (self.n, self.p0, self.seed, self.index)
            }
            fn to_arrays(rows: &[Self]) -> Vec<ArrayRef> {
                vec![
                    <u32 as Column>::to_array(rows.iter().map(|r| r.n).collect()),
                    <f64 as Column>::to_array(rows.iter().map(|r| r.p0).collect()),
                    <u64 as Column>::to_array(rows.iter().map(|r| r.seed).collect()),
                    <u64 as Column>::to_array(rows.iter().map(|r| r.index).collect()),
                    $( <$t as Column>::to_array(rows.iter().map(|r| r.$f.clone()).collect()), )*
                ]
            }
            fn from_batch(batch: &RecordBatch, file: &str) -> Result<Vec<Self>, IoError> {
                let n: Vec<u32> = column(batch, "n", file)?;
                let p0: Vec<f64> = column(batch, "p0", file)?;
                let seed: Vec<u64> = column(batch, "seed", file)?;
                let index: Vec<u64> = column(batch, "index", file)?;
                $( let $f: Vec<$t> = column(batch, stringify!($f), file)?; )*
                Ok((0..batch.num_rows())
                    .map(|i| Self {
                        n: n[i],
                        p0: p0[i],
                        seed: seed[i],
                        index: index[i],
                        $( $f: $f[i].clone(), )*
                    })
                    .collect())
            }
        }
    };
}

table! {
    /// `packings`: one row per member: the creation result of its packing (recomputed from
    /// the stored packing file with the harmonic potential) and the summary of its shear run.
    PackingRow = "packings" {
        /// Packing file, relative to the study directory.
        file: String,
        /// Measured pressure P (k).
        pressure: f64,
        /// Packing fraction φ.
        phi: f64,
        /// Contact number Z among non-rattlers.
        z: f64,
        /// Contacts between non-rattlers N_c.
        contacts: u32,
        /// Rattlers.
        rattlers: u32,
        /// Excess contacts N_c − (2N' + 1), N' the non-rattlers.
        excess_contacts: i64,
        /// σxx (k, tension-positive).
        sigma_xx: f64,
        /// σyy (k).
        sigma_yy: f64,
        /// σxy (k).
        sigma_xy: f64,
        /// Energy U (k·R_s²).
        energy: f64,
        /// Enthalpy H = U + P0·A (k·R_s²).
        enthalpy: f64,
        /// Box Lxx (R_s).
        lxx: f64,
        /// Box Lyx (R_s).
        lyx: f64,
        /// Box Lyy (R_s).
        lyy: f64,
        /// FIRE iterations of every creation stage.
        iterations: u64,
        /// Why the final creation stage stopped (`converged`, …).
        termination: Termination,
        /// Whether the creation met its criteria (termination = converged).
        converged: bool,
        /// Largest non-rattler net force / mean contact force at the end.
        res_force: f64,
        /// |P − P0| / P0 at the end.
        res_pressure: f64,
        /// |σxy| / P0 at the end.
        res_shear: f64,
        /// |τ| / P0 at the end.
        res_tau: f64,
        /// Tolerance applied (max of 1e-12 and the round-off floor).
        tolerance: f64,
        /// The round-off floor c·ε·L/f̄ at the end (relative).
        floor: f64,
        /// Creation protocol (`direct`, or `ladder(START)`).
        protocol: Protocol,
        /// Wall time of the creation (s).
        create_seconds: f64,
        /// G0 = (σxy(γ₀) − σxy(0))/γ₀ from the shear simulation (k); null without shear or
        /// when every probe saw a change.
        g0: Option<f64>,
        /// G2 of the fit σxy(γ) − σxy(0) = G2·γ + λ·γ² before the first change (k).
        g2: Option<f64>,
        /// λ of that fit (k).
        lambda: Option<f64>,
        /// Q = λ·γ*/G2 (γ* the last strain before the first change).
        q: Option<f64>,
        /// Contact changes found.
        changes_found: u32,
        /// Why the shear run ended (`completed`, `max_strain`, `lost_rigidity`,
        /// `not_converged`); null without shear.
        shear_stop: Option<StopReason>,
        /// Relaxations of the shear run (0 without shear).
        relaxations: u64,
        /// Wall time of the shear run and fixed-strain steps (s); null without shear.
        shear_seconds: Option<f64>,
        /// Stages that gave no result, with the reason (`; `-separated); null if none.
        problems: Option<String>,
        /// The boundary conditions of the member's contact-change searches, in the study's
        /// order (the primary first; names as in `events.boundary`); empty without searches.
        shear_boundaries: Vec<Boundary>,
        /// Why each of those searches ended (`completed`, `max_strain`, `lost_rigidity`,
        /// `not_converged`), aligned with `shear_boundaries`.
        shear_stops: Vec<StopReason>,
        /// Relaxations of each of those searches that took the free-box relaxer's robust path
        /// (FIRE over particles and the free box directions, after the nested Newton failed),
        /// aligned with `shear_boundaries`; 0 at fixed area.
        shear_robust_relaxations: Vec<u32>,
    }
}

table! {
    /// `events`: one row per contact change of a member's shear run.
    EventRow = "events" {
        /// 1 for the first change, 2 for the second, …
        event: u32,
        /// `break`, `make`, `make_rattler` or `mixed`.
        kind: ChangeKind,
        /// Last strain without the change (γ).
        gamma_before: f64,
        /// First strain with the change (γ).
        gamma_after: f64,
        /// The reference code's Δα = (1 + δ)·γ after the change.
        dalpha_after: f64,
        /// First particles of the pairs made (with `made_j`).
        made_i: Vec<u32>,
        /// Second particles of the pairs made.
        made_j: Vec<u32>,
        /// First particles of the pairs broken (with `broken_j`).
        broken_i: Vec<u32>,
        /// Second particles of the pairs broken.
        broken_j: Vec<u32>,
        /// Number of pairs made.
        n_made: u32,
        /// Number of pairs broken.
        n_broken: u32,
        /// Former rattlers that joined the network.
        rattlers_joined: Vec<u32>,
        /// Particles that became rattlers.
        rattlers_created: Vec<u32>,
        /// Contacts between non-rattlers after the change.
        contacts_after: u32,
        /// Rattlers after the change.
        rattlers_after: u32,
        /// σxy just before the change (k).
        sigma_xy_before: f64,
        /// σxy just after the change (k).
        sigma_xy_after: f64,
        /// Pressure just after the change (k).
        pressure_after: f64,
        /// Energy just before the change (k·R_s²).
        energy_before: f64,
        /// Energy just after the change (k·R_s²).
        energy_after: f64,
        /// Shear modulus G of the post-change packing from linear response (k); null if the
        /// study has no response or it failed (see the `response` table).
        g_lr_after: Option<f64>,
        /// Finite-difference slope dσxy/dγ just after the change (k); null if the network
        /// changed again within the probe step.
        g_fd_after: Option<f64>,
        /// Whether the network after the change is rigid under its boundary condition
        /// (N_c ≥ 2N' − 1, or 2N' with a free aspect).
        rigid: bool,
        /// Shear boundary condition of the search (`fixed-area`, `fixed-pressure`,
        /// `fixed-shear-stress`, `fixed-pressure-and-shear-stress`).
        boundary: Boundary,
    }
}

table! {
    /// `response`: linear response of a member's packing (state 0) and of the packing after
    /// each contact change (state k). Values are null when the response failed (`error`).
    ResponseRow = "response" {
        /// 0 for the unstrained packing, k for the packing just after change k.
        state: u32,
        /// Strain γ of that state, from the unstrained packing.
        gamma: f64,
        /// Why no response could be computed (for example not rigid); null on success.
        error: Option<String>,
        /// Simple-shear modulus G = dσxy/dγ, energy route (k).
        g: Option<f64>,
        /// The same from the stress route (k).
        g_stress: Option<f64>,
        /// Bulk modulus K (k).
        bulk: Option<f64>,
        /// Pure-shear modulus μ (k).
        pure_shear: Option<f64>,
        /// Stable to every box deformation (ε_all^+): C positive definite.
        stable: Option<bool>,
        /// Predicted first break strain γ*_bk, a strain increment from this state.
        gamma_bk: Option<f64>,
        /// First particle of the predicted first break.
        bk_i: Option<u32>,
        /// Second particle of the predicted first break.
        bk_j: Option<u32>,
        /// Predicted first make strain γ*_mk, a strain increment from this state.
        gamma_mk: Option<f64>,
        /// First particle of the predicted first make.
        mk_i: Option<u32>,
        /// Second particle of the predicted first make.
        mk_j: Option<u32>,
        /// Whether γ*_mk is certainly the first make (below the gap-cutoff bound).
        make_complete: Option<bool>,
        /// Estimated lowest non-zero eigenvalue of the particle Hessian (k; an upper bound).
        lambda_min: Option<f64>,
        /// Gershgorin bound on its largest eigenvalue (k).
        lambda_max_bound: Option<f64>,
        /// Largest relative residual of the strain solves.
        residual: Option<f64>,
        /// Contacts between non-rattlers in the Hessian.
        network_contacts: Option<u32>,
        /// Wall time (s).
        seconds: f64,
    }
}

table! {
    /// `contacts`: one row per contact and per near gap (gap below the response's cutoff) of
    /// each member's unstrained packing, with its linear-response motion under simple shear.
    ContactRow = "contacts" {
        /// First particle (i < j).
        i: u32,
        /// Second particle.
        j: u32,
        /// Whether the pair is in contact (overlap > 0).
        contact: bool,
        /// Whether either particle is a rattler (left out of the predicted minima).
        rattler: bool,
        /// Gap r − d (R_s); negative for a contact: minus the overlap.
        gap: f64,
        /// Contact force |F| = |U′(r)| (k·R_s); 0 for a gap.
        force: f64,
        /// u∥ = u_ij·r̂_ij (R_s per unit γ); positive when the pair separates under positive
        /// strain.
        u_par: f64,
        /// u⊥ = √(|u_ij|² − u∥²) ≥ 0 (R_s per unit γ).
        u_perp: f64,
        /// First strain γ_ij > 0 at which the linear trajectory changes the pair's contact
        /// state under positive strain; null if never.
        gamma_pos: Option<f64>,
        /// The same under negative strain (a positive magnitude, strain −γ); null if never.
        gamma_neg: Option<f64>,
        /// Whether this pair is the predicted first change (smallest γ_ij among
        /// non-rattler pairs under positive strain).
        lr_first: bool,
        /// Whether this pair is made or broken in the first simulated change.
        sim_first: bool,
    }
}

table! {
    /// `stress`: relaxed states of the shear path: the points before the first change that
    /// the fit of G2, λ and Q uses (`series = "fit"`), and every fixed-strain step when the
    /// study asks for them (`series = "steps"`).
    StressRow = "stress" {
        /// `fit` or `steps`.
        series: Series,
        /// 0, 1, 2, … in the order relaxed within the series.
        step: u32,
        /// `start` (γ = 0), `g0`, `step`, `bisect` or `fixed`.
        phase: Phase,
        /// Strain γ.
        gamma: f64,
        /// The reference code's Δα = (1 + δ)·γ.
        dalpha: f64,
        /// σxx (k).
        sigma_xx: f64,
        /// σxy (k).
        sigma_xy: f64,
        /// σyy (k).
        sigma_yy: f64,
        /// Pressure P (k).
        pressure: f64,
        /// Deviatoric stress τ = (σxx − σyy)/2 (k).
        tau: f64,
        /// Box area A (R_s²).
        area: f64,
        /// Box aspect δ = √(Lyy/Lxx) − 1.
        delta: f64,
        /// Energy U (k·R_s²).
        energy: f64,
        /// Contacts between non-rattlers.
        contacts: u32,
        /// Rattlers.
        rattlers: u32,
        /// Shear boundary condition of the path (as in `events`).
        boundary: Boundary,
    }
}

/// The Arrow schema of table `R`, with the metadata given.
pub fn schema<R: TableRow>(metadata: &Provenance) -> Schema {
    let fields: Vec<Field> = R::columns()
        .into_iter()
        .map(|(n, t, null)| Field::new(n, t, null))
        .collect();
    Schema::new_with_metadata(
        fields,
        metadata
            .entries
            .iter()
            .cloned()
            .collect::<std::collections::HashMap<String, String>>(),
    )
}

/// The file's metadata: schema version, table name, then the caller's provenance.
fn file_metadata<R: TableRow>(provenance: &Provenance) -> Provenance {
    let mut m = Provenance::default();
    m.set(KEY_SCHEMA_VERSION, SCHEMA_VERSION.to_string());
    m.set(KEY_TABLE, R::TABLE);
    for (k, v) in &provenance.entries {
        if k != KEY_SCHEMA_VERSION && k != KEY_TABLE {
            m.set(k.clone(), v.clone());
        }
    }
    m
}

/// Encode rows as a Parquet file in memory.
pub fn encode_table<R: TableRow>(rows: &[R], provenance: &Provenance) -> Result<Vec<u8>, IoError> {
    let meta = file_metadata::<R>(provenance);
    let schema = Arc::new(schema::<R>(&meta));
    let unwritable = |e: &dyn std::fmt::Display| IoError::Unwritable {
        what: format!("table {}", R::TABLE),
        message: e.to_string(),
    };
    let batch =
        RecordBatch::try_new(schema.clone(), R::to_arrays(rows)).map_err(|e| unwritable(&e))?;
    let kv = meta
        .entries
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .build();
    let mut out = Vec::new();
    let mut w = ArrowWriter::try_new(&mut out, schema, Some(props)).map_err(|e| unwritable(&e))?;
    w.write(&batch).map_err(|e| unwritable(&e))?;
    w.close().map_err(|e| unwritable(&e))?;
    Ok(out)
}

/// Write rows as a Parquet file, atomically.
pub fn write_table<R: TableRow>(
    path: impl AsRef<Path>,
    rows: &[R],
    provenance: &Provenance,
) -> Result<(), IoError> {
    write_atomic(path.as_ref(), &encode_table(rows, provenance)?)
}

/// Read a table file: its rows (in file order) and its metadata (every key-value pair,
/// including the schema version and table name). Refuses another schema version or table,
/// and missing or mistyped columns.
pub fn read_table<R: TableRow>(path: impl AsRef<Path>) -> Result<(Vec<R>, Provenance), IoError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|cause| IoError::Read {
        path: path.to_owned(),
        cause,
    })?;
    let bad = |e: &dyn std::fmt::Display| {
        table_error(&name, format!("not a readable Parquet table: {e}"))
    };
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| bad(&e))?;
    let mut meta = Provenance::default();
    if let Some(kv) = builder.metadata().file_metadata().key_value_metadata() {
        for e in kv {
            if e.key != "ARROW:schema" {
                meta.set(e.key.clone(), e.value.clone().unwrap_or_default());
            }
        }
    }
    match meta.get(KEY_SCHEMA_VERSION) {
        None => {
            return Err(table_error(
                &name,
                format!("not a jamkit table (no `{KEY_SCHEMA_VERSION}` in its metadata)"),
            ))
        }
        Some(v) if v != SCHEMA_VERSION.to_string() => {
            return Err(table_error(
                &name,
                format!("schema version {v} (this jamkit reads version {SCHEMA_VERSION})"),
            ))
        }
        Some(_) => {}
    }
    match meta.get(KEY_TABLE) {
        Some(t) if t == R::TABLE => {}
        other => {
            return Err(table_error(
                &name,
                format!(
                    "holds table `{}`, expected `{}`",
                    other.unwrap_or("?"),
                    R::TABLE
                ),
            ))
        }
    }
    // check every column's type up front, so that an empty file is checked too
    let schema = builder.schema().clone();
    for (col, dt, _) in R::columns() {
        let f = schema
            .field_with_name(col)
            .map_err(|_| table_error(&name, format!("missing column `{col}`")))?;
        let same = match (f.data_type(), &dt) {
            (DataType::List(a), DataType::List(b)) => a.data_type() == b.data_type(),
            (a, b) => a == b,
        };
        if !same {
            return Err(table_error(
                &name,
                format!("column `{col}` has type {} (expected {dt})", f.data_type()),
            ));
        }
    }
    let reader = builder.build().map_err(|e| bad(&e))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| bad(&e))?;
        rows.extend(R::from_batch(&batch, &name)?);
    }
    Ok((rows, meta))
}

/// The subdirectory of a study directory holding its tables.
pub const TABLES_DIR: &str = "tables";

/// The file of table `table` of the set `tag` in study directory `dir`:
/// `dir/tables/{table}.{tag}.parquet`.
pub fn table_path(dir: &Path, table: &str, tag: &str) -> PathBuf {
    dir.join(TABLES_DIR).join(format!("{table}.{tag}.parquet"))
}

/// Every table of a study, rows sorted by (N, P0, seed, index), each member's rows in stored
/// order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StudyTables {
    /// `packings` rows (one per member).
    pub packings: Vec<PackingRow>,
    /// `events` rows.
    pub events: Vec<EventRow>,
    /// `response` rows.
    pub response: Vec<ResponseRow>,
    /// `contacts` rows.
    pub contacts: Vec<ContactRow>,
    /// `stress` rows.
    pub stress: Vec<StressRow>,
    /// The tags of the sets read, sorted, with the metadata of each set's `packings` file.
    pub sets: Vec<(String, Provenance)>,
}

impl StudyTables {
    /// Rows of every table of the member with these keys: (packing, events, response,
    /// contacts, stress). `None` if the member is not stored.
    pub fn member(&self, key: (u32, f64, u64, u64)) -> Option<MemberRows> {
        let pick =
            |k: &(u32, f64, u64, u64)| k.0 == key.0 && k.1 == key.1 && k.2 == key.2 && k.3 == key.3;
        let packing = self.packings.iter().find(|r| pick(&r.key()))?.clone();
        Some(MemberRows {
            packing,
            events: self
                .events
                .iter()
                .filter(|r| pick(&r.key()))
                .cloned()
                .collect(),
            response: self
                .response
                .iter()
                .filter(|r| pick(&r.key()))
                .cloned()
                .collect(),
            contacts: self
                .contacts
                .iter()
                .filter(|r| pick(&r.key()))
                .cloned()
                .collect(),
            stress: self
                .stress
                .iter()
                .filter(|r| pick(&r.key()))
                .cloned()
                .collect(),
        })
    }
}

/// Every row of one member.
#[derive(Clone, Debug, PartialEq)]
pub struct MemberRows {
    /// Its `packings` row.
    pub packing: PackingRow,
    /// Its `events` rows.
    pub events: Vec<EventRow>,
    /// Its `response` rows.
    pub response: Vec<ResponseRow>,
    /// Its `contacts` rows.
    pub contacts: Vec<ContactRow>,
    /// Its `stress` rows.
    pub stress: Vec<StressRow>,
}

/// The tags of the complete table sets in `dir/tables` (those with a `packings` file), sorted.
pub fn table_tags(dir: &Path) -> Result<Vec<String>, IoError> {
    let tdir = dir.join(TABLES_DIR);
    if !tdir.exists() {
        return Ok(Vec::new());
    }
    let entries = std::fs::read_dir(&tdir).map_err(|cause| IoError::Read {
        path: tdir.clone(),
        cause,
    })?;
    let mut tags = Vec::new();
    for e in entries {
        let e = e.map_err(|cause| IoError::Read {
            path: tdir.clone(),
            cause,
        })?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(tag) = name
            .strip_prefix("packings.")
            .and_then(|r| r.strip_suffix(".parquet"))
        {
            tags.push(tag.to_owned());
        }
    }
    tags.sort();
    Ok(tags)
}

/// Sort rows by their study keys (N, P0, seed, index), stably: a member's rows keep their
/// stored order.
pub fn sort_rows<R: TableRow>(rows: &mut [R]) {
    rows.sort_by(|a, b| {
        let (x, y) = (a.key(), b.key());
        x.0.cmp(&y.0)
            .then(x.1.total_cmp(&y.1))
            .then(x.2.cmp(&y.2))
            .then(x.3.cmp(&y.3))
    });
}

/// Read every complete table set of study directory `dir` (see the module docs). A member
/// stored in two sets is an error naming both files.
pub fn read_study_tables(dir: impl AsRef<Path>) -> Result<StudyTables, IoError> {
    let dir = dir.as_ref();
    let mut out = StudyTables::default();
    let mut owner: std::collections::HashMap<(u32, u64, u64, u64), PathBuf> =
        std::collections::HashMap::new();
    for tag in table_tags(dir)? {
        let pp = table_path(dir, "packings", &tag);
        let (packings, meta) = read_table::<PackingRow>(&pp)?;
        for r in &packings {
            let k = (r.n, r.p0.to_bits(), r.seed, r.index);
            if let Some(other) = owner.insert(k, pp.clone()) {
                return Err(table_error(
                    &pp.display().to_string(),
                    format!(
                        "member N = {}, P0 = {:e}, seed {}, index {} is also stored in {}",
                        r.n,
                        r.p0,
                        r.seed,
                        r.index,
                        other.display()
                    ),
                ));
            }
        }
        out.packings.extend(packings);
        out.events
            .extend(read_table::<EventRow>(table_path(dir, "events", &tag))?.0);
        out.response
            .extend(read_table::<ResponseRow>(table_path(dir, "response", &tag))?.0);
        out.contacts
            .extend(read_table::<ContactRow>(table_path(dir, "contacts", &tag))?.0);
        out.stress
            .extend(read_table::<StressRow>(table_path(dir, "stress", &tag))?.0);
        out.sets.push((tag, meta));
    }
    sort_rows(&mut out.packings);
    sort_rows(&mut out.events);
    sort_rows(&mut out.response);
    sort_rows(&mut out.contacts);
    sort_rows(&mut out.stress);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vocabulary_columns_refuse_unknown_names_and_read_back_typed() {
        let a = StringArray::from(vec!["break", "explode"]);
        let e = ChangeKind::from_array(&a).unwrap_err();
        assert!(e.contains("'explode'") && e.contains("make_rattler"), "{e}");
        let kinds = vec![ChangeKind::MakeRattler, ChangeKind::Mixed];
        let back = ChangeKind::from_array(ChangeKind::to_array(kinds.clone()).as_ref()).unwrap();
        assert_eq!(back, kinds);
        let stops = vec![None, Some(StopReason::NoNearbyMinimum)];
        let arr = Option::<StopReason>::to_array(stops.clone());
        assert_eq!(
            Option::<StopReason>::from_array(arr.as_ref()).unwrap(),
            stops
        );
        let lists = vec![vec![], vec![Boundary::FixedPressure, Boundary::FixedArea]];
        let arr = Vec::<Boundary>::to_array(lists.clone());
        assert_eq!(Vec::<Boundary>::from_array(arr.as_ref()).unwrap(), lists);
        // stored as the names, so a reader without jamkit sees the same strings as before
        assert_eq!(<ChangeKind as Column>::data_type(), DataType::Utf8);
    }
}
