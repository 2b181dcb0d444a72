//! Small helpers shared by the text formats: number parsing with located errors, and
//! atomic file replacement.

use crate::IoError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Parse one finite f64 token; `what` names the quantity in the error message.
/// Rust's `str::parse::<f64>` rounds correctly for any number of digits, so the reference
/// code's 20-digit long-double output lands on the nearest f64.
pub(crate) fn number(token: &str, file: &str, line: usize, what: &str) -> Result<f64, IoError> {
    let t = token.trim();
    let v: f64 = t
        .parse()
        .map_err(|_| IoError::parse(file, line, format!("{what}: `{t}` is not a number")))?;
    if !v.is_finite() {
        return Err(IoError::parse(
            file,
            line,
            format!("{what}: `{t}` is not finite"),
        ));
    }
    Ok(v)
}

/// Parse a particle count N ≥ 2.
pub(crate) fn count(token: &str, file: &str, line: usize) -> Result<usize, IoError> {
    let t = token.trim();
    let n: usize = t.parse().map_err(|_| {
        IoError::parse(
            file,
            line,
            format!("particle count `{t}` is not a non-negative integer"),
        )
    })?;
    if n < 2 {
        return Err(IoError::parse(
            file,
            line,
            format!("particle count {n}; need at least 2"),
        ));
    }
    Ok(n)
}

/// Read a whole text file, mapping failures to [`IoError::Read`].
pub(crate) fn read_text(path: &Path) -> Result<String, IoError> {
    std::fs::read_to_string(path).map_err(|cause| IoError::Read {
        path: path.to_owned(),
        cause,
    })
}

/// The display name of a path used in parse errors.
pub(crate) fn display_name(path: &Path) -> String {
    path.display().to_string()
}

/// Replace `path` by `contents` atomically: write a temporary file in the same directory,
/// flush it to disk, then rename it over `path`. A run killed at any moment leaves either
/// the old file or the new one, never a truncated file (rename is atomic on POSIX file
/// systems within one directory).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    let err = |cause| IoError::Write {
        path: path.to_owned(),
        cause,
    };
    let file_name = path.file_name().ok_or_else(|| {
        err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "path has no file name",
        ))
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    // process id and a per-process counter keep concurrent writers apart
    let unique = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    tmp_name.push(format!(".tmp{}-{unique}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        // best effort: do not leave the temporary behind; the original error is what matters
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}
