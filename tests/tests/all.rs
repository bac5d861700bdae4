//! All cross-crate tests, one binary (`cargo test --release --workspace` runs it with the rest).

mod configs;
mod data;
mod model;
mod tidy;
