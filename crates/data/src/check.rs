//! `pano data check`: read every sample of a split list once, at its stored size, and report
//! what is wrong with the user's copy (malformed lines, missing and undecodable files, wrong
//! sizes, depth maps with no valid pixel) and what the depth looks like (min / median / max in
//! metres, fraction valid), so that a wrong depth scale shows at a glance.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use pano_geometry::depth::{is_measured, is_valid_depth};
use rayon::prelude::*;

use crate::DataError;
use crate::dataset::{DatasetKind, DatasetSpec, apply_clamp, read_native, resolve};
use crate::split::{ResolvedEntry, parse_split};

/// Depth histogram resolution for the median: 1 mm bins up to this many metres.
const HIST_MAX_M: f32 = 200.0;
const HIST_BINS: usize = 200_000;

/// One problem, with the split line it comes from.
#[derive(Debug)]
pub struct Problem {
    /// 1-based split line.
    pub line: usize,
    /// What is wrong (names the file).
    pub error: DataError,
}

/// Depth statistics over all readable samples, in metres as decoded (before the clamp).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthStats {
    /// Smallest positive value.
    pub min: f32,
    /// Median of the positive values (to 1 mm; values above 200 m count as 200 m).
    pub median: f32,
    /// Largest finite value.
    pub max: f32,
    /// Fraction of all pixels that are valid after the clamp (`0 < d ≤ 10`).
    pub valid_fraction: f64,
}

/// What `pano data check` found.
#[derive(Debug)]
pub struct CheckReport {
    /// Which dataset the list was read as.
    pub kind: DatasetKind,
    /// The split list.
    pub list: PathBuf,
    /// The data path.
    pub data_path: PathBuf,
    /// Sample lines in the list.
    pub lines: usize,
    /// Samples that read without a problem.
    pub ok: usize,
    /// Lines that are not `<rgb> <depth>` (or not a valid 3D60 name).
    pub malformed: Vec<Problem>,
    /// Files that do not exist.
    pub missing: Vec<Problem>,
    /// Files that exist but do not decode, or are in another format than declared.
    pub undecodable: Vec<Problem>,
    /// Depth and RGB of different sizes, or not 2:1.
    pub wrong_size: Vec<Problem>,
    /// Depth maps without a single valid pixel.
    pub no_valid_depth: Vec<Problem>,
    /// RGB sizes `(height, width)` of the readable samples, with counts.
    pub sizes: BTreeMap<(usize, usize), usize>,
    /// Depth statistics, if any sample was readable.
    pub depth: Option<DepthStats>,
}

impl CheckReport {
    /// Whether anything is wrong (the CLI then exits non-zero).
    pub fn has_problems(&self) -> bool {
        self.ok != self.lines || self.lines == 0
    }
}

struct CheckTally {
    ok: usize,
    problems: Vec<Problem>,
    sizes: BTreeMap<(usize, usize), usize>,
    hist: Vec<u64>,
    min: f32,
    max: f32,
    valid: u64,
    pixels: u64,
}

impl CheckTally {
    fn new() -> Self {
        CheckTally {
            ok: 0,
            problems: Vec::new(),
            sizes: BTreeMap::new(),
            hist: Vec::new(),
            min: f32::INFINITY,
            max: f32::NEG_INFINITY,
            valid: 0,
            pixels: 0,
        }
    }

    fn merge(mut self, o: CheckTally) -> CheckTally {
        self.ok += o.ok;
        self.problems.extend(o.problems);
        for (k, v) in o.sizes {
            *self.sizes.entry(k).or_default() += v;
        }
        if self.hist.is_empty() {
            self.hist = o.hist;
        } else if !o.hist.is_empty() {
            for (a, b) in self.hist.iter_mut().zip(o.hist) {
                *a += b;
            }
        }
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
        self.valid += o.valid;
        self.pixels += o.pixels;
        self
    }

    /// Count one sample line's outcome: its problem, or its size and depth statistics (and a
    /// problem if no pixel is valid after the dataset's clamp).
    fn add(&mut self, spec: &DatasetSpec, entry: &ResolvedEntry) {
        let (rgb, mut depth) = match read_native(spec, entry) {
            Ok(sample) => sample,
            Err(error) => {
                self.problems.push(Problem {
                    line: entry.line,
                    error,
                });
                return;
            }
        };
        if self.hist.is_empty() {
            self.hist = vec![0; HIST_BINS + 1];
        }
        for &d in &depth.data {
            if is_measured(d) {
                self.min = self.min.min(d);
                self.max = self.max.max(d);
                let bin = ((d / HIST_MAX_M) * HIST_BINS as f32) as usize;
                self.hist[bin.min(HIST_BINS)] += 1;
            }
        }
        apply_clamp(&mut depth, spec.clamp);
        let valid = depth.data.iter().filter(|&&d| is_valid_depth(d)).count();
        self.valid += valid as u64;
        self.pixels += depth.data.len() as u64;
        *self.sizes.entry((rgb.height, rgb.width)).or_default() += 1;
        if valid == 0 {
            self.problems.push(Problem {
                line: entry.line,
                error: DataError::NoValidDepth {
                    path: entry.depth.clone(),
                },
            });
        } else {
            self.ok += 1;
        }
    }

