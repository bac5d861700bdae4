//! `pano data check` (what is wrong with a dataset copy) and `pano data preview` (pictures of
//! what the loader produces: RGB, network input, colour depth, cube strip).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail, ensure};
use burn::prelude::*;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use pano_data::colormap::{colorize, measured_range};
use pano_data::io::write_rgb;
use pano_data::{
    Augment, DatasetKind, IMAGENET_MEAN, IMAGENET_STD, Loader, LoaderConfig, OpenOptions, Split,
    SplitSel, SyntheticSplits, open,
};
use pano_geometry::Image;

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
}

/// Arguments of `pano data synthesize`.
#[derive(Args, Debug)]
struct SynthesizeArgs {
    /// Dataset whose formats and layout to write.
    #[arg(long, value_enum)]
    dataset: DatasetKind,
    /// Split list naming the files to write.
    #[arg(long)]
    split: PathBuf,
    /// Root to write them under.
    #[arg(long)]
    data_path: PathBuf,
    /// Panorama height (width is twice that).
    #[arg(long, default_value_t = 256)]
    height: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Arguments of `pano data check`.
#[derive(Args, Debug)]
struct CheckArgs {
    /// Dataset format.
    #[arg(long, value_enum)]
    dataset: DatasetKind,
    /// Dataset root; split-list paths are relative to it.
    #[arg(long)]
    data_path: PathBuf,
    /// Split list (`<rgb> <depth>` per line), e.g. matterport3d_test.txt.
    #[arg(long)]
    split: PathBuf,
}

/// Arguments of `pano data preview`.
#[derive(Args, Debug)]
struct PreviewArgs {
    /// Dataset.
    #[arg(long, value_enum, default_value = "synthetic")]
    dataset: DatasetKind,
    /// Dataset root (file datasets).
    #[arg(long)]
    data_path: Option<PathBuf>,
    /// Split list (file datasets).
    #[arg(long)]
    split: Option<PathBuf>,
    /// Which split (for synthetic: which index range; for files: train enables the repeat).
    #[arg(long, value_enum, default_value = "val")]
    split_name: Split,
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
    #[arg(short, long)]
    output: PathBuf,
}

/// Run `pano data ...`.
pub fn run(args: DataArgs) -> Result<()> {
    match args.command {
        DataCommand::Check(a) => check(a),
        DataCommand::Preview(a) => preview(a),
        DataCommand::Synthesize(a) => {
            ensure!(
                a.height >= 2 && a.height.is_multiple_of(2),
                "--height must be even, got {}",
                a.height
            );
            let n = pano_data::mock::write_synthetic_copy(
                a.dataset,
                &a.data_path,
                &a.split,
                a.height,
                a.seed,
            )?;
            writeln!(
                std::io::stderr(),
                "wrote {n} {} samples under {}",
                a.dataset,
                a.data_path.display()
            )?;
            Ok(())
        }
    }
}

fn check(args: CheckArgs) -> Result<()> {
    ensure!(
        args.data_path.is_dir(),
        "data path {} is not a folder",
        args.data_path.display()
    );
    let lines = std::fs::read_to_string(&args.split)
        .with_context(|| format!("reading {}", args.split.display()))?
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .count();
    let bar = ProgressBar::new(lines as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} samples read ({eta} left)")
            .expect("valid template"),
    );
    let report =
        pano_data::check::check(args.dataset, &args.data_path, &args.split, &|| bar.inc(1))?;
    bar.finish_and_clear();
    writeln!(std::io::stdout().lock(), "{report}")?;
    if report.has_problems() {
        bail!(
            "{} of {} samples of {} have problems (listed above)",
            report.lines - report.ok,
            report.lines,
            args.split.display()
        );
    }
    Ok(())
}

/// `[1, c, h, w]` tensor → HWC image, undoing the ImageNet normalisation if asked.
fn to_image(t: Tensor<4>, denormalise: bool) -> Result<Image> {
    let [_, c, h, w] = t.dims();
    let chw: Vec<f32> = t
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading a tensor back: {e:?}"))?;
    let n = h * w;
    let mut data = vec![0f32; n * c];
    for k in 0..c {
        for p in 0..n {
            let v = chw[k * n + p];
            data[p * c + k] = if denormalise {
                v * IMAGENET_STD[k] + IMAGENET_MEAN[k]
            } else {
                v
            };
        }
    }
    Ok(Image::new(h, w, c, data))
}

fn preview(args: PreviewArgs) -> Result<()> {
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let split = match args.dataset {
        DatasetKind::Synthetic => SplitSel::synthetic(args.split_name),
        _ => {
            let Some(list) = args.split.clone() else {
                bail!("--dataset {} needs --split <LIST>", args.dataset)
            };
            SplitSel::list(args.split_name, list)
        }
    };
    let opts = OpenOptions {
        synthetic: SyntheticSplits {
            seed: args.seed.unwrap_or(0),
            ..SyntheticSplits::default()
        },
        ..OpenOptions::default()
    };
    let h = args.height;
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
    let mut out = std::io::stderr().lock();
    for (k, batch) in loader.epoch(0).take(args.count).enumerate() {
        let batch = batch?;
        let stem = |name: &str| args.output.join(format!("{k:03}_{name}.png"));
        write_rgb(&stem("rgb"), &to_image(batch.rgb, false)?)?;
        write_rgb(&stem("input"), &to_image(batch.equi, true)?)?;
        write_rgb(&stem("cube"), &to_image(batch.cube, true)?)?;
        let depth = to_image(batch.depth, false)?;
        let mask = to_image(batch.mask, false)?;
        let shown = Image::new(
            depth.height,
            depth.width,
            1,
            depth
                .data
                .iter()
                .zip(&mask.data)
                .map(|(&d, &m)| if m > 0.5 { d } else { 0.0 })
                .collect(),
        );
        let (lo, hi) = measured_range(&shown).unwrap_or((0.0, 10.0));
        write_rgb(&stem("depth"), &colorize(&shown, lo, hi))?;
        let valid = mask.data.iter().filter(|&&m| m > 0.5).count() as f32 / mask.data.len() as f32;
        writeln!(
            out,
            "{}: sample {} depth {lo:.2}..{hi:.2} m (blue..red), {:.1}% valid",
            stem("*").display(),
            batch.indices[0],
            100.0 * valid
        )?;
    }
    Ok(())
}
