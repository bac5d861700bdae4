//! Panorama data: image and depth IO, the four datasets of the reference plus an embedded
//! synthetic one, augmentation, batching and a parallel loader (UniFuse `datasets/*.py`,
//! `__getitem__`).
//!
//! This crate is one of the two places that do IO (the other is the `pano` binary): every
//! failure is a [`DataError`] that names the file (and the split line, where there is one).
//!
//! # Pipeline
//!
//! ```text
//! open(kind, data_path, split, h, w, opts) -> Dataset          one shared pipeline; a dataset
//!   Dataset::load(i): decode (io) -> size checks -> resize       differs only in its DatasetSpec
//!                     (resize) -> clamp -> valid? -> rotation    (depth format, scale, clamp,
//!                                                                 filter, yaw range, 3D60 names)
//! Loader::new(dataset, LoaderConfig, &device)
//!   Loader::epoch(e) -> Iterator<Result<Batch>>                   workers: load -> roll -> flip
//!                                                                 -> jitter -> normalise;
//!                                                                 consumer: tensors + E2C cube
//! ```
//!
//! ```no_run
//! use burn::prelude::Device;
//! use pano_data::{DatasetKind, Loader, LoaderConfig, OpenOptions, Split, SplitSpec, open};
//!
//! let ds = open(DatasetKind::Synthetic, None, SplitSpec::synthetic(Split::Train), 64, 128,
//!               &OpenOptions::default())?;
//! let loader = Loader::new(ds, LoaderConfig::train(4, 42), &Device::flex());
//! for batch in loader.epoch(0) {
//!     let batch = batch?;            // equi, cube, targets (depth, mask); host rgb, depth, mask
//!     let [b, _, h, w] = batch.equi.dims();
//! #   let _ = (b, h, w);
//! }
//! # Ok::<(), pano_data::DataError>(())
//! ```

mod augment;
pub mod check;
pub mod colormap;
mod dataset;
mod error;
pub mod io;
mod loader;
pub mod mock;
pub mod npy;
pub mod picture;
pub mod ply;
pub mod prediction;
pub mod pseudo;
pub mod resize;
mod rng;
pub mod split;
pub mod synthetic;

pub use augment::{Augment, AugmentDraw, JITTER_FACTOR, JITTER_HUE, Jitter, JitterOp, flip, roll};
pub use colormap::colorize;
pub use dataset::{
    Clamp, Dataset, DatasetKind, DatasetSpec, MAX_EPOCH_SAMPLES, OpenOptions, Sample, Split,
    SplitSpec, SyntheticSplits, YawRange, open,
};
pub use error::{DataError, describe};
pub use loader::{
    Batch, CubeStrip, Epoch, HostBatch, IMAGENET_MEAN, IMAGENET_STD, Loader, LoaderConfig,
    MAX_WORKERS, PreparedSample, Targets, apply_chw, chw_image, denormalised, normalised_chw,
    prepare_sample,
};
pub use rng::Rng;

/// The largest panorama height (its width twice that) any command makes, and the largest image
/// side it reads: 8192×16384 RGB in float is 1.5 GiB. Larger sizes are refused with an error
/// instead of aborting on allocation. Networks are built for smaller sizes
/// (`pano_model::MAX_NET_HEIGHT`); larger images are resized to the network's size.
pub const MAX_IMAGE_HEIGHT: usize = 8192;

#[cfg(test)]
mod tests;
