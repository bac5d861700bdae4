//! `pano eval --predictions DIR` as a user runs it: a Matterport3D-layout copy of two rooms,
//! predictions of known error written as `.npy`, 16-bit PNG and disparity, scored under several
//! protocols; the files it writes; missing and ambiguous predictions refused by name.

use std::path::Path;
use std::process::Output;

use pano_data::io::{DepthFormat, read_depth, write_depth, write_rgb};
use pano_data::npy::write_npy;
use pano_geometry::Image;
use pano_testkit::temp_dir;
use serde_json::Value;

mod common;
use common::{pano, s, stderr};

const H: usize = 32;
const W: usize = 64;
const MP3D: DepthFormat = DepthFormat::U16Png { per_metre: 4000.0 };

/// Two rooms in Matterport3D's layout (`a/room1.png`, `b/room2.png`, depth at 1/4000 m, a few
/// missing pixels) and the ground truth as pano reads it back.
fn dataset(root: &Path) -> Vec<Image> {
    let mut lines = String::new();
    let mut gts = Vec::new();
    for (k, sub) in ["a/room1", "b/room2"].iter().enumerate() {
        let depth: Vec<f32> = (0..H * W)
            .map(|i| {
                let (r, c) = (i / W, i % W);
                if (r * 7 + c * 3 + k) % 17 == 0 {
                    0.0
                } else {
                    0.6 + 7.0 * ((r * 13 + c * 5 + 3 * k) % 29) as f32 / 29.0
                }
            })
            .collect();
        std::fs::create_dir_all(root.join(sub).parent().unwrap()).unwrap();
        let rgb = Image::new(H, W, 3, vec![0.5; H * W * 3]);
        write_rgb(&root.join(format!("{sub}.png")), &rgb).unwrap();
        let d = root.join(format!("{sub}_d.png"));
        write_depth(&d, &Image::new(H, W, 1, depth), MP3D).unwrap();
        gts.push(read_depth(&d, MP3D).unwrap());
        lines += &format!("{sub}.png {sub}_d.png\n");
    }
    std::fs::write(root.join("matterport3d_test.txt"), lines).unwrap();
    gts
}

fn eval(data: &Path, preds: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "eval",
        "--predictions",
        s(preds),
        "--dataset",
        "matterport3d",
        "--data-path",
        s(data),
        "--height",
        "32",
    ];
    args.extend_from_slice(extra);
    pano(&args)
}

