//! The kernels against Burn's stock operations on flex: forward and every gradient, at shapes
//! that exercise each path (pointwise, strided, padded, one tile, many tiles, threaded products).

use burn::nn::PaddingConfig2d;
use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::module;
use burn::tensor::ops::ConvOptions;

use crate::{conv2d, elu};

/// `max |a − b| ≤ 1e-4 · max |b|`: agreement relative to the tensor's scale.
fn assert_close<const D: usize>(what: &str, a: Tensor<D>, b: Tensor<D>) {
    let a = a.into_data().try_to_vec::<f32>().unwrap();
    let b = b.into_data().try_to_vec::<f32>().unwrap();
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let err = a
        .iter()
        .zip(&b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        scale > 0.0,
        "{what}: the reference is all zero, a useless comparison"
    );
    assert!(
        err <= 1e-4 * scale,
        "{what}: max error {err} against scale {scale}"
    );
}

struct Case {
    batch: usize,
    channels: [usize; 2],
    size: [usize; 2],
    kernel: [usize; 2],
    stride: usize,
    /// (top, bottom), (left, right)
    padding: [(usize, usize); 2],
    dilation: usize,
    bias: bool,
}

fn check(case: Case) {
    let device = Device::flex().autodiff();
    device.seed(7);
    let [ci, co] = case.channels;
    let rand =
        |shape: Vec<usize>| Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
    let x = rand(vec![case.batch, ci, case.size[0], case.size[1]]).require_grad();
    let w = rand(vec![co, ci, case.kernel[0], case.kernel[1]]).require_grad();
    let b = case
        .bias
        .then(|| Tensor::<1>::random([co], Distribution::Normal(0.0, 1.0), &device).require_grad());
    let options =
        ConvOptions::new_with_padding([case.stride; 2], case.padding, [case.dilation; 2], 1);
    let ours = conv2d(x.clone(), w.clone(), b.clone(), options.clone());
    let stock = module::conv2d(x.clone(), w.clone(), b.clone(), options);
    assert_eq!(ours.dims(), stock.dims(), "output shape");
    let weights = Tensor::<4>::random(stock.dims(), Distribution::Normal(0.0, 1.0), &device);
    let g_ours = (ours.clone() * weights.clone()).sum().backward();
    let g_stock = (stock.clone() * weights).sum().backward();
    assert_close("forward", ours.inner(), stock.inner());
    assert_close("dx", x.grad(&g_ours).unwrap(), x.grad(&g_stock).unwrap());
    assert_close("dw", w.grad(&g_ours).unwrap(), w.grad(&g_stock).unwrap());
    if let Some(b) = b {
        assert_close("db", b.grad(&g_ours).unwrap(), b.grad(&g_stock).unwrap());
    }
}

fn case(channels: [usize; 2], size: [usize; 2], kernel: usize, stride: usize) -> Case {
    let pad = kernel / 2;
    Case {
        batch: 3,
        channels,
        size,
        kernel: [kernel; 2],
        stride,
        padding: [(pad, pad); 2],
        dilation: 1,
        bias: true,
    }
}

#[test]
fn conv_3x3_stride_1_odd_channels_batch_3() {
    check(case([5, 7], [9, 11], 3, 1));
}

#[test]
fn conv_3x3_stride_2_odd_sizes() {
    check(case([6, 9], [9, 13], 3, 2));
}

#[test]
fn conv_1x1_pointwise() {
    check(Case {
        bias: false,
        ..case([13, 6], [7, 10], 1, 1)
    });
}

#[test]
fn conv_1x1_stride_2_downsample() {
    check(Case {
        bias: false,
        ..case([11, 17], [9, 7], 1, 2)
    });
}

#[test]
fn conv_7x7_stride_2_stem() {
    check(Case {
        bias: false,
        ..case([3, 8], [17, 23], 7, 2)
    });
}

#[test]
fn conv_on_a_1x1_image() {
    // One tap reads the pixel: the centre (padding 1, or 2 with dilation 2), or with padding
    // only after (rows) and only before (columns) the top-right corner.
    check(case([9, 5], [1, 1], 3, 1));
    for (padding, dilation) in [([(2, 2), (2, 2)], 2), ([(0, 2), (2, 0)], 1)] {
        check(Case {
            padding,
            dilation,
            ..case([9, 5], [1, 1], 3, 1)
        });
    }
}

