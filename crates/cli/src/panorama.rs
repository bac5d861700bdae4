//! Reading a user's panorama for `pano predict`: RGB in `[0, 1]` as the network was trained on.
//!
//! - PNG and JPEG, 8 or 16 bit: display-referred (sRGB-like) values, as every training image is
//!   (the datasets' camera JPEGs and PNGs; the synthetic rooms with gamma 2.2); a 16-bit file is
//!   the same picture with finer steps and is only scaled to `[0, 1]`.
//! - OpenEXR: linear light (the format's convention), so it is tone-mapped the way the synthetic
//!   training rooms are rendered (pano-data `synthetic.rs`: a `Scene`'s exposure scales the mean
//!   linear value to a random target in 0.16–0.32, then values are clipped to `[0, 1]` and
//!   encoded with gamma 2.2, `gamma_lut`): exposure to the middle of that range, clip, gamma.
//! - Radiance `.hdr` is not decoded here, and is refused with a way to convert it.
//!
//! A pixel that is NaN or infinite is an error naming the file and the first such pixel
//! (`pano_data::io::read_rgb`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::{ImageFormat, ImageReader};
use pano_data::io::read_rgb;
use pano_data::synthetic::{EXPOSURE_TARGETS, GAMMA};
use pano_geometry::Image;

/// Mean linear value an EXR panorama is exposed to: the middle of the synthetic renderer's
/// random exposure targets ([`EXPOSURE_TARGETS`], 0.16–0.32).
pub const EXPOSURE_TARGET: f32 = ((EXPOSURE_TARGETS.0 + EXPOSURE_TARGETS.1) / 2.0) as f32;

fn is_exr(path: &Path) -> Result<bool> {
    let reader = ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .with_context(|| path.display().to_string())?;
    Ok(reader.format() == Some(ImageFormat::OpenExr))
}

/// Linear RGB → display RGB in `[0, 1]`: scale the mean (of the non-negative values) to
/// [`EXPOSURE_TARGET`], clip to `[0, 1]`, apply `x^(1/GAMMA)` ([`GAMMA`], the renderer's). An
/// all-black image stays black.
pub fn tone_map(linear: &mut Image) {
    let n = linear.data.len().max(1) as f64;
    let mean = linear.data.iter().map(|&v| v.max(0.0) as f64).sum::<f64>() / n;
    let exposure = if mean > 1e-12 {
        EXPOSURE_TARGET as f64 / mean
    } else {
        1.0
    };
    for v in &mut linear.data {
        *v = ((*v as f64 * exposure).clamp(0.0, 1.0) as f32).powf(1.0 / GAMMA);
    }
}

/// Read the equirectangular panorama at `path` as display RGB in `[0, 1]` (see the module
/// docs); it must be exactly twice as wide as high.
pub fn read_panorama(path: &Path) -> Result<Image> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if ext.as_deref() == Some("hdr") {
        bail!(
            "{}: Radiance .hdr files are not read; convert it to OpenEXR (e.g. `oiiotool {0} -o \
             pano.exr`), which is tone-mapped as the training images were, or to an 8/16-bit PNG",
            path.display()
        );
    }
    let mut rgb = read_rgb(path)?; // refuses NaN and infinite values
    if is_exr(path)? {
        tone_map(&mut rgb);
    }
    let (h, w) = (rgb.height, rgb.width);
    if w != 2 * h {
        bail!(
            "{} is {w}×{h}: an equirectangular panorama must be exactly twice as wide as it is \
             high (2:1), and other aspect ratios cannot be resampled onto the sphere",
            path.display()
        );
    }
    Ok(rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_data::io::write_rgb;
    use pano_testkit::temp_dir;

    #[test]
    fn exr_is_exposed_clipped_and_gamma_encoded() {
        let dir_tmp = temp_dir("exr");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("a.exr");
        // The mean of the non-negative values is 2.88 / 6 = 0.48 → exposure 0.24 / 0.48 = 0.5.
        let linear = Image::new(1, 2, 3, vec![0.0, 0.12, 0.24, 0.12, 2.4, -1.0]);
        write_rgb(&path, &linear).unwrap();
        let rgb = read_panorama(&path).unwrap();
        // By hand: 0.5·v clipped to [0, 1], to the power 1/2.2: 0.06 → 0.2784, 0.12 → 0.3814,
        // 1.2 → 1, −0.5 → 0.
        let expect = [0.0, 0.2784, 0.3814, 0.2784, 1.0, 0.0];
        for (got, want) in rgb.data.iter().zip(expect) {
            assert!((got - want).abs() < 1e-3, "{:?}", rgb.data);
        }
    }

    #[test]
    fn sixteen_bit_png_reads_as_its_8_bit_picture() {
        let dir_tmp = temp_dir("png16");
        let dir = dir_tmp.path().to_path_buf();
        let (w, h) = (8u32, 4u32);
        let values: Vec<u16> = (0..w * h * 3).map(|i| (i * 677 % 65536) as u16).collect();
        let img16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_raw(w, h, values.clone())
            .unwrap();
        img16.save(dir.join("a.png")).unwrap();
        let rgb = read_panorama(&dir.join("a.png")).unwrap();
        for (got, v) in rgb.data.iter().zip(&values) {
            assert!((got - *v as f32 / 65535.0).abs() < 1e-6);
        }
        // The 8-bit picture of the same values differs by less than half a level.
        let img8 = image::ImageBuffer::<image::Rgb<u8>, Vec<u8>>::from_raw(
            w,
            h,
            values
                .iter()
                .map(|&v| (v as f32 / 257.0).round() as u8)
                .collect(),
        )
        .unwrap();
        img8.save(dir.join("b.png")).unwrap();
        let rgb8 = read_panorama(&dir.join("b.png")).unwrap();
        for (a, b) in rgb.data.iter().zip(&rgb8.data) {
            assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }

    #[test]
    fn nan_and_bad_shapes_and_hdr_are_refused_with_the_file_named() {
        let dir_tmp = temp_dir("bad");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("nan.exr");
        let mut data = vec![0.5; 2 * 4 * 3];
        data[3 * 5 + 1] = f32::NAN; // pixel 5: row 1, column 1
        data[7] = f32::INFINITY;
        write_rgb(&path, &Image::new(2, 4, 3, data)).unwrap();
        let err = read_panorama(&path).unwrap_err().to_string();
        assert!(err.contains("nan.exr"), "{err}");
        assert!(
            err.contains("1 values are NaN and 1 infinite (the first at row 0, column 2)"),
            "{err}"
        );
        let path = dir.join("square.png");
        write_rgb(&path, &Image::new(4, 4, 3, vec![0.5; 48])).unwrap();
        let err = read_panorama(&path).unwrap_err().to_string();
        assert!(
            err.contains("square.png is 4×4") && err.contains("2:1"),
            "{err}"
        );
        let err = read_panorama(&dir.join("sky.HDR")).unwrap_err().to_string();
        assert!(err.contains("sky.HDR") && err.contains("oiiotool"), "{err}");
    }
}
