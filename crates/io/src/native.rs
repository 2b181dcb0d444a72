//! jamkit's own packing format, version 1: a small, lossless, self-describing text file.
//!
//! ```text
//! jamkit-packing 1
//! # comment lines (`#`) and blank lines are ignored anywhere
//! n = 3
//! p0 = 0.001
//! lxx = 9.539360729179307
//! lyx = 0.06305756549215252
//! lyy = 9.569336627546414
//! seed = 17
//! index = 3
//! created_by = jamkit 0.1.0 (commit 3aa2e70…) create
//! 0.9237 0.7581 1.0
//! 0.0021 0.2234 1.0
//! 0.4377 0.0491 1.4
//! ```
//!
//! * Line 1 is the magic word and the format version (`jamkit-packing 1`). A reader refuses
//!   any other version rather than guess.
//! * Header lines `key = value` follow. Required: `n` (number of disks, ≥ 2), `p0` (target
//!   pressure of H = U + P0·A, units k, ≥ 0), `lxx`, `lyx`, `lyy` (the lower-triangular box,
//!   L1 = (Lxx, 0), L2 = (Lyx, Lyy), units R_s). Optional provenance: `seed` and `index`
//!   (non-negative integers), `created_by` (free text). Any other key (letters, digits,
//!   `_`, `-`, `.`) is kept verbatim in [`Metadata::extra`], in file order, and written back.
//! * Then exactly `n` particle lines `sx sy radius`, separated by blanks or tabs:
//!   **fractional** coordinates (x = Lxx·sx + Lyx·sy, y = Lyy·sy; any finite value, not
//!   necessarily in [0, 1), read bit for bit; the command-line tools bring coordinates far
//!   outside the box back into it, [`crate::wrap_far`]) and the radius (R_s, > 0).
//! * Lines end in LF or CR LF; a file with bare CR line ends is refused as such.
//!
//! Numbers are written with Rust's shortest round-trip formatting (`{:?}`: e.g. `0.1`,
//! `1e-7`), which any IEEE-754 reader, including Python's `float`, maps back to the same
//! bits; a write-read cycle is bit-exact. Writing is atomic (temporary file + rename).

use crate::text::{
    check_line_ends, count, display_name, number, read_text, strip_bom, write_atomic,
};
use crate::IoError;
use jamkit_core::{Cell, Packing};
use std::fmt::Write as _;
use std::path::Path;

/// The magic word on line 1.
pub const MAGIC: &str = "jamkit-packing";
/// The format version this crate writes and reads.
pub const VERSION: u32 = 1;

/// Provenance stored with a packing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Metadata {
    /// Seed of the random initial state (the ensemble's master seed or the member's own).
    pub seed: Option<u64>,
    /// Index of the packing within its ensemble.
    pub index: Option<u64>,
    /// Program and command that produced the file.
    pub created_by: Option<String>,
    /// Other `key = value` lines, in file order.
    pub extra: Vec<(String, String)>,
}

/// A packing with its provenance, as stored in the jamkit format.
#[derive(Clone, Debug, PartialEq)]
pub struct JamkitPacking {
    /// The packing (fractional coordinates, radii, box, P0).
    pub packing: Packing,
    /// Provenance.
    pub meta: Metadata,
}

const REQUIRED: [&str; 5] = ["n", "p0", "lxx", "lyx", "lyy"];