#[test]
fn conv_asymmetric_padding_and_dilation() {
    check(Case {
        padding: [(1, 0), (0, 2)],
        dilation: 2,
        ..case([4, 3], [12, 10], 3, 1)
    });
}

#[test]
fn conv_many_tiles_one_image() {
    // 144 taps × 96 columns: tiles of 18 rows, several per image.
    check(Case {
        batch: 1,
        ..case([16, 12], [64, 96], 3, 1)
    });
}

#[test]
fn conv_larger_images_one_product_per_tile() {
    // 320 output pixels per image: per-image tiles, for a 3×3 and a pointwise convolution.
    check(Case {
        batch: 2,
        ..case([5, 7], [16, 20], 3, 1)
    });
    check(Case {
        batch: 2,
        bias: false,
        ..case([13, 6], [16, 20], 1, 1)
    });
}

#[test]
fn conv_small_images_in_groups() {
    // 64 output channels on 2×2-pixel images: images side by side; 1152 taps × 4 pixels allow
    // 227 images per product, so the batch of 3 is one group. 25 088 taps (7×7 × 512) × 16
    // pixels allow two, so 3 images are a group of two and a group of one.
    let shape = |channels_in: usize, input: [usize; 2], kernel: usize, channels_out: usize| {
        crate::ConvShape {
            batch: 3,
            channels_in,
            input,
            channels_out,
            kernel: [kernel; 2],
            stride: [1, 1],
            padding: [kernel / 2; 2],
            dilation: [1, 1],
            out: input,
        }
    };
    assert_eq!(shape(128, [2, 2], 3, 64).images_per_product(), 3);
    assert_eq!(shape(128, [2, 2], 3, 63).images_per_product(), 1);
    assert_eq!(shape(512, [4, 4], 7, 256).images_per_product(), 2);
    check(case([128, 64], [2, 2], 3, 1));
    check(case([512, 256], [4, 4], 7, 1));
}

#[test]
fn conv_weight_gradient_over_tiles() {
    // Taps × batch × pixels above the batch-wide bound (144 × 2 × 6144 and 128 × 2 × 6144):
    // per-thread partial sums over (image, tile) pieces, for a 3×3 and a pointwise convolution.
    check(Case {
        batch: 2,
        ..case([16, 5], [64, 96], 3, 1)
    });
    check(Case {
        batch: 2,
        bias: false,
        ..case([128, 3], [64, 96], 1, 1)
    });
}

#[test]
fn conv_one_piece_threaded_product() {
    // One image, one tile: the product itself is threaded.
    check(Case {
        batch: 1,
        ..case([40, 48], [6, 8], 3, 1)
    });
}

#[test]
fn conv_groups_fall_back_to_burn() {
    let device = Device::flex();
    let x = Tensor::<4>::random([2, 4, 5, 6], Distribution::Normal(0.0, 1.0), &device);
    let w = Tensor::<4>::random([4, 1, 3, 3], Distribution::Normal(0.0, 1.0), &device);
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 4);
    assert_close(
        "depthwise",
        conv2d(x.clone(), w.clone(), None, options.clone()),
        module::conv2d(x, w, None, options),
    );
}

#[test]
fn conv_module_runs_through_the_kernels() {
    use crate::Conv2dExt;
    let device = Device::flex();
    let conv = burn::nn::conv::Conv2dConfig::new([3, 5], [3, 3])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(&device);
    let x = Tensor::<4>::random([2, 3, 6, 8], Distribution::Normal(0.0, 1.0), &device);
    assert_close("Conv2d::run", conv.run(x.clone()), conv.forward(x));
}

