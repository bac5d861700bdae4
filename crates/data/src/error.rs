//! The data crate's error type: every variant names the file it is about (and, for a sample of
//! a split list, the list and its line: [`DataError::Sample`]).

use std::path::PathBuf;

/// What can go wrong reading or writing panorama data. The cause, where there is one, is the
/// error's [`source`](std::error::Error::source); [`describe`] gives the whole chain.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened, read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        cause: std::io::Error,
    },
    /// The file exists but is not a decodable image.
    #[error("{path}: cannot decode image")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        cause: image::ImageError,
    },
    /// The file exists but is not a decodable OpenEXR image.
    #[error("{path}: cannot decode EXR")]
    Exr {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        cause: exr::error::Error,
    },
    /// The file is not in the format expected: an image that decodes but is not in the format
    /// the dataset declares (e.g. an 8-bit PNG where a 16-bit depth map is expected: a wrong
    /// depth scale waiting to happen), holds NaN colours, or is empty; a split list with no
    /// sample.
    #[error("{path}: expected {expected}, found {found}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What the dataset declares.
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// A PLY point cloud that is not in the form [`crate::ply`] reads.
    #[error("{path}: {reason}")]
    Ply {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The image could not be encoded to the requested format.
    #[error("{path}: cannot write image")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        cause: image::ImageError,
    },
    /// A depth map whose size differs from its RGB image, or an image that is not 2:1.
    #[error("{path}: {message}")]
    Size {
        /// The file.
        path: PathBuf,
        /// What is wrong, with both sizes.
        message: String,
    },
    /// A depth map with no valid pixel (`0 < d ≤ 10`, not NaN): nothing to learn from.
    #[error("{path}: no valid depth (no pixel with 0 < d <= 10 m); is the depth scale right?")]
    NoValidDepth {
        /// The depth file.
        path: PathBuf,
    },
    /// Writing would replace files that are there already.
    #[error("{path} exists ({count} of the files to write do): pass --force to overwrite them")]
    WouldOverwrite {
        /// The first existing file.
        path: PathBuf,
        /// How many of the files to write exist.
        count: usize,
    },
    /// A split-list line that is not `<rgb_relpath> <depth_relpath>` (or, for 3D60, whose
    /// names do not carry the rotation).
    #[error("{path} line {line}: {message}: {text:?}")]
    SplitLine {
        /// The split list.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The line as read.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// A sample of a split list failed: the list, the line, and the file-level error.
    #[error("{list} line {line}")]
    Sample {
        /// The split list.
        list: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What went wrong with that line's files.
        #[source]
        source: Box<DataError>,
    },
    /// The split list a split's name points to is not in the folder of split lists.
    #[error(
        "split list {path} not found: --splits DIR names the folder holding \
         {dataset}_{{train,val,test}}.txt (default: --data-path); the reference's lists are in \
         alibaba/UniFuse-Unidirectional-Fusion, folder datasets/ (datasets/README.md)"
    )]
    NoSplitList {
        /// Where the list was looked for.
        path: PathBuf,
        /// The dataset's name.
        dataset: String,
    },
    /// Options that cannot work together (no data path for a file dataset, a bad size, ...).
    #[error("{0}")]
    Config(String),
    /// Loading a sample panicked in a loader thread: a bug, not bad data (that is an `Err`).
    #[error("loading sample {index} panicked: {message}")]
    WorkerPanic {
        /// The dataset index of the sample.
        index: usize,
        /// The panic's message.
        message: String,
    },
}

/// An error and its sources as one line, `outer: inner: innermost`: how the binary prints
/// errors, and the prepare summary's reasons. A source whose message the line already ends with
/// is not repeated (some errors of other crates print their source in their own message too).
pub fn describe(err: &dyn std::error::Error) -> String {
    let mut line = err.to_string();
    let mut next = err.source();
    while let Some(e) = next {
        let message = e.to_string();
        if !line.ends_with(&message) {
            line.push_str(": ");
            line.push_str(&message);
        }
        next = e.source();
    }
    line
}

impl DataError {
    /// The file-level error, looking through [`DataError::Sample`].
    pub fn root(&self) -> &DataError {
        match self {
            DataError::Sample { source, .. } => source.root(),
            other => other,
        }
    }

    /// Whether the root cause is a file that does not exist.
    pub fn is_missing_file(&self) -> bool {
        matches!(self.root(), DataError::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound)
    }
}
