//! Every file reader against bad files, as one table: images (PNG, JPEG, EXR) as a dataset reads
//! them through a split list, each depth format, split lists, experiment configs, our `.bpk`
//! checkpoints and the reference's `.pth`. Each row is a file built here and what the reader
//! must give: an error naming the file and what was expected, or, where accepting is right
//! (a 16-bit PNG, a grey image, NaN depth pixels), the values it must read. `.npy` is only
//! written, never read, so it has no row.

use std::path::Path;

use burn::prelude::*;
use image::{ImageBuffer, Luma, Rgb, Rgba};
use pano_data::io::{DepthFormat, write_depth, write_rgb};
use pano_data::{DatasetKind, OpenOptions, Sample, Split, SplitSpec, describe, open};
use pano_geometry::Image;
use pano_geometry::depth::is_valid_depth;
use pano_model::weights::save_net;
use pano_model::{Backbone, NetConfig};
use pano_testkit::temp_dir;
use pano_tests::{declare_exr_size, declare_jpeg_size, declare_png_size};
use pano_train::config::ExperimentConfig;

/// The panoramas of the rows: 8×16.
const H: usize = 8;
const W: usize = 16;

/// What a row expects.
enum Expect {
    /// An error whose message holds the file's name and each of these.
    Error(&'static [&'static str]),
    /// Accepted; the check says what is wrong with what was read, if anything.
    Accept(fn(&Sample) -> Option<String>),
}

