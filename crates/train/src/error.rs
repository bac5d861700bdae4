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
    /// A training step met a NaN or infinite loss or gradient; the model was not updated with it.
    #[error(
        "epoch {epoch}, batch {batch} (step {step}): the {what} is not finite (NaN or infinite); \
         the run stopped before updating the model with it, and its checkpoints are untouched. \
         Lower the learning rate or check the data; `--skip-nonfinite` skips such steps instead"
    )]
    Diverged {
        /// The epoch (1-based).
        epoch: usize,
        /// The batch within the epoch (1-based).
        batch: usize,
        /// The optimiser step that would have been taken (1-based over the run).
        step: u64,
        /// `loss` or `gradient`.
        what: &'static str,
    },
    /// The model holds a NaN or infinity, so it is not saved (and the run stops).
    #[error(
        "{path}: not written: the model after epoch {epoch} has a NaN or infinite weight or \
         BatchNorm statistic; the earlier checkpoints are kept"
    )]
    NonFiniteModel {
        /// The file that would have been written.
        path: PathBuf,
        /// The epoch just trained.
        epoch: usize,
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
