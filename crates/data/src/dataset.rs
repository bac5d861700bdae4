//! The datasets: what each declares ([`DatasetSpec`]), and the one shared pipeline that reads a
//! sample of any of them ([`Dataset::load`]): decode, check sizes, resize as the reference,
//! clamp, check that some depth is valid, apply the listed rotation (UniFuse `datasets/*.py`,
//! `__getitem__`).

use std::path::{Path, PathBuf};

use pano_geometry::Image;
use pano_geometry::depth::is_valid_depth;
use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::augment::{quantize_u8, roll};
use crate::io::{DepthFormat, read_depth, read_rgb};
use crate::resize::{Filter, resize};
use crate::split::{ResolvedEntry, SplitEntry, confined, read_split, recover_3d60};
use crate::synthetic::Scene;

/// The datasets `pano` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DatasetKind {
    /// Matterport3D panoramas stitched by the reference's `stitch.m` (uint16 PNG depth / 4000).
    #[serde(rename = "matterport3d")]
    Matterport3d,
    /// Stanford2D3D (uint16 PNG depth / 512, 65535 = missing).
    #[serde(rename = "stanford2d3d")]
    Stanford2d3d,
    /// 3D60 renders (EXR depth in metres; only the `Left_Down` view).
    #[serde(rename = "3d60")]
    ThreeD60,
    /// PanoSUNCG (8-bit 3-channel PNG depth, mean × 10/255).
    #[serde(rename = "panosuncg")]
    PanoSuncg,
    /// Rooms rendered on the fly by the built-in ray caster: no files, no download.
    #[serde(rename = "synthetic")]
    Synthetic,
}

pano_geometry::named_enum!(DatasetKind, "dataset" {
    Matterport3d => "matterport3d",
    Stanford2d3d => "stanford2d3d",
    ThreeD60 => "3d60",
    PanoSuncg => "panosuncg",
    Synthetic => "synthetic",
});

impl DatasetKind {
    /// The split list of `split` in the folder of split lists `dir`, named as the reference
    /// names them (`<dataset>_<split>.txt`), or an error saying where lists come from.
    pub fn split_list(self, dir: &Path, split: Split) -> Result<PathBuf, DataError> {
        let path = dir.join(format!("{}_{}.txt", self.name(), split.name()));
        if path.is_file() {
            Ok(path)
        } else {
            Err(DataError::NoSplitList {
                path,
                dataset: self.name().to_string(),
            })
        }
    }

    /// What this dataset declares (UniFuse
    /// `datasets/{matterport3d,stanford2d3d,threeD60,panosuncg}.py`).
    pub fn spec(self) -> DatasetSpec {
        let base = DatasetSpec {
            kind: self,
            depth: None,
            clamp: None,
            rgb_filter: Filter::Linear,
            yaw: YawRange::Full,
            rotation_in_name: false,
            view: None,
            train_repeat: 1,
        };
        let clamp11 = Some(Clamp {
            above: 11.0,
            to: 11.0,
        });
        match self {
            DatasetKind::Matterport3d => DatasetSpec {
                depth: Some(DepthFormat::U16Png { per_metre: 4000.0 }),
                clamp: clamp11,
                rgb_filter: Filter::Cubic,
                ..base
            },
            DatasetKind::Stanford2d3d => DatasetSpec {
                depth: Some(DepthFormat::U16Png { per_metre: 512.0 }),
                clamp: clamp11,
                rgb_filter: Filter::Cubic,
                train_repeat: 10,
                ..base
            },
            DatasetKind::ThreeD60 => DatasetSpec {
                depth: Some(DepthFormat::Exr),
                clamp: Some(Clamp {
                    above: 10.0,
                    to: 11.0,
                }),
                yaw: YawRange::Quarter,
                rotation_in_name: true,
                view: Some("Left_Down"),
                ..base
            },
            DatasetKind::PanoSuncg => DatasetSpec {
                depth: Some(DepthFormat::Rgb8Png { max_metres: 10.0 }),
                ..base
            },
            DatasetKind::Synthetic => base,
        }
    }
}

