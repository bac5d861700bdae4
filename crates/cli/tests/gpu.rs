//! The GPU suite: the same computations on a GPU backend and on flex (the CPU reference), from
//! the same host-drawn weights and inputs. Built only with `--features wgpu` or `cuda`; run by
//! `cargo xtask test-wgpu` (wgpu, e.g. on lavapipe) and by the `gpu-check` script (cuda and
//! wgpu on an NVIDIA machine). `PANO_GPU_BACKEND` (`wgpu` or `cuda`, default `wgpu`) picks the
//! backend. Every figure is printed as `parity <what>: <relative error>` for the record.
//!
//! Relative errors are `max |gpu − flex| / max |flex|` over a tensor, so they are measured
//! against the tensor's scale, not per element.
//!
//! The ignored test `timing` is the `gpu-check` script's pano side of the timings (one binary
//! travels to the GPU machine for both): `PANO_BENCH_ROW=forward:unifuse:BxH` (inference) or
//! `train:unifuse:BxH` (forward, BerHu, backward, Adam, as `pano train` steps) times UniFuse
//! R18 CEE+SE on random inputs, once to warm up (kernel compilation, autotuning) and then
//! `RUNS` times, synchronising the device after each, and prints one JSON line with the median,
//! the twin of `tests/benches/compare.py ROW` with `PANO_BENCH_DEVICE=cuda`.
#![cfg(any(feature = "wgpu", feature = "cuda"))]

mod common;

use std::path::Path;
use std::process::Output;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use pano_data::{Batch, CubeStrip, HostBatch, Rng, Split, Targets};
use pano_geometry::tensor::Resampler;
use pano_model::{Backbone, DepthNet, ErpPadding, FusionKind, NetConfig, NetKind};
use pano_testkit::temp_dir;
use pano_train::backward;
use pano_train::config::ExperimentConfig;
use pano_train::loaders::loader;
use pano_train::shard::ShardedLoss;
use pano_train::start::init_net;

use common::s;

/// The backend under test, as named on `pano`'s command line.
fn backend() -> String {
    std::env::var("PANO_GPU_BACKEND").unwrap_or_else(|_| "wgpu".into())
}

fn gpu() -> Device {
    match backend().as_str() {
        #[cfg(feature = "wgpu")]
        "wgpu" => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        #[cfg(feature = "cuda")]
        "cuda" => Device::cuda(0),
        other => panic!("PANO_GPU_BACKEND={other} is not a GPU backend of this build"),
    }
}

fn host(t: &Tensor<4>) -> Vec<f32> {
    t.clone()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap()
}

/// `max |a − b| / max |b|`.
fn rel(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f64, |m, &x| m.max((x as f64).abs()));
    let err = a
        .iter()
        .zip(b)
        .fold(0f64, |m, (&x, &y)| m.max((x as f64 - y as f64).abs()));
    err / scale.max(f64::MIN_POSITIVE)
}

fn report(what: &str, err: f64, limit: f64) {
    report_all(&[(what.to_string(), err)], limit);
}

/// A uniform source on the host (the weights of every test network).
fn source(seed: u64) -> impl FnMut() -> f64 {
    let mut rng = Rng::new(&[seed]);
    move || rng.uniform()
}

/// A host tensor of standard normal numbers.
fn normal(shape: [usize; 4], seed: u64, device: &Device) -> Tensor<4> {
    let mut rng = Rng::new(&[seed, 1]);
    let n = shape.iter().product();
    let values: Vec<f32> = (0..n)
        .map(|_| {
            let (u, v) = (1.0 - rng.uniform(), rng.uniform());
            ((-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()) as f32
        })
        .collect();
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Every float parameter's values, in visiting order.
fn weights(net: &DepthNet) -> Vec<Vec<f32>> {
    struct Values(Vec<Vec<f32>>);
    impl ModuleVisitor for Values {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            self.0.push(data.try_into_vec::<f32>().unwrap());
        }
    }
    let mut v = Values(Vec::new());
    net.visit(&mut v);
    v.0
}

/// Every float parameter's gradient (empty where it has none), in visiting order.
fn gradients<M: Module>(net: &M, grads: &GradientsParams) -> Vec<Vec<f32>> {
    struct Grads<'a>(&'a GradientsParams, Vec<Vec<f32>>);
    impl ModuleVisitor for Grads<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let g = self.0.get::<D>(param.id).map_or_else(Vec::new, |g| {
                g.into_data()
                    .convert::<f32>()
                    .try_into_vec::<f32>()
                    .unwrap()
            });
            self.1.push(g);
        }
    }
    let mut v = Grads(grads, Vec::new());
    net.visit(&mut v);
    v.1
}

