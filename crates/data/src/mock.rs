//! Synthetic stand-ins for the real datasets: rendered rooms written in a dataset's exact file
//! formats and folder layout, one per line of a split list. For trying the pipeline,
//! `pano data check` and training scripts without the real data (`pano data synthesize`), and a
//! raw Matterport3D scan for `pano data prepare` ([`matterport_raw`]).

pub mod matterport_raw;

use std::path::Path;

use crate::DataError;
use crate::dataset::{DatasetKind, resolve};
use crate::io::{write_depth, write_rgb, write_through};
use crate::split::read_split;
use crate::synthetic::Scene;

/// Write, for every line of the split list `list`, a rendered `height × 2·height` scene under
/// `data_path` with the RGB and depth files the line names, in the formats `kind` declares
/// (3D60: the un-rotated `_0.0` render that the loader reads). Line `i` gets
/// `Scene::generate(seed, i)`. Existing files are an error before anything is written, unless
/// `overwrite`. Returns the number of samples written.
pub fn write_synthetic_copy(
    kind: DatasetKind,
    data_path: &Path,
    list: &Path,
    height: usize,
    seed: u64,
    overwrite: bool,
) -> Result<usize, DataError> {
    let spec = kind.spec();
    let Some(format) = spec.depth else {
        return Err(DataError::Config(
            "the synthetic dataset has no files to write".into(),
        ));
    };
    let entries = read_split(list)?
        .into_iter()
        .map(|e| resolve(&spec, data_path, list, e))
        .collect::<Result<Vec<_>, _>>()?;
    let existing: Vec<&Path> = entries
        .iter()
        .flat_map(|e| [e.rgb.as_path(), e.depth.as_path()])
        .filter(|p| p.exists())
        .collect();
    if let (false, Some(first)) = (overwrite, existing.first()) {
        return Err(DataError::WouldOverwrite {
            path: first.to_path_buf(),
            count: existing.len(),
        });
    }
    // The leftovers of a copy killed while writing, in each folder this one writes.
    let folders: std::collections::BTreeSet<&Path> = entries
        .iter()
        .flat_map(|e| [e.rgb.parent(), e.depth.parent()])
        .flatten()
        .collect();
    for folder in folders {
        crate::io::remove_stale_temps(folder)?;
    }
    let n = entries.len();
    for (i, e) in entries.into_iter().enumerate() {
        let (rgb, depth) = Scene::generate(seed, i as u64).render(height, 2 * height);
        write_through(&e.rgb, |tmp| write_rgb(tmp, &rgb))?;
        write_through(&e.depth, |tmp| write_depth(tmp, &depth, format))?;
    }
    Ok(n)
}
