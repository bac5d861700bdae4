//! Reading and writing images as [`Image`]s: PNG, JPEG (8 or 16 bit) and EXR (float), and the
//! three depth formats of the datasets ([`DepthFormat`], UniFuse `datasets/*.py`, `__getitem__`).

use std::path::{Path, PathBuf};

use exr::prelude::{
    AnyChannel, AnyChannels, FlatSamples, ReadChannels, ReadLayers, SmallVec, WritableImage,
};
use image::error::{DecodingError, ImageFormatHint};
use image::{
    ColorType, DynamicImage, ImageBuffer, ImageError, ImageFormat, ImageReader, Luma, Rgb32FImage,
    RgbImage,
};
use pano_geometry::Image;

use crate::DataError;

fn io_error(path: &Path, source: std::io::Error) -> DataError {
    DataError::Io {
        path: path.to_path_buf(),
        cause: source,
    }
}

/// Write `bytes` to `path` atomically, creating the folder if needed: a temporary file beside
/// it (named with the process id, so two processes never share one), synced, renamed over
/// `path`, then the folder synced so the rename itself survives a power cut. Readers (and a
/// later run) see the old file or the new one, never a partial file. Every file a later command
/// reads is written through this.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    use std::io::Write;
    write_through(path, |tmp| {
        let mut file = std::fs::File::create(tmp).map_err(|e| io_error(tmp, e))?;
        file.write_all(bytes)
            .and_then(|()| file.sync_all())
            .map_err(|e| io_error(tmp, e))
    })
}

/// Write `path` with `write`, which is handed a temporary path beside it with the same
/// extension (so encoders that pick the format from it keep working), then sync the temporary
/// file, rename it over `path` and sync the folder. The temporary file is removed on failure.
pub fn write_through<E: From<DataError>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    let pid = std::process::id();
    let tmp = match name.rsplit_once('.') {
        Some((stem, ext)) if !stem.is_empty() => dir.join(format!(".{stem}.{pid}.tmp.{ext}")),
        _ => dir.join(format!(".{name}.{pid}.tmp")),
    };
    // Encoders (PNG, JPEG, EXR, PLY) write through their own handles: sync what they wrote.
    let written = write(&tmp).and_then(|()| {
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| io_error(&tmp, e).into())
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Err(cause) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_error(path, cause).into());
    }
    sync_dir(dir).map_err(E::from)
}

/// The process id in a temporary name of [`write_through`] (`.STEM.PID.tmp.EXT` or
/// `.NAME.PID.tmp`), or `None` for any other name.
pub fn temp_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (head, _) = rest.rsplit_once(".tmp")?;
    let tail = &rest[head.len() + 4..];
    if !(tail.is_empty() || (tail.starts_with('.') && !tail[1..].contains('.'))) {
        return None;
    }
    let (_, pid) = head.rsplit_once('.')?;
    pid.parse().ok()
}

/// Whether a process with this id runs (Linux: `/proc/PID` exists). Elsewhere every process
/// is taken as running, so nothing of another process is ever removed.
fn process_runs(pid: u32) -> bool {
    !cfg!(target_os = "linux") || Path::new("/proc").join(pid.to_string()).exists()
}

/// What [`remove_stale_temps`] removed from a folder.
#[derive(Clone, Debug, PartialEq)]
pub struct StaleTemps {
    /// The folder.
    pub dir: PathBuf,
    /// How many temporary files were removed.
    pub removed: usize,
}

impl StaleTemps {
    /// The notice to give the user, if any file was removed.
    pub fn notice(&self) -> Option<String> {
        (self.removed > 0).then(|| {
            format!(
                "removed {} temporary file{} left in {} by pano processes that were stopped \
                 while writing",
                self.removed,
                if self.removed == 1 { "" } else { "s" },
                self.dir.display()
            )
        })
    }
}