fn tiny(net: NetKind, backbone: Backbone, fusion: FusionKind) -> NetConfig {
    NetConfig::new(net, backbone)
        .with_fusion(fusion)
        .with_size(64)
}

/// The forward pass of one network on `device` against flex, from the same host-drawn weights
/// (bit-identical after upload) and input.
fn forward_parity(device: &Device, config: &NetConfig, name: &str) {
    let flex = Device::flex();
    let a = config.init_drawn(&flex, &mut source(1)).unwrap();
    let b = config.init_drawn(device, &mut source(1)).unwrap();
    assert!(
        weights(&a) == weights(&b),
        "{name}: the same source gave other weights"
    );
    let equi = |d: &Device| normal([1, 3, 64, 128], 2, d);
    let (ya, yb) = (a.forward_equi(equi(&flex)), b.forward_equi(equi(device)));
    report(
        &format!("forward {name}"),
        rel(&host(&yb), &host(&ya)),
        1e-4,
    );
}

#[test]
fn forward_matches_flex() {
    let device = gpu();
    let nets = [
        (
            tiny(NetKind::UniFuse, Backbone::ResNet18, FusionKind::Cee),
            "UniFuse R18 CEE+SE",
        ),
        (
            tiny(NetKind::UniFuse, Backbone::MobileNetV2, FusionKind::BiProj),
            "UniFuse MV2 BiProj",
        ),
        (
            tiny(NetKind::Equi, Backbone::ResNet18, FusionKind::Cee),
            "Equi R18",
        ),
        (
            NetConfig {
                erp_padding: ErpPadding::Circular,
                ..tiny(NetKind::UniFuse, Backbone::ResNet18, FusionKind::Cee)
            },
            "UniFuse R18 CEE+SE, circular ERP padding",
        ),
    ];
    for (config, name) in &nets {
        forward_parity(&device, config, name);
    }
}

/// The tiny training config: UniFuse R18 CEE+SE at 64×128, batch 2, synthetic rooms.
fn train_config() -> ExperimentConfig {
    train_config_at(64)
}

/// The tiny training config at `h`×2`h`.
fn train_config_at(h: usize) -> ExperimentConfig {
    let mut cfg: ExperimentConfig =
        serde_json::from_str(include_str!("../../../configs/synthetic.json")).unwrap();
    cfg.data.synthetic = [20, 2, 2].into();
    cfg.data.workers = 1;
    cfg.batch_size = 2;
    cfg.model = cfg.model.with_size(h);
    cfg
}

/// Training batches made on the CPU, so both backends see the same numbers.
fn batches(cfg: &ExperimentConfig, n: usize) -> Vec<Batch> {
    loader(cfg, Split::Train, &Device::flex(), CubeStrip::default())
        .unwrap()
        .epoch(1)
        .take(n)
        .map(|b| b.unwrap())
        .collect()
}

fn to_device(b: &Batch, device: &Device) -> Batch {
    let m = |t: &Tensor<4>| t.clone().to_device(device);
    Batch {
        equi: m(&b.equi),
        cube: m(&b.cube),
        targets: b.targets.as_ref().map(|t| Targets {
            depth: m(&t.depth),
            mask: m(&t.mask),
        }),
        indices: b.indices.clone(),
        host: b.host.clone(),
    }
}

/// Print the three parameters whose gradients disagree most (`gpu` against `flex`, visiting
/// order), for the record.
fn print_worst_parameters(gpu: &[Vec<f32>], flex: &[Vec<f32>]) {
    let mut errors: Vec<(f64, usize)> = gpu
        .iter()
        .zip(flex)
        .enumerate()
        .filter(|(_, (_, y))| y.iter().any(|&v| v != 0.0))
        .map(|(i, (x, y))| (rel(x, y), i))
        .collect();
    errors.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(err, i) in errors.iter().take(3) {
        let scale = flex[i].iter().fold(0f32, |m, v| m.max(v.abs()));
        eprintln!(
            "gradient of parameter {i} ({} values, flex's largest {scale:.3e}): {err:.2e}",
            flex[i].len()
        );
    }
}