/// A file's bytes, made in memory.
fn png_bytes<P: image::PixelWithColorType>(img: &ImageBuffer<P, Vec<P::Subpixel>>) -> Vec<u8>
where
    [P::Subpixel]: image::EncodableLayout,
{
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// The bytes `write` writes to a file named `name` (for the writers that take a path).
fn written(name: &str, write: impl FnOnce(&Path)) -> Vec<u8> {
    let dir = temp_dir("bad-files");
    let path = dir.path().join(name);
    write(&path);
    std::fs::read(path).unwrap()
}

/// A colourful 8-bit RGB panorama of `h × w` as PNG, JPEG or EXR (by `ext`).
fn rgb_file(ext: &str, h: usize, w: usize) -> Vec<u8> {
    let data = (0..h * w * 3)
        .map(|k| ((k * 37) % 256) as f32 / 255.0)
        .collect();
    written(&format!("a.{ext}"), |p| {
        write_rgb(p, &Image::new(h, w, 3, data)).unwrap()
    })
}

/// A Matterport3D depth PNG (uint16, 4000 per metre) of `h × w` holding `values` in turn.
fn u16_depth(h: usize, w: usize, values: &[u16]) -> Vec<u8> {
    let raw = (0..h * w).map(|k| values[k % values.len()]).collect();
    png_bytes(&ImageBuffer::<Luma<u16>, _>::from_raw(w as u32, h as u32, raw).unwrap())
}

/// An EXR depth map (one float channel `Y`, metres) of `h × w` holding `values` in turn.
fn exr_depth(h: usize, w: usize, values: &[f32]) -> Vec<u8> {
    let data = (0..h * w).map(|k| values[k % values.len()]).collect();
    written("d.exr", |p| {
        write_depth(p, &Image::new(h, w, 1, data), DepthFormat::Exr).unwrap()
    })
}

/// An uncompressed EXR with the named float channels, every pixel 0.5, its header patched
/// to declare each channel subsampled 2×2 (the `exr` crate writes no subsampled files; the
/// data stays full size, so the file is inconsistent as well).
fn exr_subsampled(names: &[&str]) -> Vec<u8> {
    use exr::prelude::*;
    let channels = names
        .iter()
        .map(|name| AnyChannel::new(*name, FlatSamples::F32(vec![0.5; H * W])))
        .collect();
    let layer = Layer::new(
        (W, H),
        LayerAttributes::default(),
        Encoding::UNCOMPRESSED,
        AnyChannels::sort(channels),
    );
    let mut out = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_layer(layer)
        .write()
        .to_buffered(&mut out)
        .unwrap();
    let mut bytes = out.into_inner();
    // `channels` attribute: size (4), then per channel: name, NUL, pixel type (4), pLinear
    // and reserved (4), x sampling (4), y sampling (4).
    let key = b"channels\0chlist\0";
    let mut at = bytes.windows(key.len()).position(|k| k == key).unwrap() + key.len() + 4;
    for _ in names {
        at += bytes[at..].iter().position(|&b| b == 0).unwrap() + 1 + 8;
        bytes[at..at + 4].copy_from_slice(&2i32.to_le_bytes());
        bytes[at + 4..at + 8].copy_from_slice(&2i32.to_le_bytes());
        at += 8;
    }
    bytes
}

/// An EXR with the named float channels, every pixel 0.5.
fn exr_channels(names: &[&str]) -> Vec<u8> {
    use exr::prelude::*;
    let channels = names
        .iter()
        .map(|name| AnyChannel::new(*name, FlatSamples::F32(vec![0.5; H * W])))
        .collect();
    let mut out = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_channels((W, H), AnyChannels::sort(channels))
        .write()
        .to_buffered(&mut out)
        .unwrap();
    out.into_inner()
}

fn truncated(mut bytes: Vec<u8>) -> Vec<u8> {
    bytes.truncate(bytes.len() / 2);
    bytes
}

/// 16-bit RGB values of the 16-bit PNG row, and the value it must read as (v / 65535).
fn rgb16_value(k: usize) -> u16 {
    (k * 2741 % 65536) as u16
}

/// One data row: a dataset, its RGB and depth files (named `rgb.EXT` and `depth.EXT`), the file
/// the row is about, and what loading the sample gives.
struct DataRow {
    case: &'static str,
    kind: DatasetKind,
    rgb: (&'static str, Vec<u8>),
    depth: (&'static str, Vec<u8>),
    /// Whether the row is about the depth file (else the RGB one).
    about_depth: bool,
    expect: Expect,
}

/// The depth of the sample must be `want` (after the dataset's clamp), pixel by pixel in turn,
/// NaN where `want` is NaN, and valid exactly where `valid` says.
fn depth_is(s: &Sample, want: &[f32], valid: &[bool]) -> Option<String> {
    s.depth.data.iter().enumerate().find_map(|(k, &d)| {
        let (w, v) = (want[k % want.len()], valid[k % valid.len()]);
        let same = if w.is_nan() { d.is_nan() } else { d == w };
        (!same || is_valid_depth(d) != v).then(|| format!("pixel {k}: {d}, want {w} (valid {v})"))
    })
}

fn data_rows() -> Vec<DataRow> {
    let good_rgb = || ("png", rgb_file("png", H, W));
    let good_depth = || ("png", u16_depth(H, W, &[4000, 8000]));
    let rgb_row = |case, rgb: (&'static str, Vec<u8>), expect| DataRow {
        case,
        kind: DatasetKind::Matterport3d,
        rgb,
        depth: good_depth(),
        about_depth: false,
        expect,
    };
    let depth_row = |case, kind, depth: (&'static str, Vec<u8>), expect| DataRow {
        case,
        kind,
        rgb: good_rgb(),
        depth,
        about_depth: true,
        expect,
    };
    let m3d = DatasetKind::Matterport3d;
    let d3d60 = DatasetKind::ThreeD60;
    let suncg = DatasetKind::PanoSuncg;
    let rgb16: Vec<u16> = (0..H * W * 3).map(rgb16_value).collect();
    let grey: Vec<u8> = (0..H * W).map(|k| (k * 7 % 256) as u8).collect();
    let rgba: Vec<u8> = (0..H * W * 4).map(|k| (k * 5 % 256) as u8).collect();
    let nan_exr = {
        let mut data = vec![0.25f32; H * W * 3];
        data[0] = f32::NAN;
        data[3 * (W + 2) + 1] = f32::INFINITY;
        written("n.exr", |p| {
            write_rgb(p, &Image::new(H, W, 3, data)).unwrap()
        })
    };
    let mut huge_png = rgb_file("png", H, W);
    declare_png_size(&mut huge_png, 100_000, 50_000);
    let mut huge_jpg = rgb_file("jpg", H, W);
    declare_jpeg_size(&mut huge_jpg, 40_000, 20_000);
    let mut huge_exr = rgb_file("exr", H, W);
    declare_exr_size(&mut huge_exr, 1 << 20, 1 << 19);
    let mut huge_depth_png = u16_depth(H, W, &[4000]);
    declare_png_size(&mut huge_depth_png, 1 << 20, 1 << 19);
    let mut huge_depth_exr = exr_depth(H, W, &[1.0]);
    declare_exr_size(&mut huge_depth_exr, 1 << 20, 1 << 19);
    vec![
        // RGB (every dataset reads it the same way).
        rgb_row("empty PNG", ("png", vec![]), Expect::Error(&["empty"])),
        rgb_row(
            "truncated PNG",
            ("png", truncated(rgb_file("png", H, W))),
            Expect::Error(&["cannot decode image"]),
        ),
        rgb_row(
            "truncated JPEG",
            ("jpg", truncated(rgb_file("jpg", H, W))),
            Expect::Error(&["truncated JPEG"]),
        ),
        rgb_row(
            "truncated EXR",
            ("exr", truncated(rgb_file("exr", H, W))),
            Expect::Error(&["cannot decode image", "OpenExr"]),
        ),
        rgb_row(
            "huge-header PNG",
            ("png", huge_png),
            Expect::Error(&["declares 100000×50000", "at most 16384×8192"]),
        ),
        rgb_row(
            "huge-header JPEG",
            ("jpg", huge_jpg),
            Expect::Error(&["declares 40000×20000", "at most 16384×8192"]),
        ),
        rgb_row(
            "huge-header EXR",
            ("exr", huge_exr),
            Expect::Error(&["declares 1048576×524288", "at most 16384×8192"]),
        ),
        DataRow {
            case: "1×1 PNG",
            kind: m3d,
            rgb: ("png", rgb_file("png", 1, 1)),
            depth: ("png", u16_depth(1, 1, &[4000])),
            about_depth: false,
            expect: Expect::Error(&["1×1 is not an equirectangular panorama", "2 × height"]),
        },
        DataRow {
            case: "non-2:1 PNG",
            kind: m3d,
            rgb: ("png", rgb_file("png", H, H)),
            depth: ("png", u16_depth(H, H, &[4000])),
            about_depth: false,
            expect: Expect::Error(&["8×8 is not an equirectangular panorama"]),
        },
        rgb_row(
            "NaN and Inf in an EXR",
            ("exr", nan_exr),
            Expect::Error(&[
                "1 values are NaN and 1 infinite",
                "row 0, column 0",
                "finite",
            ]),
        ),
        rgb_row(
            "16-bit RGB PNG (accepted: v / 65535)",
            (
                "png",
                png_bytes(
                    &ImageBuffer::<Rgb<u16>, _>::from_raw(W as u32, H as u32, rgb16).unwrap(),
                ),
            ),
            Expect::Accept(|s| {
                s.rgb.data.iter().enumerate().find_map(|(k, &v)| {
                    let want = rgb16_value(k) as f32 / 65535.0;
                    ((v - want).abs() > 1e-6).then(|| format!("value {k}: {v}, want {want}"))
                })
            }),
        ),
        rgb_row(
            "grey PNG, 1 channel (accepted: grey RGB, as OpenCV's IMREAD_COLOR)",
            (
                "png",
                png_bytes(&ImageBuffer::<Luma<u8>, _>::from_raw(W as u32, H as u32, grey).unwrap()),
            ),
            Expect::Accept(|s| {
                s.rgb.data.chunks(3).enumerate().find_map(|(k, p)| {
                    let want = (k * 7 % 256) as f32 / 255.0;
                    let off = p.iter().any(|v| (v - want).abs() > 1e-6);
                    off.then(|| format!("pixel {k}: {p:?}, want {want}"))
                })
            }),
        ),
        rgb_row(
            "RGBA PNG, 4 channels (accepted: alpha dropped)",
            (
                "png",
                png_bytes(&ImageBuffer::<Rgba<u8>, _>::from_raw(W as u32, H as u32, rgba).unwrap()),
            ),
            Expect::Accept(|s| {
                s.rgb.data.chunks(3).enumerate().find_map(|(k, p)| {
                    let want: Vec<f32> = (0..3)
                        .map(|c| ((4 * k + c) * 5 % 256) as f32 / 255.0)
                        .collect();
                    (p != want).then(|| format!("pixel {k}: {p:?}, want {want:?}"))
                })
            }),
        ),
        rgb_row(
            "subsampled RGB EXR",
            ("exr", exr_subsampled(&["B", "G", "R"])),
            Expect::Error(&["subsampling not supported"]),
        ),
        // 16-bit depth PNG (Matterport3D, Stanford2D3D).
        depth_row(
            "empty depth PNG",
            m3d,
            ("png", vec![]),
            Expect::Error(&["empty"]),
        ),
        depth_row(
            "truncated depth PNG",
            m3d,
            ("png", truncated(u16_depth(H, W, &[4000]))),
            Expect::Error(&["cannot decode image"]),
        ),
        depth_row(
            "huge-header depth PNG",
            m3d,
            ("png", huge_depth_png),
            Expect::Error(&["declares 1048576×524288"]),
        ),
        depth_row(
            "1×1 depth PNG",
            m3d,
            ("png", u16_depth(1, 1, &[4000])),
            Expect::Error(&["depth is 1×1 but its RGB image is 8×16"]),
        ),
        depth_row(
            "8-bit RGB depth PNG",
            m3d,
            ("png", rgb_file("png", H, W)),
            Expect::Error(&["expected a 16-bit single-channel PNG, found Rgb8"]),
        ),
        depth_row(
            "16-bit RGB depth PNG (3 channels)",
            m3d,
            (
                "png",
                png_bytes(
                    &ImageBuffer::<Rgb<u16>, _>::from_raw(
                        W as u32,
                        H as u32,
                        vec![4000; H * W * 3],
                    )
                    .unwrap(),
                ),
            ),
            Expect::Error(&["expected a 16-bit single-channel PNG, found Rgb16"]),
        ),
        depth_row(
            "depth PNG with no valid pixel",
            m3d,
            ("png", u16_depth(H, W, &[0, 60000])),
            Expect::Error(&["no valid depth"]),
        ),
        // EXR depth (3D60).
        depth_row(
            "empty depth EXR",
            d3d60,
            ("exr", vec![]),
            Expect::Error(&["empty"]),
        ),
        depth_row(
            "truncated depth EXR",
            d3d60,
            ("exr", truncated(exr_depth(H, W, &[1.0]))),
            Expect::Error(&["cannot decode EXR"]),
        ),
        depth_row(
            "huge-header depth EXR",
            d3d60,
            ("exr", huge_depth_exr),
            Expect::Error(&["declares 1048576×524288"]),
        ),
        depth_row(
            "1×1 depth EXR",
            d3d60,
            ("exr", exr_depth(1, 1, &[1.0])),
            Expect::Error(&["depth is 1×1 but its RGB image is 8×16"]),
        ),
        depth_row(
            "NaN, Inf and negative depth pixels (accepted: invalid pixels, as the reference's mask)",
            d3d60,
            (
                "exr",
                exr_depth(H, W, &[f32::NAN, 2.5, f32::INFINITY, -1.0]),
            ),
            // Inf is clamped to 11 (3D60: d > 10 → 11), outside the mask as NaN and -1 are.
            Expect::Accept(|s| {
                depth_is(
                    s,
                    &[f32::NAN, 2.5, 11.0, -1.0],
                    &[false, true, false, false],
                )
            }),
        ),
        depth_row(
            "all-NaN depth EXR",
            d3d60,
            ("exr", exr_depth(H, W, &[f32::NAN])),
            Expect::Error(&["no valid depth"]),
        ),
        depth_row(
            "all-negative depth EXR",
            d3d60,
            ("exr", exr_depth(H, W, &[-2.0])),
            Expect::Error(&["no valid depth"]),
        ),
        depth_row(
            "depth EXR with two unnamed channels",
            d3d60,
            ("exr", exr_channels(&["A", "Z"])),
            Expect::Error(&[
                "expected an EXR with one channel, Y, or R G B",
                "\"A\", \"Z\"",
            ]),
        ),
        depth_row(
            "subsampled depth EXR",
            d3d60,
            ("exr", exr_subsampled(&["Y"])),
            Expect::Error(&["EXR"]),
        ),
        // 8-bit 3-channel depth PNG (PanoSUNCG).
        depth_row(
            "grey depth PNG for PanoSUNCG (1 channel)",
            suncg,
            (
                "png",
                png_bytes(
                    &ImageBuffer::<Luma<u8>, _>::from_raw(W as u32, H as u32, vec![9; H * W])
                        .unwrap(),
                ),
            ),
            Expect::Error(&["expected an 8-bit 3-channel PNG, found L8"]),
        ),
        depth_row(
            "16-bit RGB depth PNG for PanoSUNCG",
            suncg,
            (
                "png",
                png_bytes(
                    &ImageBuffer::<Rgb<u16>, _>::from_raw(W as u32, H as u32, vec![9; H * W * 3])
                        .unwrap(),
                ),
            ),
            Expect::Error(&["expected an 8-bit 3-channel PNG, found Rgb16"]),
        ),
    ]
}

/// The split-list line of `kind` for `rgb.EXT` and `depth.EXT` (3D60 names carry the view and
/// rotation).
fn list_line(kind: DatasetKind, rgb_ext: &str, depth_ext: &str) -> (String, String) {
    match kind {
        DatasetKind::ThreeD60 => (
            format!("s_color_0_Left_Down_0.0.{rgb_ext}"),
            format!("s_depth_0_Left_Down_0.0.{depth_ext}"),
        ),
        _ => (format!("rgb.{rgb_ext}"), format!("depth.{depth_ext}")),
    }
}

#[test]
fn every_image_and_depth_reader_against_bad_files() {
    let mut failures = Vec::new();
    for row in data_rows() {
        let dir = temp_dir("bad-files");
        let root = dir.path();
        let (rgb_name, depth_name) = list_line(row.kind, row.rgb.0, row.depth.0);
        std::fs::write(root.join(&rgb_name), &row.rgb.1).unwrap();
        std::fs::write(root.join(&depth_name), &row.depth.1).unwrap();
        let list = root.join("list.txt");
        std::fs::write(&list, format!("{rgb_name} {depth_name}\n")).unwrap();
        let options = OpenOptions::default();
        let sel = SplitSpec::list(Split::Test, &list);
        let ds = open(row.kind, Some(root), sel, H, W, &options).unwrap();
        let file = if row.about_depth {
            depth_name
        } else {
            rgb_name
        };
        let result = ds.load(0);
        eprintln!(
            "{}: {:?}",
            row.case,
            result.as_ref().map(|_| ()).map_err(|e| describe(e))
        );
        let failure = match (&result, &row.expect) {
            (Err(e), Expect::Error(parts)) => {
                let e = describe(e);
                std::iter::once(file.as_str())
                    .chain(parts.iter().copied())
                    .find(|p| !e.contains(p))
                    .map(|p| format!("`{p}` not in: {e}"))
            }
            (Err(e), Expect::Accept(_)) => Some(format!("refused: {e}")),
            (Ok(_), Expect::Error(_)) => Some("accepted".into()),
            (Ok(s), Expect::Accept(ok)) => ok(s),
        };
        if let Some(f) = failure {
            failures.push(format!("{}: {f}", row.case));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// What a row of the other readers expects.
enum Gives {
    /// An error whose message holds the file's name and each of these.
    Error(&'static [&'static str]),
    /// Accepted, reading as this.
    Reads(&'static str),
}

/// A reader of one kind of file, with what it read in a few words.
type Reader = fn(&Path) -> Result<String, String>;

/// A split list of Matterport3D, opened against the folder it is in (no sample is read).
fn split_list(path: &Path) -> Result<String, String> {
    let sel = SplitSpec::list(Split::Test, path);
    let options = OpenOptions::default();
    let ds = open(
        DatasetKind::Matterport3d,
        path.parent(),
        sel,
        H,
        W,
        &options,
    );
    ds.map(|ds| format!("{} samples", ds.len()))
        .map_err(|e| describe(&e))
}

fn config(path: &Path) -> Result<String, String> {
    ExperimentConfig::load(path)
        .map(|c| c.summary())
        .map_err(|e| describe(&e))
}

/// One of our checkpoints or a reference `.pth`, as `eval`, `predict` and `info` read them.
fn checkpoint(path: &Path) -> Result<String, String> {
    let plain = pano_model::NetConfig::unifuse_resnet18();
    pano_model::checkpoint::load_model(path, &Device::flex(), &plain)
        .map(|(c, _, _)| format!("{}×{}", c.height, c.width))
        .map_err(|e| describe(&e))
}

/// `bytes` with the byte in the middle changed (inside the tensors of a checkpoint).
fn flipped(mut bytes: Vec<u8>) -> Vec<u8> {
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x10;
    bytes
}

/// The synthetic recipe with `from` replaced by `to`.
fn recipe_with(from: &str, to: &str) -> Vec<u8> {
    let text = include_str!("../../configs/synthetic.json");
    assert!(text.contains(from), "{from}");
    text.replace(from, to).into_bytes()
}

/// A randomly initialised Equi R18 at 64×128 saved as a `.bpk` whose stored config is `config`
/// (the weights stay those of the 64×128 network).
fn bpk(config: NetConfig) -> Vec<u8> {
    let device = Device::flex();
    let net = NetConfig::equi(Backbone::ResNet18)
        .with_size(64)
        .init(&device)
        .unwrap();
    written("m.bpk", |p| save_net(&net, &config, None, p).unwrap())
}

/// The golden miniature reference checkpoint `legacy_pth/zip.pth` with the opcode of its
/// pickle at `at` (a one-byte integer, `K n`, asserted) replaced by a 4-byte one of
/// 2^31 − 1 (`J …`), as a new (stored) zip. The pickle at 157 is the first tensor's storage
/// size (108), at 166 the first dimension of its shape (4).
fn pth_declaring_huge(at: usize, was: u8) -> Vec<u8> {
    use std::io::{Read, Write};
    let golden = std::fs::read(crate::model::golden_path("legacy_pth", "zip.pth")).unwrap();
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(golden)).unwrap();
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for k in 0..archive.len() {
        let mut entry = archive.by_index(k).unwrap();
        let name = entry.name().unwrap().to_string();
        let mut data = Vec::new();
        entry.read_to_end(&mut data).unwrap();
        if name.ends_with("data.pkl") {
            assert_eq!(data[at..at + 2], [b'K', was], "the golden pickle changed");
            let mut huge = vec![b'J'];
            huge.extend_from_slice(&i32::MAX.to_le_bytes());
            data.splice(at..at + 2, huge);
        }
        out.start_file(name, stored).unwrap();
        out.write_all(&data).unwrap();
    }
    out.finish().unwrap().into_inner()
}

#[test]
fn every_list_config_and_checkpoint_reader_against_bad_files() {
    let equi = NetConfig::equi(Backbone::ResNet18);
    let good_bpk = bpk(equi.clone().with_size(64));
    let mut huge_bpk = good_bpk.clone();
    // The burnpack header: magic (4), version (2), metadata size (4, little-endian).
    huge_bpk[6..10].copy_from_slice(&u32::MAX.to_le_bytes());
    let pth = std::fs::read(crate::model::golden_path("legacy_pth", "zip.pth")).unwrap();
    let rows: Vec<(&str, Reader, &str, Vec<u8>, Gives)> = vec![
        // Split lists.
        (
            "empty split list",
            split_list,
            "list.txt",
            vec![],
            Gives::Error(&["at least one `<rgb> <depth>` line", "found no sample line"]),
        ),
        (
            "split list of comments only",
            split_list,
            "list.txt",
            b"# rgb depth\n\n".to_vec(),
            Gives::Error(&["at least one `<rgb> <depth>` line", "found no sample line"]),
        ),
        (
            "split list cut inside its last line",
            split_list,
            "list.txt",
            b"a.png a_d.png\nb.png".to_vec(),
            Gives::Error(&["line 2", "expected two paths", "found 1 field"]),
        ),
        (
            "split list without a final newline (accepted)",
            split_list,
            "list.txt",
            b"a.png a_d.png\nb.png b_d.png".to_vec(),
            Gives::Reads("2 samples"),
        ),
        (
            "split list that is not text",
            split_list,
            "list.txt",
            vec![0x89, b'P', b'N', b'G', 0xff, 0xfe, 0],
            Gives::Error(&["UTF-8"]),
        ),
        (
            "split list with an absolute path",
            split_list,
            "list.txt",
            b"/etc/passwd a_d.png\n".to_vec(),
            Gives::Error(&["line 1", "leaves the data folder"]),
        ),
        // Experiment configs.
        (
            "empty config",
            config,
            "c.json",
            vec![],
            Gives::Error(&["EOF"]),
        ),
        (
            "truncated config",
            config,
            "c.json",
            include_bytes!("../../configs/synthetic.json")[..200].to_vec(),
            Gives::Error(&["EOF", "line"]),
        ),
        (
            "config over 1 MiB",
            config,
            "c.json",
            recipe_with("\"epochs\"", &format!("{}\"epochs\"", " ".repeat(1 << 20))),
            Gives::Error(&["larger than 1048576 bytes"]),
        ),
        (
            "config of height 1",
            config,
            "c.json",
            recipe_with("\"height\": 64", "\"height\": 1"),
            Gives::Error(&["model.height", "multiple of 32", "got 1"]),
        ),
        (
            "config of height 2^20",
            config,
            "c.json",
            recipe_with("\"height\": 64", "\"height\": 1048576"),
            Gives::Error(&["model.height", "up to 4096"]),
        ),
        (
            "config of height 2^64 - 1 (no overflow)",
            config,
            "c.json",
            recipe_with("\"height\": 64", "\"height\": 18446744073709551615"),
            Gives::Error(&["model.height", "got 18446744073709551615"]),
        ),
        (
            "config not 2:1",
            config,
            "c.json",
            recipe_with("\"width\": 128", "\"width\": 96"),
            Gives::Error(&["model.width"]),
        ),
        (
            "config with lr 1e999 (infinite)",
            config,
            "c.json",
            recipe_with("\"lr\": 0.0003", "\"lr\": 1e999"),
            Gives::Error(&["number out of range at line 20 column 15"]),
        ),
        (
            "config with Adam beta1 1.5",
            config,
            "c.json",
            recipe_with("\"beta1\": 0.9", "\"beta1\": 1.5"),
            Gives::Error(&["optim.beta1", "in [0, 1)", "got 1.5"]),
        ),
        (
            "config with eps 0",
            config,
            "c.json",
            recipe_with("\"eps\": 1e-08", "\"eps\": 0"),
            Gives::Error(&["optim.eps", "positive"]),
        ),
        (
            "config with 100000 loader threads",
            config,
            "c.json",
            recipe_with("\"workers\": 2", "\"workers\": 100000"),
            Gives::Error(&["data.workers", "at most 256"]),
        ),
        (
            "config with 10^12 synthetic training scenes",
            config,
            "c.json",
            recipe_with("240,", "1000000000000,"),
            Gives::Error(&["data.synthetic (train scenes)", "at most 16777216"]),
        ),
        // Our checkpoints.
        (
            "empty .bpk",
            checkpoint,
            "m.bpk",
            vec![],
            Gives::Error(&["the file is empty"]),
        ),
        (
            "truncated .bpk",
            checkpoint,
            "m.bpk",
            truncated(good_bpk.clone()),
            Gives::Error(&["cannot read burnpack weights"]),
        ),
        (
            "huge-header .bpk (metadata size 4 GiB)",
            checkpoint,
            "m.bpk",
            huge_bpk,
            Gives::Error(&["cannot read burnpack weights", "exceeds"]),
        ),
        (
            ".bpk with a byte changed inside its weights",
            checkpoint,
            "m.bpk",
            flipped(good_bpk.clone()),
            Gives::Error(&["damaged", "checksum", "was written with"]),
        ),
        (
            "good .bpk (accepted)",
            checkpoint,
            "m.bpk",
            good_bpk,
            Gives::Reads("64×128"),
        ),
        (
            ".bpk whose stored size is 2^20 rows",
            checkpoint,
            "m.bpk",
            bpk(equi.clone().with_size(1 << 20)),
            Gives::Error(&["1048576"]),
        ),
        (
            ".bpk whose stored height is 2^64 - 1 (no overflow)",
            checkpoint,
            "m.bpk",
            bpk(equi.clone().with_height(usize::MAX).with_width(2)),
            Gives::Error(&["18446744073709551615×2"]),
        ),
        (
            ".bpk whose stored size is 1×1",
            checkpoint,
            "m.bpk",
            bpk(equi.clone().with_height(1).with_width(1)),
            Gives::Error(&["1×1"]),
        ),
        (
            ".bpk whose stored size is not 2:1",
            checkpoint,
            "m.bpk",
            bpk(equi.clone().with_height(64).with_width(64)),
            Gives::Error(&["64×64"]),
        ),
        (
            ".bpk whose stored network is another",
            checkpoint,
            "m.bpk",
            bpk(NetConfig::equi(Backbone::ResNet34).with_size(64)),
            Gives::Error(&["cannot read burnpack weights", "Missing tensors"]),
        ),
        // Reference checkpoints.
        (
            "empty .pth",
            checkpoint,
            "model.pth",
            vec![],
            Gives::Error(&["the file is empty"]),
        ),
        (
            ".pth whose pickle declares a storage of 2^31 - 1 floats",
            checkpoint,
            "model.pth",
            pth_declaring_huge(157, 108),
            // Burn reads the stored bytes, not the declared size; the tensor is what it is.
            Gives::Error(&["tensor `equi_encoder.conv1.weight` has shape [4, 3, 3, 3]"]),
        ),
        (
            ".pth whose pickle declares a tensor of 2^31 - 1 × 3 × 3 × 3",
            checkpoint,
            "model.pth",
            pth_declaring_huge(166, 4),
            Gives::Error(&["shape [2147483647, 3, 3, 3]", "storage '0' declares 108"]),
        ),
        (
            "truncated .pth",
            checkpoint,
            "model.pth",
            truncated(pth.clone()),
            Gives::Error(&["cannot read PyTorch weights"]),
        ),
    ];
    let mut failures = Vec::new();
    for (case, read, name, bytes, gives) in rows {
        let dir = temp_dir("bad-files");
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let outcome = read(&path);
        eprintln!("{case}: {outcome:?}");
        let failure = match (outcome, gives) {
            (Err(e), Gives::Error(parts)) => std::iter::once(name)
                .chain(parts.iter().copied())
                .find(|p| !e.contains(p))
                .map(|p| format!("`{p}` not in: {e}")),
            (Err(e), Gives::Reads(_)) => Some(format!("refused: {e}")),
            (Ok(got), Gives::Error(_)) => Some(format!("accepted as {got}")),
            (Ok(got), Gives::Reads(want)) => (got != want).then(|| format!("read {got}")),
        };
        if let Some(f) = failure {
            failures.push(format!("{case}: {f}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
