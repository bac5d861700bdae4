//! The encoders: a [`Backbone`] choice and the [`Encoder`] module that returns the five skip
//! features of UniFuse `networks/resnet.py`, `networks/mobilenet.py`.

use burn::prelude::*;

use crate::mobilenet::{MobileNetV2, MobileNetV2Config};
use crate::padding::ErpPadding;
use crate::resnet::{BlockKind, ResNet, ResNetConfig};

/// The encoder architecture (the reference's `--num_layers`: 2 is MobileNetV2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backbone {
    /// ResNet-18 (basic blocks 2, 2, 2, 2).
    ResNet18,
    /// ResNet-34 (basic blocks 3, 4, 6, 3).
    ResNet34,
    /// ResNet-50 (bottlenecks 3, 4, 6, 3).
    ResNet50,
    /// ResNet-101 (bottlenecks 3, 4, 23, 3).
    ResNet101,
    /// ResNet-152 (bottlenecks 3, 8, 36, 3).
    ResNet152,
    /// MobileNetV2, width 1.0.
    MobileNetV2,
}

// `ALL` in the order of the reference's `num_layers`.
pano_geometry::named_enum!(Backbone, "backbone" {
    MobileNetV2 => "mobilenetv2",
    ResNet18 => "resnet18",
    ResNet34 => "resnet34",
    ResNet50 => "resnet50",
    ResNet101 => "resnet101",
    ResNet152 => "resnet152",
});

impl Backbone {
    /// The reference's `num_layers` value (2 for MobileNetV2).
    pub fn layers(self) -> i64 {
        match self {
            Backbone::ResNet18 => 18,
            Backbone::ResNet34 => 34,
            Backbone::ResNet50 => 50,
            Backbone::ResNet101 => 101,
            Backbone::ResNet152 => 152,
            Backbone::MobileNetV2 => 2,
        }
    }

    /// The backbone of a reference `num_layers` value.
    pub fn from_layers(layers: i64) -> Option<Backbone> {
        Backbone::ALL.into_iter().find(|b| b.layers() == layers)
    }

    /// Channels of the five skip features (`num_ch_enc`, UniFuse `networks/resnet.py`,
    /// `networks/mobilenet.py`).
    pub fn channels(self) -> [usize; 5] {
        match self {
            Backbone::ResNet18 | Backbone::ResNet34 => [64, 64, 128, 256, 512],
            Backbone::ResNet50 | Backbone::ResNet101 | Backbone::ResNet152 => {
                [64, 256, 512, 1024, 2048]
            }
            Backbone::MobileNetV2 => [16, 24, 32, 96, 320],
        }
    }
}

/// An encoder trunk of either family.
#[derive(Module, Debug)]
pub enum Encoder {
    /// ResNet-18 ... 152.
    ResNet(ResNet),
    /// MobileNetV2.
    MobileNetV2(MobileNetV2),
}

/// Configuration of an [`Encoder`].
#[derive(Config, Debug)]
pub struct EncoderConfig {
    /// The architecture.
    pub backbone: Backbone,
    /// The horizontal padding (zero for the cube faces).
    #[config(default = "ErpPadding::Zero")]
    pub padding: ErpPadding,
}

impl EncoderConfig {
    /// Build the encoder with torchvision's initialisation (no pretrained weights; see
    /// [`crate::weights::load_imagenet`]).
    pub fn init(&self, device: &Device) -> Encoder {
        let resnet = |blocks, kind| {
            let config = ResNetConfig::new(blocks, kind).with_padding(self.padding);
            Encoder::ResNet(config.init(device))
        };
        match self.backbone {
            Backbone::ResNet18 => resnet([2, 2, 2, 2], BlockKind::Basic),
            Backbone::ResNet34 => resnet([3, 4, 6, 3], BlockKind::Basic),
            Backbone::ResNet50 => resnet([3, 4, 6, 3], BlockKind::Bottleneck),
            Backbone::ResNet101 => resnet([3, 4, 23, 3], BlockKind::Bottleneck),
            Backbone::ResNet152 => resnet([3, 8, 36, 3], BlockKind::Bottleneck),
            Backbone::MobileNetV2 => Encoder::MobileNetV2(
                MobileNetV2Config::new()
                    .with_padding(self.padding)
                    .init(device),
            ),
        }
    }
}

impl Encoder {
    /// Forward FLOPs on an `hw` input (see `layers::conv_flops`).
    pub(crate) fn flops(&self, hw: [usize; 2]) -> f64 {
        match self {
            Encoder::ResNet(net) => net.flops(hw),
            Encoder::MobileNetV2(net) => net.flops(hw),
        }
    }

    /// The five skip features `[feat0, ..., feat4]` at strides 2, 4, 8, 16, 32, with
    /// [`Backbone::channels`] channels.
    ///
    /// # Shapes
    /// - input: `[batch, 3, h, w]`
    /// - output `k`: `[batch, channels[k], h / 2^(k+1), w / 2^(k+1)]`
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 5] {
        match self {
            Encoder::ResNet(net) => net.forward(x),
            Encoder::MobileNetV2(net) => net.forward(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_backbone_gives_five_features_of_the_stated_shapes() {
        let device = Device::flex();
        let x = Tensor::<4>::zeros([1, 3, 64, 128], &device);
        for backbone in [
            Backbone::ResNet18,
            Backbone::ResNet50,
            Backbone::MobileNetV2,
        ] {
            let feats = EncoderConfig::new(backbone)
                .init(&device)
                .forward(x.clone());
            for (k, (f, c)) in feats.iter().zip(backbone.channels()).enumerate() {
                let s = 2 << k;
                assert_eq!(f.dims(), [1, c, 64 / s, 128 / s], "{backbone} feature {k}");
            }
        }
    }

    #[test]
    fn names_and_layers_round_trip() {
        for b in Backbone::ALL {
            assert_eq!(b.name().parse::<Backbone>(), Ok(b));
            assert_eq!(Backbone::from_layers(b.layers()), Some(b));
            let json = serde_json::to_string(&b).unwrap();
            assert_eq!(json, format!("\"{}\"", b.name()));
        }
        let err = "resnet19".parse::<Backbone>().unwrap_err();
        assert!(
            err.contains("`resnet19`") && err.contains("mobilenetv2, resnet18"),
            "{err}"
        );
        assert_eq!(Backbone::from_layers(19), None);
    }
}