/// The largest relative error over parameters (each against its own scale), skipping the
/// parameters whose reference is empty or all zero.
fn worst(a: &[Vec<f32>], b: &[Vec<f32>]) -> f64 {
    a.iter()
        .zip(b)
        .filter(|(_, y)| y.iter().any(|&v| v != 0.0))
        .map(|(x, y)| rel(x, y))
        .fold(0.0, f64::max)
}

/// One training step at `h`×2`h` on `device` against flex: the loss, every parameter's gradient
/// and Adam's update, then `steps` − 1 more steps' losses.
fn step_parity(device: &Device, h: usize, steps: usize) {
    let cfg = train_config_at(h);
    let (fa, ga) = (Device::flex().autodiff(), device.clone().autodiff());
    let batches = batches(&cfg, steps);
    let (mut na, mut nb) = (init_net(&cfg, &fa).unwrap(), init_net(&cfg, &ga).unwrap());
    let (mut oa, mut ob) = (cfg.optim.init(), cfg.optim.init());
    let lr = cfg.optim.lr;
    let mut losses = (Vec::new(), Vec::new());
    for (k, batch) in batches.iter().enumerate() {
        let la = ShardedLoss::new(&na, &to_device(batch, &fa), std::slice::from_ref(&fa)).unwrap();
        let lb = ShardedLoss::new(&nb, &to_device(batch, &ga), std::slice::from_ref(&ga)).unwrap();
        losses.0.push(la.value() as f32);
        losses.1.push(lb.value() as f32);
        let (gra, grb) = (la.grads(&na), lb.grads(&nb));
        if k > 0 {
            na = oa.step(lr, na, gra);
            nb = ob.step(lr, nb, grb);
            continue;
        }
        let (before_a, before_b) = (weights(&na), weights(&nb));
        let (ga_host, gb_host) = (gradients(&na, &gra), gradients(&nb, &grb));
        print_worst_parameters(&gb_host, &ga_host);
        let at = format!("at 2×3×{h}×{}", 2 * h);
        report(
            &format!("first step loss {at}"),
            rel(&losses.1, &losses.0),
            1e-3,
        );
        report(
            &format!("first step gradients {at} (worst parameter)"),
            worst(&gb_host, &ga_host),
            1e-3,
        );
        na = oa.step(lr, na, gra);
        nb = ob.step(lr, nb, grb);
        // Adam's first update is lr·g/(|g| + ε): its relative change is ε/(|g| + ε) times the
        // gradient's own, so near ε it passes on a gradient's rounding whole (at |g| = ε, half of
        // it). Compare it where it is ±lr to within 1e-3 of lr, |g| ≥ 1e3·ε, and where flex's
        // gradient is above 1e-3 of the parameter's largest (below, its sign is rounding noise
        // on either backend).
        let eps = cfg.optim.eps;
        let update = |after: Vec<Vec<f32>>, before: &[Vec<f32>], grads: &[Vec<f32>]| {
            after
                .iter()
                .zip(before)
                .zip(grads)
                .map(|((w1, w0), g)| {
                    let largest = g.iter().fold(0f32, |m, x| m.max(x.abs()));
                    let big = (largest * 1e-3).max(1e3 * eps);
                    w1.iter()
                        .zip(w0)
                        .zip(g.iter().chain(std::iter::repeat(&0.0)))
                        .map(|((a, b), g)| if g.abs() > big { a - b } else { 0.0 })
                        .collect::<Vec<f32>>()
                })
                .collect::<Vec<_>>()
        };
        let ua = update(weights(&na), &before_a, &ga_host);
        let ub = update(weights(&nb), &before_b, &ga_host);
        report(
            &format!("first Adam update {at} (worst parameter)"),
            worst(&ub, &ua),
            1e-3,
        );
    }
    for (k, (a, b)) in losses.0.iter().zip(&losses.1).enumerate() {
        eprintln!("step {} loss: flex {a:.6}, {} {b:.6}", k + 1, backend());
    }
    report(
        &format!("{steps} steps' losses at 2×3×{h}×{} (worst step)", 2 * h),
        losses
            .0
            .iter()
            .zip(&losses.1)
            .map(|(a, b)| ((a - b) / a).abs() as f64)
            .fold(0.0, f64::max),
        1e-3,
    );
}