    /// The depth statistics of the samples read (the median from the histogram), `None` if no
    /// sample was read.
    fn depth_stats(&self) -> Option<DepthStats> {
        let positives: u64 = self.hist.iter().sum();
        if positives == 0 {
            return (self.pixels > 0).then_some(DepthStats {
                min: 0.0,
                median: 0.0,
                max: 0.0,
                valid_fraction: 0.0,
            });
        }
        let half = positives.div_ceil(2);
        let mut seen = 0;
        let mut median_bin = 0;
        for (i, &c) in self.hist.iter().enumerate() {
            seen += c;
            if seen >= half {
                median_bin = i;
                break;
            }
        }
        Some(DepthStats {
            min: self.min,
            median: (median_bin as f32 + 0.5) * HIST_MAX_M / HIST_BINS as f32,
            max: self.max,
            valid_fraction: self.valid as f64 / self.pixels.max(1) as f64,
        })
    }
}

/// The lines of a split list resolved to files, and the lines that are not `<rgb> <depth>`.
fn resolve_lines(
    spec: &DatasetSpec,
    data_path: &Path,
    list: &Path,
    text: &str,
) -> (Vec<ResolvedEntry>, Vec<Problem>) {
    let mut malformed = Vec::new();
    let mut entries = Vec::new();
    for l in parse_split(text, list) {
        match l.and_then(|e| resolve(spec, data_path, list, e)) {
            Ok(e) => entries.push(e),
            Err(error) => {
                let line = match &error {
                    DataError::SplitLine { line, .. } => *line,
                    _ => 0,
                };
                malformed.push(Problem { line, error });
            }
        }
    }
    (entries, malformed)
}

/// Check every line of the split list `list` of dataset `kind` under `data_path`. `progress` is
/// called once per sample line read (from several threads). Fails only if the list itself
/// cannot be read; everything else is in the report.
pub fn check(
    kind: DatasetKind,
    data_path: &Path,
    list: &Path,
    progress: &(dyn Fn() + Sync),
) -> Result<CheckReport, DataError> {
    if kind == DatasetKind::Synthetic {
        return Err(DataError::Config(
            "the synthetic dataset has no files to check; see `pano data preview`".into(),
        ));
    }
    let spec = kind.spec();
    let text = std::fs::read_to_string(list).map_err(|cause| DataError::Io {
        path: list.to_path_buf(),
        cause,
    })?;
    let (entries, malformed) = resolve_lines(&spec, data_path, list, &text);
    let n = entries.len() + malformed.len();
    let acc = entries
        .par_iter()
        .fold(CheckTally::new, |mut acc, entry| {
            acc.add(&spec, entry);
            progress();
            acc
        })
        .reduce(CheckTally::new, CheckTally::merge);

    let depth = acc.depth_stats();
    let mut report = CheckReport {
        kind,
        list: list.to_path_buf(),
        data_path: data_path.to_path_buf(),
        lines: n,
        ok: acc.ok,
        malformed,
        missing: Vec::new(),
        undecodable: Vec::new(),
        wrong_size: Vec::new(),
        no_valid_depth: Vec::new(),
        sizes: acc.sizes,
        depth,
    };
    let mut problems = acc.problems;
    problems.sort_by_key(|p| p.line);
    for p in problems {
        let bucket = match p.error.root() {
            e if e.is_missing_file() => &mut report.missing,
            DataError::Size { .. } => &mut report.wrong_size,
            DataError::NoValidDepth { .. } => &mut report.no_valid_depth,
            _ => &mut report.undecodable,
        };
        bucket.push(p);
    }
    Ok(report)
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} split {} (data path {})",
            self.kind,
            self.list.display(),
            self.data_path.display()
        )?;
        writeln!(
            f,
            "  samples listed: {}, readable and valid: {}",
            self.lines, self.ok
        )?;
        let sections = [
            ("malformed lines", &self.malformed),
            ("missing files", &self.missing),
            ("undecodable files", &self.undecodable),
            ("wrong sizes", &self.wrong_size),
            ("no valid depth", &self.no_valid_depth),
        ];
        const SHOWN: usize = 20;
        for (name, list) in sections {
            writeln!(f, "  {name}: {}", list.len())?;
            for p in list.iter().take(SHOWN) {
                let msg = match &p.error {
                    DataError::Sample { source, .. } => crate::describe(source.as_ref()),
                    e => crate::describe(e),
                };
                writeln!(f, "    line {}: {msg}", p.line)?;
            }
            if list.len() > SHOWN {
                writeln!(f, "    ... and {} more", list.len() - SHOWN)?;
            }
        }
        let sizes: Vec<String> = self
            .sizes
            .iter()
            .map(|((h, w), n)| format!("{h}×{w} ({n})"))
            .collect();
        writeln!(
            f,
            "  RGB sizes: {}",
            if sizes.is_empty() {
                "-".into()
            } else {
                sizes.join(", ")
            }
        )?;
        match &self.depth {
            Some(d) => writeln!(
                f,
                "  depth (m, as stored): min {:.3}, median {:.3}, max {:.3}; valid (0 < d <= 10 after clamp): {:.1}%",
                d.min,
                d.median,
                d.max,
                100.0 * d.valid_fraction
            )?,
            None => writeln!(f, "  depth: no readable sample")?,
        }
        if let Some(d) = &self.depth
            && d.median > 0.0
            && !(0.5..=8.0).contains(&d.median)
        {
            writeln!(
                f,
                "  warning: a median depth of {:.2} m is unusual indoors; check the depth scale",
                d.median
            )?;
        }
        write!(f, "{}", verdict(self.has_problems()))
    }
}

/// The last line of a check's report: whether it found a problem.
pub(crate) fn verdict(problems: bool) -> &'static str {
    if problems { "PROBLEMS FOUND" } else { "OK" }
}