fn metrics(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

/// `protocol`'s AbsRel in `metrics.json`.
fn abs_rel(json: &Value, protocol: &str) -> f64 {
    json["protocols"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["protocol"]["name"] == protocol)
        .unwrap_or_else(|| panic!("no {protocol} in {json}"))["summary"]["metrics"]["abs_rel"]
        .as_f64()
        .unwrap()
}

fn scaled(gt: &Image, f: impl Fn(f32) -> f32) -> Image {
    Image::new(
        gt.height,
        gt.width,
        1,
        gt.data.iter().map(|&d| f(d)).collect(),
    )
}

#[test]
fn scores_a_folder_under_several_protocols() {
    let tmp = temp_dir("eval-predictions");
    let (data, preds) = (tmp.path().join("data"), tmp.path().join("preds"));
    let gts = dataset(&data);
    std::fs::create_dir_all(&preds).unwrap();
    for (name, gt) in ["room1", "room2"].iter().zip(&gts) {
        write_npy(
            &preds.join(format!("{name}_depth.npy")),
            &scaled(gt, |d| 1.7 * d),
        )
        .unwrap();
    }
    let run = eval(&data, &preds, &["--protocol", "unifuse,median,lsq-scale"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let table = String::from_utf8_lossy(&run.stdout);
    for p in [
        "protocol unifuse ",
        "protocol median ",
        "protocol lsq-scale ",
    ] {
        assert!(table.contains(p), "{p} in {table}");
    }
    assert!(table.contains("95% bootstrap intervals"), "{table}");
    let out = preds.join("eval-test-unifuse+median+lsq-scale");
    let json = metrics(&out);
    assert_eq!(json["images"], 2);
    assert_eq!(json["scoring"]["weight"], "uniform");
    // 1.7 × gt: exact after a scale fit; 70 % off (less where 1.7·gt passes 10 m) without.
    assert!(abs_rel(&json, "median") < 1e-6, "{json}");
    assert!(abs_rel(&json, "lsq-scale") < 1e-6, "{json}");
    assert!(abs_rel(&json, "unifuse") > 0.4, "{json}");
    assert_eq!(json["protocols"][1]["protocol"]["fit"], "median");
    let csv = std::fs::read_to_string(out.join("per_image.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 1 + 2 * 3, "{csv}");
    assert!(
        rows[0].starts_with("image,protocol,scale,shift,MAE,AbsRel"),
        "{csv}"
    );
    assert!(rows[1].starts_with("a/room1.png,unifuse,1,0,"), "{csv}");
}

#[test]
fn png_millimetres_disparity_and_other_sizes() {
    let tmp = temp_dir("eval-predictions");
    let (data, preds) = (tmp.path().join("data"), tmp.path().join("preds"));
    let gts = dataset(&data);
    std::fs::create_dir_all(&preds).unwrap();
    let mm = DepthFormat::U16Png { per_metre: 1000.0 };
    for (name, gt) in ["room1", "room2"].iter().zip(&gts) {
        let path = preds.join(format!("{name}_depth_mm.png"));
        write_depth(&path, &scaled(gt, |d| d.max(0.5)), mm).unwrap();
    }
    // Millimetres read at --pred-scale 1000 are the ground truth to half a millimetre.
    let run = eval(
        &data,
        &preds,
        &["--pred-scale", "1000", "--protocol", "unifuse-fixed"],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let json = metrics(&preds.join("eval-test-unifuse-fixed"));
    assert!(abs_rel(&json, "unifuse-fixed") < 1e-3, "{json}");
    // Read as metres per 4000 units instead, they are 4 times too small.
    let run = eval(
        &data,
        &preds,
        &["--pred-scale", "4000", "--out", s(&tmp.path().join("q"))],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(abs_rel(&metrics(&tmp.path().join("q")), "unifuse") > 0.7);

    // An affine map of the disparity, as a relative model writes it, at half the size.
    let rel = tmp.path().join("relative");
    std::fs::create_dir_all(&rel).unwrap();
    for (name, gt) in ["room1", "room2"].iter().zip(&gts) {
        write_npy(
            &rel.join(format!("{name}.npy")),
            &scaled(gt, |d| 0.3 / d.max(0.1) + 0.02),
        )
        .unwrap();
    }
    let run = eval(
        &data,
        &rel,
        &[
            "--pred-kind",
            "disparity",
            "--protocol",
            "affine-disparity,median",
        ],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let json = metrics(&rel.join("eval-test-affine-disparity+median"));
    assert!(abs_rel(&json, "affine-disparity") < 1e-4, "{json}");
    assert!(abs_rel(&json, "median") > 0.01, "{json}");
    let half = tmp.path().join("half");
    std::fs::create_dir_all(&half).unwrap();
    for name in ["room1", "room2"] {
        let small = Image::new(H / 2, W / 2, 1, vec![1.0; H * W / 4]);
        write_npy(&half.join(format!("{name}_depth.npy")), &small).unwrap();
    }
    let run = eval(
        &data,
        &half,
        &["--protocol", "median", "--weight", "solid-angle"],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let json = metrics(&half.join("eval-test-median+solid-angle"));
    assert_eq!(json["scoring"]["weight"], "solid-angle");
    assert!(abs_rel(&json, "median") > 0.1, "{json}");
}

#[test]
fn missing_and_ambiguous_predictions_are_named() {
    let tmp = temp_dir("eval-predictions");
    let (data, preds) = (tmp.path().join("data"), tmp.path().join("preds"));
    let gts = dataset(&data);
    std::fs::create_dir_all(preds.join("b")).unwrap();
    write_npy(&preds.join("room1_depth.npy"), &gts[0]).unwrap();
    let run = eval(&data, &preds, &[]);
    let err = stderr(&run);
    assert!(!run.status.success());
    assert!(
        err.contains("no prediction for sample b/room2.png") && err.contains("room2_depth.npy"),
        "{err}"
    );
    // By its path relative to the data folder: found.
    write_npy(&preds.join("b/room2_depth.npy"), &gts[1]).unwrap();
    let run = eval(&data, &preds, &[]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(abs_rel(&metrics(&preds.join("eval-test")), "unifuse") < 1e-7);
    // Two candidates for one sample.
    write_npy(&preds.join("room1.npy"), &gts[0]).unwrap();
    let run = eval(&data, &preds, &[]);
    let err = stderr(&run);
    assert!(!run.status.success());
    assert!(
        err.contains("a/room1.png has more than one prediction") && err.contains("room1.npy"),
        "{err}"
    );
    // --median-align is --protocol median, into a folder of its own.
    std::fs::remove_file(preds.join("room1.npy")).unwrap();
    let before = std::fs::read(preds.join("eval-test/metrics.json")).unwrap();
    let run = eval(&data, &preds, &["--median-align"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(String::from_utf8_lossy(&run.stdout).contains("protocol median "));
    assert!(abs_rel(&metrics(&preds.join("eval-test-median")), "median") < 1e-7);
    assert_eq!(
        std::fs::read(preds.join("eval-test/metrics.json")).unwrap(),
        before
    );
}
