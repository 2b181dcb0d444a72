//! `--potential hertzian` from the command line: create records it, and shear and response
//! take it from the packing's header (an explicit `--potential harmonic` overrides it).

mod common;
use common::*;

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text.lines().next().unwrap()).unwrap()
}

#[test]
fn a_hertzian_packing_is_created_sheared_and_probed_as_hertzian() {
    let dir = fresh_dir("potential-hertzian");
    let out = dir.join("ens");
    let o = out.to_str().unwrap();
    jamkit_ok(&[
        "create",
        "--n",
        "16",
        "--pressure",
        "1e-2",
        "--potential",
        "hertzian",
        "--quiet",
        "--out",
        o,
    ]);
    let file = out.join("N16-P1e-2-s1-hertzian-00000.jamkit");
    let text = std::fs::read_to_string(&file).expect("the Hertzian file name");
    assert!(text.lines().any(|l| l == "potential = hertzian"), "{text}");
    let f = file.to_str().unwrap();
    // info evaluates with the recorded potential: the pressure is P0
    let info = json(&jamkit_ok(&["info", f, "--json"]));
    let p = info["pressure"].as_f64().unwrap();
    assert!((p - 1e-2).abs() < 1e-9, "P = {p}");
    // shear and response default to the header's potential and agree on the modulus
    let shear = json(&jamkit_ok(&["shear", f, "--changes", "1", "--json"]));
    let g0 = shear["g0"].as_f64().unwrap();
    let resp = json(&jamkit_ok(&["response", f, "--json"]));
    let g = resp["g"].as_f64().unwrap();
    assert!(
        ((g - g0) / g0).abs() < 1e-4,
        "G (response) = {g}, G0 (shear) = {g0}"
    );
    // forced harmonic: another modulus (the packing is not a harmonic minimum)
    let harm = jamkit(&["response", f, "--json", "--potential", "harmonic"]);
    if harm.status.success() {
        let gh = json(&String::from_utf8(harm.stdout).unwrap())["g"]
            .as_f64()
            .unwrap();
        assert!(((gh - g0) / g0).abs() > 1e-2, "harmonic G = {gh}");
    }
    // the change file of a shear --out run records the potential too
    let sd = dir.join("shear");
    jamkit_ok(&[
        "shear",
        f,
        "--changes",
        "1",
        "--out",
        sd.to_str().unwrap(),
        "--json",
    ]);
    let change = std::fs::read_to_string(sd.join("change_001.jamkit")).unwrap();
    assert!(change.lines().any(|l| l == "potential = hertzian"));
    // harmonic files keep their names and carry no potential line
    jamkit_ok(&[
        "create",
        "--n",
        "16",
        "--pressure",
        "1e-2",
        "--quiet",
        "--out",
        o,
    ]);
    let h = std::fs::read_to_string(out.join("N16-P1e-2-s1-00000.jamkit")).unwrap();
    assert!(!h.contains("potential"));
    let _ = std::fs::remove_dir_all(&dir);
}