#[test]
fn training_steps_match_flex() {
    step_parity(&gpu(), 64, 10);
}

/// The training step at 128×256, where stock lavapipe's loop limit made the bias and weight
/// gradients wrong (the long row sums and the wide weight gradient below).
#[test]
fn training_step_at_128x256_matches_flex() {
    step_parity(&gpu(), 128, 1);
}

/// The C2E resampler of UniFuse's finest level at 64×128 (faces of 16 onto 32×64), forward and
/// the gradient of its input.
#[test]
fn c2e_resampler_forward_and_backward() {
    let run = |device: &Device| {
        let device = device.clone().autodiff();
        let c2e = Resampler::c2e(16, 32, 64, &device);
        let x = normal([2, 8, 16, 96], 4, &device).require_grad();
        let y = c2e.forward(x.clone());
        let w = normal([2, 8, 32, 64], 5, &device);
        let grads = backward((y.clone() * w).sum()).unwrap();
        let dx = x.grad(&grads).unwrap();
        (host(&y), host(&dx))
    };
    let ((ya, da), (yb, db)) = (run(&Device::flex()), run(&gpu()));
    report("C2E forward", rel(&yb, &ya), 1e-5);
    report("C2E backward (input gradient)", rel(&db, &da), 1e-5);
}

/// Print every figure, then check them all against `limit`.
fn report_all(figures: &[(String, f64)], limit: f64) {
    for (what, err) in figures {
        eprintln!(
            "parity {what} ({}): {err:.2e} (limit {limit:.0e})",
            backend()
        );
    }
    let failed: Vec<&str> = figures
        .iter()
        .filter(|(_, err)| err.is_nan() || *err > limit)
        .map(|(what, _)| what.as_str())
        .collect();
    assert!(failed.is_empty(), "over {limit:e}: {failed:?}");
}

/// Every leaf parameter is materialised (Burn initialises lazily), so that `fork` moves these
/// values rather than drawing new ones on the other device.
fn materialise<M: Module>(module: &M) {
    struct Touch;
    impl ModuleVisitor for Touch {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let _ = param.val();
        }
    }
    module.visit(&mut Touch);
}

/// Sums of 16 rows of 65 024 to 10⁶ values, as the bias gradient of a convolution reduces
/// (Burn sums `N·H·W` values per channel; 65 536 at batch 2 × 128 × 256), against f64 sums on
/// the host. On stock lavapipe the rows of 65 536 values and more are short (the loop limit,
/// doc/gpu.md).
#[test]
fn long_row_sums_match_the_host() {
    let device = gpu();
    let figures: Vec<(String, f64)> = [65_024usize, 65_536, 70_000, 1_000_000]
        .into_iter()
        .map(|len| {
            let t = normal([1, 1, 16, len], 50, &device);
            let want: Vec<f32> = host(&t)
                .chunks(len)
                .map(|row| row.iter().map(|&v| v as f64).sum::<f64>() as f32)
                .collect();
            let got = host(&t.sum_dim(3).reshape([1, 1, 1, 16]));
            (format!("sums of 16 rows of {len}"), rel(&got, &want))
        })
        .collect();
    report_all(&figures, 1e-5);
}

/// The loop-limit probe: each of 16 rows of ones must sum to its length exactly (f32 counts
/// exactly up to 2²⁴). On stock lavapipe, which ends a shader's loops after 65 535 passes, the
/// reduction folds 4 rows per invocation, so only every fourth row (3, 7, 11, 15) is short; the
/// short rows are printed.
#[test]
fn row_sums_of_ones_are_exact() {
    let device = gpu();
    let mut short = Vec::new();
    for len in [65_536usize, 70_000, 1_000_000] {
        let sums = host(
            &Tensor::<4>::ones([1, 1, 16, len], &device)
                .sum_dim(3)
                .reshape([1, 1, 1, 16]),
        );
        let rows: Vec<String> = sums
            .iter()
            .enumerate()
            .filter(|&(_, &v)| v != len as f32)
            .map(|(row, &v)| format!("row {row}: {v} ({:.2e} short)", 1.0 - v as f64 / len as f64))
            .collect();
        eprintln!(
            "parity row sums of ones, 16 rows of {len} ({}): {}",
            backend(),
            if rows.is_empty() {
                "all exact".to_string()
            } else {
                rows.join(", ")
            }
        );
        if !rows.is_empty() {
            short.push(len);
        }
    }
    assert!(
        short.is_empty(),
        "rows of {short:?} ones are not summed exactly"
    );
}

