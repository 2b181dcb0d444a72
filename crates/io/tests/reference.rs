//! Acceptance tests against the reference code's own output (tests/data/reference, see its
//! README for provenance): every created packing is imported and its energy, enthalpy,
//! pressure, packing fraction, contacts, rattlers and Z are recomputed with jamkit-core and
//! compared with `reference.csv`; the shear runs' multi-block files are read block by block
//! and compared with their `data…` step tables.

use jamkit_core::{
    contacts, evaluate, rattler_analysis, Harmonic, NeighborList, Observables, Packing,
    RattlerAnalysis,
};
use jamkit_io::{
    format_jamkit, parse_jamkit, read_packing_file, read_reference, read_reference_all,
    write_jamkit, write_reference, Format, JamkitPacking, Metadata, PackingFile, ReferencePacking,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

fn measure(p: &Packing) -> (Observables, RattlerAnalysis) {
    let mut nl = NeighborList::new(0.3);
    nl.build(p).expect("neighbour list");
    let e = evaluate(p, &nl, &Harmonic::default());
    (
        Observables::from_evaluation(p, &e),
        rattler_analysis(p.n(), &contacts(p, &nl)),
    )
}

fn rows() -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_path(data_dir().join("reference.csv")).expect("reference.csv");
    r.deserialize().map(|row| row.expect("csv row")).collect()
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("column {key}: {}", row[key]))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn every_reference_packing_matches_the_csv() {
    let rows = rows();
    assert_eq!(rows.len(), 21, "one row per packing file");
    let mut worst = [0.0f64; 4];
    for row in &rows {
        let file = &row["file"];
        let r = read_reference(data_dir().join("packings").join(file)).unwrap();
        let p = &r.packing;
        let (obs, ra) = measure(p);
        assert_eq!(p.n(), num(row, "N") as usize, "{file}: N");
        let checks = [
            ("U", obs.energy),
            ("H", obs.enthalpy),
            ("P", obs.pressure),
            ("phi", obs.phi),
        ];
        for (k, (key, ours)) in checks.into_iter().enumerate() {
            let e = rel(ours, num(row, key));
            worst[k] = worst[k].max(e);
            assert!(
                e < 1e-9,
                "{file}: {key} = {ours:e}, reference {} (rel. {e:.1e})",
                row[key]
            );
        }
        assert_eq!(
            ra.contacts,
            num(row, "contacts") as usize,
            "{file}: contacts between non-rattlers"
        );
        assert_eq!(
            ra.n_rattlers,
            num(row, "rattlers") as usize,
            "{file}: rattlers"
        );
        // Z exactly: the reference's Z times N' is the integer 2·N_c, and our value agrees
        // with its 20-digit decimal to the last f64 bit or so
        let z = num(row, "Z");
        assert_eq!(
            (z * ra.n_nonrattlers() as f64).round() as usize,
            2 * ra.contacts,
            "{file}: Z"
        );
        assert!(
            rel(ra.z(), z) < 4.0 * f64::EPSILON,
            "{file}: Z {} vs {z}",
            ra.z()
        );
        // the header's P is the reference's measured pressure, the CSV's P the same number
        assert!(rel(r.pressure, num(row, "P")) < 1e-15, "{file}: header P");
        // stresses, in absolute terms relative to P0 (σxy is ~1e-16·P0)
        let p0 = num(row, "P0");
        for (key, ours) in [
            ("s_xx", obs.stress[0]),
            ("s_yy", obs.stress[2]),
            ("s_xy", obs.stress[1]),
        ] {
            assert!(
                (ours - num(row, key)).abs() < 1e-9 * p0,
                "{file}: {key} = {ours:e}, reference {}",
                row[key]
            );
        }
        // the box parameters
        assert!(rel(p.cell.l(), num(row, "L")) < 1e-15, "{file}: L");
        assert!(
            (p.cell.alpha() - num(row, "alpha")).abs() < 1e-15,
            "{file}: alpha"
        );
        assert!(
            (p.cell.delta() - num(row, "delta")).abs() < 1e-15,
            "{file}: delta"
        );
    }
    eprintln!(
        "worst relative deviations: U {:.1e}, H {:.1e}, P {:.1e}, phi {:.1e}",
        worst[0], worst[1], worst[2], worst[3]
    );
}

/// Data lines of a shear run's `data…` table: columns Δα, σxy, #contacts, #changes, N+, N−, P, Z.
fn shear_table(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("gamma_alpha") && !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|t| t.parse().unwrap()).collect())
        .collect()
}

