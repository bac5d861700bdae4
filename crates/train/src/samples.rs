//! Pictures and point clouds of predictions: RGB, ground truth and prediction as colour-mapped
//! depth (fixed range 0–10 m, so pictures of different epochs compare), and coloured PLY point
//! clouds (the reference's `saver.py`, in our axes: x right, y up, z front).

use std::io::Write;
use std::path::Path;

use burn::prelude::*;
use pano_data::Batch;
use pano_data::colormap::colorize;
use pano_data::io::write_rgb;
use pano_geometry::{Erp, Image};

use crate::error::{Result, io_error};

/// The colour range of depth pictures, metres.
pub const DEPTH_RANGE: (f32, f32) = (0.0, 10.0);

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
fn masked(depth: &Image, mask: &Image) -> Image {
    let data = depth
        .data
        .iter()
        .zip(&mask.data)
        .map(|(&d, &m)| if m > 0.5 { d } else { 0.0 })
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

/// Write a coloured point cloud (binary little-endian PLY): one point per pixel whose depth is
/// measured, at `depth · direction(pixel centre)`; `depth` is ray length in metres.
pub fn write_ply(path: &Path, depth: &Image, rgb: &Image) -> Result<()> {
    let erp = Erp::new(depth.height, depth.width);
    let mut body = Vec::new();
    let mut count = 0usize;
    for row in 0..depth.height {
        for col in 0..depth.width {
            let d = depth.get(row, col, 0);
            if !(d.is_finite() && d > 0.0) {
                continue;
            }
            let dir = erp.pixel_centre(row, col).dir();
            for v in [dir.x, dir.y, dir.z] {
                body.extend_from_slice(&((v * d as f64) as f32).to_le_bytes());
            }
            for ch in 0..3 {
                body.push((rgb.get(row, col, ch) * 255.0).round().clamp(0.0, 255.0) as u8);
            }
            count += 1;
        }
    }
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {count}\nproperty float x\n\
         property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nend_header\n"
    );
    let mut file = std::fs::File::create(path).map_err(io_error(path))?;
    file.write_all(header.as_bytes())
        .and_then(|()| file.write_all(&body))
        .map_err(io_error(path))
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
    write_ply(&dir.join("gt.ply"), &masked(&gt, &mask), &rgb)?;
    write_ply(&dir.join("pred.ply"), &p, &rgb)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_has_one_point_per_measured_pixel_at_the_right_place() {
        let dir = std::env::temp_dir().join(format!("pano-ply-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // 2×4 panorama, depth 2 m everywhere but one missing pixel.
        let mut depth = Image::new(2, 4, 1, vec![2.0; 8]);
        depth.data[5] = 0.0;
        let rgb = Image::new(2, 4, 3, vec![0.5; 24]);
        let path = dir.join("a.ply");
        write_ply(&path, &depth, &rgb).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("element vertex 7\n"), "{text}");
        let body = &bytes[text.find("end_header\n").unwrap() + 11..];
        assert_eq!(body.len(), 7 * 15);
        // First pixel (row 0, col 0): lon −135°, lat +45° → x = −1, y = √2, z = −1 at 2 m.
        let f = |k: usize| f32::from_le_bytes(body[4 * k..4 * k + 4].try_into().unwrap());
        assert!(
            (f(0) + 1.0).abs() < 1e-5
                && (f(1) - 2f32.sqrt()).abs() < 1e-5
                && (f(2) + 1.0).abs() < 1e-5
        );
        assert_eq!(body[12], 128);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
