//! Turning the official downloads into the files the reference's split lists name, without
//! MATLAB or Python: [`matterport3d`] stitches the skybox faces and the 18 undistorted depth
//! views of each tripod spot into the 2048×1024 pair `pano_skybox_color/<uuid>.jpg` +
//! `pano_depth/<uuid>.png` (the reference's `UniFuse/Matterport3D/stitch.m`), and
//! [`stanford2d3d`] fills the black poles of the Stanford2D3D RGB into `rgb_/` (the authors'
//! `preprocess_s2d3d.py`, with [`telea`] inpainting).
//!
//! Shared here: the error type (every error names the scan, the panorama and the file), the
//! parallel runner (one panorama per worker, so memory is bounded by the worker count), the
//! summary. Outputs are written with [`pano_data::io::write_atomic`] (a temporary name, then a
//! rename: an interrupted run never leaves a partial output file).

pub mod matterport3d;
pub mod stanford2d3d;
pub mod telea;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use pano_data::{DataError, describe};

/// What can go wrong preparing a dataset. Per-panorama errors are wrapped in
/// [`PrepareError::Panorama`], so the message names the scan, the panorama and the file.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// A file could not be read, decoded or written (the file is named).
    #[error(transparent)]
    Data(#[from] DataError),
    /// A file the panorama needs is not there.
    #[error("{path}: missing")]
    Missing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A line of a camera-parameter file that is not what the format says.
    #[error("{path} line {line}: {message}")]
    Conf {
        /// The `.conf` file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong, with what was expected.
        message: String,
    },
    /// An input that decodes but cannot be used (wrong size or format, degenerate geometry).
    #[error("{path}: {message}")]
    Input {
        /// The file (or folder).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A zip archive (or one of its entries) that cannot be read.
    #[error("{path}: {what}")]
    Zip {
        /// The zip (for an entry: the zip's path, then the entry's name).
        path: PathBuf,
        /// What could not be read: the zip, an entry name, an entry.
        what: &'static str,
        /// The zip reader's error.
        #[source]
        source: zip::result::ZipError,
    },
    /// Something went wrong with one panorama.
    #[error("scan {scan}, panorama {panorama}")]
    Panorama {
        /// The scan (Matterport3D) or area (Stanford2D3D).
        scan: String,
        /// The panorama's name.
        panorama: String,
        /// What went wrong.
        #[source]
        source: Box<PrepareError>,
    },
    /// Something went wrong with a whole scan (its folders or its camera parameters).
    #[error("scan {scan}")]
    Scan {
        /// The scan.
        scan: String,
        /// What went wrong.
        #[source]
        source: Box<PrepareError>,
    },
    /// Options that cannot work (no scan found, a bad size, ...).
    #[error("{0}")]
    Config(String),
}

/// Options every `prepare` command takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunOptions {
    /// Panoramas prepared at once (each worker holds one panorama's inputs in memory).
    pub workers: usize,
    /// Leave a panorama alone when all its outputs exist (to continue an interrupted run).
    pub skip_existing: bool,
    /// Report a bad panorama and go on, instead of stopping at the first.
    pub skip_bad: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            workers: std::thread::available_parallelism().map_or(1, |n| n.get()),
            skip_existing: false,
            skip_bad: false,
        }
    }
}

/// What happened to one panorama.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Its outputs were written.
    Written,
    /// Its outputs existed already (`skip_existing`).
    Skipped,
    /// It was bad and skipped (`skip_bad`); the reason names the file.
    Failed(String),
}

/// A panorama (`scan/name`) and what happened to it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Done {
    /// `scan/panorama`.
    pub name: String,
    /// What happened.
    pub outcome: Outcome,
}

/// The counts of a run and the reasons of its failures.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// Panoramas written.
    pub written: usize,
    /// Panoramas left alone because their outputs existed.
    pub skipped: usize,
    /// Panoramas (or whole scans) that failed, with their reasons, in input order.
    pub failed: Vec<Done>,
}

impl Summary {
    fn add(&mut self, done: Done) {
        match done.outcome {
            Outcome::Written => self.written += 1,
            Outcome::Skipped => self.skipped += 1,
            Outcome::Failed(_) => self.failed.push(done),
        }
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} written, {} skipped (existing), {} failed",
            self.written,
            self.skipped,
            self.failed.len()
        )?;
        for d in &self.failed {
            if let Outcome::Failed(reason) = &d.outcome {
                write!(f, "\n  {}: {reason}", d.name)?;
            }
        }
        Ok(())
    }
}

/// A unit of work: its name (`scan/panorama`) and a function that prepares it.
pub(crate) trait Job: Sync {
    fn name(&self) -> String;
    fn run(&self, opts: &RunOptions) -> Result<Outcome, PrepareError>;
}

