//! Pseudo-labels: a teacher's depth or disparity for panoramas without ground truth, the data of
//! distillation (Depth Anywhere, Wang et al. 2024: the teacher runs on the cube faces of
//! unlabelled panoramas; code `albert100121/Depth-Anywhere`, `train.py::process_both`).
//!
//! # The folder
//!
//! ```text
//! DIR/manifest.json
//!   { "kind": "disparity" | "depth",
//!     "scale": "relative" | "metric",
//!     "layout": "faces" | "erp",
//!     "panoramas": [ { "rgb": "rooms/0001.png",          // the 2:1 panorama
//!                      "label": "labels/0001.npy",       // float32 or float64 .npy
//!                      "mask": "masks/0001.npy" },       // optional, same shape, ≠ 0 valid
//!                    ... ] }
//! ```
//!
//! Paths are relative to `DIR` (or absolute). With layout `faces` a label is the six cube faces
//! side by side, `[n, 6n]`, in the project's strip order F R B L U D, each face as E2C samples it
//! (`pano_geometry::SampleMap::e2c`; depth along the face's axis, as a perspective teacher
//! gives it); with `erp` a label is `[h, 2h]` on the panorama's pixels. A label pixel is valid
//! where the mask (if any) is non-zero and the value is finite (and, for depth, positive).
//! The loss aligns every face (or ERP label) by its own scale and shift, so `relative` and
//! `metric` labels are used alike; the declaration is recorded for the user.

use std::fmt;
use std::path::{Path, PathBuf};

use pano_geometry::Image;

use crate::DataError;
use crate::io::read_rgb;
use crate::npy::read_npy;
use crate::resize::{Filter, resize};

pub mod augment;
pub mod synthetic;

/// The manifest's file name inside a pseudo-label folder.
pub const MANIFEST: &str = "manifest.json";

/// What a label's values are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelKind {
    /// Distance (larger is farther); turned into disparity `1/d` on load.
    Depth,
    /// Inverse depth (larger is nearer), as relative teachers (MiDaS, Depth Anything) give it.
    Disparity,
}

/// Whether a label is up to an unknown scale and shift or in metres.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelScale {
    /// Affine-invariant: known up to a scale and shift.
    Relative,
    /// In metres (or inverse metres).
    Metric,
}

/// How a label is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelLayout {
    /// Six cube faces side by side, `[n, 6n]`, faces F R B L U D.
    Faces,
    /// An equirectangular map, `[h, 2h]`.
    Erp,
}

/// One panorama of the folder.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// The panorama (PNG, JPEG or EXR, 2:1).
    pub rgb: PathBuf,
    /// Its label (`.npy`).
    pub label: PathBuf,
    /// Its mask (`.npy` of the label's shape, non-zero valid), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<PathBuf>,
}

/// The contents of `manifest.json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// What the labels hold.
    pub kind: LabelKind,
    /// Relative or metric.
    pub scale: LabelScale,
    /// Faces or ERP.
    pub layout: LabelLayout,
    /// One entry per panorama.
    pub panoramas: Vec<Entry>,
}

/// A panorama and its label at a training size: RGB `[h, 2h]`, and disparity and validity
/// (1 valid, 0 not; the disparity is 0 where invalid) as `[h/2, 3h]` face strips or `[h, 2h]`
/// ERP maps.
#[derive(Clone, Debug, PartialEq)]
pub struct PseudoSample {
    /// RGB in `[0, 1]`.
    pub rgb: Image,
    /// Disparity of the teacher, 0 where invalid.
    pub disparity: Image,
    /// 1.0 where the label is valid, else 0.0.
    pub valid: Image,
}

/// An opened pseudo-label folder.
#[derive(Clone, Debug)]
pub struct PseudoLabels {
    root: PathBuf,
    manifest: Manifest,
}

