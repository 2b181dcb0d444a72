//! `jamkit response` run as a user would: text, JSON Lines, CSV tables, bad input.

mod common;
use common::*;

#[test]
fn json_lines_per_packing() {
    let a = reference_packing("N16~P1e-3~0001.txt")
        .to_str()
        .unwrap()
        .to_string();
    let b = reference_packing("N64~P1e-3~0002.txt")
        .to_str()
        .unwrap()
        .to_string();
    let out = jamkit(&["response", "--json", &a, &b]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 2);
    let r = &rows[0];
    assert!((r["g"].as_f64().unwrap() - 0.1088011).abs() < 1e-7);
    assert!(r["bulk_modulus"].as_f64().unwrap() > 0.0);
    assert_eq!(r["stable"], true);
    assert_eq!(r["first_break"]["pair"], serde_json::json!([4, 15]));
    assert!(
        (r["first_break"]["strain"].as_f64().unwrap() / 5.946913689426037e-4 - 1.0).abs() < 0.01
    );
    assert!(r["first_make"]["strain"].as_f64().unwrap() > 0.0);
    assert_eq!(rows[1]["first_break"]["pair"], serde_json::json!([4, 61]));
}

#[test]
fn text_csv_and_pair_table() {
    let dir = fresh_dir("response-tables");
    let pairs = dir.join("pairs.csv");
    let a = reference_packing("N16~P1e-3~0001.txt")
        .to_str()
        .unwrap()
        .to_string();
    let out = jamkit(&["response", "--csv", "--pairs", pairs.to_str().unwrap(), &a]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0].starts_with("file,block,n,"));
    let table = std::fs::read_to_string(&pairs).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    let contacts = rows
        .iter()
        .filter(|l| l.split(',').nth(4) == Some("true"))
        .count();
    assert_eq!(contacts, 33, "every contact of the packing is listed");
    assert!(rows.len() > contacts, "gaps are listed too");
    let out = jamkit(&["response", "--modes", "--refine", &a]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("2 zero modes of the particle Hessian"),
        "{text}"
    );
    assert!(text.contains("refined: pair 4-15"), "{text}");
}

#[test]
fn bad_input_is_reported_not_panicked() {
    let dir = fresh_dir("response-bad");
    let junk = dir.join("junk.txt");
    std::fs::write(&junk, "this is not a packing\n").unwrap();
    let good = reference_packing("N16~P1e-3~0001.txt")
        .to_str()
        .unwrap()
        .to_string();
    let out = jamkit(&[
        "response",
        "--json",
        junk.to_str().unwrap(),
        &good,
        "/nonexistent/x.txt",
    ]);
    assert!(!out.status.success());
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("junk.txt") && err.contains("nonexistent"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // the good file is still processed
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 1);
    let out = jamkit(&["response", "--gap-cutoff", "-1", &good]);
    assert!(!out.status.success());
}
