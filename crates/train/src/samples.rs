//! Pictures and point clouds of predictions: RGB, ground truth and prediction as colour-mapped
//! depth (fixed range 0–10 m, so pictures of different epochs compare), and coloured PLY point
//! clouds ([`crate::ply`], the reference's `saver.py`).

use std::path::Path;

use pano_data::colormap::colorize;
use pano_data::io::write_rgb;
use pano_data::{Batch, chw_image};
use pano_geometry::Image;
use pano_geometry::depth::{MAX_DEPTH, mask_is_valid};

use crate::error::{Result, io_error};
use crate::ply::{PointCloud, write_ply};

/// The colour range of depth pictures, metres.
pub const DEPTH_RANGE: (f32, f32) = (0.0, MAX_DEPTH);

/// Depth pictures with the invalid pixels of `mask` shown black.
pub fn masked(depth: &Image, mask: &Image) -> Image {
    let data = depth
        .data
        .iter()
        .zip(&mask.data)
        .map(|(&d, &m)| if mask_is_valid(m) { d } else { 0.0 })
        .collect();
    Image::new(depth.height, depth.width, 1, data)
}

/// One picture of a sample: RGB on top, ground truth (invalid pixels black) in the middle,
/// prediction at the bottom, both depths coloured over [`DEPTH_RANGE`].
pub fn triptych(rgb: &Image, gt: &Image, mask: &Image, pred: &Image) -> Image {
    let (lo, hi) = DEPTH_RANGE;
    let parts = [
        rgb.clone(),
        colorize(&masked(gt, mask), lo, hi),
        colorize(pred, lo, hi),
    ];
    let mut out = Image::zeros(3 * rgb.height, rgb.width, 3);
    for (k, part) in parts.iter().enumerate() {
        out.paste(part, k * rgb.height, 0);
    }
    out
}

/// Everything `eval --save-samples` writes for image `i` of a batch, into the folder `dir`:
/// `rgb.png`, `depth.png` ([`triptych`]), and point clouds `gt.ply` (valid pixels only) and
/// `pred.ply`. `pred` is the batch's prediction on the host (`b·h·w` metres).
pub fn save_sample(dir: &Path, batch: &Batch, pred: &[f32], i: usize) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let host = &batch.host;
    let (rgb, gt, mask) = (host.rgb_image(i), host.depth_image(i), host.mask_image(i));
    let p = chw_image(pred, 1, host.size, i);
    write_rgb(&dir.join("rgb.png"), &rgb)?;
    write_rgb(&dir.join("depth.png"), &triptych(&rgb, &gt, &mask, &p))?;
    write_ply(
        &dir.join("gt.ply"),
        &PointCloud::from_depth(&masked(&gt, &mask), &rgb),
    )?;
    write_ply(&dir.join("pred.ply"), &PointCloud::from_depth(&p, &rgb))
}

/// Save the triptych of the first `n` images of a batch as `dir/{prefix}{k}.png`; `pred` is
/// the prediction on the host (`b·h·w` metres).
pub fn save_batch_pictures(
    dir: &Path,
    prefix: &str,
    batch: &Batch,
    pred: &[f32],
    n: usize,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let host = &batch.host;
    for i in 0..n {
        let pic = triptych(
            &host.rgb_image(i),
            &host.depth_image(i),
            &host.mask_image(i),
            &chw_image(pred, 1, host.size, i),
        );
        write_rgb(&dir.join(format!("{prefix}{i}.png")), &pic)?;
    }
    Ok(())
}