impl PseudoLabels {
    /// Read and parse `dir/manifest.json` (an error names the file and what was expected).
    pub fn open(dir: &Path) -> Result<Self, DataError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|cause| DataError::Io {
            path: path.clone(),
            cause,
        })?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| DataError::Format {
            path: path.clone(),
            expected: "a pseudo-label manifest: {\"kind\": \"depth\"|\"disparity\", \
                           \"scale\": \"relative\"|\"metric\", \"layout\": \"faces\"|\"erp\", \
                           \"panoramas\": [{\"rgb\", \"label\", \"mask\"?}]}"
                .into(),
            found: e.to_string(),
        })?;
        if manifest.panoramas.is_empty() {
            return Err(DataError::Format {
                path,
                expected: "at least one panorama".into(),
                found: "an empty \"panoramas\" list".into(),
            });
        }
        Ok(Self {
            root: dir.to_path_buf(),
            manifest,
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Panoramas listed.
    pub fn len(&self) -> usize {
        self.manifest.panoramas.len()
    }

    /// Whether none is listed (never, once opened).
    pub fn is_empty(&self) -> bool {
        self.manifest.panoramas.is_empty()
    }

    fn path(&self, p: &Path) -> PathBuf {
        self.root.join(p)
    }

    /// Panorama `index` at its stored sizes, validated (see the module).
    pub fn load_native(&self, index: usize) -> Result<PseudoSample, DataError> {
        let entry = &self.manifest.panoramas[index];
        let rgb_path = self.path(&entry.rgb);
        let rgb = read_rgb(&rgb_path)?;
        if rgb.width != 2 * rgb.height {
            return Err(DataError::Size {
                path: rgb_path,
                message: format!(
                    "a panorama must be 2:1, this one is {}×{}",
                    rgb.height, rgb.width
                ),
            });
        }
        let label_path = self.path(&entry.label);
        let label = read_npy(&label_path)?;
        self.check_label_shape(&label_path, &label)?;
        let mask = match &entry.mask {
            None => None,
            Some(m) => {
                let mask_path = self.path(m);
                let mask = read_npy(&mask_path)?;
                if (mask.height, mask.width) != (label.height, label.width) {
                    return Err(DataError::Size {
                        path: mask_path,
                        message: format!(
                            "a mask must have its label's shape [{}, {}], this one is [{}, {}]",
                            label.height, label.width, mask.height, mask.width
                        ),
                    });
                }
                Some(mask)
            }
        };
        let (disparity, valid) = self.to_disparity(&label, mask.as_ref());
        if !valid.data.iter().any(|&v| v > 0.0) {
            return Err(DataError::Format {
                path: label_path,
                expected: self.valid_rule().into(),
                found: "no valid pixel".into(),
            });
        }
        Ok(PseudoSample {
            rgb,
            disparity,
            valid,
        })
    }

    /// Panorama `index` at the training size `height` (width `2·height`): RGB bicubic, labels
    /// and masks nearest (each face stays a face: strip widths are six faces).
    pub fn load(&self, index: usize, height: usize) -> Result<PseudoSample, DataError> {
        let s = self.load_native(index)?;
        let (lh, lw) = match self.manifest.layout {
            LabelLayout::Faces => (height / 2, 3 * height),
            LabelLayout::Erp => (height, 2 * height),
        };
        let near = |img: Image| {
            if (img.height, img.width) == (lh, lw) {
                img
            } else {
                resize(&img, lh, lw, Filter::Nearest)
            }
        };
        let rgb = if s.rgb.height == height {
            s.rgb
        } else {
            resize(&s.rgb, height, 2 * height, Filter::Cubic)
        };
        Ok(PseudoSample {
            rgb,
            disparity: near(s.disparity),
            valid: near(s.valid),
        })
    }

    fn check_label_shape(&self, path: &Path, label: &Image) -> Result<(), DataError> {
        let (h, w) = (label.height, label.width);
        let (ok, expected) = match self.manifest.layout {
            LabelLayout::Faces => (h >= 2 && w == 6 * h, "six cube faces side by side, [n, 6n]"),
            LabelLayout::Erp => (h >= 2 && w == 2 * h, "an ERP map, [h, 2h]"),
        };
        if ok {
            return Ok(());
        }
        Err(DataError::Size {
            path: path.to_path_buf(),
            message: format!("expected {expected} (layout in {MANIFEST}), found [{h}, {w}]"),
        })
    }

    fn valid_rule(&self) -> &'static str {
        match self.manifest.kind {
            LabelKind::Depth => "at least one valid pixel (finite depth > 0 where the mask is set)",
            LabelKind::Disparity => "at least one valid pixel (finite where the mask is set)",
        }
    }

    /// Disparity and validity of a label (see the module for the rule).
    fn to_disparity(&self, label: &Image, mask: Option<&Image>) -> (Image, Image) {
        let n = label.data.len();
        let mut disparity = Vec::with_capacity(n);
        let mut valid = Vec::with_capacity(n);
        for k in 0..n {
            let v = label.data[k];
            let masked = mask.is_some_and(|m| m.data[k] == 0.0 || m.data[k].is_nan());
            let d = match self.manifest.kind {
                LabelKind::Depth if v > 0.0 && v.is_finite() => Some(1.0 / v),
                LabelKind::Disparity if v.is_finite() => Some(v),
                _ => None,
            };
            match d.filter(|d| !masked && d.is_finite()) {
                Some(d) => {
                    disparity.push(d);
                    valid.push(1.0);
                }
                None => {
                    disparity.push(0.0);
                    valid.push(0.0);
                }
            }
        }
        let (h, w) = (label.height, label.width);
        (Image::new(h, w, 1, disparity), Image::new(h, w, 1, valid))
    }
}