/// `ours(inputs)` against `stock(inputs)`: the values, and each input's gradient of `Σ r·f`
/// for a normal `r` (`None` on both sides for an untracked input).
fn assert_same_with_gradients(
    what: &str,
    inputs: &[Tensor<4>],
    ours: impl Fn(Vec<Tensor<4>>) -> Tensor<4>,
    stock: impl Fn(Vec<Tensor<4>>) -> Tensor<4>,
) {
    let (y_ours, y_stock) = (ours(inputs.to_vec()), stock(inputs.to_vec()));
    let r = Tensor::<4>::random(
        y_ours.dims(),
        Distribution::Normal(0.0, 1.0),
        &y_ours.device(),
    );
    let g_ours = (y_ours.clone() * r.clone()).sum().backward();
    let g_stock = (y_stock.clone() * r).sum().backward();
    assert_close(what, y_ours.inner(), y_stock.inner());
    for (i, x) in inputs.iter().enumerate() {
        match (x.grad(&g_ours), x.grad(&g_stock)) {
            (Some(a), Some(b)) => assert_close(&format!("{what} d(input {i})"), a, b),
            (None, None) => {}
            (a, b) => panic!(
                "{what}: input {i} has a gradient on one side only (ours {}, stock {})",
                a.is_some(),
                b.is_some()
            ),
        }
    }
}

#[test]
fn max_pool_matches_burn_in_inference() {
    let device = Device::flex();
    // odd and even sizes, a 1×1 plane, and a ReLU's ties at zero
    for shape in [[2, 3, 9, 12], [1, 2, 8, 7], [3, 1, 1, 1]] {
        let x = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        for x in [x.clone(), burn::tensor::activation::relu(x)] {
            let options = burn::tensor::ops::MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]);
            let stock = module::max_pool2d(x.clone(), options);
            let ours = crate::max_pool_3x3_stride_2(x);
            assert_eq!(ours.dims(), stock.dims());
            // a maximum is one of the inputs: exact
            assert_eq!(ours.into_data(), stock.into_data(), "max_pool {shape:?}");
        }
    }
}

#[test]
fn relu_matches_burn_with_its_gradient() {
    let device = Device::flex().autodiff();
    let x =
        Tensor::<4>::random([3, 5, 4, 7], Distribution::Normal(0.0, 1.0), &device).require_grad();
    assert_same_with_gradients(
        "relu",
        &[x],
        |v| crate::relu(v[0].clone()),
        |v| burn::tensor::activation::relu(v[0].clone()),
    );
}

#[test]
fn add_relu_matches_burn_relu_of_the_sum_with_both_gradients() {
    let device = Device::flex().autodiff();
    let normal = || {
        Tensor::<4>::random([3, 5, 4, 7], Distribution::Normal(0.0, 1.0), &device).require_grad()
    };
    assert_same_with_gradients(
        "add_relu",
        &[normal(), normal()],
        |v| crate::add_relu(v[0].clone(), v[1].clone()),
        |v| burn::tensor::activation::relu(v[0].clone() + v[1].clone()),
    );
}

#[test]
fn elu_matches_burn_and_its_gradient() {
    let device = Device::flex().autodiff();
    let x = (Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(0.0, 1.0), &device) * 3.0)
        .require_grad();
    let ours = elu(x.clone());
    let stock = burn::tensor::activation::elu(x.clone(), 1.0);
    let g_ours = (ours.clone() * ours.clone()).sum().backward();
    let g_stock = (stock.clone() * stock.clone()).sum().backward();
    assert_close("elu", ours.inner(), stock.inner());
    assert_close(
        "elu dx",
        x.grad(&g_ours).unwrap(),
        x.grad(&g_stock).unwrap(),
    );
}

#[test]
fn cat_channels_matches_burn_and_its_gradients() {
    let device = Device::flex().autodiff();
    let normal =
        |shape: [usize; 4]| Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
    // Batch 3, odd sizes, and a second input that alone is tracked.
    for a_tracked in [true, false] {
        let a = normal([3, 2, 5, 7]);
        let a = if a_tracked { a.require_grad() } else { a };
        assert_same_with_gradients(
            "cat",
            &[a, normal([3, 5, 5, 7]).require_grad()],
            |v| crate::cat_channels(v[0].clone(), v[1].clone()),
            |v| Tensor::cat(v, 1),
        );
    }
}

#[test]
fn elu_gradient_stays_finite_for_large_activations() {
    let device = Device::flex().autodiff();
    let x = Tensor::<1>::from_floats([100.0, -100.0, 0.5], &device).require_grad();
    let grads = elu(x.clone()).sum().backward();
    let dx = x
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(dx[0], 1.0);
    assert!(dx[1].abs() < 1e-30 && dx[1].is_finite());
    assert_eq!(dx[2], 1.0);
}