/// Depth above `above` metres is set to `to` (UniFuse `datasets/*.py`, `__getitem__`: kept in the
/// depth, excluded by the mask).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clamp {
    /// Threshold (exclusive).
    pub above: f32,
    /// Replacement value.
    pub to: f32,
}

/// The random yaw roll range of the training augmentation, in columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YawRange {
    /// `randint(0, W)` (inclusive).
    Full,
    /// `randint(0, W/4)`: 3D60, whose lists already hold the four 90° rotations.
    Quarter,
}

impl YawRange {
    /// The largest roll (inclusive) for images `width` columns wide.
    pub fn max_columns(self, width: usize) -> usize {
        match self {
            YawRange::Full => width,
            YawRange::Quarter => width / 4,
        }
    }
}

/// Everything the shared pipeline needs to know about a dataset. Datasets differ only here.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetSpec {
    /// Which dataset.
    pub kind: DatasetKind,
    /// How depth is stored (`None`: rendered, no files).
    pub depth: Option<DepthFormat>,
    /// The reference's depth clamp, if any.
    pub clamp: Option<Clamp>,
    /// RGB resize filter (depth is always nearest).
    pub rgb_filter: Filter,
    /// Training yaw-roll range.
    pub yaw: YawRange,
    /// Whether names carry a rotation to parse and apply (3D60, [`recover_3d60`]).
    pub rotation_in_name: bool,
    /// The only camera view used, which every listed name must contain (3D60: `Left_Down`).
    pub view: Option<&'static str>,
    /// How often the train list is repeated per epoch (Stanford2D3D: 10).
    pub train_repeat: usize,
}

/// Which part of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training (the only split with the train-list repeat).
    #[default]
    Train,
    /// Per-epoch validation.
    Val,
    /// Final evaluation.
    Test,
}

pano_geometry::named_enum!(Split, "split" { Train => "train", Val => "val", Test => "test" });

/// Which samples to open: a split, and for file datasets the split list to read.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitSpec {
    /// Train, val or test.
    pub split: Split,
    /// The split list (`<rgb> <depth>` per line); required for file datasets, must be `None`
    /// for `synthetic` (which uses index ranges, [`SyntheticSplits`]).
    pub list: Option<PathBuf>,
}

impl SplitSpec {
    /// A split read from a split list.
    pub fn list(split: Split, path: impl Into<PathBuf>) -> Self {
        Self {
            split,
            list: Some(path.into()),
        }
    }

    /// A split of the synthetic dataset.
    pub fn synthetic(split: Split) -> Self {
        Self { split, list: None }
    }
}

/// The most samples an epoch of one split reads (distinct samples times the repeat): 2^24, an
/// order of 128 MiB (the largest paper dataset, Matterport3D, has 7 829 training panoramas).
pub const MAX_EPOCH_SAMPLES: usize = 1 << 24;

/// Sizes of the synthetic dataset's splits: train is indices `0..train`, val the next `val`,
/// test the next `test`, so the three never share a scene (the scenes themselves are drawn
/// from [`OpenOptions::synthetic_seed`]). Serialised as `[train, val, test]`, the form configs
/// store.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "[usize; 3]", into = "[usize; 3]")]
pub struct SyntheticSplits {
    /// Training scenes.
    pub train: usize,
    /// Validation scenes.
    pub val: usize,
    /// Test scenes.
    pub test: usize,
}

impl From<[usize; 3]> for SyntheticSplits {
    fn from([train, val, test]: [usize; 3]) -> Self {
        Self { train, val, test }
    }
}

impl From<SyntheticSplits> for [usize; 3] {
    fn from(s: SyntheticSplits) -> Self {
        [s.train, s.val, s.test]
    }
}

impl Default for SyntheticSplits {
    fn default() -> Self {
        Self {
            train: 2000,
            val: 100,
            test: 200,
        }
    }
}

