//! Training throughput: forward + BerHu + backward + Adam for UniFuse R18 (CEE+SE) at 256×512,
//! batch 2, and at the reference's measured size (512×1024, batch 1), on every compiled CPU
//! backend (flex; ndarray with `--features ndarray`).
//!
//! Run: `cargo xtask bench train`.

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::Distribution;
use pano_model::NetConfig;
use pano_train::loss::berhu;
use pano_train::optim::OptimConfig;

fn bench(name: &str, device: Device, b: usize, h: usize) {
    let ad = device.autodiff();
    let w = 2 * h;
    let mut net = NetConfig::unifuse_resnet18()
        .with_size(h)
        .init(&ad)
        .expect("valid size");
    let mut optim = OptimConfig::default().init();
    let equi = Tensor::<4>::random([b, 3, h, w], Distribution::Normal(0.0, 1.0), &ad);
    let cube = Tensor::<4>::random([b, 3, h / 2, 3 * h], Distribution::Normal(0.0, 1.0), &ad);
    let gt = Tensor::<4>::random([b, 1, h, w], Distribution::Uniform(0.5, 8.0), &ad);
    let mask = gt.ones_like();
    let mut step = || {
        let loss = berhu(
            net.forward(equi.clone(), cube.clone()),
            gt.clone(),
            mask.clone(),
        )
        .expect("valid pixels");
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(1e-4, net.clone(), grads);
    };
    let secs = common::median_secs(3, &mut step);
    let mem = common::peak_rss_mib().map_or(String::new(), |m| format!(", peak RSS {m:.0} MiB"));
    println!(
        "{name:8} UniFuse R18 train step {b}x3x{h}x{w}: {secs:.2} s/step, {:.2} samples/s{mem}",
        b as f64 / secs
    );
}

fn main() {
    pano_kernels::keep_freed_memory(); // as the `pano` binary does
    for (b, h) in [(2, 256), (1, 512)] {
        bench("flex", Device::flex(), b, h);
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        bench("ndarray", Device::ndarray(), b, h);
    }
}
