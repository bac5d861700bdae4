//! `pano eval`'s scoring: the named protocols of [`pano_train::protocol`] over a split, of a
//! network's predictions or of the depth files any method wrote (`--predictions DIR`), printed
//! as one table per protocol and written as `metrics.json` (the protocols and their parameters
//! with every number) and `per_image.csv`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use clap::Args;
use pano_data::io::write_atomic;
use pano_data::io::{DepthFormat, read_depth};
use pano_data::npy::read_npy;
use pano_data::prediction::PredKind;
use pano_data::resize::{Filter, resize};
use pano_data::{Batch, Dataset};
use pano_geometry::depth::is_valid_depth;
use pano_geometry::{Erp, Image};
use pano_train::metrics::DepthMetrics;
use pano_train::protocol::{Breakdown, ImageScore, ImageView, Protocol, Scoring, Summary, Weight};

use crate::choice;
use crate::progress::Progress;

/// The scoring flags of `pano eval`.
#[derive(Args, Debug)]
pub struct ScoreArgs {
    /// Protocols, comma-separated or repeated: unifuse (the reference's, the default),
    /// unifuse-fixed, median, lsq-scale, affine, affine-disparity (README, "Comparing methods").
    #[arg(long, value_delimiter = ',', value_parser = choice::protocol())]
    protocol: Vec<Protocol>,
    /// Pixel weights: uniform (every paper's), or solid-angle (cos latitude, the sphere summing
    /// to 4π).
    #[arg(long, value_parser = choice::weight(), default_value = "uniform")]
    weight: Weight,
    /// The pole band of the breakdown: pixels above this |latitude|.
    #[arg(long, value_name = "DEGREES", default_value_t = 60.0, value_parser = parse_band)]
    pole_band: f64,
    /// The seam band of the breakdown: the columns within this fraction of the width of ±180°,
    /// on each side.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.02, value_parser = parse_fraction)]
    seam_fraction: f64,
    /// Score the depth files in DIR, written by any method, instead of a checkpoint: for each
    /// sample `NAME_depth.npy` (as `pano predict` writes), `NAME.npy`, `NAME_depth.exr`,
    /// `NAME.exr` or, with --pred-scale, `NAME_depth.png` / `NAME_depth_mm.png`; NAME the RGB
    /// file's stem or its path relative to the data folder.
    #[arg(long, value_name = "DIR", conflicts_with = "checkpoint")]
    predictions: Option<PathBuf>,
    /// Read 16-bit PNG predictions, at this many stored units per metre (1000: millimetres;
    /// 4000: Matterport3D's convention).
    #[arg(long, value_name = "UNITS", requires = "predictions", value_parser = parse_scale)]
    pred_scale: Option<f32>,
    /// What the prediction files, or the network (`--output-kind`), hold: depth, or disparity
    /// (1/d up to the fitted scale).
    #[arg(long, visible_alias = "output-kind", value_parser = choice::pred_kind(), default_value = "depth")]
    pred_kind: PredKind,
    /// With --predictions, the ground truth's rows (width twice that; predictions of another
    /// size are resized to it bilinearly); with a plain state dict, the network's.
    #[arg(long, default_value_t = 512)]
    height: usize,
}

fn parse_band(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..90.0).contains(&v) => Ok(v),
        _ => Err(format!(
            "`{s}` is not a latitude in degrees in [0, 90) (e.g. 60)"
        )),
    }
}

fn parse_fraction(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 0.5 => Ok(v),
        _ => Err(format!(
            "`{s}` is not a fraction of the width in (0, 0.5] (e.g. 0.02)"
        )),
    }
}

fn parse_scale(s: &str) -> std::result::Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "`{s}` is not a positive number of units per metre (e.g. 1000)"
        )),
    }
}

impl ScoreArgs {
    /// The prediction folder, if scoring files.
    pub fn predictions(&self) -> Option<&Path> {
        self.predictions.as_deref()
    }

    /// The ground-truth height for `--predictions`, the network's for a plain state dict.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The protocols asked for: `--protocol`, plus `median` with `--median-align` (its alias);
    /// `unifuse` when neither is given.
    pub fn protocols(&self, median_align: bool) -> Vec<Protocol> {
        let mut list = self.protocol.clone();
        if median_align && !list.contains(&Protocol::MEDIAN) {
            list.push(Protocol::MEDIAN);
        }
        if list.is_empty() {
            list.push(Protocol::UNIFUSE);
        }
        list.dedup();
        list
    }

    /// The settings every protocol shares.
    pub fn scoring(&self) -> Scoring {
        Scoring {
            weight: self.weight,
            pred_kind: self.pred_kind,
            pole_band_deg: self.pole_band,
            seam_fraction: self.seam_fraction,
        }
    }

