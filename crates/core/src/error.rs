//! Typed errors of the core crate: invalid state handed in by a caller.

use thiserror::Error;

/// An invalid packing, box or argument.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A box edge or tilt is not finite, or an edge is not positive.
    #[error("invalid box: {0}")]
    InvalidCell(String),
    /// Particle data are inconsistent or not finite.
    #[error("invalid packing: {0}")]
    InvalidPacking(String),
    /// The box is too small for the interaction range: a pair could interact with more than
    /// one periodic image.
    #[error("box too small: interaction range {range} exceeds half the box width {half_width}")]
    BoxTooSmall {
        /// Largest contact distance plus skin (units R_s).
        range: f64,
        /// Half the smaller box edge (units R_s).
        half_width: f64,
    },
    /// A non-finite number appeared in a computed state.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
}
