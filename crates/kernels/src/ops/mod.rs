//! The kernels as a Burn backend extension: a backend trait implemented for flex (forward) and
//! for autodiff over flex (forward plus a hand-written backward node), following the pattern of
//! Burn's book, "Backend Extension" (tracel-ai/burn `burn-book/src/advanced/backend-extension`).

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, FloatTensorOps, ModuleOps};
use burn::backend::tensor::{FloatTensor, IntTensor};
use burn::backend::{Autodiff, Backend, Flex, TensorMetadata, backend_extension};
use burn::tensor::{DType, TensorData};

use crate::adam::{self, AdamStep};
use crate::conv::{self, ConvShape};
use crate::{cat, elu, norm, pool, relu, resample};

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

/// The kernel's view of a convolution, or `None` for what it does not cover (groups, other
/// element types), which Burn's own operation then computes.
fn conv_shape(x: &FlexTensor, weight: &FlexTensor, options: &ConvOptions<2>) -> Option<ConvShape> {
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
fn values(t: &FlexTensor) -> FlexTensor {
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

fn slice(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>().expect("a contiguous float32 tensor")
}

fn tensor(values: Vec<f32>, shape: impl Into<burn::tensor::Shape>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape.into()))
}

fn conv_forward(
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

fn relu_forward(x: &FlexTensor) -> FlexTensor {
    assert!(x.dtype() == DType::F32, "relu of a float32 tensor");
    let x = values(x);
    tensor(relu::forward(slice(&x)), x.shape())
}

fn add_relu_forward(a: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    assert!(
        a.dtype() == DType::F32 && b.dtype() == DType::F32 && a.shape() == b.shape(),
        "add_relu of two float32 tensors of one shape"
    );
    let (a, b) = (values(a), values(b));
    tensor(relu::add_forward(slice(&a), slice(&b)), a.shape())
}

fn cat_forward(a: &FlexTensor, b: &FlexTensor) -> FlexTensor {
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

fn elu_forward(x: &FlexTensor) -> FlexTensor {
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

fn norm_forward(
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
fn with_index<R>(index: &FlexTensor, f: impl FnOnce(IndexSlice<'_>) -> R) -> R {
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
enum IndexSlice<'a> {
    I32(&'a [i32]),
    I64(&'a [i64]),
}

fn resample_forward(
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
fn norm_supported(x: &FlexTensor) -> bool {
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
fn scaled_weights<B: Backend>(weight: FloatTensor<B>, scale: FloatTensor<B>) -> FloatTensor<B> {
    let channels = scale.shape()[0];
    B::float_mul(weight, B::float_reshape(scale, [channels, 1, 1, 1].into()))
}

/// [`PanoOps::pano_adam`] on flex tensors: in place where memory is unshared, copied otherwise.
fn adam_update(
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

/// The backward node of [`PanoOps::pano_conv2d`]; parents `[x, weight]` or `[x, weight, bias]`.
#[derive(Debug)]
struct ConvBackward;

impl<const N: usize> Backward<Flex, N> for ConvBackward {
    type State = (NodeId, NodeId, ConvShape);

    fn backward(
        self,
        ops: Ops<Self::State, N>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let (x_id, weight_id, g) = ops.state;
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let x = values(&checkpointer.retrieve_node_output::<FlexTensor>(x_id));
        let weight = values(&checkpointer.retrieve_node_output::<FlexTensor>(weight_id));
        let [node_x, node_weight, node_bias] =
            [0, 1, 2].map(|i| ops.parents.get(i).cloned().flatten());
        if let Some(node) = node_x {
            let mut dx = crate::zeroed(x.shape().num_elements());
            conv::backward_input(&g, slice(&weight), slice(&dy), &mut dx);
            grads.register::<Flex>(node.id, tensor(dx, x.shape()));
        }
        if let Some(node) = node_weight {
            let dw = conv::backward_weight(&g, slice(&x), slice(&dy));
            grads.register::<Flex>(node.id, tensor(dw, weight.shape()));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(
                node.id,
                tensor(conv::backward_bias(&g, slice(&dy)), [g.channels_out]),
            );
        }
    }
}

/// Record the convolution on the tape (when any input is tracked) and run it.
fn conv_tracked<C: CheckpointStrategy, const N: usize>(
    g: ConvShape,
    inputs: [FloatTensor<Autodiff<Flex, C>>; N],
) -> FloatTensor<Autodiff<Flex, C>> {
    let nodes = inputs.each_ref().map(|t| t.node());
    let forward = |inputs: &[FloatTensor<Autodiff<Flex, C>>; N]| {
        conv_forward(
            &g,
            inputs[0].primitive(),
            inputs[1].primitive(),
            None,
            inputs.get(2).map(|b| b.primitive()),
        )
    };
    match ConvBackward.prepare::<C>(nodes).compute_bound().stateful() {
        OpsKind::Tracked(mut prep) => {
            let state = (prep.checkpoint(&inputs[0]), prep.checkpoint(&inputs[1]), g);
            prep.finish(state, forward(&inputs))
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(&inputs)),
    }
}

/// The backward node of [`PanoOps::pano_relu`] (one parent) and [`PanoOps::pano_add_relu`] (two,
/// which share the gradient); its state is the output.
#[derive(Debug)]
struct ReluBackward;

impl<const N: usize> Backward<Flex, N> for ReluBackward {
    type State = FlexTensor;

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let y = ops.state;
        let g = tensor(relu::backward(slice(&y), slice(&dy)), y.shape());
        for node in ops.parents.into_iter().flatten() {
            grads.register::<Flex>(node.id, g.clone());
        }
    }
}

/// The backward node of [`PanoOps::pano_cat_channels`]; its state is `a`'s channel count.
#[derive(Debug)]
struct CatBackward;

impl Backward<Flex, 2> for CatBackward {
    type State = usize;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let [batch, c, h, w] = dy.shape().dims();
        let ca = ops.state;
        let (da, db) = cat::backward(slice(&dy), batch, ca * h * w);
        let [node_a, node_b] = ops.parents;
        if let Some(node) = node_a {
            grads.register::<Flex>(node.id, tensor(da, [batch, ca, h, w]));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, tensor(db, [batch, c - ca, h, w]));
        }
    }
}

/// The backward node of [`PanoOps::pano_elu`]; its state is the output.
#[derive(Debug)]
struct EluBackward;

impl Backward<Flex, 1> for EluBackward {
    type State = FlexTensor;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let [Some(node)] = ops.parents else { return };
        let y = ops.state;
        grads.register::<Flex>(
            node.id,
            tensor(elu::backward(slice(&y), slice(&dy)), y.shape()),
        );
    }
}

/// The backward node of [`PanoOps::pano_batch_norm`]; parents `[x, gamma, beta]`.
#[derive(Debug)]
struct NormBackward;

/// What [`NormBackward`] keeps.
#[derive(Clone, Debug)]
struct NormState {
    /// `x`'s checkpoint.
    x: NodeId,
    gamma: FlexTensor,
    /// β, where a ReLU followed (its gradient needs the output's sign).
    relu_beta: Option<FlexTensor>,
    stats: FlexTensor,
    epsilon: f64,
    /// Whether the statistics are the batch's own.
    batch_stats: bool,
}

impl Backward<Flex, 3> for NormBackward {
    type State = NormState;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let state = ops.state;
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let x = values(&checkpointer.retrieve_node_output::<FlexTensor>(state.x));
        let (gamma, stats) = (values(&state.gamma), values(&state.stats));
        let relu_beta = state.relu_beta.as_ref().map(values);
        let (dx, dgamma, dbeta) = norm::backward(
            slice(&x),
            x.shape()[0],
            slice(&gamma),
            slice(&stats),
            state.epsilon,
            state.batch_stats,
            relu_beta.as_ref().map(slice),
            slice(&dy),
        );
        let [node_x, node_gamma, node_beta] = ops.parents;
        let channels = gamma.shape();
        for (node, grad) in [
            (node_x, tensor(dx, x.shape())),
            (node_gamma, tensor(dgamma, channels.clone())),
            (node_beta, tensor(dbeta, channels)),
        ] {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, grad);
            }
        }
    }
}

/// The backward node of [`PanoOps::pano_resample`]; its state is the map and the input shape.
#[derive(Debug)]
struct ResampleBackward;

impl Backward<Flex, 1> for ResampleBackward {
    type State = (FlexTensor, FlexTensor, [usize; 4]);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let dy = values(&grads.consume::<Flex>(&ops.node));
        let [Some(node)] = ops.parents else { return };
        let (index, weight, [b, c, h, w]) = ops.state;
        let taps = weight.shape().num_elements() / (dy.shape().num_elements() / (b * c));
        let dx = with_index(&index, |index| match index {
            IndexSlice::I32(i) => resample::backward(slice(&dy), h * w, i, slice(&weight), taps),
            IndexSlice::I64(i) => resample::backward(slice(&dy), h * w, i, slice(&weight), taps),
        });
        grads.register::<Flex>(node.id, tensor(dx, [b, c, h, w]));
    }
}

impl<C: CheckpointStrategy> PanoOps for Autodiff<Flex, C> {
    fn pano_adam(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment1: FloatTensor<Self>,
        moment2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (param, moment1, moment2) = adam_update(
            param.into_primitive(),
            grad.primitive(),
            moment1.into_primitive(),
            moment2.into_primitive(),
            &step,
        );
        (
            FloatTensor::<Self>::new(param),
            FloatTensor::<Self>::new(moment1),
            FloatTensor::<Self>::new(moment2),
        )
    }

    fn pano_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        match conv_shape(x.primitive(), weight.primitive(), &options) {
            Some(g) => conv_tracked::<C, 2>(g, [x, weight]),
            None => <Self as ModuleOps<Self>>::conv2d(x, weight, None, options),
        }
    }

    fn pano_conv2d_bias(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        match conv_shape(x.primitive(), weight.primitive(), &options) {
            Some(g) => conv_tracked::<C, 3>(g, [x, weight, bias]),
            None => <Self as ModuleOps<Self>>::conv2d(x, weight, Some(bias), options),
        }
    }

    fn pano_conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        // Differentiable here: the factors fold into the weights with Burn's operations.
        Self::pano_conv2d_bias(x, scaled_weights::<Self>(weight, scale), bias, options)
    }

    fn pano_resample(
        x: FloatTensor<Self>,
        index: IntTensor<Self>,
        weight: FloatTensor<Self>,
        dst: [usize; 2],
    ) -> FloatTensor<Self> {
        let weight = values(weight.primitive());
        let index = index.to_contiguous();
        match ResampleBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let shape: [usize; 4] = x.primitive().shape().dims();
                let y = resample_forward(x.primitive(), &index, &weight, dst);
                prep.finish((index, weight, shape), y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(resample_forward(x.primitive(), &index, &weight, dst))
            }
        }
    }

    fn pano_channel_stats(x: FloatTensor<Self>) -> FloatTensor<Self> {
        FloatTensor::<Self>::new(Flex::pano_channel_stats(x.into_primitive()))
    }

    fn pano_batch_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        stats: FloatTensor<Self>,
        epsilon: f64,
        batch_stats: bool,
        relu: bool,
    ) -> FloatTensor<Self> {
        assert!(
            norm_supported(x.primitive()),
            "BatchNorm of a float32 tensor of rank ≥ 2"
        );
        let stats = stats.into_primitive();
        let nodes = [x.node(), gamma.node(), beta.node()];
        let forward = || {
            norm_forward(
                x.primitive(),
                gamma.primitive(),
                beta.primitive(),
                &stats,
                epsilon,
                relu,
            )
        };
        match NormBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(mut prep) => {
                let y = forward();
                let state = NormState {
                    x: prep.checkpoint(&x),
                    gamma: gamma.primitive().clone(),
                    relu_beta: relu.then(|| beta.primitive().clone()),
                    stats: stats.clone(),
                    epsilon,
                    batch_stats,
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward()),
        }
    }

    fn pano_relu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        output_tracked::<C, _, 1>(ReluBackward, [&x], || relu_forward(x.primitive()))
    }

    fn pano_add_relu(a: FloatTensor<Self>, b: FloatTensor<Self>) -> FloatTensor<Self> {
        output_tracked::<C, _, 2>(ReluBackward, [&a, &b], || {
            add_relu_forward(a.primitive(), b.primitive())
        })
    }

    fn pano_cat_channels(a: FloatTensor<Self>, b: FloatTensor<Self>) -> FloatTensor<Self> {
        let ca = a.primitive().shape().dims::<4>()[1];
        let y = cat_forward(a.primitive(), b.primitive());
        match CatBackward
            .prepare::<C>([a.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(ca, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn pano_max_pool_3x3_stride_2(x: FloatTensor<Self>) -> FloatTensor<Self> {
        // Burn's, which records the winning indices for the gradient.
        let (k, s, p) = ([pool::KERNEL; 2], [pool::STRIDE; 2], [pool::PADDING; 2]);
        <Self as ModuleOps<Self>>::max_pool2d(x, k, s, p, [1, 1], false)
    }

    fn pano_elu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        if x.primitive().dtype() != DType::F32 {
            let zero = 0.0.into();
            let pos = Self::float_clamp_min(x.clone(), zero);
            let neg = Self::float_exp(Self::float_clamp_max(x, zero));
            return Self::float_sub_scalar(Self::float_add(pos, neg), 1.0.into());
        }
        output_tracked::<C, _, 1>(EluBackward, [&x], || elu_forward(x.primitive()))
    }
}

/// Record an elementwise op whose backward node `op` needs only the output (kept as its state)
/// on the tape, when any input is tracked, and run `forward`.
fn output_tracked<C: CheckpointStrategy, B, const N: usize>(
    op: B,
    inputs: [&FloatTensor<Autodiff<Flex, C>>; N],
    forward: impl FnOnce() -> FlexTensor,
) -> FloatTensor<Autodiff<Flex, C>>
where
    B: Backward<Flex, N, State = FlexTensor>,
{
    match op
        .prepare::<C>(inputs.map(|t| t.node()))
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let y = forward();
            prep.finish(y.clone(), y)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward()),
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
