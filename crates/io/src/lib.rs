//! # jamkit-io
//!
//! File formats of jamkit:
//! * [`native`]: our own packing snapshots (`jamkit-packing 1`, lossless, versioned, written
//!   atomically);
//! * [`reference`](mod@reference): the text format of the reference code (JamBashBulk), read and written so
//!   that published data sets interoperate;
//! * [`table`]: appendable CSV tables of summary rows;
//! * [`tables`]: a study's results as tidy Parquet tables (row types, writer, reader; schema
//!   in `crates/io/TABLES.md`);
//! * [`stop`]: test-only stop points after a result is stored (`JAMKIT_TEST_ABORT_AFTER`,
//!   `JAMKIT_TEST_PAUSE_AFTER`), for deterministic kill-and-resume tests.
//!
//! Units follow jamkit-core: lengths in small radii R_s, pressures and stresses in k.
//! Every parse error names the file, the line and what is wrong ([`IoError`]); no input
//! makes a reader panic.
//!
//! ```
//! use jamkit_io::{format_jamkit, parse_jamkit, JamkitPacking, Metadata};
//! use jamkit_core::{Cell, Packing};
//! let packing = Packing::new(Cell::new(10.0, 0.5, 10.0)?, vec![[0.1, 0.2], [0.4, 0.6]], vec![1.0, 1.4], 1e-3)?;
//! let file = JamkitPacking { packing, meta: Metadata { seed: Some(7), ..Default::default() } };
//! let text = format_jamkit(&file)?;
//! assert_eq!(parse_jamkit(&text, "example")?, file);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod error;
pub mod native;
pub mod reference;
pub mod stop;
pub mod table;
pub mod tables;
mod text;

pub use error::IoError;
pub use native::{
    format_jamkit, parse_jamkit, potential_of, read_jamkit, write_jamkit, JamkitPacking, Metadata,
};
pub use reference::{
    format_reference_block, parse_reference, parse_reference_all, read_reference,
    read_reference_all, write_reference, write_reference_all, ReferenceBlocks, ReferencePacking,
};
pub use table::CsvAppender;
pub use text::{host_tag, remove_stale_temps, replace_target, wrap_far, write_atomic};

use std::path::Path;

/// The packing file formats this crate knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// jamkit's own format ([`native`]).
    Jamkit,
    /// The reference code's format ([`reference`](mod@reference)).
    Reference,
}

impl Format {
    /// Guess the format of a text: ours if the first line that is neither blank nor a
    /// comment starts with the magic word `jamkit-packing` (after a UTF-8 byte-order mark, if
    /// any), the reference format otherwise
    /// (its parser then reports what is wrong).
    pub fn detect(text: &str) -> Self {
        let first = text::strip_bom(text)
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'));
        match first {
            Some(l) if l.starts_with(native::MAGIC) => Self::Jamkit,
            _ => Self::Reference,
        }
    }
}

/// The contents of a packing file of either format.
#[derive(Clone, Debug, PartialEq)]
pub enum PackingFile {
    /// A jamkit file: one packing with provenance.
    Jamkit(JamkitPacking),
    /// A reference file: one block or more (shear runs store one per strain step).
    Reference(Vec<ReferencePacking>),
}

impl PackingFile {
    /// The file's format.
    pub fn format(&self) -> Format {
        match self {
            Self::Jamkit(_) => Format::Jamkit,
            Self::Reference(_) => Format::Reference,
        }
    }

    /// The number of packings the file holds.
    pub fn len(&self) -> usize {
        match self {
            Self::Jamkit(_) => 1,
            Self::Reference(b) => b.len(),
        }
    }

    /// Whether the file holds no packing (never true for a successfully read file).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Read a packing file, detecting its format with [`Format::detect`].
pub fn read_packing_file(path: impl AsRef<Path>) -> Result<PackingFile, IoError> {
    let path = path.as_ref();
    let text = text::read_text(path)?;
    let name = path.display().to_string();
    match Format::detect(&text) {
        Format::Jamkit => Ok(PackingFile::Jamkit(parse_jamkit(&text, &name)?)),
        Format::Reference => {
            let blocks = parse_reference_all(&text, &name)?;
            if blocks.is_empty() {
                return Err(IoError::Parse {
                    file: name,
                    line: 1,
                    message: "no packing found (neither format)".into(),
                });
            }
            Ok(PackingFile::Reference(blocks))
        }
    }
}
