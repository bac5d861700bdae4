//! `pano data check` (what is wrong with a dataset copy), `pano data preview` (pictures of
//! what the loader produces: RGB, network input, colour depth, cube strip), `pano data
//! synthesize` (stand-in copies) and `pano data prepare` (the official downloads turned into
//! the files the reference's split lists name).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail, ensure};
use burn::prelude::*;
use clap::{Args, Subcommand};
use pano_data::MAX_IMAGE_HEIGHT;
use pano_data::io::write_rgb;
use pano_data::picture::{DepthScale, depth_picture, masked};
use pano_data::{
    Augment, DatasetKind, Loader, LoaderConfig, OpenOptions, Split, SplitSpec, chw_image,
    denormalised, open,
};
use pano_geometry::Image;
use pano_geometry::depth::mask_is_valid;

use crate::choice;
use crate::output::create_folder;
use crate::progress::Progress;

/// Arguments of `pano data`.
#[derive(Args, Debug)]
pub struct DataArgs {
    #[command(subcommand)]
    command: DataCommand,
}

#[derive(Subcommand, Debug)]
enum DataCommand {
    /// Read every sample of a split list and report missing, undecodable and wrongly sized
    /// files (with their split lines) and depth statistics; exits non-zero on any problem.
    Check(CheckArgs),
    /// Write a few samples as the loader produces them (RGB, network input, colour depth,
    /// cube strip) as PNGs.
    Preview(PreviewArgs),
    /// Write rendered rooms in a dataset's file formats and layout, one per line of a split
    /// list: a stand-in copy for trying `data check`, training and evaluation without the data.
    Synthesize(SynthesizeArgs),
    /// Write synthetic rooms with stand-in pseudo-labels made from their ground truth (per cube
    /// face: disparity with a random scale and shift, noise, holes), in the pseudo-label folder
    /// format that `pano train --pseudo-labels` reads.
    SynthesizePseudo(SynthesizePseudoArgs),
    /// Make the files the reference's split lists name from an official download: the
    /// Matterport3D panoramas (stitched from skybox faces and depth views) or the Stanford2D3D
    /// RGB with filled poles. No MATLAB or Python needed.
    Prepare(PrepareArgs),
}

/// Arguments of `pano data prepare`.
#[derive(Args, Debug)]
struct PrepareArgs {
    #[command(subcommand)]
    dataset: PrepareDataset,
}

#[derive(Subcommand, Debug)]
enum PrepareDataset {
    /// Stitch `<scan>/pano_skybox_color/<uuid>.jpg` (skybox faces → ERP) and
    /// `<scan>/pano_depth/<uuid>.png` (18 undistorted depth views → ERP, uint16 m × 4000) for
    /// every panorama, as the reference's `stitch.m` does.
    #[command(name = "matterport3d")]
    Matterport3d(MatterportArgs),
    /// Fill the black poles of the RGB into `<area>/rgb_/` (the authors'
    /// `preprocess_s2d3d.py`, Telea inpainting) and put the depth beside it in `<area>/depth/`.
    #[command(name = "stanford2d3d")]
    Stanford2d3d(StanfordArgs),
}

/// Options of every `pano data prepare`.
#[derive(Args, Debug)]
struct RunArgs {
    /// Panoramas prepared at once; each holds one panorama's inputs in memory (about 150 MB
    /// for Matterport3D). Default: the number of CPUs.
    #[arg(long)]
    workers: Option<usize>,
    /// Leave panoramas whose outputs all exist alone (to continue an interrupted run).
    #[arg(long)]
    skip_existing: bool,
    /// Report bad panoramas (missing or unreadable files, bad poses, a `.conf` out of order)
    /// at the end and go on, instead of stopping at the first.
    #[arg(long)]
    skip_bad: bool,
}

