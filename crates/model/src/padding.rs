//! How the equirectangular branch pads its convolutions horizontally: with zeros, as the
//! reference does (a seam at ±180°), or by wrapping around, since an equirectangular image's
//! left border continues its right one. Vertically, and on the cube faces, padding is always
//! zero.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use serde::de::{Deserializer, Error as _, Visitor};

/// The horizontal padding of the equirectangular encoder and of the decoder (config key
/// `model.erp_padding`). A config without the key (every config and checkpoint written before
/// it existed) means [`ErpPadding::Zero`]; see the `Deserialize` impl.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ErpPadding {
    /// Zero padding on every side (the reference's).
    #[default]
    Zero,
    /// The columns beyond the left border are the last ones, and the other way round (PyTorch's
    /// `padding_mode="circular"` applied to the width only).
    Circular,
}

pano_geometry::named_enum!(ErpPadding, "ERP padding" { Zero => "zero", Circular => "circular" });

impl ErpPadding {
    /// The padding a `kernel × kernel` convolution is built with: `kernel / 2` zeros on every
    /// side, or only above and below when the columns come from [`ErpPadding::input`].
    pub(crate) fn conv_padding(self, kernel: usize) -> PaddingConfig2d {
        let pad = kernel / 2;
        match self {
            ErpPadding::Zero => PaddingConfig2d::Explicit(pad, pad, pad, pad),
            ErpPadding::Circular => PaddingConfig2d::Explicit(pad, 0, pad, 0),
        }
    }

    /// The input of `conv`, built with [`ErpPadding::conv_padding`]: `x` itself, or `x` with
    /// `kernel / 2` columns wrapped around on each side.
    pub(crate) fn input(self, conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
        self.columns(x, conv.kernel_size[1] / 2)
    }

    /// `x` itself, or `x` with `pad` columns wrapped around on each side.
    pub(crate) fn columns(self, x: Tensor<4>, pad: usize) -> Tensor<4> {
        match self {
            ErpPadding::Circular if pad > 0 => wrap_columns(x, pad),
            _ => x,
        }
    }
}

/// `x` with its last `pad` columns put before its first and its first `pad` after its last.
///
/// # Shapes
/// - input: `[batch, channels, height, width]`, `pad ≤ width`
/// - output: `[batch, channels, height, width + 2·pad]`
pub fn wrap_columns(x: Tensor<4>, pad: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let left = x.clone().slice([0..b, 0..c, 0..h, w - pad..w]);
    let right = x.clone().slice([0..b, 0..c, 0..h, 0..pad]);
    Tensor::cat(vec![left, x, right], 3)
}

/// Parsed by name; a missing key is [`ErpPadding::Zero`]. Burn's `Config` derive gives
/// [`crate::NetConfig`] no field defaults when deserialising, and serde asks a missing field's
/// type for an absent option, which this impl answers with the default (`null` reads as missing).
impl<'de> serde::Deserialize<'de> for ErpPadding {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_option(PaddingVisitor)
    }
}

/// [`ErpPadding`]'s deserialising visitor.
struct PaddingVisitor;

