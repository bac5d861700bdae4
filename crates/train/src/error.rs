//! The training crate's error type: each variant names the file or field it is about.

use std::path::PathBuf;

/// What can go wrong configuring, training or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file or folder could not be read or written (a full disk ends up here).
    #[error("{path}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        #[source]
        cause: std::io::Error,
    },
    /// Reading or writing network weights (a best model, pretrained weights, a checkpoint's
    /// network, optimiser state and `state.json`) failed, or a checkpoint's file cannot be used;
    /// the error names the file.
    #[error(transparent)]
    Weights(#[from] pano_model::WeightsError),
    /// The configured network cannot be built.
    #[error("{source_name}: model")]
    Model {
        /// The config file (or "command line").
        source_name: String,
        /// Why.
        #[source]
        source: pano_model::ConfigError,
    },
    /// Another process trains in the run folder.
    #[error("{path}: another pano process (pid {pid}) is training in this run folder")]
    RunLocked {
        /// The run folder.
        path: PathBuf,
        /// The process id written in its lock file.
        pid: String,
    },
    /// A fresh start in a folder that holds a run.
    #[error("{path}: already holds a run: pass --resume to continue it, or another --out")]
    RunExists {
        /// The run folder.
        path: PathBuf,
    },
    /// `--resume` of a folder without a run.
    #[error("{path}: holds no run to resume (no config.json): start it without --resume")]
    NoRun {
        /// The run folder.
        path: PathBuf,
    },
    /// `--resume` of a run whose first checkpoint was never written.
    #[error(
        "{path}: has no checkpoint to resume from (its first checkpoint was never written): \
         start it again without --resume"
    )]
    NoCheckpoint {
        /// The run folder.
        path: PathBuf,
    },
    /// `--resume` of a run that trained all its epochs.
    #[error(
        "{source_name}: epochs: the run has already finished {epochs} epochs; pass --epochs \
         with more to extend it"
    )]
    Finished {
        /// The run's config file.
        source_name: String,
        /// The epochs it trained.
        epochs: usize,
    },
    /// A config file that is not the JSON of a config (a syntax error, an unknown key, a value
    /// of the wrong type); the JSON error names the line and column.
    #[error("{source_name}")]
    ConfigJson {
        /// The config file.
        source_name: String,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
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
    /// The run stopped when asked to (Ctrl-C, SIGTERM), after writing a checkpoint.
    #[error(
        "stopped in epoch {epoch} after {batch} batches (step {step}); {path} holds where the \
         run is: continue it exactly with --resume"
    )]
    Stopped {
        /// The checkpoint written.
        path: PathBuf,
        /// The epoch stopped in (1-based).
        epoch: usize,
        /// Its batches consumed.
        batch: usize,
        /// Optimiser steps taken.
        step: u64,
    },
    /// Reading the data failed.
    #[error(transparent)]
    Data(#[from] pano_data::DataError),
    /// The device failed to run queued work (a GPU fault, a lost device).
    #[error("the {device} device failed to run its queued work")]
    Device {
        /// The device, as Burn prints it.
        device: String,
        /// Burn's report.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Shorthand used in this crate.
pub type Result<T> = std::result::Result<T, TrainError>;

pub(crate) fn io_error(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |cause| TrainError::Io { path, cause }
}
