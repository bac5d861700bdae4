//! Training throughput: forward + BerHu + backward + Adam for UniFuse R18 (CEE+SE) at 256×512,
//! batch 2, and at the reference's measured size (512×1024, batch 1), on every compiled CPU
//! backend (flex; ndarray with `--features ndarray`).
//!
//! Run: `cargo xtask bench train`.

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::prelude::*;
use pano_model::NetConfig;

fn bench(name: &str, device: Device, b: usize, h: usize) {
    let config = NetConfig::unifuse_resnet18().with_size(h);
    let mut step = common::TrainStep::new(&config, b, &device.autodiff());
    let secs = common::median_secs(3, || step.run());
    let mem = common::peak_rss_mib().map_or(String::new(), |m| format!(", peak RSS {m:.0} MiB"));
    println!(
        "{name:8} UniFuse R18 train step {b}x3x{h}x{w}: {secs:.2} s/step, {:.2} samples/s{mem}",
        b as f64 / secs,
        w = 2 * h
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
