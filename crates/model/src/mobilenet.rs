//! torchvision MobileNetV2 (width 1.0) `features[0..18]`, without the final 1×1 convolution to
//! 1280 channels and the classifier, cut into five feature stages as in UniFuse
//! `networks/mobilenet.py`.
//!
//! The modules mirror torchvision's `nn.Sequential`s so that state-dict keys are the Burn paths
//! up to the `.0`/`.1` of a conv-BN-ReLU6 triple (see `weights.rs`).

use burn::nn::BatchNorm;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::activation::relu6;
use pano_kernels::{BatchNormExt, Conv2dExt, conv_bn};

use crate::layers::{batch_norm, conv_flops, encoder_conv};
use crate::padding::ErpPadding;

/// torchvision `Conv2dNormActivation` with ReLU6 (PyTorch keys `.0` conv, `.1` BN).
#[derive(Module, Debug)]
pub struct ConvBnRelu6 {
    conv: Conv2d,
    bn: BatchNorm,
    #[module(skip)]
    padding: ErpPadding,
}

impl ConvBnRelu6 {
    fn new(
        channels: [usize; 2],
        [kernel, stride, groups]: [usize; 3],
        p: ErpPadding,
        d: &Device,
    ) -> Self {
        Self {
            conv: encoder_conv(channels, kernel, stride, groups, p, d),
            bn: batch_norm(channels[1], d),
            padding: p,
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.padding.input(&self.conv, x);
        relu6(conv_bn(&self.conv, &self.bn, x))
    }
}

/// One entry of torchvision's `InvertedResidual.conv` Sequential.
#[derive(Module, Debug)]
pub enum IrLayer {
    /// 1×1 expansion or 3×3 depthwise convolution, BN, ReLU6.
    ConvBnRelu6(ConvBnRelu6),
    /// The linear 1×1 projection.
    Conv(Conv2d),
    /// The BatchNorm after the projection.
    Norm(BatchNorm),
}

/// torchvision `InvertedResidual`: `[expand 1×1 (if t ≠ 1)], depthwise 3×3, project 1×1, BN`,
/// plus the input when the stride is 1 and the channel count is kept.
#[derive(Module, Debug)]
pub struct InvertedResidual {
    conv: Vec<IrLayer>,
    residual: bool,
}

/// Configuration of an [`InvertedResidual`].
#[derive(Config, Debug)]
pub struct InvertedResidualConfig {
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Stride of the depthwise convolution (1 or 2).
    pub stride: usize,
    /// Expansion ratio `t`.
    pub expand_ratio: usize,
    /// The horizontal padding of the depthwise convolution.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl InvertedResidualConfig {
    /// Build the block with torchvision's initialisation.
    pub fn init(&self, device: &Device) -> InvertedResidual {
        let hidden = self.channels_in * self.expand_ratio;
        let mut conv = Vec::with_capacity(4);
        if self.expand_ratio != 1 {
            conv.push(IrLayer::ConvBnRelu6(ConvBnRelu6::new(
                [self.channels_in, hidden],
                [1, 1, 1],
                self.padding,
                device,
            )));
        }
        conv.push(IrLayer::ConvBnRelu6(ConvBnRelu6::new(
            [hidden, hidden],
            [3, self.stride, hidden],
            self.padding,
            device,
        )));
        conv.push(IrLayer::Conv(encoder_conv(
            [hidden, self.channels_out],
            1,
            1,
            1,
            self.padding,
            device,
        )));
        conv.push(IrLayer::Norm(batch_norm(self.channels_out, device)));
        InvertedResidual {
            conv,
            residual: self.stride == 1 && self.channels_in == self.channels_out,
        }
    }
}

impl InvertedResidual {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]) and the output size.
    pub(crate) fn flops(&self, hw: [usize; 2]) -> (f64, [usize; 2]) {
        let (mut total, mut at) = (0.0, hw);
        for layer in &self.conv {
            let conv = match layer {
                IrLayer::ConvBnRelu6(l) => &l.conv,
                IrLayer::Conv(c) => c,
                IrLayer::Norm(_) => continue,
            };
            let (flops, out) = conv_flops(conv, at);
            total += flops;
            at = out;
        }
        (total, at)
    }

    /// # Shapes
    /// - input: `[batch, channels_in, height, width]`
    /// - output: `[batch, channels_out, height / stride, width / stride]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let input = self.residual.then(|| x.clone());
        let y = self.conv.iter().fold(x, |y, layer| match layer {
            IrLayer::ConvBnRelu6(l) => l.forward(y),
            IrLayer::Conv(c) => c.run(y),
            IrLayer::Norm(n) => n.run(y),
        });
        match input {
            Some(x) => x + y,
            None => y,
        }
    }
}

