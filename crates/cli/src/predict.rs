//! `pano predict`: depth of equirectangular panoramas with a checkpoint (ours or a reference
//! `model.pth`), written as `.npy` metres, 16-bit PNG millimetres and a colour picture.
//!
//! Each input (PNG, JPEG or EXR, any 2:1 size) is resized to the network size (bilinear, as
//! the reference's `cv2.resize`), normalised with the ImageNet mean and std, and its cube strip
//! computed by the project's E2C in float on the device (spec §2.1, without the reference's
//! rounding to 8 bit).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use burn::prelude::*;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use pano_data::io::{DepthFormat, read_rgb, write_depth, write_rgb};
use pano_data::resize::{Filter, resize};
use pano_data::{IMAGENET_MEAN, IMAGENET_STD, colorize};
use pano_geometry::Image;
use pano_model::weights::load_checkpoint;
use pano_model::{DepthNet, MAX_DEPTH};
use pano_train::run::checkpoint_path;

use crate::backend::Backend;

/// The size of the written depth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum OutputSize {
    /// The network's input size (the checkpoint's height × width).
    #[default]
    Network,
    /// The input image's size (depth upsampled bilinearly).
    Input,
}

/// Arguments of `pano predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Checkpoint: ours (`pano train`; a run directory means its best model) or a reference
    /// `model.pth`; the network is rebuilt from it.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Panoramas (PNG, JPEG or EXR, 2:1), or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder (created if needed).
    #[arg(short, long)]
    output: PathBuf,
    /// Size of the written depth.
    #[arg(long, value_enum, default_value_t)]
    size: OutputSize,
    /// Compute backend.
    #[arg(long, value_enum, default_value_t)]
    backend: Backend,
}

const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "exr"];

/// Millimetres per metre in the 16-bit PNG.
const MM_PER_METRE: f32 = 1000.0;

/// The inputs with folders replaced by their images (sorted by name).
fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("reading folder {}", input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    })
                })
                .collect();
            ensure!(
                !found.is_empty(),
                "folder {} has no PNG, JPEG or EXR image",
                input.display()
            );
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    Ok(files)
}

/// Write a float32 C-order `.npy` file of shape `[height, width]`.
fn write_npy(path: &Path, depth: &Image) -> Result<()> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        depth.height, depth.width
    );
    // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + 4 * depth.data.len());
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in &depth.data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(&bytes))
        .with_context(|| format!("writing {}", path.display()))
}

/// HWC RGB in `[0, 1]` → ImageNet-normalised `[1, 3, h, w]`.
fn network_input(rgb: &Image, device: &Device) -> Tensor<4> {
    let n = rgb.height * rgb.width;
    let mut chw = vec![0f32; 3 * n];
    for (p, px) in rgb.data.chunks_exact(3).enumerate() {
        for k in 0..3 {
            chw[k * n + p] = (px[k] - IMAGENET_MEAN[k]) / IMAGENET_STD[k];
        }
    }
    Tensor::from_data(TensorData::new(chw, [1, 3, rgb.height, rgb.width]), device)
}

/// Depth of one panorama, at the network's size or the input's.
fn predict(net: &DepthNet, path: &Path, size: OutputSize, device: &Device) -> Result<Image> {
    let rgb = read_rgb(path)?;
    let (h, w) = (rgb.height, rgb.width);
    if w != 2 * h {
        bail!(
            "{} is {w}×{h}: an equirectangular panorama must be exactly twice as wide as it is \
             high (2:1), and other aspect ratios cannot be resampled onto the sphere",
            path.display()
        );
    }
    let [nh, nw] = net.input_size();
    let resized = if [h, w] == [nh, nw] {
        rgb
    } else {
        resize(&rgb, nh, nw, Filter::Linear)
    };
    let depth = net.forward_equi(network_input(&resized, device)); // [1, 1, nh, nw]
    let data = depth.into_data().try_to_vec::<f32>().expect("float depth");
    let depth = Image::new(nh, nw, 1, data);
    Ok(match size {
        OutputSize::Input if [h, w] != [nh, nw] => resize(&depth, h, w, Filter::Linear),
        _ => depth,
    })
}

/// Write `<stem>_depth.npy`, `<stem>_depth_mm.png` and `<stem>_depth_0-10m.png`.
fn write_outputs(dir: &Path, input: &Path, depth: &Image) -> Result<()> {
    let stem = input
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| format!("{} has no usable file name", input.display()))?;
    write_npy(&dir.join(format!("{stem}_depth.npy")), depth)?;
    let mm = dir.join(format!("{stem}_depth_mm.png"));
    write_depth(
        &mm,
        depth,
        DepthFormat::U16Png {
            per_metre: MM_PER_METRE,
        },
    )?;
    // Fixed range for every picture, so colours compare across images; stated in the name.
    let picture = dir.join(format!("{stem}_depth_0-{MAX_DEPTH}m.png"));
    write_rgb(&picture, &colorize(depth, 0.0, MAX_DEPTH))?;
    Ok(())
}

pub fn run(args: PredictArgs) -> Result<()> {
    let files = expand_inputs(&args.inputs)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating output folder {}", args.output.display()))?;
    let device = args.backend.device()?;
    let (config, net) = load_checkpoint(&checkpoint_path(&args.checkpoint), &device)?;
    eprintln!(
        "{}: {} {} {}×{}",
        args.checkpoint.display(),
        config.net,
        config.backbone,
        config.height,
        config.width
    );
    let bar = ProgressBar::new(files.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {elapsed} (eta {eta}) {msg}")
            .expect("valid template"),
    );
    if files.len() < 2 {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    for file in &files {
        bar.set_message(file.display().to_string());
        let depth = predict(&net, file, args.size, &device)?;
        write_outputs(&args.output, file, &depth)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    eprintln!(
        "wrote {} depth maps to {}",
        files.len(),
        args.output.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_data_follows() {
        let path = std::env::temp_dir().join(format!("pano-npy-{}.npy", std::process::id()));
        let depth = Image::new(2, 3, 1, vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
        write_npy(&path, &depth).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(header.ends_with('\n'));
        let values: Vec<f32> = bytes[10 + len..]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(values, depth.data);
    }
}