#[test]
fn shear_runs_read_block_by_block() {
    let dir = data_dir().join("shear");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("particles"))
        .collect();
    names.sort();
    assert_eq!(names.len(), 21);
    let (mut blocks_total, mut worst_p) = (0usize, 0.0f64);
    for name in &names {
        let blocks = read_reference_all(dir.join(name)).unwrap();
        let table = shear_table(&dir.join(name.replacen("particles", "data", 1)));
        assert_eq!(
            blocks.len(),
            table.len(),
            "{name}: one block per strain step"
        );
        for (k, (b, row)) in blocks.iter().zip(&table).enumerate() {
            let (obs, ra) = measure(&b.packing);
            let e = rel(obs.pressure, row[6]);
            worst_p = worst_p.max(e);
            assert!(
                e < 1e-9,
                "{name} step {k}: P {} vs {}",
                obs.pressure,
                row[6]
            );
            assert!(
                (obs.stress[1] - row[1]).abs() < 1e-9 * b.packing.p0,
                "{name} step {k}: s_xy"
            );
            assert_eq!(ra.contacts, row[2] as usize, "{name} step {k}: contacts");
            assert!(rel(b.pressure, row[6]) < 1e-15, "{name} step {k}: header P");
        }
        blocks_total += blocks.len();
    }
    eprintln!("{blocks_total} shear blocks; worst relative pressure deviation {worst_p:.1e}");
}

fn scratch(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("jamkit-io-{}-{name}", std::process::id()))
}

#[test]
fn reference_files_round_trip_through_both_writers() {
    for name in [
        "N16~P1e-3~0001.txt",
        "N128~P1e-4~0001.txt",
        "N16~P1e-1~0002.txt",
    ] {
        let original = read_reference(data_dir().join("packings").join(name)).unwrap();
        // reference → reference: the box is bit-exact, positions to round-off of x ↔ s
        let out = scratch(&format!("ref-{name}"));
        write_reference(&out, &original).unwrap();
        let again = read_reference(&out).unwrap();
        let (a, b) = (&original.packing, &again.packing);
        assert_eq!(a.cell, b.cell, "{name}: box");
        assert_eq!(a.radii, b.radii, "{name}: radii");
        assert_eq!(a.p0.to_bits(), b.p0.to_bits(), "{name}: P0");
        assert_eq!(
            original.pressure.to_bits(),
            again.pressure.to_bits(),
            "{name}: P"
        );
        let l = a.cell.l();
        for i in 0..a.n() {
            let (x, y) = (a.pos(i), b.pos(i));
            // positions may come back as another periodic image: compare the nearest image
            let d = a
                .cell
                .min_image([a.frac[i][0] - b.frac[i][0], a.frac[i][1] - b.frac[i][1]]);
            assert!(
                d[0].hypot(d[1]) < 4.0 * f64::EPSILON * l,
                "{name}: particle {i}: {x:?} vs {y:?}"
            );
        }
        let (oa, ob) = (measure(a).0, measure(b).0);
        assert!(rel(ob.pressure, oa.pressure) < 1e-12 && rel(ob.energy, oa.energy) < 1e-12);
        // the file text is stable: writing what was read gives the same bytes
        let text = std::fs::read_to_string(&out).unwrap();
        write_reference(&out, &again).unwrap();
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            text,
            "{name}: second write differs"
        );
        std::fs::remove_file(&out).unwrap();

        // reference → jamkit: bit-exact
        let j = JamkitPacking {
            packing: original.packing.clone(),
            meta: Metadata {
                seed: Some(1),
                ..Default::default()
            },
        };
        let out = scratch(&format!("jk-{name}"));
        write_jamkit(&out, &j).unwrap();
        let PackingFile::Jamkit(back) = read_packing_file(&out).unwrap() else {
            panic!("format detection")
        };
        assert_eq!(back, j);
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn jamkit_format_is_bit_exact_for_arbitrary_doubles() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(2026);
    let n = 500;
    // finite doubles from random bit patterns cover every exponent and subnormals
    let mut finite = || loop {
        let v = f64::from_bits(rng.random::<u64>());
        if v.is_finite() {
            return v;
        }
    };
    let frac: Vec<[f64; 2]> = (0..n).map(|_| [finite(), finite()]).collect();
    let radii: Vec<f64> = (0..n)
        .map(|k| {
            if k % 3 == 0 {
                1.4
            } else {
                1.0 + (k as f64) * 1e-17
            }
        })
        .collect();
    let cell = jamkit_core::Cell::new(13.0 / 7.0, -0.1, 1e3 / 3.0).unwrap();
    let p = Packing::new(cell, frac, radii, 1.0 / 3.0 * 1e-7).unwrap();
    let j = JamkitPacking {
        packing: p,
        meta: Metadata {
            created_by: Some("test".into()),
            ..Default::default()
        },
    };
    let back = parse_jamkit(&format_jamkit(&j).unwrap(), "mem").unwrap();
    for (a, b) in j.packing.frac.iter().zip(&back.packing.frac) {
        assert_eq!(
            [a[0].to_bits(), a[1].to_bits()],
            [b[0].to_bits(), b[1].to_bits()]
        );
    }
    assert_eq!(back, j);
    // negative zero survives too
    let mut z = j.clone();
    z.packing.frac[0] = [-0.0, 0.0];
    let back = parse_jamkit(&format_jamkit(&z).unwrap(), "mem").unwrap();
    assert_eq!(back.packing.frac[0][0].to_bits(), (-0.0f64).to_bits());
}

