//! The error type of every reader and writer in this crate.
//!
//! Parse errors carry the file name (or `<string>` for in-memory text), the 1-based line
//! number and a sentence saying what is wrong, and display as `file:line: message`, the form
//! compilers use, so editors and terminals can jump to the spot. Underlying causes (the
//! operating system's or the csv crate's error) are part of the message, not a separate
//! `source()`, so that an error chain printer shows each reason once.

use std::path::PathBuf;
use thiserror::Error;

/// Anything that can go wrong reading or writing a file of this crate's formats.
#[derive(Debug, Error)]
pub enum IoError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {cause}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        cause: std::io::Error,
    },
    /// The file could not be created, written or renamed into place.
    #[error("cannot write {}: {cause}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        cause: std::io::Error,
    },
    /// The text is not valid in its format.
    #[error("{file}:{line}: {message}")]
    Parse {
        /// File name as given by the caller (`<string>` for in-memory text).
        file: String,
        /// 1-based line number of the offending line (the last line + 1 for a missing end).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file is not UTF-8 text (a binary file, or another encoding).
    #[error("{file}:{line}: not UTF-8 text (first invalid byte at byte offset {offset}); packing files are plain UTF-8 text")]
    Encoding {
        /// The file.
        file: String,
        /// 1-based line of the first invalid byte.
        line: usize,
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
    /// The data parsed but do not form a valid packing (for example a non-positive box edge).
    #[error("{file}: {cause}")]
    Invalid {
        /// File name as given by the caller.
        file: String,
        /// The core crate's reason.
        cause: jamkit_core::CoreError,
    },
    /// A value cannot be written in the requested format (for example a metadata value
    /// containing a line break, or a box with Lxy ≠ 0).
    #[error("cannot write {what}: {message}")]
    Unwritable {
        /// What was being written.
        what: String,
        /// Why it cannot be represented.
        message: String,
    },
    /// Writing or reading a CSV table failed.
    #[error("table {}: {cause}", path.display())]
    Csv {
        /// The table file.
        path: PathBuf,
        /// The csv crate's reason.
        cause: csv::Error,
    },
    /// Appending to an existing table whose header differs from the rows being written.
    #[error("table {}: existing header `{found}` differs from the rows' header `{expected}`", path.display())]
    HeaderMismatch {
        /// The table file.
        path: PathBuf,
        /// The header the rows would have.
        expected: String,
        /// The first line of the existing file.
        found: String,
    },
    /// A Parquet table is unreadable, truncated, of another schema version or table, or has a
    /// missing or mistyped column.
    #[error("table {file}: {message}")]
    Table {
        /// The table file.
        file: String,
        /// What is wrong (naming the column where one is at fault).
        message: String,
    },
}

impl IoError {
    /// A parse error at `line` of `file`.
    pub(crate) fn parse(file: &str, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            file: file.to_owned(),
            line,
            message: message.into(),
        }
    }
}
