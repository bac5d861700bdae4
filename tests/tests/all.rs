//! All cross-crate tests, one binary.