/// One entry of torchvision's `MobileNetV2.features`.
#[derive(Module, Debug)]
pub enum MobileLayer {
    /// `features.0`: 3×3 stride-2 convolution 3 → 32, BN, ReLU6.
    Stem(ConvBnRelu6),
    /// `features.1..=17`.
    Block(InvertedResidual),
}

/// MobileNetV2 `features[0..18]`.
#[derive(Module, Debug)]
pub struct MobileNetV2 {
    features: Vec<MobileLayer>,
}

/// The standard MobileNetV2 table: expansion `t`, channels `c`, repeats `n`, first stride `s`.
const INVERTED_RESIDUAL_SETTING: [[usize; 4]; 7] = [
    [1, 16, 1, 1],
    [6, 24, 2, 2],
    [6, 32, 3, 2],
    [6, 64, 4, 2],
    [6, 96, 3, 1],
    [6, 160, 3, 2],
    [6, 320, 1, 1],
];

/// Channels of `features.0`.
const STEM_CHANNELS: usize = 32;

/// The last `features` index of each of the five stages (UniFuse `networks/resnet.py`,
/// `networks/mobilenet.py`: 0–1, 2–3, 4–6, 7–13, 14–17).
const STAGE_ENDS: [usize; 5] = [1, 3, 6, 13, 17];

/// Configuration of [`MobileNetV2`] (the standard width-1.0 network; nothing to choose).
#[derive(Config, Debug)]
pub struct MobileNetV2Config {
    /// The horizontal padding of the 3×3 convolutions.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl MobileNetV2Config {
    /// Build the trunk with torchvision's initialisation.
    pub fn init(&self, device: &Device) -> MobileNetV2 {
        let mut features = vec![MobileLayer::Stem(ConvBnRelu6::new(
            [3, STEM_CHANNELS],
            [3, 2, 1],
            self.padding,
            device,
        ))];
        let mut channels = STEM_CHANNELS;
        for [t, c, n, s] in INVERTED_RESIDUAL_SETTING {
            for i in 0..n {
                let stride = if i == 0 { s } else { 1 };
                features.push(MobileLayer::Block(
                    InvertedResidualConfig::new(channels, c, stride, t)
                        .with_padding(self.padding)
                        .init(device),
                ));
                channels = c;
            }
        }
        MobileNetV2 { features }
    }
}

impl MobileNetV2 {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        let (mut total, mut at) = (0.0, hw);
        for layer in &self.features {
            let (flops, out) = match layer {
                MobileLayer::Stem(stem) => conv_flops(&stem.conv, at),
                MobileLayer::Block(block) => block.flops(at),
            };
            total += flops;
            at = out;
        }
        total
    }

    /// The weight of the first convolution (`features.0.0`).
    #[cfg(test)]
    pub(crate) fn stem_weight(&self) -> Tensor<4> {
        match &self.features[0] {
            MobileLayer::Stem(stem) => stem.conv.weight.val(),
            MobileLayer::Block(_) => unreachable!("features.0 is the stem"),
        }
    }

    /// The five skip features (UniFuse `networks/resnet.py`, `networks/mobilenet.py`).
    ///
    /// # Shapes
    /// - input: `[batch, 3, h, w]`
    /// - output: strides 2, 4, 8, 16, 32 with 16, 24, 32, 96, 320 channels
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 5] {
        let mut x = x;
        let mut start = 0;
        let mut features = Vec::with_capacity(STAGE_ENDS.len());
        for end in STAGE_ENDS {
            for layer in &self.features[start..=end] {
                x = match layer {
                    MobileLayer::Stem(stem) => stem.forward(x),
                    MobileLayer::Block(block) => block.forward(x),
                };
            }
            features.push(x.clone());
            start = end + 1;
        }
        features.try_into().expect("one feature per stage")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverted_residuals_have_torchvision_shapes() {
        let device = Device::flex();
        let x = Tensor::<4>::zeros([2, 32, 8, 16], &device);
        let t1 = InvertedResidualConfig::new(32, 16, 1, 1).init(&device);
        assert_eq!(t1.conv.len(), 3);
        assert!(!t1.residual);
        assert_eq!(t1.forward(x.clone()).dims(), [2, 16, 8, 16]);
        let t6 = InvertedResidualConfig::new(32, 32, 1, 6).init(&device);
        assert_eq!(t6.conv.len(), 4);
        assert!(t6.residual);
        assert_eq!(t6.forward(x.clone()).dims(), [2, 32, 8, 16]);
        let strided = InvertedResidualConfig::new(32, 24, 2, 6).init(&device);
        assert_eq!(strided.forward(x).dims(), [2, 24, 4, 8]);
    }

    #[test]
    fn features_are_the_eighteen_torchvision_modules() {
        let net = MobileNetV2Config::new().init(&Device::flex());
        assert_eq!(net.features.len(), 18);
        assert_eq!(*STAGE_ENDS.last().unwrap(), net.features.len() - 1);
    }
}
