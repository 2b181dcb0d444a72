//! The packing text format of the reference code (JamBashBulk, the paper authors' C++ code).
//!
//! A file holds one or more blocks; the shear runs' `particles…` files hold one block per
//! strain step. Lines starting with `#` and blank lines are ignored. A block is
//!
//! ```text
//! N = 16 ,L = 9.55… ,L1= { 9.53… , 0.000… }  ,L2= { 0.063… , 9.56… }  ,P = 0.001… ,P0= 0.001… ,
//! {
//! 8.8767069662298361795 , 7.2547583839685033783 , 1.0000000000000000000 ,
//! …                        (N lines `x ,<TAB>y ,<TAB>r ,<TAB>`)
//! }
//! ```
//!
//! * `N`: number of disks (≥ 2; odd N is accepted);
//! * `L` = √A (R_s), redundant with the box and checked against it (relative 1e-12);
//! * `L1 = {Lxx, Lxy}`, `L2 = {Lyx, Lyy}`: the lattice vectors (R_s). Our box is
//!   lower-triangular, so Lxy must be exactly 0;
//! * `P`: the pressure measured by the reference code, −(σxx+σyy)/2 (units k);
//! * `P0`: the target pressure of the enthalpy H = U + P0·A (units k);
//! * particle lines: **Cartesian** centre x, y and radius r (R_s).
//!
//! Numbers are written by the reference code from long double with 19 decimals; they are
//! read as the nearest f64. Positions are converted to fractional coordinates with the
//! block's box (the command-line tools bring those far outside the box back into it,
//! [`crate::wrap_far`]). Lines end in LF or CR LF; a file with bare CR line ends is refused
//! as such. The writer uses the reference code's layout: fixed notation with 19
//! decimals, more for |x| < 1 so that at least 20 significant digits are written, which
//! round-trips every f64 value.

use crate::text::{count, display_name, number, read_text, write_atomic};
use crate::IoError;
use jamkit_core::{Cell, Packing};
use std::fmt::Write as _;
use std::path::Path;

/// One block of a reference-format file.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferencePacking {
    /// The packing, with fractional coordinates and `p0` = the header's `P0`.
    pub packing: Packing,
    /// The header's `P`: the pressure the reference code measured (units k).
    pub pressure: f64,
    /// 1-based line number of the block's header line in its file (0 for a block built
    /// with [`ReferencePacking::new`]).
    pub line: usize,
}

impl ReferencePacking {
    /// A block for writing: `pressure` goes to the header's `P`, `packing.p0` to `P0`.
    pub fn new(packing: Packing, pressure: f64) -> Self {
        Self {
            packing,
            pressure,
            line: 0,
        }
    }
}

/// Iterator over the blocks of a reference-format text, in file order. It stops after the
/// first error (which it yields).
pub struct ReferenceBlocks<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    file: String,
    last_line: usize,
    failed: bool,
    /// An error found before the first block (bare CR line ends), yielded first.
    early: Option<IoError>,
}

impl<'a> ReferenceBlocks<'a> {
    /// Blocks of `text`; `file` names the source in error messages.
    pub fn new(text: &'a str, file: &str) -> Self {
        Self {
            lines: crate::text::strip_bom(text).lines().enumerate(),
            file: file.to_owned(),
            last_line: 0,
            failed: false,
            early: crate::text::check_line_ends(text, file).err(),
        }
    }

    /// The next line that is neither blank nor a comment, with its 1-based number.
    fn next_content(&mut self) -> Option<(usize, &'a str)> {
        for (k, l) in self.lines.by_ref() {
            self.last_line = k + 1;
            let t = l.trim();
            if !t.is_empty() && !t.starts_with('#') {
                return Some((k + 1, t));
            }
        }
        None
    }

