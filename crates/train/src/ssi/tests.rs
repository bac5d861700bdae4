//! The loss against numpy (`make_fixture.py` beside this file), the projection against hand
//! values, degenerate groups, and gradients against central finite differences.

use burn::prelude::*;
use serde_json::Value;

use super::*;

const FIXTURE: &str = include_str!("fixture.json");

fn values(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().map_or(f32::NAN, |x| x as f32))
        .collect()
}

fn t2(v: Vec<f32>, groups: usize, device: &Device) -> Tensor<2> {
    let p = v.len() / groups;
    Tensor::from_data(TensorData::new(v, [groups, p]), device)
}

#[test]
fn matches_numpy_least_squares_on_four_groups() {
    let f: Value = serde_json::from_str(FIXTURE).unwrap();
    let device = Device::flex();
    let g = 4;
    let (loss, fitted) = ssi_l1(
        t2(values(&f["pred"]), g, &device),
        t2(values(&f["label"]), g, &device),
        t2(values(&f["valid"]), g, &device),
    )
    .expect("two groups are fitted");
    assert_eq!(fitted, f["fitted"].as_u64().unwrap() as usize);
    let (got, want) = (
        loss.into_scalar::<f32>() as f64,
        f["loss"].as_f64().unwrap(),
    );
    assert!((got - want).abs() < 1e-5 * want, "{got} vs numpy {want}");
}

#[test]
fn an_exact_affine_label_costs_nothing_and_degenerate_groups_give_none() {
    let device = Device::flex();
    let p: Vec<f32> = (0..32).map(|k| 0.1 + k as f32 / 40.0).collect();
    let g: Vec<f32> = p.iter().map(|x| 5.0 * x + 2.0).collect();
    let (loss, _) = ssi_l1(
        t2(p.clone(), 1, &device),
        t2(g.clone(), 1, &device),
        t2(vec![1.0; 32], 1, &device),
    )
    .unwrap();
    assert!(loss.into_scalar::<f32>().abs() < 1e-5);
    // Zero variance (prediction or label), too few valid pixels, nothing valid: no loss.
    for (pred, label, valid) in [
        (vec![0.3; 32], g.clone(), vec![1.0; 32]),
        (p.clone(), vec![1.5; 32], vec![1.0; 32]),
        (
            p.clone(),
            g.clone(),
            (0..32).map(|k| (k < 15) as u8 as f32).collect(),
        ),
        (p.clone(), vec![f32::NAN; 32], vec![0.0; 32]),
    ] {
        let got = ssi_l1(
            t2(pred, 1, &device),
            t2(label, 1, &device),
            t2(valid, 1, &device),
        );
        assert!(
            got.is_none(),
            "{:?}",
            got.map(|(l, n)| (l.into_scalar::<f32>(), n))
        );
    }
}

/// A room of constant ray length 2 m: on a face of odd size the centre pixel looks along the
/// axis (z = 2, disparity 0.5) and a corner pixel at (±1, ±1, 1)/√3 from the axis (z = 2/√3,
/// disparity √3/2); E2C of a constant is that constant.
#[test]
fn face_disparity_of_a_constant_depth_follows_the_face_axis() {
    let device = Device::flex();
    let n = 5;
    let faces = FaceDisparity::new(8, 16, n, &device);
    let d = faces.forward(Tensor::full([1, 1, 8, 16], 2.0, &device));
    assert_eq!(d.dims(), [1, 1, n, 6 * n]);
    let v = d.into_data().try_to_vec::<f32>().unwrap();
    for face in 0..6 {
        let at = |r: usize, c: usize| v[r * 6 * n + face * n + c];
        assert!(
            (at(2, 2) - 0.5).abs() < 1e-6,
            "face {face} centre {}",
            at(2, 2)
        );
        for (r, c) in [(0, 0), (0, 4), (4, 0), (4, 4)] {
            let want = 3f32.sqrt() / 2.0;
            assert!((at(r, c) - want).abs() < 1e-5, "face {face} ({r}, {c})");
        }
    }
}