fn valid_key(k: &str) -> bool {
    !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

/// Parse the jamkit format; `file` names the source in error messages.
pub fn parse_jamkit(text: &str, file: &str) -> Result<JamkitPacking, IoError> {
    let text = strip_bom(text);
    check_line_ends(text, file)?;
    let bad = |line: usize, m: String| IoError::parse(file, line, m);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .peekable();
    let (k, first) = lines
        .next()
        .ok_or_else(|| bad(1, format!("empty file; expected `{MAGIC} {VERSION}`")))?;
    let version = first.strip_prefix(MAGIC).map(str::trim).ok_or_else(|| {
        bad(
            k,
            format!(
                "expected `{MAGIC} {VERSION}`, found `{}`",
                first.chars().take(60).collect::<String>()
            ),
        )
    })?;
    if version != VERSION.to_string() {
        return Err(bad(
            k,
            format!(
                "unsupported format version `{}`; this build reads version {VERSION}",
                crate::text::clip(version)
            ),
        ));
    }
    // header
    let mut required: [Option<(usize, &str)>; 5] = [None; 5];
    let mut meta = Metadata::default();
    let mut seen: Vec<String> = Vec::new();
    while let Some(&(k, line)) = lines.peek() {
        let Some((key, value)) = line.split_once('=') else {
            break;
        };
        lines.next();
        let (key, value) = (key.trim(), value.trim());
        if !valid_key(key) {
            return Err(bad(
                k,
                format!("malformed header key `{}`", crate::text::clip(key)),
            ));
        }
        if seen.iter().any(|s| s == key) {
            return Err(bad(k, format!("header key `{key}` given twice")));
        }
        seen.push(key.to_owned());
        let integer = |what: &str| -> Result<u64, IoError> {
            value.parse().map_err(|_| {
                bad(
                    k,
                    format!(
                        "{what} `{}` is not a non-negative integer",
                        crate::text::clip(value)
                    ),
                )
            })
        };
        if let Some(slot) = REQUIRED.iter().position(|&r| r == key) {
            required[slot] = Some((k, value));
        } else {
            match key {
                "seed" => meta.seed = Some(integer("seed")?),
                "index" => meta.index = Some(integer("index")?),
                "created_by" => meta.created_by = Some(value.to_owned()),
                _ => meta.extra.push((key.to_owned(), value.to_owned())),
            }
        }
    }
    let header_end = lines
        .peek()
        .map(|&(k, _)| k)
        .unwrap_or(text.lines().count() + 1);
    let mut get = |slot: usize| {
        required[slot]
            .take()
            .ok_or_else(|| bad(header_end, format!("header lacks key `{}`", REQUIRED[slot])))
    };
    let (kn, vn) = get(0)?;
    let n = count(vn, file, kn)?;
    let mut real = |slot: usize| -> Result<(usize, f64), IoError> {
        let (k, v) = get(slot)?;
        Ok((k, number(v, file, k, REQUIRED[slot])?))
    };
    let (kp, p0) = real(1)?;
    let (kc, lxx) = real(2)?;
    let (_, lyx) = real(3)?;
    let (_, lyy) = real(4)?;
    if p0 < 0.0 {
        return Err(bad(kp, format!("p0 = {p0} must be non-negative")));
    }
    let cell = Cell::new(lxx, lyx, lyy).map_err(|e| bad(kc, e.to_string()))?;
    // particles
    // n comes from the file: bound the allocation by the number of lines
    let mut frac = Vec::with_capacity(n.min(text.len() / 6));
    let mut radii = Vec::with_capacity(n.min(text.len() / 6));
    for (k, line) in lines {
        if frac.len() == n {
            return Err(bad(k, format!("more than n = {n} particle lines")));
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 3 {
            return Err(bad(
                k,
                format!("expected 3 numbers `sx sy radius`, found {}", fields.len()),
            ));
        }
        let sx = number(fields[0], file, k, "sx")?;
        let sy = number(fields[1], file, k, "sy")?;
        let r = number(fields[2], file, k, "radius")?;
        if r <= 0.0 {
            return Err(bad(k, format!("radius {r} must be positive")));
        }
        frac.push([sx, sy]);
        radii.push(r);
    }
    if frac.len() != n {
        return Err(bad(
            text.lines().count() + 1,
            format!("file ends after {} of n = {n} particle lines", frac.len()),
        ));
    }
    let packing = Packing::new(cell, frac, radii, p0).map_err(|cause| IoError::Invalid {
        file: file.to_owned(),
        cause,
    })?;
    Ok(JamkitPacking { packing, meta })
}

/// Read a file in the jamkit format.
pub fn read_jamkit(path: impl AsRef<Path>) -> Result<JamkitPacking, IoError> {
    let path = path.as_ref();
    parse_jamkit(&read_text(path)?, &display_name(path))
}

/// The text of a packing in the jamkit format (see the module docs).
pub fn format_jamkit(p: &JamkitPacking) -> Result<String, IoError> {
    let unwritable = |m: String| IoError::Unwritable {
        what: "jamkit packing".into(),
        message: m,
    };
    let q = &p.packing;
    q.validate().map_err(|e| unwritable(e.to_string()))?;
    let mut out = String::with_capacity(64 * (q.n() + 8));
    // `write!` into a String cannot fail
    let _ = writeln!(out, "{MAGIC} {VERSION}");
    let _ = writeln!(
        out,
        "n = {}\np0 = {:?}\nlxx = {:?}\nlyx = {:?}\nlyy = {:?}",
        q.n(),
        q.p0,
        q.cell.lxx(),
        q.cell.lyx(),
        q.cell.lyy()
    );
    let m = &p.meta;
    if let Some(s) = m.seed {
        let _ = writeln!(out, "seed = {s}");
    }
    if let Some(i) = m.index {
        let _ = writeln!(out, "index = {i}");
    }
    let text_fields = m
        .created_by
        .iter()
        .map(|v| ("created_by", v.as_str()))
        .chain(m.extra.iter().map(|(k, v)| (k.as_str(), v.as_str())));
    for (k, (key, value)) in text_fields.enumerate() {
        let is_extra = k > 0 || m.created_by.is_none();
        let reserved = REQUIRED.contains(&key) || ["seed", "index", "created_by"].contains(&key);
        let repeated = m.extra.iter().filter(|(other, _)| other == key).count() > 1;
        if is_extra && (!valid_key(key) || reserved || repeated) {
            return Err(unwritable(format!(
                "metadata key `{key}` is malformed, reserved or repeated"
            )));
        }
        if value.contains(['\n', '\r']) || value.trim() != value {
            return Err(unwritable(format!(
                "metadata value of `{key}` contains a line break or surrounding blanks"
            )));
        }
        let _ = writeln!(out, "{key} = {value}");
    }
    let _ = writeln!(out, "# sx sy radius");
    for (s, r) in q.frac.iter().zip(&q.radii) {
        let _ = writeln!(out, "{:?} {:?} {:?}", s[0], s[1], r);
    }
    Ok(out)
}

/// Write a packing in the jamkit format, atomically (temporary file + rename).
pub fn write_jamkit(path: impl AsRef<Path>, p: &JamkitPacking) -> Result<(), IoError> {
    write_atomic(path.as_ref(), format_jamkit(p)?.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "jamkit-packing 1\nn = 2\np0 = 0.001\nlxx = 10.0\nlyx = 1.0\nlyy = 10.0\nseed = 5\n0.1 0.2 1.0\n0.3 0.2 1.4\n";

    #[test]
    fn parses_and_keeps_metadata() {
        let text = GOOD.replace(
            "seed = 5",
            "seed = 5\nindex = 2\ncreated_by = jamkit test\nprotocol = fire",
        );
        let p = parse_jamkit(&text, "f").unwrap();
        assert_eq!(p.packing.n(), 2);
        assert_eq!(p.meta.seed, Some(5));
        assert_eq!(p.meta.index, Some(2));
        assert_eq!(p.meta.created_by.as_deref(), Some("jamkit test"));
        assert_eq!(
            p.meta.extra,
            vec![("protocol".to_string(), "fire".to_string())]
        );
        let again = parse_jamkit(&format_jamkit(&p).unwrap(), "g").unwrap();
        assert_eq!(again, p);
    }

    #[test]
    fn malformed_inputs_give_located_errors() {
        let cases: Vec<(String, &str)> = vec![
            (String::new(), "f:1: empty file"),
            (
                "jamkit-packing 2\n".into(),
                "f:1: unsupported format version `2`",
            ),
            ("N = 16 ,L = 1\n".into(), "f:1: expected `jamkit-packing 1`"),
            (
                GOOD.replace("n = 2", "n = 1"),
                "f:2: particle count 1; need at least 2",
            ),
            (
                GOOD.replace("n = 2", "n = 3"),
                "f:10: file ends after 2 of n = 3 particle lines",
            ),
            (GOOD.replace("n = 2\n", ""), "f:7: header lacks key `n`"),
            (
                GOOD.replace("0.3 0.2 1.4", "0.3 0.2"),
                "f:9: expected 3 numbers `sx sy radius`, found 2",
            ),
            (
                GOOD.replace("0.3 0.2 1.4", "0.3 inf 1.4"),
                "f:9: sy: `inf` is not finite",
            ),
            (
                GOOD.replace("0.3 0.2 1.4", "0.3 0.2 0"),
                "f:9: radius 0 must be positive",
            ),
            (
                GOOD.replace("lyy = 10.0", "lyy = -10.0"),
                "f:4: invalid box",
            ),
            (
                GOOD.replace("p0 = 0.001", "p0 = -1"),
                "f:3: p0 = -1 must be non-negative",
            ),
            (
                GOOD.replace("p0 = 0.001", "p0 = 1e999"),
                "f:3: p0: `1e999` is not finite",
            ),
            (
                GOOD.replace("seed = 5", "seed = -5"),
                "f:7: seed `-5` is not a non-negative integer",
            ),
            (
                GOOD.replace("seed = 5", "lxx = 3"),
                "f:7: header key `lxx` given twice",
            ),
            (
                GOOD.replace("seed = 5", "bad key = 3"),
                "f:7: malformed header key `bad key`",
            ),
            (
                format!("{GOOD}0.5 0.5 1.0\n"),
                "f:10: more than n = 2 particle lines",
            ),
        ];
        for (text, expect) in cases {
            let e = parse_jamkit(&text, "f").expect_err(&text).to_string();
            assert!(e.starts_with(expect), "got `{e}`, expected `{expect}…`");
        }
    }

    #[test]
    fn writer_rejects_unrepresentable_metadata() {
        let mut p = parse_jamkit(GOOD, "f").unwrap();
        p.meta.extra.push(("note".into(), "two\nlines".into()));
        assert!(format_jamkit(&p).is_err());
        p.meta.extra = vec![("lxx".into(), "1".into())];
        assert!(format_jamkit(&p).is_err());
    }
}

/// The pair potential a header records (`potential = harmonic|hertzian`; harmonic, the
/// model's, when the key is absent); the error names an unknown value.
pub fn potential_of(meta: &Metadata) -> Result<jamkit_core::Potential, String> {
    match meta.extra.iter().find(|(k, _)| k == "potential") {
        None => Ok(jamkit_core::Potential::Harmonic),
        Some((_, v)) => v.parse().map_err(|e| format!("`potential = {v}`: {e}")),
    }
}

#[cfg(test)]
mod potential_tests {
    use super::*;

    fn meta(pairs: &[(&str, &str)]) -> Metadata {
        Metadata {
            extra: pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            ..Default::default()
        }
    }

    #[test]
    fn the_recorded_potential_is_read() {
        assert_eq!(
            potential_of(&meta(&[])),
            Ok(jamkit_core::Potential::Harmonic)
        );
        assert_eq!(
            potential_of(&meta(&[("potential", "hertzian"), ("potential", "lj")])),
            Ok(jamkit_core::Potential::Hertzian)
        );
        let e = potential_of(&meta(&[("potential", "lj")])).unwrap_err();
        assert!(e.contains("potential = lj"), "{e}");
    }
}
