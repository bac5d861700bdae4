//! Golden tests against the PyTorch fixtures of `tests/golden/` (see its README for how they
//! were made and the tolerances): one BasicBlock, one Bottleneck, both InvertedResidual kinds,
//! every fusion module, C2E, and tiny (64×128) Equi R18, UniFuse R18 CEE+SE and UniFuse MV2
//! Concat networks whose weights come from the README's formula. Every module's weights go
//! through `pano_model::weights`, the same import path as the reference checkpoints. Also the
//! networks' FLOP counts against `flops/flops.json`.

use burn::prelude::*;
use pano_geometry::tensor::Resampler;
use pano_geometry::{face_type, face_uv};
use pano_model::fusion::{FusionConfig, FusionKind};
use pano_model::mobilenet::InvertedResidualConfig;
use pano_model::resnet::{BlockConfig, BlockKind};
use pano_model::weights::{load_net, load_net_or_state_dict, load_state_dict, load_torch_module};
use pano_model::{Backbone, NetConfig, NetKind};
use pano_testkit::temp_dir;

use super::{
    Fixture, formula_state_dict, golden_path, max_abs_diff, write_plain_pth, write_safetensors,
};

/// Modules and C2E: README "Tolerances" (outputs are O(1)).
const MODULE_TOLERANCE: f32 = 1e-4;
/// Whole networks: README "Tolerances", in metres.
const NETWORK_TOLERANCE_M: f32 = 1e-3;

fn check<const D: usize>(case: &str, got: Tensor<D>, fixture: &Fixture, name: &str, tol: f32) {
    let want = fixture.tensor::<D>(name, &got.device());
    let diff = max_abs_diff(got, want);
    eprintln!("{case}: max |Burn − PyTorch| of {name} = {diff:.2e}");
    assert!(diff <= tol, "{case}: {name} differs by {diff} > {tol}");
}

/// Load the `weights.*` of a module fixture into `module` and return it with the fixture.
fn module_case<M: Module>(case: &str, module: M) -> (M, Fixture) {
    let path = golden_path(case, "fixture.safetensors");
    let module = load_torch_module(module, &path, "weights.").unwrap_or_else(|e| panic!("{e}"));
    (module, Fixture::read(&path))
}

#[test]
fn residual_blocks() {
    let device = Device::flex();
    let cases = [
        ("basic_block", BlockConfig::new(16, 32, 2)),
        (
            "bottleneck",
            BlockConfig::new(32, 8, 2).with_kind(BlockKind::Bottleneck),
        ),
    ];
    for (case, config) in cases {
        let (block, fx) = module_case(case, config.init(&device));
        let y = block.forward(fx.tensor("input.x", &device));
        check(case, y, &fx, "output.y", MODULE_TOLERANCE);
    }
}

#[test]
fn inverted_residuals() {
    let device = Device::flex();
    let cases = [
        (
            "inverted_residual_t6",
            InvertedResidualConfig::new(16, 16, 1, 6),
        ),
        (
            "inverted_residual_t1",
            InvertedResidualConfig::new(32, 16, 1, 1),
        ),
    ];
    for (case, config) in cases {
        let (block, fx) = module_case(case, config.init(&device));
        let y = block.forward(fx.tensor("input.x", &device));
        check(case, y, &fx, "output.y", MODULE_TOLERANCE);
    }
}

#[test]
fn fusion_modules() {
    let device = Device::flex();
    let cases = [
        ("cee_se", FusionKind::Cee, true),
        ("cee_nose", FusionKind::Cee, false),
        ("concat", FusionKind::Cat, false),
        ("biproj", FusionKind::BiProj, false),
    ];
    for (case, kind, se) in cases {
        let config = FusionConfig::new(kind, 32).with_se(se);
        let (fusion, fx) = module_case(case, config.init(&device));
        let y = fusion.forward(
            fx.tensor("input.equi", &device),
            fx.tensor("input.c2e", &device),
        );
        check(case, y, &fx, "output.y", MODULE_TOLERANCE);
    }
}

/// The on-device C2E the networks use, and the face-id and uv maps it is built from, against
/// the reference's 5-D `grid_sample` at the face sizes of the tiny networks and more.
#[test]
fn cube_to_equirect() {
    let device = Device::flex();
    let fx = Fixture::golden("c2e");
    for n in [1, 2, 4, 8] {
        let (h, w) = (2 * n, 4 * n);
        let c2e = Resampler::c2e(n, h, w, &device);
        let y = c2e.forward(fx.tensor(&format!("input.cube_fw{n}"), &device));
        check(
            "c2e",
            y,
            &fx,
            &format!("output.equi_fw{n}"),
            MODULE_TOLERANCE,
        );

        let tp = face_type(h, w);
        let ids: Vec<f32> = tp.iter().map(|f| f.index() as f32).collect();
        assert_eq!(
            ids,
            fx.values(&format!("output.face_id_fw{n}")).1,
            "face ids, fw {n}"
        );
        let grid = &fx.values(&format!("output.grid_fw{n}")).1;
        for (p, (u, v)) in face_uv(&tp, h, w).into_iter().enumerate() {
            let (gu, gv) = (grid[3 * p] as f64, grid[3 * p + 1] as f64);
            assert!(
                (u - gu).abs() < 1e-5 && (v - gv).abs() < 1e-5,
                "fw {n} pixel {p}: uv ({u}, {v}) vs ({gu}, {gv})"
            );
        }
    }
    let spec = Resampler::c2e(4, 8, 16, &device).forward(fx.tensor("input.cube_spec", &device));
    // Values up to 138: README asks for 1e-3 absolute here.
    check("c2e", spec, &fx, "output.equi_spec", 1e-3);
}

