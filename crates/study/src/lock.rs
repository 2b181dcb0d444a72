//! Who runs which task of a study directory: an advisory lock per task, so that two processes
//! never run the same members into one directory.
//!
//! Task I of C holds an exclusive OS file lock (`flock` on Unix, through
//! [`std::fs::File::try_lock`]) on `locks/t{I}of{C}.lock` while it runs; the file holds its
//! holder's pid, host and start time. Tasks of one split (different I, same C) hold different
//! files and run side by side. A second process for a task that is held, or a task of another
//! split (another C: its members overlap the running ones) while a task of a split is held, is
//! refused at once, naming the holder. The checks and the taking of a lock happen under
//! `locks/study.lock`, held exclusively for a moment, so that two processes starting together
//! see each other. The operating system releases a lock when its process ends however it ends
//! (`kill -9` included), so a lock is never stale: a lock file left behind is only a name.

use crate::StudyError;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Subdirectory of a study directory holding the lock files.
pub const LOCKS_DIR: &str = "locks";

/// A task's lock, held until dropped.
#[derive(Debug)]
pub struct TaskLock {
    _file: File,
    path: PathBuf,
}

impl TaskLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn open(path: &Path) -> Result<File, StudyError> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|cause| {
            jamkit_io::IoError::Write {
                path: path.to_owned(),
                cause,
            }
            .into()
        })
}

fn lock_error(path: &Path, cause: std::io::Error) -> StudyError {
    jamkit_io::IoError::Write {
        path: path.to_owned(),
        cause: std::io::Error::new(cause.kind(), format!("cannot lock: {cause}")),
    }
    .into()
}

/// Whether the lock of `file` is free; if it is, it is taken (and kept while `file` lives).
fn try_take(file: &File, path: &Path) -> Result<bool, StudyError> {
    match file.try_lock() {
        Ok(()) => Ok(true),
        Err(TryLockError::WouldBlock) => Ok(false),
        Err(TryLockError::Error(e)) => Err(lock_error(path, e)),
    }
}

/// The holder line a lock file holds ("unknown holder" if it cannot be read).
fn holder(file: &mut File) -> String {
    let mut s = String::new();
    let _ = file.rewind().and_then(|()| file.read_to_string(&mut s));
    let s = s.trim();
    if s.is_empty() {
        "an unknown holder".into()
    } else {
        s.to_owned()
    }
}

/// The lock file of task `task` of `tasks`.
fn task_file(tasks: usize, task: usize) -> String {
    format!("t{task:05}of{tasks:05}.lock")
}

/// The split (C) of a task lock file's name `t{I}of{C}.lock`.
fn split_of(name: &str) -> Option<usize> {
    let rest = name.strip_prefix('t')?.strip_suffix(".lock")?;
    let (i, c) = rest.split_once("of")?;
    i.parse::<usize>().ok()?;
    c.parse().ok()
}

/// A UTC time `YYYY-MM-DD hh:mm:ss UTC` of seconds since the Unix epoch.
fn utc(secs: u64) -> String {
    // days to civil date (H. Hinnant's algorithm, proleptic Gregorian)
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Take the lock of task `task` of `tasks` in study directory `dir` (which must exist), or
/// refuse (a [`StudyError::Conflict`] naming the holder) if that task, or a task of another
/// split, is being run by another process (see the module docs).
pub fn lock_task(dir: &Path, tasks: usize, task: usize) -> Result<TaskLock, StudyError> {
    let locks = dir.join(LOCKS_DIR);
    std::fs::create_dir_all(&locks).map_err(|cause| jamkit_io::IoError::Write {
        path: locks.clone(),
        cause,
    })?;
    let guard_path = locks.join("study.lock");
    let guard = open(&guard_path)?;
    // held for a few file operations only
    guard.lock().map_err(|e| lock_error(&guard_path, e))?;
    let path = locks.join(task_file(tasks, task));
    let mut file = open(&path)?;
    if !try_take(&file, &path)? {
        return Err(StudyError::Conflict(format!(
            "{} is in use by {} (lock {}); wait for it to end, or run another task",
            dir.display(),
            holder(&mut file),
            path.display()
        )));
    }
    // a task of another split would run some of the same members
    let entries = std::fs::read_dir(&locks).map_err(|cause| jamkit_io::IoError::Read {
        path: locks.clone(),
        cause,
    })?;
    for e in entries {
        let e = e.map_err(|cause| jamkit_io::IoError::Read {
            path: locks.clone(),
            cause,
        })?;
        let name = e.file_name().to_string_lossy().into_owned();
        if split_of(&name).is_none_or(|c| c == tasks) {
            continue;
        }
        let other_path = e.path();
        let mut other = open(&other_path)?;
        if !try_take(&other, &other_path)? {
            return Err(StudyError::Conflict(format!(
                "{} is in use by a task of another split: {} (lock {}); a task of --tasks {tasks} would run some of its members; wait for it to end",
                dir.display(),
                holder(&mut other),
                other_path.display()
            )));
        }
        // released when `other` is dropped, still under the guard
    }
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let line = format!(
        "pid {} on host {} since {} (task {task} of {tasks})\n",
        std::process::id(),
        jamkit_io::host_tag(),
        utc(since)
    );
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| file.write_all(line.as_bytes()))
        .and_then(|()| file.flush())
        .map_err(|cause| jamkit_io::IoError::Write {
            path: path.clone(),
            cause,
        })?;
    drop(guard);
    Ok(TaskLock { _file: file, path })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_are_the_civil_calendar() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        // 2000-02-29 12:34:56 UTC (a leap day of a century divisible by 400)
        assert_eq!(utc(951_827_696), "2000-02-29 12:34:56 UTC");
        assert_eq!(utc(1_798_761_599), "2026-12-31 23:59:59 UTC");
    }

    #[test]
    fn lock_file_names_give_their_split() {
        assert_eq!(split_of(&task_file(3, 1)), Some(3));
        assert_eq!(split_of("study.lock"), None);
        assert_eq!(split_of("t1ofx.lock"), None);
    }

    #[test]
    fn a_held_task_is_refused_naming_its_holder_and_other_tasks_of_the_split_run() {
        let dir = std::env::temp_dir().join(format!("jamkit-lock-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let held = lock_task(&dir, 2, 0).unwrap();
        // flock locks belong to the open file: a second open in this process is refused too
        let e = lock_task(&dir, 2, 0).unwrap_err().to_string();
        assert!(
            e.contains("is in use")
                && e.contains(&format!("pid {}", std::process::id()))
                && e.contains("task 0 of 2"),
            "{e}"
        );
        let side = lock_task(&dir, 2, 1).unwrap();
        let e = lock_task(&dir, 3, 0).unwrap_err().to_string();
        assert!(e.contains("another split") && e.contains("of 2"), "{e}");
        drop((held, side));
        // released: another split may run now
        lock_task(&dir, 3, 0).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
