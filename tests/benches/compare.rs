//! pano's side of `cargo xtask bench compare`, which runs this binary and its PyTorch twin
//! `compare.py` (same interface) once per row, each in a process of its own, and prints the
//! table. Run it through xtask; by hand: `compare ROW` times one row and prints one JSON line
//! `{"row", "secs": {name: median seconds}, "peak_rss_mib", "threads"}`.
//!
//! Rows (every timing is the median of 3 runs after a warm-up run):
//! - `forward:NET:BxH`: `net.forward` of `NetConfig` `NET` (`unifuse` = UniFuse R18 CEE+SE,
//!   `equi` = Equi R18) in eval mode (a plain device) on `B×3×H×2H`; `secs.run`.
//! - `train:NET:BxH`: one training step as `pano train` takes it (forward, BerHu, backward,
//!   Adam); `secs.run`.
//! - `conv:N,C,H,W:O,K,S,P,BIAS`: a `K×K` convolution `C → O` with stride `S` and zero padding
//!   `P` (with a bias if `BIAS` is 1) on `N×C×H×W`: `secs.fwd` the forward, `secs.dx` the
//!   backward with only the input requiring a gradient, `secs.dw` with only the weight.
//! - `bn:N,C,H,W`: BatchNorm in training mode, forward and backward (input, γ, β); `secs.run`.
//! - `elu:N,C,H,W`: ELU, forward and backward; `secs.run`.
//!
//! The ops are called through `pano-kernels`, as the networks call them (module `ops`).
//! The backward timings start after the forward and end when the gradients exist; they
//! include Burn's autodiff bookkeeping, as in training.

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use std::hint::black_box;
use std::time::Instant;

use burn::nn::BatchNormConfig;
use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::ops::ConvOptions;
use pano_model::{Backbone, NetConfig};
use serde_json::{Value, json};

/// The ops of the per-op rows, one function each, called as the network calls them.
mod ops {
    use burn::nn::BatchNorm;
    use burn::prelude::*;
    use pano_kernels::BatchNormExt;

    pub use pano_kernels::{conv2d, elu};

    /// BatchNorm's forward (training or eval mode by the device, as in the network).
    pub fn batch_norm(bn: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
        bn.run(x)
    }
}

const RUNS: usize = 3;

fn network(name: &str, height: usize) -> NetConfig {
    match name {
        "unifuse" => NetConfig::unifuse(Backbone::ResNet18),
        "equi" => NetConfig::equi(Backbone::ResNet18),
        _ => panic!("unknown network `{name}` (unifuse or equi)"),
    }
    .with_size(height)
}

/// `"2x256"` → (2, 256).
fn batch_height(text: &str) -> (usize, usize) {
    let (b, h) = text.split_once('x').expect("BATCHxHEIGHT");
    (b.parse().expect("a batch"), h.parse().expect("a height"))
}

/// `"1,64,128,256"` → `[1, 64, 128, 256]`.
fn ints<const N: usize>(text: &str) -> [usize; N] {
    let v: Vec<usize> = text
        .split(',')
        .map(|s| s.parse().expect("an integer"))
        .collect();
    v.try_into()
        .unwrap_or_else(|_| panic!("`{text}` must be {N} integers"))
}

fn normal<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

fn forward_row(net: &str, b: usize, h: usize) -> Value {
    let device = Device::flex();
    let net = network(net, h).init(&device).expect("a valid size");
    let [equi, cube] = common::random_inputs(b, h, &device);
    let secs = common::median_secs(RUNS, || {
        black_box(net.forward(equi.clone(), cube.clone()).into_data());
    });
    json!({ "run": secs })
}

fn train_row(net: &str, b: usize, h: usize) -> Value {
    let mut step = common::TrainStep::new(&network(net, h), b, &Device::flex().autodiff());
    json!({ "run": common::median_secs(RUNS, || step.run()) })
}