/// The weight-gradient probe: a 3×3 convolution (padding 1) of `x = 1` with `dy = 1` at
/// 2×16×128×256. Each weight's gradient is the count of its tap's in-bounds positions,
/// `N·(H − |ky − 1|)·(W − |kx − 1|)` (exact in f32). On stock lavapipe Burn's fallback
/// (a direct convolution with the whole 128×256 output gradient as its kernel, ~98 600 loop
/// passes per invocation) drops about a third of the taps.
#[test]
fn weight_gradient_of_ones_counts_the_taps() {
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    let (n, c, h, w) = (2usize, 16usize, 128usize, 256usize);
    let device = gpu().autodiff();
    let x = Tensor::<4>::ones([n, c, h, w], &device);
    let weight = Tensor::<4>::ones([c, c, 3, 3], &device).require_grad();
    let y = conv2d(
        x,
        weight.clone(),
        None,
        ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
    );
    let grads = backward(y.sum()).unwrap();
    let got = host(&weight.grad(&grads).unwrap());
    let want: Vec<f32> = (0..c * c)
        .flat_map(|_| {
            (0..9).map(move |tap: usize| {
                let (ky, kx) = (tap / 3, tap % 3);
                (n * (h - ky.abs_diff(1)) * (w - kx.abs_diff(1))) as f32
            })
        })
        .collect();
    let wrong = got.iter().zip(&want).filter(|(a, b)| a != b).count();
    report(
        &format!(
            "3×3 weight gradient of ones on {n}×{c}×{h}×{w} ({wrong} of {} wrong)",
            want.len()
        ),
        rel(&got, &want),
        0.0,
    );
}

/// Both gradients of the decoder's full-resolution 3×3 convolutions (16 → 16 and 16 → 1) at
/// batch 2 × 64 × 128 and × 128 × 256 against flex. On stock lavapipe the weight gradient at
/// 128 × 256 (where Burn's wgpu autotuner picks its fallback, a direct convolution of the input
/// by the output gradient) is 50–90 % off; the input gradient agrees.
#[test]
fn wide_convolution_gradients_match_flex() {
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    let mut figures = Vec::new();
    for (k, (h, co)) in [(64usize, 16usize), (128, 16), (128, 1)]
        .into_iter()
        .enumerate()
    {
        let run = |device: &Device| {
            let device = device.clone().autodiff();
            let seed = 10 * k as u64;
            let x = normal([2, 16, h, 2 * h], seed + 1, &device).require_grad();
            let w = (normal([co, 16, 3, 3], seed + 2, &device) * 0.1).require_grad();
            let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
            let y = conv2d(x.clone(), w.clone(), None, options);
            let r = normal(y.dims(), seed + 3, &device);
            let grads = backward((y * r).sum()).unwrap();
            (
                host(&x.grad(&grads).unwrap()),
                host(&w.grad(&grads).unwrap()),
            )
        };
        let (a, b) = (run(&Device::flex()), run(&gpu()));
        let what = format!("3×3 conv 16→{co} on 2×16×{h}×{}", 2 * h);
        figures.push((format!("{what}, input gradient"), rel(&b.0, &a.0)));
        figures.push((format!("{what}, weight gradient"), rel(&b.1, &a.1)));
    }
    report_all(&figures, 1e-4);
}

