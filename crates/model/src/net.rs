//! The whole networks: [`UniFuse`] (UniFuse `networks/unifuse.py::UniFuse`), the [`Equi`] baseline
//! (`networks/equi.py::Equi`), the [`DepthNet`] enum over both, and their one configuration
//! [`NetConfig`].

use burn::module::{ModuleVisitor, Param};
use burn::prelude::*;
use pano_geometry::tensor::Resampler;

use crate::decoder::{Decoder, DecoderConfig};
use crate::encoder::{Backbone, Encoder, EncoderConfig};
use crate::fusion::{Fusion, FusionConfig, FusionKind};
use crate::padding::ErpPadding;

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum NetKind {
    /// Two encoders (equirectangular and cube faces), fusion at five levels, one decoder.
    UniFuse,
    /// The equirectangular baseline: one encoder, the same decoder, no cube input.
    Equi,
}

// The reference's names; parsed ignoring case (`unifuse`, `equi`).
pano_geometry::named_enum!(NetKind, "network", ignore_case { UniFuse => "UniFuse", Equi => "Equi" });

/// The height must be a multiple of this (five stride-2 stages; the reference's `trainer.py`
/// asserts it).
pub const SIZE_MULTIPLE: usize = 32;

/// The largest input height a network is built for (4096×8192 needs tens of GiB to train); a
/// checkpoint whose stored size is larger is refused instead of exhausting memory. Images may
/// be larger (`pano_data::MAX_IMAGE_HEIGHT`): they are resized to the network's size.
pub const MAX_NET_HEIGHT: usize = 4096;

/// Whether a network can be built for inputs `height` pixels high (and `2·height` wide): a
/// positive multiple of [`SIZE_MULTIPLE`] up to [`MAX_NET_HEIGHT`].
pub fn is_supported_height(height: usize) -> bool {
    height > 0 && height.is_multiple_of(SIZE_MULTIPLE) && height <= MAX_NET_HEIGHT
}

/// An invalid [`NetConfig`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ConfigError {
    /// The input size is not `h × 2h` with `h` a positive multiple of 32.
    #[error(
        "network input {height}×{width} is not supported: the height must be a positive \
         multiple of {SIZE_MULTIPLE} up to {MAX_NET_HEIGHT} and the width twice the height (e.g. \
         256×512, 512×1024)"
    )]
    Size {
        /// The configured height.
        height: usize,
        /// The configured width.
        width: usize,
    },
}

/// Everything that defines a network; serialised as JSON next to every checkpoint.
#[derive(Config, Debug, PartialEq, Eq)]
pub struct NetConfig {
    /// UniFuse or the Equi baseline.
    pub net: NetKind,
    /// The encoder architecture (both encoders of UniFuse).
    pub backbone: Backbone,
    /// The fusion module of UniFuse (ignored by Equi).
    #[config(default = "FusionKind::Cee")]
    pub fusion: FusionKind,
    /// Squeeze-and-excitation inside CEE fusion (ignored otherwise). The paper's models use it;
    /// the reference's command line defaults to off (a quirk of the reference: `train.py`'s
    /// `--se_in_fusion` is off by default while `networks/unifuse.py::UniFuse` defaults to
    /// `se_in_fusion=True`).
    #[config(default = true)]
    pub se: bool,
    /// Input height `h`, a multiple of 32.
    #[config(default = 512)]
    pub height: usize,
    /// Input width, `2h`.
    #[config(default = 1024)]
    pub width: usize,
    /// The horizontal padding of the equirectangular encoder and of the decoder: zero (the
    /// reference's) or circular (no seam at ±180°). The cube encoder pads with zeros.
    #[config(default = "ErpPadding::Zero")]
    pub erp_padding: ErpPadding,
}

impl NetConfig {
    /// UniFuse with CEE fusion and SE, 512×1024: the paper's model.
    pub fn unifuse(backbone: Backbone) -> Self {
        Self::new(NetKind::UniFuse, backbone)
    }

    /// The Equi baseline, 512×1024.
    pub fn equi(backbone: Backbone) -> Self {
        Self::new(NetKind::Equi, backbone)
    }

