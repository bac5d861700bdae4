//! Pseudo-label folders written here: a good one read back value for value, and each bad file
//! refused with an error that names it.

use std::path::Path;

use pano_geometry::Image;
use pano_testkit::{TempDir, temp_dir};

use super::*;
use crate::io::write_rgb;
use crate::npy::write_npy;

fn map(h: usize, w: usize, f: impl Fn(usize) -> f32) -> Image {
    Image::new(h, w, 1, (0..h * w).map(f).collect())
}

/// A folder of two panoramas (8×16 RGB) with face labels `[4, 24]`: depth `1 + k/100` at pixel
/// `k`, the first with a mask that drops every third pixel. Returns the folder.
fn good_folder() -> TempDir {
    let dir = temp_dir("data-pseudo");
    let root = dir.path();
    std::fs::create_dir_all(root.join("rgb")).unwrap();
    std::fs::create_dir_all(root.join("labels")).unwrap();
    for i in 0..2 {
        let rgb = Image::new(8, 16, 3, vec![0.5; 8 * 16 * 3]);
        write_rgb(&root.join(format!("rgb/{i}.png")), &rgb).unwrap();
        let label = map(4, 24, |k| 1.0 + k as f32 / 100.0);
        write_npy(&root.join(format!("labels/{i}.npy")), &label).unwrap();
    }
    let mask = map(4, 24, |k| if k % 3 == 0 { 0.0 } else { 1.0 });
    write_npy(&root.join("labels/0-mask.npy"), &mask).unwrap();
    write_manifest(
        root,
        "depth",
        "faces",
        r#"[{"rgb": "rgb/0.png", "label": "labels/0.npy", "mask": "labels/0-mask.npy"},
            {"rgb": "rgb/1.png", "label": "labels/1.npy"}]"#,
    );
    dir
}

fn write_manifest(root: &Path, kind: &str, layout: &str, panoramas: &str) {
    let text = format!(
        r#"{{"kind": "{kind}", "scale": "relative", "layout": "{layout}", "panoramas": {panoramas}}}"#
    );
    std::fs::write(root.join(MANIFEST), text).unwrap();
}

fn message(e: &DataError) -> String {
    crate::describe(e)
}

#[test]
fn a_good_folder_reads_depth_as_disparity_with_its_mask() {
    let dir = good_folder();
    let labels = PseudoLabels::open(dir.path()).unwrap();
    assert_eq!(labels.len(), 2);
    let s = labels.load_native(0).unwrap();
    assert_eq!((s.disparity.height, s.disparity.width), (4, 24));
    for k in [0usize, 1, 2, 50, 95] {
        let (want_d, want_v) = if k % 3 == 0 {
            (0.0, 0.0)
        } else {
            (1.0 / (1.0 + k as f32 / 100.0), 1.0)
        };
        assert_eq!(s.valid.data[k], want_v, "pixel {k}");
        assert!((s.disparity.data[k] - want_d).abs() < 1e-6, "pixel {k}");
    }
    let unmasked = labels.load_native(1).unwrap();
    assert!(unmasked.valid.data.iter().all(|&v| v == 1.0));
}

#[test]
fn loading_at_a_training_size_resizes_each_face_by_nearest() {
    let dir = good_folder();
    let labels = PseudoLabels::open(dir.path()).unwrap();
    let s = labels.load(1, 4).unwrap();
    assert_eq!((s.rgb.height, s.rgb.width), (4, 8));
    assert_eq!((s.disparity.height, s.disparity.width), (2, 12));
    // Nearest takes source pixel floor(dst · 2): strip (r, c) ← (2r, 2c), so face 1's first
    // column (c = 2) comes from source column 4, face 1's first column there.
    for (r, c) in [(0, 0), (0, 2), (1, 11)] {
        let k = 2 * r * 24 + 2 * c;
        let want = 1.0 / (1.0 + k as f32 / 100.0);
        assert!((s.disparity.get(r, c, 0) - want).abs() < 1e-6, "({r}, {c})");
    }
}

#[test]
fn a_missing_label_is_named() {
    let dir = good_folder();
    std::fs::remove_file(dir.path().join("labels/1.npy")).unwrap();
    let labels = PseudoLabels::open(dir.path()).unwrap();
    let e = labels.load_native(1).unwrap_err();
    assert!(e.is_missing_file(), "{e:?}");
    assert!(message(&e).contains("labels/1.npy"), "{}", message(&e));
}

#[test]
fn a_label_of_the_wrong_shape_is_named_with_the_shape_expected() {
    let dir = good_folder();
    write_npy(&dir.path().join("labels/1.npy"), &map(4, 8, |_| 1.0)).unwrap();
    let e = PseudoLabels::open(dir.path())
        .unwrap()
        .load_native(1)
        .unwrap_err();
    let m = message(&e);
    assert!(
        m.contains("labels/1.npy") && m.contains("[n, 6n]") && m.contains("[4, 8]"),
        "{m}"
    );
}

#[test]
fn an_erp_layout_expects_two_to_one_labels() {
    let dir = good_folder();
    write_manifest(
        dir.path(),
        "disparity",
        "erp",
        r#"[{"rgb": "rgb/1.png", "label": "labels/1.npy"}]"#,
    );
    let labels = PseudoLabels::open(dir.path()).unwrap();
    let m = message(&labels.load_native(0).unwrap_err());
    assert!(m.contains("[h, 2h]") && m.contains("[4, 24]"), "{m}");
    write_npy(&dir.path().join("labels/1.npy"), &map(8, 16, |k| k as f32)).unwrap();
    let s = labels.load_native(0).unwrap();
    // Disparity is taken as it is, 0 included (the farthest a relative teacher says).
    assert_eq!(s.disparity.data[..3], [0.0, 1.0, 2.0]);
    assert!(s.valid.data.iter().all(|&v| v == 1.0));
}

