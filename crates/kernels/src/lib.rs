//! CPU kernels for pano's networks on Burn's flex backend: convolution (groups 1), BatchNorm, ELU,
//! ReLU, channel concatenation and the C2E resampler with hand-written backward passes, the
//! ResNet stem's max-pooling for inference, and a one-pass Adam step, plugged in through Burn's
//! backend-extension API.
//!
//! The functions here take and return ordinary `Tensor`s and run on any device: on flex (with
//! or without autodiff) they use this crate's kernels, elsewhere (wgpu, ndarray, …) Burn's own
//! operations, so library code stays backend-agnostic.

mod adam;
mod cat;
mod conv;
mod elu;
mod norm;
mod ops;
mod pool;
mod raw;
mod relu;
mod resample;

use burn::backend::{Dispatch, DispatchDevice};
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{DType, activation};

pub use adam::AdamStep;
pub use conv::ConvShape;
pub use ops::PanoOps;
pub use raw::keep_freed_memory;

/// Elements per parallel chunk of the elementwise kernels.
const CHUNK: usize = 1 << 14;

/// `f(x[i])` for every `i`, in parallel chunks.
fn map(x: &[f32], f: impl Fn(f32) -> f32 + Sync) -> Vec<f32> {
    raw::filled(x.len(), CHUNK, |start, out| {
        for (o, &x) in out.iter_mut().zip(&x[start..]) {
            *o = f(x);
        }
    })
}

/// `f(a[i], b[i])` for every `i`, in parallel chunks.
fn zip_map(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    assert_eq!(
        a.len(),
        b.len(),
        "an elementwise kernel of two tensors of one shape"
    );
    raw::filled(a.len(), CHUNK, |start, out| {
        for ((o, &a), &b) in out.iter_mut().zip(&a[start..]).zip(&b[start..]) {
            *o = f(a, b);
        }
    })
}

/// Floats from which [`zeroed`] clears a buffer on the whole pool.
const PARALLEL_ZEROS: usize = 1 << 16;

/// `len` zeros, cleared in parallel for large buffers: with freed memory kept for reuse
/// ([`keep_freed_memory`]) a large allocation is recycled memory the allocator must clear, and
/// clearing every kernel's output on the calling thread alone left the other cores idle (about
/// a twentieth of a training step on two cores, measured with `perf`).
fn zeroed(len: usize) -> Vec<f32> {
    use rayon::prelude::*;
    if len < PARALLEL_ZEROS {
        return vec![0.0; len];
    }
    let mut v = Vec::with_capacity(len);
    v.par_extend(rayon::iter::repeat_n(0.0f32, len));
    v
}

/// Whether `device` is flex, with or without autodiff: the backend these kernels serve.
pub fn runs_kernels(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    )
}

/// `conv2d`, as `burn::tensor::module::conv2d`.
///
/// # Shapes
/// - `x`: `[batch, channels_in, height, width]`
/// - `weight`: `[channels_out, channels_in / groups, kh, kw]`, `bias`: `[channels_out]`
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    if !runs_kernels(&x.device()) {
        return burn::tensor::module::conv2d(x, weight, bias, options);
    }
    let (x, weight) = (x.into_dispatch(), weight.into_dispatch());
    Tensor::from_dispatch(match bias {
        Some(bias) => {
            <Dispatch as PanoOps>::pano_conv2d_bias(x, weight, bias.into_dispatch(), options)
        }
        None => <Dispatch as PanoOps>::pano_conv2d(x, weight, options),
    })
}

/// A fixed sparse resampling (bilinear C2E/E2C maps): `x` `[b, c, h, w]` to `[b, c, dst[0],
/// dst[1]]`, output pixel `p` being `Σₜ weight[p·taps + t] · x[index[p·taps + t]]`, with `index`
/// into the flattened `h·w` grid (`[dst·taps]`) and `weight` shaped `[1, dst, taps, 1]`.
pub fn resample(
    x: Tensor<4>,
    index: Tensor<1, Int>,
    weight: Tensor<4>,
    dst: [usize; 2],
) -> Tensor<4> {
    let int = index.dtype();
    if runs_kernels(&x.device()) && matches!(int, DType::I32 | DType::I64) {
        return Tensor::from_dispatch(<Dispatch as PanoOps>::pano_resample(
            x.into_dispatch(),
            index.into_dispatch(),
            weight.into_dispatch(),
            dst,
        ));
    }
    resample_gather(x, index, weight, dst)
}

/// [`resample`] from Burn's operations: a channels-last gather, so that each tap copies `c`
/// contiguous values.
fn resample_gather(
    x: Tensor<4>,
    index: Tensor<1, Int>,
    weight: Tensor<4>,
    dst: [usize; 2],
) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let (n, taps) = (dst[0] * dst[1], weight.dims()[2]);
    let gathered = x
        .reshape([b, c, h * w])
        .swap_dims(1, 2) // [b, h·w, c]
        .select(1, index) // [b, n·taps, c]
        .reshape([b, n, taps, c]);
    (gathered * weight)
        .sum_dim(2) // [b, n, 1, c]
        .reshape([b, n, c])
        .swap_dims(1, 2)
        .reshape([b, c, dst[0], dst[1]])
}

