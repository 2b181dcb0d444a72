//! Value parsers for command-line options: every number is checked when the arguments are
//! parsed, and a bad one is refused with the option's rule (clap names the option).
//!
//! Options taking numbers accept a leading `-` (`allow_hyphen_values`), so that `--n -16`
//! reaches these parsers and is refused for its sign, instead of being read as an unknown
//! option. The limits below keep a typo from starting a run that would exhaust memory or
//! never end; they are far above anything the paper's studies need.

/// Largest number of disks N a packing may have (the creation's limit; memory grows about
/// 1 kB per disk, creation time faster than N).
pub const N_MAX: usize = jamkit_sim::create::N_MAX;
/// Smallest N: a periodic box narrower than twice the largest contact distance would let a
/// pair touch through two images (the creation's check; N = 10 works at every pressure).
pub const N_MIN: usize = 10;
/// Most packings one `create` run may make.
pub const COUNT_MAX: u64 = 1_000_000;
/// Largest member index (file names and seeds stay readable).
pub const INDEX_MAX: u64 = 999_999_999;
/// Most contact changes one `shear` run may search.
pub const CHANGES_MAX: usize = 100_000;
/// Most fixed strain steps one `shear` run may take.
pub const STEPS_MAX: usize = 1_000_000;
/// Most worker threads.
pub const THREADS_MAX: usize = 4096;
/// Largest FIRE iteration budget.
pub const MAX_ITER_MAX: usize = 1_000_000_000;
/// Most members `study estimate` measures per grid corner (each is a full member: creation,
/// shear, response).
pub const SAMPLES_MAX: u64 = 10_000;
/// Most array tasks a study is split into (as many as it may have members per ensemble).
pub const TASKS_MAX: usize = 1_000_000;
/// Most cores a cost projection is made for.
pub const CORES_MAX: usize = 10_000_000;

/// `--potential`: the pair potential by name (`harmonic` or `hertzian`).
pub fn potential(s: &str) -> Result<jamkit_core::Potential, String> {
    s.trim()
        .parse()
        .map_err(|e: jamkit_core::UnknownName| e.to_string())
}

/// A shear boundary condition by name (`jamkit_sim::Boundary`); an unknown name is refused
/// with the list of valid ones.
pub fn boundary(s: &str) -> Result<jamkit_sim::Boundary, String> {
    s.trim()
        .parse()
        .map_err(|e: jamkit_core::UnknownName| e.to_string())
}

fn integer(s: &str) -> Result<u128, String> {
    let t = s.trim();
    if t.starts_with('-') {
        return Err(format!("`{t}` is negative"));
    }
    t.strip_prefix('+')
        .unwrap_or(t)
        .parse::<u128>()
        .map_err(|_| format!("`{t}` is not a whole number"))
}

fn in_range(s: &str, lo: u128, hi: u128) -> Result<u128, String> {
    let v = integer(s).map_err(|e| format!("{e}; must be a whole number from {lo} to {hi}"))?;
    if v < lo || v > hi {
        return Err(format!("{v} is out of range; must be from {lo} to {hi}"));
    }
    Ok(v)
}

/// N: even, from [`N_MIN`] to [`N_MAX`].
pub fn disks(s: &str) -> Result<usize, String> {
    let v = in_range(s, N_MIN as u128, N_MAX as u128)? as usize;
    if !v.is_multiple_of(2) {
        return Err(format!(
            "{v} is odd; N must be even (half small, half large disks)"
        ));
    }
    Ok(v)
}

/// A packing count, 1 to [`COUNT_MAX`].
pub fn count(s: &str) -> Result<u64, String> {
    Ok(in_range(s, 1, COUNT_MAX as u128)? as u64)
}

/// A member index, 0 to [`INDEX_MAX`].
pub fn index(s: &str) -> Result<u64, String> {
    Ok(in_range(s, 0, INDEX_MAX as u128)? as u64)
}

/// A seed: any whole number that fits in 64 bits.
pub fn seed(s: &str) -> Result<u64, String> {
    Ok(in_range(s, 0, u64::MAX as u128)? as u64)
}

/// A number of contact changes, 0 to [`CHANGES_MAX`].
pub fn changes(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 0, CHANGES_MAX as u128)? as usize)
}

/// A number of fixed strain steps, 1 to [`STEPS_MAX`].
pub fn steps(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 1, STEPS_MAX as u128)? as usize)
}

/// A number of threads, 1 to [`THREADS_MAX`].
pub fn threads(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 1, THREADS_MAX as u128)? as usize)
}

/// Members measured per grid corner by `study estimate`, 1 to [`SAMPLES_MAX`].
pub fn samples(s: &str) -> Result<u64, String> {
    Ok(in_range(s, 1, SAMPLES_MAX as u128)? as u64)
}

/// The largest N `study estimate` measures, [`N_MIN`] to [`N_MAX`] (a cap: odd is fine).
pub fn max_n(s: &str) -> Result<usize, String> {
    Ok(in_range(s, N_MIN as u128, N_MAX as u128)? as usize)
}

/// A number of array tasks, 1 to [`TASKS_MAX`].
pub fn tasks(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 1, TASKS_MAX as u128)? as usize)
}

/// An array task's number, 0 to [`TASKS_MAX`] − 1 (below `--tasks`, checked by the study).
pub fn task(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 0, TASKS_MAX as u128 - 1)? as usize)
}