fn batch_norm_pair(device: &Device) -> (burn::nn::BatchNorm, burn::nn::BatchNorm) {
    let bn = burn::nn::BatchNormConfig::new(5).init(device);
    let gamma = Tensor::<1>::from_floats([1.0, 0.5, 2.0, -1.0, 1.5], device);
    let beta = Tensor::<1>::from_floats([0.0, 0.1, -0.3, 0.2, 1.0], device);
    let bn = burn::nn::BatchNorm {
        gamma: burn::module::Param::from_tensor(gamma),
        beta: burn::module::Param::from_tensor(beta),
        ..bn
    };
    (bn.clone(), bn)
}

/// BatchNorm (then ReLU with `relu`) through the kernels and through Burn's modules on the same
/// input, in training mode: outputs, input and parameter gradients, running statistics.
fn check_batch_norm_training(relu: bool) {
    use crate::BatchNormExt;
    let device = Device::flex().autodiff();
    let (ours_bn, stock_bn) = batch_norm_pair(&device);
    let x =
        (Tensor::<4>::random([3, 5, 4, 7], Distribution::Normal(0.5, 2.0), &device)).require_grad();
    let weights = Tensor::<4>::random([3, 5, 4, 7], Distribution::Normal(0.0, 1.0), &device);
    let (ours, stock) = if relu {
        let stock = burn::tensor::activation::relu(stock_bn.forward(x.clone()));
        (ours_bn.run_relu(x.clone()), stock)
    } else {
        (ours_bn.run(x.clone()), stock_bn.forward(x.clone()))
    };
    let g_ours = (ours.clone() * weights.clone()).sum().backward();
    let g_stock = (stock.clone() * weights).sum().backward();
    assert_close("bn forward", ours.inner(), stock.inner());
    assert_close("bn dx", x.grad(&g_ours).unwrap(), x.grad(&g_stock).unwrap());
    for (what, a, b) in [
        ("dgamma", &ours_bn.gamma, &stock_bn.gamma),
        ("dbeta", &ours_bn.beta, &stock_bn.beta),
    ] {
        assert_close(what, a.grad(&g_ours).unwrap(), b.grad(&g_stock).unwrap());
    }
    assert_close(
        "running mean",
        ours_bn.running_mean.value_sync(),
        stock_bn.running_mean.value_sync(),
    );
    assert_close(
        "running var",
        ours_bn.running_var.value_sync(),
        stock_bn.running_var.value_sync(),
    );
}

#[test]
fn batch_norm_training_matches_burn_with_gradients_and_running_stats() {
    check_batch_norm_training(false);
}

#[test]
fn batch_norm_relu_training_matches_burn_relu_after_batch_norm() {
    // β and the input's spread put about half of each channel's outputs below zero.
    check_batch_norm_training(true);
}

#[test]
fn batch_norm_relu_with_running_stats_gates_the_gradient() {
    use crate::BatchNormExt;
    let device = Device::flex().autodiff();
    let (bn, _) = batch_norm_pair(&device);
    let _ = bn.forward(Tensor::<4>::random(
        [2, 5, 3, 3],
        Distribution::Normal(1.0, 3.0),
        &device,
    ));
    // A frozen layer on an autodiff device: running statistics, gradients still flow.
    let bn = burn::module::Module::no_grad(bn.valid().to_device(&device));
    let x =
        Tensor::<4>::random([2, 5, 3, 3], Distribution::Normal(0.0, 2.0), &device).require_grad();
    let ours = bn.run_relu(x.clone());
    let stock = burn::tensor::activation::relu(bn.forward(x.clone()));
    let g_ours = ours.clone().sum().backward();
    let g_stock = stock.clone().sum().backward();
    assert_close("frozen bn relu", ours.inner(), stock.inner());
    assert_close(
        "frozen bn relu dx",
        x.grad(&g_ours).unwrap(),
        x.grad(&g_stock).unwrap(),
    );
}

