//! Pictures and point clouds of predictions: the sample figure ([`pano_data::picture`]: RGB,
//! ground truth, prediction and absolute error with their colour bars, titled with the image's
//! AbsRel) and coloured PLY point clouds ([`pano_data::ply`], the reference's `saver.py`).

use std::path::Path;

use pano_data::io::write_rgb;
use pano_data::picture::{Sample, masked, sample_figure};
use pano_data::{Batch, chw_image};
use pano_geometry::Image;

use crate::error::{Result, io_error};
use crate::protocol::Protocol;
use pano_data::ply::{PointCloud, write_ply};

/// The sample figure of image `i` of a batch, titled `title` and the image's AbsRel; `pred` is
/// the batch's prediction on the host (`b·h·w` metres).
fn figure(title: &str, batch: &Batch, pred: &[f32], i: usize) -> Image {
    let host = &batch.host;
    let (rgb, gt, mask) = (host.rgb_image(i), host.depth_image(i), host.mask_image(i));
    let pred = chw_image(pred, 1, host.size, i);
    let abs_rel = Protocol::UNIFUSE
        .metrics(&gt.data, &pred.data, &mask.data)
        .map_or("no valid pixel".into(), |m| {
            format!("AbsRel {:.3}", m.abs_rel)
        });
    let title = format!("{title}: {abs_rel}");
    let sample = Sample {
        rgb: &rgb,
        gt: &gt,
        mask: &mask,
        pred: &pred,
    };
    sample_figure(&title, sample)
}

/// The files `eval --save-samples` writes for each image, into its own folder.
pub const SAMPLE_FILES: &str = "sample.png, rgb.png, gt.ply, pred.ply";

/// Everything `eval --save-samples` writes for image `i` of a batch, into the folder `dir`:
/// `sample.png` (the sample figure, titled `title`), `rgb.png`, and point clouds `gt.ply` (valid
/// pixels only) and `pred.ply`. `pred` is the batch's prediction on the host (`b·h·w` metres).
pub fn save_sample(dir: &Path, title: &str, batch: &Batch, pred: &[f32], i: usize) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let host = &batch.host;
    let (rgb, gt, mask) = (host.rgb_image(i), host.depth_image(i), host.mask_image(i));
    let p = chw_image(pred, 1, host.size, i);
    write_rgb(&dir.join("sample.png"), &figure(title, batch, pred, i))?;
    write_rgb(&dir.join("rgb.png"), &rgb)?;
    write_ply(
        &dir.join("gt.ply"),
        &PointCloud::from_depth(&masked(&gt, &mask), &rgb),
    )?;
    Ok(write_ply(
        &dir.join("pred.ply"),
        &PointCloud::from_depth(&p, &rgb),
    )?)
}

/// Save the sample figures of the first `n` images of a batch as `dir/{prefix}{k}.png`, titled
/// `"{title} {index}"` with each image's index in its split; `pred` is the prediction on the
/// host (`b·h·w` metres).
pub fn save_batch_pictures(
    dir: &Path,
    prefix: &str,
    title: &str,
    batch: &Batch,
    pred: &[f32],
    n: usize,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    for i in 0..n {
        let title = format!("{title} {}", batch.indices[i]);
        write_rgb(
            &dir.join(format!("{prefix}{i}.png")),
            &figure(&title, batch, pred, i),
        )?;
    }
    Ok(())
}