/// ELU with α = 1, `x` where `x > 0` and `eˣ − 1` elsewhere, in one pass. Its gradient is computed
/// from the output, so no branch can overflow (Burn's `activation::elu` evaluates `exp(x)`
/// everywhere, and `0 · ∞ = NaN` in its backward pass for activations above ~88).
pub fn elu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !runs_kernels(&x.device()) {
        return x.clone().clamp_min(0.0) + x.clamp_max(0.0).exp() - 1.0;
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_elu(x.into_dispatch()))
}

/// ReLU, as `burn::tensor::activation::relu`, in one parallel pass each way on flex (Burn's flex
/// operation runs on the calling thread).
pub fn relu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !(runs_kernels(&x.device()) && x.dtype() == DType::F32) {
        return activation::relu(x);
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_relu(x.into_dispatch()))
}

/// `relu(a + b)` (a residual block's output), in one pass each way on flex for two float32
/// tensors of one shape; Burn's ops elsewhere, and for broadcasting or other types.
pub fn add_relu<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> Tensor<D> {
    let fused = runs_kernels(&a.device())
        && a.dims() == b.dims()
        && a.dtype() == DType::F32
        && b.dtype() == DType::F32;
    if !fused {
        return activation::relu(a + b);
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_add_relu(
        a.into_dispatch(),
        b.into_dispatch(),
    ))
}

/// The ResNet stem's max-pooling: 3×3 windows at stride 2 with padding 1, as `MaxPool2d` so
/// configured. On flex without autodiff (inference), for float32, this crate's kernel (Burn's
/// flex version tracks the winning index of each window, needed only for a gradient);
/// Burn's `max_pool2d` elsewhere.
pub fn max_pool_3x3_stride_2(x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    if !(runs_kernels(&device) && x.dtype() == DType::F32) || device.is_autodiff() {
        return burn::tensor::module::max_pool2d(x, stem_pool());
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_max_pool_3x3_stride_2(
        x.into_dispatch(),
    ))
}

/// [`max_pool_3x3_stride_2`]'s options for Burn.
fn stem_pool() -> burn::tensor::ops::MaxPoolOptions<2> {
    burn::tensor::ops::MaxPoolOptions::new([pool::KERNEL; 2])
        .with_stride([pool::STRIDE; 2])
        .with_padding([pool::PADDING; 2])
}

/// `Tensor::cat(vec![a, b], 1)`: on flex, for two float32 `[batch, ·, h, w]` tensors of one
/// batch, height and width, one parallel copy each way (Burn's flex `cat`, and the slices of
/// its backward pass, copy on the calling thread); Burn's `cat` elsewhere.
pub fn cat_channels(a: Tensor<4>, b: Tensor<4>) -> Tensor<4> {
    let ([na, _, ha, wa], [nb, _, hb, wb]) = (a.dims(), b.dims());
    let fused = runs_kernels(&a.device())
        && [na, ha, wa] == [nb, hb, wb]
        && a.dtype() == DType::F32
        && b.dtype() == DType::F32;
    if !fused {
        return Tensor::cat(vec![a, b], 1);
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_cat_channels(
        a.into_dispatch(),
        b.into_dispatch(),
    ))
}

/// One Adam step in a single pass over memory: the updated `(param, moment1, moment2)`, equal to
/// the last bit to Burn's `Adam` (`burn-optim` `optim/adam.rs`); the moments start at zero. `None`
/// where the tensors are not on flex (then Burn's own `Adam` serves).
pub fn adam<const D: usize>(
    param: Tensor<D>,
    grad: Tensor<D>,
    moment1: Tensor<D>,
    moment2: Tensor<D>,
    step: AdamStep,
) -> Option<(Tensor<D>, Tensor<D>, Tensor<D>)> {
    if !runs_kernels(&param.device()) {
        return None;
    }
    let (param, moment1, moment2) = <Dispatch as PanoOps>::pano_adam(
        param.into_dispatch(),
        grad.into_dispatch(),
        moment1.into_dispatch(),
        moment2.into_dispatch(),
        step,
    );
    Some((
        Tensor::from_dispatch(param),
        Tensor::from_dispatch(moment1),
        Tensor::from_dispatch(moment2),
    ))
}

/// BatchNorm for Burn's `BatchNorm` module, as `BatchNorm::forward`: batch statistics (and an
/// update of the running ones) on an autodiff device while the layer trains, the running
/// statistics otherwise.
pub trait BatchNormExt {
    /// The module's forward pass, as `BatchNorm::forward`, through these kernels on flex.
    fn run(&self, x: Tensor<4>) -> Tensor<4>;

    /// `relu(self.run(x))`, one pass each way on flex.
    fn run_relu(&self, x: Tensor<4>) -> Tensor<4>;
}

impl BatchNormExt for BatchNorm {
    fn run(&self, x: Tensor<4>) -> Tensor<4> {
        batch_norm(self, x, false)
    }

    fn run_relu(&self, x: Tensor<4>) -> Tensor<4> {
        batch_norm(self, x, true)
    }
}

