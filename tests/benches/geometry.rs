//! Geometry benchmarks: CPU e2c of a 512×1024 RGB panorama (map built once, as the data pipeline
//! does) and on-device C2E of the largest UniFuse feature level at 512×1024, `[1, 64, 128, 768]`.
//!
//! Run: `cargo xtask bench geometry` (= `cargo bench -p pano-tests --bench geometry`).

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::prelude::*;
use burn::tensor::Distribution;
use pano_geometry::tensor::Resampler;
use pano_geometry::{Image, Interp, SampleMap};

fn main() {
    let threads = rayon::current_num_threads();
    let (h, w) = (512, 1024);
    let img = Image::new(
        h,
        w,
        3,
        (0..h * w * 3).map(|k| (k % 251) as f32 / 250.0).collect(),
    );
    let build = common::median_secs(5, || {
        std::hint::black_box(SampleMap::e2c(h, w, h / 2, Interp::Bilinear));
    });
    let map = SampleMap::e2c(h, w, h / 2, Interp::Bilinear);
    let apply = common::median_secs(20, || {
        std::hint::black_box(map.apply(&img));
    });
    println!(
        "e2c 512x1024 RGB -> 6x256² ({threads} threads): apply {:.2} ms, map build {:.1} ms",
        apply * 1e3,
        build * 1e3
    );

    let device = Device::flex();
    let c2e = Resampler::c2e(128, 256, 512, &device);
    let x = Tensor::<4>::random([1, 64, 128, 768], Distribution::Normal(0.0, 1.0), &device);
    let fwd = common::median_secs(10, || {
        let y = c2e.forward(x.clone());
        std::hint::black_box(y.into_data());
    });
    println!(
        "c2e on flex [1,64,128,768] -> [1,64,256,512]: forward {:.1} ms",
        fwd * 1e3
    );

    let ad = device.autodiff();
    let c2e = Resampler::c2e(128, 256, 512, &ad);
    let xa = Tensor::<4>::random([1, 64, 128, 768], Distribution::Normal(0.0, 1.0), &ad);
    let bwd = common::median_secs(5, || {
        let x = xa.clone().require_grad();
        let grads = pano_train::backward(c2e.forward(x.clone()).sum()).expect("the device runs");
        std::hint::black_box(x.grad(&grads).map(|g| g.into_data()));
    });
    println!(
        "c2e on flex+autodiff, forward+backward: {:.1} ms",
        bwd * 1e3
    );
}
