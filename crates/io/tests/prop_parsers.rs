//! Property test: random mutations of valid packing files (jamkit and reference format) fed
//! to the parsers never make them panic, and whatever parses as a jamkit file survives a
//! write-read cycle unchanged.
//!
//! A mutation is a short sequence of edits at random places: deleting characters, inserting
//! tokens that parsers find hard (signs, exponents, `nan`, braces, separators, a BOM, line
//! breaks, very long numbers), duplicating, dropping or swapping lines, truncating. Raw byte
//! corruption (invalid UTF-8) goes through [`read_packing_file`].

use jamkit_io::{
    format_jamkit, parse_jamkit, parse_reference, parse_reference_all, read_packing_file, Format,
};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

const TOKENS: &[&str] = &[
    "-",
    "+",
    "e",
    "E",
    "e308",
    "e-320",
    "1e-320",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "{",
    "}",
    ",",
    "=",
    " = ",
    "\n",
    " ",
    "\t",
    "\r",
    "\u{feff}",
    "#",
    "0",
    "-0",
    "1",
    "9",
    "16",
    "17",
    "2",
    "18446744073709551616",
    "99999999999999999999999",
    "0.5",
    "1e300",
    "jamkit-packing 1",
    "jamkit-packing 2",
    "N = 16 ,",
    "L1= {",
    "L2= { 0 , 1 }",
    "P0=",
    "n = 3",
    "p0 = ",
    "lyx = ",
    "é",
    "\u{0}",
    "1.4",
];

#[path = "../../../tests/bad-input/mutate.rs"]
mod mutate;
use mutate::edit;

/// Apply the edits to `text` with this test's tokens.
fn mutate(text: &str, edits: &[mutate::Edit]) -> String {
    mutate::mutate(text, edits, TOKENS)
}

fn corpus_file(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/bad-input/files")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Every parser on one text; a jamkit file that parses must survive a write-read cycle.
fn exercise(text: &str) {
    let _ = Format::detect(text);
    let _ = parse_reference(text);
    let _ = parse_reference_all(text, "mutated");
    if let Ok(j) = parse_jamkit(text, "mutated") {
        // metadata that cannot be written back is refused by the writer, not a panic
        if let Ok(written) = format_jamkit(&j) {
            let back = parse_jamkit(&written, "rewritten").expect("a written file parses");
            assert_eq!(back, j, "write-read cycle");
        }
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("io-prop");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_jamkit_files_never_panic(edits in proptest::collection::vec(edit(TOKENS.len(), 12), 1..8)) {
        exercise(&mutate(&corpus_file("nat_valid.jamkit"), &edits));
    }

    #[test]
    fn mutated_reference_files_never_panic(edits in proptest::collection::vec(edit(TOKENS.len(), 12), 1..8)) {
        exercise(&mutate(&corpus_file("ref_valid.txt"), &edits));
        exercise(&mutate(&corpus_file("ref_two_blocks.txt"), &edits));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    /// Raw bytes overwritten at random places (often invalid UTF-8), read from disk.
    #[test]
    fn corrupted_bytes_never_panic(
        jamkit in any::<bool>(),
        hits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
    ) {
        let base = if jamkit { corpus_file("nat_valid.jamkit") } else { corpus_file("ref_valid.txt") };
        let mut bytes = base.into_bytes();
        let len = bytes.len();
        for (at, b) in hits {
            bytes[at % len] = b;
        }
        let path = scratch(&format!("corrupt-{}.txt", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let _ = read_packing_file(&path);
    }
}