/// Options of [`open`] beyond the essentials.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct OpenOptions {
    /// Repeat the list this many times per epoch; `None`: the dataset's default for the train
    /// split (Stanford2D3D 10, others 1) and 1 for val and test.
    pub repeat: Option<usize>,
    /// The synthetic dataset's index ranges.
    pub synthetic: SyntheticSplits,
    /// The synthetic dataset's scene seed: scene `i` is a function of `(seed, i)` only.
    pub synthetic_seed: u64,
}

#[derive(Debug)]
enum Source {
    Files {
        root: PathBuf,
        list: PathBuf,
        entries: Vec<ResolvedEntry>,
    },
    Synthetic {
        seed: u64,
        first: usize,
        count: usize,
    },
}

/// A dataset split: a list of samples and how to decode one.
#[derive(Debug)]
pub struct Dataset {
    spec: DatasetSpec,
    split: Split,
    height: usize,
    width: usize,
    repeat: usize,
    source: Source,
}

/// One decoded sample at the dataset's resolution, before augmentation.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// `h × w × 3`, RGB in `[0, 1]` (8-bit levels, as the reference's `uint8` images).
    pub rgb: Image,
    /// `h × w × 1`, metres after the clamp; 0 = missing.
    pub depth: Image,
}

/// Open a dataset split at `height × width` (`width = 2·height`, `height` even, so the cube
/// faces are `height/2`).
///
/// File datasets need `data_path` and a split list ([`SplitSpec::list`]); each line is checked
/// for shape (and for 3D60, rotation and view) here, and files are read only by
/// [`Dataset::load`]; a list without a sample line is an error. `synthetic` needs neither.
pub fn open(
    kind: DatasetKind,
    data_path: Option<&Path>,
    split: SplitSpec,
    height: usize,
    width: usize,
    opts: &OpenOptions,
) -> Result<Dataset, DataError> {
    if height < 2 || !height.is_multiple_of(2) || width != 2 * height {
        return Err(DataError::Config(format!(
            "panorama size must be H × 2H with H even, got {height} × {width}"
        )));
    }
    let spec = kind.spec();
    let default_repeat = if split.split == Split::Train {
        spec.train_repeat
    } else {
        1
    };
    let repeat = opts.repeat.unwrap_or(default_repeat);
    if repeat == 0 {
        return Err(DataError::Config("repeat must be at least 1".into()));
    }
    let source = if kind == DatasetKind::Synthetic {
        synthetic_source(&split, opts)?
    } else {
        files_source(kind, &spec, data_path, split.split, split.list)?
    };
    let count = match &source {
        Source::Files { entries, .. } => entries.len(),
        Source::Synthetic { count, .. } => *count,
    };
    if count
        .checked_mul(repeat)
        .is_none_or(|n| n > MAX_EPOCH_SAMPLES)
    {
        return Err(DataError::Config(format!(
            "{count} samples read {repeat} times per epoch is more than {MAX_EPOCH_SAMPLES} \
             (each epoch's order is a list of them in memory)"
        )));
    }
    Ok(Dataset {
        spec,
        split: split.split,
        height,
        width,
        repeat,
        source,
    })
}

/// The samples of a synthetic split: an index range of rendered rooms (no split list).
fn synthetic_source(split: &SplitSpec, opts: &OpenOptions) -> Result<Source, DataError> {
    if split.list.is_some() {
        return Err(DataError::Config(
            "the synthetic dataset takes no split list (its splits are index ranges)".into(),
        ));
    }
    let s = opts.synthetic;
    let (first, count) = match split.split {
        Split::Train => (0, s.train),
        Split::Val => (s.train, s.val),
        Split::Test => (s.train.saturating_add(s.val), s.test),
    };
    Ok(Source::Synthetic {
        seed: opts.synthetic_seed,
        first,
        count,
    })
}

