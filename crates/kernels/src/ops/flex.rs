//! The forward operations of [`super::PanoOps`] on flex: the kernels' view of each tensor and
//! the calls into them.

use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, FloatTensorOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, TensorMetadata};
use burn::tensor::{DType, TensorData};

use crate::adam::{self, AdamStep};
use crate::conv::{self, ConvShape};
use crate::{cat, elu, norm, pool, relu, resample};

use super::PanoOps;

/// The kernel's view of a convolution, or `None` for what it does not cover (groups, other
/// element types), which Burn's own operation then computes.
pub(super) fn conv_shape(
    x: &FlexTensor,
    weight: &FlexTensor,
    options: &ConvOptions<2>,
) -> Option<ConvShape> {
    if options.groups != 1 || x.dtype() != DType::F32 || weight.dtype() != DType::F32 {
        return None;
    }
    let [batch, channels_in, h, w] = x.shape().dims();
    let [channels_out, wc, kh, kw] = weight.shape().dims();
    assert_eq!(
        wc, channels_in,
        "conv2d: weight expects {wc} input channels, x has {channels_in}"
    );
    let out = |i: usize, size: usize, k: usize| {
        let (begin, end) = options.padding[i];
        (size + begin + end - options.dilation[i] * (k - 1) - 1) / options.stride[i] + 1
    };
    Some(ConvShape {
        batch,
        channels_in,
        input: [h, w],
        channels_out,
        kernel: [kh, kw],
        stride: options.stride,
        padding: [options.padding[0].0, options.padding[1].0],
        dilation: options.dilation,
        out: [out(0, h, kh), out(1, w, kw)],
    })
}

/// The values of a float32 tensor, contiguous.
pub(super) fn values(t: &FlexTensor) -> FlexTensor {
    t.to_contiguous()
}

/// `t`'s values, contiguous, without a copy where `t` already is (so that a uniquely owned
/// tensor stays unique and can be written in place).
fn into_values(t: FlexTensor) -> FlexTensor {
    let whole = t.layout().start_offset() == 0
        && t.bytes().len() == t.shape().num_elements() * std::mem::size_of::<f32>();
    if t.is_contiguous() && whole {
        t
    } else {
        t.to_contiguous()
    }
}

pub(super) fn slice(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>().expect("a contiguous float32 tensor")
}

pub(super) fn tensor(values: Vec<f32>, shape: impl Into<burn::tensor::Shape>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape.into()))
}

pub(super) fn conv_forward(
    g: &ConvShape,
    x: &FlexTensor,
    weight: &FlexTensor,
    scale: Option<&FlexTensor>,
    bias: Option<&FlexTensor>,
) -> FlexTensor {
    let (x, weight) = (values(x), values(weight));
    let (scale, bias) = (scale.map(values), bias.map(values));
    let mut y = crate::zeroed(g.batch * g.channels_out * g.out[0] * g.out[1]);
    let affine = conv::Affine {
        scale: scale.as_ref().map(slice),
        bias: bias.as_ref().map(slice),
    };
    conv::forward(g, slice(&x), slice(&weight), affine, &mut y);
    tensor(y, [g.batch, g.channels_out, g.out[0], g.out[1]])
}

pub(super) fn relu_forward(x: &FlexTensor) -> FlexTensor {
    assert!(x.dtype() == DType::F32, "relu of a float32 tensor");
    let x = values(x);
    tensor(relu::forward(slice(&x)), x.shape())
}

pub(super) fn add_relu_forward(a: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    assert!(
        a.dtype() == DType::F32 && b.dtype() == DType::F32 && a.shape() == b.shape(),
        "add_relu of two float32 tensors of one shape"
    );
    let (a, b) = (values(a), values(b));
    tensor(relu::add_forward(slice(&a), slice(&b)), a.shape())
}

pub(super) fn cat_forward(a: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    let [batch, ca, h, w] = a.shape().dims();
    let [batch_b, cb, h_b, w_b] = b.shape().dims();
    assert!(
        a.dtype() == DType::F32 && b.dtype() == DType::F32 && [batch, h, w] == [batch_b, h_b, w_b],
        "cat of two float32 [batch, ·, h, w] tensors of one batch, height and width"
    );
    let (a, b) = (values(a), values(b));
    tensor(
        cat::forward(slice(&a), slice(&b), batch),
        [batch, ca + cb, h, w],
    )
}

