//! Errors of the simulation crate: bad arguments and state that is not finite.

use jamkit_core::CoreError;
use thiserror::Error;

/// Why an algorithm could not run (as opposed to an outcome such as "not converged").
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// An invalid parameter value, naming the parameter.
    #[error("invalid parameter {name} = {value}: {why}")]
    InvalidParameter {
        /// Parameter name as the user knows it.
        name: &'static str,
        /// Its value, formatted.
        value: String,
        /// What a valid value is.
        why: &'static str,
    },
    /// The state handed in is invalid.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// An observer could not record a result (e.g. a file write failed).
    #[error("output failed: {0}")]
    Output(String),
    /// A sparse linear solver could not be set up (assembly or symbolic analysis).
    #[error("linear solver failed: {0}")]
    Solver(String),
}
