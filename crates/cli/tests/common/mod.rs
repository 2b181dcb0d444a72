//! Helpers shared by the CLI integration tests: run the built binary, find the reference
//! data, make scratch directories.

// each test crate uses a different subset
#![allow(dead_code)]

use jamkit_io::tables::{read_study_tables, StudyTables};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the built `jamkit` with `args` (outside any Slurm array task).
pub fn jamkit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_jamkit"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .expect("run jamkit")
}

/// Run the built `jamkit` with `args`, which must succeed; its stdout.
pub fn jamkit_ok(args: &[&str]) -> String {
    let out = jamkit(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// tests/data/reference of the repository.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

/// A packing file of the reference data set.
pub fn reference_packing(name: &str) -> PathBuf {
    data_dir().join("packings").join(name)
}

/// An empty scratch directory `name` (names must be unique across the CLI tests).
pub fn fresh_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch directory");
    d
}

/// The tables with every wall-time column zeroed, as text (NaN compares equal as text).
pub fn normalised(dir: &Path) -> String {
    let mut t: StudyTables = read_study_tables(dir).unwrap();
    for r in &mut t.packings {
        r.create_seconds = 0.0;
        r.shear_seconds = r.shear_seconds.map(|_| 0.0);
    }
    for r in &mut t.response {
        r.seconds = 0.0;
    }
    t.sets.clear();
    format!(
        "{:?}\n{:?}\n{:?}\n{:?}\n{:?}",
        t.packings, t.events, t.response, t.contacts, t.stress
    )
}
