//! `jamkit info` and `jamkit convert` run as a user would: the built binary on the reference
//! data, checked against tests/data/reference/reference.csv.

mod common;
use common::*;

use std::collections::HashMap;
use std::path::Path;

fn info_json(path: &Path) -> serde_json::Value {
    let out = jamkit(&["info", "--json", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "info failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        text.trim().lines().count(),
        1,
        "exactly one JSON object on one line"
    );
    serde_json::from_str(&text).expect("valid JSON")
}

/// reference.csv has no quoted fields, so a split on commas reads it.
fn reference_rows() -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(data_dir().join("reference.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn info_json_matches_the_reference_table() {
    let keys = [
        "n", "pressure", "phi", "z", "contacts", "rattlers", "sigma_xx", "sigma_yy", "sigma_xy",
        "energy", "enthalpy", "lxx", "lyx", "lyy", "alpha", "delta",
    ];
    let rows = reference_rows();
    assert_eq!(rows.len(), 21);
    for row in rows {
        let file = &row["file"];
        let v = info_json(&data_dir().join("packings").join(file));
        for k in keys {
            assert!(
                v.get(k).is_some_and(|x| x.is_number()),
                "{file}: key {k} missing or not a number"
            );
        }
        let f = |k: &str| v[k].as_f64().unwrap();
        let r = |k: &str| row[k].parse::<f64>().unwrap();
        assert_eq!(v["n"].as_u64().unwrap(), r("N") as u64);
        for (ours, theirs) in [
            ("energy", "U"),
            ("enthalpy", "H"),
            ("pressure", "P"),
            ("phi", "phi"),
            ("z", "Z"),
            ("l", "L"),
        ] {
            assert!(
                rel(f(ours), r(theirs)) < 1e-9,
                "{file}: {ours} {} vs {}",
                f(ours),
                row[theirs]
            );
        }
        for (ours, theirs) in [
            ("sigma_xx", "s_xx"),
            ("sigma_yy", "s_yy"),
            ("sigma_xy", "s_xy"),
            ("alpha", "alpha"),
            ("delta", "delta"),
        ] {
            assert!(
                (f(ours) - r(theirs)).abs() < 1e-9 * r("P0"),
                "{file}: {ours} {} vs {}",
                f(ours),
                row[theirs]
            );
        }
        assert_eq!(
            v["contacts"].as_u64().unwrap(),
            r("contacts") as u64,
            "{file}: contacts"
        );
        assert_eq!(
            v["rattlers"].as_u64().unwrap(),
            r("rattlers") as u64,
            "{file}: rattlers"
        );
        assert_eq!(v["format"], "reference");
        // the reference packings are force-balanced: the printed residual force is far below
        // the mean contact force, which is about P·A/(N_c·d) by the virial
        let fmean = f("mean_contact_force");
        let virial = 2.0 * r("P") * r("L").powi(2) / (f("contacts_all") * 2.4);
        assert!(
            fmean > 0.5 * virial && fmean < 2.0 * virial,
            "{file}: mean contact force {fmean}"
        );
        assert!(
            f("max_force_nonrattler") < 1e-8 * fmean,
            "{file}: residual force"
        );
    }
}

#[test]
fn convert_round_trip_keeps_the_physics() {
    let src = data_dir().join("packings/N64~P1e-3~0002.txt");
    let dir = fresh_dir("info-convert");
    let (jk, rf) = (dir.join("a.jamkit"), dir.join("a.ref.txt"));
    let out = jamkit(&[
        "convert",
        src.to_str().unwrap(),
        jk.to_str().unwrap(),
        "--to",
        "jamkit",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = jamkit(&[
        "convert",
        jk.to_str().unwrap(),
        rf.to_str().unwrap(),
        "--to",
        "reference",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (a, b, c) = (info_json(&src), info_json(&jk), info_json(&rf));
    assert_eq!(b["format"], "jamkit");
    for k in ["energy", "enthalpy", "pressure", "phi"] {
        let x = a[k].as_f64().unwrap();
        assert_eq!(
            x,
            b[k].as_f64().unwrap(),
            "{k}: the jamkit copy is bit-exact"
        );
        assert!(
            rel(c[k].as_f64().unwrap(), x) < 1e-12,
            "{k} after the reference round trip"
        );
    }
    assert_eq!(a["contacts"], c["contacts"]);
    // the reference header carries the pressure measured before writing
    assert_eq!(c["header_pressure"], a["pressure"]);
    std::fs::remove_file(jk).unwrap();
    std::fs::remove_file(rf).unwrap();
}

#[test]
fn multi_block_files_need_a_block() {
    let f = data_dir().join("shear/particlesN16~P1e-3~SR003~step007~0001.txt");
    let out = jamkit(&["info", f.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("choose one with --block"));
    let out = jamkit(&["info", "--json", "--block", "3", f.to_str().unwrap()]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["block"], 3);
}

#[test]
fn bad_input_fails_with_a_located_message() {
    let f = fresh_dir("info-bad").join("bad.txt");
    std::fs::write(
        &f,
        "jamkit-packing 1\nn = 2\np0 = 0.001\nlxx = 10\nlyx = 0\nlyy = 10\n0.1 0.1 1.0\n0.5 0.5\n",
    )
    .unwrap();
    let out = jamkit(&["info", f.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt:8: expected 3 numbers `sx sy radius`, found 2"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
    // an absurd box is refused with a message, not a crash of the neighbour search
    let mut dilute =
        String::from("jamkit-packing 1\nn = 64\np0 = 0\nlxx = 1e300\nlyx = 0\nlyy = 1e300\n");
    for k in 0..64 {
        dilute.push_str(&format!(
            "{} {} 1.0\n",
            k as f64 / 64.0,
            (k * 7 % 64) as f64 / 64.0
        ));
    }
    std::fs::write(&f, dilute).unwrap();
    let out = jamkit(&["info", f.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("packing fraction"));
    std::fs::remove_file(&f).unwrap();
    let out = jamkit(&["info", "/nonexistent/packing.txt"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read /nonexistent/packing.txt"));
}
