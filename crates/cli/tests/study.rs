//! `jamkit study` and `jamkit report` as a user runs them: one process, array tasks, kill -9
//! and resume all give the same tables row for row (wall times aside); bad study files,
//! unfinished studies and half-set Slurm variables are refused with a message that names the
//! problem.

mod common;
use common::*;
use jamkit_io::tables::read_study_tables;
use std::os::unix::process::ExitStatusExt;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const STUDY: &str = "name = \"tiny\"\nseed = 3\nn = [16]\npressure = [1e-2, 1e-3]\ncount = 3\nchanges = 2\nresponse = true\nto_strain = 0.001\nsteps = 3\n";

/// The binary with `args`, outside any Slurm array job unless `env` sets its variables.
fn jamkit_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_jamkit"));
    c.args(args);
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
    ] {
        c.env_remove(v);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run jamkit")
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

#[test]
fn one_process_array_tasks_and_kills_give_the_same_tables() {
    let dir = fresh_dir("study-equal");
    let spec = dir.join("tiny.toml");
    std::fs::write(&spec, STUDY).unwrap();
    let s = spec.to_str().unwrap();

    // one process, one thread
    let single = dir.join("single");
    let o = single.to_str().unwrap();
    ok(&jamkit(&[
        "study",
        s,
        "--out",
        o,
        "--threads",
        "1",
        "--quiet",
    ]));
    let reference = normalised(&single);
    let t = read_study_tables(&single).unwrap();
    assert_eq!(t.packings.len(), 6);
    assert_eq!(t.response.iter().filter(|r| r.state == 0).count(), 6);
    assert!(!t.contacts.is_empty() && !t.events.is_empty());
    assert!(
        t.stress
            .iter()
            .any(|r| r.series == jamkit_core::Series::Steps)
            && t.stress
                .iter()
                .any(|r| r.series == jamkit_core::Series::Fit)
    );
    // one `steps` row per step plus the start, per member
    assert_eq!(
        t.stress
            .iter()
            .filter(|r| r.series == jamkit_core::Series::Steps)
            .count(),
        6 * 4
    );
    // each event's response row after it
    for e in &t.events {
        assert!(t
            .response
            .iter()
            .any(|r| r.index == e.index && r.p0 == e.p0 && r.state == e.event));
    }
    assert!(t.sets[0]
        .1
        .get("jamkit.study")
        .is_some_and(|v| v.contains("tiny")));
    let report = std::fs::read_to_string(single.join("report.md")).unwrap();
    assert!(
        report.contains("# tiny") && report.contains("| 16 | 1e-2 |"),
        "{report}"
    );
    let again = ok(&jamkit(&["study", s, "--out", o]));
    assert!(again.contains("0 member(s) run, 6 skipped"), "{again}");

    // three array tasks, two threads each; the report waits for the last one, and `report`
    // names the members still missing
    let split = dir.join("split");
    let o = split.to_str().unwrap();
    let first = ok(&jamkit(&[
        "study",
        s,
        "--out",
        o,
        "--tasks",
        "3",
        "--task",
        "0",
        "--threads",
        "2",
    ]));
    assert!(first.contains("2 of 6 members"), "{first}");
    assert!(!split.join("report.md").exists());
    let unfinished = jamkit(&["report", o]);
    assert_eq!(unfinished.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&unfinished.stderr);
    assert!(
        msg.contains("unfinished")
            && msg.contains("4 not run yet")
            && msg.contains("N16-P1e-2-s3-00001"),
        "{msg}"
    );
    ok(&jamkit(&[
        "study", s, "--out", o, "--tasks", "3", "--task", "2",
    ]));
    // Slurm's variables choose the task; the count comes from SLURM_ARRAY_TASK_COUNT
    ok(&jamkit_env(
        &["study", s, "--out", o, "--quiet"],
        &[
            ("SLURM_ARRAY_TASK_ID", "11"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    ));
    assert_eq!(normalised(&split), reference);
    std::fs::remove_file(split.join("report.md")).unwrap();
    let rep = jamkit(&["report", o]);
    ok(&rep);
    assert_eq!(
        std::fs::read_to_string(split.join("report.md")).unwrap(),
        report
    );

    // stopped as by kill -9 (test-only switch, `jamkit_io::stop`): after the first member
    // is stored, after the next two, and after the set is written but before its parts are
    // removed; then resumed
    let killed = dir.join("killed");
    let o = killed.to_str().unwrap();
    let mut last_pid = 0;
    for stop in ["member:1", "member:2", "set:1"] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_jamkit"))
            .args(["study", s, "--out", o, "--threads", "2", "--quiet"])
            .current_dir(&dir)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env(jamkit_io::stop::ABORT_VAR, stop)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        last_pid = child.id();
        let status = child.wait().unwrap();
        assert_eq!(status.signal(), Some(6), "{stop}: aborted there");
    }
    assert!(
        !killed.join("report.md").exists() && killed.join("parts").read_dir().unwrap().count() > 0,
        "stopped before the parts were removed"
    );
    // temporaries of the killed writer (as if it died between write and rename): removed on
    // resume, in every directory of the study
    let _ = std::fs::create_dir_all(killed.join("parts"));
    let _ = std::fs::create_dir_all(killed.join("tables"));
    let host = jamkit_io::host_tag();
    let planted = [
        killed.join(format!(".study.toml.jamkit-tmp-{host}-{last_pid}-0")),
        killed.join(format!(
            "parts/.x.packings.parquet.jamkit-tmp-{host}-{last_pid}-1"
        )),
        killed.join(format!(
            "tables/.packings.t00000of00001.parquet.jamkit-tmp-{host}-{last_pid}-2"
        )),
        killed.join(format!(
            "packings/.N16-x.jamkit.jamkit-tmp-{host}-{last_pid}-3"
        )),
    ];
    for t in &planted {
        if t.parent().unwrap().exists() {
            std::fs::write(t, "partial").unwrap();
        }
    }
    ok(&jamkit(&[
        "study",
        s,
        "--out",
        o,
        "--threads",
        "1",
        "--quiet",
    ]));
    assert_eq!(normalised(&killed), reference);
    assert_eq!(
        std::fs::read_to_string(killed.join("report.md")).unwrap(),
        report
    );
    let parts = std::fs::read_dir(killed.join("parts"))
        .unwrap()
        .filter(|e| {
            !e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .count();
    assert_eq!(parts, 0, "parts are removed once assembled");
    let mut temps = Vec::new();
    for sub in ["", "parts", "tables", "packings"] {
        if let Ok(d) = std::fs::read_dir(killed.join(sub)) {
            temps.extend(
                d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(".jamkit-tmp-")),
            );
        }
    }
    assert_eq!(temps, Vec::<String>::new(), "no temporary file is left");

    // a different study in the same directory is refused
    std::fs::write(&spec, STUDY.replace("count = 3", "count = 4")).unwrap();
    let clash = jamkit(&["study", s, "--out", single.to_str().unwrap()]);
    assert_eq!(clash.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&clash.stderr).contains("different study"));
}

#[test]
fn slurm_task_without_count_says_what_is_missing() {
    let dir = fresh_dir("study-slurm-env");
    let out = jamkit_env(
        &["study", "--out", dir.join("o").to_str().unwrap()],
        &[("SLURM_ARRAY_TASK_ID", "1")],
    );
    assert_eq!(out.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("SLURM_ARRAY_TASK_COUNT") && msg.contains("--tasks"),
        "{msg}"
    );
    let out = jamkit_env(
        &[
            "study",
            "--out",
            dir.join("o").to_str().unwrap(),
            "--tasks",
            "2",
            "--task",
            "2",
        ],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("task 2 must be below"));
}

#[test]
fn bad_study_files_name_the_problem() {
    let dir = fresh_dir("study-bad");
    for (text, needle) in [
        (
            "name = \"x\"\nn = [15]\npressure = [1e-3]\ncount = 1\n",
            "`n`: 15",
        ),
        (
            "name = \"x\"\nn = [16]\npressure = [-1e-3]\ncount = 1\n",
            "`pressure`: -0.001",
        ),
        (
            "name = \"x\"\nn = [16]\npresure = [1e-3]\ncount = 1\n",
            "unknown field `presure`",
        ),
        (
            "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 0\n",
            "`count`",
        ),
        ("name = \"x\"\nn = 16\n", "line 2"),
        (
            "name = \"x\"\nn = [16, 16]\npressure = [1e-3]\ncount = 1\n",
            "lists 16 twice",
        ),
        (
            "name = \"x\"\nn = [1000000000]\npressure = [1e-3]\ncount = 1\n",
            "largest N",
        ),
        (
            "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1000000000000\n",
            "`count`: 1000000000000 exceeds",
        ),
        (
            "name = \"x\"\nn = []\npressure = [1e-3]\ncount = 1\n",
            "`n`: must list",
        ),
    ] {
        let spec = dir.join("s.toml");
        std::fs::write(&spec, text).unwrap();
        let t0 = Instant::now();
        let out = jamkit(&[
            "study",
            spec.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{text}");
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{text}: refused up front"
        );
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(
            msg.contains(needle) && msg.contains("s.toml"),
            "{text}: {msg}"
        );
    }
    // a directory holding results but no study definition is not reused
    let odd = dir.join("odd");
    std::fs::create_dir_all(odd.join("tables")).unwrap();
    let out = jamkit(&["study", "--out", odd.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no study.toml"));
}