    fn block(&mut self, line: usize, header: &str) -> Result<ReferencePacking, IoError> {
        let file = self.file.clone();
        let h = parse_header(header, &file, line)?;
        match self.next_content() {
            Some((_, "{")) => {}
            Some((k, t)) => {
                return Err(IoError::parse(
                    &file,
                    k,
                    format!("expected `{{` after the header, found `{}`", clip(t)),
                ))
            }
            None => {
                return Err(IoError::parse(
                    &file,
                    self.last_line + 1,
                    "file ends after the header; expected `{`",
                ))
            }
        }
        // N comes from the file: do not trust it for an allocation
        let mut frac = Vec::new();
        let mut radii = Vec::new();
        loop {
            let Some((k, t)) = self.next_content() else {
                return Err(IoError::parse(
                    &file,
                    self.last_line + 1,
                    format!(
                        "file ends inside a block after {} of {} particles; expected `}}`",
                        frac.len(),
                        h.n
                    ),
                ));
            };
            if t == "}" {
                if frac.len() != h.n {
                    return Err(IoError::parse(
                        &file,
                        k,
                        format!(
                            "block has {} particles but the header says N = {}",
                            frac.len(),
                            h.n
                        ),
                    ));
                }
                break;
            }
            if frac.len() == h.n {
                return Err(IoError::parse(
                    &file,
                    k,
                    format!("more than N = {} particle lines; expected `}}`", h.n),
                ));
            }
            let fields: Vec<&str> = t
                .trim_end_matches(|c: char| c == ',' || c.is_whitespace())
                .split(',')
                .collect();
            if fields.len() != 3 {
                return Err(IoError::parse(
                    &file,
                    k,
                    format!(
                        "expected 3 numbers `x , y , r`, found {} fields",
                        fields.len()
                    ),
                ));
            }
            let x = number(fields[0], &file, k, "x")?;
            let y = number(fields[1], &file, k, "y")?;
            let r = number(fields[2], &file, k, "radius")?;
            if r <= 0.0 {
                return Err(IoError::parse(
                    &file,
                    k,
                    format!("radius {r} must be positive"),
                ));
            }
            frac.push(h.cell.to_frac([x, y]));
            radii.push(r);
        }
        let packing =
            Packing::new(h.cell, frac, radii, h.p0).map_err(|cause| IoError::Invalid {
                file: file.clone(),
                cause,
            })?;
        Ok(ReferencePacking {
            packing,
            pressure: h.pressure,
            line,
        })
    }
}

impl Iterator for ReferenceBlocks<'_> {
    type Item = Result<ReferencePacking, IoError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Some(e) = self.early.take() {
            self.failed = true;
            return Some(Err(e));
        }
        let (line, header) = self.next_content()?;
        let result = self.block(line, header);
        self.failed = result.is_err();
        Some(result)
    }
}

/// The fields of a header line.
struct Header {
    n: usize,
    cell: Cell,
    pressure: f64,
    p0: f64,
}

/// First 60 characters of a line, for error messages.
fn clip(s: &str) -> String {
    let mut c: String = s.chars().take(60).collect();
    if c.len() < s.len() {
        c.push('…');
    }
    c
}

/// Split at commas outside `{ }`.
fn split_top_level(s: &str) -> Result<Vec<&str>, &'static str> {
    let mut out = Vec::new();
    let (mut depth, mut start) = (0i32, 0usize);
    for (i, ch) in s.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth < 0 {
                    return Err("unbalanced `}`");
                }
            }
            ',' if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if depth != 0 {
        return Err("unbalanced `{`");
    }
    out.push(&s[start..]);
    Ok(out
        .into_iter()
        .map(str::trim)
        .filter(|f| !f.is_empty())
        .collect())
}