#[test]
fn batch_norm_inference_uses_the_running_stats() {
    use crate::BatchNormExt;
    let device = Device::flex().autodiff();
    let (bn, _) = batch_norm_pair(&device);
    // one training step moves the running statistics away from (0, 1)
    let x = Tensor::<4>::random([2, 5, 3, 3], Distribution::Normal(1.0, 3.0), &device);
    let _ = bn.forward(x.clone());
    let bn = bn.valid();
    let x = x.inner();
    assert_close("bn inference", bn.run(x.clone()), bn.forward(x));
}

#[test]
fn conv_bn_with_running_stats_matches_burn_on_every_convolution_path() {
    // BatchNorm's scale applied to the convolution's output as it is written, against Burn's
    // conv then BatchNorm: one image per tile (3×3 at 24×40), a 1×1 convolution, small images
    // side by side (64 output channels on 2×2), and the one-tap 1×1 image.
    let train = Device::flex().autodiff();
    for (ci, co, size, kernel, bias) in [
        (5, 5, [24, 40], 3, true),
        (7, 5, [6, 9], 1, false),
        (9, 64, [2, 2], 3, false),
        (6, 5, [1, 1], 3, true),
    ] {
        let conv = burn::nn::conv::Conv2dConfig::new([ci, co], [kernel, kernel])
            .with_padding(PaddingConfig2d::Explicit(
                kernel / 2,
                kernel / 2,
                kernel / 2,
                kernel / 2,
            ))
            .with_bias(bias)
            .init(&train);
        let bn = burn::nn::BatchNormConfig::new(co).init(&train);
        // one training step moves the running statistics away from (0, 1)
        let x = Tensor::<4>::random(
            [3, ci, size[0], size[1]],
            Distribution::Normal(1.0, 3.0),
            &train,
        );
        let _ = bn.forward(conv.forward(x.clone()));
        let (conv, bn) = (conv.valid(), bn.valid());
        let x = x.inner();
        let stock = bn.forward(conv.forward(x.clone()));
        assert_close(
            "conv_bn",
            crate::conv_bn(&conv, &bn, x.clone()),
            stock.clone(),
        );
        let stock = burn::tensor::activation::relu(stock);
        assert_close("conv_bn_relu", crate::conv_bn_relu(&conv, &bn, x), stock);
    }
}

#[test]
fn frozen_conv_bn_passes_gradients_to_the_input_and_the_weights() {
    let device = Device::flex().autodiff();
    let conv = burn::nn::conv::Conv2dConfig::new([4, 6], [3, 3])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(&device);
    let bn = burn::nn::BatchNormConfig::new(6).init(&device);
    let x = Tensor::<4>::random([2, 4, 8, 10], Distribution::Normal(1.0, 3.0), &device);
    let _ = bn.forward(conv.forward(x.clone()));
    // BatchNorm frozen on an autodiff device: running statistics, gradients still flow
    let bn = burn::module::Module::no_grad(bn.valid().to_device(&device));
    let x = x.require_grad();
    let ours = crate::conv_bn(&conv, &bn, x.clone());
    let stock = bn.forward(conv.forward(x.clone()));
    let g_ours = ours.clone().sum().backward();
    let g_stock = stock.clone().sum().backward();
    assert_close("frozen conv_bn", ours.inner(), stock.inner());
    assert_close(
        "frozen conv_bn dx",
        x.grad(&g_ours).unwrap(),
        x.grad(&g_stock).unwrap(),
    );
    assert_close(
        "frozen conv_bn dw",
        conv.weight.grad(&g_ours).unwrap(),
        conv.weight.grad(&g_stock).unwrap(),
    );
}