#[test]
fn detection_and_missing_files() {
    let f = data_dir().join("packings/N16~P1e-3~0001.txt");
    let file = read_packing_file(&f).unwrap();
    assert_eq!(file.format(), Format::Reference);
    assert_eq!(file.len(), 1);
    let err = read_packing_file(data_dir().join("no-such-file.txt"))
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("cannot read ") && err.contains("no-such-file.txt"),
        "{err}"
    );
    let block = ReferencePacking::new(read_reference(&f).unwrap().packing, 1e-3);
    assert_eq!(block.line, 0);
}

/// [`jamkit_io::wrap_far`] (what the tools apply to every packing they read) brings only
/// coordinates more than a box length outside the box back into it: every reference packing
/// and every block of the shear runs is used bit for bit as read (all their fractional
/// coordinates lie in [0, 1)), while a particle 1e5 boxes away becomes the same periodic
/// image inside the box, in either format.
#[test]
fn only_far_coordinates_are_wrapped_and_reference_packings_stay_bit_identical() {
    let mut files: Vec<PathBuf> = ["packings", "shear"]
        .iter()
        .flat_map(|d| std::fs::read_dir(data_dir().join(d)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            name.starts_with('N') || name.starts_with("particles")
        })
        .collect();
    files.sort();
    let mut coordinates = 0;
    for f in &files {
        for b in read_reference_all(f).unwrap() {
            let mut wrapped = b.packing.frac.clone();
            jamkit_io::wrap_far(&mut wrapped);
            assert_eq!(wrapped, b.packing.frac, "{}", f.display());
            for s in b.packing.frac.iter().flatten() {
                assert!((0.0..1.0).contains(s), "{}: {s}", f.display());
                coordinates += 1;
            }
        }
    }
    assert!(
        files.len() == 42 && coordinates > 10_000,
        "{} files, {coordinates}",
        files.len()
    );

    let original = read_reference(data_dir().join("packings/N16~P1e-3~0001.txt")).unwrap();
    let mut far = original.packing.clone();
    far.frac[3][0] += 1e5;
    far.frac[3][1] -= 1e5;
    far.frac[5][0] -= 3.0;
    far.frac[7][1] += 1.0; // within a box length of the box: kept
    let j = JamkitPacking {
        packing: far.clone(),
        meta: Metadata::default(),
    };
    let mut back = parse_jamkit(&format_jamkit(&j).unwrap(), "far")
        .unwrap()
        .packing;
    // the reader itself is lossless
    assert_eq!(back, far);
    let out = scratch("far.txt");
    write_reference(&out, &ReferencePacking::new(far.clone(), original.pressure)).unwrap();
    let mut back_ref = read_reference(&out).unwrap().packing;
    std::fs::remove_file(&out).unwrap();
    jamkit_io::wrap_far(&mut back.frac);
    jamkit_io::wrap_far(&mut back_ref.frac);
    let (o, _) = measure(&original.packing);
    for (what, p) in [("jamkit", &back), ("reference", &back_ref)] {
        for i in [3, 5] {
            assert!(
                p.frac[i].iter().all(|s| (0.0..1.0).contains(s)),
                "{what}: particle {i} not wrapped: {:?}",
                p.frac[i]
            );
            let a = &original.packing.frac[i];
            let d = p.cell.min_image([p.frac[i][0] - a[0], p.frac[i][1] - a[1]]);
            assert!(d[0].hypot(d[1]) < 1e-9, "{what}: particle {i} moved {d:?}");
        }
        let (m, _) = measure(p);
        assert!(
            rel(m.energy, o.energy) < 1e-8 && rel(m.pressure, o.pressure) < 1e-8,
            "{what}: U {} vs {}, P {} vs {}",
            m.energy,
            o.energy,
            m.pressure,
            o.pressure
        );
    }
    // the near coordinate is kept bit for bit (the reference writer wraps every position)
    assert!(back.frac[7][1] >= 1.0);
    assert_eq!(back.frac[7][1].to_bits(), far.frac[7][1].to_bits());
}