/// Remove the temporary files of [`write_through`] in `dir` that processes which have ended
/// left behind (killed while writing); files of running processes stay. Returns how many were
/// removed, with the notice for the user ([`StaleTemps::notice`]). A missing folder has none.
pub fn remove_stale_temps(dir: &Path) -> Result<StaleTemps, DataError> {
    let mut removed = StaleTemps {
        dir: dir.to_path_buf(),
        removed: 0,
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(removed);
    };
    for entry in entries {
        let path = entry.map_err(|e| io_error(dir, e))?.path();
        let stale = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(temp_owner)
            .is_some_and(|pid| pid != std::process::id() && !process_runs(pid));
        if stale && path.is_file() {
            std::fs::remove_file(&path).map_err(|e| io_error(&path, e))?;
            removed.removed += 1;
        }
    }
    Ok(removed)
}

/// Sync a folder's entries (after a rename into it). A no-op where folders cannot be opened
/// (Windows).
pub fn sync_dir(dir: &Path) -> Result<(), DataError> {
    #[cfg(unix)]
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| io_error(dir, e))?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Whether JPEG bytes end with the end-of-image marker `FF D9` (allowing trailing padding).
/// Decoders (zune-jpeg here, libjpeg in OpenCV) fill a truncated image with grey and go on;
/// a loader must say the file is truncated instead.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let tail = &bytes[end.saturating_sub(4096)..end];
    tail.windows(2).any(|w| w == [0xFF, 0xD9])
}

/// Read an image file's bytes; an empty file is an error saying so (a decoder would only say
/// that it cannot tell the format).
fn read_image_file(path: &Path) -> Result<Vec<u8>, DataError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    if bytes.is_empty() {
        return Err(DataError::Format {
            path: path.to_path_buf(),
            expected: "an image (PNG, JPEG or OpenEXR)".into(),
            found: "an empty file".into(),
        });
    }
    Ok(bytes)
}

fn decode(path: &Path) -> Result<DynamicImage, DataError> {
    decode_bytes(path, &read_image_file(path)?)
}

/// Refuse an image whose header declares more than [`crate::MAX_IMAGE_HEIGHT`] rows or twice that
/// many columns, before any decoder allocates from it.
fn check_declared_size(path: &Path, format: &str, w: usize, h: usize) -> Result<(), DataError> {
    let max = [2 * crate::MAX_IMAGE_HEIGHT, crate::MAX_IMAGE_HEIGHT];
    if w > max[0] || h > max[1] {
        return Err(DataError::Size {
            path: path.to_path_buf(),
            message: format!(
                "the {format} header declares {w}×{h} pixels; at most {}×{} are read",
                max[0], max[1]
            ),
        });
    }
    Ok(())
}

/// Decode an image held in memory (e.g. read from a zip archive); `path` names it in errors.
/// A JPEG without its end-of-image marker is a decode error, as for files.
pub fn decode_bytes(path: &Path, bytes: &[u8]) -> Result<DynamicImage, DataError> {
    let reader = ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| io_error(path, e))?;
    let corrupt = |cause| DataError::Decode {
        path: path.to_path_buf(),
        cause,
    };
    if reader.format() == Some(ImageFormat::Jpeg) && !jpeg_is_complete(bytes) {
        return Err(corrupt(ImageError::Decoding(DecodingError::new(
            ImageFormatHint::Exact(ImageFormat::Jpeg),
            "truncated JPEG (no end-of-image marker)",
        ))));
    }
    if bytes.starts_with(&EXR_MAGIC) {
        check_exr_size(path, bytes)?;
    } else if let Some(format) = reader.format() {
        let header = ImageReader::with_format(std::io::Cursor::new(bytes), format);
        let (w, h) = header.into_dimensions().map_err(corrupt)?;
        let name = format!("{format:?}").to_uppercase();
        check_declared_size(path, &name, w as usize, h as usize)?;
    }
    reader.decode().map_err(|source| match source {
        // A truncated file is corrupt, not unreadable.
        ImageError::IoError(e) if e.kind() != std::io::ErrorKind::UnexpectedEof => {
            io_error(path, e)
        }
        cause => corrupt(cause),
    })
}