/// The median time of `backward` on a fresh `forward` each run (the forward is not timed),
/// after a warm-up run.
fn backward_secs(
    mut forward: impl FnMut() -> Tensor<4>,
    mut backward: impl FnMut(Tensor<4>),
) -> f64 {
    let mut time = || {
        let y = forward();
        let start = Instant::now();
        backward(y);
        start.elapsed().as_secs_f64()
    };
    time();
    common::median((0..RUNS).map(|_| time()).collect())
}

fn conv_row(shape: [usize; 4], [out, k, stride, pad, bias]: [usize; 5]) -> Value {
    let [_, c, _, _] = shape;
    let options = ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1);
    // the tensors of the forward on a plain device, those of the backward on an autodiff one
    let tensors = |device: &Device| {
        let b = (bias == 1).then(|| normal([out], device));
        (normal(shape, device), normal([out, c, k, k], device), b)
    };
    let fwd = {
        let (x, w, b) = tensors(&Device::flex());
        common::median_secs(RUNS, || {
            black_box(ops::conv2d(
                x.clone(),
                w.clone(),
                b.clone(),
                options.clone(),
            ));
        })
    };
    let (x, w, b) = tensors(&Device::flex().autodiff());
    let conv = |x: Tensor<4>, w: Tensor<4>| ops::conv2d(x, w, b.clone(), options.clone());
    let dx = {
        let x = x.clone().require_grad();
        backward_secs(
            || conv(x.clone(), w.clone()),
            |y| {
                black_box(
                    x.grad(&pano_train::backward(y).expect("the device runs"))
                        .expect("a gradient of x"),
                );
            },
        )
    };
    let dw = {
        let w = w.require_grad();
        backward_secs(
            || conv(x.clone(), w.clone()),
            |y| {
                black_box(
                    w.grad(&pano_train::backward(y).expect("the device runs"))
                        .expect("a gradient of w"),
                );
            },
        )
    };
    json!({ "fwd": fwd, "dx": dx, "dw": dw })
}

/// Forward and backward of `op` on a normal `shape` input requiring a gradient.
fn fwd_bwd_row(shape: [usize; 4], device: &Device, op: impl Fn(Tensor<4>) -> Tensor<4>) -> Value {
    let x = normal(shape, device).require_grad();
    let secs = common::median_secs(RUNS, || {
        black_box(pano_train::backward(op(x.clone())).expect("the device runs"));
    });
    json!({ "run": secs })
}

fn run_row(row: &str) -> Value {
    let parts: Vec<&str> = row.split(':').collect();
    let ad = Device::flex().autodiff();
    match parts.as_slice() {
        ["forward", net, size] => {
            let (b, h) = batch_height(size);
            forward_row(net, b, h)
        }
        ["train", net, size] => {
            let (b, h) = batch_height(size);
            train_row(net, b, h)
        }
        ["conv", shape, conv] => conv_row(ints(shape), ints(conv)),
        ["bn", shape] => {
            let shape = ints(shape);
            let bn = BatchNormConfig::new(shape[1])
                .with_epsilon(1e-5)
                .with_momentum(0.1)
                .init(&ad);
            fwd_bwd_row(shape, &ad, |x| ops::batch_norm(&bn, x))
        }
        ["elu", shape] => fwd_bwd_row(ints(shape), &ad, ops::elu),
        _ => panic!("unknown row `{row}` (see the header of tests/benches/compare.rs)"),
    }
}

fn main() {
    pano_kernels::keep_freed_memory(); // as the `pano` binary does
    // `cargo bench` passes `--bench`; a row is the one argument that is not a flag.
    let rows: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let [row] = rows.as_slice() else {
        eprintln!("compare: run it through `cargo xtask bench compare` (it takes one row)");
        return;
    };
    let secs = run_row(row);
    let line = json!({
        "row": row,
        "secs": secs,
        "peak_rss_mib": common::peak_rss_mib(),
        "threads": rayon::current_num_threads(),
    });
    println!("{line}");
}
