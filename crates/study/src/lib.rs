//! # jamkit-study
//!
//! Studies: the paper's ensembles over an (N, P0) grid, run member by member, resumable after
//! a kill at any moment, splittable into array tasks, and stored as tidy Parquet tables
//! ([`jamkit_io::tables`]). The `jamkit study` and `jamkit report` commands, tests and
//! benchmarks all drive studies through this crate.
//!
//! * [`spec`]: the study definition ([`Study`], TOML) and its fixed member order;
//! * [`member`]: one member: packing, shear run, linear responses, table rows;
//! * [`runner`]: a task of a study in a directory: resume, parts, table sets
//!   ([`run_task`]), and what a directory holds ([`status`], [`load`], [`read_tables`]);
//! * [`lock`]: one process per task of a directory (OS advisory locks, released on death);
//! * [`mod@estimate`]: the projected cost of a study from short measured runs.
//!
//! **Study directory.** `study.toml` (the resolved study; a rerun must match it),
//! `packings/{member}.jamkit` (each member's packing, written when created and reused on
//! resume), `parts/{member}.{table}.parquet` (a finished member's rows, written atomically,
//! `packings` last, until its task's tables are assembled) and `tables/{table}.{tag}.parquet`
//! (one file per table per task, written atomically when every member of the task is done;
//! the parts are then removed), and `locks/` (one lock file per task: a second process for a
//! running task, or a task of another split, is refused at once, naming the holder; see
//! [`lock`]). A kill loses at most the members in flight; resumed or split, the tables hold the
//! same rows as an uninterrupted run, apart from the wall-time columns. Every table file and
//! part records the study it was written for (`jamkit.study` in its metadata): a file of
//! another study in `tables/` or `parts/` is refused by name, by `run_task` and [`load`]
//! alike. A stored member's missing packing file is re-made from its seed on resume and
//! checked against the stored row.

pub mod estimate;
pub mod lock;
pub mod member;
pub mod runner;
pub mod spec;

pub use estimate::{estimate, CostEstimate, EnsembleCost};
pub use runner::{load, read_tables, run_task, status, RunOptions, RunSummary, Status};
pub use spec::{MemberKey, ProtocolName, Study};

use thiserror::Error;

/// Subdirectory of a study directory holding the packings.
pub const PACKINGS_DIR: &str = "packings";
/// Subdirectory holding finished members' rows until their task's tables are written.
pub const PARTS_DIR: &str = "parts";
/// The study definition file of a study directory.
pub const STUDY_FILE: &str = "study.toml";

/// The git commit this crate was built from ("unknown" outside a git checkout).
pub const GIT_COMMIT: &str = env!("JAMKIT_GIT_COMMIT");

/// The `created_by` line of a packing file written by a jamkit command: the version, the
/// git commit of the build and the command, e.g. `jamkit 0.1.0 (commit 3aa2e70…) create`.
pub fn created_by(command: &str) -> String {
    format!(
        "jamkit {} (commit {}) {command}",
        env!("CARGO_PKG_VERSION"),
        GIT_COMMIT
    )
}
/// The jamkit version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// What can go wrong defining, running or reading a study.
#[derive(Debug, Error)]
pub enum StudyError {
    /// A study field has an invalid value.
    #[error("`{key}`: {message}")]
    Invalid {
        /// The key.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// A study file cannot be read or is invalid.
    #[error("{file}: {message}")]
    File {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// Bad run options (task numbers, threads).
    #[error("{0}")]
    Options(String),
    /// A study directory holds something that does not belong to this study.
    #[error("{0}")]
    Conflict(String),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] jamkit_io::IoError),
    /// A simulation stage refused its input.
    #[error("{stage}: {cause}")]
    Sim {
        /// The stage (creation, shear, …).
        stage: &'static str,
        /// The simulation's reason.
        cause: jamkit_sim::SimError,
    },
    /// A member failed; the others are stored.
    #[error("member {member}: {cause}")]
    Member {
        /// The member's name.
        member: String,
        /// Why.
        cause: Box<StudyError>,
    },
    /// The thread pool could not be built.
    #[error("cannot create the thread pool: {0}; the system refused its threads (a limit on threads, processes or memory): use fewer --threads")]
    Threads(String),
}
