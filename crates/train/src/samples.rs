//! Pictures and point clouds of predictions: RGB, ground truth and prediction as colour-mapped
//! depth (fixed range 0–10 m, so pictures of different epochs compare), and coloured PLY point
//! clouds ([`crate::ply`], the reference's `saver.py`).

use std::path::Path;

use burn::prelude::*;
use pano_data::Batch;
use pano_data::colormap::colorize;
use pano_data::io::write_rgb;
use pano_geometry::Image;
use pano_geometry::depth::{MAX_DEPTH, mask_is_valid};

use crate::error::{Result, io_error};
use crate::ply::{PointCloud, write_ply};

/// The colour range of depth pictures, metres.
pub const DEPTH_RANGE: (f32, f32) = (0.0, MAX_DEPTH);

/// Image `i` of a `[b, c, h, w]` batch as an HWC [`Image`].
pub fn batch_image(t: &Tensor<4>, i: usize) -> Image {
    let [_, c, h, w] = t.dims();
    let chw = t.clone().narrow(0, i, 1).permute([0, 2, 3, 1]);
    let data = chw
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 tensor data");
    Image::new(h, w, c, data)
}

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
/// `pred.ply`.
pub fn save_sample(dir: &Path, batch: &Batch, pred: &Tensor<4>, i: usize) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let (rgb, gt, mask, p) = (
        batch_image(&batch.rgb, i),
        batch_image(&batch.depth, i),
        batch_image(&batch.mask, i),
        batch_image(pred, i),
    );
    write_rgb(&dir.join("rgb.png"), &rgb)?;
    write_rgb(&dir.join("depth.png"), &triptych(&rgb, &gt, &mask, &p))?;
    write_ply(
        &dir.join("gt.ply"),
        &PointCloud::from_depth(&masked(&gt, &mask), &rgb),
    )?;
    write_ply(&dir.join("pred.ply"), &PointCloud::from_depth(&p, &rgb))
}

/// Save the triptych of every image of a batch as `dir/{prefix}{k}.png`.
pub fn save_batch_pictures(
    dir: &Path,
    prefix: &str,
    rgb: &Tensor<4>,
    gt: &Tensor<4>,
    mask: &Tensor<4>,
    pred: &Tensor<4>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    for i in 0..rgb.dims()[0] {
        let pic = triptych(
            &batch_image(rgb, i),
            &batch_image(gt, i),
            &batch_image(mask, i),
            &batch_image(pred, i),
        );
        write_rgb(&dir.join(format!("{prefix}{i}.png")), &pic)?;
    }
    Ok(())
}
