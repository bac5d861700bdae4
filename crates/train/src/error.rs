//! The training crate's error type: each variant names the file or field it is about.

use std::path::PathBuf;

/// What can go wrong configuring, training or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file or folder could not be read or written (a full disk ends up here).
    #[error("{path}: {cause}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A checkpoint, optimizer state or run file is damaged or of another model.
    #[error("{path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A file (e.g. a PLY point cloud) is not in the form expected.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration value is missing or invalid.
    #[error("{source_name}: {field}: {reason}")]
    Config {
        /// The config file (or "command line").
        source_name: String,
        /// The offending field, e.g. `model.height`.
        field: String,
        /// What was expected.
        reason: String,
    },
    /// Reading the data failed.
    #[error(transparent)]
    Data(#[from] pano_data::DataError),
}

/// Shorthand used in this crate.
pub type Result<T> = std::result::Result<T, TrainError>;

pub(crate) fn io_error(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |cause| TrainError::Io { path, cause }
}