/// The decoder's output and every gradient (its parameters' and its five inputs') against flex,
/// from the same weights and inputs, with nothing read between the forward and the backward
/// pass. On lavapipe (stock and exact), with Burn's wgpu kernel fusion (on by default), a plain
/// `loss.backward()` there leaves everything but the first few output values wrong; the device
/// sync of [`pano_train::backward`] makes all agree to 1e-6 (doc/gpu.md): this test fails if
/// that sync is taken out.
#[test]
fn decoder_forward_and_backward_queued_together_match_flex() {
    use pano_model::decoder::DecoderConfig;
    let channels = [64usize, 64, 128, 256, 512];
    let flex = Device::flex().autodiff();
    let decoder = DecoderConfig::new(channels).init(&flex);
    materialise(&decoder);
    let run = |device: &Device| {
        let decoder = decoder.clone().fork(device);
        let features: [Tensor<4>; 5] = std::array::from_fn(|k| {
            normal([2, channels[k], 32 >> k, 64 >> k], 80 + k as u64, device).require_grad()
        });
        let y = decoder.forward(features.clone());
        let r = normal(y.dims(), 90, device);
        let grads = backward((y.clone() * r).sum()).unwrap();
        let inputs: Vec<Vec<f32>> = features
            .iter()
            .map(|f| host(&f.grad(&grads).unwrap()))
            .collect();
        let params = GradientsParams::from_grads(grads, &decoder);
        (host(&y), inputs, gradients(&decoder, &params))
    };
    let (a, b) = (run(&flex), run(&gpu().autodiff()));
    report_all(
        &[
            ("decoder output".into(), rel(&b.0, &a.0)),
            ("decoder, input gradients (worst)".into(), worst(&b.1, &a.1)),
            (
                "decoder, parameter gradients (worst)".into(),
                worst(&b.2, &a.2),
            ),
        ],
        1e-4,
    );
}

/// Every parameter gradient of a ResNet-18 encoder (no fusion, no decoder: a loss on its five
/// features) against flex: the cube branch's at 64 × 128 (12 faces of 32 × 32) and the
/// equirectangular branch's, 10 times over on the GPU. On stock lavapipe, with a plain
/// `loss.backward()`, the features agreed to 1e-5 while the parameter gradients were 1e-3 to
/// 5e-2 off in about one process in four (ndarray agrees with flex to 6e-6 on the same encoder).
#[test]
fn encoder_gradients_match_flex() {
    use pano_model::encoder::EncoderConfig;
    let flex = Device::flex().autodiff();
    let encoder = EncoderConfig::new(Backbone::ResNet18).init(&flex);
    materialise(&encoder);
    let mut figures = Vec::new();
    for [b, h, w] in [[12usize, 32, 32], [2, 64, 128]] {
        let run = |device: &Device| {
            let encoder = encoder.clone().fork(device);
            let features = encoder.forward(normal([b, 3, h, w], 8, device));
            let values: Vec<Vec<f32>> = features.iter().map(host).collect();
            let loss = features
                .into_iter()
                .enumerate()
                .map(|(k, f)| (f.clone() * normal(f.dims(), 30 + k as u64, device)).sum())
                .reduce(|a, b| a + b)
                .expect("five features");
            let params = GradientsParams::from_grads(backward(loss).unwrap(), &encoder);
            (values, gradients(&encoder, &params))
        };
        let x = run(&flex);
        for repeat in 1..=10 {
            let y = run(&gpu().autodiff());
            if repeat == 1 {
                eprintln!("encoder at {b}×3×{h}×{w}, run 1:");
                print_worst_parameters(&y.1, &x.1);
            }
            figures.push((
                format!("encoder features at {b}×3×{h}×{w}, run {repeat} (worst)"),
                worst(&y.0, &x.0),
            ));
            figures.push((
                format!("encoder parameter gradients at {b}×3×{h}×{w}, run {repeat} (worst)"),
                worst(&y.1, &x.1),
            ));
        }
    }
    report_all(&figures, 1e-4);
}

