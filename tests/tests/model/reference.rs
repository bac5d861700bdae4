//! End to end: the reference checkpoint `../shared/fixtures/unifuse_mv2_cat_256/model.pth`
//! (UniFuse, MobileNetV2, Concat fusion, 256×512; PyTorch zip serialisation with the plain
//! settings keys) reproduces the reference's `pred.npy` on `input_256.png`, as the fixture's
//! README prescribes: RGB / 255, ImageNet normalisation, cube strip from E2C in float.

use burn::prelude::*;
use pano_data::io::read_rgb;
use pano_data::{IMAGENET_MEAN, IMAGENET_STD};
use pano_model::weights::{load_net, read_reference_config};
use pano_model::{Backbone, FusionKind, NetConfig, NetKind};

use super::{max_abs_diff, read_npy, repo_root};

/// Tolerance of the README: "max abs difference under 1e-3 m".
const TOLERANCE_M: f32 = 1e-3;

#[test]
fn reference_checkpoint_reproduces_pred_npy() {
    let dir = repo_root().join("../shared/fixtures");
    let case = dir.join("unifuse_mv2_cat_256");
    if !pano_tests::shared_exists(&case.join("model.pth")) {
        return;
    }
    let device = Device::flex();
    let model_path = case.join("model.pth");
    let expected = NetConfig::new(NetKind::UniFuse, Backbone::MobileNetV2)
        .with_fusion(FusionKind::Cat)
        .with_se(false)
        .with_size(256);
    assert_eq!(read_reference_config(&model_path).unwrap(), expected);
    let (config, net) = load_net(&model_path, &device).unwrap();
    assert_eq!(config, expected);
    assert_eq!(net.trainable_params(), 6_042_609, "info.json's count");

    let rgb = read_rgb(&dir.join("input_256.png")).unwrap();
    assert_eq!([rgb.height, rgb.width], [256, 512]);
    let n = rgb.height * rgb.width;
    let mut chw = vec![0f32; 3 * n];
    for (p, px) in rgb.data.chunks_exact(3).enumerate() {
        for k in 0..3 {
            chw[k * n + p] = (px[k] - IMAGENET_MEAN[k]) / IMAGENET_STD[k];
        }
    }
    let equi = Tensor::<4>::from_data(TensorData::new(chw, [1, 3, 256, 512]), &device);
    let depth = net.forward_equi(equi);

    let (shape, want) = read_npy(&case.join("pred.npy"));
    assert_eq!(shape, [256, 512]);
    let want = Tensor::<4>::from_data(TensorData::new(want, [1, 1, 256, 512]), &device);
    let diff = max_abs_diff(depth, want);
    eprintln!("reference checkpoint: max |depth − pred.npy| = {diff:.3e} m");
    assert!(
        diff < TOLERANCE_M,
        "max abs difference {diff} m ≥ {TOLERANCE_M} m"
    );
}