#[test]
fn resample_matches_the_gather_with_its_gradient() {
    let device = Device::flex().autodiff();
    let (src, dst, taps) = ([5usize, 7usize], [4usize, 6usize], 4usize);
    let n = dst[0] * dst[1];
    // a deterministic map touching pixels more than once, with uneven weights
    let index: Vec<i64> = (0..n * taps)
        .map(|k| ((k * 13 + k / 3) % (src[0] * src[1])) as i64)
        .collect();
    let weight: Vec<f32> = (0..n * taps).map(|k| 0.1 + (k % 7) as f32 * 0.13).collect();
    let index = Tensor::<1, Int>::from_data(TensorData::new(index, [n * taps]), &device);
    // flex's default integer type: the kernel path takes it
    assert_eq!(
        index.dtype(),
        burn::tensor::DType::I32,
        "flex stores the index as int32"
    );
    let weight = Tensor::<4>::from_data(TensorData::new(weight, [1, n, taps, 1]), &device);
    let x = Tensor::<4>::random(
        [2, 3, src[0], src[1]],
        Distribution::Normal(0.0, 1.0),
        &device,
    )
    .require_grad();
    assert_same_with_gradients(
        "resample",
        &[x],
        |v| crate::resample(v[0].clone(), index.clone(), weight.clone(), dst),
        |v| crate::resample_gather(v[0].clone(), index.clone(), weight.clone(), dst),
    );
}

#[test]
fn flex_devices_run_the_kernels() {
    // Without this, every comparison above would compare Burn with itself.
    assert!(crate::runs_kernels(&Device::flex()));
    assert!(crate::runs_kernels(&Device::flex().autodiff()));
}

/// Adam by the textbook (Kingma & Ba 2015, Algorithm 1) in float64: the bias-corrected moments
/// `m̂ = m / (1 − β₁ᵗ)`, `v̂ = v / (1 − β₂ᵗ)` and `θ −= lr · m̂ / (√v̂ + ε)`, with L2 decay
/// added to the gradient. Burn's form rescales ε, which is the same quantity.
fn textbook_adam(theta: &mut [f64], grads: &[Vec<f64>], lr: f64, decay: f64) {
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let (mut m, mut v) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
    for (t, grad) in grads.iter().enumerate() {
        let t = (t + 1) as i32;
        for i in 0..theta.len() {
            let g = grad[i] + decay * theta[i];
            m[i] = b1 * m[i] + (1.0 - b1) * g;
            v[i] = b2 * v[i] + (1.0 - b2) * g * g;
            let (m_hat, v_hat) = (m[i] / (1.0 - b1.powi(t)), v[i] / (1.0 - b2.powi(t)));
            theta[i] -= lr * m_hat / (v_hat.sqrt() + eps);
        }
    }
}

#[test]
fn adam_follows_the_textbook_and_leaves_shared_tensors_alone() {
    let device = Device::flex();
    // 100 003 values: several parallel chunks and a ragged last one.
    let n = 100_003;
    let value = |i: usize, k: f64| ((i as f64 * 0.37 + k).sin() * 2.0) as f32;
    let start: Vec<f32> = (0..n).map(|i| value(i, 0.0)).collect();
    let grads: Vec<Vec<f32>> = (0..3)
        .map(|t| (0..n).map(|i| value(i, 1.0 + t as f64) * 0.1).collect())
        .collect();
    for decay in [0.0f32, 0.01] {
        let mut param = Tensor::<1>::from_floats(start.as_slice(), &device);
        let kept = param.clone(); // shares memory with `param`: must not change
        let (mut m, mut v) = (param.zeros_like(), param.zeros_like());
        for (t, g) in grads.iter().enumerate() {
            let step = crate::AdamStep::new(1e-2, 0.9, 0.999, 1e-8, decay, t + 1);
            let g = Tensor::<1>::from_floats(g.as_slice(), &device);
            (param, m, v) = crate::adam(param, g, m, v, step).expect("flex runs the kernel");
        }
        let mut expected: Vec<f64> = start.iter().map(|&x| x as f64).collect();
        let grads64: Vec<Vec<f64>> = grads
            .iter()
            .map(|g| g.iter().map(|&x| x as f64).collect())
            .collect();
        textbook_adam(&mut expected, &grads64, 1e-2, decay as f64);
        let got = param.into_data().try_to_vec::<f32>().unwrap();
        let err = got
            .iter()
            .zip(&expected)
            .map(|(&a, &b)| (a as f64 - b).abs())
            .fold(0.0, f64::max);
        assert!(
            err < 1e-5,
            "decay {decay}: max error {err} against the textbook"
        );
        assert_eq!(
            kept.into_data().try_to_vec::<f32>().unwrap(),
            start,
            "a shared tensor was written"
        );
    }
}
