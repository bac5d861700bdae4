//! Weight import: both PyTorch serialisations (legacy and zip, also with CUDA storage
//! locations) with the reference's extra non-tensor keys, torchvision ImageNet weights into the
//! encoders, and the errors for a truncated file, a missing key, a wrong shape and an unknown key.

use std::collections::BTreeMap;

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::prelude::*;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, bridge};
use pano_model::weights::{
    Encoders, WeightsError, key_table, load_imagenet, load_net, load_state_dict, load_torch_module,
    read_reference_config, trained_on,
};
use pano_model::{Backbone, DepthNet, NetConfig, NetKind};
use pano_testkit::temp_dir;

use super::{Entry, formula_state_dict, formula_value, golden_path, write_safetensors};

const CONTAINERS: [&str; 3] = ["legacy.pth", "legacy_cuda.pth", "zip.pth"];

/// The stem tensors of the `legacy_pth` files (`equi_encoder.conv1`, `equi_encoder.bn1`).
#[derive(Module, Debug)]
struct Stem {
    conv1: Conv2d,
    bn1: BatchNorm,
}

/// `values.json` of `legacy_pth`: key → flat values (tensors only).
fn legacy_values() -> BTreeMap<String, Vec<f32>> {
    let text = std::fs::read_to_string(golden_path("legacy_pth", "values.json")).unwrap();
    let all: BTreeMap<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    all.into_iter()
        .filter_map(|(k, v)| {
            let data = v.get("data")?.as_array()?.iter();
            Some((k, data.map(|x| x.as_f64().unwrap() as f32).collect()))
        })
        .collect()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn both_serializations_load_with_their_settings_and_values() {
    let device = Device::flex();
    let want = legacy_values();
    let expected = NetConfig::new(NetKind::UniFuse, Backbone::ResNet18).with_size(64);
    for file in CONTAINERS {
        let path = golden_path("legacy_pth", file);
        assert_eq!(read_reference_config(&path).unwrap(), expected, "{file}");
        // The plain value `dataset` of export.py's dict.
        assert_eq!(
            trained_on(&path).unwrap().as_deref(),
            Some("matterport3d"),
            "{file}"
        );
        let stem = Stem {
            conv1: Conv2dConfig::new([3, 4], [3, 3])
                .with_bias(false)
                .init(&device),
            bn1: BatchNormConfig::new(4).init(&device),
        };
        let stem =
            load_torch_module(stem, &path, "equi_encoder.").unwrap_or_else(|e| panic!("{e}"));
        let bn = &stem.bn1;
        let got = [
            ("conv1.weight", values(stem.conv1.weight.val())),
            ("bn1.weight", values(bn.gamma.val())),
            ("bn1.bias", values(bn.beta.val())),
            ("bn1.running_mean", values(bn.running_mean.value())),
            ("bn1.running_var", values(bn.running_var.value())),
        ];
        for (key, got) in got {
            assert_eq!(got, want[&format!("equi_encoder.{key}")], "{file}: {key}");
        }
        // The settings and skipped keys do not get in the way: the only complaint about this
        // miniature state dict in a full-size network is its first tensor's shape.
        match load_net(&path, &device) {
            Err(WeightsError::ShapeMismatch {
                key,
                expected,
                found,
                ..
            }) => {
                assert_eq!(key, "equi_encoder.conv1.weight", "{file}");
                assert_eq!((expected, found), (vec![64, 3, 7, 7], vec![4, 3, 3, 3]));
            }
            other => panic!("{file}: expected a shape mismatch, got {other:?}"),
        }
    }
}

#[test]
fn a_truncated_file_is_a_read_error_naming_it() {
    let dir_tmp = temp_dir("truncated");
    let dir = dir_tmp.path().to_path_buf();
    let device = Device::flex();
    for file in ["legacy.pth", "zip.pth"] {
        let bytes = std::fs::read(golden_path("legacy_pth", file)).unwrap();
        let path = dir.join(format!("truncated_{file}"));
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = load_net(&path, &device).unwrap_err();
        assert!(matches!(err, WeightsError::Read { .. }), "{file}: {err:?}");
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
    }
}

/// Load `entries` as a safetensors state dict into a fresh tiny Equi R18.
fn load_equi_r18(name: &str, entries: &[Entry]) -> Result<DepthNet, WeightsError> {
    let dir_tmp = temp_dir(name);
    let dir = dir_tmp.path().to_path_buf();
    let path = dir.join("state_dict.safetensors");
    write_safetensors(&path, entries);
    let net = NetConfig::equi(Backbone::ResNet18)
        .with_size(64)
        .init(&Device::flex())
        .unwrap();
    load_state_dict(net, &path)
}

#[test]
fn state_dict_errors_name_the_key_and_shapes() {
    let good = formula_state_dict("equi_r18_tiny");

    // The reference's constants are skipped.
    let mut with_constants = good.clone();
    with_constants.push(("max_depth".into(), vec![], vec![10.0]));
    with_constants.push((
        "projectors.0.sample_grid".into(),
        vec![1, 1, 2, 4, 3],
        vec![0.0; 24],
    ));
    with_constants.push((
        "equi_encoder.bn1.num_batches_tracked".into(),
        vec![],
        vec![7.0],
    ));
    assert!(load_equi_r18("constants", &with_constants).is_ok());

    let missing_key = "equi_decoder.3.conv.conv.bias";
    let missing: Vec<Entry> = good
        .iter()
        .filter(|e| e.0 != missing_key)
        .cloned()
        .collect();
    let err = load_equi_r18("missing", &missing).unwrap_err();
    assert!(
        matches!(&err, WeightsError::MissingKey { key, expected, .. }
            if key == missing_key && expected == &[128]),
        "{err:?}"
    );

    let wrong_key = "equi_encoder.layer2.0.conv1.weight";
    let wrong: Vec<Entry> = good
        .iter()
        .map(|(k, s, v)| {
            if k == wrong_key {
                (k.clone(), vec![128, 64, 1, 1], v[..128 * 64].to_vec())
            } else {
                (k.clone(), s.clone(), v.clone())
            }
        })
        .collect();
    let err = load_equi_r18("wrong_shape", &wrong).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(&err, WeightsError::ShapeMismatch { key, expected, found, .. }
            if key == wrong_key && expected == &[128, 64, 3, 3] && found == &[128, 64, 1, 1]),
        "{err:?}"
    );
    assert!(message.contains("[128, 64, 3, 3]") && message.contains("[128, 64, 1, 1]"));

    // A key of another architecture (UniFuse has 16 decoder entries, Equi 11).
    let mut extra = good.clone();
    extra.push(("equi_decoder.15.conv.bias".into(), vec![1], vec![0.0]));
    let err = load_equi_r18("extra", &extra).unwrap_err();
    assert!(
        matches!(&err, WeightsError::UnexpectedKey { key, .. } if key == "equi_decoder.15.conv.bias"),
        "{err:?}"
    );
}

