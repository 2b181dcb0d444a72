//! # jamkit-sim
//!
//! Algorithms that change a packing's state: energy minimisation (FIRE), the creation of
//! shear-stabilised packings, quasistatic shear with contact-change search, and linear
//! response. Observers (energies, stresses, contacts) come from `jamkit-core`.

// `!(x <= tol)` is deliberate throughout: it is true for NaN, which must count as failure.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod boundary;
pub mod create;
pub mod enthalpy_newton;
pub mod error;
pub mod fire;
pub mod newton;
pub mod response;
pub mod shear;

pub use boundary::Boundary;
pub use error::SimError;
pub use fire::{
    minimize, minimize_boundary, minimize_observed, minimize_until, BoxDirections, BoxMode,
    FireParams, FireStep, Outcome, Residuals, Termination,
};