    /// The paper's released model: UniFuse, ResNet-18, CEE with SE, 512×1024 (Matterport3D,
    /// Stanford2D3D; use [`NetConfig::with_size`] with 256 for 3D60 and PanoSUNCG).
    pub fn unifuse_resnet18() -> Self {
        Self::unifuse(Backbone::ResNet18)
    }

    /// Set the input size to `height × 2·height`.
    pub fn with_size(self, height: usize) -> Self {
        self.with_height(height).with_width(2 * height)
    }

    /// One line naming the network, e.g. `UniFuse resnet18 (cee fusion, SE), 512×1024` (the
    /// derived `Display` is the JSON form).
    pub fn summary(&self) -> String {
        let fusion = match self.net {
            NetKind::UniFuse => format!(
                " ({} fusion{})",
                self.fusion,
                if self.se && self.fusion == FusionKind::Cee {
                    ", SE"
                } else {
                    ""
                }
            ),
            NetKind::Equi => String::new(),
        };
        let (net, backbone, h, w) = (self.net, self.backbone, self.height, self.width);
        format!("{net} {backbone}{fusion}, {h}×{w}")
    }

    /// Check the input size.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let (h, w) = (self.height, self.width);
        if !is_supported_height(h) || w != 2 * h {
            return Err(ConfigError::Size {
                height: h,
                width: w,
            });
        }
        Ok(())
    }

    /// Build the network with the reference's initialisation (random weights; load
    /// checkpoints with [`crate::weights`]).
    pub fn init(&self, device: &Device) -> Result<DepthNet, ConfigError> {
        self.validate()?;
        let encoder = EncoderConfig::new(self.backbone);
        let equi_encoder = encoder.clone().with_padding(self.erp_padding);
        let channels = self.backbone.channels();
        let decoder = DecoderConfig::new(channels)
            .with_padding(self.erp_padding)
            .init(device);
        let (h, w) = (self.height, self.width);
        Ok(match self.net {
            NetKind::Equi => DepthNet::Equi(Equi {
                equi_encoder: equi_encoder.init(device),
                decoder,
                height: h,
                width: w,
            }),
            NetKind::UniFuse => DepthNet::UniFuse(UniFuse {
                equi_encoder: equi_encoder.init(device),
                cube_encoder: encoder.init(device),
                fusion: channels
                    .iter()
                    .map(|&c| {
                        FusionConfig::new(self.fusion, c)
                            .with_se(self.se)
                            .init(device)
                    })
                    .collect(),
                decoder,
                // Level k: faces of h / 2^(k+2) pixels onto an h / 2^(k+1) × w / 2^(k+1)
                // grid (UniFuse `networks/unifuse.py::UniFuse`, `projectors`).
                c2e: (0..5)
                    .map(|k| Resampler::c2e(h >> (k + 2), h >> (k + 1), w >> (k + 1), device))
                    .collect(),
                e2c: Resampler::network_e2c(h, w, device),
                height: h,
                width: w,
            }),
        })
    }
}

/// The Equi baseline (UniFuse `networks/equi.py::Equi`): `Decoder(Encoder(equi))`.
#[derive(Module, Debug)]
pub struct Equi {
    pub(crate) equi_encoder: Encoder,
    pub(crate) decoder: Decoder,
    height: usize,
    width: usize,
}

/// UniFuse (`networks/unifuse.py::UniFuse`): equirectangular and cube encoders, the cube features
/// projected to the equirectangular grid (C2E) and fused into the skip features at all five levels.
#[derive(Module, Debug)]
pub struct UniFuse {
    pub(crate) equi_encoder: Encoder,
    pub(crate) cube_encoder: Encoder,
    /// Index `k`: the reference's `fusion_{k+1}`, on skip feature `k`.
    pub(crate) fusion: Vec<Fusion>,
    pub(crate) decoder: Decoder,
    /// C2E of level `k` (constants, rebuilt from the size; not saved).
    c2e: Vec<Resampler>,
    /// E2C of the input for [`DepthNet::forward_equi`] (a constant).
    e2c: Resampler,
    height: usize,
    width: usize,
}