/// A torchvision ResNet-18 state dict (the Equi encoder's keys without `equi_encoder.`, plus a
/// classifier) loads into both UniFuse encoders, value for value; into a MobileNetV2 it fails.
#[test]
fn imagenet_weights_go_into_the_chosen_encoders() {
    let device = Device::flex();
    let mut torchvision: Vec<Entry> = formula_state_dict("equi_r18_tiny")
        .into_iter()
        .filter_map(|(k, s, _)| {
            let k = k.strip_prefix("equi_encoder.")?.to_string();
            let v = formula_value(&k, &s);
            Some((k, s, v))
        })
        .collect();
    torchvision.push(("fc.weight".into(), vec![10, 512], vec![0.5; 5120]));
    torchvision.push(("fc.bias".into(), vec![10], vec![0.5; 10]));
    let dir_tmp = temp_dir("imagenet");
    let dir = dir_tmp.path().to_path_buf();
    let path = dir.join("resnet18.safetensors");
    write_safetensors(&path, &torchvision);
    let want: BTreeMap<&str, &Vec<f32>> = torchvision
        .iter()
        .map(|(k, _, v)| (k.as_str(), v))
        .collect();

    let config = NetConfig::unifuse(Backbone::ResNet18).with_size(64);
    for which in [Encoders::All, Encoders::Cube] {
        let net = load_imagenet(config.init(&device).unwrap(), &path, which).unwrap();
        let collected = net.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true);
        let (collected, _) = key_table(Some(NetKind::UniFuse)).remap(collected);
        let mut checked = 0;
        for t in collected {
            for (prefix, loaded) in [
                ("equi_encoder.", which == Encoders::All),
                ("cube_encoder.", true),
            ] {
                let Some(key) = t.name.strip_prefix(prefix) else {
                    continue;
                };
                let got = bridge::to_data(&t).unwrap().try_to_vec::<f32>().unwrap();
                let same = &got == want[key];
                assert_eq!(same, loaded, "{which:?} {prefix}{key}");
                checked += 1;
            }
        }
        assert_eq!(
            checked,
            2 * (want.len() - 2),
            "every encoder tensor was seen"
        );
    }

    let mobilenet = NetConfig::equi(Backbone::MobileNetV2).with_size(64);
    let err = load_imagenet(mobilenet.init(&device).unwrap(), &path, Encoders::All).unwrap_err();
    assert!(
        matches!(&err, WeightsError::MissingKey { key, .. } if key == "features.0.0.weight"),
        "{err:?}"
    );
}
