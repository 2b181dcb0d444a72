//! A study folder that more than one process, or more than one study, touches: a second
//! process on a running task is refused at once naming the holder, array tasks of one split
//! run side by side, and a task killed while it holds its lock leaves nothing that blocks;
//! table files and parts of another study are refused by name, by `study` and `report`; a
//! stored member's deleted packing is re-made from its seed and checked against its rows.
//!
//! A running process is held where the test needs it by the test-only switch
//! `JAMKIT_TEST_PAUSE_AFTER=WHAT:K` ([`jamkit_io::stop`]): it says on stderr that it paused
//! and blocks; the test reads that line, so nothing races a timer.

mod common;
use common::*;
use jamkit_io::tables::{read_study_tables, read_table, write_table, PackingRow};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const STUDY: &str = "name = \"shared\"\nseed = 4\nn = [16]\npressure = [1e-2]\ncount = 4\nchanges = 1\nresponse = true\n";

/// The binary with `args` run in `cwd`, with extra environment variables.
fn run(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_jamkit"));
    c.args(args)
        .current_dir(cwd)
        .env_remove("SLURM_ARRAY_TASK_ID");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run jamkit")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    stderr(o)
}

/// Exit 2 with a message containing every one of `needles`; the message.
fn refused(o: &Output, needles: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// Start `args` with `JAMKIT_TEST_PAUSE_AFTER=stop` and return once it says it paused.
fn start_paused(cwd: &Path, args: &[&str], stop: &str) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_jamkit"))
        .args(args)
        .current_dir(cwd)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env(jamkit_io::stop::PAUSE_VAR, stop)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start jamkit");
    let mut seen = String::new();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    loop {
        match lines.next() {
            Some(Ok(l)) if l.starts_with("jamkit: paused after") => break,
            Some(Ok(l)) => seen.push_str(&l),
            _ => panic!("{args:?} ended without pausing: {seen}"),
        }
    }
    child
}

/// A scratch directory with the study file `STUDY` (edited by `edit`) as `s.toml`.
fn setup(name: &str, edit: impl Fn(&str) -> String) -> (PathBuf, String) {
    let base = fresh_dir(name);
    let spec = base.join("s.toml");
    std::fs::write(&spec, edit(STUDY)).unwrap();
    (base, spec.display().to_string())
}

