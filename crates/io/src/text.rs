//! Small helpers shared by the text formats: number parsing with located errors, line-end
//! checks, far coordinates brought back into the box (for the tools), and atomic file
//! replacement (which never replaces anything but a regular file).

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

/// Refuse a text whose lines end in a bare carriage return (classic Mac OS line ends, or a
/// file mangled in transfer): Rust's line splitting, like every reader's, knows only LF and
/// CR LF, and such a file would read as one line holding the whole file. The error names the
/// line of the first bare CR.
pub(crate) fn check_line_ends(text: &str, file: &str) -> Result<(), IoError> {
    let bytes = text.as_bytes();
    let Some(k) = (0..bytes.len()).find(|&k| bytes[k] == b'\r' && bytes.get(k + 1) != Some(&b'\n'))
    else {
        return Ok(());
    };
    let line = bytes[..k].iter().filter(|&&b| b == b'\n').count() + 1;
    Err(IoError::parse(
        file,
        line,
        "bare CR line endings (a carriage return not followed by a line feed); packing files end their lines with LF or CR LF: convert it, e.g. with `tr '\\r' '\\n'`",
    ))
}

/// Coordinates (fractional) more than this far outside [0, 1) are brought back into the box
/// by [`wrap_far`].
const WRAP_BEYOND: f64 = 1.0;

/// Fractional coordinates beyond which a position carries no precision in the box: such a
/// coordinate is left as it is by [`wrap_far`] (the tools refuse it, naming the particle).
const MAX_FRAC: f64 = 1e6;

