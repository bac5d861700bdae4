//! Panorama data: image and depth IO, the dataset loaders, augmentation and batching.
//!
//! This crate is one of the two places that do IO (the other is the `pano` binary): every
//! failure is a [`DataError`] that names the file (and the split line, where there is one).

mod error;
pub mod io;

pub use error::DataError;
