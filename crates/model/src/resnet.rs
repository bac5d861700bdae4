//! torchvision ResNet (v1.5: the stride of a bottleneck is on its 3×3) without `avgpool`/`fc`,
//! cut into the five feature stages of UniFuse `networks/resnet.py`.
//!
//! Field names are torchvision's attribute names, so the state-dict keys are the Burn paths
//! (`conv1`, `bn1`, `layer1.0.conv2`, ...) except `downsample.{0,1}` (see `weights.rs`).

use burn::nn::BatchNorm;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::ops::MaxPoolOptions;
use pano_kernels::{add_relu, conv_bn, conv_bn_relu, max_pool_3x3_stride_2};

use crate::layers::{batch_norm, conv_flops, encoder_conv};
use crate::padding::ErpPadding;

/// The residual block type of a ResNet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BlockKind {
    /// Two 3×3 convolutions (ResNet-18/34), expansion 1.
    Basic,
    /// 1×1, 3×3 (strided), 1×1 ×4 (ResNet-50/101/152), expansion 4.
    Bottleneck,
}

impl BlockKind {
    /// Output channels of a block divided by its width.
    pub fn expansion(self) -> usize {
        match self {
            BlockKind::Basic => 1,
            BlockKind::Bottleneck => 4,
        }
    }
}

/// `downsample`: 1×1 strided convolution and BatchNorm on the identity path (PyTorch
/// `downsample.0`, `downsample.1`).
#[derive(Module, Debug)]
pub struct Downsample {
    conv: Conv2d,
    bn: BatchNorm,
}

impl Downsample {
    fn new(channels: [usize; 2], stride: usize, device: &Device) -> Self {
        Self {
            conv: encoder_conv(channels, 1, stride, 1, ErpPadding::Zero, device),
            bn: batch_norm(channels[1], device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv_bn(&self.conv, &self.bn, x)
    }
}

/// torchvision `BasicBlock`.
#[derive(Module, Debug)]
pub struct BasicBlock {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
    downsample: Option<Downsample>,
    #[module(skip)]
    padding: ErpPadding,
}

/// torchvision `Bottleneck` (v1.5).
#[derive(Module, Debug)]
pub struct Bottleneck {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
    conv3: Conv2d,
    bn3: BatchNorm,
    downsample: Option<Downsample>,
    #[module(skip)]
    padding: ErpPadding,
}

/// One residual block of either kind.
#[derive(Module, Debug)]
pub enum Block {
    /// ResNet-18/34.
    Basic(BasicBlock),
    /// ResNet-50/101/152.
    Bottleneck(Bottleneck),
}

/// Configuration of one residual [`Block`].
#[derive(Config, Debug)]
pub struct BlockConfig {
    /// Input channels.
    pub channels_in: usize,
    /// Width: the output has `width · expansion` channels.
    pub width: usize,
    /// Stride (1 or 2).
    pub stride: usize,
    /// Basic or bottleneck.
    #[config(default = "BlockKind::Basic")]
    pub kind: BlockKind,
    /// The horizontal padding of the 3×3 convolutions.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl BlockConfig {
    /// Build the block. A `downsample` is added when the stride or channel count changes, as
    /// torchvision does.
    pub fn init(&self, device: &Device) -> Block {
        let out = self.width * self.kind.expansion();
        let downsample = (self.stride != 1 || self.channels_in != out)
            .then(|| Downsample::new([self.channels_in, out], self.stride, device));
        let (c_in, w, s, p) = (self.channels_in, self.width, self.stride, self.padding);
        match self.kind {
            BlockKind::Basic => Block::Basic(BasicBlock {
                conv1: encoder_conv([c_in, w], 3, s, 1, p, device),
                bn1: batch_norm(w, device),
                conv2: encoder_conv([w, w], 3, 1, 1, p, device),
                bn2: batch_norm(w, device),
                downsample,
                padding: p,
            }),
            BlockKind::Bottleneck => Block::Bottleneck(Bottleneck {
                conv1: encoder_conv([c_in, w], 1, 1, 1, p, device),
                bn1: batch_norm(w, device),
                conv2: encoder_conv([w, w], 3, s, 1, p, device),
                bn2: batch_norm(w, device),
                conv3: encoder_conv([w, out], 1, 1, 1, p, device),
                bn3: batch_norm(out, device),
                downsample,
                padding: p,
            }),
        }
    }
}

impl Block {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]) and the output size.
    pub(crate) fn flops(&self, hw: [usize; 2]) -> (f64, [usize; 2]) {
        let (convs, downsample) = match self {
            Block::Basic(b) => (vec![&b.conv1, &b.conv2], &b.downsample),
            Block::Bottleneck(b) => (vec![&b.conv1, &b.conv2, &b.conv3], &b.downsample),
        };
        let mut total = downsample
            .as_ref()
            .map_or(0.0, |d| conv_flops(&d.conv, hw).0);
        let mut at = hw;
        for conv in convs {
            let (flops, out) = conv_flops(conv, at);
            total += flops;
            at = out;
        }
        (total, at)
    }

    /// # Shapes
    /// - input: `[batch, channels_in, height, width]`
    /// - output: `[batch, width · expansion, height / stride, width / stride]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let (y, downsample) = match self {
            Block::Basic(b) => {
                let y = conv_bn_relu(&b.conv1, &b.bn1, b.padding.input(&b.conv1, x.clone()));
                let y = b.padding.input(&b.conv2, y);
                (conv_bn(&b.conv2, &b.bn2, y), &b.downsample)
            }
            Block::Bottleneck(b) => {
                let y = conv_bn_relu(&b.conv1, &b.bn1, x.clone());
                let y = conv_bn_relu(&b.conv2, &b.bn2, b.padding.input(&b.conv2, y));
                (conv_bn(&b.conv3, &b.bn3, y), &b.downsample)
            }
        };
        let identity = match downsample {
            Some(d) => d.forward(x),
            None => x,
        };
        add_relu(y, identity)
    }
}

