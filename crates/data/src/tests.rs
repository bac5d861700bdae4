//! Pipeline tests: each dataset read from small files written here in its exact format and path
//! layout, the clamps and masks, the Stanford repeat, the 3D60 rotation, every bad-input error,
//! augmentation and the loader (determinism whatever the worker count, skipping bad samples).

use std::path::{Path, PathBuf};

use burn::prelude::*;
use image::{ImageBuffer, Luma, RgbImage};
use pano_geometry::depth::is_valid_depth;
use pano_geometry::{Image, Interp, SampleMap};
use pano_testkit::temp_dir;

use crate::io::{DepthFormat, write_depth, write_rgb};
use crate::*;

/// A colourful RGB test image with 8-bit levels (PNG stores it exactly).
fn pattern(h: usize, w: usize, seed: usize) -> Image {
    let data = (0..h * w * 3)
        .map(|k| ((k * 37 + seed * 101) % 256) as f32 / 255.0)
        .collect();
    Image::new(h, w, 3, data)
}

fn write_u16(path: &Path, h: usize, w: usize, values: &[u16]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let raw: Vec<u16> = (0..h * w).map(|k| values[k % values.len()]).collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(w as u32, h as u32, raw).unwrap();
    buf.save(path).unwrap();
}

fn write_image(path: &Path, img: &Image) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    write_rgb(path, img).unwrap();
}