fn parse_header(line_text: &str, file: &str, line: usize) -> Result<Header, IoError> {
    let bad = |m: String| IoError::parse(file, line, m);
    if !line_text.starts_with('N') {
        return Err(bad(format!(
            "expected a header line `N = … ,L = … ,L1= {{ … }}`, found `{}`",
            clip(line_text)
        )));
    }
    let fields = split_top_level(line_text).map_err(|m| bad(format!("malformed header: {m}")))?;
    let (mut n, mut l, mut l1, mut l2, mut p, mut p0) = (None, None, None, None, None, None);
    for f in fields {
        let (key, value) = f.split_once('=').ok_or_else(|| {
            bad(format!(
                "malformed header field `{}`: expected `key = value`",
                clip(f)
            ))
        })?;
        let (key, value) = (key.trim(), value.trim());
        let pair = |name: &str| -> Result<[f64; 2], IoError> {
            let inner = value
                .strip_prefix('{')
                .and_then(|v| v.strip_suffix('}'))
                .ok_or_else(|| {
                    bad(format!(
                        "header field {name}: expected `{{ a , b }}`, found `{}`",
                        clip(value)
                    ))
                })?;
            let parts: Vec<&str> = inner.split(',').collect();
            if parts.len() != 2 {
                return Err(bad(format!(
                    "header field {name}: expected 2 numbers, found {}",
                    parts.len()
                )));
            }
            Ok([
                number(parts[0], file, line, name)?,
                number(parts[1], file, line, name)?,
            ])
        };
        let slot_taken = match key {
            "N" => n.replace(count(value, file, line)?).is_some(),
            "L" => l.replace(number(value, file, line, "L")?).is_some(),
            "L1" => l1.replace(pair("L1")?).is_some(),
            "L2" => l2.replace(pair("L2")?).is_some(),
            "P" => p.replace(number(value, file, line, "P")?).is_some(),
            "P0" => p0.replace(number(value, file, line, "P0")?).is_some(),
            other => return Err(bad(format!("unknown header field `{}`", clip(other)))),
        };
        if slot_taken {
            return Err(bad(format!("header field {key} given twice")));
        }
    }
    let missing = |name: &str| bad(format!("header lacks field {name}"));
    let n = n.ok_or_else(|| missing("N"))?;
    let l = l.ok_or_else(|| missing("L"))?;
    let l1 = l1.ok_or_else(|| missing("L1"))?;
    let l2 = l2.ok_or_else(|| missing("L2"))?;
    let pressure = p.ok_or_else(|| missing("P"))?;
    let p0 = p0.ok_or_else(|| missing("P0"))?;
    if l1[1] != 0.0 {
        return Err(bad(format!(
            "L1 = {{ {} , {} }} has Lxy ≠ 0; only lower-triangular boxes are supported",
            l1[0], l1[1]
        )));
    }
    let cell = Cell::new(l1[0], l2[0], l2[1]).map_err(|e| bad(e.to_string()))?;
    if (l - cell.l()).abs() > 1e-12 * l.abs() {
        return Err(bad(format!(
            "L = {l} disagrees with √(Lxx·Lyy) = {}",
            cell.l()
        )));
    }
    if p0 < 0.0 {
        return Err(bad(format!("P0 = {p0} must be non-negative")));
    }
    Ok(Header {
        n,
        cell,
        pressure,
        p0,
    })
}

/// Parse text holding exactly one block (`<string>` names it in errors).
pub fn parse_reference(text: &str) -> Result<ReferencePacking, IoError> {
    parse_single(text, "<string>")
}

/// Parse every block of `text`; `file` names the source in error messages.
pub fn parse_reference_all(text: &str, file: &str) -> Result<Vec<ReferencePacking>, IoError> {
    ReferenceBlocks::new(text, file).collect()
}

fn parse_single(text: &str, file: &str) -> Result<ReferencePacking, IoError> {
    let mut blocks = ReferenceBlocks::new(text, file);
    let first = blocks.next().ok_or_else(|| {
        IoError::parse(file, 1, "no packing found (expected a header line `N = …`)")
    })??;
    match blocks.next() {
        None => Ok(first),
        Some(Err(e)) => Err(e),
        Some(Ok(second)) => Err(IoError::parse(
            file,
            second.line,
            "a second packing block; this file holds several (read it with read_reference_all)",
        )),
    }
}

/// Read a file holding exactly one block (a created packing).
pub fn read_reference(path: impl AsRef<Path>) -> Result<ReferencePacking, IoError> {
    let path = path.as_ref();
    parse_single(&read_text(path)?, &display_name(path))
}

/// Read every block of a file (e.g. a shear run's `particles…` file, one block per step).
pub fn read_reference_all(path: impl AsRef<Path>) -> Result<Vec<ReferencePacking>, IoError> {
    let path = path.as_ref();
    parse_reference_all(&read_text(path)?, &display_name(path))
}

/// A number in fixed notation with 19 decimals, or more for |x| < 0.1 so that at least 20
/// significant digits are written (17 suffice to round-trip an f64).
fn fixed(x: f64) -> String {
    let decimals = if x == 0.0 {
        19
    } else {
        // decimal exponent from Rust's exact scientific formatting, avoiding log10 rounding
        let sci = format!("{:e}", x.abs());
        let exp: i32 = sci
            .rsplit('e')
            .next()
            .and_then(|e| e.parse().ok())
            .unwrap_or(0);
        (19 - exp).max(19) as usize
    };
    format!("{x:.decimals$}")
}