/// Read a colour image as RGB in `[0, 1]` (any bit depth, grey and alpha as OpenCV's
/// `IMREAD_COLOR` takes them: grey to three equal channels, alpha dropped; EXR values are
/// taken as they are). A NaN or infinite value (EXR) is an error naming the first such pixel.
pub fn read_rgb(path: &Path) -> Result<Image, DataError> {
    let img = decode(path)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = match img {
        // The common case (JPEG, 8-bit PNG): a table lookup instead of the generic conversion.
        DynamicImage::ImageRgb8(buf) => {
            let lut: [f32; 256] = std::array::from_fn(|v| v as f32 / 255.0);
            buf.into_raw()
                .into_iter()
                .map(|v| lut[v as usize])
                .collect()
        }
        other => other.into_rgb32f().into_raw(),
    };
    if let Some(first) = data.iter().position(|v| !v.is_finite()) {
        let nan = data.iter().filter(|v| v.is_nan()).count();
        let inf = data.iter().filter(|v| v.is_infinite()).count();
        let (row, col) = (first / 3 / w, first / 3 % w);
        return Err(DataError::Format {
            path: path.to_path_buf(),
            expected: "a finite colour in every pixel (fill or inpaint the others first)".into(),
            found: format!(
                "{nan} values are NaN and {inf} infinite (the first at row {row}, column {col})"
            ),
        });
    }
    Ok(Image::new(h, w, 3, data))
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

/// How a dataset stores depth on disk, and how the stored value becomes metres (UniFuse
/// `datasets/*.py`, `__getitem__`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthFormat {
    /// A 16-bit single-channel PNG: metres = value / `per_metre` (Matterport3D 4000,
    /// Stanford2D3D 512).
    U16Png {
        /// Stored units per metre.
        per_metre: f32,
    },
    /// A float OpenEXR in metres (3D60). A single channel is taken as it is; a file with `Y`
    /// takes `Y`; an RGB file is converted to grey as OpenCV's `IMREAD_ANYDEPTH` does
    /// (0.299 R + 0.587 G + 0.114 B, which is the value itself when the channels are equal).
    Exr,
    /// An 8-bit 3-channel PNG (PanoSUNCG): metres = mean of the three channels × `max_metres`
    /// / 255.
    Rgb8Png {
        /// Metres at value 255.
        max_metres: f32,
    },
}

impl DepthFormat {
    /// A short description, as used in error messages.
    pub fn describe(&self) -> &'static str {
        match self {
            DepthFormat::U16Png { .. } => "a 16-bit single-channel PNG",
            DepthFormat::Exr => "a float OpenEXR",
            DepthFormat::Rgb8Png { .. } => "an 8-bit 3-channel PNG",
        }
    }
}

fn color_name(c: ColorType) -> String {
    format!("{c:?}")
}

/// Read a depth map in `format` as a single-channel [`Image`] in metres (not clamped: the
/// dataset's clamp comes later). 0 stays 0 (missing); NaN stays NaN.
pub fn read_depth(path: &Path, format: DepthFormat) -> Result<Image, DataError> {
    let wrong = |found: String| DataError::Format {
        path: path.to_path_buf(),
        expected: format.describe().to_string(),
        found,
    };
    match format {
        DepthFormat::U16Png { per_metre } => {
            let img = decode(path)?;
            let ColorType::L16 = img.color() else {
                return Err(wrong(color_name(img.color())));
            };
            let buf = img.into_luma16();
            let (w, h) = buf.dimensions();
            let data = buf
                .into_raw()
                .into_iter()
                .map(|v| v as f32 / per_metre)
                .collect();
            Ok(Image::new(h as usize, w as usize, 1, data))
        }
        DepthFormat::Rgb8Png { max_metres } => {
            let img = decode(path)?;
            let ColorType::Rgb8 = img.color() else {
                return Err(wrong(color_name(img.color())));
            };
            let buf = img.into_rgb8();
            let (w, h) = buf.dimensions();
            let scale = max_metres / 255.0;
            let data = buf
                .into_raw()
                .chunks_exact(3)
                .map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0 * scale)
                .collect();
            Ok(Image::new(h as usize, w as usize, 1, data))
        }
        DepthFormat::Exr => read_exr_grey(path),
    }
}

