//! Synthetic stand-ins for the real datasets: rendered rooms written in a dataset's exact file
//! formats and folder layout, one per line of a split list. For trying the pipeline,
//! `pano data check` and training scripts without the real data (`pano data synthesize`). (The
//! raw Matterport3D scan that `pano data prepare` reads in tests is `pano_prepare`'s.)

use std::path::Path;

use crate::dataset::{DatasetKind, resolve};
use crate::io::{write_depth, write_rgb, write_through};
use crate::split::read_split;
use crate::synthetic::Scene;
use crate::{DataError, Rng};

/// The scene seed of the split list named `list_name` (its file name, e.g.
/// `matterport3d_test.txt`) for `seed`: the FNV-1a hash of the name (Fowler, Noll, Vo; 64-bit
/// offset basis and prime) mixed with `seed` by [`Rng`], so lists with different names get
/// different rooms on every line, and a list gets the same rooms wherever it is.
pub fn list_seed(seed: u64, list_name: &str) -> u64 {
    Rng::new(&[seed, fnv1a(list_name)]).next_u64()
}

/// The 64-bit FNV-1a hash of `text`'s bytes.
fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Write, for every line of the split list `list`, a rendered `height × 2·height` scene under
/// `data_path` with the RGB and depth files the line names, in the formats `kind` declares
/// (3D60: the un-rotated `_0.0` render that the loader reads). Line `i` gets
/// `Scene::generate(list_seed(seed, name), i)` with `name` the list's file name, so the train,
/// val and test lists of a copy never share a room. Existing files are an error before anything
/// is written, unless `overwrite`. Returns the number of samples written and the temporary files
/// of earlier copies killed while writing that were removed.
pub fn write_synthetic_copy(
    kind: DatasetKind,
    data_path: &Path,
    list: &Path,
    height: usize,
    seed: u64,
    overwrite: bool,
) -> Result<SyntheticCopy, DataError> {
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
    let stale = folders
        .into_iter()
        .map(crate::io::remove_stale_temps)
        .collect::<Result<Vec<_>, _>>()?;
    let n = entries.len();
    let name = list
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let scene_seed = list_seed(seed, &name);
    for (i, e) in entries.into_iter().enumerate() {
        let (rgb, depth) = Scene::generate(scene_seed, i as u64).render(height, 2 * height);
        write_through(&e.rgb, |tmp| write_rgb(tmp, &rgb))?;
        write_through(&e.depth, |tmp| write_depth(tmp, &depth, format))?;
    }
    Ok(SyntheticCopy { samples: n, stale })
}

/// What [`write_synthetic_copy`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticCopy {
    /// Samples written.
    pub samples: usize,
    /// The temporary files removed, per folder written.
    pub stale: Vec<crate::io::StaleTemps>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The FNV test vectors of Fowler, Noll and Vo (draft-eastlake-fnv, FNV-1a 64-bit).
    #[test]
    fn fnv1a_matches_the_published_vectors() {
        assert_eq!(fnv1a(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a("a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a("foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn lists_of_other_names_get_other_seeds() {
        let seeds = ["m_train.txt", "m_val.txt", "m_test.txt"].map(|n| list_seed(0, n));
        assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2] && seeds[0] != seeds[2]);
        assert_eq!(list_seed(0, "m_val.txt"), seeds[1]);
        assert_ne!(list_seed(1, "m_val.txt"), seeds[1]);
    }
}
