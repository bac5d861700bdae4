//! All cross-crate tests, one binary (`cargo test --release --workspace` runs it with the rest).

mod bad_files;
mod configs;
mod data;
mod model;
mod tidy;
