//! The evaluation protocols against values computed by numpy (`protocols/make_fixture.py`,
//! from numpy primitives: `np.linalg.lstsq` for the fits, sorted cumulative weights for the
//! median, `np.average` for the metrics) on three small images, and against the figures of
//! DA²'s own alignment functions on the same images.

use pano_data::prediction::PredKind;
use pano_geometry::Erp;
use pano_train::metrics::DepthMetrics;
use pano_train::protocol::{ImageView, Protocol, Scoring, Weight};
use serde_json::Value;

const FIXTURE: &str = include_str!("protocols/fixture.json");

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn f32s(v: &Value) -> Vec<f32> {
    floats(v).into_iter().map(|x| x as f32).collect()
}

fn close(what: &str, got: f64, want: f64) {
    let tol = 1e-9 * want.abs().max(1.0);
    assert!((got - want).abs() <= tol, "{what}: {got} vs numpy {want}");
}

fn same_metrics(what: &str, got: Option<DepthMetrics>, want: &Value) {
    match (got, want.is_null()) {
        (None, true) => {}
        (Some(m), false) => {
            for ((name, g), w) in DepthMetrics::NAMES.iter().zip(m.values()).zip(floats(want)) {
                close(&format!("{what} {name}"), g, w);
            }
        }
        (got, _) => panic!("{what}: got {got:?}, numpy {want}"),
    }
}

#[test]
fn every_protocol_matches_numpy() {
    let fixture: Value = serde_json::from_str(FIXTURE).unwrap();
    let erp = Erp::new(
        fixture["height"].as_u64().unwrap() as usize,
        fixture["width"].as_u64().unwrap() as usize,
    );
    let cases = fixture["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 42);
    for case in cases {
        let image = &fixture["images"][case["image"].as_u64().unwrap() as usize];
        let (gt, mask) = (f32s(&image["gt"]), f32s(&image["mask"]));
        let mut pred = f32s(&image["pred"]);
        let kind = match case["pred_kind"].as_str().unwrap() {
            "disparity" => PredKind::Disparity,
            _ => PredKind::Depth,
        };
        if case.get("disparity_file").is_some() {
            pred.iter_mut().for_each(|p| *p = 1.0 / *p);
        }
        let scoring = Scoring {
            weight: match case["weight"].as_str().unwrap() {
                "solid-angle" => Weight::SolidAngle,
                _ => Weight::Uniform,
            },
            pred_kind: kind,
            pole_band_deg: fixture["pole_band_deg"].as_f64().unwrap(),
            seam_fraction: fixture["seam_fraction"].as_f64().unwrap(),
        };
        let name = case["protocol"].as_str().unwrap();
        let what = format!(
            "{name} {} {:?} image {}",
            case["weight"], kind, case["image"]
        );
        let protocol = Protocol::by_name(name).unwrap();
        let view = ImageView {
            gt: &gt,
            pred: &pred,
            mask: &mask,
            erp,
        };
        let score = protocol.score(&scoring, &view).unwrap();
        close(
            &format!("{what} scale"),
            score.alignment.scale,
            case["scale"].as_f64().unwrap(),
        );
        close(
            &format!("{what} shift"),
            score.alignment.shift,
            case["shift"].as_f64().unwrap(),
        );
        same_metrics(&what, Some(score.all), &case["all"]);
        same_metrics(&format!("{what} poles"), score.poles, &case["poles"]);
        same_metrics(&format!("{what} seam"), score.seam, &case["seam"]);
        close(
            &format!("{what} seam figure"),
            score.seam_jump,
            case["seam_jump"].as_f64().unwrap(),
        );
    }
}

#[test]
fn the_fixture_exercises_the_quirk_and_the_empty_seam() {
    // unifuse and unifuse-fixed must differ on image 0 (pred 10.5 and 12 where gt is valid or
    // not), and image 2 has no valid pixel in the seam band.
    let fixture: Value = serde_json::from_str(FIXTURE).unwrap();
    let find = |name: &str, image: u64| {
        fixture["cases"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["protocol"] == name && c["image"] == image && c["weight"] == "uniform")
            .unwrap()
            .clone()
    };
    assert_ne!(find("unifuse", 0)["all"], find("unifuse-fixed", 0)["all"]);
    assert!(find("median", 2)["seam"].is_null());
}

/// DA²'s own alignment functions (EnVision-Research/DA-2 `eval/utils/alignment.py`, commit
/// d659838, `align_depth_least_square` and `align_depth_median` with numpy), run once in a
/// scratch environment on this fixture's images with the ground truth clamped to [0.1, 10] m:
/// their figures. `affine` is DA²'s least squares exactly; `median` is DA²'s `np.median` where
/// the valid count is odd (image 1, 123 pixels) and the lower median elsewhere (images 0 and 2,
/// 110 and 96 pixels, where numpy averages the two middle values).
#[test]
fn alignments_match_da2s_own_functions() {
    // (image, valid pixels, affine scale, affine shift, np.median scale)
    let da2 = [
        (
            0,
            110,
            0.7822546920317813,
            0.8930415683066463,
            1.0123623758841727,
        ),
        (
            1,
            123,
            14.388777399787292,
            -1.4083095309454077,
            10.289186491601708,
        ),
        (
            2,
            96,
            0.9780380904186721,
            0.12414562210458017,
            1.0282615622654043,
        ),
    ];
    let fixture: Value = serde_json::from_str(FIXTURE).unwrap();
    let erp = Erp::new(8, 16);
    for (k, valid, scale, shift, np_median) in da2 {
        let image = &fixture["images"][k];
        let (gt, pred, mask) = (
            f32s(&image["gt"]),
            f32s(&image["pred"]),
            f32s(&image["mask"]),
        );
        assert_eq!(mask.iter().filter(|&&m| m > 0.5).count(), valid);
        let view = ImageView {
            gt: &gt,
            pred: &pred,
            mask: &mask,
            erp,
        };
        let score = |p: Protocol| p.score(&Scoring::default(), &view).unwrap().alignment;
        let affine = score(Protocol::AFFINE);
        close(&format!("image {k} affine scale"), affine.scale, scale);
        close(&format!("image {k} affine shift"), affine.shift, shift);
        let median = score(Protocol::MEDIAN).scale;
        if valid % 2 == 1 {
            close(&format!("image {k} median"), median, np_median);
        } else {
            assert!((median - np_median).abs() > 1e-4, "image {k}: {median}");
        }
    }
}
