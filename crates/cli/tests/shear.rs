//! `jamkit shear` run as a user would: JSON and table outputs, fixed stepping, bad input.

mod common;
use common::*;

#[test]
fn search_json_and_tables() {
    let file = reference_packing("N16~P1e-3~0001.txt");
    let out_dir = fresh_dir("shear-search");
    let out = jamkit(&[
        "shear",
        file.to_str().unwrap(),
        "--changes",
        "3",
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1, "one JSON object");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let g0 = v["g0"].as_f64().unwrap();
    assert!((g0 - 0.108_801_122_135_311_65).abs() < 1e-5 * g0);
    let events = v["events"].as_array().unwrap();
    assert_eq!(events.len(), 3);
    let kinds: Vec<&str> = events.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["break", "make", "break"]);
    assert_eq!(events[0]["broken"], serde_json::json!([[4, 15]]));
    assert_eq!(events[1]["made"], serde_json::json!([[5, 7]]));
    for (k, e) in events.iter().enumerate() {
        assert_eq!(e["index"].as_u64().unwrap(), k as u64 + 1);
        for key in [
            "strain_before",
            "strain_after",
            "dalpha_before",
            "dalpha_after",
        ] {
            assert!(e[key].as_f64().unwrap() > 0.0, "{key}");
        }
        assert!(e["strain_after"].as_f64() > e["strain_before"].as_f64());
    }
    let post = events[0]["dalpha_after"].as_f64().unwrap();
    assert!((post - 5.956_249_968_003_607e-4).abs() < 1e-5 * post);
    // tables and packings, one row per step / event
    let steps = std::fs::read_to_string(out_dir.join("steps.csv")).unwrap();
    assert_eq!(
        steps.lines().count() - 1,
        v["relaxations"].as_u64().unwrap() as usize
    );
    let ev = std::fs::read_to_string(out_dir.join("events.csv")).unwrap();
    assert_eq!(ev.lines().count(), 4);
    for k in 1..=3 {
        let snap = out_dir.join(format!("change_{k:03}.jamkit"));
        let info = jamkit(&["info", "--json", snap.to_str().unwrap()]);
        assert!(info.status.success());
    }
    // the same run again resumes: it recomputes, checks the stored rows and leaves the
    // directory as it was
    let tables = |d: &std::path::Path| {
        ["steps.csv", "events.csv", "change_002.jamkit"]
            .map(|f| std::fs::read_to_string(d.join(f)).unwrap())
    };
    let before = tables(&out_dir);
    let again = jamkit(&[
        "shear",
        file.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(tables(&out_dir), before);
    // other parameters into the same directory: refused, nothing overwritten
    let other = jamkit(&[
        "shear",
        file.to_str().unwrap(),
        "--changes",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(other.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&other.stderr).contains("other parameters"));
    assert_eq!(tables(&out_dir), before);
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn fixed_steps_json() {
    let file = reference_packing("N16~P1e-1~0002.txt");
    let out = jamkit(&[
        "shear",
        file.to_str().unwrap(),
        "--to-strain",
        "1e-3",
        "--steps",
        "5",
        "--units",
        "gamma",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 6);
    let last = steps[5]["gamma"].as_f64().unwrap();
    assert!((last - 1e-3).abs() < 1e-15);
    assert!(steps[5]["sigma_xy"].as_f64() > steps[1]["sigma_xy"].as_f64());
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = fresh_dir("shear-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "N = 2, L = 3\n{\n1 , 2\n}\n").unwrap();
    for args in [
        vec!["shear", bad.to_str().unwrap()],
        vec!["shear", dir.join("missing.txt").to_str().unwrap()],
        vec![
            "shear",
            reference_packing("N16~P1e-3~0001.txt").to_str().unwrap(),
            "--units",
            "furlongs",
        ],
        vec![
            "shear",
            reference_packing("N16~P1e-3~0001.txt").to_str().unwrap(),
            "--later-factor",
            "0.5",
        ],
    ] {
        let out = jamkit(&args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("error:"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--predict`: each change comes with the linear-response prediction made at the start of
/// its search; on this reference packing (N = 64, P = 1e-3) every one of the first four
/// names the simulated pair, within `tol` of the strain increment the search needed. Under a
/// free box the prediction follows the box's linear response (at fixed τ the fixed-area
/// response named none of the four pairs and was off by up to 100 %).
fn predictions_next_to_simulated_changes(boundary: &str, tol: f64) {
    let file = reference_packing("N64~P1e-3~0001.txt");
    let out = jamkit(&[
        "shear",
        file.to_str().unwrap(),
        "--changes",
        "4",
        "--predict",
        "--json",
        "--boundary",
        boundary,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let events = v["events"].as_array().unwrap();
    assert_eq!(events.len(), 4);
    for e in events {
        let p = &e["predicted"];
        let pair = &p["pair"];
        let simulated: Vec<&serde_json::Value> = e["made"]
            .as_array()
            .unwrap()
            .iter()
            .chain(e["broken"].as_array().unwrap())
            .collect();
        assert!(
            simulated.contains(&pair),
            "{boundary} change {}: predicted {pair}, simulated {simulated:?}",
            e["index"]
        );
        let (g, from, pred) = (
            e["strain_after"].as_f64().unwrap(),
            p["from_gamma"].as_f64().unwrap(),
            p["strain"].as_f64().unwrap(),
        );
        let rel = (pred - g) / (g - from);
        assert!(
            rel.abs() < tol,
            "{boundary} change {}: predicted increment off by {rel}",
            e["index"]
        );
        assert_eq!(
            p["kind"],
            if e["kind"] == "break" {
                "break"
            } else {
                "make"
            }
        );
    }
}

#[test]
fn predictions_next_to_simulated_changes_at_fixed_area() {
    // measured: within 0.66 %
    predictions_next_to_simulated_changes("fixed-area", 0.01);
}

#[test]
fn predictions_follow_the_free_box() {
    // measured: within 0.78 % at fixed pressure, 1.1 % at fixed τ and 2.6 % with both free
    predictions_next_to_simulated_changes("fixed-pressure", 0.015);
    predictions_next_to_simulated_changes("fixed-shear-stress", 0.03);
    predictions_next_to_simulated_changes("fixed-pressure-and-shear-stress", 0.05);
}

/// `--search event` writes the same tables (same header, same changes: class, pairs and
/// overlapping brackets) as the stepping search, in fewer relaxations, and records the mode in
/// the run's manifest.
#[test]
fn event_search_writes_the_same_events() {
    let file = reference_packing("N16~P1e-3~0003.txt");
    let run = |search: &str| {
        let dir = fresh_dir(&format!("shear-search-{search}"));
        let out = jamkit(&[
            "shear",
            file.to_str().unwrap(),
            "--changes",
            "4",
            "--search",
            search,
            "--json",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
        let manifest = std::fs::read_to_string(dir.join("shear-run.json")).unwrap();
        (v, events, manifest)
    };
    let (vs, es, ms) = run("step");
    let (ve, ee, me) = run("event");
    assert!(ms.contains("\"search\":\"step\"") || ms.contains("\"search\": \"step\""));
    assert!(me.contains("\"search\":\"event\"") || me.contains("\"search\": \"event\""));
    assert_eq!(es.lines().next(), ee.lines().next(), "events.csv header");
    assert_eq!(es.lines().count(), ee.lines().count());
    let (a, b) = (
        vs["events"].as_array().unwrap(),
        ve["events"].as_array().unwrap(),
    );
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(b) {
        for key in ["kind", "made", "broken"] {
            assert_eq!(x[key], y[key], "{key}");
        }
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
        let lo = f(x, "dalpha_before").max(f(y, "dalpha_before"));
        let hi = f(x, "dalpha_after").min(f(y, "dalpha_after"));
        assert!(lo <= hi * (1.0 + 1e-6), "brackets {x} / {y}");
    }
    let relax = |v: &serde_json::Value| v["relaxations"].as_u64().unwrap();
    assert!(
        relax(&ve) * 3 < relax(&vs),
        "{} vs {}",
        relax(&ve),
        relax(&vs)
    );
}

/// The free-box relaxer's robust-path count is reported: 0 at fixed area; under a free
/// aspect (a packing where the nested Newton fails now and then) positive, at most the
/// relaxations, on the stop line and in each change file as the count up to that change.
#[test]
fn robust_relaxations_are_reported() {
    let file = reference_packing("N16~P1e-1~0001.txt");
    let f = file.to_str().unwrap();
    let json = |boundary: &str| -> serde_json::Value {
        let text = jamkit_ok(&[
            "shear",
            f,
            "--changes",
            "5",
            "--boundary",
            boundary,
            "--json",
        ]);
        serde_json::from_str(&text).unwrap()
    };
    let fixed = json("fixed-area");
    assert_eq!(fixed["robust_relaxations"].as_u64(), Some(0));
    let free = json("fixed-shear-stress");
    let robust = free["robust_relaxations"].as_u64().unwrap();
    let all = free["relaxations"].as_u64().unwrap();
    assert!(robust > 0 && robust <= all, "{robust} of {all}");
    let dir = fresh_dir("shear-robust");
    let d = dir.to_str().unwrap();
    let text = jamkit_ok(&[
        "shear",
        f,
        "--changes",
        "5",
        "--boundary",
        "fixed-shear-stress",
        "--out",
        d,
    ]);
    assert!(
        text.contains(&format!("({robust} on the free box's robust path)")),
        "{text}"
    );
    let counts: Vec<u64> = (1..=free["events"].as_array().unwrap().len())
        .map(|k| {
            let change =
                std::fs::read_to_string(dir.join(format!("change_{k:03}.jamkit"))).unwrap();
            let line = change
                .lines()
                .find_map(|l| l.strip_prefix("robust_relaxations = "))
                .expect("the count in the change file");
            line.parse().unwrap()
        })
        .collect();
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    assert!(counts.last().is_some_and(|&c| c <= robust), "{counts:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
