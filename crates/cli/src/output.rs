//! Output paths: every command creates the folder it writes into, after its checks passed.

use std::path::Path;

use anyhow::{Context, Result};

/// Create `dir` and its parents if missing.
pub fn create_folder(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating folder {}", dir.display()))
}

/// Create the folder that will hold the file `path`, if missing.
pub fn create_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(dir) => create_folder(dir),
        None => Ok(()),
    }
}