pub(super) fn elu_forward(x: &FlexTensor) -> FlexTensor {
    let x = values(x);
    tensor(elu::forward(slice(&x)), x.shape())
}

fn stats_forward(x: &FlexTensor) -> FlexTensor {
    let x = values(x);
    let [batch, channels] = [x.shape()[0], x.shape()[1]];
    tensor(
        norm::channel_stats(slice(&x), batch, channels),
        [2 * channels],
    )
}

pub(super) fn norm_forward(
    x: &FlexTensor,
    gamma: &FlexTensor,
    beta: &FlexTensor,
    stats: &FlexTensor,
    epsilon: f64,
    relu: bool,
) -> FlexTensor {
    let (x, gamma, beta, stats) = (values(x), values(gamma), values(beta), values(stats));
    let y = norm::forward(
        slice(&x),
        x.shape()[0],
        slice(&gamma),
        slice(&beta),
        slice(&stats),
        epsilon,
        relu,
    );
    tensor(y, x.shape())
}

/// Run `f` on the resampling index as a slice of its integer type (int32 or int64).
pub(super) fn with_index<R>(index: &FlexTensor, f: impl FnOnce(IndexSlice<'_>) -> R) -> R {
    let index = index.to_contiguous();
    match index.dtype() {
        DType::I32 => f(IndexSlice::I32(
            index.as_slice::<i32>().expect("contiguous"),
        )),
        DType::I64 => f(IndexSlice::I64(
            index.as_slice::<i64>().expect("contiguous"),
        )),
        other => panic!("a resampling index of int32 or int64, not {other:?}"),
    }
}

/// A resampling index in either integer width.
pub(super) enum IndexSlice<'a> {
    I32(&'a [i32]),
    I64(&'a [i64]),
}

pub(super) fn resample_forward(
    x: &FlexTensor,
    index: &FlexTensor,
    weight: &FlexTensor,
    dst: [usize; 2],
) -> FlexTensor {
    let (x, weight) = (values(x), values(weight));
    let [b, c, h, w] = x.shape().dims();
    let taps = weight.shape().num_elements() / (dst[0] * dst[1]);
    let y = with_index(index, |index| match index {
        IndexSlice::I32(i) => resample::forward(slice(&x), h * w, i, slice(&weight), taps),
        IndexSlice::I64(i) => resample::forward(slice(&x), h * w, i, slice(&weight), taps),
    });
    tensor(y, [b, c, dst[0], dst[1]])
}

/// Whether the BatchNorm kernels cover these inputs (float32, rank ≥ 2).
pub(super) fn norm_supported(x: &FlexTensor) -> bool {
    x.dtype() == DType::F32 && x.shape().num_dims() >= 2
}

fn flex_conv(
    x: FlexTensor,
    weight: FlexTensor,
    bias: Option<FlexTensor>,
    options: ConvOptions<2>,
) -> FlexTensor {
    match conv_shape(&x, &weight, &options) {
        Some(g) => conv_forward(&g, &x, &weight, None, bias.as_ref()),
        None => Flex::conv2d(x, weight, bias, options),
    }
}

/// `weight` `[channels_out, …]` with output channel `o`'s weights times `scale[o]`, in Burn's
/// operations (where the convolution is not this crate's, or must be differentiated).
pub(super) fn scaled_weights<B: Backend>(
    weight: FloatTensor<B>,
    scale: FloatTensor<B>,
) -> FloatTensor<B> {
    let channels = scale.shape()[0];
    B::float_mul(weight, B::float_reshape(scale, [channels, 1, 1, 1].into()))
}

/// [`PanoOps::pano_adam`] on flex tensors: in place where memory is unshared, copied otherwise.
pub(super) fn adam_update(
    param: FlexTensor,
    grad: &FlexTensor,
    moment1: FlexTensor,
    moment2: FlexTensor,
    step: &AdamStep,
) -> (FlexTensor, FlexTensor, FlexTensor) {
    assert!(
        [&param, grad, &moment1, &moment2]
            .iter()
            .all(|t| t.dtype() == DType::F32 && t.shape() == param.shape()),
        "Adam: a float32 parameter, gradient and moments of one shape"
    );
    let grad = values(grad);
    let [mut param, mut moment1, mut moment2] = [param, moment1, moment2].map(into_values);
    adam::update(
        step,
        param.storage_mut(),
        moment1.storage_mut(),
        moment2.storage_mut(),
        slice(&grad),
    );
    (param, moment1, moment2)
}

impl PanoOps for Flex {
    fn pano_adam(
        param: FlexTensor,
        grad: FlexTensor,
        moment1: FlexTensor,
        moment2: FlexTensor,
        step: AdamStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        adam_update(param, &grad, moment1, moment2, &step)
    }

    fn pano_conv2d(x: FlexTensor, weight: FlexTensor, options: ConvOptions<2>) -> FlexTensor {
        flex_conv(x, weight, None, options)
    }

    fn pano_conv2d_bias(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        options: ConvOptions<2>,
    ) -> FlexTensor {
        flex_conv(x, weight, Some(bias), options)
    }

    fn pano_conv2d_scaled(
        x: FlexTensor,
        weight: FlexTensor,
        scale: FlexTensor,
        bias: FlexTensor,
        options: ConvOptions<2>,
    ) -> FlexTensor {
        match conv_shape(&x, &weight, &options) {
            Some(g) => conv_forward(&g, &x, &weight, Some(&scale), Some(&bias)),
            None => Flex::conv2d(
                x,
                scaled_weights::<Flex>(weight, scale),
                Some(bias),
                options,
            ),
        }
    }

    fn pano_resample(
        x: FlexTensor,
        index: FlexTensor,
        weight: FlexTensor,
        dst: [usize; 2],
    ) -> FlexTensor {
        resample_forward(&x, &index, &weight, dst)
    }

    fn pano_channel_stats(x: FlexTensor) -> FlexTensor {
        assert!(
            norm_supported(&x),
            "channel statistics of a float32 tensor of rank ≥ 2"
        );
        stats_forward(&x)
    }

    fn pano_batch_norm(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        stats: FlexTensor,
        epsilon: f64,
        _batch_stats: bool,
        relu: bool,
    ) -> FlexTensor {
        assert!(
            norm_supported(&x),
            "BatchNorm of a float32 tensor of rank ≥ 2"
        );
        norm_forward(&x, &gamma, &beta, &stats, epsilon, relu)
    }

    fn pano_relu(x: FlexTensor) -> FlexTensor {
        relu_forward(&x)
    }

    fn pano_add_relu(a: FlexTensor, b: FlexTensor) -> FlexTensor {
        add_relu_forward(&a, &b)
    }

    fn pano_cat_channels(a: FlexTensor, b: FlexTensor) -> FlexTensor {
        cat_forward(&a, &b)
    }

    fn pano_max_pool_3x3_stride_2(x: FlexTensor) -> FlexTensor {
        let [b, c, h, w] = x.shape().dims();
        assert!(x.dtype() == DType::F32, "max-pooling of a float32 tensor");
        let x = values(&x);
        let y = pool::forward(slice(&x), h, w);
        tensor(y, [b, c, pool::out_size(h), pool::out_size(w)])
    }

    fn pano_elu(x: FlexTensor) -> FlexTensor {
        match x.dtype() {
            DType::F32 => elu_forward(&x),
            _ => Flex::float_sub_scalar(
                Flex::float_add(
                    Flex::float_clamp_min(x.clone(), 0.0.into()),
                    Flex::float_exp(Flex::float_clamp_max(x, 0.0.into())),
                ),
                1.0.into(),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float32_convolutions_with_one_group_take_the_kernel_path() {
        let x = tensor(vec![0.0; 2 * 3 * 5 * 6], [2, 3, 5, 6]);
        let w = tensor(vec![0.0; 4 * 3 * 3 * 3], [4, 3, 3, 3]);
        let options = ConvOptions::new_with_padding([2, 1], [(1, 0), (1, 1)], [1, 1], 1);
        let g = conv_shape(&x, &w, &options).expect("the kernel covers it");
        // (5 + 1 + 0 − 3) / 2 + 1 = 2 rows, (6 + 2 − 3) + 1 = 6 columns
        assert_eq!((g.out, g.padding), ([2, 6], [1, 1]));
        let grouped = ConvOptions::new([1, 1], [1, 1], [1, 1], 3);
        assert!(conv_shape(&x, &tensor(vec![0.0; 3 * 9], [3, 1, 3, 3]), &grouped).is_none());
    }
}
