//! The `pano` command line.
fn main() {}
