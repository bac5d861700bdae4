//! [`super::PanoOps`] on the autodiff backend over flex: each operation's forward on flex and
//! its hand-written backward node.

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, FloatTensorOps, ModuleOps};
use burn::backend::tensor::{FloatTensor, IntTensor};
use burn::backend::{Autodiff, Flex, TensorMetadata};
use burn::tensor::DType;

use crate::adam::AdamStep;
use crate::conv::{self, ConvShape};
use crate::{cat, elu, norm, pool, relu, resample};

use super::PanoOps;
use super::flex::{
    IndexSlice, adam_update, add_relu_forward, cat_forward, conv_forward, conv_shape, elu_forward,
    norm_forward, norm_supported, relu_forward, resample_forward, scaled_weights, slice, tensor,
    values, with_index,
};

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
