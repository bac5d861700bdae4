//! Helpers shared by the benchmarks: timing (plain `std::time`, median of several runs), peak
//! memory, and the networks' inputs and training step as `cargo xtask train` runs them.
// Each bench includes this file as a module and uses part of it.
#![allow(dead_code)]

use std::time::Instant;

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::Distribution;
use pano_model::{DepthNet, NetConfig};
use pano_train::loss::berhu;
use pano_train::optim::OptimConfig;

/// Run `f` once to warm up, then `runs` times; return the median in seconds.
pub fn median_secs(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..runs)
            .map(|_| {
                let start = Instant::now();
                f();
                start.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// The median of `times` (the upper one of an even count).
pub fn median(mut times: Vec<f64>) -> f64 {
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// Peak resident memory of this process so far, in MiB (Linux `VmHWM`), if known.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Random network inputs for `b` samples of height `h`: the ERP image `[b, 3, h, 2h]` and the
/// cube strip `[b, 3, h/2, 3h]`, standard normal (the cube is not the E2C of the image: the
/// reference's data loader computes it outside the network, so its cost is not the network's).
pub fn random_inputs(b: usize, h: usize, device: &Device) -> [Tensor<4>; 2] {
    let normal = Distribution::Normal(0.0, 1.0);
    [
        Tensor::random([b, 3, h, 2 * h], normal, device),
        Tensor::random([b, 3, h / 2, 3 * h], normal, device),
    ]
}

/// One training step as `pano train` takes it: forward, BerHu, backward and Adam with the
/// reference's settings ([`OptimConfig::default`]), on random inputs drawn once (depth uniform
/// in [0.5, 8] m, every pixel valid).
pub struct TrainStep {
    /// Owned by the step while it runs, as `pano train` holds it, so that Adam can update
    /// unshared parameters in place.
    net: Option<DepthNet>,
    optim: ModuleOptimizer,
    lr: f64,
    inputs: [Tensor<4>; 2],
    gt: Tensor<4>,
    mask: Tensor<4>,
}

impl TrainStep {
    /// The network of `config` at batch `b` on `device`, which must be an autodiff device.
    pub fn new(config: &NetConfig, b: usize, device: &Device) -> Self {
        let h = config.height;
        let optim = OptimConfig::default();
        let gt = Tensor::random([b, 1, h, 2 * h], Distribution::Uniform(0.5, 8.0), device);
        Self {
            net: Some(config.init(device).expect("a valid size")),
            optim: optim.init(),
            lr: optim.lr,
            inputs: random_inputs(b, h, device),
            mask: gt.ones_like(),
            gt,
        }
    }

    /// Take one step.
    pub fn run(&mut self) {
        let [equi, cube] = self.inputs.clone();
        let net = self.net.take().expect("a network");
        let loss = berhu(net.forward(equi, cube), self.gt.clone(), self.mask.clone())
            .expect("valid pixels");
        let grads =
            GradientsParams::from_grads(pano_train::backward(loss).expect("the device runs"), &net);
        self.net = Some(self.optim.step(self.lr, net, grads));
    }
}