/// Data parallelism across two devices, the GPU and flex, against the GPU alone: five steps on
/// batches of two samples repeated (so that BatchNorm's per-shard statistics are the whole
/// batch's; `crates/train/tests/runs.rs` explains).
#[test]
fn data_parallel_across_gpu_and_flex() {
    let cfg = train_config();
    let (gpu, flex) = (gpu().autodiff(), Device::flex().autodiff());
    let batches: Vec<Batch> = batches(&cfg, 5)
        .iter()
        .map(|b| {
            let twice = |t: &Tensor<4>| Tensor::cat(vec![t.clone(), t.clone()], 0);
            let twice_host = |v: &Vec<f32>| [v.clone(), v.clone()].concat();
            let b = Batch {
                equi: twice(&b.equi),
                cube: twice(&b.cube),
                targets: b.targets.as_ref().map(|t| Targets {
                    depth: twice(&t.depth),
                    mask: twice(&t.mask),
                }),
                indices: [b.indices.clone(), b.indices.clone()].concat(),
                host: HostBatch {
                    size: b.host.size,
                    rgb: twice_host(&b.host.rgb),
                    depth: twice_host(&b.host.depth),
                    mask: twice_host(&b.host.mask),
                },
            };
            to_device(&b, &gpu)
        })
        .collect();
    let losses = |devices: &[Device]| {
        let mut net = init_net(&cfg, &gpu).unwrap();
        let mut optim = cfg.optim.init();
        let mut out = Vec::new();
        for batch in &batches {
            let loss = ShardedLoss::new(&net, batch, devices).unwrap();
            out.push(loss.value() as f32);
            let grads = loss.grads(&net);
            net = optim.step(cfg.optim.lr, net, grads);
        }
        out
    };
    let one = losses(std::slice::from_ref(&gpu));
    let two = losses(&[gpu.clone(), flex]);
    eprintln!("data parallel losses: one device {one:?}, GPU + flex {two:?}");
    report(
        "data parallel, 5 steps' losses (worst step)",
        rel(&two, &one),
        1e-4,
    );
}

#[cfg(feature = "ndarray")]
#[test]
#[allow(deprecated)] // ndarray is offered (though deprecated upstream), so it is tested
fn ndarray_forward_and_training_step_match_flex() {
    let device = Device::ndarray();
    let config = tiny(NetKind::UniFuse, Backbone::ResNet18, FusionKind::Cee);
    forward_parity(&device, &config, "UniFuse R18 CEE+SE on ndarray");
    step_parity(&device, 64, 1);
}

// ---- the `pano` binary with `--backend <gpu>` ----

/// Run `pano` (`PANO_BIN`, the gpu-check folder's copy, or the one cargo built) to a success.
fn pano(args: &[&str]) -> Output {
    let out = common::pano(args);
    assert!(
        out.status.success(),
        "pano {args:?} failed:\n{}",
        common::stderr(&out)
    );
    out
}

/// A column of a run's CSV log.
fn column(path: &Path, col: usize) -> Vec<f32> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(col)?.parse().ok())
        .collect()
}

