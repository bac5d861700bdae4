//! Reading and writing images as [`Image`]s: PNG, JPEG (8 or 16 bit) and EXR (float).

use std::path::Path;

use image::{DynamicImage, ImageError, ImageReader, Rgb32FImage, RgbImage};
use pano_geometry::Image;

use crate::DataError;

fn io_error(path: &Path, source: std::io::Error) -> DataError {
    DataError::Io {
        path: path.to_path_buf(),
        cause: source,
    }
}

fn decode(path: &Path) -> Result<DynamicImage, DataError> {
    let reader = ImageReader::open(path).map_err(|e| io_error(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| io_error(path, e))?;
    reader.decode().map_err(|source| match source {
        ImageError::IoError(e) => io_error(path, e),
        cause => DataError::Decode {
            path: path.to_path_buf(),
            cause,
        },
    })
}

/// Read a colour image as RGB in `[0, 1]` (any bit depth; EXR values are taken as they are).
pub fn read_rgb(path: &Path) -> Result<Image, DataError> {
    let img = decode(path)?.into_rgb32f();
    let (w, h) = img.dimensions();
    Ok(Image::new(h as usize, w as usize, 3, img.into_raw()))
}

/// Write an RGB (or single-channel, shown as grey) image. `.exr` keeps the float values; any
/// other extension (PNG, JPEG) is 8-bit, with values in `[0, 1]` rounded and clipped.
pub fn write_rgb(path: &Path, img: &Image) -> Result<(), DataError> {
    let rgb: Vec<f32> = match img.channels {
        3 => img.data.clone(),
        1 => img.data.iter().flat_map(|&v| [v; 3]).collect(),
        c => panic!("write_rgb takes 1 or 3 channels, got {c}"),
    };
    let (w, h) = (img.width as u32, img.height as u32);
    let encode = |cause| DataError::Encode {
        path: path.to_path_buf(),
        cause,
    };
    let is_exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if is_exr {
        let buf = Rgb32FImage::from_raw(w, h, rgb).expect("buffer length matches the image");
        buf.save(path).map_err(encode)
    } else {
        let bytes = rgb
            .iter()
            .map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect();
        let buf = RgbImage::from_raw(w, h, bytes).expect("buffer length matches the image");
        buf.save(path).map_err(encode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_clear_errors() {
        let dir = std::env::temp_dir().join(format!("pano-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = Image::new(2, 3, 3, (0..18).map(|k| k as f32 / 17.0).collect());
        let path = dir.join("a.png");
        write_rgb(&path, &img).unwrap();
        let back = read_rgb(&path).unwrap();
        for (a, b) in back.data.iter().zip(&img.data) {
            assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6);
        }
        let missing = read_rgb(&dir.join("missing.png")).unwrap_err();
        assert!(
            matches!(missing, DataError::Io { .. }) && missing.to_string().contains("missing.png")
        );
        std::fs::write(dir.join("bad.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let bad = read_rgb(&dir.join("bad.png")).unwrap_err();
        assert!(matches!(bad, DataError::Decode { .. }), "{bad}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
