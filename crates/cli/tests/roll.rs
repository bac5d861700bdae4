//! `pano predict --roll` and `--output-kind`: the half-turn blend makes the prediction follow a
//! half turn of the panorama (turning the input by half the width turns the output by as much,
//! which a single pass does not, its zero padding sitting at the image's borders); a disparity
//! output is written as depth 1/x.

use std::path::Path;

use burn::prelude::Device;
use pano_data::io::write_rgb;
use pano_data::npy::read_npy;
use pano_data::roll;
use pano_data::synthetic::Scene;
use pano_model::NetConfig;
use pano_model::weights::save_net;
use pano_testkit::temp_dir;

mod common;
use common::{pano, s, stderr};

/// Predict `room` and `turned` into `out` with `extra` flags; their depths, `turned`'s rolled
/// back by half a turn.
fn depths(ckpt: &Path, dir: &Path, out: &str, extra: &[&str]) -> (Vec<f32>, Vec<f32>) {
    let out = dir.join(out);
    let (room, turned) = (dir.join("room.png"), dir.join("turned.png"));
    let mut args = vec!["predict", "--checkpoint", s(ckpt), s(&room), s(&turned)];
    args.extend_from_slice(&["-o", s(&out), "--format", "npy"]);
    args.extend_from_slice(extra);
    let run = pano(&args);
    assert!(run.status.success(), "{}", stderr(&run));
    let a = read_npy(&out.join("room_depth.npy")).unwrap();
    let b = read_npy(&out.join("turned_depth.npy")).unwrap();
    (a.data, roll(&b, b.width / 2).data)
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn the_half_turn_blend_follows_a_half_turn_and_disparity_is_inverted() {
    let tmp = temp_dir("roll");
    let dir = tmp.path();
    let config = NetConfig::unifuse_resnet18().with_size(64);
    let device = Device::flex();
    device.seed(5);
    let ckpt = dir.join("unifuse.bpk");
    save_net(&config.init(&device).unwrap(), &config, None, &ckpt).unwrap();
    // At the network's size, so no resize meets the borders.
    let (rgb, _) = Scene::empty_room([4.0, 2.8, 5.0], [1.5, 1.4, 2.0]).render(64, 128);
    write_rgb(&dir.join("room.png"), &rgb).unwrap();
    write_rgb(&dir.join("turned.png"), &roll(&rgb, 64)).unwrap();

    let (a, b) = depths(&ckpt, dir, "plain", &[]);
    let single = max_diff(&a, &b);
    let (ra, rb) = depths(&ckpt, dir, "roll", &["--roll"]);
    let blended = max_diff(&ra, &rb);
    assert!(blended < 1e-3, "--roll: {blended} m");
    assert!(
        single > 10.0 * blended,
        "one pass: {single} m, --roll: {blended} m"
    );

    let (da, _) = depths(&ckpt, dir, "disparity", &["--output-kind", "disparity"]);
    for (d, x) in da.iter().zip(&a) {
        assert!((d * x - 1.0).abs() < 1e-5, "{d} · {x}");
    }
}
