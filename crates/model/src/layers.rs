//! The decoder's building blocks. Port of UniFuse `networks/layers.py::{Conv3x3, ConvBlock,
//! upsample}` (UniFuse `networks/layers.py`): no BatchNorm anywhere in the decoder.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Initializer};
use burn::prelude::*;
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use pano_kernels::{Conv2dExt, elu};

use crate::padding::ErpPadding;

/// `Conv3x3`: `ZeroPad2d(1)` then a 3×3 convolution with stride 1 (UniFuse `networks/layers.py`),
/// i.e. a 3×3 convolution with zero padding 1, or with the columns wrapped around
/// ([`ErpPadding::Circular`]). PyTorch keys: `conv.weight`, `conv.bias`.
#[derive(Module, Debug)]
pub struct Conv3x3 {
    conv: Conv2d,
    #[module(skip)]
    padding: ErpPadding,
}

/// Configuration of [`Conv3x3`].
#[derive(Config, Debug)]
pub struct Conv3x3Config {
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Whether the convolution has a bias.
    #[config(default = true)]
    pub bias: bool,
    /// The horizontal padding.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl Conv3x3Config {
    /// Build the layer with PyTorch's default initialisation.
    pub fn init(&self, device: &Device) -> Conv3x3 {
        Conv3x3 {
            conv: Conv2dConfig::new([self.channels_in, self.channels_out], [3, 3])
                .with_padding(self.padding.conv_padding(3))
                .with_bias(self.bias)
                .init(device),
            padding: self.padding,
        }
    }
}

impl Conv3x3 {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        conv_flops(&self.conv, hw).0
    }

    /// # Shapes
    /// - input: `[batch, channels_in, height, width]`
    /// - output: `[batch, channels_out, height, width]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.conv.run(self.padding.input(&self.conv, x))
    }
}

/// `ConvBlock`: [`Conv3x3`] with bias, then ELU (α = 1). PyTorch keys: `conv.conv.weight`,
/// `conv.conv.bias`.
#[derive(Module, Debug)]
pub struct ConvBlock {
    conv: Conv3x3,
}

/// Configuration of [`ConvBlock`].
#[derive(Config, Debug)]
pub struct ConvBlockConfig {
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// The horizontal padding.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl ConvBlockConfig {
    /// Build the block with PyTorch's default initialisation.
    pub fn init(&self, device: &Device) -> ConvBlock {
        ConvBlock {
            conv: Conv3x3Config::new(self.channels_in, self.channels_out)
                .with_padding(self.padding)
                .init(device),
        }
    }
}

impl ConvBlock {
    /// Forward FLOPs on an `hw` input ([`conv_flops`]).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        self.conv.flops(hw)
    }

    /// # Shapes
    /// - input: `[batch, channels_in, height, width]`
    /// - output: `[batch, channels_out, height, width]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        elu(self.conv.forward(x))
    }
}

/// `F.interpolate(x, scale_factor=2, mode="nearest")`: every pixel becomes a 2×2 block.
///
/// # Shapes
/// - input: `[batch, channels, height, width]`
/// - output: `[batch, channels, 2·height, 2·width]`
pub fn upsample(x: Tensor<4>) -> Tensor<4> {
    interpolate(
        x,
        InterpolateOptions::new(InterpolateMode::Nearest).with_scale_factor([2.0, 2.0]),
    )
}

/// torchvision's initialisation of encoder convolutions: Kaiming normal, fan-out, ReLU gain
/// (torchvision `models/resnet.py::ResNet.__init__`, as the reference's
/// encoders use it).
pub(crate) const KAIMING_FAN_OUT: Initializer = Initializer::KaimingNormal {
    gain: std::f64::consts::SQRT_2,
    fan_out_only: true,
};

/// A bias-free encoder convolution with torchvision's initialisation, padded `kernel / 2` as
/// `padding` says (its input then comes from [`ErpPadding::input`]).
pub(crate) fn encoder_conv(
    channels: [usize; 2],
    kernel: usize,
    stride: usize,
    groups: usize,
    padding: ErpPadding,
    device: &Device,
) -> Conv2d {
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_padding(padding.conv_padding(kernel))
        .with_groups(groups)
        .with_bias(false)
        .with_initializer(KAIMING_FAN_OUT)
        .init(device)
}

/// FLOPs of `conv` on an `hw` input, as PyTorch's `torch.utils.flop_counter` counts them (two per
/// multiply-add; bias, BatchNorm and activations are not counted), and its output size. Every
/// convolution of these networks pads `k/2`, so the output is `ceil(hw / stride)`.
pub(crate) fn conv_flops(conv: &Conv2d, hw: [usize; 2]) -> (f64, [usize; 2]) {
    let out = [
        hw[0].div_ceil(conv.stride[0]),
        hw[1].div_ceil(conv.stride[1]),
    ];
    let macs_per_pixel = conv.weight.lazy_shape().num_elements();
    (2.0 * macs_per_pixel as f64 * (out[0] * out[1]) as f64, out)
}

/// BatchNorm with PyTorch's settings (eps 1e-5, momentum 0.1, weight 1, bias 0; torchvision
/// `models/resnet.py`).
pub(crate) fn batch_norm(channels: usize, device: &Device) -> BatchNorm {
    BatchNormConfig::new(channels)
        .with_epsilon(1e-5)
        .with_momentum(0.1)
        .init(device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv_block_keeps_the_size() {
        let device = Device::flex();
        let block = ConvBlockConfig::new(5, 7).init(&device);
        let y = block.forward(Tensor::zeros([2, 5, 4, 8], &device));
        assert_eq!(y.dims(), [2, 7, 4, 8]);
    }

    #[test]
    fn upsample_repeats_each_pixel_in_a_2x2_block() {
        let device = Device::flex();
        let x = Tensor::<4>::from_data([[[[1.0, 2.0], [3.0, 4.0]]]], &device);
        let y = upsample(x).into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(
            y,
            [
                1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 3.0, 3.0, 4.0, 4.0
            ]
        );
    }
}