/// The first bytes of every OpenEXR file.
const EXR_MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

/// Refuse an OpenEXR file whose header declares a layer larger than
/// [`crate::MAX_IMAGE_HEIGHT`] × 2·[`crate::MAX_IMAGE_HEIGHT`], before any decoder allocates from
/// it (the `exr` crate would allocate the declared size and abort the process).
fn check_exr_size(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let meta =
        exr::meta::MetaData::read_from_buffered(bytes, false).map_err(|cause| DataError::Exr {
            path: path.to_path_buf(),
            cause,
        })?;
    for header in meta.headers.iter() {
        let size = header.layer_size;
        check_declared_size(path, "EXR", size.width(), size.height())?;
    }
    Ok(())
}

fn read_exr_grey(path: &Path) -> Result<Image, DataError> {
    let bytes = read_image_file(path)?;
    check_exr_size(path, &bytes)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|cause| match cause {
            exr::error::Error::Io(e) => io_error(path, e),
            cause => DataError::Exr {
                path: path.to_path_buf(),
                cause,
            },
        })?;
    let layer = image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let channels = &layer.channel_data.list;
    let find = |name: &str| channels.iter().find(|c| c.name.eq(name));
    if let Some(c) = channels.iter().find(|c| c.sample_data.len() != w * h) {
        return Err(DataError::Format {
            path: path.to_path_buf(),
            expected: "one sample per pixel in every channel".into(),
            found: format!("channel {} subsampled", c.name),
        });
    }
    let values = |c: &AnyChannel<FlatSamples>| c.sample_data.values_as_f32().collect::<Vec<f32>>();
    let data = if channels.len() == 1 {
        values(&channels[0])
    } else if let Some(y) = find("Y") {
        values(y)
    } else if let (Some(r), Some(g), Some(b)) = (find("R"), find("G"), find("B")) {
        let (r, g, b) = (values(r), values(g), values(b));
        (0..w * h)
            .map(|i| 0.299 * r[i] + 0.587 * g[i] + 0.114 * b[i])
            .collect()
    } else {
        let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
        return Err(DataError::Format {
            path: path.to_path_buf(),
            expected: "an EXR with one channel, Y, or R G B".into(),
            found: format!("channels {names:?}"),
        });
    };
    Ok(Image::new(h, w, 1, data))
}

