//! The U-Net decoder shared by `Equi` and `UniFuse` (UniFuse `networks/equi.py::Equi`,
//! `networks/unifuse.py::UniFuse`) and the depth head.

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use pano_geometry::depth::MAX_DEPTH;
use pano_kernels::cat_channels;

use crate::layers::{Conv3x3, Conv3x3Config, ConvBlock, ConvBlockConfig, upsample};
use crate::padding::ErpPadding;

/// Decoder channels `num_ch_dec` (UniFuse `networks/unifuse.py::UniFuse.__init__`), index `k` for
/// level `k + 1`.
pub const DECODER_CHANNELS: [usize; 5] = [16, 32, 64, 128, 256];

/// The decoder. Index `k` of `upconv`/`deconv` is the reference's `upconv_{k+1}` /
/// `deconv_{k+1}`, the module of level `k + 1`, next to skip feature `k`.
#[derive(Module, Debug)]
pub struct Decoder {
    /// `upconv_1 ... upconv_5`.
    upconv: Vec<ConvBlock>,
    /// `deconv_1 ... deconv_4`, each after concatenating `[x, skip]`.
    deconv: Vec<ConvBlock>,
    /// `deconv_0` at full resolution.
    deconv_0: ConvBlock,
    /// `depthconv_0`, the head convolution.
    depthconv_0: Conv3x3,
}

/// Configuration of a [`Decoder`].
#[derive(Config, Debug)]
pub struct DecoderConfig {
    /// Channels of the five skip features (`num_ch_enc`).
    pub encoder_channels: [usize; 5],
    /// The horizontal padding of every convolution.
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl DecoderConfig {
    /// Build the decoder with PyTorch's default initialisation.
    pub fn init(&self, device: &Device) -> Decoder {
        let (enc, dec) = (self.encoder_channels, DECODER_CHANNELS);
        let block = |i, o| {
            ConvBlockConfig::new(i, o)
                .with_padding(self.padding)
                .init(device)
        };
        Decoder {
            upconv: (0..5)
                .map(|k| block(if k == 4 { enc[4] } else { dec[k + 1] }, dec[k]))
                .collect(),
            deconv: (0..4)
                .map(|k| block(dec[k + 1] + enc[k], dec[k + 1]))
                .collect(),
            deconv_0: block(dec[0], dec[0]),
            depthconv_0: Conv3x3Config::new(dec[0], 1)
                .with_padding(self.padding)
                .init(device),
        }
    }
}

impl Decoder {
    /// Forward FLOPs for an `hw` network input (see `layers::conv_flops`); level `k` runs at
    /// `hw / 2^k`, as in [`Decoder::forward`].
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        let at = |k: usize| hw.map(|n| n >> k);
        let levels: f64 = (0..4)
            .map(|k| self.deconv[k].flops(at(k + 1)) + self.upconv[k].flops(at(k + 1)))
            .sum();
        self.upconv[4].flops(at(5))
            + levels
            + self.deconv_0.flops(at(0))
            + self.depthconv_0.flops(at(0))
    }

    /// Depth in metres from the five (possibly fused) skip features.
    ///
    /// # Shapes
    /// - `features[k]`: `[batch, encoder_channels[k], h / 2^(k+1), w / 2^(k+1)]`
    /// - output: `[batch, 1, h, w]`, values in `(0, MAX_DEPTH)`: the reference stores the
    ///   range as a frozen `max_depth` parameter, 10 for every dataset; here it is the shared
    ///   constant [`MAX_DEPTH`]
    pub fn forward(&self, features: [Tensor<4>; 5]) -> Tensor<4> {
        let [f0, f1, f2, f3, f4] = features;
        let mut x = upsample(self.upconv[4].forward(f4)); // [b, 256, h/16, w/16]
        for (k, skip) in [(3, f3), (2, f2), (1, f1), (0, f0)] {
            let y = self.deconv[k].forward(cat_channels(x, skip)); // [b, dec[k+1], ..]
            x = upsample(self.upconv[k].forward(y)); // [b, dec[k], h/2^k, w/2^k]
        }
        let x = self.deconv_0.forward(x); // [b, 16, h, w]
        sigmoid(self.depthconv_0.forward(x)) * MAX_DEPTH // [b, 1, h, w]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoder_output_is_full_resolution_depth_in_range() {
        let device = Device::flex();
        let enc = [16, 24, 32, 96, 320];
        let decoder = DecoderConfig::new(enc).init(&device);
        let features = std::array::from_fn(|k| {
            let s = 2 << k;
            Tensor::<4>::random(
                [1, enc[k], 64 / s, 128 / s],
                burn::tensor::Distribution::Normal(0.0, 1.0),
                &device,
            )
        });
        let depth = decoder.forward(features);
        assert_eq!(depth.dims(), [1, 1, 64, 128]);
        let v = depth.into_data().try_to_vec::<f32>().unwrap();
        assert!(v.iter().all(|&d| d > 0.0 && d < MAX_DEPTH));
    }
}