/// `eval` of `checkpoint` on `backend`: the nine metrics.
fn eval(checkpoint: &Path, backend: &str, out: &Path) -> Vec<f32> {
    pano(&[
        "eval",
        "--checkpoint",
        s(checkpoint),
        "--backend",
        backend,
        "--out",
        s(out),
    ]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    json["metrics"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect()
}

fn npy(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    let header = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[header..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

/// `pano train`, `eval` and `predict` with `--backend <gpu>`: two epochs of the same config and
/// seed on flex and on the GPU take the same steps; each run's best checkpoint evaluates alike
/// on both backends; predict gives flex's depth.
#[test]
fn cli_train_eval_predict_and_checkpoints_across_backends() {
    let gpu = backend();
    let tmp = temp_dir("gpu-cli");
    let dir = tmp.path();
    let config = dir.join("tiny.json");
    let mut cfg = train_config();
    cfg.data.synthetic = [8, 2, 2].into();
    cfg.epochs = 2;
    cfg.pictures = 1;
    std::fs::write(&config, serde_json::to_vec_pretty(&cfg).unwrap()).unwrap();
    let run = |backend: &str, name: &str| {
        let run_dir = dir.join(format!("run-{name}"));
        pano(&[
            "train",
            "--config",
            s(&config),
            "--run-dir",
            s(&run_dir),
            "--backend",
            backend,
        ]);
        run_dir
    };
    let (run_flex, run_gpu) = (run("flex", "flex"), run(&gpu, "gpu"));
    let losses = |r: &Path| column(&r.join("steps.csv"), 2);
    report(
        "pano train, 2 epochs' step losses (worst step)",
        rel(&losses(&run_gpu), &losses(&run_flex)),
        1e-3,
    );
    let initial = |r: &Path| column(&r.join("epochs.csv"), 5)[..1].to_vec();
    report(
        "pano train, initial validation AbsRel",
        rel(&initial(&run_gpu), &initial(&run_flex)),
        1e-4,
    );
    for (name, r) in [("flex", &run_flex), ("GPU", &run_gpu)] {
        let best = r.join("best/model.bpk");
        let on_flex = eval(&best, "flex", &dir.join(format!("eval-{name}-on-flex")));
        let on_gpu = eval(&best, &gpu, &dir.join(format!("eval-{name}-on-gpu")));
        report(
            &format!("pano eval of the {name} checkpoint, GPU vs flex (9 metrics)"),
            rel(&on_gpu, &on_flex),
            1e-4,
        );
    }
    let (rgb, _) =
        pano_data::synthetic::Scene::empty_room([4.0, 2.8, 5.0], [1.5, 1.4, 2.0]).render(64, 128);
    let room = dir.join("room.png");
    pano_data::io::write_rgb(&room, &rgb).unwrap();
    let predict = |backend: &str, name: &str| {
        let out = dir.join(format!("predict-{name}"));
        pano(&[
            "predict",
            "--checkpoint",
            s(&run_gpu),
            s(&room),
            "-o",
            s(&out),
            "--format",
            "npy",
            "--backend",
            backend,
        ]);
        npy(&out.join("room_depth.npy"))
    };
    report(
        "pano predict, depth GPU vs flex",
        rel(&predict(&gpu, "gpu"), &predict("flex", "flex")),
        1e-4,
    );
}

// ---- timings for gpu-check ----

/// Timed runs after the warm-up.
const RUNS: usize = 5;

/// The median of `RUNS` timed calls of `f` after one warm-up call, in seconds.
fn median_secs(device: &Device, mut f: impl FnMut()) -> f64 {
    f();
    device.sync().expect("the device runs");
    let mut times: Vec<f64> = (0..RUNS)
        .map(|_| {
            let start = std::time::Instant::now();
            f();
            device.sync().expect("the device runs");
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[RUNS / 2]
}

#[test]
#[ignore = "a timing for gpu-check: PANO_BENCH_ROW names the row"]
#[allow(clippy::print_stdout)] // the JSON line is what the script reads
fn timing() {
    let row = std::env::var("PANO_BENCH_ROW").expect("PANO_BENCH_ROW=forward|train:unifuse:BxH");
    let parts: Vec<&str> = row.split(':').collect();
    let [kind, "unifuse", size] = parts[..] else {
        panic!("unknown row {row}")
    };
    let (b, h) = size.split_once('x').expect("BxH");
    let (b, h): (usize, usize) = (b.parse().unwrap(), h.parse().unwrap());
    let device = gpu();
    let mut cfg = train_config();
    cfg.model = NetConfig::unifuse(Backbone::ResNet18).with_size(h);
    let secs = match kind {
        "forward" => {
            let net = init_net(&cfg, &device).unwrap();
            let (equi, cube) = (
                normal([b, 3, h, 2 * h], 1, &device),
                normal([b, 3, h / 2, 3 * h], 2, &device),
            );
            median_secs(&device, || {
                let _ = net.forward(equi.clone(), cube.clone());
            })
        }
        "train" => {
            let ad = device.autodiff();
            let mut net = Some(init_net(&cfg, &ad).unwrap());
            let mut optim = cfg.optim.init();
            let batch = Batch {
                equi: normal([b, 3, h, 2 * h], 1, &ad),
                cube: normal([b, 3, h / 2, 3 * h], 2, &ad),
                targets: Some(Targets {
                    depth: normal([b, 1, h, 2 * h], 3, &ad).abs() + 0.5,
                    mask: Tensor::ones([b, 1, h, 2 * h], &ad),
                }),
                indices: (0..b).collect(),
                // Not read by the step (pictures only).
                host: HostBatch {
                    size: [h, 2 * h],
                    rgb: Vec::new(),
                    depth: Vec::new(),
                    mask: Vec::new(),
                },
            };
            let devices = [ad.clone()];
            median_secs(&ad, || {
                let n = net.take().expect("the network");
                let loss = ShardedLoss::new(&n, &batch, &devices).expect("valid pixels");
                let grads = loss.grads(&n);
                net = Some(optim.step(cfg.optim.lr, n, grads));
            })
        }
        other => panic!("unknown row kind {other}"),
    };
    println!(
        r#"{{"row": "{row}", "run": {secs:.6}, "samples_per_s": {:.3}}}"#,
        b as f64 / secs
    );
}
