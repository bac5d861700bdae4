//! The `pano` binary as a user runs it: `predict` end to end on a small checkpoint (PLY, pole
//! mask, sizes), `render`, the refusals of bad option values and inputs, and a training run
//! killed twice (`kill -9`) and resumed, against the uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use burn::prelude::Device;
use pano_data::io::write_rgb;
use pano_data::ply::read_ply;
use pano_data::synthetic::Scene;
use pano_model::weights::save_net;
use pano_model::{Backbone, NetConfig};
use pano_testkit::{TempDir, temp_dir};

mod common;
use common::{pano, pano_command, s, stderr};

/// A randomly initialised Equi R18 at 64×128 and a 256×128 room panorama.
fn checkpoint_and_room(dir: &Path) -> (PathBuf, PathBuf) {
    let config = NetConfig::equi(Backbone::ResNet18).with_size(64);
    let device = Device::flex();
    device.seed(3);
    let net = config.init(&device).unwrap();
    let ckpt = dir.join("equi.bpk");
    save_net(&net, &config, None, &ckpt).unwrap();
    let (rgb, _) = Scene::empty_room([4.0, 2.8, 5.0], [1.5, 1.4, 2.0]).render(128, 256);
    let room = dir.join("room.png");
    write_rgb(&room, &rgb).unwrap();
    (ckpt, room)
}

#[test]
fn predict_writes_every_format_and_a_masked_point_cloud_at_the_input_size() {
    let tmp = temp_dir("predict");
    let dir = tmp.path().to_path_buf();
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
        "room_depth_colour.png",
        "room.ply",
    ] {
        assert!(out.join(name).exists(), "{name} missing");
    }
    // The colour picture: the 128×256 depth shown twice as large, with the colour bar under it.
    let colour = image::open(out.join("room_depth_colour.png")).unwrap();
    assert_eq!(colour.width(), 512);
    assert!(
        colour.height() > 256 + 40,
        "no colour bar: {}",
        colour.height()
    );
    // 128 rows at the input size; |lat| < 45° keeps rows 32..96: 64 rows of 256 points (the
    // network's depth, 10·sigmoid, is positive everywhere).
    let cloud = read_ply(&out.join("room.ply")).unwrap();
    assert_eq!(cloud.len(), 64 * 256);
    for p in &cloud.points {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        // A point at latitude ≤ 45° has |Y| ≤ r·sin 45°.
        assert!(p[1].abs() <= r * 0.7072 && r > 0.0 && r < 10.0, "{p:?}");
    }
    // The picture of it, in a folder that render creates.
    let picture = dir.join("pictures/view.png");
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
}

/// The README's heading that predict's warning about synthetic-room models points to.
const CHECKPOINTS_SECTION: &str = "Depth from your own panoramas";

#[test]
fn predict_with_a_synthetic_room_model_warns_once_and_names_the_checkpoints_section() {
    let tmp = temp_dir("domain");
    let dir = tmp.path().to_path_buf();
    let (plain, room) = checkpoint_and_room(&dir);
    let config = NetConfig::equi(Backbone::ResNet18).with_size(64);
    let net = config.init(&Device::flex()).unwrap();
    let synthetic = dir.join("synthetic.bpk");
    save_net(&net, &config, Some("synthetic"), &synthetic).unwrap();
    let real = dir.join("real.bpk");
    save_net(&net, &config, Some("matterport3d"), &real).unwrap();
    let predict = |ckpt: &Path| {
        let copy = dir.join("copy.png");
        std::fs::copy(&room, &copy).unwrap();
        let run = pano(&[
            "predict",
            "--checkpoint",
            s(ckpt),
            s(&room),
            s(&copy),
            "-o",
            s(&dir.join("out")),
        ]);
        assert!(run.status.success(), "{}", stderr(&run));
        stderr(&run)
    };
    let err = predict(&synthetic);
    assert_eq!(err.matches("out of its domain").count(), 1, "{err}");
    assert!(err.contains("trained on synthetic"), "{err}");
    assert!(err.contains(CHECKPOINTS_SECTION), "{err}");
    let err = predict(&real);
    assert!(
        err.contains("trained on matterport3d") && !err.contains("out of its domain"),
        "{err}"
    );
    // A checkpoint that does not record its data (older ones) loads and says nothing about it.
    let err = predict(&plain);
    assert!(
        !err.contains("trained on") && !err.contains("out of its domain"),
        "{err}"
    );
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    assert!(
        readme.contains(&format!("\n## {CHECKPOINTS_SECTION}\n")),
        "the README has no section `{CHECKPOINTS_SECTION}`"
    );
}

#[test]
fn only_the_formats_asked_for_are_written() {
    let tmp = temp_dir("formats");
    let dir = tmp.path().to_path_buf();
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
}

#[test]
fn inputs_with_one_stem_are_refused_before_anything_is_written() {
    let tmp = temp_dir("stems");
    let dir = tmp.path().to_path_buf();
    let (ckpt, room) = checkpoint_and_room(&dir);
    for sub in ["a", "b"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        std::fs::copy(&room, dir.join(sub).join("room.png")).unwrap();
    }
    let out = dir.join("out");
    let (a, b) = (dir.join("a/room.png"), dir.join("b/room.png"));
    refused(
        &[
            "predict",
            "--checkpoint",
            s(&ckpt),
            s(&a),
            s(&b),
            "-o",
            s(&out),
        ],
        &["room.png would both"],
    );
    assert!(!out.exists(), "a refused predict made its output folder");
}

