//! `jamkit convert IN OUT --to reference|jamkit [--block K]`: translate a packing between
//! jamkit's own format and the reference code's format.
//!
//! To the reference format the header's `P` is the pressure measured here (k); to the jamkit
//! format the source file and block are recorded as provenance. Output is written atomically.

use crate::info::{load, neighbours};
use jamkit_core::{evaluate, Observables};
use jamkit_io::{write_jamkit, write_reference, JamkitPacking, Metadata, ReferencePacking};
use std::path::PathBuf;

/// Target format of `jamkit convert`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Target {
    /// The reference code's text format (Cartesian positions, 20 digits).
    Reference,
    /// jamkit's own format (`jamkit-packing 1`, fractional coordinates, lossless).
    Jamkit,
}

/// Arguments of `jamkit convert`.
#[derive(clap::Args)]
pub struct Args {
    /// Input packing file (either format, detected from the content).
    pub input: PathBuf,
    /// Output file (replaced atomically).
    pub output: PathBuf,
    /// Output format.
    #[arg(long)]
    pub to: Target,
    /// Block of a multi-block reference input (0-based).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::block)]
    pub block: Option<usize>,
}

/// Run `jamkit convert`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let loaded = load(&args.input, args.block)?;
    // the checks every command applies (box size, coincident particles), whatever the target
    let nl = neighbours(&args.input, &loaded.packing)?;
    match args.to {
        Target::Reference => {
            let p = &loaded.packing;
            let pot = loaded.potential(&args.input, None)?;
            let pressure = Observables::from_evaluation(p, &evaluate(p, &nl, &pot)).pressure;
            write_reference(
                &args.output,
                &ReferencePacking::new(loaded.packing, pressure),
            )?;
        }
        Target::Jamkit => {
            let mut meta = loaded.meta.unwrap_or_else(|| Metadata {
                created_by: Some(jamkit_study::created_by("convert")),
                ..Default::default()
            });
            // a file converted twice records only its latest source
            meta.extra
                .retain(|(k, _)| k != "converted_from" && k != "converted_block");
            meta.extra
                .push(("converted_from".into(), args.input.display().to_string()));
            if let Some(b) = loaded.block {
                meta.extra.push(("converted_block".into(), b.to_string()));
            }
            write_jamkit(
                &args.output,
                &JamkitPacking {
                    packing: loaded.packing,
                    meta,
                },
            )?;
        }
    }
    Ok(())
}
