//! `jamkit study` and `jamkit report` as a user runs them: array tasks, resume, report.

mod common;
use common::*;

const STUDY: &str = "name = \"tiny\"\nseed = 3\nn = [16]\npressure = [1e-2, 1e-3]\ncount = 2\nchanges = 2\nresponse = false\n";

#[test]
fn array_tasks_then_report() {
    let dir = fresh_dir("study-tasks");
    let spec = dir.join("tiny.toml");
    std::fs::write(&spec, STUDY).unwrap();
    let out = dir.join("out");
    let (s, o) = (spec.to_str().unwrap(), out.to_str().unwrap());
    let first = jamkit(&["study", s, "--out", o, "--tasks", "2", "--task", "0"]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let msg = String::from_utf8_lossy(&first.stderr);
    assert!(msg.contains("2 of 4 members"), "{msg}");
    assert!(
        !out.join("report.md").exists(),
        "no report before every task is done"
    );
    let second = jamkit(&["study", s, "--out", o, "--tasks", "2", "--task", "1"]);
    assert!(second.status.success());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("# tiny"));
    assert!(
        report.contains("| 16 | 1e-2 |") && report.contains("| 16 | 1e-3 |"),
        "{report}"
    );
    // every member's record is there, with two changes each (or a recorded stop)
    let members: Vec<_> = std::fs::read_dir(out.join("members")).unwrap().collect();
    assert_eq!(members.len(), 4);
    let rec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("members/N16-P1e-2-s3-00001.json")).unwrap(),
    )
    .unwrap();
    let events = rec["shear"]["events"].as_array().unwrap();
    assert!(events.len() == 2 || rec["shear"]["stop"] != "completed");
    assert!(events[0]["gamma_after"].as_f64().unwrap() > 0.0);
    // a rerun does nothing; `report` rewrites the report from the records alone
    let again = jamkit(&["study", s, "--out", o]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("0 member(s) run, 4 skipped"));
    std::fs::remove_file(out.join("report.md")).unwrap();
    let rep = jamkit(&["report", o]);
    assert!(rep.status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).unwrap(),
        report
    );
    // a different study in the same directory is refused
    std::fs::write(&spec, STUDY.replace("count = 2", "count = 3")).unwrap();
    let clash = jamkit(&["study", s, "--out", o]);
    assert_eq!(clash.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&clash.stderr).contains("different study"));
}

#[test]
fn bad_study_files_name_the_problem() {
    let dir = fresh_dir("study-bad");
    for (text, needle) in [
        (
            "name = \"x\"\nn = [15]\npressure = [1e-3]\ncount = 1\n",
            "`n` = 15",
        ),
        (
            "name = \"x\"\nn = [16]\npressure = [-1e-3]\ncount = 1\n",
            "`pressure` = -0.001",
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
    ] {
        let spec = dir.join("s.toml");
        std::fs::write(&spec, text).unwrap();
        let out = jamkit(&[
            "study",
            spec.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{text}");
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(
            msg.contains(needle) && msg.contains("s.toml"),
            "{text}: {msg}"
        );
    }
}