/// The samples of a split of files: the lines of its split list under `data_path`, resolved
/// to the files `spec` names.
fn files_source(
    kind: DatasetKind,
    spec: &DatasetSpec,
    data_path: Option<&Path>,
    split: Split,
    list: Option<PathBuf>,
) -> Result<Source, DataError> {
    let root = data_path.ok_or_else(|| {
        DataError::Config(format!("dataset {kind} needs a data path (--data-path)"))
    })?;
    let list = list.ok_or_else(|| {
        DataError::Config(format!(
            "dataset {kind} needs a split list (e.g. {kind}_{}.txt)",
            split.name()
        ))
    })?;
    let entries = read_split(&list)?
        .into_iter()
        .map(|e| resolve(spec, root, &list, e))
        .collect::<Result<Vec<_>, _>>()?;
    if entries.is_empty() {
        return Err(DataError::Format {
            path: list,
            expected: "a split list with at least one `<rgb> <depth>` line".into(),
            found: "no sample line".into(),
        });
    }
    Ok(Source::Files {
        root: root.to_path_buf(),
        list,
        entries,
    })
}

/// Turn a split line into the files to read (3D60: the un-rotated render and its rotation).
pub(crate) fn resolve(
    spec: &DatasetSpec,
    root: &Path,
    list: &Path,
    e: SplitEntry,
) -> Result<ResolvedEntry, DataError> {
    let bad = |message: String| DataError::SplitLine {
        path: list.to_path_buf(),
        line: e.line,
        text: format!("{} {}", e.rgb, e.depth),
        message,
    };
    confined(&e.rgb)
        .and_then(|()| confined(&e.depth))
        .map_err(&bad)?;
    if let Some(view) = spec.view
        && !(e.rgb.contains(view) && e.depth.contains(view))
    {
        return Err(bad(format!(
            "{} uses only the {view} view; this line names another",
            spec.kind
        )));
    }
    let (rgb, depth, rotation) = if spec.rotation_in_name {
        let (rgb, rot) = recover_3d60(&e.rgb).map_err(&bad)?;
        let (depth, rot_d) = recover_3d60(&e.depth).map_err(&bad)?;
        if rot != rot_d {
            return Err(bad(format!(
                "RGB rotation {rot} and depth rotation {rot_d} differ"
            )));
        }
        (rgb, depth, rot)
    } else {
        (e.rgb.clone(), e.depth.clone(), 0)
    };
    Ok(ResolvedEntry {
        line: e.line,
        rgb: root.join(rgb),
        depth: root.join(depth),
        rotation,
    })
}

/// Decode one entry at its native size: RGB in `[0, 1]` and depth in metres (no clamp), with
/// the size checks (same size, 2:1). Shared by [`Dataset::load`] and the data check.
pub(crate) fn read_native(
    spec: &DatasetSpec,
    entry: &ResolvedEntry,
) -> Result<(Image, Image), DataError> {
    let format = spec.depth.expect("file datasets declare a depth format");
    let rgb = read_rgb(&entry.rgb)?;
    let depth = read_depth(&entry.depth, format)?;
    if (depth.height, depth.width) != (rgb.height, rgb.width) {
        return Err(DataError::Size {
            path: entry.depth.clone(),
            message: format!(
                "depth is {}×{} but its RGB image is {}×{}",
                depth.height, depth.width, rgb.height, rgb.width
            ),
        });
    }
    if rgb.width != 2 * rgb.height {
        return Err(DataError::Size {
            path: entry.rgb.clone(),
            message: format!(
                "{}×{} is not an equirectangular panorama (width must be 2 × height)",
                rgb.height, rgb.width
            ),
        });
    }
    Ok((rgb, depth))
}

/// Apply a clamp in place.
pub(crate) fn apply_clamp(depth: &mut Image, clamp: Option<Clamp>) {
    if let Some(c) = clamp {
        for d in &mut depth.data {
            if *d > c.above {
                *d = c.to;
            }
        }
    }
}