#[test]
fn a_second_process_on_a_running_task_is_refused_naming_it_and_nothing_is_left_blocked() {
    let (base, s) = setup("folder-lock", str::to_owned);
    let d = base.join("d");
    let o = d.to_str().unwrap();
    let args = ["study", &s, "--out", o, "--threads", "1", "--quiet"];
    // the first holds its task's lock and has not started
    let mut first = start_paused(&base, &args, "lock:1");
    let pid = first.id().to_string();
    let host = jamkit_io::host_tag();
    let msg = refused(
        &run(&base, &args, &[]),
        &[
            "is in use",
            &format!("pid {pid} on host {host} since "),
            "task 0 of 1",
            "t00000of00001.lock",
        ],
    );
    // a task of another split would run some of the same members
    refused(
        &run(
            &base,
            &["study", &s, "--out", o, "--tasks", "2", "--task", "1"],
            &[],
        ),
        &["another split", &format!("pid {pid}"), "task 0 of 1"],
    );
    // neither refused process wrote a result
    let results = |sub: &str| std::fs::read_dir(d.join(sub)).map_or(0, |e| e.count());
    assert_eq!(
        (results("packings"), results("parts"), results("tables")),
        (0, 0, 0),
        "{msg}"
    );
    // killed while holding the lock (SIGKILL): the lock goes with the process
    first.kill().unwrap();
    first.wait().unwrap();
    ok(&run(&base, &args, &[]));
    let rep = run(&base, &["report", o], &[]);
    assert!(rep.status.success(), "{}", stderr(&rep));
    assert_eq!(read_study_tables(&d).unwrap().packings.len(), 4);
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn array_tasks_of_one_split_run_side_by_side_and_end_as_one_process() {
    let (base, s) = setup("folder-array", str::to_owned);
    let whole = base.join("whole");
    ok(&run(
        &base,
        &["study", &s, "--out", whole.to_str().unwrap(), "--quiet"],
        &[],
    ));
    let d = base.join("d");
    let o = d.to_str().unwrap();
    let task = |i: &'static str| {
        [
            "study",
            &s,
            "--out",
            o,
            "--tasks",
            "2",
            "--task",
            i,
            "--threads",
            "1",
            "--quiet",
        ]
    };
    // task 0 stores one of its two members and holds on
    let mut zero = start_paused(&base, &task("0"), "member:1");
    // task 1 runs to its end beside it
    ok(&run(&base, &task("1"), &[]));
    // the whole study as one task is refused while task 0 of 2 runs
    refused(
        &run(&base, &["study", &s, "--out", o, "--quiet"], &[]),
        &[
            "another split",
            &format!("pid {}", zero.id()),
            "task 0 of 2",
        ],
    );
    zero.kill().unwrap();
    zero.wait().unwrap();
    let last = ok(&run(
        &base,
        &["study", &s, "--out", o, "--tasks", "2", "--task", "0"],
        &[],
    ));
    assert!(
        last.contains("1 member(s) run, 1 skipped") && last.contains("4 of 4 members"),
        "{last}"
    );
    assert_eq!(normalised(&d), normalised(&whole));
    assert!(d.join("report.md").exists());
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn tables_and_parts_of_another_study_are_refused_by_name() {
    // the other study: the same members (name, seed, grid), one more change each
    let (base, s) = setup("folder-foreign", str::to_owned);
    let other_spec = base.join("other.toml");
    std::fs::write(&other_spec, STUDY.replace("changes = 1", "changes = 2")).unwrap();
    let (mine, other) = (base.join("mine"), base.join("other"));
    let o = mine.to_str().unwrap();
    // the other study stopped after its set is written, before its parts are removed
    let out = run(
        &base,
        &[
            "study",
            other_spec.to_str().unwrap(),
            "--out",
            other.to_str().unwrap(),
            "--quiet",
        ],
        &[(jamkit_io::stop::ABORT_VAR, "set:1")],
    );
    assert!(!out.status.success());
    ok(&run(&base, &["study", &s, "--out", o, "--quiet"], &[]));
    let reference = normalised(&mine);

    // a whole set of the other study beside ours
    let foreign: Vec<PathBuf> = ["events", "response", "contacts", "stress", "packings"]
        .iter()
        .map(|t| {
            let to = mine.join(format!("tables/{t}.t00001of00002.parquet"));
            std::fs::copy(other.join(format!("tables/{t}.t00000of00001.parquet")), &to).unwrap();
            to
        })
        .collect();
    let name = "tables/packings.t00001of00002.parquet";
    refused(&run(&base, &["report", o], &[]), &[name, "another study"]);
    refused(
        &run(&base, &["study", &s, "--out", o], &[]),
        &[name, "another study"],
    );
    for f in &foreign {
        std::fs::remove_file(f).unwrap();
    }
    // one file of our set replaced by the other study's
    let events = mine.join("tables/events.t00000of00001.parquet");
    let ours = std::fs::read(&events).unwrap();
    std::fs::copy(other.join("tables/events.t00000of00001.parquet"), &events).unwrap();
    refused(
        &run(&base, &["report", o], &[]),
        &["tables/events.t00000of00001.parquet", "another study"],
    );
    std::fs::write(&events, ours).unwrap();
    ok(&run(&base, &["report", o], &[]));

    // an unfinished split: task 0 of 2 done, and a part of the other study for a member of
    // task 1
    let split = base.join("split");
    let so = split.to_str().unwrap();
    ok(&run(
        &base,
        &[
            "study", &s, "--out", so, "--tasks", "2", "--task", "0", "--quiet",
        ],
        &[],
    ));
    let member = "N16-P1e-2-s4-00001";
    for t in ["events", "response", "contacts", "stress", "packings"] {
        std::fs::copy(
            other.join(format!("parts/{member}.{t}.parquet")),
            split.join(format!("parts/{member}.{t}.parquet")),
        )
        .unwrap();
    }
    let part = format!("parts/{member}.packings.parquet");
    refused(&run(&base, &["report", so], &[]), &[&part, "another study"]);
    refused(
        &run(
            &base,
            &["study", &s, "--out", so, "--tasks", "2", "--task", "1"],
            &[],
        ),
        &[&part, "another study"],
    );
    for t in ["events", "response", "contacts", "stress", "packings"] {
        std::fs::remove_file(split.join(format!("parts/{member}.{t}.parquet"))).unwrap();
    }
    // a part named for no member of the study
    let stray = split.join("parts/N16-P1e-2-s9-00000.events.parquet");
    std::fs::copy(other.join(format!("parts/{member}.events.parquet")), &stray).unwrap();
    refused(
        &run(
            &base,
            &["study", &s, "--out", so, "--tasks", "2", "--task", "1"],
            &[],
        ),
        &[
            "parts/N16-P1e-2-s9-00000.events.parquet",
            "not a part of a member",
        ],
    );
    std::fs::remove_file(&stray).unwrap();
    let done = ok(&run(
        &base,
        &["study", &s, "--out", so, "--tasks", "2", "--task", "1"],
        &[],
    ));
    assert!(done.contains("4 of 4 members"), "{done}");
    assert_eq!(normalised(&split), reference);
    let _ = std::fs::remove_dir_all(&base);
}

/// A packing file without its creation wall time.
fn without_seconds(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("seconds"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_deleted_packing_is_re_made_from_its_seed_and_checked_against_its_rows() {
    let (base, s) = setup("folder-remake", str::to_owned);
    let d = base.join("d");
    let o = d.to_str().unwrap();
    ok(&run(&base, &["study", &s, "--out", o, "--quiet"], &[]));
    let reference = normalised(&d);
    let file = d.join("packings/N16-P1e-2-s4-00002.jamkit");
    let text = without_seconds(&file);
    std::fs::remove_file(&file).unwrap();
    let again = ok(&run(&base, &["study", &s, "--out", o], &[]));
    assert!(
        again.contains("0 member(s) run, 4 skipped, 1 missing packing file(s) re-made"),
        "{again}"
    );
    assert_eq!(without_seconds(&file), text, "the same packing");
    assert_eq!(normalised(&d), reference, "the tables are untouched");

    // a stored row that the re-made packing does not reproduce: refused, nothing written
    let set = d.join("tables/packings.t00000of00001.parquet");
    let (mut rows, prov) = read_table::<PackingRow>(&set).unwrap();
    let r = rows.iter_mut().find(|r| r.index == 2).unwrap();
    r.phi = f64::from_bits(r.phi.to_bits() + 1);
    write_table(&set, &rows, &prov).unwrap();
    std::fs::remove_file(&file).unwrap();
    refused(
        &run(&base, &["study", &s, "--out", o], &[]),
        &[
            "packings/N16-P1e-2-s4-00002.jamkit",
            "differs from the stored rows",
            "phi",
        ],
    );
    assert!(!file.exists(), "a packing that differs is not written");
    let _ = std::fs::remove_dir_all(&base);
}
