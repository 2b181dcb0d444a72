//! Small helpers shared by the text formats: number parsing with located errors, and
//! atomic file replacement.

use crate::IoError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// What [`write_atomic`] puts between the target's name and the writer's identity:
/// `.{name}.jamkit-tmp-{host}-{pid}-{counter}`.
const TMP_TAG: &str = ".jamkit-tmp-";

/// A temporary file older than this is stale whoever wrote it (a write takes milliseconds).
const STALE_AGE: std::time::Duration = std::time::Duration::from_secs(3600);

/// This machine's host name, reduced to characters safe in a file name (`host` if unknown):
/// the tag that [`write_atomic`]'s temporary files carry.
pub fn host_tag() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let tag: String = name
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(32)
        .collect();
    if tag.is_empty() {
        "host".into()
    } else {
        tag
    }
}

/// Whether process `pid` on this machine is alive and could be a writer of ours (Linux:
/// `/proc/PID` exists and is this same program; elsewhere: assume alive).
fn writer_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc_dir = Path::new("/proc");
    if !proc_dir.join("self").exists() {
        return true;
    }
    let exe = |p: &Path| std::fs::read_link(p.join("exe")).ok();
    match (
        exe(&proc_dir.join(pid.to_string())),
        exe(&proc_dir.join("self")),
    ) {
        (Some(theirs), Some(ours)) => theirs == ours,
        // a live process we may not inspect: leave its files alone
        _ => proc_dir.join(pid.to_string()).exists(),
    }
}

/// Remove the temporary files [`write_atomic`] left in `dir` when a run was killed between
/// writing and renaming: those written on this machine by a process that no longer runs, and
/// any older than an hour. Other files are never touched. Returns the paths removed.
pub fn remove_stale_temps(dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    let err = |cause| IoError::Read {
        path: dir.to_owned(),
        cause,
    };
    let host = host_tag();
    let mut removed = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(err)? {
        let entry = entry.map_err(err)?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with('.') {
            continue;
        }
        let Some(pos) = name.rfind(TMP_TAG) else {
            continue;
        };
        // host-pid-counter; the host tag holds no '-'
        let id: Vec<&str> = name[pos + TMP_TAG.len()..].split('-').collect();
        let [h, pid, counter] = id[..] else { continue };
        let (Ok(pid), Ok(_)) = (pid.parse::<u32>(), counter.parse::<u64>()) else {
            continue;
        };
        let old = entry
            .metadata()
            .ok()
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > STALE_AGE);
        if old || (h == host && !writer_alive(pid)) {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => removed.push(path),
                // another cleaner got there first
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(cause) => return Err(IoError::Write { path, cause }),
            }
        }
    }
    Ok(removed)
}

/// Parse one finite f64 token; `what` names the quantity in the error message.
/// Rust's `str::parse::<f64>` rounds correctly for any number of digits, so the reference
/// code's 20-digit long-double output lands on the nearest f64.
pub(crate) fn number(token: &str, file: &str, line: usize, what: &str) -> Result<f64, IoError> {
    let t = token.trim();
    let v: f64 = t.parse().map_err(|_| {
        IoError::parse(file, line, format!("{what}: `{}` is not a number", clip(t)))
    })?;
    if !v.is_finite() {
        return Err(IoError::parse(
            file,
            line,
            format!("{what}: `{}` is not finite", clip(t)),
        ));
    }
    Ok(v)
}

/// At most 40 characters of a token, for error messages (a corrupt file may hold a line of
/// megabytes).
pub(crate) fn clip(t: &str) -> String {
    let mut c: String = t.chars().take(40).collect();
    if c.len() < t.len() {
        c.push('…');
    }
    c
}

/// Parse a particle count N ≥ 2.
pub(crate) fn count(token: &str, file: &str, line: usize) -> Result<usize, IoError> {
    let t = token.trim();
    let n: usize = t.parse().map_err(|_| {
        IoError::parse(
            file,
            line,
            format!("particle count `{}` is not a non-negative integer", clip(t)),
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

/// Text without a leading UTF-8 byte-order mark (some editors write one).
pub(crate) fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Read a whole text file, mapping failures to [`IoError::Read`] and text that is not UTF-8
/// to an [`IoError::Encoding`] naming the line of the first bad byte.
pub(crate) fn read_text(path: &Path) -> Result<String, IoError> {
    let bytes = std::fs::read(path).map_err(|cause| IoError::Read {
        path: path.to_owned(),
        cause,
    })?;
    String::from_utf8(bytes).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = valid.iter().filter(|&&b| b == b'\n').count() + 1;
        IoError::Encoding {
            file: display_name(path),
            line,
            offset: valid.len(),
        }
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
    // host, process id and a per-process counter keep concurrent writers apart and tell
    // [`remove_stale_temps`] whose file it is
    let unique = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    tmp_name.push(format!(
        "{TMP_TAG}{}-{}-{unique}",
        host_tag(),
        std::process::id()
    ));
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