impl RunArgs {
    fn options(&self) -> pano_prepare::RunOptions {
        let default = pano_prepare::RunOptions::default();
        pano_prepare::RunOptions {
            workers: self.workers.unwrap_or(default.workers).max(1),
            skip_existing: self.skip_existing,
            skip_bad: self.skip_bad,
        }
    }
}

/// Arguments of `pano data prepare matterport3d`.
#[derive(Args, Debug)]
struct MatterportArgs {
    /// The download: a folder of scans (`<scan>/<folder>.zip` as download_mp.py saves them,
    /// or unpacked as `<scan>/<folder>/` or `<scan>/<scan>/<folder>/`; a `v1/scans` inside is
    /// found).
    #[arg(long)]
    raw: PathBuf,
    /// Output root (`--data-path` of training).
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Only these scans (comma-separated), e.g. the 90 of the reference's split lists.
    #[arg(long, value_delimiter = ',')]
    scans: Option<Vec<String>>,
    /// Output width (height is half); the reference's is 2048.
    #[arg(long, default_value_t = 2048)]
    width: usize,
    /// JPEG quality of the RGB (MATLAB's default, 75, as in the reference).
    #[arg(long, default_value_t = 75, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: u8,
    /// Convert z-depth to the exact Euclidean distance instead of the reference's
    /// approximation (up to 3.6 % short at the view edges). Off by default, for parity.
    #[arg(long)]
    exact_depth: bool,
    #[command(flatten)]
    run: RunArgs,
}

/// Arguments of `pano data prepare stanford2d3d`.
#[derive(Args, Debug)]
struct StanfordArgs {
    /// The download: `area_N/pano/rgb/*_rgb.png` (official) or `area_N/rgb/*_rgb.png`.
    #[arg(long)]
    raw: PathBuf,
    /// Output root, getting `area_N/rgb_/` and `area_N/depth/` (default: in place, `--raw`).
    #[arg(short, long, value_name = "DIR")]
    out: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

/// Arguments of `pano data synthesize`.
#[derive(Args, Debug)]
struct SynthesizeArgs {
    /// Dataset whose formats and layout to write.
    #[arg(long, value_parser = choice::dataset())]
    dataset: DatasetKind,
    /// Split list naming the files to write (`<rgb> <depth>` per line).
    #[arg(long, value_name = "FILE")]
    list: PathBuf,
    /// Root to write them under.
    #[arg(long)]
    data_path: PathBuf,
    /// Panorama height (width is twice that).
    #[arg(long, default_value_t = 256)]
    height: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Overwrite files that exist (without it, any existing file is an error and nothing is
    /// written).
    #[arg(long)]
    force: bool,
}

/// Arguments of `pano data synthesize-pseudo`.
#[derive(Args, Debug)]
struct SynthesizePseudoArgs {
    /// Output folder (created if missing).
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Rooms to write.
    #[arg(short = 'n', long, default_value_t = 200)]
    count: usize,
    /// Index of the first room. The synthetic splits of a run use rooms 0 to train + val +
    /// test − 1 (232 by default) of its seed; start at or above that for rooms no split has.
    #[arg(long, default_value_t = 1000)]
    first: u64,
    /// Scene seed (a run draws its synthetic rooms from its `seed`).
    #[arg(long, default_value_t = 100)]
    seed: u64,
    /// Panorama height (width twice that; faces of half the height).
    #[arg(long, default_value_t = 64)]
    height: usize,
    /// Replace an existing manifest.
    #[arg(long)]
    force: bool,
}

/// Arguments of `pano data check`.
#[derive(Args, Debug)]
#[command(group(
    clap::ArgGroup::new("which")
        .required(true)
        .args(["list", "split", "pseudo_labels"])
))]
struct CheckArgs {
    /// Dataset format.
    #[arg(long, value_parser = choice::dataset(), required_unless_present = "pseudo_labels")]
    dataset: Option<DatasetKind>,
    /// Dataset root; split-list paths are relative to it.
    #[arg(long, required_unless_present = "pseudo_labels")]
    data_path: Option<PathBuf>,
    /// Split list (`<rgb> <depth>` per line), e.g. matterport3d_test.txt.
    #[arg(long, value_name = "FILE")]
    list: Option<PathBuf>,
    /// Or a split by name, its list `<dataset>_<split>.txt` read from --splits.
    #[arg(long, value_parser = choice::split())]
    split: Option<Split>,
    /// Folder of split lists, for --split [default: --data-path].
    #[arg(long, value_name = "DIR", requires = "split")]
    splits: Option<PathBuf>,
    /// Check a pseudo-label folder (its `manifest.json` and every panorama, label and mask it
    /// lists) instead of a dataset.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["dataset", "data_path", "list", "split"])]
    pseudo_labels: Option<PathBuf>,
}

