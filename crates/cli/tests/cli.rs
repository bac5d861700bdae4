//! The `pano` binary as a user runs it: `predict` end to end on a small checkpoint (PLY, pole
//! mask, sizes), `render`, and the refusals of bad option values.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use burn::prelude::Device;
use pano_data::io::write_rgb;
use pano_data::synthetic::Scene;
use pano_model::weights::save_checkpoint;
use pano_model::{Backbone, NetConfig};
use pano_train::ply::read_ply;

fn pano(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pano"))
        .args(args)
        .output()
        .expect("the pano binary runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pano-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A randomly initialised Equi R18 at 64×128 and a 256×128 room panorama.
fn checkpoint_and_room(dir: &Path) -> (PathBuf, PathBuf) {
    let config = NetConfig::equi(Backbone::ResNet18).with_size(64);
    let device = Device::flex();
    device.seed(3);
    let net = config.init(&device).unwrap();
    let ckpt = dir.join("equi.bpk");
    save_checkpoint(&net, &config, &ckpt).unwrap();
    let (rgb, _) = Scene::empty_room([4.0, 2.8, 5.0], [1.5, 1.4, 2.0]).render(128, 256);
    let room = dir.join("room.png");
    write_rgb(&room, &rgb).unwrap();
    (ckpt, room)
}

#[test]
fn predict_writes_every_format_and_a_masked_point_cloud_at_the_input_size() {
    let dir = temp_dir("predict");
    let (ckpt, room) = checkpoint_and_room(&dir);
    let out = dir.join("out");
    let run = pano(&[
        "predict",
        "--checkpoint",
        s(&ckpt),
        s(&room),
        "-o",
        s(&out),
        "--ply",
        "--size",
        "input",
        "--mask-poles",
        "45",
        "--max-depth",
        "6",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("images/s at 64×128"),
        "{}",
        stderr(&run)
    );
    for name in [
        "room_depth.npy",
        "room_depth_mm.png",
        "room_depth_0-6m.png",
        "room.ply",
    ] {
        assert!(out.join(name).exists(), "{name} missing");
    }
    // 128 rows at the input size; |lat| < 45° keeps rows 32..96: 64 rows of 256 points (the
    // network's depth, 10·sigmoid, is positive everywhere).
    let cloud = read_ply(&out.join("room.ply")).unwrap();
    assert_eq!(cloud.len(), 64 * 256);
    for p in &cloud.points {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        // A point at latitude ≤ 45° has |Y| ≤ r·sin 45°.
        assert!(p[1].abs() <= r * 0.7072 && r > 0.0 && r < 10.0, "{p:?}");
    }
    // The picture of it.
    let picture = dir.join("view.png");
    let run = pano(&[
        "render",
        s(&out.join("room.ply")),
        s(&picture),
        "--width",
        "80",
        "--height",
        "60",
        "--pitch",
        "-20",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let img = image::open(&picture).unwrap();
    assert_eq!((img.width(), img.height()), (80, 60));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn only_the_formats_asked_for_are_written() {
    let dir = temp_dir("formats");
    let (ckpt, room) = checkpoint_and_room(&dir);
    let out = dir.join("out");
    let run = pano(&[
        "predict",
        "--checkpoint",
        s(&ckpt),
        s(&room),
        "-o",
        s(&out),
        "--format",
        "ply,npy",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["room.ply", "room_depth.npy"]);
    // The network's size: 64×128 points.
    assert_eq!(read_ply(&out.join("room.ply")).unwrap().len(), 64 * 128);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Run `pano` with `args` and check it fails with every one of `expect` in its message.
fn refused(args: &[&str], expect: &[&str]) {
    let run = pano(args);
    let err = stderr(&run);
    assert!(!run.status.success(), "{args:?} was accepted");
    for e in expect {
        assert!(err.contains(e), "{args:?}: `{e}` not in: {err}");
    }
}

#[test]
fn bad_option_values_are_refused_with_what_was_expected() {
    let base = ["predict", "--checkpoint", "none.bpk", "a.png", "-o", "out"];
    let with = |extra: &[&'static str]| [&base[..], extra].concat();
    for v in ["0", "-1", "nan", "inf", "ten"] {
        refused(
            &with(&["--max-depth", v]),
            &["--max-depth", "not a positive number of metres"],
        );
    }
    for v in ["0", "90", "-5", "x"] {
        refused(
            &with(&["--mask-poles", v]),
            &["--mask-poles", "strictly between 0 and 90"],
        );
    }
    refused(
        &with(&["--format", "npy,obj"]),
        &["--format", "obj", "npy, png16, colour, ply"],
    );
    refused(&with(&["--size", "huge"]), &["--size", "network, input"]);
    refused(&base, &["none.bpk does not exist"]);
    let render = ["render", "a.ply", "b.png"];
    let with = |extra: &[&'static str]| [&render[..], extra].concat();
    refused(
        &with(&["--pitch", "90"]),
        &["--pitch", "between -90 and 90"],
    );
    refused(&with(&["--fov", "0"]), &["--fov", "between 0 and 180"]);
    refused(&with(&["--width", "0"]), &["--width", "from 1 to 8192"]);
    refused(&with(&["--yaw", "400"]), &["--yaw", "between -360 and 360"]);
    refused(&render, &["a.ply"]);
}

/// The float32 values of a C-order `.npy` file.
fn npy_values(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "{}", path.display());
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(header.contains("'descr': '<f4'"), "{header}");
    bytes[10 + len..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

#[test]
fn predict_with_the_reference_checkpoint_gives_the_reference_depth() {
    // The pipeline (E2C on the loader thread, then the network) against the depth the
    // unmodified reference computes (`../shared/fixtures/README.md`).
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures");
    let case = fixtures.join("unifuse_mv2_cat_256");
    if !case.join("model.pth").is_file() {
        eprintln!(
            "skipped: {} is not there (the shared fixtures are outside the repository)",
            case.display()
        );
        return;
    }
    let dir = temp_dir("reference");
    let run = pano(&[
        "predict",
        "--checkpoint",
        s(&case.join("model.pth")),
        s(&fixtures.join("input_256.png")),
        "-o",
        s(&dir),
        "--format",
        "npy",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let ours = npy_values(&dir.join("input_256_depth.npy"));
    let reference = npy_values(&case.join("pred.npy"));
    assert_eq!(ours.len(), 256 * 512);
    let worst = ours
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "max difference {worst} m");
    std::fs::remove_dir_all(&dir).unwrap();
}