impl Dataset {
    /// Samples per epoch (the list length times the repeat).
    pub fn len(&self) -> usize {
        self.base_len() * self.repeat
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Distinct samples (the list length, or the synthetic range).
    pub fn base_len(&self) -> usize {
        match &self.source {
            Source::Files { entries, .. } => entries.len(),
            Source::Synthetic { count, .. } => *count,
        }
    }

    /// How often the list repeats per epoch.
    pub fn repeat(&self) -> usize {
        self.repeat
    }

    /// The dataset's declarations.
    pub fn spec(&self) -> &DatasetSpec {
        &self.spec
    }

    /// Which dataset.
    pub fn kind(&self) -> DatasetKind {
        self.spec.kind
    }

    /// Which split.
    pub fn split(&self) -> Split {
        self.split
    }

    /// Sample rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Sample columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The data path, for file datasets.
    pub fn data_path(&self) -> Option<&Path> {
        match &self.source {
            Source::Files { root, .. } => Some(root),
            Source::Synthetic { .. } => None,
        }
    }

    /// The split list, for file datasets.
    pub fn list_path(&self) -> Option<&Path> {
        match &self.source {
            Source::Files { list, .. } => Some(list),
            Source::Synthetic { .. } => None,
        }
    }

    /// The files of sample `index` (file datasets), for messages and checks.
    pub fn entry(&self, index: usize) -> Option<&ResolvedEntry> {
        match &self.source {
            Source::Files { entries, .. } if !entries.is_empty() => {
                Some(&entries[index % entries.len()])
            }
            _ => None,
        }
    }

    /// A name of sample `index` for tables and for finding its prediction: the RGB file's path
    /// relative to the data path (file datasets; the path itself if it lies outside), or
    /// `synthetic/NNNN` (the test split's scene number within the split).
    pub fn sample_name(&self, index: usize) -> String {
        match &self.source {
            Source::Files { root, entries, .. } => {
                let rgb = &entries[index % entries.len()].rgb;
                rgb.strip_prefix(root).unwrap_or(rgb).display().to_string()
            }
            Source::Synthetic { count, .. } => format!("synthetic/{:04}", index % count),
        }
    }

    /// The largest training yaw roll in columns (inclusive).
    pub fn yaw_max(&self) -> usize {
        self.spec.yaw.max_columns(self.width)
    }

    /// Read sample `index` (`0..len()`; the repeat wraps around the list) at the dataset's
    /// resolution: RGB resized with the dataset's filter and rounded to 8-bit levels, depth
    /// nearest-resized and clamped, both rolled by the listed rotation (3D60, also at val/test
    /// time as the reference does). Errors name the split list, its line and the file.
    pub fn load(&self, index: usize) -> Result<Sample, DataError> {
        assert!(index < self.len(), "sample {index} of {}", self.len());
        let (h, w) = (self.height, self.width);
        match &self.source {
            Source::Synthetic { seed, first, count } => {
                let scene = Scene::generate(*seed, (first + index % count) as u64);
                let (rgb, depth) = scene.render(h, w);
                Ok(Sample { rgb, depth })
            }
            Source::Files { list, entries, .. } => {
                let entry = &entries[index % entries.len()];
                self.load_entry(entry).map_err(|e| DataError::Sample {
                    list: list.clone(),
                    line: entry.line,
                    source: Box::new(e),
                })
            }
        }
    }

    fn load_entry(&self, entry: &ResolvedEntry) -> Result<Sample, DataError> {
        let (h, w) = (self.height, self.width);
        let (mut rgb, mut depth) = read_native(&self.spec, entry)?;
        if (rgb.height, rgb.width) != (h, w) {
            rgb = resize(&rgb, h, w, self.spec.rgb_filter);
            quantize_u8(&mut rgb.data); // the reference resizes uint8 images
            depth = resize(&depth, h, w, Filter::Nearest);
        }
        apply_clamp(&mut depth, self.spec.clamp);
        if !depth.data.iter().any(|&d| is_valid_depth(d)) {
            return Err(DataError::NoValidDepth {
                path: entry.depth.clone(),
            });
        }
        let shift = w * entry.rotation as usize / 360;
        if !shift.is_multiple_of(w) {
            rgb = roll(&rgb, shift);
            depth = roll(&depth, shift);
        }
        Ok(Sample { rgb, depth })
    }
}