    /// The name of the default output folder's protocol part: empty for the reference's
    /// protocol alone, so `eval` and `eval --protocol median` never write one folder.
    pub fn folder_tag(&self, protocols: &[Protocol]) -> String {
        let mut tag: Vec<&str> = protocols.iter().map(|p| p.name).collect();
        if self.weight != Weight::Uniform {
            tag.push(self.weight.name());
        }
        if tag == [Protocol::UNIFUSE.name] {
            String::new()
        } else {
            format!("-{}", tag.join("+"))
        }
    }
}

/// Per-image scores under each protocol.
pub struct Scores {
    protocols: Vec<Protocol>,
    scoring: Scoring,
    names: Vec<String>,
    /// `per[k][i]`: image `i` under protocol `k`.
    per: Vec<Vec<ImageScore>>,
}

impl Scores {
    /// No image yet.
    pub fn new(protocols: Vec<Protocol>, scoring: Scoring) -> Self {
        let per = vec![Vec::new(); protocols.len()];
        Self {
            protocols,
            scoring,
            names: Vec::new(),
            per,
        }
    }

    /// Score one image under every protocol; one without a valid pixel is left out.
    pub fn add(&mut self, name: String, image: &ImageView) {
        let scores: Option<Vec<ImageScore>> = self
            .protocols
            .iter()
            .map(|p| p.score(&self.scoring, image))
            .collect();
        if let Some(scores) = scores {
            self.names.push(name);
            for (list, s) in self.per.iter_mut().zip(scores) {
                list.push(s);
            }
        }
    }

    /// Score a batch's predictions (`b·h·w` metres), named by `name(i)`.
    pub fn add_batch(&mut self, batch: &Batch, pred: &[f32], name: impl Fn(usize) -> String) {
        let [h, w] = batch.host.size;
        for i in 0..batch.host.len() {
            let px = i * h * w..(i + 1) * h * w;
            let view = ImageView {
                gt: &batch.host.depth[px.clone()],
                pred: &pred[px.clone()],
                mask: &batch.host.mask[px],
                erp: Erp::new(h, w),
            };
            self.add(name(i), &view);
        }
    }