fn write_list(root: &Path, name: &str, lines: &[String]) -> PathBuf {
    let path = root.join(name);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

fn open_list(kind: DatasetKind, root: &Path, list: &Path, split: Split, h: usize) -> Dataset {
    open(
        kind,
        Some(root),
        SplitSpec::list(split, list),
        h,
        2 * h,
        &OpenOptions::default(),
    )
    .unwrap()
}

fn mask_of(depth: &Image) -> Vec<f32> {
    depth
        .data
        .iter()
        .map(|&d| if is_valid_depth(d) { 1.0 } else { 0.0 })
        .collect()
}

/// Matterport3D: `<scene>/pano_skybox_color/<id>.jpg` + `<scene>/pano_depth/<id>.png`,
/// uint16 / 4000, d > 11 → 11, mask 0 < d ≤ 10; a 2× larger file is nearest-resized.
#[test]
fn matterport3d_decoding_clamp_and_mask() {
    let root_tmp = temp_dir("mp3d");
    let root = root_tmp.path().to_path_buf();
    let id = "06addff1d8274747b7a1957b2f03b736";
    // 0 (missing), 1 m, 10 m, 10.5 m, 11 m, 12 m.
    let values = [0u16, 4000, 40000, 42000, 44000, 48000];
    write_image(
        &root.join(format!("2t7WUuJeko7/pano_skybox_color/{id}.jpg")),
        &pattern(8, 16, 0),
    );
    write_u16(
        &root.join(format!("2t7WUuJeko7/pano_depth/{id}.png")),
        8,
        16,
        &values,
    );
    let list = write_list(
        &root,
        "matterport3d_test.txt",
        &[format!(
            "2t7WUuJeko7/pano_skybox_color/{id}.jpg 2t7WUuJeko7/pano_depth/{id}.png"
        )],
    );
    let ds = open_list(DatasetKind::Matterport3d, &root, &list, Split::Test, 8);
    let s = ds.load(0).unwrap();
    assert_eq!(&s.depth.data[..6], &[0.0, 1.0, 10.0, 10.5, 11.0, 11.0]);
    assert_eq!(&mask_of(&s.depth)[..6], &[0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    // JPEG is lossy: the colours are close, not equal.
    let err: f32 = s
        .rgb
        .data
        .iter()
        .zip(&pattern(8, 16, 0).data)
        .map(|(a, b)| (a - b).abs())
        .sum::<f32>()
        / s.rgb.data.len() as f32;
    assert!(err < 0.2, "{err}");

    // Stored at 16 × 32, read at 8 × 16: depth takes source pixels (2i, 2j) (OpenCV nearest).
    let raw: Vec<u16> = (0..16 * 32).map(|k| 100 * (k as u16 % 97) + 4000).collect();
    write_u16(&root.join("big/pano_depth/a.png"), 16, 32, &raw);
    write_image(
        &root.join("big/pano_skybox_color/a.jpg"),
        &pattern(16, 32, 1),
    );
    let list = write_list(
        &root,
        "big.txt",
        &["big/pano_skybox_color/a.jpg big/pano_depth/a.png".into()],
    );
    let s = open_list(DatasetKind::Matterport3d, &root, &list, Split::Test, 8)
        .load(0)
        .unwrap();
    for (i, j) in [(0, 0), (3, 5), (7, 15)] {
        assert_eq!(
            s.depth.get(i, j, 0),
            raw[(2 * i) * 32 + 2 * j] as f32 / 4000.0
        );
    }
}

/// Stanford2D3D: `area_N/rgb_/…_rgb.png` + `area_N/depth/…_depth.png`, uint16 / 512,
/// 65535 (missing) → 128 m → clamped to 11 and masked; the train list repeats 10×.
#[test]
fn stanford2d3d_scale_missing_value_and_repeat() {
    let root_tmp = temp_dir("s2d3d");
    let root = root_tmp.path().to_path_buf();
    let name = "camera_029bb1440fca47e2886a88559bbf8d00_hallway_1_frame_equirectangular_domain";
    let mut lines = Vec::new();
    for area in ["area_5a", "area_6"] {
        write_image(
            &root.join(format!("{area}/rgb_/{name}_rgb.png")),
            &pattern(8, 16, 2),
        );
        write_u16(
            &root.join(format!("{area}/depth/{name}_depth.png")),
            8,
            16,
            &[512, 65535, 2560, 0],
        );
        lines.push(format!(
            "{area}/rgb_/{name}_rgb.png {area}/depth/{name}_depth.png"
        ));
    }
    let list = write_list(&root, "stanford2d3d_train.txt", &lines);
    let train = open_list(DatasetKind::Stanford2d3d, &root, &list, Split::Train, 8);
    assert_eq!((train.base_len(), train.repeat(), train.len()), (2, 10, 20));
    let s = train.load(13).unwrap(); // 13 = line 2 (index 1) of the third repeat
    assert_eq!(&s.depth.data[..4], &[1.0, 11.0, 5.0, 0.0]);
    assert_eq!(&mask_of(&s.depth)[..4], &[1.0, 0.0, 1.0, 0.0]);
    assert_eq!(s.rgb, pattern(8, 16, 2)); // PNG: exact
    let val = open_list(DatasetKind::Stanford2d3d, &root, &list, Split::Val, 8);
    assert_eq!(val.len(), 2);
    let opts = OpenOptions {
        repeat: Some(3),
        ..OpenOptions::default()
    };
    let three = open(
        DatasetKind::Stanford2d3d,
        Some(&root),
        SplitSpec::list(Split::Train, &list),
        8,
        16,
        &opts,
    );
    assert_eq!(three.unwrap().len(), 6);
}

/// 3D60: EXR metres, d > 10 → 11; the listed `…_Left_Down_<rot>.0` name is read as the
/// `…_0.0` render rolled by `w·rot/360` columns, for all four angles; other views are refused.
#[test]
fn threed60_rotation_roll_exr_and_clamp() {
    let root_tmp = temp_dir("3d60");
    let root = root_tmp.path().to_path_buf();
    let (h, w) = (8, 16);
    let rgb = pattern(h, w, 3);
    let depth = Image::new(
        h,
        w,
        1,
        (0..h * w)
            .map(|k| [1.5, 10.0, 10.5, 0.0][k % 4] + (k / 4) as f32 * 1e-3)
            .collect(),
    );
    let stem = "Matterport3D/86_fa5f164b48f043c6b2b0bb9e8631a4821";
    write_image(
        &root.join(format!("{stem}_color_0_Left_Down_0.0.png")),
        &rgb,
    );
    std::fs::create_dir_all(root.join("Matterport3D")).unwrap();
    write_depth(
        &root.join(format!("{stem}_depth_0_Left_Down_0.0.exr")),
        &depth,
        DepthFormat::Exr,
    )
    .unwrap();
    let lines: Vec<String> = [0, 90, 180, 270]
        .iter()
        .map(|r| format!("{stem}_color_0_Left_Down_{r}.0.png {stem}_depth_0_Left_Down_{r}.0.exr"))
        .collect();
    let list = write_list(&root, "3d60_test.txt", &lines);
    let ds = open_list(DatasetKind::ThreeD60, &root, &list, Split::Test, h);
    let mut clamped = depth.clone();
    for d in &mut clamped.data {
        if *d > 10.0 {
            *d = 11.0;
        }
    }
    assert_eq!(ds.load(0).unwrap().depth.data[..4], [1.5, 10.0, 11.0, 0.0]);
    for (i, rot) in [0usize, 90, 180, 270].into_iter().enumerate() {
        let s = ds.load(i).unwrap();
        let k = w * rot / 360;
        assert_eq!(s.rgb, roll(&rgb, k), "rotation {rot}");
        assert_eq!(s.depth, roll(&clamped, k), "rotation {rot}");
    }
    assert_eq!(ds.yaw_max(), w / 4);
    let list = write_list(
        &root,
        "right.txt",
        &[format!(
            "{stem}_color_0_Right_0.0.png {stem}_depth_0_Right_0.0.exr"
        )],
    );
    let err = open(
        DatasetKind::ThreeD60,
        Some(&root),
        SplitSpec::list(Split::Test, &list),
        h,
        w,
        &OpenOptions::default(),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("right.txt line 1") && err.to_string().contains("Left_Down"),
        "{err}"
    );
}

/// PanoSUNCG: `rotated/<house>/<k>.txt/<n>_color.png` (`<k>.txt` is a folder) and an 8-bit
/// 3-channel depth PNG: mean × 10/255, no clamp.
#[test]
fn panosuncg_three_channel_depth() {
    let root_tmp = temp_dir("suncg");
    let root = root_tmp.path().to_path_buf();
    let dir = root.join("rotated/1844210a82c56df9282040d12eb8908d/0.txt");
    write_image(&dir.join("0_color.png"), &pattern(8, 16, 4));
    let px = [[255u8, 255, 255], [51, 51, 51], [0, 0, 0], [10, 20, 60]];
    let raw: Vec<u8> = (0..8 * 16).flat_map(|k| px[k % 4]).collect();
    RgbImage::from_raw(16, 8, raw)
        .unwrap()
        .save(dir.join("0_depth.png"))
        .unwrap();
    let rel = "rotated/1844210a82c56df9282040d12eb8908d/0.txt";
    let list = write_list(
        &root,
        "panosuncg_val.txt",
        &[format!("{rel}/0_color.png {rel}/0_depth.png")],
    );
    let s = open_list(DatasetKind::PanoSuncg, &root, &list, Split::Val, 8)
        .load(0)
        .unwrap();
    let want = [10.0, 2.0, 0.0, 30.0 * 10.0 / 255.0];
    for (got, want) in s.depth.data[..4].iter().zip(want) {
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }
    assert_eq!(&mask_of(&s.depth)[..4], &[1.0, 1.0, 0.0, 1.0]);
}

/// Every bad input gives an error naming the split list, the line and the file.
#[test]
fn bad_inputs_give_errors_naming_file_and_line() {
    let root_tmp = temp_dir("bad");
    let root = root_tmp.path().to_path_buf();
    let good = |n: &str| {
        write_image(
            &root.join(format!("s/pano_skybox_color/{n}.png")),
            &pattern(8, 16, 5),
        );
        write_u16(
            &root.join(format!("s/pano_depth/{n}.png")),
            8,
            16,
            &[4000, 8000],
        );
    };
    let line = |n: &str| format!("s/pano_skybox_color/{n}.png s/pano_depth/{n}.png");
    good("ok");
    // 2: missing depth.
    write_image(
        &root.join("s/pano_skybox_color/nodepth.png"),
        &pattern(8, 16, 5),
    );
    // 3: corrupt RGB.
    good("corrupt");
    std::fs::write(
        root.join("s/pano_skybox_color/corrupt.png"),
        b"\x89PNG\r\n\x1a\ngarbage",
    )
    .unwrap();
    // 4: depth of another size.
    good("small");
    write_u16(&root.join("s/pano_depth/small.png"), 4, 8, &[4000]);
    // 5: all-invalid depth (zeros and beyond 10 m).
    good("invalid");
    write_u16(&root.join("s/pano_depth/invalid.png"), 8, 16, &[0, 60000]);
    // 6: RGB that is not 2:1 (depth the same size).
    write_image(
        &root.join("s/pano_skybox_color/square.png"),
        &pattern(8, 8, 5),
    );
    write_u16(&root.join("s/pano_depth/square.png"), 8, 8, &[4000]);
    let names = ["ok", "nodepth", "corrupt", "small", "invalid", "square"];
    let list = write_list(
        &root,
        "list.txt",
        &names.iter().map(|n| line(n)).collect::<Vec<_>>(),
    );
    let ds = open_list(DatasetKind::Matterport3d, &root, &list, Split::Test, 8);
    assert!(ds.load(0).is_ok());
    let err = |i: usize| ds.load(i).unwrap_err();
    let text = |e: &DataError| crate::describe(e);
    let e = err(1);
    assert!(e.is_missing_file(), "{e}");
    assert!(
        text(&e).contains("list.txt line 2") && text(&e).contains("nodepth.png"),
        "{e}"
    );
    let e = err(2);
    assert!(matches!(e.root(), DataError::Decode { .. }), "{e}");
    assert!(
        text(&e).contains("line 3") && text(&e).contains("corrupt.png"),
        "{e}"
    );
    let e = err(3);
    assert!(matches!(e.root(), DataError::Size { .. }), "{e}");
    assert!(
        text(&e).contains("line 4") && text(&e).contains("4×8") && text(&e).contains("8×16"),
        "{e}"
    );
    let e = err(4);
    assert!(matches!(e.root(), DataError::NoValidDepth { .. }), "{e}");
    assert!(
        text(&e).contains("line 5") && text(&e).contains("invalid.png"),
        "{e}"
    );
    let e = err(5);
    assert!(
        matches!(e.root(), DataError::Size { .. }) && text(&e).contains("line 6"),
        "{e}"
    );

    // A malformed line fails at open, naming the list and the line.
    let bad = write_list(
        &root,
        "malformed.txt",
        &[line("ok"), "only-one-path.png".into()],
    );
    let e = open(
        DatasetKind::Matterport3d,
        Some(&root),
        SplitSpec::list(Split::Test, &bad),
        8,
        16,
        &OpenOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, DataError::SplitLine { line: 2, .. }) && text(&e).contains("malformed.txt"),
        "{e}"
    );

    // Training stops at the first bad sample by default; skip_bad counts and goes on.
    let device = Device::flex();
    let config = LoaderConfig {
        workers: 2,
        ..LoaderConfig::eval(2)
    };
    let loader = Loader::new(
        open_list(DatasetKind::Matterport3d, &root, &list, Split::Test, 8),
        config,
        &device,
    );
    let results: Vec<_> = loader.epoch(0).collect();
    assert_eq!(results.len(), 1);
    let e = results[0].as_ref().unwrap_err();
    assert!(text(e).contains("line 2"), "{e}");
    let config = LoaderConfig {
        skip_bad: true,
        ..config
    };
    let loader = Loader::new(
        open_list(DatasetKind::Matterport3d, &root, &list, Split::Test, 8),
        config,
        &device,
    );
    let mut epoch = loader.epoch(0);
    let batches: Vec<Batch> = epoch.by_ref().map(|b| b.unwrap()).collect();
    assert_eq!(batches.len(), 1);
    assert_eq!(batches[0].indices, vec![0]);
    assert_eq!(epoch.skipped(), 5);
    assert!(text(&epoch.skipped_errors()[0]).contains("line 2"));
}

#[test]
fn open_rejects_bad_options() {
    let synth = |split: SplitSpec, h: usize, w: usize| {
        open(
            DatasetKind::Synthetic,
            None,
            split,
            h,
            w,
            &OpenOptions::default(),
        )
    };
    assert!(synth(SplitSpec::synthetic(Split::Train), 16, 30).is_err());
    assert!(synth(SplitSpec::synthetic(Split::Train), 15, 30).is_err());
    assert!(synth(SplitSpec::list(Split::Train, "x.txt"), 16, 32).is_err());
    let e = open(
        DatasetKind::Matterport3d,
        None,
        SplitSpec::list(Split::Test, "x.txt"),
        16,
        32,
        &OpenOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("data path"), "{e}");
    let e = open(
        DatasetKind::Matterport3d,
        Some(Path::new("/")),
        SplitSpec::synthetic(Split::Test),
        16,
        32,
        &OpenOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("split list"), "{e}");
    assert_eq!(
        "3d60".parse::<DatasetKind>().unwrap(),
        DatasetKind::ThreeD60
    );
    assert!("nyu".parse::<DatasetKind>().is_err());
    for k in DatasetKind::ALL {
        let json = format!("\"{}\"", k.name());
        assert_eq!(serde_json_like(&json), k.name());
        assert_eq!(k.to_string(), k.name());
    }
}

/// serde names equal the CLI names (checked through the `Deserialize` impl via a tiny
/// string deserializer, to avoid a JSON dependency in this crate).
fn serde_json_like(quoted: &str) -> &'static str {
    use serde::de::IntoDeserializer;
    let s = quoted.trim_matches('"').to_string();
    let de: serde::de::value::StringDeserializer<serde::de::value::Error> = s.into_deserializer();
    let k: DatasetKind = serde::Deserialize::deserialize(de).unwrap();
    k.name()
}

fn synthetic(split: Split, h: usize, train: usize) -> Dataset {
    let opts = OpenOptions {
        synthetic: SyntheticSplits {
            train,
            val: 3,
            test: 3,
        },
        synthetic_seed: 1,
        ..OpenOptions::default()
    };
    open(
        DatasetKind::Synthetic,
        None,
        SplitSpec::synthetic(split),
        h,
        2 * h,
        &opts,
    )
    .unwrap()
}

#[test]
fn synthetic_splits_are_disjoint_index_ranges() {
    let (train, val, test) = (
        synthetic(Split::Train, 8, 5),
        synthetic(Split::Val, 8, 5),
        synthetic(Split::Test, 8, 5),
    );
    assert_eq!((train.len(), val.len(), test.len()), (5, 3, 3));
    assert_eq!(val.load(0).unwrap(), open_index(5));
    assert_eq!(test.load(0).unwrap(), open_index(8));
    assert_ne!(train.load(0).unwrap(), val.load(0).unwrap());
}

fn open_index(i: u64) -> Sample {
    let (rgb, depth) = crate::synthetic::Scene::generate(1, i).render(8, 16);
    Sample { rgb, depth }
}

fn to_vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// HWC image → CHW values.
fn chw(img: &Image) -> Vec<f32> {
    let n = img.height * img.width;
    let mut out = vec![0.0; n * img.channels];
    for p in 0..n {
        for k in 0..img.channels {
            out[k * n + p] = img.data[p * img.channels + k];
        }
    }
    out
}

#[test]
fn yaw_roll_moves_rgb_and_depth_together_and_flip_mirrors_both() {
    let ds = synthetic(Split::Train, 8, 4);
    let s = ds.load(2).unwrap();
    for draw in [
        AugmentDraw {
            roll: 5,
            ..AugmentDraw::IDENTITY
        },
        AugmentDraw {
            flip: true,
            ..AugmentDraw::IDENTITY
        },
        AugmentDraw {
            roll: 3,
            flip: true,
            jitter: None,
        },
    ] {
        let p = prepare_sample(&ds, 2, &draw, None).unwrap();
        let expect = |img: &Image| {
            let r = roll(img, draw.roll);
            if draw.flip { flip(&r) } else { r }
        };
        assert_eq!(p.rgb, chw(&expect(&s.rgb)), "{draw:?}");
        assert_eq!(p.depth, expect(&s.depth).data, "{draw:?}");
        assert_eq!(p.mask, mask_of(&expect(&s.depth)), "{draw:?}");
    }
    // Through the loader with random rolls: the RGB shift found is the depth's shift too.
    let config = LoaderConfig {
        augment: Augment {
            yaw: true,
            ..Augment::NONE
        },
        workers: 0,
        ..LoaderConfig::eval(1)
    };
    let loader = Loader::new(synthetic(Split::Train, 8, 4), config, &Device::flex());
    let mut rolled = 0;
    for b in loader.epoch(3) {
        let b = b.unwrap();
        let s = loader.dataset().load(b.indices[0]).unwrap();
        let (rgb, depth) = (b.host.rgb.clone(), b.host.depth.clone());
        let k = (0..16)
            .find(|&k| chw(&roll(&s.rgb, k)) == rgb)
            .expect("the RGB is a roll");
        assert_eq!(depth, roll(&s.depth, k).data);
        rolled += (k != 0) as usize;
    }
    assert!(rolled > 0, "no sample was rolled");
}

#[test]
fn jitter_changes_the_input_only() {
    let ds = synthetic(Split::Train, 8, 4);
    let plain = prepare_sample(&ds, 1, &AugmentDraw::IDENTITY, None).unwrap();
    let jitter = Jitter {
        brightness: 1.2,
        contrast: 0.8,
        saturation: 1.2,
        hue: 0.1,
        order: [
            JitterOp::Hue,
            JitterOp::Saturation,
            JitterOp::Contrast,
            JitterOp::Brightness,
        ],
    };
    let draw = AugmentDraw {
        jitter: Some(jitter),
        ..AugmentDraw::IDENTITY
    };
    let map = SampleMap::e2c(8, 16, 4, Interp::Bilinear);
    let jittered = prepare_sample(&ds, 1, &draw, Some(&map)).unwrap();
    assert_eq!(jittered.depth, plain.depth);
    assert_eq!(jittered.mask, plain.mask);
    assert_eq!(jittered.rgb, plain.rgb);
    assert_ne!(jittered.equi, plain.equi);
    // Normalisation: equi = (rgb − mean) / std for the un-jittered sample.
    let n = 8 * 16;
    for k in 0..3 {
        let v = (plain.rgb[k * n + 7] - IMAGENET_MEAN[k]) / IMAGENET_STD[k];
        assert!((plain.equi[k * n + 7] - v).abs() < 1e-5);
    }
    assert_eq!(jittered.cube.as_ref().unwrap().len(), 3 * 4 * 24);
}

/// A batch read back: indices, then the rgb, equi, cube, depth and mask values.
type Values = (Vec<usize>, [Vec<f32>; 5]);

/// The batches of `epoch`; the device's targets, where the loader uploads them, are the host's.
fn batches(loader: &Loader, epoch: usize) -> Vec<Values> {
    loader
        .epoch(epoch)
        .map(|b| {
            let b = b.unwrap();
            assert_eq!(b.targets.is_some(), loader.config().upload_targets);
            if let Some(t) = b.targets {
                let [depth, mask] = [t.depth, t.mask].map(to_vec);
                assert_eq!((&depth, &mask), (&b.host.depth, &b.host.mask));
            }
            let [equi, cube] = [b.equi, b.cube].map(to_vec);
            let host = b.host;
            (b.indices, [host.rgb, equi, cube, host.depth, host.mask])
        })
        .collect()
}

/// Same seed → same batches, whatever the worker count; another seed or epoch → others.
#[test]
fn batches_depend_on_seed_and_epoch_not_on_workers() {
    let device = Device::flex();
    let make = |workers: usize, seed: u64| {
        let config = LoaderConfig {
            workers,
            prefetch: 1,
            ..LoaderConfig::train(2, seed)
        };
        Loader::new(synthetic(Split::Train, 8, 7), config, &device)
    };
    let reference = batches(&make(0, 9), 1);
    assert_eq!(reference.len(), 3); // 7 samples, batch 2, drop_last
    assert_eq!(make(0, 9).len(), 3);
    for workers in [1, 3] {
        assert_eq!(
            batches(&make(workers, 9), 1),
            reference,
            "{workers} workers"
        );
    }
    assert_ne!(batches(&make(2, 10), 1), reference);
    assert_ne!(batches(&make(2, 9), 2), reference);
    let order: Vec<usize> = reference.iter().flat_map(|b| b.0.clone()).collect();
    assert_ne!(order, (0..6).collect::<Vec<_>>(), "shuffled");
    // Without drop_last the partial batch comes too; without shuffle the order is natural.
    let config = LoaderConfig {
        workers: 2,
        ..LoaderConfig::eval(2)
    };
    let eval = Loader::new(synthetic(Split::Train, 8, 7), config, &device);
    assert_eq!(eval.len(), 4);
    let idx: Vec<Vec<usize>> = batches(&eval, 0).into_iter().map(|b| b.0).collect();
    assert_eq!(idx, vec![vec![0, 1], vec![2, 3], vec![4, 5], vec![6]]);
}

/// The cube strip is the E2C of the network input, on the device or on the workers alike, with
/// the shapes of the interface.
#[test]
fn cube_strip_matches_cpu_e2c_and_shapes() {
    let device = Device::flex();
    let make = |cube_strip| {
        let config = LoaderConfig {
            cube_strip,
            workers: 1,
            ..LoaderConfig::train(3, 4)
        };
        Loader::new(synthetic(Split::Train, 16, 3), config, &device)
    };
    let b = make(CubeStrip::Device).epoch(0).next().unwrap().unwrap();
    assert_eq!(
        (b.host.size, b.host.len(), b.host.rgb.len()),
        ([16, 32], 3, 3 * 3 * 16 * 32)
    );
    assert_eq!(b.equi.dims(), [3, 3, 16, 32]);
    assert_eq!(b.cube.dims(), [3, 3, 8, 48]);
    let targets = b
        .targets
        .as_ref()
        .expect("a training loader uploads the targets");
    assert_eq!(targets.depth.dims(), [3, 1, 16, 32]);
    assert_eq!(targets.mask.dims(), [3, 1, 16, 32]);
    let w = make(CubeStrip::Workers).epoch(0).next().unwrap().unwrap();
    assert_eq!(to_vec(w.equi.clone()), to_vec(b.equi.clone()));
    let wc = to_vec(w.cube.clone());
    b.cube
        .into_data()
        .assert_approx_eq::<f32>(&w.cube.into_data(), burn::tensor::Tolerance::absolute(1e-5));
    // And it is the E2C of the (normalised) input image: check one sample against the map.
    let map = SampleMap::e2c(16, 32, 8, Interp::Bilinear);
    let equi = to_vec(w.equi);
    let n = 16 * 32;
    let first = Image::new(
        16,
        32,
        3,
        (0..n * 3).map(|i| equi[(i % 3) * n + i / 3]).collect(),
    );
    let strip = chw(&map.apply(&first));
    assert!(
        strip
            .iter()
            .zip(&wc[..strip.len()])
            .all(|(a, b)| (a - b).abs() < 1e-5)
    );
}
