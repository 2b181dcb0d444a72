//! # jamkit-core
//!
//! State and physics kernels for two-dimensional packings of soft frictionless disks in a
//! periodic, deformable box. Nothing here performs I/O or linear algebra: it is plain data
//! ([`Packing`], [`Cell`]) and functions that read it (energy, forces, stress, contacts,
//! rattlers, Hessian entries), and the vocabulary every crate shares ([`vocab`]: boundary
//! conditions, searches, contact-change classes, stop reasons, …, each with one spelling).
//!
//! Conventions (see `ARCHITECTURE.md` and the design guide):
//! * units: small radius R_s = 1, spring constant k = 1, energies k·R_s²;
//! * box: lower-triangular cell, lattice vectors L1 = (Lxx, 0), L2 = (Lyx, Lyy);
//! * positions are stored as fractional coordinates s, with x = h·s, h = [[Lxx, Lyx], [0, Lyy]];
//! * stress is tension-positive: σ_ab = (1/A) Σ_contacts (U'(r)/r) r_a r_b, so P = −(σxx+σyy)/2.
//!
//! ```
//! use jamkit_core::{Cell, Packing, Harmonic, NeighborList, evaluate};
//! let cell = Cell::new(10.0, 0.0, 10.0).unwrap();
//! let p = Packing::new(cell, vec![[0.1, 0.1], [0.29, 0.1]], vec![1.0, 1.0], 1e-3).unwrap();
//! let mut nl = NeighborList::new(0.3);
//! nl.build(&p).unwrap();
//! let e = evaluate(&p, &nl, &Harmonic::default());
//! assert!((e.energy - 0.5 * 0.1f64.powi(2)).abs() < 1e-12);
//! ```

// `!(x <= tol)` is deliberate throughout: it is true for NaN, which must count as failure.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod cell;
pub mod contacts;
pub mod error;
pub mod hessian;
pub mod neighbor;
pub mod observables;
pub mod packing;
pub mod potential;
pub mod vocab;

pub use cell::{Cell, CellInverse};
pub use contacts::{
    contacts, rattler_analysis, rattler_analysis_holding, Contact, RattlerAnalysis,
};
pub use error::CoreError;
pub use hessian::{dof_map, hessian_entries, ContactBlock, HessianEntries, N_STRAIN};
pub use neighbor::{NeighborList, Pair};
pub use observables::{
    evaluate, evaluate_forces_with, evaluate_into, evaluate_with, Evaluation, Observables,
};
pub use packing::Packing;
pub use potential::{Harmonic, Hertzian, PairPotential, Potential};
pub use vocab::{
    Boundary, ChangeKind, Phase, Protocol, SearchMode, Series, StopReason, StrainUnits,
    Termination, UnknownName,
};

/// The scalar type of all physics. Kept in one place so that an extended-precision build
/// remains possible.
pub type Real = f64;

/// Radius of the small disks (units of R_s).
pub const R_SMALL: Real = 1.0;
/// Radius of the large disks (units of R_s); size ratio 1.4 as in the paper.
pub const R_LARGE: Real = 1.4;