/// Cube strip `[b, c, n, 6n]` (faces F R B L U D) → faces stacked face-major on the batch axis,
/// `[6b, c, n, n]` with row `face·b + i` (UniFuse `networks/unifuse.py::UniFuse.forward`,
/// face-major): the reference's `torch.cat(torch.split(x, n, dim=-1), dim=0)`.
pub fn strip_to_faces(strip: Tensor<4>) -> Tensor<4> {
    Tensor::cat(strip.chunk(6, 3), 0)
}

/// The inverse of [`strip_to_faces`]: `[6b, c, n, n]` → `[b, c, n, 6n]`, the reference's
/// `torch.cat(torch.split(f, b, dim=0), dim=-1)`.
pub fn faces_to_strip(faces: Tensor<4>) -> Tensor<4> {
    Tensor::cat(faces.chunk(6, 0), 3)
}

fn check_input(equi: &Tensor<4>, height: usize, width: usize) {
    let [_, c, h, w] = equi.dims();
    assert!(
        c == 3 && h == height && w == width,
        "the network was built for [b, 3, {height}, {width}] equirectangular input, got \
         [b, {c}, {h}, {w}]"
    );
}

impl Equi {
    /// # Shapes
    /// - `equi`: `[batch, 3, height, width]`, ImageNet-normalised RGB
    /// - output: `[batch, 1, height, width]`, depth in metres
    pub fn forward(&self, equi: Tensor<4>) -> Tensor<4> {
        check_input(&equi, self.height, self.width);
        self.decoder.forward(self.equi_encoder.forward(equi))
    }
}

impl UniFuse {
    /// # Shapes
    /// - `equi`: `[batch, 3, height, width]`, ImageNet-normalised RGB
    /// - `cube`: `[batch, 3, height / 2, 3 · height]`, the normalised cube strip F R B L U D
    /// - output: `[batch, 1, height, width]`, depth in metres
    pub fn forward(&self, equi: Tensor<4>, cube: Tensor<4>) -> Tensor<4> {
        check_input(&equi, self.height, self.width);
        let [b, _, _, _] = equi.dims();
        let n = self.height / 2;
        let [cb, cc, ch, cw] = cube.dims();
        assert!(
            [cb, cc, ch, cw] == [b, 3, n, 6 * n],
            "the cube strip must be [{b}, 3, {n}, {}] for this input, got [{cb}, {cc}, {ch}, {cw}]",
            6 * n
        );
        let equi_features = self.equi_encoder.forward(equi); // level k: [b, C_k, h/2^(k+1), w/2^(k+1)]
        let cube_features = self.cube_encoder.forward(strip_to_faces(cube)); // [6b, C_k, n_k, n_k]
        let mut fused = equi_features
            .into_iter()
            .zip(cube_features)
            .enumerate()
            .map(|(k, (e, c))| {
                let c2e = self.c2e[k].forward(faces_to_strip(c)); // [b, C_k, h_k, w_k]
                self.fusion[k].forward(e, c2e)
            });
        let features = std::array::from_fn(|_| fused.next().expect("five levels"));
        self.decoder.forward(features)
    }
}

/// A depth network: UniFuse or Equi. Built by [`NetConfig::init`], loaded by
/// [`crate::weights::load_net`].
#[derive(Module, Debug)]
pub enum DepthNet {
    /// See [`UniFuse`].
    UniFuse(UniFuse),
    /// See [`Equi`].
    Equi(Equi),
}

impl DepthNet {
    /// Depth from an equirectangular batch and its cube strip (Equi ignores `cube`), as the
    /// reference's `forward(equi, cube)`.
    ///
    /// # Shapes
    /// - `equi`: `[batch, 3, height, width]`, ImageNet-normalised RGB
    /// - `cube`: `[batch, 3, height / 2, 3 · height]`, the normalised cube strip F R B L U D
    /// - output: `[batch, 1, height, width]`, depth in metres, in `(0, MAX_DEPTH)`
    ///
    /// # Panics
    /// If the sizes differ from the configured ones.
    pub fn forward(&self, equi: Tensor<4>, cube: Tensor<4>) -> Tensor<4> {
        match self {
            DepthNet::UniFuse(net) => net.forward(equi, cube),
            DepthNet::Equi(net) => net.forward(equi),
        }
    }