/// A number of cores, 1 to [`CORES_MAX`].
pub fn cores(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 1, CORES_MAX as u128)? as usize)
}

/// An iteration budget, 1 to [`MAX_ITER_MAX`].
pub fn max_iter(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 1, MAX_ITER_MAX as u128)? as usize)
}

/// A block index of a reference file, 0 to 10^9.
pub fn block(s: &str) -> Result<usize, String> {
    Ok(in_range(s, 0, 1_000_000_000)? as usize)
}

/// A repeat count for benchmarks, 1 to 1000.
pub fn repeat(s: &str) -> Result<u64, String> {
    Ok(in_range(s, 1, 1000)? as u64)
}

fn finite(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let v: f64 = t.parse().map_err(|_| format!("`{t}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{t}` is not finite"));
    }
    Ok(v)
}

/// A number for messages: plain from 1e-3 to 1e6, scientific otherwise.
fn g(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// A finite number in the closed range [lo, hi]; `open_lo` excludes lo itself.
fn real_in(s: &str, lo: f64, hi: f64, open_lo: bool) -> Result<f64, String> {
    let v = finite(s)?;
    let below = if open_lo { v <= lo } else { v < lo };
    if below || v > hi {
        let l = if open_lo { "(" } else { "[" };
        let hi = if hi == f64::MAX {
            "∞)".to_string()
        } else {
            format!("{}]", g(hi))
        };
        return Err(format!(
            "{} is out of range; must lie in {l}{}, {hi}",
            g(v),
            g(lo)
        ));
    }
    Ok(v)
}

/// A target pressure P0 (k), within the creation's range
/// [`jamkit_sim::create::P0_MIN`, `jamkit_sim::create::P0_MAX`].
pub fn pressure(s: &str) -> Result<f64, String> {
    use jamkit_sim::create::{P0_MAX, P0_MIN};
    real_in(s, P0_MIN, P0_MAX, false).map_err(|e| {
        format!("{e} (below, f64 cannot resolve the overlaps; above, harmonic disks overlap beyond the model)")
    })
}

/// The first pressure of the ladder protocol (k): within the model's pressure range, like
/// P0 (above it the compressed box would be smaller than the interaction range; that it
/// must not lie below P0 is checked with `--pressure`).
pub fn ladder_start(s: &str) -> Result<f64, String> {
    use jamkit_sim::create::{P0_MAX, P0_MIN};
    real_in(s, P0_MIN, P0_MAX, false)
        .map_err(|e| format!("{e} (the model's pressure range, as for --pressure)"))
}

/// A non-negative finite number.
pub fn non_negative(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, f64::MAX, false)
}

/// A strain: positive, at most 10 (in the units of the option; the schedule's and the
/// stepping's strains are small, and larger tilts leave the box conventions' tested range).
pub fn strain(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, 10.0, true)
}

/// A step factor of the contact-change schedule: above 1, at most 1000.
pub fn factor(s: &str) -> Result<f64, String> {
    real_in(s, 1.0, 1000.0, true)
}

/// A relative tolerance: in (0, 1].
pub fn tolerance(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, 1.0, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_name_the_rule() {
        assert_eq!(disks("16"), Ok(16));
        assert!(disks("-16").unwrap_err().contains("negative"));
        assert!(disks("15").unwrap_err().contains("odd"));
        assert!(disks("4").unwrap_err().contains("from 10"));
        assert!(disks("1000000000").unwrap_err().contains("out of range"));
        assert!(count("0").is_err());
        assert!(count("1000000000000").is_err());
        assert_eq!(index("0"), Ok(0));
        assert!(changes("-1").unwrap_err().contains("negative"));
        assert!(steps("1000000000").is_err());
        assert!(seed("18446744073709551616").is_err());
        assert_eq!(seed("18446744073709551615"), Ok(u64::MAX));
        assert!(count("1.5").unwrap_err().contains("whole number"));
        assert_eq!(samples("2"), Ok(2));
        for v in ["0", "100000000000", "18446744073709551615"] {
            assert!(samples(v).unwrap_err().contains("from 1 to 10000"), "{v}");
        }
        assert!(max_n("0").unwrap_err().contains("from 10"));
        assert_eq!(max_n("127"), Ok(127));
        assert!(threads("0").is_err() && threads("4097").is_err());
        assert!(tasks("0").is_err());
        assert_eq!(task("0"), Ok(0));
        assert!(cores("0").is_err());
    }

    #[test]
    fn the_ladder_starts_within_the_model_range() {
        assert_eq!(ladder_start("1e-3"), Ok(1e-3));
        for v in ["10", "0.5", "0", "-1e-4", "1e-12"] {
            let e = ladder_start(v).unwrap_err();
            assert!(
                e.contains("out of range") && e.contains("pressure range"),
                "{v}: {e}"
            );
        }
    }

    #[test]
    fn reals_name_the_range() {
        assert_eq!(strain("1e-3"), Ok(1e-3));
        assert!(strain("0").is_err());
        assert!(strain("nan").unwrap_err().contains("not finite"));
        assert!(strain("inf").is_err());
        assert!(strain("-0.01").unwrap_err().contains("out of range"));
        assert!(factor("1").is_err());
        assert_eq!(non_negative("0"), Ok(0.0));
        assert!(tolerance("2").is_err());
    }
}
