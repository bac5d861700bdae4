//! The kernels as a Burn backend extension: a backend trait implemented for flex (forward) and
//! for autodiff over flex (forward plus a hand-written backward node), following the pattern of
//! Burn's book, "Backend Extension" (tracel-ai/burn `burn-book/src/advanced/backend-extension`).
//!
//! [`PanoOps`] is declared here; [`flex`] implements its forward operations on flex, and
//! [`autodiff`] the autodiff backend's, each with its backward node (the layout of Burn's
//! extension examples: the trait, the forward, the backward).

mod autodiff;
mod flex;

use burn::backend::ops::ConvOptions;
use burn::backend::tensor::{FloatTensor, IntTensor};
use burn::backend::{Backend, backend_extension};

use crate::adam::AdamStep;

/// The operations this crate implements for flex.
#[backend_extension(Flex, Autodiff)]
pub trait PanoOps: Backend {
    /// `conv2d(x, weight, None, options)`, as Burn's `module::conv2d`.
    fn pano_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `conv2d(x, weight, Some(bias), options)`, as Burn's `module::conv2d`.
    fn pano_conv2d_bias(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `conv2d(x, weight · scale, Some(bias), options)` with one factor of `scale` per output
    /// channel (BatchNorm with running statistics folded in), never differentiated on flex:
    /// the factors apply to the output as it is written ([`conv::Affine`]).
    fn pano_conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// ELU with α = 1.
    fn pano_elu(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// ReLU of a float32 tensor.
    fn pano_relu(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `relu(a + b)` of two float32 tensors of one shape.
    fn pano_add_relu(a: FloatTensor<Self>, b: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `cat([a, b], 1)` of two float32 `[batch, ·, h, w]` tensors of one batch, height and width.
    fn pano_cat_channels(a: FloatTensor<Self>, b: FloatTensor<Self>) -> FloatTensor<Self>;

    /// [`crate::max_pool_3x3_stride_2`] of a float32 `[batch, channels, h, w]` tensor.
    fn pano_max_pool_3x3_stride_2(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// The sparse resampling of [`crate::resample`]: `x` `[b, c, h, w]` to `[b, c, dst]`, each
    /// output pixel `Σₜ weight[p, t] · x[index[p, t]]`.
    fn pano_resample(
        x: FloatTensor<Self>,
        index: IntTensor<Self>,
        weight: FloatTensor<Self>,
        dst: [usize; 2],
    ) -> FloatTensor<Self>;

    /// Per-channel mean and biased variance of `x` (`[batch, channels, …]`) as one `[2·channels]`
    /// tensor, means first; never differentiated.
    fn pano_channel_stats(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// BatchNorm of `x` with the statistics `stats` (laid out as
    /// [`pano_channel_stats`](PanoOps::pano_channel_stats)), then ReLU with `relu`;
    /// `batch_stats` says the statistics are `x`'s own, so that the gradient flows through
    /// them too.
    fn pano_batch_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        stats: FloatTensor<Self>,
        epsilon: f64,
        batch_stats: bool,
        relu: bool,
    ) -> FloatTensor<Self>;

    /// One Adam step: the updated `(param, moment1, moment2)` from the gradient `grad`, each
    /// written over its input where that input's memory is not shared. Never differentiated.
    fn pano_adam(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment1: FloatTensor<Self>,
        moment2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}
