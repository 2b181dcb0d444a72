//! Hessian entries of the pair energy (filled in by the linear-response work).
