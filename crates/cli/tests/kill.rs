//! Kill -9 and resume: `create` and `shear --out` (`study` in `study.rs`) stopped at points
//! of their own progress, then rerun to completion, end exactly as an uninterrupted run (every field except
//! timings) and leave no temporary file behind. A stale temporary of a dead writer planted in
//! the directory is removed on resume; one of another machine is left alone.
//!
//! The stops are placed by the test-only switch `JAMKIT_TEST_ABORT_AFTER=WHAT:K`
//! ([`jamkit_io::stop`]): the process aborts, with no cleanup as under `kill -9`, right after
//! its K-th packing, step row or change is stored, so where a run stops does not depend on
//! the machine's load (other worker threads are wherever they are at that moment).

mod common;
use common::*;

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Run `args` in `cwd` (where an abort's core file would go) with
/// `JAMKIT_TEST_ABORT_AFTER=what:k`. Returns the pid and whether the process aborted there
/// (`false`: it ended before its k-th store).
fn abort_after(args: &[&str], cwd: &Path, what: &str, k: usize) -> (u32, bool) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_jamkit"))
        .args(args)
        .current_dir(cwd)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env(jamkit_io::stop::ABORT_VAR, format!("{what}:{k}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start jamkit");
    let pid = child.id();
    let status = child.wait().expect("wait for jamkit");
    // SIGABRT
    (pid, status.signal() == Some(6))
}

/// Lines of `path` (0 if it does not exist yet).
fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// Finished packings (`N*.jamkit`) in `dir`.
fn packings(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |d| {
        d.filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy();
            name.starts_with('N') && name.ends_with(".jamkit")
        })
        .count()
    })
}

/// A progress target between `now` (exclusive) and `total` (exclusive) at fraction `f`.
fn target(now: usize, total: usize, f: f64) -> usize {
    let room = total.saturating_sub(now + 1).max(1);
    now + 1 + ((f * room as f64) as usize).min(room - 1)
}

/// Pseudo-random fractions in (0.05, 0.95) from a fixed seed (SplitMix64).
fn fractions(seed: u64, count: usize) -> Vec<f64> {
    let mut z = seed;
    (0..count)
        .map(|_| {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^= x >> 31;
            0.05 + 0.9 * (x >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}

fn temporaries(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .contains(".jamkit-tmp-")
        })
        .collect()
}

/// Every file of `dir` (name → text), with `strip` applied to each text.
fn contents(dir: &Path, strip: impl Fn(&str, &str) -> String) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let text = std::fs::read_to_string(&p).unwrap();
            let stripped = strip(&name, &text);
            (name, stripped)
        })
        .collect();
    v.sort();
    v
}

/// A packing file without its timing line, a summary table without its `seconds` column.
fn without_timings(name: &str, text: &str) -> String {
    if name.ends_with(".jamkit") {
        return text
            .lines()
            .filter(|l| !l.starts_with("seconds"))
            .collect::<Vec<_>>()
            .join("\n");
    }
    if name == "summary.csv" {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = header.iter().position(|&h| h == "seconds").unwrap();
        return text
            .lines()
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .filter(|&(k, _)| k != col)
                    .map(|(_, f)| f)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect::<Vec<_>>()
            .join("\n");
    }
    text.to_owned()
}

