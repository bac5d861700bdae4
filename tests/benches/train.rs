//! Training throughput: forward + BerHu + backward + Adam for UniFuse R18 (CEE+SE) at 256×512,
//! batch 2, and at the reference's measured size (512×1024, batch 1), on every compiled CPU
//! backend (flex; ndarray with `--features ndarray`).
//!
//! Then Adam alone over UniFuse R18's parameters: pano's one-pass step and Burn's `Adam`
//! (same settings), alternating in one run.
//!
//! Run: `cargo xtask bench train`.

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use pano_model::NetConfig;
use pano_train::optim::OptimConfig;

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

/// One Adam step over UniFuse R18's parameters for each optimiser, alternating, the median of 5
/// after one step that creates the moments; the gradients (of a 64×128 forward) are not timed.
fn adam() {
    let device = Device::flex().autodiff();
    let config = NetConfig::unifuse_resnet18().with_size(64);
    let net = config.init(&device).expect("a valid size");
    let [equi, cube] = common::random_inputs(1, 64, &device);
    let grads_of = |net: &pano_model::DepthNet| {
        let loss = net.forward(equi.clone(), cube.clone()).sum();
        GradientsParams::from_grads(pano_train::backward(loss).expect("the device runs"), net)
    };
    let eps = OptimConfig::default().eps;
    let mut optims: [(&str, ModuleOptimizer); 2] = [
        ("pano", OptimConfig::default().init()),
        ("Burn", AdamConfig::new().with_epsilon(eps).init()),
    ];
    let mut times = [vec![], vec![]];
    let mut nets = [Some(net.clone()), Some(net)];
    for round in 0..6 {
        for (i, (_, optim)) in optims.iter_mut().enumerate() {
            // Owned, as `pano train` steps it, so that unshared parameters update in place.
            let net = nets[i].take().expect("a network");
            let grads = grads_of(&net);
            let start = std::time::Instant::now();
            nets[i] = Some(optim.step(1e-4, net, grads));
            if round > 0 {
                times[i].push(start.elapsed().as_secs_f64());
            }
        }
    }
    let [ours, burns] = times.map(common::median);
    println!(
        "flex     Adam step, UniFuse R18 parameters: {} {ours:.3} s, {} {burns:.3} s ({:.2}x)",
        optims[0].0,
        optims[1].0,
        ours / burns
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
    adam();
}
