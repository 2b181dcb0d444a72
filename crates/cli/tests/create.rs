//! `jamkit create` run as a user would: output files, summary, resume, bad input.

mod common;
use common::*;

use std::path::Path;

fn summary_rows(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn creates_writes_and_resumes() {
    let dir = fresh_dir("create-resume");
    let d = dir.to_str().unwrap();
    let out = jamkit(&[
        "create",
        "--n",
        "16",
        "--pressure",
        "1e-2",
        "--count",
        "3",
        "--seed",
        "5",
        "--out",
        d,
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = summary_rows(&dir);
    assert_eq!(rows.len(), 3);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0], format!("N16-P1e-2-s5-0000{k}.jamkit"));
        assert_eq!(r[4], k.to_string(), "index column");
        assert_eq!(r[17], "converged");
    }
    let first = std::fs::read(dir.join("N16-P1e-2-s5-00001.jamkit")).unwrap();
    // the file names the version and the git commit of the build that wrote it
    let text = String::from_utf8_lossy(&first);
    let by = text
        .lines()
        .find_map(|l| l.strip_prefix("created_by = "))
        .expect("a created_by line");
    assert_eq!(
        by,
        format!(
            "jamkit {} (commit {}) create",
            env!("CARGO_PKG_VERSION"),
            jamkit_study::GIT_COMMIT
        )
    );
    // a "killed" run: remove one packing; the rerun remakes exactly it, bit for bit, and
    // extends the ensemble
    std::fs::remove_file(dir.join("N16-P1e-2-s5-00001.jamkit")).unwrap();
    let out = jamkit(&[
        "create",
        "--n",
        "16",
        "--pressure",
        "1e-2",
        "--count",
        "4",
        "--seed",
        "5",
        "--out",
        d,
    ]);
    assert!(out.status.success());
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("2 packing(s) made, 2 already present"),
        "{msg}"
    );
    let again = std::fs::read(dir.join("N16-P1e-2-s5-00001.jamkit")).unwrap();
    let strip = |b: &[u8]| {
        String::from_utf8_lossy(b)
            .lines()
            .filter(|l| !l.starts_with("seconds"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(
        strip(&first),
        strip(&again),
        "same seed and index, same packing"
    );
    assert_eq!(summary_rows(&dir).len(), 4);
    // the ladder protocol is recorded with each packing
    let lad = dir.join("ladder");
    let out = jamkit(&[
        "create",
        "--n",
        "16",
        "--pressure",
        "1e-6",
        "--count",
        "1",
        "--out",
        lad.to_str().unwrap(),
        "--protocol",
        "ladder",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = summary_rows(&lad);
    assert_eq!(rows[0].last().unwrap(), "ladder(1e-4)");
    assert_eq!(rows[0][17], "converged");
    // the packing files are readable by `info`
    let out = jamkit(&[
        "info",
        "--json",
        dir.join("N16-P1e-2-s5-00003.jamkit").to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["pressure"].as_f64().unwrap() - 1e-2).abs() < 1e-12);
}

#[test]
fn bad_arguments_are_clear_errors() {
    let dir = fresh_dir("create-bad");
    let d = dir.to_str().unwrap();
    for (args, needle) in [
        (vec!["--n", "15", "--pressure", "1e-3"], "15 is odd"),
        (vec!["--n", "2", "--pressure", "1e-3"], "from 10 to"),
        (
            vec!["--n", "16", "--pressure", "-1"],
            "'--pressure <PRESSURE>'",
        ),
        (vec!["--n", "16", "--pressure", "0"], "out of range"),
        (vec!["--n", "16", "--pressure", "nan"], "not finite"),
        (vec!["--n", "16", "--pressure", "inf"], "not finite"),
        (
            vec!["--n", "16", "--pressure", "1e-3", "--count", "0"],
            "--count",
        ),
    ] {
        let mut a = vec!["create", "--out", d];
        a.extend(args);
        let out = jamkit(&a);
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(msg.contains(needle), "{a:?}: {msg}");
        assert!(!msg.contains("panicked"));
    }
}

/// Two ensembles sharing one `--out` folder: the summary lists both (3 + 4 rows), sorted by
/// (N, P0, seed, index).
#[test]
fn ensembles_sharing_a_folder_keep_all_rows() {
    let dir = fresh_dir("create-mix");
    let d = dir.to_str().unwrap();
    for (n, count) in [("32", "4"), ("16", "3")] {
        let out = jamkit(&[
            "create",
            "--n",
            n,
            "--pressure",
            "1e-2",
            "--count",
            count,
            "--out",
            d,
            "--quiet",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let files: Vec<String> = summary_rows(&dir)
        .into_iter()
        .map(|r| r[0].clone())
        .collect();
    let expected: Vec<String> = (0..3)
        .map(|k| format!("N16-P1e-2-s1-0000{k}.jamkit"))
        .chain((0..4).map(|k| format!("N32-P1e-2-s1-0000{k}.jamkit")))
        .collect();
    assert_eq!(files, expected);
}
