//! Shared helpers for the cross-crate tests.

use std::path::Path;

/// Whether the file or folder `path` from `../shared` (the fixtures and split lists kept
/// outside the repository) is there. When it is not, a test skips itself, saying so, except
/// under CI (the `CI` variable set): CI has `../shared`, so a missing file there fails loudly
/// instead of letting the test pass without running.
pub fn shared_exists(path: &Path) -> bool {
    if path.exists() {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing and CI is set: CI must have ../shared",
        path.display()
    );
    eprintln!(
        "skipped: {} is not there (../shared is outside the repository)",
        path.display()
    );
    false
}
