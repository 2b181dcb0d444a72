//! The Parquet study tables: exact round trips, study-directory reading, and refusal of
//! truncated files, other schema versions, other tables and mistyped columns.

use jamkit_io::tables::*;
use std::path::PathBuf;

/// A scratch directory, removed when the test ends (also on failure).
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl std::ops::Deref for Scratch {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

fn scratch(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("jamkit-io-tables-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

fn event(n: u32, index: u64, event: u32) -> EventRow {
    EventRow {
        n,
        p0: 1e-3,
        seed: 7,
        index,
        event,
        kind: "mixed".parse().unwrap(),
        gamma_before: 1.234_567_890_123_456_7e-4,
        gamma_after: 1.234_568e-4,
        dalpha_after: 1.3e-4,
        made_i: vec![3],
        made_j: vec![9],
        broken_i: vec![1, 2],
        broken_j: vec![5, 11],
        n_made: 1,
        n_broken: 2,
        rattlers_joined: vec![],
        rattlers_created: vec![4],
        contacts_after: 40,
        rattlers_after: 2,
        sigma_xy_before: -1e-5,
        sigma_xy_after: f64::NAN,
        pressure_after: 1e-3,
        energy_before: 0.1,
        energy_after: 0.09,
        g_lr_after: None,
        g_fd_after: Some(0.05),
        rigid: true,
        boundary: "fixed-pressure".parse().unwrap(),
    }
}

fn packing(n: u32, p0: f64, index: u64) -> PackingRow {
    PackingRow {
        n,
        p0,
        seed: 7,
        index,
        file: format!("packings/N{n}-{index}.jamkit"),
        pressure: p0 * (1.0 + 1e-13),
        phi: 0.84,
        z: 4.1,
        contacts: 30,
        rattlers: 1,
        excess_contacts: 1,
        sigma_xx: -p0,
        sigma_yy: -p0,
        sigma_xy: 1e-17,
        energy: 1e-4,
        enthalpy: 0.2,
        lxx: 9.5,
        lyx: 0.0,
        lyy: 9.6,
        iterations: 12345,
        termination: "converged".parse().unwrap(),
        converged: true,
        res_force: 1e-13,
        res_pressure: 2e-13,
        res_shear: 3e-13,
        res_tau: 4e-13,
        tolerance: 1e-12,
        floor: 1e-14,
        protocol: "direct".parse().unwrap(),
        create_seconds: 0.25,
        g0: Some(0.1),
        g2: None,
        lambda: None,
        q: None,
        changes_found: 1,
        shear_stop: Some("completed".parse().unwrap()),
        relaxations: 50,
        shear_seconds: Some(0.5),
        problems: None,
        shear_boundaries: vec![
            "fixed-area".parse().unwrap(),
            "fixed-pressure".parse().unwrap(),
        ],
        shear_stops: vec![
            "completed".parse().unwrap(),
            "not_converged".parse().unwrap(),
        ],
        shear_robust_relaxations: vec![0, 3],
    }
}

#[test]
fn rows_round_trip_exactly_with_metadata() {
    let d = scratch("roundtrip");
    let rows = vec![event(16, 0, 1), event(16, 0, 2), event(32, 1, 1)];
    let mut prov = Provenance::default();
    prov.set("jamkit.study", "name = \"x\"\n");
    let path = d.join("events.parquet");
    write_table(&path, &rows, &prov).unwrap();
    let (back, meta) = read_table::<EventRow>(&path).unwrap();
    assert_eq!(back.len(), 3);
    // NaN != NaN: compare the bits of that field and the rest by equality
    for (a, b) in rows.iter().zip(&back) {
        assert_eq!(a.sigma_xy_after.to_bits(), b.sigma_xy_after.to_bits());
        let (mut a, mut b) = (a.clone(), b.clone());
        a.sigma_xy_after = 0.0;
        b.sigma_xy_after = 0.0;
        assert_eq!(a, b);
    }
    assert_eq!(meta.get("jamkit.study"), Some("name = \"x\"\n"));
    assert_eq!(
        meta.get(KEY_SCHEMA_VERSION),
        Some(SCHEMA_VERSION.to_string().as_str())
    );
    assert_eq!(meta.get(KEY_TABLE), Some("events"));
    // an empty table keeps its schema
    write_table::<ContactRow>(d.join("c.parquet"), &[], &prov).unwrap();
    assert!(read_table::<ContactRow>(d.join("c.parquet"))
        .unwrap()
        .0
        .is_empty());
}

#[test]
fn bad_files_are_refused_by_name() {
    let d = scratch("bad");
    let prov = Provenance::default();
    let good = d.join("p.parquet");
    write_table(&good, &[packing(16, 1e-3, 0)], &prov).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    // truncated
    let cut = d.join("cut.parquet");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_table::<PackingRow>(&cut).unwrap_err().to_string();
    assert!(
        e.contains("cut.parquet") && e.contains("not a readable Parquet"),
        "{e}"
    );
    // not Parquet at all
    let txt = d.join("t.parquet");
    std::fs::write(&txt, "hello").unwrap();
    assert!(read_table::<PackingRow>(&txt)
        .unwrap_err()
        .to_string()
        .contains("t.parquet"));
    // another table
    let e = read_table::<EventRow>(&good).unwrap_err().to_string();
    assert!(
        e.contains("holds table `packings`, expected `events`"),
        "{e}"
    );
    // another schema version: the same data rewritten with a forged version stamp
    let forged = d.join("v999.parquet");
    {
        use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
        let b =
            ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&good).unwrap()).unwrap();
        let schema = b.schema().clone();
        let batches: Vec<_> = b.build().unwrap().map(|x| x.unwrap()).collect();
        let props = parquet::file::properties::WriterProperties::builder()
            .set_key_value_metadata(Some(vec![
                parquet::file::metadata::KeyValue::new(
                    KEY_SCHEMA_VERSION.into(),
                    "999".to_string(),
                ),
                parquet::file::metadata::KeyValue::new(KEY_TABLE.into(), "packings".to_string()),
            ]))
            .build();
        let f = std::fs::File::create(&forged).unwrap();
        let mut w = parquet::arrow::ArrowWriter::try_new(f, schema, Some(props)).unwrap();
        for b in &batches {
            w.write(b).unwrap();
        }
        w.close().unwrap();
    }
    let e = read_table::<PackingRow>(&forged).unwrap_err().to_string();
    assert!(
        e.contains("v999.parquet") && e.contains("schema version 999"),
        "{e}"
    );
    // a file of another table
    let s = d.join("s.parquet");
    write_table::<StressRow>(&s, &[], &prov).unwrap();
    let e = read_table::<ContactRow>(&s).unwrap_err().to_string();
    assert!(
        e.contains("s.parquet") && e.contains("holds table `stress`"),
        "{e}"
    );
    // a missing file
    let e = read_table::<PackingRow>(d.join("none.parquet"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.parquet"), "{e}");
}

#[test]
fn study_directory_sets_are_merged_and_sorted() {
    let d = scratch("sets");
    std::fs::create_dir_all(d.join(TABLES_DIR)).unwrap();
    let prov = Provenance::default();
    let write_set = |tag: &str, ps: &[PackingRow], es: &[EventRow]| {
        write_table(table_path(&d, "events", tag), es, &prov).unwrap();
        write_table::<ResponseRow>(table_path(&d, "response", tag), &[], &prov).unwrap();
        write_table::<ContactRow>(table_path(&d, "contacts", tag), &[], &prov).unwrap();
        write_table::<StressRow>(table_path(&d, "stress", tag), &[], &prov).unwrap();
        write_table(table_path(&d, "packings", tag), ps, &prov).unwrap();
    };
    write_set("t00001of00002", &[packing(32, 1e-3, 1)], &[event(32, 1, 1)]);
    write_set(
        "t00000of00002",
        &[packing(32, 1e-3, 0), packing(16, 1e-3, 0)],
        &[event(32, 0, 1), event(16, 0, 1), event(16, 0, 2)],
    );
    // an incomplete set (no packings file) is ignored
    write_table(
        table_path(&d, "events", "t00009of00010"),
        &[event(64, 0, 1)],
        &prov,
    )
    .unwrap();
    let t = read_study_tables(&d).unwrap();
    let keys: Vec<_> = t.packings.iter().map(|r| (r.n, r.index)).collect();
    assert_eq!(keys, vec![(16, 0), (32, 0), (32, 1)]);
    let ev: Vec<_> = t.events.iter().map(|r| (r.n, r.index, r.event)).collect();
    assert_eq!(ev, vec![(16, 0, 1), (16, 0, 2), (32, 0, 1), (32, 1, 1)]);
    assert_eq!(t.sets.len(), 2);
    let m = t.member((16, 1e-3, 7, 0)).unwrap();
    assert_eq!(m.events.len(), 2);
    // a member stored twice is an error naming both files
    write_set("t00000of00001", &[packing(16, 1e-3, 0)], &[]);
    let e = read_study_tables(&d).unwrap_err().to_string();
    assert!(e.contains("also stored in"), "{e}");
}