    /// [`DepthNet::forward`] with the cube strip computed on the device by the project's E2C
    /// (bilinear, in float). E2C commutes with the per-channel normalisation (its weights sum
    /// to one), so this equals normalising the E2C of the raw image.
    ///
    /// # Shapes
    /// - `equi`: `[batch, 3, height, width]`, ImageNet-normalised RGB
    /// - output: `[batch, 1, height, width]`
    pub fn forward_equi(&self, equi: Tensor<4>) -> Tensor<4> {
        match self {
            DepthNet::UniFuse(net) => {
                let cube = net.e2c.forward(equi.clone());
                net.forward(equi, cube)
            }
            DepthNet::Equi(net) => net.forward(equi),
        }
    }

    /// The input `[height, width]` the network was built for.
    pub fn input_size(&self) -> [usize; 2] {
        match self {
            DepthNet::UniFuse(net) => [net.height, net.width],
            DepthNet::Equi(net) => [net.height, net.width],
        }
    }

    /// Forward FLOPs of one sample at the network's size, as PyTorch's `torch.utils.flop_counter`
    /// counts them: two per multiply-add of every convolution and linear layer (the six cube
    /// faces included); BatchNorm, activations, upsampling and C2E/E2C resampling are not counted.
    pub fn flops(&self) -> f64 {
        match self {
            DepthNet::Equi(n) => {
                let hw = [n.height, n.width];
                n.equi_encoder.flops(hw) + n.decoder.flops(hw)
            }
            DepthNet::UniFuse(n) => {
                let hw = [n.height, n.width];
                let face = n.height / 2;
                let fusion: f64 = n
                    .fusion
                    .iter()
                    .enumerate()
                    .map(|(k, f)| f.flops(hw.map(|d| d >> (k + 1))))
                    .sum();
                n.equi_encoder.flops(hw)
                    + 6.0 * n.cube_encoder.flops([face, face])
                    + fusion
                    + n.decoder.flops(hw)
            }
        }
    }

    /// Trainable parameters as the paper (Jiang et al., RA-L 2021) counts them: convolution and
    /// linear weights and biases and BatchNorm weights and biases, without BatchNorm running
    /// statistics, `max_depth` and the C2E maps. Does not initialise lazy parameters.
    pub fn trainable_params(&self) -> usize {
        let mut counter = TrainableCounter::default();
        self.visit(&mut counter);
        counter.count
    }
}

/// Counts parameters, skipping BatchNorm's `running_mean` / `running_var`.
#[derive(Default)]
struct TrainableCounter {
    path: Vec<String>,
    count: usize,
}