/// What `pano data check --pseudo-labels` found.
#[derive(Debug)]
pub struct PseudoReport {
    /// The folder.
    pub root: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// Panoramas whose files read and validate.
    pub ok: usize,
    /// The others: entry index (0-based, in `panoramas`) and the error (it names the file).
    pub problems: Vec<(usize, DataError)>,
    /// Fraction of valid label pixels over the readable panoramas.
    pub valid_fraction: f64,
}

impl PseudoReport {
    /// Whether anything is wrong (the CLI then exits non-zero).
    pub fn has_problems(&self) -> bool {
        !self.problems.is_empty()
    }
}

/// Validate every panorama of the pseudo-label folder `dir`. `progress` is called once per
/// panorama. Fails only if the manifest cannot be read; every other problem is in the report.
pub fn check_pseudo(dir: &Path, progress: &dyn Fn()) -> Result<PseudoReport, DataError> {
    let labels = PseudoLabels::open(dir)?;
    let (mut ok, mut problems, mut valid, mut pixels) = (0, Vec::new(), 0usize, 0usize);
    for i in 0..labels.len() {
        match labels.load_native(i) {
            Ok(s) => {
                ok += 1;
                valid += s.valid.data.iter().filter(|&&v| v > 0.0).count();
                pixels += s.valid.data.len();
            }
            Err(e) => problems.push((i, e)),
        }
        progress();
    }
    Ok(PseudoReport {
        root: dir.to_path_buf(),
        manifest: labels.manifest,
        ok,
        problems,
        valid_fraction: valid as f64 / pixels.max(1) as f64,
    })
}

impl fmt::Display for PseudoReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.manifest;
        writeln!(
            f,
            "pseudo-labels {} ({:?} {:?}, layout {:?})",
            self.root.display(),
            m.scale,
            m.kind,
            m.layout
        )?;
        writeln!(
            f,
            "  panoramas listed: {}, readable and valid: {}; valid label pixels: {:.1}%",
            m.panoramas.len(),
            self.ok,
            100.0 * self.valid_fraction
        )?;
        for (i, e) in &self.problems {
            writeln!(f, "    panorama {i}: {}", crate::describe(e))?;
        }
        write!(f, "{}", crate::check::verdict(self.has_problems()))
    }
}

#[cfg(test)]
mod tests;