#[test]
fn a_mask_of_another_shape_is_named() {
    let dir = good_folder();
    write_npy(&dir.path().join("labels/0-mask.npy"), &map(4, 12, |_| 1.0)).unwrap();
    let m = message(
        &PseudoLabels::open(dir.path())
            .unwrap()
            .load_native(0)
            .unwrap_err(),
    );
    assert!(m.contains("0-mask.npy") && m.contains("[4, 24]"), "{m}");
}

#[test]
fn a_label_with_no_valid_pixel_is_refused() {
    let dir = good_folder();
    // Depth must be positive and finite: zeros and NaN leave nothing.
    let bad = map(4, 24, |k| if k % 2 == 0 { 0.0 } else { f32::NAN });
    write_npy(&dir.path().join("labels/1.npy"), &bad).unwrap();
    let m = message(
        &PseudoLabels::open(dir.path())
            .unwrap()
            .load_native(1)
            .unwrap_err(),
    );
    assert!(
        m.contains("labels/1.npy") && m.contains("no valid pixel"),
        "{m}"
    );
}

#[test]
fn a_panorama_that_is_not_two_to_one_is_named() {
    let dir = good_folder();
    write_rgb(
        &dir.path().join("rgb/1.png"),
        &Image::new(8, 8, 3, vec![0.5; 8 * 8 * 3]),
    )
    .unwrap();
    let m = message(
        &PseudoLabels::open(dir.path())
            .unwrap()
            .load_native(1)
            .unwrap_err(),
    );
    assert!(m.contains("rgb/1.png") && m.contains("2:1"), "{m}");
}

#[test]
fn bad_manifests_are_named_with_what_was_expected() {
    let dir = temp_dir("data-pseudo");
    let e = PseudoLabels::open(dir.path()).unwrap_err();
    assert!(e.is_missing_file() && message(&e).contains(MANIFEST));
    write_manifest(dir.path(), "height", "faces", "[]");
    let m = message(&PseudoLabels::open(dir.path()).unwrap_err());
    assert!(m.contains(MANIFEST) && m.contains("height"), "{m}");
    write_manifest(dir.path(), "depth", "faces", "[]");
    let m = message(&PseudoLabels::open(dir.path()).unwrap_err());
    assert!(m.contains("at least one panorama"), "{m}");
}

#[test]
fn check_counts_good_panoramas_and_lists_bad_ones() {
    let dir = good_folder();
    let report = check_pseudo(dir.path(), &|| {}).unwrap();
    assert!(!report.has_problems() && report.ok == 2, "{report}");
    // 32 of 96 pixels of the first label are masked.
    assert!((report.valid_fraction - 160.0 / 192.0).abs() < 1e-9);
    std::fs::remove_file(dir.path().join("rgb/0.png")).unwrap();
    let report = check_pseudo(dir.path(), &|| {}).unwrap();
    assert_eq!(report.ok, 1);
    assert_eq!(report.problems.len(), 1);
    assert_eq!(report.problems[0].0, 0);
    let text = report.to_string();
    assert!(
        text.contains("rgb/0.png") && text.ends_with("PROBLEMS FOUND"),
        "{text}"
    );
}

/// The synthetic teacher's labels pass the check, and each face is its true disparity up to
/// an affine map and the ±5 % noise: the least-squares fit of the label on the true disparity
/// leaves an r.m.s. residual under 4.5 % of the label's r.m.s. value.
#[test]
fn synthetic_teacher_labels_are_affine_in_the_true_face_disparity() {
    use pano_geometry::{Interp, SampleMap, ray_to_z_factor};
    let dir = temp_dir("data-pseudo");
    let (seed, first, height) = (5, 300, 16);
    synthetic::write_synthetic_pseudo(dir.path(), seed, first, 2, height, false).unwrap();
    let report = check_pseudo(dir.path(), &|| {}).unwrap();
    assert!(!report.has_problems() && report.ok == 2, "{report}");
    assert!(
        (0.8..0.99).contains(&report.valid_fraction),
        "{}",
        report.valid_fraction
    );
    let e = synthetic::write_synthetic_pseudo(dir.path(), seed, first, 2, height, false);
    assert!(matches!(e, Err(DataError::WouldOverwrite { .. })), "{e:?}");
    let labels = PseudoLabels::open(dir.path()).unwrap();
    let s = labels.load_native(1).unwrap();
    let n = height / 2;
    let (_, depth) = crate::synthetic::Scene::generate(seed, first + 1).render(height, 2 * height);
    let rays = SampleMap::e2c(height, 2 * height, n, Interp::Nearest).apply(&depth);
    let z = ray_to_z_factor(n);
    for face in 0..6 {
        let (mut x, mut y) = (vec![], vec![]);
        for k in 0..n * n {
            let at = (k / n) * 6 * n + face * n + k % n;
            if s.valid.data[at] > 0.0 {
                x.push(1.0 / (rays.data[at] * z[k]) as f64);
                y.push(s.disparity.data[at] as f64);
            }
        }
        let m = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / m, y.iter().sum::<f64>() / m);
        let cov: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let var: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
        let slope = cov / var;
        let rss: f64 = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (b - my - slope * (a - mx)).powi(2))
            .sum();
        // Uniform ±5 % noise has a standard deviation of 2.9 % of the value.
        let level = (y.iter().map(|b| b * b).sum::<f64>() / m).sqrt();
        assert!(slope > 0.4 && slope < 2.1, "face {face}: scale {slope}");
        let rms = (rss / m).sqrt();
        assert!(
            rms < 0.045 * level,
            "face {face}: residual {rms}, label level {level}"
        );
    }
}