    /// Print one table per protocol under `title`, write `metrics.json` (`about`'s fields, the
    /// scoring settings, each protocol with its parameters and summary, and `metrics`: the first
    /// protocol's nine metrics) and `per_image.csv` into `out`.
    pub fn write(&self, title: &str, about: serde_json::Value, out: &Path) -> Result<()> {
        let summaries: Vec<Summary> = self
            .per
            .iter()
            .map(|s| Summary::of(s))
            .collect::<Option<_>>()
            .context("no image has a valid depth pixel")?;
        for (p, s) in self.protocols.iter().zip(&summaries) {
            print_table(title, p, s, &self.scoring);
        }
        let mut json = about;
        let protocols: Vec<serde_json::Value> = self
            .protocols
            .iter()
            .zip(&summaries)
            .map(|(p, s)| serde_json::json!({ "protocol": p, "summary": s }))
            .collect();
        let fields = json.as_object_mut().expect("an object");
        fields.insert("images".into(), self.names.len().into());
        fields.insert("scoring".into(), serde_json::to_value(self.scoring)?);
        fields.insert("protocols".into(), protocols.into());
        fields.insert(
            "metrics".into(),
            serde_json::to_value(summaries[0].metrics)?,
        );
        let path = out.join("metrics.json");
        write_atomic(
            &path,
            (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
        )?;
        eprintln!("wrote {}", path.display());
        let path = out.join("per_image.csv");
        write_atomic(&path, self.csv().as_bytes())?;
        eprintln!("wrote {}", path.display());
        Ok(())
    }

    /// `image,protocol,scale,shift,<nine metrics>,seam_jump`, one row per image and protocol.
    fn csv(&self) -> String {
        let mut text = format!(
            "image,protocol,scale,shift,{},seam_jump\n",
            DepthMetrics::COLUMNS.join(",")
        );
        for (p, scores) in self.protocols.iter().zip(&self.per) {
            for (name, s) in self.names.iter().zip(scores) {
                let values = s.all.values().map(|v| v.to_string()).join(",");
                let _ = writeln!(
                    text,
                    "{},{},{},{},{values},{}",
                    csv_field(name),
                    p.name,
                    s.alignment.scale,
                    s.alignment.shift,
                    s.seam_jump
                );
            }
        }
        text
    }
}

/// A CSV field, quoted if it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[allow(clippy::print_stdout)] // the metric tables are the command's output
fn print_table(title: &str, p: &Protocol, s: &Summary, scoring: &Scoring) {
    let row = |m: &DepthMetrics| m.values().map(|v| format!("{v:>9.4}")).join("");
    println!(
        "{title} ({} images, per-image mean), protocol {} ({} weights): {}",
        s.images,
        p.name,
        scoring.weight.name(),
        p.source
    );
    println!(
        "{}",
        DepthMetrics::NAMES.map(|n| format!("{n:>9}")).join("")
    );
    println!("{}", row(&s.metrics));
    let [a, b] = s.abs_rel_ci95;
    let [c, d] = s.a1_ci95;
    println!("  95% bootstrap intervals: AbsRel [{a:.4}, {b:.4}], δ<1.25 [{c:.4}, {d:.4}]");
    if let Some(Breakdown {
        metrics: m,
        images: n,
    }) = &s.poles
    {
        println!(
            "{}  poles |lat| > {}° ({n} images)",
            row(m),
            scoring.pole_band_deg
        );
    }
    if let Some(Breakdown {
        metrics: m,
        images: n,
    }) = &s.seam
    {
        println!(
            "{}  seam, {}% of the width each side ({n} images)",
            row(m),
            100.0 * scoring.seam_fraction
        );
    }
    println!(
        "  seam discontinuity (mean relative jump between the first and last columns): {:.4}",
        s.seam_jump
    );
}

/// Score the prediction files in `dir` against every sample of `dataset` (its ground truth at
/// the dataset's size). Every sample's file is found before any is read, so a missing one
/// stops the command at once.
pub fn score_files(
    dir: &Path,
    dataset: &Dataset,
    args: &ScoreArgs,
    scores: &mut Scores,
) -> Result<()> {
    ensure!(
        dir.is_dir(),
        "--predictions {}: not a folder",
        dir.display()
    );
    let files: Vec<PathBuf> = (0..dataset.len())
        .map(|i| find_prediction(dir, &dataset.sample_name(i), args.pred_scale.is_some()))
        .collect::<Result<_>>()?;
    let mut progress = Progress::new("score", files.len() as u64);
    for (index, file) in files.iter().enumerate() {
        let gt = dataset.load(index)?.depth;
        let pred = read_prediction(file, args.pred_scale)?;
        let pred = if (pred.height, pred.width) == (gt.height, gt.width) {
            pred
        } else {
            resize(&pred, gt.height, gt.width, Filter::Linear)
        };
        let mask: Vec<f32> = gt
            .data
            .iter()
            .map(|&d| f32::from(u8::from(is_valid_depth(d))))
            .collect();
        let view = ImageView {
            gt: &gt.data,
            pred: &pred.data,
            mask: &mask,
            erp: Erp::new(gt.height, gt.width),
        };
        scores.add(dataset.sample_name(index), &view);
        progress.inc(&file.display().to_string());
    }
    progress.finish(&format!("{} predictions", files.len()));
    Ok(())
}

/// The one prediction file of sample `name` (its RGB path relative to the data folder) in `dir`.
fn find_prediction(dir: &Path, name: &str, png: bool) -> Result<PathBuf> {
    let rel = Path::new(name).with_extension("");
    let stem = rel.file_name().map(PathBuf::from).unwrap_or_default();
    let mut bases = vec![dir.join(&stem)];
    if rel != stem {
        bases.push(dir.join(&rel));
    }
    let names: &[&str] = if png {
        &["_depth.png", "_depth_mm.png"]
    } else {
        &["_depth.npy", ".npy", "_depth.exr", ".exr"]
    };
    let mut looked = Vec::new();
    let mut found = Vec::new();
    for base in &bases {
        for tail in names {
            let path = PathBuf::from(format!("{}{tail}", base.display()));
            if path.is_file() {
                found.push(path.clone());
            }
            looked.push(path);
        }
    }
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => bail!(
            "no prediction for sample {name}: looked for {}",
            looked
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => bail!(
            "sample {name} has more than one prediction: {} (keep one)",
            found
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A prediction file as stored: `.npy` (float), `.exr` (float) or a 16-bit PNG divided by
/// `pred_scale`.
fn read_prediction(path: &Path, pred_scale: Option<f32>) -> Result<Image> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    Ok(match (ext, pred_scale) {
        ("npy", _) => read_npy(path)?,
        ("exr", _) => read_depth(path, DepthFormat::Exr)?,
        ("png", Some(per_metre)) => read_depth(path, DepthFormat::U16Png { per_metre })?,
        _ => bail!(
            "{}: not a .npy, .exr or (with --pred-scale) 16-bit .png file",
            path.display()
        ),
    })
}