/// Whether `bn` normalises with the batch's own statistics on `device` (training, as
/// `burn::nn::BatchNorm` decides), rather than its running ones.
fn uses_batch_stats(bn: &BatchNorm, device: &Device) -> bool {
    device.is_autodiff() && bn.training.is_enabled()
}

/// [`BatchNormExt::run`], followed by ReLU with `relu`.
fn batch_norm(bn: &BatchNorm, x: Tensor<4>, relu: bool) -> Tensor<4> {
    let device = x.device();
    if !runs_kernels(&device) {
        let y = bn.forward(x);
        return if relu { activation::relu(y) } else { y };
    }
    let channels = bn.gamma.dims()[0];
    let train = uses_batch_stats(bn, &device);
    let stats = if train {
        let stats: Tensor<1> = Tensor::from_dispatch(<Dispatch as PanoOps>::pano_channel_stats(
            x.clone().into_dispatch(),
        ));
        let keep = 1.0 - bn.momentum;
        let [mean, var] = [0, 1].map(|i| stats.clone().narrow(0, i * channels, channels));
        bn.running_mean.update(
            bn.running_mean
                .value_sync()
                .to_device(&device)
                .mul_scalar(keep)
                .add(mean.mul_scalar(bn.momentum))
                .detach(),
        );
        bn.running_var.update(
            bn.running_var
                .value_sync()
                .to_device(&device)
                .mul_scalar(keep)
                .add(var.mul_scalar(bn.momentum))
                .detach(),
        );
        stats
    } else {
        let [mean, var] = [&bn.running_mean, &bn.running_var].map(|s| s.value().to_device(&device));
        Tensor::cat(vec![mean, var], 0)
    };
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_batch_norm(
        x.into_dispatch(),
        bn.gamma.val().into_dispatch(),
        bn.beta.val().into_dispatch(),
        stats.into_dispatch(),
        bn.epsilon,
        train,
        relu,
    ))
}

/// `bn(conv(x))`. Where BatchNorm uses its running statistics (inference, or a frozen layer) it
/// is an affine map per output channel, folded into the convolution's weights and bias, so the
/// pair is one convolution and no pass over its output.
pub fn conv_bn(conv: &Conv2d, bn: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    if uses_batch_stats(bn, &x.device()) {
        return bn.run(conv.run(x));
    }
    folded_conv_bn(conv, bn, x)
}

/// `relu(bn(conv(x)))`: [`conv_bn`], with the ReLU in BatchNorm's pass while it trains.
pub fn conv_bn_relu(conv: &Conv2d, bn: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    if uses_batch_stats(bn, &x.device()) {
        return bn.run_relu(conv.run(x));
    }
    relu(folded_conv_bn(conv, bn, x))
}

/// `bn(conv(x))` with BatchNorm's running statistics folded into the convolution.
fn folded_conv_bn(conv: &Conv2d, bn: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    let [mean, var] = [&bn.running_mean, &bn.running_var].map(|s| s.value().to_device(&device));
    let scale = bn.gamma.val() / (var + bn.epsilon).sqrt(); // [out]
    let shift = match &conv.bias {
        Some(b) => b.val() - mean,
        None => -mean,
    };
    let bias = shift * scale.clone() + bn.beta.val();
    let (weight, options) = (conv.weight.val(), conv_options(conv));
    if !runs_kernels(&device) {
        let channels = scale.dims()[0];
        let weight = weight * scale.reshape([channels, 1, 1, 1]);
        return burn::tensor::module::conv2d(x, weight, Some(bias), options);
    }
    Tensor::from_dispatch(<Dispatch as PanoOps>::pano_conv2d_scaled(
        x.into_dispatch(),
        weight.into_dispatch(),
        scale.into_dispatch(),
        bias.into_dispatch(),
        options,
    ))
}

/// Burn's `Conv2d` options. `Same` padding, which depends on the input size, is not used by
/// pano's networks.
fn conv_options(conv: &Conv2d) -> ConvOptions<2> {
    let (top, left, bottom, right) = match conv.padding {
        PaddingConfig2d::Explicit(top, left, bottom, right) => (top, left, bottom, right),
        PaddingConfig2d::Valid => (0, 0, 0, 0),
        PaddingConfig2d::Same => panic!("pano's convolutions pad explicitly, not `Same`"),
    };
    ConvOptions::new_with_padding(
        conv.stride,
        [(top, bottom), (left, right)],
        conv.dilation,
        conv.groups,
    )
}

/// [`conv2d`] for Burn's `Conv2d` module: the module's forward pass through these kernels.
pub trait Conv2dExt {
    /// The module's forward pass, as `Conv2d::forward`, through [`conv2d`].
    fn run(&self, x: Tensor<4>) -> Tensor<4>;
}

impl Conv2dExt for Conv2d {
    fn run(&self, x: Tensor<4>) -> Tensor<4> {
        conv2d(
            x,
            self.weight.val(),
            self.bias.as_ref().map(|b| b.val()),
            conv_options(self),
        )
    }
}

#[cfg(test)]
mod tests;