impl CheckArgs {
    /// The split list to check: --list, or the list of --split in --splits.
    fn list(&self, dataset: DatasetKind, data_path: &Path) -> Result<PathBuf> {
        match (&self.list, self.split) {
            (Some(list), _) => Ok(list.clone()),
            (None, Some(split)) => {
                let dir = self.splits.as_deref().unwrap_or(data_path);
                Ok(dataset.split_list(dir, split)?)
            }
            (None, None) => unreachable!("clap requires --list, --split or --pseudo-labels"),
        }
    }
}

/// Arguments of `pano data preview`.
#[derive(Args, Debug)]
struct PreviewArgs {
    /// Dataset.
    #[arg(long, value_parser = choice::dataset(), default_value = "synthetic")]
    dataset: DatasetKind,
    /// Dataset root (file datasets).
    #[arg(long)]
    data_path: Option<PathBuf>,
    /// Split list (file datasets; `<rgb> <depth>` per line).
    #[arg(long, value_name = "FILE")]
    list: Option<PathBuf>,
    /// Which split (for synthetic: which index range; for files: train enables the repeat).
    #[arg(long, value_parser = choice::split(), default_value = "val")]
    split: Split,
    /// Samples to write.
    #[arg(short = 'n', long, default_value_t = 4)]
    count: usize,
    /// Panorama height (width is twice that).
    #[arg(long, default_value_t = 256)]
    height: usize,
    /// Apply the training augmentations (yaw roll, flip, colour jitter).
    #[arg(long)]
    augment: bool,
    /// Shuffle with this seed (also the augmentation seed and the synthetic scene seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (created if missing).
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
}

/// Run `pano data ...`.
pub fn run(args: DataArgs) -> Result<()> {
    match args.command {
        DataCommand::Check(a) => check(a),
        DataCommand::Preview(a) => preview(a),
        DataCommand::Prepare(a) => prepare(a),
        DataCommand::SynthesizePseudo(a) => {
            ensure!(
                (4..=MAX_IMAGE_HEIGHT).contains(&a.height) && a.height.is_multiple_of(2),
                "--height must be even, from 4 to {MAX_IMAGE_HEIGHT}, got {}",
                a.height
            );
            ensure!(a.count > 0, "--count must be at least 1");
            pano_data::pseudo::synthetic::write_synthetic_pseudo(
                &a.out, a.seed, a.first, a.count, a.height, a.force,
            )?;
            writeln!(
                std::io::stderr(),
                "wrote {} pseudo-labelled rooms under {}",
                a.count,
                a.out.display()
            )?;
            Ok(())
        }
        DataCommand::Synthesize(a) => {
            ensure!(
                (2..=MAX_IMAGE_HEIGHT).contains(&a.height) && a.height.is_multiple_of(2),
                "--height must be even, from 2 to {MAX_IMAGE_HEIGHT}, got {}",
                a.height
            );
            let copy = pano_data::mock::write_synthetic_copy(
                a.dataset,
                &a.data_path,
                &a.list,
                a.height,
                a.seed,
                a.force,
            )?;
            for notice in copy.stale.iter().filter_map(|s| s.notice()) {
                writeln!(std::io::stderr(), "{notice}")?;
            }
            writeln!(
                std::io::stderr(),
                "wrote {} {} samples under {}",
                copy.samples,
                a.dataset,
                a.data_path.display()
            )?;
            Ok(())
        }
    }
}