#[test]
fn face_groups_are_batch_major_faces() {
    let device = Device::flex();
    let (b, n) = (2, 3);
    // Strip value: 10 · image + face.
    let data: Vec<f32> = (0..b * n * 6 * n)
        .map(|k| {
            let (i, col) = (k / (n * 6 * n), k % (6 * n));
            (10 * i + col / n) as f32
        })
        .collect();
    let groups = face_groups(Tensor::from_data(
        TensorData::new(data, [b, 1, n, 6 * n]),
        &device,
    ));
    assert_eq!(groups.dims(), [12, 9]);
    let v = groups.into_data().try_to_vec::<f32>().unwrap();
    for (row, chunk) in v.chunks_exact(9).enumerate() {
        let want = (10 * (row / 6) + row % 6) as f32;
        assert!(chunk.iter().all(|&x| x == want), "group {row}: {chunk:?}");
    }
}

/// Central finite differences of the whole pseudo loss (projection to faces, fit, L1) with
/// respect to the ERP depth, against autodiff, at pixels every face reads.
#[test]
fn gradient_through_the_projection_matches_finite_differences() {
    let ad = Device::flex().autodiff();
    let plain = Device::flex();
    let (h, w, n) = (8, 16, 5);
    let depth0: Vec<f32> = (0..h * w)
        .map(|k| 1.0 + 0.5 * ((k * 7919) % 97) as f32 / 97.0 + (k % w) as f32 / w as f32)
        .collect();
    let label: Vec<f32> = (0..6 * n * n)
        .map(|k| 0.2 + ((k * 31) % 17) as f32 / 17.0)
        .collect();
    let valid: Vec<f32> = (0..6 * n * n)
        .map(|k| if k % 11 == 5 { 0.0 } else { 1.0 })
        .collect();
    let strip = |v: &[f32], dev: &Device| {
        Tensor::<4>::from_data(TensorData::new(v.to_vec(), [1, 1, n, 6 * n]), dev)
    };
    let erp = |v: &[f32], dev: &Device| {
        Tensor::<4>::from_data(TensorData::new(v.to_vec(), [1, 1, h, w]), dev)
    };
    let faces_ad = FaceDisparity::new(h, w, n, &ad);
    let x = erp(&depth0, &ad).require_grad();
    let (loss, fitted) = pseudo_loss(
        x.clone(),
        strip(&label, &ad),
        strip(&valid, &ad),
        Some(&faces_ad),
    )
    .unwrap();
    // 25 pixels per face, two or three of them masked: every face is fitted.
    assert_eq!(fitted, 6);
    let grad = x
        .grad(&loss.backward())
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let faces = FaceDisparity::new(h, w, n, &plain);
    let f = |v: &[f32]| {
        let (l, _) = pseudo_loss(
            erp(v, &plain),
            strip(&label, &plain),
            strip(&valid, &plain),
            Some(&faces),
        )
        .unwrap();
        l.into_scalar::<f32>() as f64
    };
    let eps = 1e-2;
    let mut checked = 0;
    for k in 0..h * w {
        if grad[k] == 0.0 {
            continue;
        }
        let mut plus = depth0.clone();
        plus[k] += eps;
        let mut minus = depth0.clone();
        minus[k] -= eps;
        let fd = (f(&plus) - f(&minus)) / (2.0 * eps as f64);
        let tol = 2e-3 + 0.03 * fd.abs();
        assert!(
            (fd - grad[k] as f64).abs() < tol,
            "pixel {k}: fd {fd}, autodiff {}",
            grad[k]
        );
        checked += 1;
    }
    assert!(checked > 20, "only {checked} pixels have a gradient");
}

#[test]
fn erp_labels_are_one_group_per_image() {
    let device = Device::flex();
    let depth: Vec<f32> = (0..2 * 32).map(|k| 1.0 + (k % 32) as f32 / 10.0).collect();
    // Image 0's label is exactly affine in the disparity, image 1's is not fitted (constant).
    let mut label: Vec<f32> = depth[..32].iter().map(|d| 4.0 / d - 1.0).collect();
    label.extend([0.5; 32]);
    let t = |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [2, 1, 4, 8]), &device);
    let (loss, fitted) = pseudo_loss(t(depth), t(label), t(vec![1.0; 64]), None).unwrap();
    assert_eq!(fitted, 1);
    assert!(loss.into_scalar::<f32>().abs() < 1e-5);
}