/// Run `jobs` on `opts.workers` threads, each taking the next job when done with one (so at
/// most `workers` panoramas are in memory), calling `on_done` after each. `failed` (problems
/// found while planning, already reported) start the summary. Without `skip_bad` the first error
/// stops the workers (jobs already started finish) and is returned.
pub(crate) fn run_jobs<J: Job>(
    jobs: &[J],
    failed: Vec<Done>,
    opts: &RunOptions,
    on_done: &(dyn Fn(&Done) + Sync),
) -> Result<Summary, PrepareError> {
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let results: Mutex<Vec<(usize, Done)>> = Mutex::new(Vec::new());
    let first_error: Mutex<Option<(usize, PrepareError)>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..opts.workers.clamp(1, jobs.len().max(1)) {
            s.spawn(|| {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let outcome = match job.run(opts) {
                        Ok(outcome) => outcome,
                        Err(e) if opts.skip_bad => Outcome::Failed(describe(&e)),
                        Err(e) => {
                            stop.store(true, Ordering::Relaxed);
                            let mut first = first_error.lock().expect("no worker panicked");
                            if first.as_ref().is_none_or(|(j, _)| i < *j) {
                                *first = Some((i, e));
                            }
                            break;
                        }
                    };
                    let done = Done {
                        name: job.name(),
                        outcome,
                    };
                    on_done(&done);
                    results.lock().expect("no worker panicked").push((i, done));
                }
            });
        }
    });
    if let Some((_, e)) = first_error.into_inner().expect("no worker panicked") {
        return Err(e);
    }
    let mut results = results.into_inner().expect("no worker panicked");
    results.sort_by_key(|(i, _)| *i);
    let mut summary = Summary::default();
    for done in failed {
        summary.add(done);
    }
    for (_, done) in results {
        summary.add(done);
    }
    Ok(summary)
}

/// Encode an 8-bit RGB image (`h × w × 3` bytes) as JPEG of `quality` (1–100).
pub(crate) fn encode_jpeg(
    path: &Path,
    rgb: &[u8],
    h: usize,
    w: usize,
    quality: u8,
) -> Result<Vec<u8>, PrepareError> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8)
        .map_err(|cause| DataError::Encode {
            path: path.to_path_buf(),
            cause,
        })?;
    Ok(out)
}

/// Encode an image as PNG (8-bit RGB or 16-bit grey).
pub(crate) fn encode_png(path: &Path, img: image::DynamicImage) -> Result<Vec<u8>, PrepareError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|cause| DataError::Encode {
            path: path.to_path_buf(),
            cause,
        })?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Numbered(usize);

    impl Job for Numbered {
        fn name(&self) -> String {
            format!("s/{}", self.0)
        }
        fn run(&self, _: &RunOptions) -> Result<Outcome, PrepareError> {
            match self.0 {
                3 => Err(PrepareError::Config("three is bad".into())),
                5 => Ok(Outcome::Skipped),
                _ => Ok(Outcome::Written),
            }
        }
    }

    #[test]
    fn runner_counts_skips_and_stops_or_goes_on() {
        let jobs: Vec<Numbered> = (0..8).map(Numbered).collect();
        let calls = AtomicUsize::new(0);
        let opts = RunOptions {
            workers: 3,
            skip_existing: false,
            skip_bad: true,
        };
        let summary = run_jobs(&jobs, Vec::new(), &opts, &|_| {
            calls.fetch_add(1, Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!((summary.written, summary.skipped), (6, 1));
        assert_eq!(summary.failed.len(), 1);
        assert_eq!(summary.failed[0].name, "s/3");
        assert_eq!(
            summary.failed[0].outcome,
            Outcome::Failed("three is bad".into())
        );
        assert_eq!(calls.into_inner(), 8);
        let strict = RunOptions {
            skip_bad: false,
            ..opts
        };
        let err = run_jobs(&jobs, Vec::new(), &strict, &|_| {}).unwrap_err();
        assert_eq!(err.to_string(), "three is bad");
    }

    #[test]
    fn describe_does_not_repeat_a_source_the_message_ends_with() {
        #[derive(Debug, thiserror::Error)]
        #[error("reader: {0}")]
        struct Echoes(#[source] std::io::Error);
        let e = PrepareError::Scan {
            scan: "s1".into(),
            source: Box::new(PrepareError::Data(DataError::Sample {
                list: "list.txt".into(),
                line: 3,
                source: Box::new(DataError::Io {
                    path: "a.png".into(),
                    cause: std::io::Error::other("bad byte"),
                }),
            })),
        };
        assert_eq!(describe(&e), "scan s1: list.txt line 3: a.png: bad byte");
        assert_eq!(
            describe(&Echoes(std::io::Error::other("bad byte"))),
            "reader: bad byte"
        );
    }

    #[test]
    fn describe_walks_the_source_chain() {
        let e = PrepareError::Panorama {
            scan: "17DRP5sb8fy".into(),
            panorama: "00ebbf3782c64d74aaf7dd39cd561175".into(),
            source: Box::new(PrepareError::Missing {
                path: "x/y_d1_3.png".into(),
            }),
        };
        assert_eq!(
            describe(&e),
            "scan 17DRP5sb8fy, panorama 00ebbf3782c64d74aaf7dd39cd561175: x/y_d1_3.png: missing"
        );
    }
}
