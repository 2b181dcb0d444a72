//! No input makes a reader panic, and the CSV appender keeps headers and rows straight.

use jamkit_io::{parse_jamkit, parse_reference_all, CsvAppender, IoError};
use rand::{RngExt, SeedableRng};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/reference")
}

/// Random edits of valid files: deletions, insertions of format-relevant characters, line
/// swaps and truncations. Every outcome must be `Ok` or a located `Err`, never a panic.
#[test]
fn mutated_files_never_panic() {
    let reference =
        std::fs::read_to_string(data_dir().join("packings/N16~P1e-1~0003.txt")).unwrap();
    let jamkit = "jamkit-packing 1\nn = 3\np0 = 0.01\nlxx = 9.0\nlyx = 0.5\nlyy = 9.0\nseed = 4\n0.1 0.2 1.0\n0.5 0.5 1.4\n0.8 0.1 1.0\n";
    let alphabet: Vec<char> = "0123456789.-+eE,{}=# \t\nNLPnaif".chars().collect();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let (mut ok, mut err) = (0usize, 0usize);
    for round in 0..3000 {
        let base: Vec<char> = if round % 2 == 0 {
            reference.chars().collect()
        } else {
            jamkit.chars().collect()
        };
        let mut t = base.clone();
        for _ in 0..rng.random_range(1..6usize) {
            let at = rng.random_range(0..t.len().max(1));
            match rng.random_range(0..4u32) {
                0 if !t.is_empty() => {
                    t.remove(at.min(t.len() - 1));
                }
                1 => t.insert(
                    at.min(t.len()),
                    alphabet[rng.random_range(0..alphabet.len())],
                ),
                2 => t.truncate(at),
                _ => {
                    // duplicate a line
                    let s: String = t.iter().collect();
                    let lines: Vec<&str> = s.lines().collect();
                    if !lines.is_empty() {
                        let k = rng.random_range(0..lines.len());
                        let mut v = lines.clone();
                        v.insert(k, lines[k]);
                        t = v.join("\n").chars().collect();
                    }
                }
            }
        }
        let text: String = t.into_iter().collect();
        let result = if round % 2 == 0 {
            parse_reference_all(&text, "m").map(|_| ())
        } else {
            parse_jamkit(&text, "m").map(|_| ())
        };
        match result {
            Ok(()) => ok += 1,
            Err(IoError::Parse {
                file,
                line,
                message,
            }) => {
                assert_eq!(file, "m");
                assert!(line >= 1 && !message.is_empty());
                err += 1;
            }
            Err(e) => {
                assert!(e.to_string().starts_with("m: "), "{e}");
                err += 1;
            }
        }
    }
    assert!(ok > 0 && err > 0, "ok {ok}, err {err}");
}

#[derive(serde::Serialize)]
struct Row {
    n: usize,
    seed: u64,
    pressure: f64,
    converged: bool,
}

#[derive(serde::Serialize)]
struct Other {
    n: usize,
}

#[test]
fn csv_appender_writes_the_header_once_and_checks_it() {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("jamkit-io-{}-table.csv", std::process::id()));
    let _ = std::fs::remove_file(&path);
    {
        let mut t = CsvAppender::open(&path).unwrap();
        t.write(&Row {
            n: 16,
            seed: 1,
            pressure: 1e-3,
            converged: true,
        })
        .unwrap();
        // flushed immediately: visible before the appender is dropped
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "n,seed,pressure,converged\n16,1,0.001,true\n"
        );
        t.write(&Row {
            n: 16,
            seed: 2,
            pressure: 0.1 + 0.2,
            converged: false,
        })
        .unwrap();
        assert_eq!(t.rows_written(), 2);
    }
    {
        let mut t = CsvAppender::open(&path).unwrap();
        t.write(&Row {
            n: 32,
            seed: 3,
            pressure: 1.0 / 3.0,
            converged: true,
        })
        .unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.matches("n,seed").count(), 1, "{text}");
    let mut r = csv::Reader::from_path(&path).unwrap();
    let p: Vec<f64> = r
        .records()
        .map(|rec| rec.unwrap()[2].parse().unwrap())
        .collect();
    assert_eq!(p, vec![1e-3, 0.1 + 0.2, 1.0 / 3.0], "floats are exact");
    let mut t = CsvAppender::open(&path).unwrap();
    let e = t.write(&Other { n: 1 }).unwrap_err();
    assert!(matches!(e, IoError::HeaderMismatch { .. }), "{e}");
    std::fs::remove_file(&path).unwrap();
}
