//! # jamkit
//!
//! Jammed packings of soft bidisperse disks in a periodic box whose shape and size relax with
//! them (van Deen, Tighe & van Hecke, "Contact Changes of Sheared Systems"): create
//! shear-stabilised packings at a target pressure, shear them quasistatically through their
//! contact changes, predict those changes and the moduli from linear response, and store
//! the results. This crate is the library a script or another crate depends on; it
//! re-exports the workspace's crates ([`core`], [`sim`], [`io`], [`study`]) and adds the few
//! calls a first script needs, with one [`Error`] type for all of them.
//!
//! Units: small radius R_s = 1, spring constant k = 1. Strains are geometric,
//! γ = ΔLyx/Lyy (the shear schedule's default steps are the reference code's Δα = (1 + δ)·γ,
//! named [`StrainUnits::DAlpha`]; every event reports both). Stresses are tension-positive.
//!
//! ```
//! use jamkit::{Boundary, CreateParams, Potential, ShearParams};
//!
//! # fn main() -> Result<(), jamkit::Error> {
//! // one packing of 16 disks at P0 = 1e-3 (master seed 1, member 0), the paper's protocol
//! let made = jamkit::create(&CreateParams::new(16, 1e-3, 1, 0))?;
//! let p = &made.packing;
//! // quasistatic shear at fixed area through its first three contact changes
//! let run = jamkit::shear(p, &ShearParams { changes: 3, boundary: Boundary::FixedArea, ..Default::default() })?;
//! for e in &run.events {
//!     println!("change {}: {} at γ = {:.6e}, G after = {:?}", e.index, e.change.kind, e.after.gamma, e.modulus_after);
//! }
//! assert_eq!(run.events.len(), 3);
//! // linear response of the unstrained packing: G and the predicted first break
//! let r = jamkit::response(p, Potential::Harmonic)?;
//! let first_break = r.first_break.expect("a jammed packing has a first break");
//! println!("G = {:.4e}, first break {:?} at γ = {:.4e}", r.g, first_break.pair, first_break.strain);
//! assert!(r.g > 0.0 && first_break.strain > 0.0);
//! // the packing with its creation record, in jamkit's lossless format
//! let dir = std::env::temp_dir().join(format!("jamkit-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! jamkit::io::write_jamkit(dir.join("p.jamkit"), &made)?;
//! assert_eq!(jamkit::io::read_jamkit(dir.join("p.jamkit"))?.packing, made.packing);
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok(())
//! # }
//! ```

pub use jamkit_core as core;
pub use jamkit_io as io;
pub use jamkit_sim as sim;
pub use jamkit_study as study;

pub use jamkit_core::vocab::{
    Boundary, ChangeKind, Phase, Protocol, SearchMode, Series, StopReason, StrainUnits,
    Termination, UnknownName,
};
pub use jamkit_core::{Cell, Packing, Potential, Real};
pub use jamkit_io::JamkitPacking;
pub use jamkit_sim::create::CreateParams;
pub use jamkit_sim::response::{Response, ResponseParams};
pub use jamkit_sim::shear::{ChangeEvent, ChangeRun, Schedule, ShearParams, StateSummary};

/// Everything that can go wrong in the calls of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad parameters, an invalid state or a failed minimisation.
    #[error(transparent)]
    Sim(#[from] jamkit_sim::SimError),
    /// The linear response could not be computed (for example, the packing is not rigid).
    #[error(transparent)]
    Response(#[from] jamkit_sim::response::ResponseError),
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] jamkit_io::IoError),
    /// An operating-system error (directories and the like).
    #[error(transparent)]
    Os(#[from] std::io::Error),
    /// A study could not be run or read.
    #[error(transparent)]
    Study(#[from] jamkit_study::StudyError),
}

/// Create one packing with `params` (the paper's protocol by default; see
/// [`CreateParams`]), with its file record: seeds, `created_by` and the creation record
/// (iterations, termination, residuals, floor, protocol, potential, wall time) in the
/// header, exactly as `jamkit create` writes it.
pub fn create(params: &CreateParams) -> Result<JamkitPacking, Error> {
    Ok(jamkit_study::member::make_packing(params, "library")?)
}

/// Shear `packing` quasistatically until `params.changes` contact changes are found or the
/// run stops ([`ChangeRun::stop`]); nothing is observed on the way (see
/// [`sim::shear::find_changes`] for an observer of every relaxed step).
pub fn shear(packing: &Packing, params: &ShearParams) -> Result<ChangeRun, Error> {
    Ok(jamkit_sim::shear::find_changes(
        packing,
        params,
        &mut jamkit_sim::shear::NoObserver,
    )?)
}

/// The linear response of `packing` under `potential` with the default parameters: moduli
/// (k), non-affine displacements and per-pair contact-change strains.
pub fn response(packing: &Packing, potential: Potential) -> Result<Response, Error> {
    Ok(jamkit_sim::response::linear_response(
        packing,
        &potential,
        &ResponseParams::default(),
    )?)
}