impl ModuleVisitor for TrainableCounter {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let running = matches!(
            self.path.last().map(String::as_str),
            Some("running_mean" | "running_var")
        );
        if !running {
            self.count += param.lazy_shape().num_elements();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn sizes_are_validated() {
        for (h, w) in [(64, 128), (256, 512), (512, 1024)] {
            assert_eq!(
                NetConfig::unifuse_resnet18()
                    .with_height(h)
                    .with_width(w)
                    .validate(),
                Ok(())
            );
        }
        // the last: what a checkpoint with a corrupt stored size would ask for (2^20 × 2^21)
        for (h, w) in [(0, 0), (48, 96), (64, 64), (64, 130), (1 << 20, 1 << 21)] {
            let err = NetConfig::equi(Backbone::ResNet18)
                .with_height(h)
                .with_width(w)
                .init(&Device::flex())
                .unwrap_err();
            assert_eq!(
                err,
                ConfigError::Size {
                    height: h,
                    width: w
                }
            );
        }
    }

    #[test]
    fn face_batching_is_face_major_and_round_trips() {
        let device = Device::flex();
        let strip = Tensor::<4>::random([2, 3, 4, 24], Distribution::Normal(0.0, 1.0), &device);
        let faces = strip_to_faces(strip.clone());
        assert_eq!(faces.dims(), [12, 3, 4, 4]);
        // Row face·b + i is face `face` of sample i: face 2 (B) of sample 1 is row 5.
        let direct = strip.clone().slice(s![1..2, .., .., 8..12]);
        let batched = faces.clone().slice(s![5..6]);
        direct.into_data().assert_eq(&batched.into_data(), true);
        faces_to_strip(faces)
            .into_data()
            .assert_eq(&strip.into_data(), true);
    }

    #[test]
    fn both_networks_give_depth_at_the_input_size() {
        let device = Device::flex();
        for net in [NetKind::UniFuse, NetKind::Equi] {
            let model = NetConfig::new(net, Backbone::ResNet18)
                .with_size(64)
                .init(&device)
                .unwrap();
            assert_eq!(model.input_size(), [64, 128]);
            let equi =
                Tensor::<4>::random([2, 3, 64, 128], Distribution::Normal(0.0, 1.0), &device);
            let depth = model.forward_equi(equi);
            assert_eq!(depth.dims(), [2, 1, 64, 128], "{net}");
        }
    }

    /// Gradients reach both encoders, the cube one through the C2E projections.
    #[test]
    fn unifuse_trains_end_to_end() {
        let device = Device::flex().autodiff();
        device.seed(3);
        let net = NetConfig::unifuse(Backbone::MobileNetV2)
            .with_size(64)
            .init(&device)
            .unwrap();
        let equi = Tensor::<4>::random([1, 3, 64, 128], Distribution::Normal(0.0, 1.0), &device);
        let grads = net.forward_equi(equi).mean().backward();
        let DepthNet::UniFuse(net) = net else {
            unreachable!("a UniFuse config")
        };
        for encoder in [&net.equi_encoder, &net.cube_encoder] {
            let crate::encoder::Encoder::MobileNetV2(m) = encoder else {
                unreachable!("a MobileNetV2 config")
            };
            let grad = m.stem_weight().grad(&grads).expect("a gradient");
            let norm = grad.abs().sum().into_scalar::<f32>();
            assert!(norm > 0.0, "zero gradient");
        }
    }

    #[test]
    #[should_panic = "the cube strip must be [1, 3, 32, 192] for this input, got [1, 3, 32, 160]"]
    fn a_wrong_cube_strip_is_refused() {
        let device = Device::flex();
        let model = NetConfig::unifuse(Backbone::MobileNetV2)
            .with_size(64)
            .init(&device)
            .unwrap();
        model.forward(
            Tensor::zeros([1, 3, 64, 128], &device),
            Tensor::zeros([1, 3, 32, 160], &device),
        );
    }

    /// The counts of the reference's modules, every model (counts do not depend on the input size,
    /// so the networks are built at 64×128), plus the reference fixture's UniFuse MobileNetV2
    /// Concat (`fixtures/unifuse_mv2_cat_256/info.json`).
    #[test]
    fn trainable_parameters_match_the_reference() {
        use Backbone::*;
        use FusionKind::*;
        let unifuse = |b, f, se| NetConfig::unifuse(b).with_fusion(f).with_se(se);
        let rows = [
            (NetConfig::equi(ResNet18), 14_327_217),
            (unifuse(ResNet18, Cee, true), 30_263_281),
            (unifuse(ResNet18, Cee, false), 30_087_153),
            (unifuse(ResNet18, Cat, true), 26_208_241),
            (unifuse(ResNet18, BiProj, true), 31_848_438),
            (NetConfig::equi(ResNet34), 24_435_377),
            (unifuse(ResNet34, Cee, true), 50_479_601),
            (NetConfig::equi(ResNet50), 32_520_113),
            (unifuse(ResNet50, Cee, true), 131_301_617),
            (NetConfig::equi(MobileNetV2), 4_003_953),
            (unifuse(MobileNetV2, Cee, true), 7_349_489),
            (unifuse(MobileNetV2, Cat, false), 6_042_609),
        ];
        let device = Device::flex();
        for (config, expected) in rows {
            let net = config.clone().with_size(64).init(&device).unwrap();
            assert_eq!(net.trainable_params(), expected, "{config:?}");
        }
    }

    #[test]
    fn config_json_round_trips() {
        let config = NetConfig::unifuse(Backbone::MobileNetV2)
            .with_fusion(FusionKind::BiProj)
            .with_se(false)
            .with_size(256);
        let json = serde_json::to_string(&config).unwrap();
        assert!(json.contains("\"backbone\":\"mobilenetv2\""), "{json}");
        assert!(json.contains("\"fusion\":\"biproj\""), "{json}");
        assert_eq!(serde_json::from_str::<NetConfig>(&json).unwrap(), config);
    }
}
