//! Helpers shared by the integration tests.

pub mod event_compare;