impl<'de> Visitor<'de> for PaddingVisitor {
    type Value = ErpPadding;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("\"zero\" or \"circular\"")
    }

    fn visit_none<E: serde::de::Error>(self) -> Result<ErpPadding, E> {
        Ok(ErpPadding::Zero)
    }

    fn visit_some<D: Deserializer<'de>>(self, deserializer: D) -> Result<ErpPadding, D::Error> {
        let name = <String as serde::Deserialize>::deserialize(deserializer)?;
        name.parse()
            .map_err(|e: String| D::Error::custom(format!("erp_padding: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::tensor::{Distribution, s};

    use super::*;
    use crate::layers::encoder_conv;
    use crate::{Backbone, NetConfig};

    /// A one-channel 3×3 convolution (no bias) with `taps` `(row, column, weight)` set and the
    /// other weights zero.
    fn conv_with(taps: &[(usize, usize, f32)], stride: usize, padding: ErpPadding) -> Conv2d {
        let device = Device::flex();
        let mut w = [[0.0f32; 3]; 3];
        for &(r, c, v) in taps {
            w[r][c] = v;
        }
        let mut conv = encoder_conv([1, 1], 3, stride, 1, padding, &device);
        conv.weight = Param::from_tensor(Tensor::<4>::from_data([[w]], &device));
        conv
    }

    fn run(conv: &Conv2d, padding: ErpPadding, x: [[f32; 4]; 2]) -> Vec<f32> {
        let x = Tensor::<4>::from_data([[x]], &Device::flex());
        let y = pano_kernels::Conv2dExt::run(conv, padding.input(conv, x));
        y.into_data().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn circular_padding_wraps_columns_and_zero_pads_rows() {
        let x = [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]];
        // out(i, j) = x(i, j − 1) + 10·x(i − 1, j): the left neighbour (kernel column 0) and the
        // one above (kernel row 0). By hand: column −1 is column 3; row −1 is zero.
        let taps = [(1, 0, 1.0), (0, 1, 10.0)];
        let circular = conv_with(&taps, 1, ErpPadding::Circular);
        assert_eq!(
            run(&circular, ErpPadding::Circular, x),
            [4.0, 1.0, 2.0, 3.0, 18.0, 25.0, 36.0, 47.0]
        );
        let zero = conv_with(&taps, 1, ErpPadding::Zero);
        assert_eq!(
            run(&zero, ErpPadding::Zero, x),
            [0.0, 1.0, 2.0, 3.0, 10.0, 25.0, 36.0, 47.0]
        );
        // Stride 2: outputs centred on columns 0 and 2 (as with zero padding); their left
        // neighbours are columns 3 and 1, the row above row 0 is zero.
        let strided = conv_with(&[(1, 0, 1.0)], 2, ErpPadding::Circular);
        assert_eq!(run(&strided, ErpPadding::Circular, x), [4.0, 2.0]);
    }

    /// `x` rolled right by `k` columns: column `j` of the result is column `j − k` of `x`.
    fn roll(x: Tensor<4>, k: usize) -> Tensor<4> {
        let w = x.dims()[3];
        let tail = x.clone().slice(s![.., .., .., w - k..w]);
        Tensor::cat(vec![tail, x.slice(s![.., .., .., 0..w - k])], 3)
    }

    /// The largest difference between the depth of a rolled input and the rolled depth,
    /// relative to the largest depth.
    fn roll_error(config: &NetConfig, k: usize) -> f32 {
        let device = Device::flex();
        let net = config.init(&device).unwrap();
        let x = Tensor::<4>::random([1, 3, 64, 128], Distribution::Normal(0.0, 1.0), &device);
        let rolled_out = roll(net.forward_equi(x.clone()), k);
        let out_of_rolled = net.forward_equi(roll(x, k));
        let scale: f32 = rolled_out.clone().abs().max().into_scalar();
        let diff: f32 = (rolled_out - out_of_rolled).abs().max().into_scalar();
        diff / scale
    }

    #[test]
    fn circular_equi_nets_commute_with_rolls_by_the_total_stride() {
        for backbone in [Backbone::ResNet18, Backbone::MobileNetV2] {
            let zero = NetConfig::equi(backbone).with_size(64);
            let circular = zero.clone().with_erp_padding(ErpPadding::Circular);
            for k in [32, 64, 96] {
                let err = roll_error(&circular, k);
                assert!(err < 1e-4, "{backbone} circular, roll {k}: {err}");
            }
            // Zero padding does not commute (the test can tell the two apart).
            let err = roll_error(&zero, 32);
            assert!(err > 1e-3, "{backbone} zero, roll 32: {err}");
        }
    }

    #[test]
    fn a_missing_key_reads_as_zero_and_a_bad_name_is_refused() {
        let config = NetConfig::equi(Backbone::ResNet18);
        let mut json = serde_json::to_value(&config).unwrap();
        assert_eq!(json["erp_padding"], "zero");
        json.as_object_mut().unwrap().remove("erp_padding");
        let read: NetConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(read.erp_padding, ErpPadding::Zero);
        json["erp_padding"] = "circular".into();
        let read: NetConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(read.erp_padding, ErpPadding::Circular);
        json["erp_padding"] = "wrap".into();
        let err = serde_json::from_value::<NetConfig>(json)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("erp_padding") && err.contains("`wrap`") && err.contains("zero, circular"),
            "{err}"
        );
    }
}