/// Bring fractional coordinates lying more than a box length outside [0, 1) back into
/// [0, 1) (by whole box lengths: the same periodic image), as the command-line tools do with
/// every packing they read (the readers themselves are lossless). A coordinate far away
/// keeps only the precision of its magnitude (at 1e5 boxes ~1e-11 of a box), and every
/// later step of a computation would lose as much again, so relaxations no longer converge;
/// wrapped once after reading, the position is as precise as the file allows from then on.
/// Coordinates within one box length of the box, which jamkit's own writers produce
/// (relaxations move particles across the boundary without wrapping them), are kept bit for
/// bit, so a packing written by jamkit, and every reference packing (all in [0, 1)), is
/// used exactly as stored; so are those beyond 10^6 boxes (`MAX_FRAC`), which have no
/// precision left to keep (the tools refuse them).
pub fn wrap_far(frac: &mut [[f64; 2]]) {
    for s in frac.iter_mut().flat_map(|s| s.iter_mut()) {
        if (*s < -WRAP_BEYOND || *s >= 1.0 + WRAP_BEYOND) && s.abs() <= MAX_FRAC {
            *s -= s.floor();
            // floor can leave exactly 1.0 through rounding
            if *s >= 1.0 {
                *s -= 1.0;
            }
        }
    }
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

/// What kind of file system object a non-regular file is, for messages.
fn kind_of(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a named pipe (FIFO)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// The file that replacing `path` by a new file writes: `path` itself when it does not exist
/// or is a regular file, the regular file a symbolic link points to (so the link stays a
/// link). Anything else — a device such as `/dev/null`, a named pipe, a socket, a directory,
/// a link to one of those or a dangling link — is refused with an error of kind
/// `InvalidInput` naming what it is: replacing it by renaming a temporary file over it would
/// destroy it (as root, `/dev/null` would become a regular file), so every writer of this
/// crate that replaces or appends to a file checks its target here first.
pub fn replace_target(path: &Path) -> std::io::Result<PathBuf> {
    let refuse = |what: &str| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("the existing target is {what}; jamkit replaces output files atomically and writes only regular files, so give the path of a regular file or a new one"),
        )
    };
    let meta = match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(path.to_owned()),
        Err(e) => return Err(e),
        Ok(m) => m,
    };
    if meta.is_file() {
        return Ok(path.to_owned());
    }
    if !meta.file_type().is_symlink() {
        return Err(refuse(kind_of(meta.file_type())));
    }
    match std::fs::metadata(path) {
        Ok(t) if t.is_file() => std::fs::canonicalize(path),
        Ok(t) => Err(refuse(&format!(
            "a symbolic link to {}",
            kind_of(t.file_type())
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Err(refuse("a symbolic link to a missing file"))
        }
        Err(e) => Err(e),
    }
}

/// Replace `path` by `contents` atomically: write a temporary file in the same directory,
/// flush it to disk, then rename it over `path`. A run killed at any moment leaves either
/// the old file or the new one, never a truncated file (rename is atomic on POSIX file
/// systems within one directory). Only a regular file is replaced, through a symbolic link
/// if `path` is one ([`replace_target`]); any other existing target is refused
/// ([`IoError::Write`]) and left as it is.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    let err = |cause| IoError::Write {
        path: path.to_owned(),
        cause,
    };
    let path = &replace_target(path).map_err(err)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("jamkit-text-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[cfg(unix)]
    #[test]
    fn a_named_pipe_is_refused_and_left_in_place() {
        use std::os::unix::fs::FileTypeExt;
        let dir = scratch("fifo");
        let fifo = dir.join("target");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("mkfifo unavailable; skipped");
            return;
        }
        let e = write_atomic(&fifo, b"x").unwrap_err().to_string();
        assert!(
            e.contains("named pipe (FIFO)") && e.contains("target"),
            "{e}"
        );
        let e = crate::CsvAppender::open(&fifo).err().unwrap().to_string();
        assert!(e.contains("named pipe"), "{e}");
        // still a FIFO, and no temporary left behind
        let t = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(t.is_fifo());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // a link to it is refused too
        let link = dir.join("link");
        std::os::unix::fs::symlink(&fifo, &link).unwrap();
        let e = write_atomic(&link, b"x").unwrap_err().to_string();
        assert!(e.contains("symbolic link to a named pipe"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_link_to_a_regular_file_is_written_through() {
        let dir = scratch("link");
        let real = dir.join("real.txt");
        std::fs::write(&real, "old").unwrap();
        let link = dir.join("link.txt");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        let dangling = dir.join("dangling");
        std::os::unix::fs::symlink(dir.join("missing"), &dangling).unwrap();
        let e = write_atomic(&dangling, b"x").unwrap_err().to_string();
        assert!(e.contains("link to a missing file"), "{e}");
        // a directory is named as one; new files and regular files are written
        let e = write_atomic(&dir, b"x").unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        write_atomic(&dir.join("new.txt"), b"1").unwrap();
        write_atomic(&dir.join("new.txt"), b"2").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("new.txt")).unwrap(), "2");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bare_cr_line_ends_are_named_with_their_line() {
        assert!(check_line_ends("a\nb\r\nc\n", "f").is_ok());
        let e = check_line_ends("a\nb\rc\r", "f").unwrap_err().to_string();
        assert!(e.starts_with("f:2: bare CR line endings"), "{e}");
    }

    #[test]
    fn only_far_coordinates_are_wrapped() {
        // within a box length of the box: kept bit for bit
        let near = [[-0.999, 1.999], [-1e-17, 0.5], [1.0, 0.0]];
        let mut v = near;
        wrap_far(&mut v);
        assert_eq!(v, near);
        let mut far = [[1e5 + 0.25, -3.75], [2.0, -1.5], [1e300, -2e6]];
        wrap_far(&mut far);
        assert_eq!(far[0][0], (1e5 + 0.25) - 1e5);
        assert_eq!(far[0][1], 0.25);
        assert_eq!(far[1], [0.0, 0.5]);
        // beyond MAX_FRAC boxes: no precision to keep, left for the tools to refuse
        assert_eq!(far[2], [1e300, -2e6]);
        for s in far[..2].iter().flatten() {
            assert!((0.0..1.0).contains(s));
        }
    }
}