fn prepare(args: PrepareArgs) -> Result<()> {
    use pano_prepare::{Done, Outcome, matterport3d, stanford2d3d};
    let (label, summary) = match args.dataset {
        PrepareDataset::Matterport3d(a) => {
            let options = matterport3d::Options {
                width: a.width,
                jpeg_quality: a.jpeg_quality,
                exact_depth: a.exact_depth,
            };
            let run = a.run.options();
            let plan =
                matterport3d::plan(&a.raw, a.scans.as_deref(), &a.out, options, run.skip_bad)?;
            let progress = Mutex::new(Progress::new("matterport3d", plan.jobs.len() as u64));
            let on_done = |d: &Done| on_panorama(&progress, d);
            let summary = matterport3d::run(plan, &run, &on_done)?;
            finish(progress, &summary);
            ("matterport3d", summary)
        }
        PrepareDataset::Stanford2d3d(a) => {
            let out = a.out.as_deref().unwrap_or(&a.raw);
            let jobs = stanford2d3d::plan(&a.raw, out)?;
            let progress = Mutex::new(Progress::new("stanford2d3d", jobs.len() as u64));
            let on_done = |d: &Done| on_panorama(&progress, d);
            let summary = stanford2d3d::run(&jobs, &a.run.options(), &on_done)?;
            finish(progress, &summary);
            ("stanford2d3d", summary)
        }
    };
    fn on_panorama(progress: &Mutex<Progress>, d: &Done) {
        let what = match d.outcome {
            Outcome::Written => "written",
            Outcome::Skipped => "skipped (exists)",
            Outcome::Failed(_) => "FAILED",
        };
        let mut p = progress.lock().expect("progress lock");
        p.inc(&format!("{} {what}", d.name));
    }
    fn finish(progress: Mutex<Progress>, summary: &pano_prepare::Summary) {
        let p = progress.into_inner().expect("progress lock");
        p.finish(&format!(
            "{} written, {} skipped, {} failed",
            summary.written,
            summary.skipped,
            summary.failed.len()
        ));
    }
    writeln!(std::io::stderr(), "{label}: {summary}")?;
    if !summary.failed.is_empty() {
        bail!(
            "{} {label} panoramas or scans failed (listed above)",
            summary.failed.len()
        );
    }
    Ok(())
}

fn check(args: CheckArgs) -> Result<()> {
    if let Some(dir) = &args.pseudo_labels {
        return check_pseudo(dir);
    }
    let (Some(dataset), Some(data_path)) = (args.dataset, args.data_path.as_deref()) else {
        unreachable!("clap requires --dataset and --data-path without --pseudo-labels")
    };
    ensure!(
        data_path.is_dir(),
        "data path {} is not a folder",
        data_path.display()
    );
    let list = args.list(dataset, data_path)?;
    let lines = std::fs::read_to_string(&list)
        .with_context(|| format!("reading the split list {}", list.display()))?
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .count();
    let progress = Mutex::new(Progress::new("check", lines as u64));
    let read = || progress.lock().expect("progress lock").inc("samples read");
    let report = pano_data::check::check(dataset, data_path, &list, &read)?;
    progress
        .into_inner()
        .expect("progress lock")
        .finish(&format!(
            "{} of {lines} samples without a problem",
            report.ok
        ));
    writeln!(std::io::stdout().lock(), "{report}")?;
    if report.has_problems() {
        bail!(
            "{} of {} samples of {} have problems (listed above)",
            report.lines - report.ok,
            report.lines,
            list.display()
        );
    }
    Ok(())
}

