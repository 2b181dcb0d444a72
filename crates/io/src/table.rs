//! Appendable CSV tables of summary rows (one row per packing, per strain step, …).
//!
//! [`CsvAppender`] opens a file for appending. The header (the field names of the row type)
//! is written only when the file is new or empty; appending to an existing file checks that
//! its first line is the same header, so rows of different shapes never mix. Every row is
//! flushed to the operating system as soon as it is written: a long run killed midway keeps
//! every finished row, and a restarted run can append to the same file. Floats are written
//! in shortest round-trip form (the csv crate's formatting), so `pandas.read_csv` recovers
//! the exact values.
//!
//! ```no_run
//! #[derive(serde::Serialize)]
//! struct Row { n: usize, pressure: f64 }
//! let mut t = jamkit_io::CsvAppender::open("summary.csv")?;
//! t.write(&Row { n: 16, pressure: 1e-3 })?;
//! # Ok::<(), jamkit_io::IoError>(())
//! ```

use crate::IoError;
use serde::Serialize;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// A CSV file opened for appending rows of one `Serialize` type.
pub struct CsvAppender {
    path: PathBuf,
    writer: csv::Writer<File>,
    /// First line of the file when it already existed with content; checked on the first row.
    existing_header: Option<String>,
    rows: usize,
}

impl CsvAppender {
    /// Open (or create) `path` for appending. An existing `path` that is not a regular file
    /// (a device, a named pipe, …) is refused ([`crate::replace_target`]).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, IoError> {
        let path = path.as_ref().to_owned();
        crate::replace_target(&path).map_err(|cause| IoError::Write {
            path: path.clone(),
            cause,
        })?;
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|cause| IoError::Write {
                path: path.clone(),
                cause,
            })?;
        let len = file
            .metadata()
            .map_err(|cause| IoError::Read {
                path: path.clone(),
                cause,
            })?
            .len();
        let existing_header = if len > 0 {
            let mut first = String::new();
            let reader = File::open(&path).map_err(|cause| IoError::Read {
                path: path.clone(),
                cause,
            })?;
            BufReader::new(reader)
                .read_line(&mut first)
                .map_err(|cause| IoError::Read {
                    path: path.clone(),
                    cause,
                })?;
            Some(first.trim_end_matches(['\r', '\n']).to_owned())
        } else {
            None
        };
        let writer = csv::WriterBuilder::new()
            .has_headers(existing_header.is_none())
            .from_writer(file);
        Ok(Self {
            path,
            writer,
            existing_header,
            rows: 0,
        })
    }

    /// Append one row and flush it.
    pub fn write<T: Serialize>(&mut self, row: &T) -> Result<(), IoError> {
        let csv_err = |cause| IoError::Csv {
            path: self.path.clone(),
            cause,
        };
        if let Some(found) = self.existing_header.take() {
            let expected = header_of(row).map_err(csv_err)?;
            if expected != found {
                return Err(IoError::HeaderMismatch {
                    path: self.path.clone(),
                    expected,
                    found,
                });
            }
        }
        self.writer.serialize(row).map_err(csv_err)?;
        self.writer.flush().map_err(|cause| IoError::Write {
            path: self.path.clone(),
            cause,
        })?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written through this appender (not counting rows already in the file).
    pub fn rows_written(&self) -> usize {
        self.rows
    }

    /// The table's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The CSV header line a row type produces.
fn header_of<T: Serialize>(row: &T) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(row)?;
    let bytes = w
        .into_inner()
        .map_err(|e| csv::Error::from(e.into_error()))?;
    let text = String::from_utf8_lossy(&bytes);
    Ok(text.lines().next().unwrap_or_default().to_owned())
}