/// Write a single-channel depth map (metres) in `format`, the inverse of [`read_depth`] up to
/// the format's quantisation (values are rounded and clipped to the stored range). EXR files get
/// one float channel `Y`. Used by tests, benchmarks and users converting their data.
pub fn write_depth(path: &Path, depth: &Image, format: DepthFormat) -> Result<(), DataError> {
    assert_eq!(
        depth.channels, 1,
        "write_depth takes a single-channel image"
    );
    let (w, h) = (depth.width as u32, depth.height as u32);
    let encode = |cause| DataError::Encode {
        path: path.to_path_buf(),
        cause,
    };
    match format {
        DepthFormat::U16Png { per_metre } => {
            let raw: Vec<u16> = depth
                .data
                .iter()
                .map(|&d| (d * per_metre).round().clamp(0.0, 65535.0) as u16)
                .collect();
            let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
                ImageBuffer::from_raw(w, h, raw).expect("buffer length matches the image");
            buf.save(path).map_err(encode)
        }
        DepthFormat::Rgb8Png { max_metres } => {
            let raw: Vec<u8> = depth
                .data
                .iter()
                .flat_map(|&d| [(d / max_metres * 255.0).round().clamp(0.0, 255.0) as u8; 3])
                .collect();
            let buf = RgbImage::from_raw(w, h, raw).expect("buffer length matches the image");
            buf.save(path).map_err(encode)
        }
        DepthFormat::Exr => {
            let channel = AnyChannel::new("Y", FlatSamples::F32(depth.data.clone()));
            let channels = AnyChannels::sort(SmallVec::from_vec(vec![channel]));
            exr::prelude::Image::from_channels((depth.width, depth.height), channels)
                .write()
                .to_file(path)
                .map_err(|cause| match cause {
                    exr::error::Error::Io(e) => io_error(path, e),
                    cause => DataError::Exr {
                        path: path.to_path_buf(),
                        cause,
                    },
                })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_testkit::temp_dir;

    #[test]
    fn atomic_write_leaves_no_temporary_file() {
        let dir_tmp = temp_dir("atomic");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("sub/out.bin");
        write_atomic(&path, b"abc").unwrap();
        write_atomic(&path, b"defg").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"defg");
        let names: Vec<_> = std::fs::read_dir(dir.join("sub"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.bin")]);
    }

    #[test]
    fn stale_temporary_files_of_ended_processes_are_removed() {
        assert_eq!(temp_owner(".room_depth_mm.4321.tmp.png"), Some(4321));
        assert_eq!(temp_owner(".latest.77.tmp"), Some(77));
        for other in [
            "room.png",
            ".hidden.png",
            ".a.tmp.png",
            ".a.x.tmp.b.c",
            "a.5.tmp.png",
        ] {
            assert_eq!(temp_owner(other), None, "{other}");
        }
        let dir_tmp = temp_dir("stale");
        let dir = dir_tmp.path();
        // No process has an id this large (Linux's pid_max is at most 2^22); pid 1 always runs.
        let dead = ".room_depth_mm.4000000000.tmp.png";
        let keep = [
            format!(".room_depth_mm.{}.tmp.png", std::process::id()),
            ".room.1.tmp.npy".to_string(),
            "room.png".to_string(),
        ];
        for name in keep.iter().map(String::as_str).chain([dead]) {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        assert_eq!(remove_stale_temps(dir).unwrap().removed, 1);
        let mut left: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let mut want = keep.to_vec();
        want.sort();
        assert_eq!(left, want);
        assert_eq!(remove_stale_temps(&dir.join("missing")).unwrap().removed, 0);
    }

    #[test]
    fn png_round_trip_and_clear_errors() {
        let dir_tmp = temp_dir("io");
        let dir = dir_tmp.path().to_path_buf();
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
    }
}

#[cfg(test)]
mod depth_tests {
    use super::*;
    use pano_testkit::temp_dir;

    /// Matterport3D: uint16 4000 → 1 m, 65535 → 16.38375 m; Stanford: 512 → 1 m.
    #[test]
    fn u16_png_values_become_metres() {
        let dir_tmp = temp_dir("u16");
        let dir = dir_tmp.path().to_path_buf();
        let raw: Vec<u16> = vec![0, 1, 4000, 10000, 40000, 65535];
        let buf: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(3, 2, raw).unwrap();
        let path = dir.join("d.png");
        buf.save(&path).unwrap();
        let m = read_depth(&path, DepthFormat::U16Png { per_metre: 4000.0 }).unwrap();
        assert_eq!((m.height, m.width, m.channels), (2, 3, 1));
        assert_eq!(m.data, vec![0.0, 0.00025, 1.0, 2.5, 10.0, 16.38375]);
        let s = read_depth(&path, DepthFormat::U16Png { per_metre: 512.0 }).unwrap();
        assert_eq!(s.data[2], 4000.0 / 512.0);
        assert_eq!(s.data[5], 65535.0 / 512.0); // Stanford's "missing": 127.998 m
    }

    /// An 8-bit PNG where 16 bit is declared is a format error naming the file, not a silent
    /// depth scale 257× off.
    #[test]
    fn eight_bit_png_for_u16_depth_is_a_format_error() {
        let dir_tmp = temp_dir("u8");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("d.png");
        RgbImage::from_raw(2, 1, vec![1, 2, 3, 4, 5, 6])
            .unwrap()
            .save(&path)
            .unwrap();
        let err = read_depth(&path, DepthFormat::U16Png { per_metre: 4000.0 }).unwrap_err();
        assert!(matches!(err, DataError::Format { .. }), "{err}");
        assert!(
            err.to_string().contains("d.png") && err.to_string().contains("16-bit"),
            "{err}"
        );
    }

    /// PanoSUNCG: mean over the three channels × 10/255.
    #[test]
    fn rgb8_png_is_channel_mean_times_ten_over_255() {
        let dir_tmp = temp_dir("rgb8");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("d.png");
        RgbImage::from_raw(2, 1, vec![255, 255, 255, 10, 20, 60])
            .unwrap()
            .save(&path)
            .unwrap();
        let d = read_depth(&path, DepthFormat::Rgb8Png { max_metres: 10.0 }).unwrap();
        assert!((d.data[0] - 10.0).abs() < 1e-5);
        assert!(
            (d.data[1] - 30.0 * 10.0 / 255.0).abs() < 1e-5,
            "{}",
            d.data[1]
        );
    }

    /// EXR: a single float channel is metres as stored; an RGB EXR is OpenCV's grey.
    #[test]
    fn exr_depth_single_channel_and_rgb() {
        let dir_tmp = temp_dir("exr");
        let dir = dir_tmp.path().to_path_buf();
        let depth = Image::new(2, 2, 1, vec![0.0, 1.25, 9.5, f32::NAN]);
        let path = dir.join("d.exr");
        write_depth(&path, &depth, DepthFormat::Exr).unwrap();
        let back = read_depth(&path, DepthFormat::Exr).unwrap();
        assert_eq!(back.data[..3], depth.data[..3]);
        assert!(back.data[3].is_nan());
        let rgb = Image::new(1, 2, 3, vec![2.0, 2.0, 2.0, 1.0, 0.0, 0.0]);
        let path = dir.join("rgb.exr");
        write_rgb(&path, &rgb).unwrap();
        let back = read_depth(&path, DepthFormat::Exr).unwrap();
        assert!((back.data[0] - 2.0).abs() < 1e-6 && (back.data[1] - 0.299).abs() < 1e-6);
    }

    /// Truncated or corrupt PNG / JPEG / EXR files: a decode error naming the file.
    #[test]
    fn corrupt_files_give_decode_errors_naming_the_file() {
        let dir_tmp = temp_dir("corrupt");
        let dir = dir_tmp.path().to_path_buf();
        let img = Image::new(8, 16, 3, (0..384).map(|k| (k % 7) as f32 / 7.0).collect());
        for ext in ["png", "jpg"] {
            let good = dir.join(format!("good.{ext}"));
            write_rgb(&good, &img).unwrap();
            let bytes = std::fs::read(&good).unwrap();
            let bad = dir.join(format!("truncated.{ext}"));
            std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
            let err = read_rgb(&bad).unwrap_err();
            assert!(matches!(err, DataError::Decode { .. }), "{ext}: {err}");
            assert!(
                err.to_string().contains(&format!("truncated.{ext}")),
                "{err}"
            );
        }
        let good = dir.join("good.exr");
        write_depth(&good, &Image::zeros(8, 16, 1), DepthFormat::Exr).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let bad = dir.join("truncated.exr");
        std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_depth(&bad, DepthFormat::Exr).unwrap_err();
        assert!(matches!(err, DataError::Exr { .. }), "{err}");
        assert!(err.to_string().contains("truncated.exr"), "{err}");
        std::fs::write(&bad, b"not an exr at all").unwrap();
        assert!(matches!(
            read_depth(&bad, DepthFormat::Exr),
            Err(DataError::Exr { .. })
        ));
        let missing = read_depth(&dir.join("none.exr"), DepthFormat::Exr).unwrap_err();
        assert!(missing.is_missing_file(), "{missing}");
    }
}