/// `pano data check --pseudo-labels DIR`.
fn check_pseudo(dir: &Path) -> Result<()> {
    let labels = pano_data::pseudo::PseudoLabels::open(dir)?;
    let progress = Mutex::new(Progress::new("check", labels.len() as u64));
    let read = || {
        progress
            .lock()
            .expect("progress lock")
            .inc("panoramas read")
    };
    let report = pano_data::pseudo::check_pseudo(dir, &read)?;
    progress
        .into_inner()
        .expect("progress lock")
        .finish(&format!(
            "{} of {} panoramas without a problem",
            report.ok,
            labels.len()
        ));
    writeln!(std::io::stdout().lock(), "{report}")?;
    if report.has_problems() {
        bail!(
            "{} of {} pseudo-labelled panoramas of {} have problems (listed above)",
            report.problems.len(),
            labels.len(),
            dir.display()
        );
    }
    Ok(())
}

/// A `[1, 3, h, w]` network input read back as an HWC RGB image (ImageNet normalisation undone).
fn network_input_image(t: Tensor<4>) -> Result<Image> {
    let [_, c, h, w] = t.dims();
    let chw: Vec<f32> = t
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading a tensor back: {e:?}"))?;
    Ok(chw_image(&denormalised(&chw), c, [h, w], 0))
}

fn preview(args: PreviewArgs) -> Result<()> {
    let split = match args.dataset {
        DatasetKind::Synthetic => SplitSpec::synthetic(args.split),
        _ => {
            let Some(list) = args.list.clone() else {
                bail!(
                    "--dataset {} needs --list FILE, its split list (e.g. {}_{}.txt)",
                    args.dataset,
                    args.dataset.name(),
                    args.split.name()
                )
            };
            SplitSpec::list(args.split, list)
        }
    };
    let opts = OpenOptions {
        synthetic_seed: args.seed.unwrap_or(0),
        ..OpenOptions::default()
    };
    let h = args.height;
    ensure!(
        (32..=MAX_IMAGE_HEIGHT).contains(&h) && h.is_multiple_of(2),
        "--height must be an even number from 32 to {MAX_IMAGE_HEIGHT}, got {h}"
    );
    let dataset = open(
        args.dataset,
        args.data_path.as_deref(),
        split,
        h,
        2 * h,
        &opts,
    )?;
    let config = LoaderConfig {
        shuffle: args.seed.is_some(),
        seed: args.seed.unwrap_or(0),
        workers: 2,
        augment: if args.augment {
            Augment::ALL
        } else {
            Augment::NONE
        },
        ..LoaderConfig::eval(1)
    };
    let device = Device::flex();
    let loader = Loader::new(dataset, config, &device);
    create_folder(&args.out)?;
    let mut out = std::io::stderr().lock();
    let mut written = 0;
    for (k, batch) in loader.epoch(0).take(args.count).enumerate() {
        let batch = batch?;
        let stem = |name: &str| args.out.join(format!("{k:03}_{name}.png"));
        write_rgb(&stem("rgb"), &batch.host.rgb_image(0))?;
        write_rgb(&stem("input"), &network_input_image(batch.equi)?)?;
        write_rgb(&stem("cube"), &network_input_image(batch.cube)?)?;
        let (depth, mask) = (batch.host.depth_image(0), batch.host.mask_image(0));
        let shown = masked(&depth, &mask);
        let ((lo, hi), how) = DepthScale::Auto.range(&shown.data);
        write_rgb(&stem("depth"), &depth_picture(&shown, (lo, hi), &how))?;
        let valid =
            mask.data.iter().filter(|&&m| mask_is_valid(m)).count() as f32 / mask.data.len() as f32;
        writeln!(
            out,
            "{}: sample {} depth {lo:.2}..{hi:.2} m (blue..red, {how}), {:.1}% valid",
            stem("*").display(),
            batch.indices[0],
            100.0 * valid
        )?;
        written += 1;
    }
    writeln!(
        out,
        "wrote {written} samples to {} (NNN_rgb, _input, _depth, _cube.png)",
        args.out.display()
    )?;
    Ok(())
}
