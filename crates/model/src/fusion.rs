//! The fusion modules that merge a cube feature (after C2E) into the equirectangular feature of
//! the same level. Port of UniFuse `networks/layers.py::{CEELayer, SELayer, Concat, BiProj}`
//! (UniFuse `networks/layers.py::{CEELayer, SELayer, Concat, BiProj}`). Each keeps the channel
//! count `C` of its level.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::sigmoid;
use pano_kernels::{Conv2dExt, cat_channels, conv_bn, conv_bn_relu, relu};

use crate::layers::{batch_norm, conv_flops};

/// Which fusion module (the reference's `--fusion`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FusionKind {
    /// "Cubemap to Enhance Equirectangular", the paper's module (the default).
    Cee,
    /// Concatenation and a 1×1 convolution.
    Cat,
    /// The equirectangular half of BiFuse's bi-projection fusion.
    BiProj,
}

pano_geometry::named_enum!(FusionKind, "fusion" { Cee => "cee", Cat => "cat", BiProj => "biproj" });

/// Channel reduction of the squeeze-and-excitation block.
pub const SE_REDUCTION: usize = 16;

fn conv(channels: [usize; 2], kernel: usize, bias: bool, device: &Device) -> Conv2d {
    let pad = kernel / 2;
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_bias(bias)
        .init(device)
}

/// Squeeze-and-excitation (`SELayer(channels, reduction=16)`): global average pool, `Linear(c →
/// c/16)`, ReLU, `Linear(c/16 → c)`, sigmoid, channel scale. No biases. PyTorch keys
/// `fc.0.weight`, `fc.2.weight`.
#[derive(Module, Debug)]
pub struct SeLayer {
    fc1: Linear,
    fc2: Linear,
}

/// Configuration of [`SeLayer`].
#[derive(Config, Debug)]
pub struct SeLayerConfig {
    /// Channels in and out.
    pub channels: usize,
}

impl SeLayerConfig {
    /// Build the layer; the hidden size is `channels / 16`, rounded down.
    pub fn init(&self, device: &Device) -> SeLayer {
        let hidden = self.channels / SE_REDUCTION;
        let linear = |i, o| LinearConfig::new(i, o).with_bias(false).init(device);
        SeLayer {
            fc1: linear(self.channels, hidden),
            fc2: linear(hidden, self.channels),
        }
    }
}

impl SeLayer {
    /// Forward FLOPs of the two linear layers for one sample.
    fn flops(&self) -> f64 {
        let macs = self.fc1.weight.lazy_shape().num_elements()
            + self.fc2.weight.lazy_shape().num_elements();
        2.0 * macs as f64
    }

    /// # Shapes
    /// - input and output: `[batch, channels, height, width]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, c, _, _] = x.dims();
        let y = x.clone().mean_dims(&[2, 3]).reshape([b, c]); // [b, c]
        let y = sigmoid(self.fc2.forward(relu(self.fc1.forward(y)))); // [b, c]
        x * y.reshape([b, c, 1, 1])
    }
}

/// `CEELayer(C, SE)`:
/// ```text
/// x  = ReLU(BN(Conv1x1(2C→C)(cat[equi, c2e])))
/// x  = cat[equi, c2e + BN(Conv3x3(C→C)(x))]
/// out = ReLU(Conv1x1(2C→C)(SE(x) if SE else x))
/// ```
/// All convolutions without bias.
#[derive(Module, Debug)]
pub struct Cee {
    res_conv1: Conv2d,
    res_bn1: BatchNorm,
    res_conv2: Conv2d,
    res_bn2: BatchNorm,
    selayer: Option<SeLayer>,
    conv: Conv2d,
}

/// `Concat`: `ReLU(Conv1x1(2C→C, no bias)(cat[equi, c2e]))`.
#[derive(Module, Debug)]
pub struct Concat {
    conv: Conv2d,
}

/// `BiProj`:
/// ```text
/// e' = ReLU(Conv3x3(C→C)(equi));  c' = ReLU(Conv3x3(C→C)(c2e))
/// m  = sigmoid(Conv1x1(2C→1)(cat[e', c']));  out = equi + c'·m
/// ```
/// All convolutions with bias. PyTorch keys `conv_e2c.0`, `conv_c2e.0`, `conv_mask.0`.
#[derive(Module, Debug)]
pub struct BiProj {
    conv_e2c: Conv2d,
    conv_c2e: Conv2d,
    conv_mask: Conv2d,
}

/// A fusion module of any kind.
#[derive(Module, Debug)]
pub enum Fusion {
    /// See [`Cee`].
    Cee(Cee),
    /// See [`Concat`].
    Cat(Concat),
    /// See [`BiProj`].
    BiProj(BiProj),
}

