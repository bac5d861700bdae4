//! CPU backend comparison on a UniFuse-sized conv stack: the ResNet-18 stem and one conv pair per
//! stage at 1×3×256×512 (the paper's 3D60/PanoSUNCG size), forward and forward+backward, on every
//! compiled CPU backend (flex always; ndarray with `--features ndarray`).
//!
//! Run: `cargo xtask bench backends` (adds `--features ndarray`; it builds Burn a second time).

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::activation::relu;

#[derive(Module, Debug)]
struct Stack {
    convs: Vec<Conv2d>,
    norms: Vec<BatchNorm>,
}

impl Stack {
    fn new(device: &Device) -> Self {
        // (in, out, kernel, stride): stem 7×7/2, then a strided 3×3 and a 3×3 per ResNet stage.
        let layers = [
            (3, 64, 7, 2),
            (64, 64, 3, 2),
            (64, 64, 3, 1),
            (64, 128, 3, 2),
            (128, 128, 3, 1),
            (128, 256, 3, 2),
            (256, 256, 3, 1),
            (256, 512, 3, 2),
            (512, 512, 3, 1),
        ];
        let convs = layers
            .iter()
            .map(|&(i, o, k, s)| {
                Conv2dConfig::new([i, o], [k, k])
                    .with_stride([s, s])
                    .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
                    .with_bias(false)
                    .init(device)
            })
            .collect();
        let norms = layers
            .iter()
            .map(|&(_, o, _, _)| BatchNormConfig::new(o).init(device))
            .collect();
        Self { convs, norms }
    }

    fn forward(&self, mut x: Tensor<4>) -> Tensor<4> {
        for (conv, norm) in self.convs.iter().zip(&self.norms) {
            x = relu(norm.forward(conv.forward(x)));
        }
        x
    }
}

fn bench(name: &str, device: Device) {
    let stack = Stack::new(&device).valid();
    let x = Tensor::<4>::random([1, 3, 256, 512], Distribution::Normal(0.0, 1.0), &device);
    let fwd = common::median_secs(3, || {
        std::hint::black_box(stack.forward(x.clone()).into_data());
    });
    let ad = device.autodiff();
    let stack = Stack::new(&ad);
    let x = Tensor::<4>::random([1, 3, 256, 512], Distribution::Normal(0.0, 1.0), &ad);
    let bwd = common::median_secs(3, || {
        let grads = pano_train::backward(stack.forward(x.clone()).mean()).expect("the device runs");
        std::hint::black_box(stack.convs[0].weight.grad(&grads).map(|g| g.into_data()));
    });
    println!("{name:8} conv stack 1x3x256x512: forward {fwd:.3} s, forward+backward {bwd:.3} s");
}

fn main() {
    bench("flex", Device::flex());
    #[cfg(feature = "ndarray")]
    #[allow(deprecated)]
    bench("ndarray", Device::ndarray());
}