/// A torchvision ResNet trunk: `conv1 → bn1 → relu` (feature 0), `maxpool → layer1`
/// (feature 1), `layer2`, `layer3`, `layer4` (features 2–4).
#[derive(Module, Debug)]
pub struct ResNet {
    conv1: Conv2d,
    bn1: BatchNorm,
    layer1: Vec<Block>,
    layer2: Vec<Block>,
    layer3: Vec<Block>,
    layer4: Vec<Block>,
    #[module(skip)]
    padding: ErpPadding,
}

/// Configuration of a [`ResNet`] trunk.
#[derive(Config, Debug)]
pub struct ResNetConfig {
    /// Blocks per stage, e.g. `[2, 2, 2, 2]` for ResNet-18.
    pub blocks: [usize; 4],
    /// Basic or bottleneck blocks.
    pub kind: BlockKind,
    /// The horizontal padding of the convolutions and of the stem's max pooling.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

/// Widths of the four stages (before expansion).
const STAGE_WIDTHS: [usize; 4] = [64, 128, 256, 512];

impl ResNetConfig {
    /// Build the trunk with torchvision's initialisation.
    pub fn init(&self, device: &Device) -> ResNet {
        let mut channels = 64;
        // Stage `i`; called in order, since each stage starts from the previous one's channels.
        let mut stage = |i: usize| -> Vec<Block> {
            (0..self.blocks[i])
                .map(|j| {
                    let stride = if j == 0 && i > 0 { 2 } else { 1 };
                    let block = BlockConfig::new(channels, STAGE_WIDTHS[i], stride)
                        .with_kind(self.kind)
                        .with_padding(self.padding)
                        .init(device);
                    channels = STAGE_WIDTHS[i] * self.kind.expansion();
                    block
                })
                .collect()
        };
        ResNet {
            conv1: encoder_conv([3, 64], 7, 2, 1, self.padding, device),
            bn1: batch_norm(64, device),
            layer1: stage(0),
            layer2: stage(1),
            layer3: stage(2),
            layer4: stage(3),
            padding: self.padding,
        }
    }
}

impl ResNet {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        let (mut total, stem) = conv_flops(&self.conv1, hw);
        let mut at = stem.map(|n| n.div_ceil(2)); // maxpool 3×3 / 2
        let blocks = self
            .layer1
            .iter()
            .chain(&self.layer2)
            .chain(&self.layer3)
            .chain(&self.layer4);
        for block in blocks {
            let (flops, out) = block.flops(at);
            total += flops;
            at = out;
        }
        total
    }

    /// The five skip features (UniFuse `networks/resnet.py`, `networks/mobilenet.py`).
    ///
    /// # Shapes
    /// - input: `[batch, 3, h, w]`
    /// - output: strides 2, 4, 8, 16, 32; channels 64, 64·e, 128·e, 256·e, 512·e with
    ///   expansion e (1 for basic blocks, 4 for bottlenecks)
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 5] {
        let x = self.padding.input(&self.conv1, x);
        let f0 = conv_bn_relu(&self.conv1, &self.bn1, x); // [b, 64, h/2, w/2]
        let run = |x: Tensor<4>, layer: &[Block]| layer.iter().fold(x, |x, b| b.forward(x));
        let f1 = run(self.max_pool(f0.clone()), &self.layer1); // [b, 64e, h/4, w/4]
        let f2 = run(f1.clone(), &self.layer2); // [b, 128e, h/8, w/8]
        let f3 = run(f2.clone(), &self.layer3); // [b, 256e, h/16, w/16]
        let f4 = run(f3.clone(), &self.layer4); // [b, 512e, h/32, w/32]
        [f0, f1, f2, f3, f4]
    }

    /// The stem's 3×3 / 2 max pooling, padded 1. Its input follows a ReLU, so zero padding
    /// equals PyTorch's `-inf` padding: with [`ErpPadding::Circular`] the wrapped columns are
    /// put in front and only the rows are padded.
    fn max_pool(&self, f0: Tensor<4>) -> Tensor<4> {
        match self.padding {
            ErpPadding::Zero => max_pool_3x3_stride_2(f0),
            ErpPadding::Circular => burn::tensor::module::max_pool2d(
                self.padding.columns(f0, 1),
                MaxPoolOptions::new([3, 3])
                    .with_stride([2, 2])
                    .with_padding([1, 0]),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_have_torchvision_shapes() {
        let device = Device::flex();
        let x = Tensor::<4>::zeros([2, 16, 8, 16], &device);
        let basic = BlockConfig::new(16, 32, 2).init(&device);
        assert_eq!(basic.forward(x.clone()).dims(), [2, 32, 4, 8]);
        let bottleneck = BlockConfig::new(16, 8, 2)
            .with_kind(BlockKind::Bottleneck)
            .init(&device);
        assert_eq!(bottleneck.forward(x).dims(), [2, 32, 4, 8]);
    }

    #[test]
    fn identity_blocks_have_no_downsample() {
        let device = Device::flex();
        let Block::Basic(b) = BlockConfig::new(8, 8, 1).init(&device) else {
            panic!("basic block expected")
        };
        assert!(b.downsample.is_none());
    }
}