#[test]
fn data_preview_writes_its_pictures() {
    let tmp = temp_dir("preview");
    let dir = tmp.path().to_path_buf();
    let out = dir.join("preview");
    let run = pano(&[
        "data",
        "preview",
        "-n",
        "2",
        "--height",
        "32",
        "-o",
        s(&out),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let pngs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert!(pngs >= 2, "{pngs} pictures in {}", out.display());
    refused(
        &["data", "preview", "--height", "100000", "-o", s(&out)],
        &["--height", "100000"],
    );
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
            &[
                "--max-depth",
                "neither `auto` nor a positive number of metres",
            ],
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
    if !pano_tests::shared_exists(&case.join("model.pth")) {
        return;
    }
    let tmp = temp_dir("reference");
    let dir = tmp.path().to_path_buf();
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
}

/// A 2:1 RGB float EXR of `h` rows, with `nan` at its first pixel if given.
fn exr_panorama(path: &Path, h: usize, first: Option<f32>) {
    let mut img = pano_geometry::Image::new(h, 2 * h, 3, vec![0.25; 6 * h * h]);
    if let Some(v) = first {
        img.data[0] = v;
    }
    write_rgb(path, &img).unwrap();
}

/// Patch an EXR file to declare `w × h` pixels (the data stays small).
fn declare_exr_size(path: &Path, w: i32, h: i32) {
    let mut bytes = std::fs::read(path).unwrap();
    pano_tests::declare_exr_size(&mut bytes, w, h);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn predict_reports_every_bad_input_writes_the_good_ones_and_fails_with_a_count() {
    let tmp = temp_dir("bad-inputs");
    let dir = tmp.path().to_path_buf();
    let (ckpt, room) = checkpoint_and_room(&dir);
    let inputs = dir.join("in");
    std::fs::create_dir_all(&inputs).unwrap();
    let png = std::fs::read(&room).unwrap();
    let file = |name: &str| inputs.join(name);
    std::fs::copy(&room, file("good.png")).unwrap();
    std::fs::write(file("empty.png"), b"").unwrap();
    std::fs::write(file("truncated.png"), &png[..png.len() / 2]).unwrap();
    let rgb = pano_data::io::read_rgb(&room).unwrap();
    write_rgb(&file("whole.jpg"), &rgb).unwrap();
    let jpg = std::fs::read(file("whole.jpg")).unwrap();
    std::fs::remove_file(file("whole.jpg")).unwrap();
    std::fs::write(file("cut.jpg"), &jpg[..jpg.len() / 2]).unwrap();
    let grey = |h, w| pano_geometry::Image::new(h, w, 3, vec![0.5; h * w * 3]);
    write_rgb(&file("one_pixel.png"), &grey(1, 1)).unwrap();
    write_rgb(&file("square.png"), &grey(64, 64)).unwrap();
    exr_panorama(&file("nan.exr"), 16, Some(f32::NAN));
    exr_panorama(&file("huge.exr"), 16, None);
    declare_exr_size(&file("huge.exr"), 1 << 20, 1 << 19);
    std::fs::write(file("not_an_image.png"), b"GIF89a nothing").unwrap();
    // The table: each bad input and what its error says.
    let table: [(&str, &[&str]); 8] = [
        ("empty.png", &["empty.png"]),
        ("truncated.png", &["truncated.png", "decode"]),
        ("cut.jpg", &["cut.jpg", "truncated JPEG"]),
        ("one_pixel.png", &["one_pixel.png is 1×1", "2:1"]),
        ("square.png", &["square.png is 64×64", "twice as wide"]),
        ("nan.exr", &["nan.exr", "NaN", "row 0, column 0"]),
        ("huge.exr", &["huge.exr", "declares 1048576×524288"]),
        ("not_an_image.png", &["not_an_image.png"]),
    ];
    let out = dir.join("out");
    let run = pano(&[
        "predict",
        "--checkpoint",
        s(&ckpt),
        s(&inputs),
        "-o",
        s(&out),
    ]);
    let err = stderr(&run);
    assert!(!run.status.success(), "{err}");
    assert!(err.contains("8 of 9 inputs could not be read"), "{err}");
    for (name, expect) in table {
        let line = err
            .lines()
            .find(|l| l.starts_with("error: ") && l.contains(name))
            .unwrap_or_else(|| panic!("{name} not reported: {err}"));
        for e in expect {
            assert!(line.contains(e), "{name}: `{e}` not in {line}");
        }
        let stem = name.split('.').next().unwrap();
        assert!(
            !out.join(format!("{stem}_depth.npy")).exists(),
            "{name} written"
        );
    }
    assert!(out.join("good_depth.npy").exists());
    // Predicting into the input folder twice: its own outputs are not taken as panoramas.
    std::fs::remove_dir_all(&inputs).unwrap();
    std::fs::create_dir_all(&inputs).unwrap();
    std::fs::copy(&room, file("room.png")).unwrap();
    for _ in 0..2 {
        let run = pano(&[
            "predict",
            "--checkpoint",
            s(&ckpt),
            s(&inputs),
            "-o",
            s(&inputs),
        ]);
        assert!(run.status.success(), "{}", stderr(&run));
    }
    let mut names: Vec<String> = std::fs::read_dir(&inputs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "room.png",
            "room_depth.npy",
            "room_depth_colour.png",
            "room_depth_mm.png"
        ]
    );
}

/// A 1-epoch MobileNetV2 run on 4 synthetic rooms at 64×128 (a few seconds).
const TINY_RUN: &str = r#"{
  "model": {"net": "UniFuse", "backbone": "mobilenetv2", "fusion": "cat", "se": false,
            "height": 64, "width": 128},
  "data": {"dataset": "synthetic", "workers": 1, "synthetic": [4, 2, 2]},
  "optim": {"lr": 0.001},
  "epochs": 1, "batch_size": 2, "pictures": 1
}"#;

#[test]
fn train_resume_and_eval_through_the_binary() {
    let tmp = temp_dir("train");
    let dir = tmp.path().to_path_buf();
    let config = dir.join("tiny.json");
    std::fs::write(&config, TINY_RUN).unwrap();
    let run_dir = dir.join("run");
    let train = |extra: &[&str]| {
        let args = [
            &["train", "--config", s(&config), "--run-dir", s(&run_dir)][..],
            extra,
        ]
        .concat();
        pano(&args)
    };
    // A misspelt model key: refused before any file is written.
    let misspelt = dir.join("misspelt.json");
    std::fs::write(
        &misspelt,
        TINY_RUN.replace("\"se\": false", "\"se_in_fusion\": false"),
    )
    .unwrap();
    refused(
        &["train", "--config", s(&misspelt), "--run-dir", s(&run_dir)],
        &["misspelt.json", "model.se_in_fusion", "unknown key"],
    );
    assert!(!run_dir.exists(), "a refused config made the run folder");

    let first = train(&[]);
    assert!(first.status.success(), "{}", stderr(&first));
    let epochs = || std::fs::read_to_string(run_dir.join("epochs.csv")).unwrap();
    let steps = std::fs::read(run_dir.join("steps.csv")).unwrap();
    refused(
        &["train", "--config", s(&config), "--run-dir", s(&run_dir)],
        &["already holds a run", "--resume"],
    );
    let run = train(&["--resume", "--lr", "0.5", "--seed", "3"]);
    let err = stderr(&run);
    assert!(!run.status.success());
    assert!(
        err.contains("optim.lr, seed") && err.contains("cannot change when resuming"),
        "{err}"
    );
    assert_eq!(std::fs::read(run_dir.join("steps.csv")).unwrap(), steps);
    let run = train(&["--resume"]);
    assert!(
        !run.status.success() && stderr(&run).contains("--epochs"),
        "{}",
        stderr(&run)
    );
    let run = train(&["--resume", "--epochs", "2"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let rows: Vec<String> = epochs()
        .lines()
        .skip(1)
        .map(|l| l[..2].to_string())
        .collect();
    assert_eq!(rows, ["0,", "1,", "2,"]);

    // eval of the run's best model uses the run's config: its 2-image test split.
    let run = pano(&["eval", "--checkpoint", s(&run_dir.join("best/model.bpk"))]);
    assert!(run.status.success(), "{}", stderr(&run));
    let table = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(table.contains("synthetic test (2 images"), "{table}");
    assert!(run_dir.join("best/eval-test/metrics.json").exists());

    // Any checkpoint of the run evaluates, with the run's config: its folder, its model.bpk,
    // `latest`; the metrics go beside the checkpoints (which pruning deletes), not inside.
    let ckpts = run_dir.join("checkpoints");
    for (given, out) in [
        (ckpts.join("epoch-0001"), "eval-test-epoch-0001"),
        (ckpts.join("epoch-0002/model.bpk"), "eval-test-epoch-0002"),
        (ckpts.join("latest"), "eval-test-epoch-0002"),
    ] {
        let run = pano(&["eval", "--checkpoint", s(&given)]);
        assert!(
            run.status.success(),
            "{}: {}",
            given.display(),
            stderr(&run)
        );
        assert!(run_dir.join(out).join("metrics.json").exists(), "{out}");
    }

    // Damage is found on load, naming the file and what to use instead.
    let flip = |path: &Path| {
        let mut bytes = std::fs::read(path).unwrap();
        let middle = bytes.len() / 2;
        bytes[middle] ^= 0x10;
        std::fs::write(path, bytes).unwrap();
    };
    flip(&ckpts.join("epoch-0002/optim.bpk"));
    let run = train(&["--resume", "--epochs", "3"]);
    let err = stderr(&run);
    assert!(!run.status.success(), "{err}");
    assert!(
        err.contains("epoch-0002/optim.bpk: damaged")
            && err.contains("the previous checkpoint is")
            && err.contains("epoch-0001"),
        "{err}"
    );
    flip(&ckpts.join("epoch-0002/model.bpk"));
    let run = pano(&["eval", "--checkpoint", s(&ckpts.join("epoch-0002"))]);
    assert!(
        !run.status.success() && stderr(&run).contains("epoch-0002/model.bpk: damaged"),
        "{}",
        stderr(&run)
    );
    flip(&run_dir.join("best/model.bpk"));
    for command in ["eval", "info"] {
        let run = pano(&[command, "--checkpoint", s(&run_dir.join("best/model.bpk"))]);
        assert!(
            !run.status.success() && stderr(&run).contains("best/model.bpk: damaged"),
            "{command}: {}",
            stderr(&run)
        );
    }
}

#[test]
fn synthesize_and_check_a_copy_with_bad_lines_and_files() {
    let tmp = temp_dir("synth");
    let dir = tmp.path().to_path_buf();
    let root = dir.join("data");
    let list = dir.join("list.txt");
    let mut lines: Vec<String> = (0..4)
        .map(|i| format!("s/{i}_rgb.png s/{i}_depth.png"))
        .collect();
    std::fs::write(&list, lines.join("\n") + "\n").unwrap();
    let synth = |extra: &[&str]| {
        let args = [
            &[
                "data",
                "synthesize",
                "--dataset",
                "matterport3d",
                "--list",
                s(&list),
                "--data-path",
                s(&root),
                "--height",
                "16",
            ][..],
            extra,
        ]
        .concat();
        pano(&args)
    };
    let run = synth(&[]);
    assert!(run.status.success(), "{}", stderr(&run));
    let before = std::fs::read(root.join("s/0_rgb.png")).unwrap();
    let run = synth(&["--seed", "5"]);
    assert!(!run.status.success());
    assert!(
        stderr(&run).contains("8 of the files to write do") && stderr(&run).contains("--force")
    );
    assert_eq!(
        std::fs::read(root.join("s/0_rgb.png")).unwrap(),
        before,
        "overwritten"
    );
    // The temporary file of a copy killed while writing (no process has an id this large) is
    // removed by the next one, which says so.
    let stale = root.join("s/.0_rgb.4000000000.tmp.png");
    std::fs::write(&stale, b"half").unwrap();
    let run = synth(&["--seed", "5", "--force"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(!stale.exists() && stderr(&run).contains("removed 1 temporary file"));
    assert_ne!(std::fs::read(root.join("s/0_rgb.png")).unwrap(), before);

    // Paths leaving the data folder are refused, by synthesize before writing and by check.
    let outside = dir.join("outside.png");
    for bad in [
        format!("{} s/0_depth.png", outside.display()),
        "../outside.png s/0_depth.png".into(),
    ] {
        std::fs::write(&list, format!("{bad}\n")).unwrap();
        let run = synth(&["--force"]);
        assert!(
            !run.status.success() && stderr(&run).contains("leaves the data folder"),
            "{}",
            stderr(&run)
        );
        assert!(!outside.exists());
    }
    // Bad files, each reported on its line by `data check`.
    let depth = |i: usize| root.join(format!("s/{i}_depth.png"));
    pano_data::io::write_rgb(&depth(1), &pano_geometry::Image::zeros(16, 32, 1)).unwrap(); // 8-bit
    std::fs::write(depth(2), b"").unwrap();
    std::fs::remove_file(root.join("s/3_rgb.png")).unwrap();
    lines.push("only_one_field.png".into());
    std::fs::write(&list, lines.join("\n") + "\n").unwrap();
    let run = pano(&[
        "data",
        "check",
        "--dataset",
        "matterport3d",
        "--data-path",
        s(&root),
        "--list",
        s(&list),
    ]);
    let report = String::from_utf8_lossy(&run.stdout).into_owned() + &stderr(&run);
    assert!(!run.status.success(), "{report}");
    for expect in [
        "1_depth.png",
        "2_depth.png",
        "3_rgb.png",
        "line 5",
        "4 of 5 samples",
    ] {
        assert!(report.contains(expect), "`{expect}` not in {report}");
    }
    // The same list by split name, from the data folder (the default of --splits); a split
    // whose list is not there is named, with where lists come from.
    std::fs::copy(&list, root.join("matterport3d_val.txt")).unwrap();
    let by_name = |split: &str| {
        pano(&[
            "data",
            "check",
            "--dataset",
            "matterport3d",
            "--data-path",
            s(&root),
            "--split",
            split,
        ])
    };
    let run = by_name("val");
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stdout).contains("3_rgb.png"));
    assert!(
        stderr(&run).contains("4 of 5 samples of"),
        "{}",
        stderr(&run)
    );
    let err = stderr(&by_name("test"));
    for expect in ["matterport3d_test.txt not found", "--splits DIR"] {
        assert!(err.contains(expect), "`{expect}` not in {err}");
    }
}

#[test]
fn cubemap_round_trip_and_size_limits() {
    let tmp = temp_dir("cube");
    let dir = tmp.path().to_path_buf();
    let (_, room) = checkpoint_and_room(&dir);
    let strip = dir.join("strip.png");
    let back = dir.join("back.png");
    let run = pano(&["e2c", s(&room), s(&strip), "--face-size", "32"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert_eq!(image::open(&strip).unwrap().width(), 6 * 32);
    let run = pano(&["c2e", s(&strip), s(&back), "--height", "64"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert_eq!(image::open(&back).unwrap().height(), 64);
    refused(
        &["e2c", s(&room), s(&strip), "--face-size", "100000"],
        &["--face-size", "from 1 to 4096"],
    );
    refused(
        &["c2e", s(&strip), s(&back), "--height", "1000000"],
        &["--height", "from 2 to 8192"],
    );
    refused(
        &["c2e", s(&room), s(&back)],
        &["room.png is 256×128", "cube strip"],
    );
}

/// Three epochs of four steps (8 rooms, batch 2) of a MobileNetV2 UniFuse at 64×128, a
/// checkpoint after each epoch: about 10 s a run on 2 cores.
const DRILL_RUN: &str = r#"{
  "model": {"net": "UniFuse", "backbone": "mobilenetv2", "fusion": "cat", "se": false,
            "height": 64, "width": 128},
  "data": {"dataset": "synthetic", "workers": 1, "synthetic": [8, 2, 2]},
  "optim": {"lr": 0.001},
  "epochs": 3, "batch_size": 2, "pictures": 0, "keep_checkpoints": 2
}"#;

/// Wait (polling every millisecond) until `done` holds or `child` exits; whether `done` held.
fn wait_for(child: &mut Child, mut done: impl FnMut() -> bool) -> bool {
    loop {
        if done() {
            return true;
        }
        if child.try_wait().unwrap().is_some() {
            return done();
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// Every float tensor (weights and BatchNorm statistics) of a saved network, in module order.
fn weights_of(path: &Path) -> Vec<Vec<f32>> {
    struct Collect(Vec<Vec<f32>>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<burn::Tensor<D>>) {
            self.0
                .push(param.val().into_data().try_to_vec::<f32>().unwrap());
        }
    }
    let (_, net) = pano_model::weights::load_net(path, &Device::flex()).unwrap();
    let mut collect = Collect(Vec::new());
    burn::module::Module::visit(&net, &mut collect);
    collect.0
}

/// The drill's runs in a fresh folder: [`DRILL_RUN`] written as their config, and the
/// uninterrupted run `full` trained to the end, which every interrupted run must reproduce.
struct Drill {
    _tmp: TempDir,
    dir: PathBuf,
    config: PathBuf,
    full: PathBuf,
}

impl Drill {
    fn new(name: &str) -> Drill {
        let tmp = temp_dir(name);
        let dir = tmp.path().to_path_buf();
        let config = dir.join("drill.json");
        std::fs::write(&config, DRILL_RUN).unwrap();
        let drill = Drill {
            full: dir.join("full"),
            _tmp: tmp,
            dir,
            config,
        };
        let run = drill.train(&drill.full, false);
        assert!(run.status.success(), "{}", stderr(&run));
        drill
    }

    /// `pano train` of the drill's config into `run`, with `--resume` or without.
    fn command(&self, run: &Path, resume: bool) -> Command {
        let mut command = pano_command();
        command.args(["train", "--config", s(&self.config), "--run-dir", s(run)]);
        if resume {
            command.arg("--resume");
        }
        command
    }

    /// Train into `run` until the process ends.
    fn train(&self, run: &Path, resume: bool) -> Output {
        self.command(run, resume)
            .output()
            .expect("the pano binary runs")
    }

    /// Start training into `run` in the background, its stdout dropped, its stderr to `err`.
    fn spawn(&self, run: &Path, resume: bool, err: Stdio) -> Child {
        self.command(run, resume)
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap()
    }

    /// `run` logged what the uninterrupted run logged.
    fn assert_logs_match(&self, run: &Path) {
        for log in ["steps.csv", "epochs.csv"] {
            let read = |run: &Path| std::fs::read_to_string(run.join(log)).unwrap();
            assert_eq!(read(run), read(&self.full), "{log} differs");
        }
    }

    /// `run`'s best model holds the uninterrupted run's tensors, bit for bit.
    fn assert_best_matches(&self, run: &Path) {
        let (a, b) = (
            weights_of(&self.full.join("best/model.bpk")),
            weights_of(&run.join("best/model.bpk")),
        );
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(x == y, "tensor {k} of best/ differs");
        }
    }
}

#[test]
fn kill_drill_resumed_run_equals_the_uninterrupted_one() {
    let runs = Drill::new("kill-drill");
    let dir = &runs.dir;
    let spawn = |run: &Path, resume: bool| runs.spawn(run, resume, Stdio::null());

    // 0. Killed while its first checkpoint is written (best/ written, no checkpoint yet): a
    // failed start, which `--resume` refuses and a plain `train` takes over, to the same run.
    let first = (1..=5)
        .map(|attempt| dir.join(format!("first-{attempt}")))
        .find(|run| {
            let tmp = run.join("checkpoints/.epoch-0001.tmp");
            let writing =
                || std::fs::read_dir(&tmp).is_ok_and(|mut entries| entries.next().is_some());
            let mut child = spawn(run, false);
            let seen = wait_for(&mut child, writing);
            child.kill().unwrap();
            child.wait().unwrap();
            assert!(seen, "the run ended without writing its first checkpoint");
            tmp.is_dir() && !run.join("checkpoints/epoch-0001").exists()
        })
        .expect("no kill landed during the first checkpoint write");
    assert!(first.join("best/model.bpk").exists() && first.join("config.json").exists());
    let run = runs.train(&first, true);
    let err = stderr(&run);
    assert!(!run.status.success(), "{err}");
    assert!(
        err.contains("half-written") && err.contains("start it again without --resume"),
        "{err}"
    );
    let run = runs.train(&first, false);
    let err = stderr(&run);
    assert!(run.status.success(), "{err}");
    assert!(err.contains("holds no complete checkpoint"), "{err}");
    runs.assert_logs_match(&first);

    let drill = dir.join("drill");
    let ckpts = drill.join("checkpoints");
    let latest = || std::fs::read_to_string(ckpts.join("latest")).unwrap_or_default();
    // 1. Killed in epoch 2, after epoch 1's checkpoint.
    let mut child = spawn(&drill, false);
    assert!(wait_for(&mut child, || latest() == "epoch-0001"));
    std::thread::sleep(std::time::Duration::from_millis(200));
    assert!(child.try_wait().unwrap().is_none(), "the run ended early");
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(latest(), "epoch-0001", "killed after epoch 2 ended");
    // 2. Resumed and killed while a checkpoint is being written: as soon as a file appears in
    // a checkpoint's temporary folder. The kill hit the write when that folder is still there
    // and its checkpoint is not.
    let mut hit = None;
    for epoch in 2..=3 {
        let tmp = ckpts.join(format!(".epoch-{epoch:04}.tmp"));
        let writing = || std::fs::read_dir(&tmp).is_ok_and(|mut entries| entries.next().is_some());
        let mut child = spawn(&drill, true);
        let seen = wait_for(&mut child, writing);
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            seen,
            "the resumed run ended without writing checkpoint {epoch}"
        );
        if tmp.is_dir() && !ckpts.join(format!("epoch-{epoch:04}")).exists() {
            hit = Some(epoch);
            break;
        }
    }
    let hit = hit.expect("no kill landed during a checkpoint write");
    eprintln!("killed while writing the checkpoint of epoch {hit}");
    assert_eq!(latest(), format!("epoch-{:04}", hit - 1));
    // 3. Resumed to the end.
    let run = runs.train(&drill, true);
    assert!(run.status.success(), "{}", stderr(&run));
    runs.assert_logs_match(&drill);
    let steps = std::fs::read_to_string(runs.full.join("steps.csv")).unwrap();
    assert_eq!(steps.lines().count(), 1 + 12, "{steps}");
    runs.assert_best_matches(&drill);
}

/// The commands `pano ARGS --help` lists, in its order, without `help`.
fn help_commands(args: &[&str]) -> Vec<String> {
    let help = pano(&[args, &["--help"]].concat());
    assert!(help.status.success());
    let help = String::from_utf8_lossy(&help.stdout).into_owned();
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|name| name != "help")
        .collect()
}

/// The README's command table lists every command of `pano --help`, in its order, and no
/// other; likewise the subcommands of `pano data --help`.
#[test]
fn the_readme_command_table_matches_the_cli() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    let table = readme
        .split("\n## Commands\n")
        .nth(1)
        .expect("the README has a `## Commands` section");
    let rows: Vec<&str> = table
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .collect();
    // The first word after each `pano PREFIX` in the rows, in order, once each.
    let documented = |prefix: &str| -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for row in &rows {
            for (i, _) in row.match_indices(prefix) {
                let name = row[i + prefix.len()..].split([' ', '`']).next().unwrap();
                if !names.iter().any(|n| n == name) {
                    names.push(name.to_string());
                }
            }
        }
        names
    };
    let commands = help_commands(&[]);
    assert!(commands.len() >= 8, "{commands:?}");
    assert_eq!(
        documented("| `pano "),
        commands,
        "README command table vs `pano --help`"
    );
    assert_eq!(
        documented("`pano data "),
        help_commands(&["data"]),
        "README command table vs `pano data --help`"
    );
}

/// One vocabulary of flags: `--split NAME`, `--list FILE`, `--splits DIR`, `-o/--out DIR`; the
/// old spellings are refused with clap's hint at the new one.
#[test]
fn old_flag_spellings_point_to_the_new_ones() {
    refused(
        &["predict", "--checkpoint", "c.bpk", "a.png", "--output", "o"],
        &["'--output'", "--out"],
    );
    refused(
        &["data", "preview", "--split-name", "val", "-o", "o"],
        &["'--split-name'", "--split"],
    );
    refused(
        &["data", "preview", "--output", "o"],
        &["'--output'", "--out"],
    );
}

/// e2c, c2e and render create the folder of their output and say what they wrote.
#[test]
fn converters_create_their_output_folders_and_say_what_they_wrote() {
    let tmp = temp_dir("folders");
    let dir = tmp.path().to_path_buf();
    let (rgb, _) = Scene::empty_room([4.0, 2.8, 5.0], [1.5, 1.4, 2.0]).render(32, 64);
    let room = dir.join("room.png");
    write_rgb(&room, &rgb).unwrap();
    let strip = dir.join("new/a/strip.png");
    let run = pano(&["e2c", s(&room), s(&strip)]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(strip.exists() && stderr(&run).contains(&format!("wrote {}", strip.display())));
    let faces = dir.join("new/faces");
    let run = pano(&["e2c", s(&room), s(&faces), "--layout", "faces"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(faces.join("U.png").exists() && stderr(&run).contains("wrote"));
    let back = dir.join("new/b/back.png");
    let run = pano(&["c2e", s(&strip), s(&back)]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(back.exists() && stderr(&run).contains(&format!("wrote {}", back.display())));
    // A bad input creates nothing.
    let never = dir.join("never/x.png");
    assert!(!pano(&["c2e", s(&room), s(&never)]).status.success());
    assert!(!dir.join("never").exists());
}

/// Run `pano` with `args` in the folder `dir`.
fn pano_in(dir: &Path, args: &[&str]) -> Output {
    pano_command()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the pano binary runs")
}

/// A training run that cannot start (no split lists in --data-path; a batch larger than the
/// training split) says why and leaves no run folder behind, nor the `runs/` it would be in.
#[test]
fn a_train_that_cannot_start_leaves_no_run_folder() {
    let tmp = temp_dir("train-refused");
    let dir = tmp.path().to_path_buf();
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let no_lists = [
        "train",
        "--dataset",
        "matterport3d",
        "--data-path",
        s(&data),
    ];
    let too_big = [
        "train",
        "--epochs",
        "1",
        "--batch-size",
        "500",
        "-o",
        "runs/refused",
    ];
    for (args, says) in [
        (&no_lists[..], "matterport3d_train.txt"),
        (&too_big[..], "--batch-size"),
    ] {
        let run = pano_in(&dir, args);
        assert!(!run.status.success(), "{args:?} was accepted");
        assert!(
            stderr(&run).contains(says),
            "`{says}` not in: {}",
            stderr(&run)
        );
        assert!(!dir.join("runs").exists(), "{args:?} left runs/ behind");
    }
}

/// The likeliest first errors of `eval` name their cause and what to do, and write nothing; a
/// checkpoint from outside a run is evaluated into `runs/`, not beside the file.
#[test]
fn eval_errors_say_what_to_do_and_a_loose_checkpoint_is_evaluated_into_runs() {
    let tmp = temp_dir("eval-errors");
    let dir = tmp.path().to_path_buf();
    let (ckpt, _) = checkpoint_and_room(&dir);
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let eval = |extra: &[&str]| {
        let args = [
            &[
                "eval",
                "--checkpoint",
                s(&ckpt),
                "--dataset",
                "matterport3d",
            ],
            extra,
        ]
        .concat();
        let run = pano_in(&dir, &args);
        assert!(!run.status.success(), "{args:?} was accepted");
        stderr(&run)
    };
    let err = eval(&["--data-path", s(&data)]);
    for e in [
        "matterport3d_test.txt not found",
        "--splits DIR",
        "datasets/README.md",
    ] {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
    let err = eval(&["--data-path", s(&dir.join("nowhere"))]);
    assert!(
        err.contains("--data-path") && err.contains("nowhere is not a folder"),
        "{err}"
    );
    let run = pano_in(&dir, &["eval", "--dataset", "matterport3d"]);
    let err = stderr(&run);
    assert!(!run.status.success());
    for e in [
        "does not exist",
        "pano train --dataset matterport3d",
        "Depth from your own panoramas",
    ] {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
    assert!(!dir.join("runs").exists(), "an error wrote runs/");
    // The random Equi on the synthetic test split: metrics under runs/, nothing beside equi.bpk.
    let run = pano_in(
        &dir,
        &["eval", "--checkpoint", s(&ckpt), "--dataset", "synthetic"],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(
        dir.join("runs/synthetic-eval-test/metrics.json").exists(),
        "{}",
        stderr(&run)
    );
    assert!(!dir.join("eval-test").exists());
}

/// The size of a file, or of everything in a folder.
fn size_of(path: &Path) -> u64 {
    if path.is_dir() {
        std::fs::read_dir(path)
            .unwrap()
            .map(|e| size_of(&e.unwrap().path()))
            .sum()
    } else {
        std::fs::metadata(path).unwrap().len()
    }
}

/// A disk that fills while the first checkpoint is written (a tmpfs with room for the run's
/// config, logs and best model, not for the checkpoint): the run fails naming the file, leaves
/// no partial checkpoint holding space, and once there is room a plain `train` takes the folder
/// over. Mounting needs root, so it runs on request: `cargo test --release -p pano-cli --test
/// cli -- --ignored`.
#[test]
#[ignore = "needs root: mounts a tmpfs"]
fn a_disk_full_during_the_first_checkpoint_is_a_failed_start() {
    let tmp = temp_dir("disk-full");
    let dir = tmp.path().to_path_buf();
    let config = dir.join("drill.json");
    std::fs::write(&config, DRILL_RUN.replace("\"epochs\": 3", "\"epochs\": 1")).unwrap();
    let train = |run: &Path| pano(&["train", "--config", s(&config), "--run-dir", s(run)]);
    // The sizes of a complete run on the ordinary disk.
    let full = dir.join("full");
    let run = train(&full);
    assert!(run.status.success(), "{}", stderr(&run));
    let checkpoint = size_of(&full.join("checkpoints"));
    let rest = size_of(&full) - checkpoint;
    let disk = dir.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let mount = |options: &str| {
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs", s(&disk)])
            .status()
            .unwrap();
        assert!(status.success(), "mount -o {options} failed");
    };
    // Room for the rest and a third of the checkpoint (its model.bpk is about a third).
    mount(&format!("size={}", rest + checkpoint / 6 + (1 << 20)));
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&disk);
    let run_dir = disk.join("run");
    let run = train(&run_dir);
    let err = stderr(&run);
    assert!(!run.status.success(), "the run fitted: {err}");
    assert!(
        err.contains("No space left on device") && err.contains("checkpoints"),
        "{err}"
    );
    assert!(run_dir.join("best/model.bpk").exists());
    let left: Vec<_> = std::fs::read_dir(run_dir.join("checkpoints"))
        .map(|d| d.map(|e| e.unwrap().file_name()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "left in checkpoints/: {left:?}");
    // Room made: the same command works, taking over the failed start.
    let status = Command::new("mount")
        .args([
            "-o",
            &format!("remount,size={}", 4 * (rest + checkpoint)),
            s(&disk),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let run = train(&run_dir);
    let err = stderr(&run);
    assert!(run.status.success(), "{err}");
    assert!(err.contains("holds no complete checkpoint"), "{err}");
    let read = |run: &Path| std::fs::read_to_string(run.join("steps.csv")).unwrap();
    assert_eq!(read(&run_dir), read(&full));
}

/// Send `signal` (`INT`, `TERM`) to a child process.
fn signal(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success(), "kill -{signal}");
}

/// Ctrl-C during an epoch: the run finishes its step, writes a checkpoint of where it is and
/// says how to go on; `--resume` from it gives the uninterrupted run's logs and best model bit
/// for bit. A second Ctrl-C ends the process at once.
#[test]
fn a_graceful_stop_inside_an_epoch_resumes_to_the_uninterrupted_run() {
    let runs = Drill::new("stop");
    let dir = &runs.dir;
    let spawn = |run: &Path| runs.spawn(run, false, Stdio::piped());

    // Stopped some time into epoch 2 (after epoch 1's checkpoint); tried with a few delays until
    // the stop lands after a step of the epoch.
    let stopped = [150, 300, 60, 450]
        .into_iter()
        .enumerate()
        .find_map(|(k, ms)| {
            let run = dir.join(format!("stopped-{k}"));
            let latest = run.join("checkpoints/latest");
            let mut child = spawn(&run);
            assert!(
                wait_for(&mut child, || latest.exists()),
                "no checkpoint written"
            );
            std::thread::sleep(std::time::Duration::from_millis(ms));
            signal(&child, "INT");
            let out = child.wait_with_output().unwrap();
            let err = stderr(&out);
            assert!(!out.status.success(), "{err}");
            assert!(
                err.contains("stopped in epoch") && err.contains("--resume"),
                "{err}"
            );
            let name = std::fs::read_to_string(&latest).unwrap();
            let state = std::fs::read_to_string(
                run.join("checkpoints").join(name.trim()).join("state.json"),
            )
            .unwrap();
            eprintln!(
                "stopped after {ms} ms: {}",
                err.lines().last().unwrap_or("")
            );
            let inside = state.contains("\"in_epoch\"") && !state.contains("\"batches\": 0");
            inside.then_some(run)
        });
    let stopped = stopped.expect("no stop landed inside an epoch");
    let run = runs.train(&stopped, true);
    assert!(run.status.success(), "{}", stderr(&run));
    runs.assert_logs_match(&stopped);
    runs.assert_best_matches(&stopped);

    // Two signals: the second ends the run at once.
    let run = dir.join("twice");
    let mut child = spawn(&run);
    assert!(wait_for(&mut child, || run
        .join("checkpoints/latest")
        .exists()));
    // SIGTERM every 2 ms until the process ends: the first sets the stop flag, and any later
    // one delivered after it (signals sent before the first is handled merge into one) ends the
    // run at once, long before the step and the checkpoint the first one waits for (a single
    // second signal after a fixed delay raced a fast step on a loaded machine).
    while child.try_wait().unwrap().is_none() {
        signal(&child, "TERM");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
}

/// `data synthesize-pseudo` writes a folder that `data check --pseudo-labels` passes; a label
/// of the wrong shape is then reported by name, and `train` refuses pseudo-label options it
/// cannot use, naming them.
#[test]
fn pseudo_label_folders_are_written_checked_and_refused_when_bad() {
    let tmp = temp_dir("pseudo");
    let dir = tmp.path().join("labels");
    let run = pano(&[
        "data",
        "synthesize-pseudo",
        "-o",
        s(&dir),
        "--count",
        "3",
        "--height",
        "16",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let check = || pano(&["data", "check", "--pseudo-labels", s(&dir)]);
    let ok = check();
    let report = String::from_utf8_lossy(&ok.stdout).into_owned();
    assert!(
        ok.status.success() && report.trim_end().ends_with("OK"),
        "{report}{}",
        stderr(&ok)
    );
    pano_data::npy::write_npy(
        &dir.join("labels/1.npy"),
        &pano_geometry::Image::zeros(8, 16, 1),
    )
    .unwrap();
    let bad = check();
    let report = String::from_utf8_lossy(&bad.stdout).into_owned() + &stderr(&bad);
    assert!(!bad.status.success(), "{report}");
    for expect in [
        "panorama 1",
        "labels/1.npy",
        "[n, 6n]",
        "1 of 3 pseudo-labelled",
    ] {
        assert!(report.contains(expect), "`{expect}` not in {report}");
    }
    refused(
        &[
            "train",
            "--pseudo-ratio",
            "2",
            "--run-dir",
            s(&tmp.path().join("r")),
        ],
        &["--pseudo-ratio", "--pseudo-labels"],
    );
    refused(
        &[
            "train",
            "--pseudo-labels",
            s(&dir),
            "--pseudo-weight",
            "0",
            "--run-dir",
            s(&tmp.path().join("r")),
        ],
        &["data.pseudo.weight", "above 0"],
    );
}