/// A tiny network of `case` with the formula weights, loaded through a temporary safetensors
/// state dict, against the PyTorch depth.
fn network_case(case: &str, config: NetConfig) {
    let device = Device::flex();
    let dir_tmp = temp_dir(case);
    let dir = dir_tmp.path().to_path_buf();
    let path = dir.join("state_dict.safetensors");
    write_safetensors(&path, &formula_state_dict(case));
    let net = config.with_size(64).init(&device).unwrap();
    let net = load_state_dict(net, &path).unwrap_or_else(|e| panic!("{e}"));
    let fx = Fixture::golden(case);
    let depth = net.forward(
        fx.tensor("input.equi", &device),
        fx.tensor("input.cube", &device),
    );
    check(case, depth, &fx, "output.depth", NETWORK_TOLERANCE_M);
}

#[test]
fn equi_resnet18_tiny() {
    network_case("equi_r18_tiny", NetConfig::equi(Backbone::ResNet18));
}

#[test]
fn unifuse_resnet18_cee_se_tiny() {
    network_case(
        "unifuse_r18_cee_se_tiny",
        NetConfig::new(NetKind::UniFuse, Backbone::ResNet18),
    );
}

/// A plain state dict in Depth Anywhere's layout (their `UniFuse.pth`: `torch.save` of the
/// reference network's `state_dict()`, `max_depth` and the C2E grids included, no settings)
/// predicts through pano as through PyTorch: the formula weights of the R18 CEE+SE case, at the
/// size a flag gives (64 here; their 512 by default).
#[test]
fn a_plain_state_dict_in_depth_anywheres_layout() {
    let case = "unifuse_r18_cee_se_tiny";
    let device = Device::flex();
    let dir_tmp = temp_dir("plain-pth");
    let path = dir_tmp.path().join("UniFuse.pth");
    let mut entries = formula_state_dict(case);
    entries.push(("max_depth".into(), vec![], vec![10.0]));
    entries.push((
        "projectors.0.sample_grid".into(),
        vec![1, 2, 4, 3],
        vec![0.25; 24],
    ));
    write_plain_pth(&path, &entries);
    // Not a reference checkpoint (no settings) ...
    let Err(err) = load_net(&path, &device) else {
        panic!("{} has no settings", path.display())
    };
    let err = err.to_string();
    assert!(err.contains("not a UniFuse reference checkpoint"), "{err}");
    // ... but a state dict for the network the caller names.
    let plain = NetConfig::unifuse_resnet18().with_size(64);
    let (config, net) =
        load_net_or_state_dict(&path, &device, &plain).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(config, plain);
    let fx = Fixture::golden(case);
    let depth = net.forward(
        fx.tensor("input.equi", &device),
        fx.tensor("input.cube", &device),
    );
    check(case, depth, &fx, "output.depth", NETWORK_TOLERANCE_M);
    // A state dict of another network is refused by key, naming the file.
    let wrong = NetConfig::unifuse_resnet18().with_size(64).with_se(false);
    let Err(err) = load_net_or_state_dict(&path, &device, &wrong) else {
        panic!("a state dict with SE loaded into a network without")
    };
    let err = err.to_string();
    assert!(
        err.contains("UniFuse.pth") && err.contains("selayer"),
        "{err}"
    );
}

#[test]
fn unifuse_mobilenetv2_cat_tiny() {
    network_case(
        "unifuse_mv2_cat_tiny",
        NetConfig::unifuse(Backbone::MobileNetV2)
            .with_fusion(FusionKind::Cat)
            .with_se(false),
    );
}

/// Relative tolerance of the FLOP counts (both sides count exactly; this only absorbs the
/// rounding of a sum of large f64 terms).
const FLOP_TOLERANCE: f64 = 1e-9;

/// `DepthNet::flops` (what `pano info` prints) against the forward FLOPs that PyTorch's
/// `torch.utils.flop_counter.FlopCounterMode` counts on the reference networks
/// (`tests/golden/flops/export.py` writes `flops.json`).
#[test]
fn flops_match_pytorchs_flop_counter() {
    let path = golden_path("flops", "flops.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let cases = doc["cases"].as_array().expect("`cases`: an array");
    assert!(!cases.is_empty(), "{}: no cases", path.display());
    let device = Device::flex();
    for case in cases {
        let text = |key: &str| {
            case[key]
                .as_str()
                .unwrap_or_else(|| panic!("{case}: no string `{key}`"))
        };
        let number = |key: &str| {
            case[key]
                .as_u64()
                .unwrap_or_else(|| panic!("{case}: no integer `{key}`"))
        };
        let net: NetKind = text("net").parse().unwrap_or_else(|e| panic!("{e}"));
        let backbone: Backbone = text("backbone").parse().unwrap_or_else(|e| panic!("{e}"));
        let mut config = NetConfig::new(net, backbone).with_size(number("height") as usize);
        if net == NetKind::UniFuse {
            let se = case["se"]
                .as_bool()
                .unwrap_or_else(|| panic!("{case}: no bool `se`"));
            config = config
                .with_fusion(text("fusion").parse().unwrap_or_else(|e| panic!("{e}")))
                .with_se(se);
        }
        let want = number("flops") as f64;
        let got = config.init(&device).unwrap().flops();
        eprintln!("{case}: Burn {got} FLOPs");
        assert!(
            (got - want).abs() <= FLOP_TOLERANCE * want,
            "{config:?}: {got} FLOPs, PyTorch {want}"
        );
    }
}