/// Configuration of a [`Fusion`] module.
#[derive(Config, Debug)]
pub struct FusionConfig {
    /// The kind of module.
    pub kind: FusionKind,
    /// Channels `C` of the level.
    pub channels: usize,
    /// Squeeze-and-excitation inside CEE (ignored by the other kinds).
    #[config(default = true)]
    pub se: bool,
}

impl FusionConfig {
    /// Build the module with PyTorch's default initialisation.
    pub fn init(&self, device: &Device) -> Fusion {
        let c = self.channels;
        match self.kind {
            FusionKind::Cee => Fusion::Cee(Cee {
                res_conv1: conv([2 * c, c], 1, false, device),
                res_bn1: batch_norm(c, device),
                res_conv2: conv([c, c], 3, false, device),
                res_bn2: batch_norm(c, device),
                selayer: self.se.then(|| SeLayerConfig::new(2 * c).init(device)),
                conv: conv([2 * c, c], 1, false, device),
            }),
            FusionKind::Cat => Fusion::Cat(Concat {
                conv: conv([2 * c, c], 1, false, device),
            }),
            FusionKind::BiProj => Fusion::BiProj(BiProj {
                conv_e2c: conv([c, c], 3, true, device),
                conv_c2e: conv([c, c], 3, true, device),
                conv_mask: conv([2 * c, 1], 1, true, device),
            }),
        }
    }
}

impl Fusion {
    /// Forward FLOPs at an `hw` level (see `layers::conv_flops`).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        let f = |conv: &Conv2d| conv_flops(conv, hw).0;
        match self {
            Fusion::Cee(m) => {
                let se = m.selayer.as_ref().map_or(0.0, SeLayer::flops);
                f(&m.res_conv1) + f(&m.res_conv2) + f(&m.conv) + se
            }
            Fusion::Cat(m) => f(&m.conv),
            Fusion::BiProj(m) => f(&m.conv_e2c) + f(&m.conv_c2e) + f(&m.conv_mask),
        }
    }

    /// Fuse the cube feature (already projected to the equirectangular grid) into the
    /// equirectangular one.
    ///
    /// # Shapes
    /// - `equi`, `c2e`: `[batch, C, h, w]`
    /// - output: `[batch, C, h, w]`
    pub fn forward(&self, equi: Tensor<4>, c2e: Tensor<4>) -> Tensor<4> {
        match self {
            Fusion::Cee(m) => {
                let x = cat_channels(equi.clone(), c2e.clone()); // [b, 2C, h, w]
                let x = conv_bn_relu(&m.res_conv1, &m.res_bn1, x); // [b, C, h, w]
                let x = c2e + conv_bn(&m.res_conv2, &m.res_bn2, x); // [b, C, h, w]
                let x = cat_channels(equi, x); // [b, 2C, h, w]
                let x = match &m.selayer {
                    Some(se) => se.forward(x),
                    None => x,
                };
                relu(m.conv.run(x))
            }
            Fusion::Cat(m) => relu(m.conv.run(cat_channels(equi, c2e))),
            Fusion::BiProj(m) => {
                let e = relu(m.conv_e2c.run(equi.clone())); // [b, C, h, w]
                let c = relu(m.conv_c2e.run(c2e)); // [b, C, h, w]
                let mask = sigmoid(m.conv_mask.run(cat_channels(e, c.clone()))); // [b, 1, h, w]
                equi + c * mask
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fusion_keeps_the_shape() {
        let device = Device::flex();
        let x = Tensor::<4>::ones([2, 32, 4, 8], &device);
        for kind in FusionKind::ALL {
            for se in [true, false] {
                let m = FusionConfig::new(kind, 32).with_se(se).init(&device);
                assert_eq!(m.forward(x.clone(), x.clone()).dims(), [2, 32, 4, 8]);
            }
        }
    }

    #[test]
    fn se_hidden_size_rounds_down() {
        // MobileNetV2's level-1 CEE works on 2·16 = 32 channels: hidden 2 (UniFuse
        // `networks/layers.py::SELayer`).
        let se = SeLayerConfig::new(32).init(&Device::flex());
        assert_eq!(se.fc1.weight.dims(), [32, 2]);
        let se = SeLayerConfig::new(48).init(&Device::flex());
        assert_eq!(se.fc2.weight.dims(), [3, 48]);
    }

    #[test]
    fn names_round_trip() {
        for k in FusionKind::ALL {
            assert_eq!(k.name().parse::<FusionKind>(), Ok(k));
        }
        assert!("sum".parse::<FusionKind>().unwrap_err().contains("`sum`"));
    }
}
