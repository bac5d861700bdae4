//! The data crate's error type: every variant names the file it is about.

use std::path::PathBuf;

/// What can go wrong reading or writing panorama data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened, read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The file exists but is not a decodable image.
    #[error("{path}: cannot decode image: {cause}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        cause: image::ImageError,
    },
    /// The image could not be encoded to the requested format.
    #[error("{path}: cannot write image: {cause}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The encoder's message.
        cause: image::ImageError,
    },
}
