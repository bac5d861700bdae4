//! Helpers shared by the tests and benchmarks of every crate of the workspace, so that each is
//! written once. A dev-dependency only: no library or binary of pano links it.
//!
//! The helpers that run the `pano` binary live beside its tests (`crates/cli/tests/common`),
//! because only that crate's tests know where Cargo built it.

pub use tempfile::TempDir;

/// A fresh temporary folder named `pano-<name>-<random>` (so that a leftover names the test
/// that made it), removed when dropped, also when the test panics.
pub fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pano-{name}-"))
        .tempdir()
        .expect("a temporary folder")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_dir_is_named_after_the_test_and_removed_when_dropped() {
        let dir = temp_dir("testkit-self");
        let path = dir.path().to_path_buf();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        assert!(name.starts_with("pano-testkit-self-"), "{name}");
        assert!(path.is_dir());
        std::fs::write(path.join("f"), b"x").unwrap();
        drop(dir);
        assert!(!path.exists(), "{} left behind", path.display());
    }
}