#[test]
fn create_killed_and_resumed_equals_an_uninterrupted_run() {
    let base = fresh_dir("kill-create");
    let (whole, killed) = (base.join("whole"), base.join("killed"));
    let args = |out: &Path| {
        [
            "create",
            "--n",
            "32",
            "--pressure",
            "1e-2",
            "--count",
            "10",
            "--seed",
            "9",
            "--threads",
            "2",
            "--quiet",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect::<Vec<String>>()
    };
    let whole_args = args(&whole);
    let whole_args: Vec<&str> = whole_args.iter().map(String::as_str).collect();
    jamkit_ok(&whole_args);
    let killed_args = args(&killed);
    let killed_args: Vec<&str> = killed_args.iter().map(String::as_str).collect();
    std::fs::create_dir_all(&killed).unwrap();
    let mut last_pid = 0;
    for f in fractions(7, 4) {
        let now = packings(&killed);
        if now >= 10 {
            break;
        }
        // stop once the packing at `at` is written, the other thread in its next one
        let at = target(now, 10, f);
        let (pid, aborted) = abort_after(&killed_args, &base, "packing", at - now);
        last_pid = pid;
        assert!(aborted, "stopped after packing {at}");
        assert!(packings(&killed) >= at);
    }
    assert_ne!(last_pid, 0, "no run was stopped");
    // a temporary of the killed writer (as if it died between write and rename), and one of
    // another machine, which is not ours to remove
    let ours = killed.join(format!(
        ".N32-P1e-2-s9-00003.jamkit.jamkit-tmp-{}-{last_pid}-0",
        jamkit_io::host_tag()
    ));
    let foreign = killed.join(".N32-P1e-2-s9-00004.jamkit.jamkit-tmp-elsewhere-1-0");
    std::fs::write(&ours, "partial").unwrap();
    std::fs::write(&foreign, "partial").unwrap();
    jamkit_ok(&killed_args);
    assert!(!ours.exists(), "the dead writer's temporary is removed");
    assert!(
        foreign.exists(),
        "another machine's fresh temporary is left"
    );
    std::fs::remove_file(&foreign).unwrap();
    assert_eq!(temporaries(&killed), Vec::<PathBuf>::new());
    assert_eq!(
        contents(&killed, without_timings),
        contents(&whole, without_timings)
    );
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn shear_killed_and_resumed_equals_an_uninterrupted_run() {
    let base = fresh_dir("kill-shear");
    let file = reference_packing("N16~P1e-3~0001.txt");
    let file = file.to_str().unwrap();
    let (whole, killed) = (base.join("whole"), base.join("killed"));
    let (w, k) = (whole.to_str().unwrap(), killed.to_str().unwrap());
    let whole_stdout = jamkit_ok(&["shear", file, "--changes", "3", "--out", w]);
    // data rows, header aside
    let rows = |p: &Path| lines(p).saturating_sub(1);
    let total = rows(&whole.join("steps.csv"));
    let steps = killed.join("steps.csv");
    let mut last_pid = 0;
    for f in fractions(11, 5) {
        let now = rows(&steps);
        if now >= total {
            break;
        }
        // a resumed run rewrites the rows after its last stored change, so `at - now` new
        // rows end at or before row `at`: always before the end of the run
        let at = target(now, total, f);
        let (pid, aborted) = abort_after(
            &["shear", file, "--changes", "3", "--out", k],
            &base,
            "step",
            at - now,
        );
        last_pid = pid;
        assert!(aborted, "stopped before step row {at}");
        assert!(rows(&steps) <= at, "{} rows", rows(&steps));
    }
    assert_ne!(last_pid, 0, "no run was stopped");
    let _ = std::fs::create_dir_all(&killed);
    let ours = killed.join(format!(
        ".change_002.jamkit.jamkit-tmp-{}-{last_pid}-0",
        jamkit_io::host_tag()
    ));
    std::fs::write(&ours, "partial").unwrap();
    let resumed_stdout = jamkit_ok(&["shear", file, "--changes", "3", "--out", k]);
    assert!(!ours.exists(), "the dead writer's temporary is removed");
    assert_eq!(temporaries(&killed), Vec::<PathBuf>::new());
    assert_eq!(resumed_stdout, whole_stdout, "the printed results");
    let same = |_: &str, t: &str| t.to_owned();
    assert_eq!(contents(&killed, same), contents(&whole, same));
    // every change listed in events.csv has its packing
    let events = std::fs::read_to_string(killed.join("events.csv")).unwrap();
    assert_eq!(events.lines().count(), 4);
    let _ = std::fs::remove_dir_all(&base);
}

/// A killed run's partial last row is dropped and rewritten on resume.
#[test]
fn shear_resume_drops_a_partial_row() {
    let base = fresh_dir("kill-shear-partial");
    let file = reference_packing("N16~P1e-3~0001.txt");
    let file = file.to_str().unwrap();
    let (whole, cut) = (base.join("whole"), base.join("cut"));
    let (w, c) = (whole.to_str().unwrap(), cut.to_str().unwrap());
    let args = |d: &str| {
        vec![
            "shear",
            file,
            "--to-strain",
            "0.001",
            "--steps",
            "8",
            "--units",
            "gamma",
            "--out",
        ]
        .into_iter()
        .map(String::from)
        .chain([d.to_string()])
        .collect::<Vec<String>>()
    };
    let wa = args(w);
    jamkit_ok(&wa.iter().map(String::as_str).collect::<Vec<_>>());
    std::fs::create_dir_all(&cut).unwrap();
    for name in ["shear-run.json", "steps.csv"] {
        std::fs::copy(whole.join(name), cut.join(name)).unwrap();
    }
    // keep three rows and half of the fourth, as a kill in the middle of a write would
    let text = std::fs::read_to_string(cut.join("steps.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let partial = format!(
        "{}\n{}",
        lines[..4].join("\n"),
        &lines[4][..lines[4].len() / 2]
    );
    std::fs::write(cut.join("steps.csv"), partial).unwrap();
    let ca = args(c);
    jamkit_ok(&ca.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(
        std::fs::read_to_string(cut.join("steps.csv")).unwrap(),
        text
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// The rows of a CSV table as fields.
fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

/// Whether two CSV fields agree: equal text, or numbers within `rel` of each other.
fn close(a: &str, b: &str, rel: f64) -> bool {
    match (a.parse::<f64>(), b.parse::<f64>()) {
        _ if a == b => true,
        (Ok(x), Ok(y)) => (x - y).abs() <= rel * x.abs().max(y.abs()),
        _ => false,
    }
}

/// The event search under a free box, stopped just after one of its changes is stored and
/// resumed (each time: each run stores one more change), continues from that change: the
/// same changes (classes, pairs, counts exactly; strains and stresses within the bracket
/// tolerance, as the event search's probe history starts afresh), every change file present,
/// no temporary left.
#[test]
fn an_event_search_under_a_free_box_continues_after_its_last_stored_change() {
    let base = fresh_dir("kill-shear-event");
    let file = reference_packing("N16~P1e-3~0001.txt");
    let file = file.to_str().unwrap();
    let (whole, killed) = (base.join("whole"), base.join("killed"));
    let (w, k) = (whole.to_str().unwrap(), killed.to_str().unwrap());
    let args = |d: &str| -> Vec<String> {
        [
            "shear",
            file,
            "--changes",
            "4",
            "--search",
            "event",
            "--boundary",
            "fixed-pressure",
            "--out",
            d,
        ]
        .map(String::from)
        .to_vec()
    };
    let wa = args(w);
    jamkit_ok(&wa.iter().map(String::as_str).collect::<Vec<_>>());
    let ka = args(k);
    let ka: Vec<&str> = ka.iter().map(String::as_str).collect();
    let events = killed.join("events.csv");
    for change in 1..4 {
        // stop right after this run's first change is stored: change `change`
        let (_, aborted) = abort_after(&ka, &base, "change", 1);
        assert!(aborted, "stopped after change {change}");
        assert_eq!(lines(&events), 1 + change, "header and {change} change(s)");
    }
    jamkit_ok(&ka);
    assert_eq!(temporaries(&killed), Vec::<PathBuf>::new());
    let (a, b) = (csv_rows(&whole.join("events.csv")), csv_rows(&events));
    assert_eq!(a.len(), 5, "4 changes");
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        for (x, y) in ra.iter().zip(rb) {
            assert!(close(x, y, 1e-5), "{x} vs {y}\n{ra:?}\n{rb:?}");
        }
    }
    for c in 1..=4 {
        assert!(killed.join(format!("change_{c:03}.jamkit")).exists());
    }
    let _ = std::fs::remove_dir_all(&base);
}

/// A stored run that does not fit is refused with the file named: another option (its
/// manifest), a damaged events table, a change file of another run.
#[test]
fn a_mismatched_or_damaged_stored_shear_run_is_refused() {
    let base = fresh_dir("kill-shear-refused");
    let file = reference_packing("N16~P1e-3~0001.txt");
    let file = file.to_str().unwrap();
    let dir = base.join("run");
    let d = dir.to_str().unwrap();
    jamkit_ok(&["shear", file, "--changes", "2", "--out", d]);
    let refused = |args: &[&str], names: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_jamkit"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(names), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    refused(
        &[
            "shear",
            file,
            "--changes",
            "2",
            "--search",
            "event",
            "--out",
            d,
        ],
        "shear-run.json",
    );
    let other = reference_packing("N16~P1e-3~0002.txt");
    refused(
        &[
            "shear",
            other.to_str().unwrap(),
            "--changes",
            "2",
            "--out",
            d,
        ],
        "shear-run.json",
    );
    let events = dir.join("events.csv");
    let good = std::fs::read_to_string(&events).unwrap();
    std::fs::write(&events, good.replacen(",break,", ",brake,", 1)).unwrap();
    refused(&["shear", file, "--changes", "2", "--out", d], "events.csv");
    std::fs::write(&events, &good).unwrap();
    let change = dir.join("change_001.jamkit");
    let text = std::fs::read_to_string(&change).unwrap();
    std::fs::write(&change, text.replace("change = 1", "change = 7")).unwrap();
    refused(
        &["shear", file, "--changes", "2", "--out", d],
        "change_001.jamkit",
    );
    std::fs::write(&change, text).unwrap();
    jamkit_ok(&["shear", file, "--changes", "2", "--out", d]);
    let _ = std::fs::remove_dir_all(&base);
}