/// Append one block in the reference layout to `out`. Positions are wrapped into the
/// primary cell (a periodic image of the same state) and written as Cartesian coordinates.
pub fn format_reference_block(block: &ReferencePacking, out: &mut String) -> Result<(), IoError> {
    let p = &block.packing;
    if !block.pressure.is_finite() {
        return Err(IoError::Unwritable {
            what: "reference packing".into(),
            message: format!("pressure P = {} is not finite", block.pressure),
        });
    }
    p.validate().map_err(|e| IoError::Unwritable {
        what: "reference packing".into(),
        message: e.to_string(),
    })?;
    let c = p.cell;
    let mut wrapped = p.clone();
    wrapped.wrap();
    // `write!` into a String cannot fail
    let _ = writeln!(
        out,
        "N = {} ,L = {} ,L1= {{ {} , {} }}  ,L2= {{ {} , {} }}  ,P = {} ,P0= {} ,",
        p.n(),
        fixed(c.l()),
        fixed(c.lxx()),
        fixed(0.0),
        fixed(c.lyx()),
        fixed(c.lyy()),
        fixed(block.pressure),
        fixed(p.p0)
    );
    out.push_str("{\n");
    for i in 0..p.n() {
        let x = wrapped.pos(i);
        let _ = writeln!(
            out,
            "{} ,\t{} ,\t{} ,\t",
            fixed(x[0]),
            fixed(x[1]),
            fixed(p.radii[i])
        );
    }
    out.push_str("}\n\n\n");
    Ok(())
}

/// Write blocks to `path` atomically in the reference layout, after a `#` comment line
/// naming the writer.
pub fn write_reference_all(
    path: impl AsRef<Path>,
    blocks: &[ReferencePacking],
) -> Result<(), IoError> {
    let mut out = format!("# written by jamkit-io {}\n", env!("CARGO_PKG_VERSION"));
    for b in blocks {
        format_reference_block(b, &mut out)?;
    }
    write_atomic(path.as_ref(), out.as_bytes())
}

