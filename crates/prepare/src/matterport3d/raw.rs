//! Where a scan's files are in the official Matterport3D download, in any of its usual layouts:
//! the zips themselves (`<root>/<scan>/<folder>.zip`, as `download_mp.py` saves them, entries
//! `<scan>/<folder>/<file>`), unpacked in the scan folder (`<root>/<scan>/<scan>/<folder>/`),
//! or unpacked at the root (`<root>/<scan>/<folder>/`). A `<root>/v1/scans` below the given
//! root is used as the root.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use crate::PrepareError;
use pano_data::DataError;

/// The folders of a scan that stitching reads.
pub const SKYBOX: &str = "matterport_skybox_images";
/// Undistorted depth views.
pub const DEPTH: &str = "undistorted_depth_images";
/// Camera parameters (`<scan>.conf`).
pub const CAMERA: &str = "undistorted_camera_parameters";

/// One folder of a scan: unpacked, or a zip.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Store {
    /// An unpacked folder holding the files.
    Dir(PathBuf),
    /// A zip whose entries end in `/<file>`.
    Zip(PathBuf),
}

impl Store {
    /// The folder `folder` of `scan` under `root`, in the first layout that has it.
    pub fn locate(root: &Path, scan: &str, folder: &str) -> Option<Store> {
        let base = root.join(scan);
        let dirs = [base.join(folder), base.join(scan).join(folder)];
        if let Some(d) = dirs.into_iter().find(|d| d.is_dir()) {
            return Some(Store::Dir(d));
        }
        let zip = base.join(format!("{folder}.zip"));
        zip.is_file().then_some(Store::Zip(zip))
    }

    /// The folder or zip.
    pub fn path(&self) -> &Path {
        match self {
            Store::Dir(p) | Store::Zip(p) => p,
        }
    }

    /// Open it for reading files (a zip's directory is read once here).
    pub fn open(&self) -> Result<Opened, PrepareError> {
        match self {
            Store::Dir(dir) => Ok(Opened::Dir(dir.clone())),
            Store::Zip(path) => {
                let bad = |what| {
                    move |source| PrepareError::Zip {
                        path: path.clone(),
                        what,
                        source,
                    }
                };
                let file = File::open(path).map_err(|cause| DataError::Io {
                    path: path.clone(),
                    cause,
                })?;
                let archive = zip::ZipArchive::new(BufReader::new(file))
                    .map_err(bad("cannot read the zip"))?;
                let mut index = HashMap::new();
                for (i, name) in archive.file_names().enumerate() {
                    let name = name.map_err(bad("bad entry name"))?;
                    if let Some(base) = name.rsplit('/').next().filter(|b| !b.is_empty()) {
                        index.insert(base.to_string(), i);
                    }
                }
                Ok(Opened::Zip {
                    path: path.clone(),
                    archive: Box::new(archive),
                    index,
                })
            }
        }
    }
}

/// A [`Store`] opened for reading.
pub enum Opened {
    /// An unpacked folder.
    Dir(PathBuf),
    /// A zip, with its entries by file name.
    Zip {
        /// The zip.
        path: PathBuf,
        /// Its reader.
        archive: Box<zip::ZipArchive<BufReader<File>>>,
        /// Entry index by file name.
        index: HashMap<String, usize>,
    },
}

impl Opened {
    /// The path that names `file` in messages (for a zip: the zip's path, then the file).
    pub fn name(&self, file: &str) -> PathBuf {
        match self {
            Opened::Dir(dir) => dir.join(file),
            Opened::Zip { path, .. } => path.join(file),
        }
    }

    /// The bytes of `file`, or [`PrepareError::Missing`].
    pub fn read(&mut self, file: &str) -> Result<Vec<u8>, PrepareError> {
        let name = self.name(file);
        match self {
            Opened::Dir(_) => std::fs::read(&name).map_err(|cause| {
                if cause.kind() == std::io::ErrorKind::NotFound {
                    PrepareError::Missing { path: name }
                } else {
                    DataError::Io { path: name, cause }.into()
                }
            }),
            Opened::Zip { archive, index, .. } => {
                let &i = index
                    .get(file)
                    .ok_or_else(|| PrepareError::Missing { path: name.clone() })?;
                let mut entry = archive.by_index(i).map_err(|source| PrepareError::Zip {
                    path: name.clone(),
                    what: "cannot read the zip entry",
                    source,
                })?;
                let mut bytes = Vec::with_capacity(entry.size() as usize);
                entry
                    .read_to_end(&mut bytes)
                    .map_err(|cause| DataError::Io { path: name, cause })?;
                Ok(bytes)
            }
        }
    }
}

/// The three folders of one scan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanFiles {
    /// The scan's name.
    pub scan: String,
    /// Skybox faces.
    pub skybox: Store,
    /// Undistorted depth views.
    pub depth: Store,
    /// Camera parameters.
    pub camera: Store,
}

impl ScanFiles {
    /// The folders of `scan` under `root`, or an error naming the folder that is missing and
    /// the places it was looked for.
    pub fn locate(root: &Path, scan: &str) -> Result<ScanFiles, PrepareError> {
        let find = |folder: &str| {
            Store::locate(root, scan, folder).ok_or_else(|| PrepareError::Missing {
                path: root
                    .join(scan)
                    .join(format!("{{{folder}, {scan}/{folder}, {folder}.zip}}")),
            })
        };
        Ok(ScanFiles {
            scan: scan.to_string(),
            skybox: find(SKYBOX)?,
            depth: find(DEPTH)?,
            camera: find(CAMERA)?,
        })
    }
}

/// The download's scan root: `root/v1/scans` if that exists, else `root`.
pub fn scans_root(root: &Path) -> PathBuf {
    let nested = root.join("v1").join("scans");
    if nested.is_dir() {
        nested
    } else {
        root.to_path_buf()
    }
}

/// The scans under `root`: its sub-folders that hold any of the three folders in any layout,
/// sorted by name.
pub fn list_scans(root: &Path) -> Result<Vec<String>, PrepareError> {
    let entries = std::fs::read_dir(root).map_err(|cause| DataError::Io {
        path: root.to_path_buf(),
        cause,
    })?;
    let mut scans = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|cause| DataError::Io {
            path: root.to_path_buf(),
            cause,
        })?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let has_any = [SKYBOX, DEPTH, CAMERA]
            .iter()
            .any(|f| Store::locate(root, &name, f).is_some());
        if entry.path().is_dir() && has_any {
            scans.push(name);
        }
    }
    scans.sort();
    Ok(scans)
}