/// Write one block to `path` atomically (see [`write_reference_all`]).
pub fn write_reference(path: impl AsRef<Path>, block: &ReferencePacking) -> Result<(), IoError> {
    write_reference_all(path, std::slice::from_ref(block))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "# comment\nN = 2 ,L = 10.0000000000000000000 ,L1= { 10.0000000000000000000 , 0.0000000000000000000 }  ,L2= { 1.0000000000000000000 , 10.0000000000000000000 }  ,P = 0.0010000000000000000 ,P0= 0.0010000000000000000 ,\n{\n1.0 ,\t2.0 ,\t1.0 ,\t\n3.0 ,\t2.0 ,\t1.4 ,\t\n}\n";

    fn err_of(text: &str) -> String {
        match parse_reference(text) {
            Ok(_) => panic!("expected an error for {text:?}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn parses_a_minimal_block() {
        let r = parse_reference(GOOD).unwrap();
        assert_eq!(r.packing.n(), 2);
        assert_eq!(r.packing.cell, Cell::new(10.0, 1.0, 10.0).unwrap());
        assert_eq!(r.pressure, 1e-3);
        assert_eq!(r.packing.p0, 1e-3);
        assert_eq!(r.line, 2);
        let x = r.packing.pos(1);
        assert!((x[0] - 3.0).abs() < 1e-15 && (x[1] - 2.0).abs() < 1e-15);
    }

    #[test]
    fn fixed_notation_round_trips() {
        let long = [
            "-0.7476761144250630790",
            "26.68033779655090335",
            "1.0000000000000000479e-4",
        ]
        .map(|t| t.parse::<f64>().unwrap());
        for &x in long
            .iter()
            .chain(&[0.0, 1.4, 1e-7, 3.3e-300, 1e300, f64::MIN_POSITIVE])
        {
            let s = fixed(x);
            assert!(!s.contains('e'), "{s}");
            assert_eq!(
                s.parse::<f64>().unwrap().to_bits(),
                x.to_bits(),
                "{x} -> {s}"
            );
        }
        assert_eq!(fixed(1.4), "1.3999999999999999112");
    }

    #[test]
    fn malformed_inputs_give_located_errors() {
        let cases: Vec<(String, &str)> = vec![
            (String::new(), "<string>:1: no packing found"),
            (
                GOOD.replace("N = 2", "N = 1"),
                "<string>:2: particle count 1; need at least 2",
            ),
            (
                GOOD.replace("N = 2", "N = two"),
                "<string>:2: particle count `two`",
            ),
            (
                GOOD.replace("N = 2", "N = 3"),
                "<string>:6: block has 2 particles but the header says N = 3",
            ),
            (
                GOOD.replace("3.0 ,\t2.0 ,\t1.4", "3.0 ,\t2.0"),
                "<string>:5: expected 3 numbers `x , y , r`, found 2 fields",
            ),
            (
                GOOD.replace("3.0 ,\t2.0 ,\t1.4", "3.0 ,\tnan ,\t1.4"),
                "<string>:5: y: `nan` is not finite",
            ),
            (
                GOOD.replace("3.0 ,\t2.0 ,\t1.4", "3.0 ,\t2.x ,\t1.4"),
                "<string>:5: y: `2.x` is not a number",
            ),
            (
                GOOD.replace("3.0 ,\t2.0 ,\t1.4", "3.0 ,\t2.0 ,\t-1.4"),
                "<string>:5: radius -1.4 must be positive",
            ),
            (
                GOOD.replace("0.0000000000000000000 }", "0.5 }"),
                "<string>:2: L1 = { 10 , 0.5 } has Lxy ≠ 0",
            ),
            (
                GOOD.replace("L = 10.0", "L = 11.0"),
                "<string>:2: L = 11 disagrees",
            ),
            (
                GOOD.replace(",P0= 0.0010000000000000000 ,", ""),
                "<string>:2: header lacks field P0",
            ),
            (
                GOOD.replace(",P0=", ",P="),
                "<string>:2: header field P given twice",
            ),
            (
                GOOD.replace(",P0=", ",Q="),
                "<string>:2: unknown header field `Q`",
            ),
            (
                GOOD.replace("L2= {", "L2= "),
                "<string>:2: malformed header: unbalanced `}`",
            ),
            (
                GOOD.replace("L2= { 1.0000000000000000000 ,", "L2= {"),
                "<string>:2: header field L2: expected 2 numbers, found 1",
            ),
            (
                GOOD.replace("}\n", ""),
                "<string>:6: file ends inside a block after 2 of 2 particles",
            ),
            (
                GOOD.replace("{\n", ""),
                "<string>:3: expected `{` after the header",
            ),
            (
                GOOD.replace("}\n", "5.0 ,\t5.0 ,\t1.0\n}\n"),
                "<string>:6: more than N = 2 particle lines",
            ),
            (
                format!("{GOOD}{GOOD}"),
                "<string>:8: a second packing block",
            ),
            ("hello\n".to_string(), "<string>:1: expected a header line"),
            (
                GOOD.replace(
                    "L1= { 10.0000000000000000000",
                    "L1= { -10.0000000000000000000",
                ),
                "<string>:2: invalid box",
            ),
        ];
        for (text, expect) in cases {
            let e = err_of(&text);
            assert!(e.starts_with(expect), "got `{e}`, expected `{expect}…`");
        }
    }

    #[test]
    fn odd_n_is_accepted() {
        let text = GOOD
            .replace("N = 2", "N = 3")
            .replace("}\n", "5.0 ,\t5.0 ,\t1.0 ,\t\n}\n");
        assert_eq!(parse_reference(&text).unwrap().packing.n(), 3);
    }

    #[test]
    fn several_blocks_and_errors_stop_iteration() {
        let two = format!("{GOOD}\n\n{GOOD}");
        assert_eq!(parse_reference_all(&two, "x").unwrap().len(), 2);
        let broken = format!("{GOOD}\n{}", GOOD.replace("1.4", "oops"));
        let mut it = ReferenceBlocks::new(&broken, "x");
        assert!(it.next().unwrap().is_ok());
        assert!(it.next().unwrap().is_err());
        assert!(it.next().is_none());
    }
}
