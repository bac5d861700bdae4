//! Random initial weights drawn on the host, so that one seed gives the same network on every
//! backend.
//!
//! Burn's [`Initializer`] draws with the device's own generator (`Tensor::random`): flex, wgpu
//! and CUDA each produce different numbers from the same seed, and flex's generator is one
//! global stream shared by every thread of the process. [`NetConfig::init_drawn`] instead builds
//! the network (lazily, nothing drawn) and replaces each random parameter by values drawn from a
//! caller's uniform source on the host, with the distribution that the layer's [`Initializer`]
//! would use, then uploads them to the parameter's device.

use burn::module::{Module, ModuleMapper, Param};
use burn::nn::Initializer;
use burn::nn::LinearConfig;
use burn::nn::conv::Conv2dConfig;
use burn::prelude::*;

use crate::layers::KAIMING_FAN_OUT;
use crate::net::{ConfigError, DepthNet, NetConfig};

impl NetConfig {
    /// Build the network on `device` with every random parameter drawn on the host from
    /// `uniform` (independent uniform numbers in `[0, 1)`), in the order the module's fields are
    /// declared. The distributions are the reference's, as in [`NetConfig::init`]; the values
    /// depend only on `uniform`, never on the backend. BatchNorm's weight and bias (ones and
    /// zeros) are not random and are left to Burn.
    pub fn init_drawn(
        &self,
        device: &Device,
        uniform: &mut dyn FnMut() -> f64,
    ) -> Result<DepthNet, ConfigError> {
        let net = self.init(device)?;
        Ok(net.map(&mut HostDraw {
            path: Vec::new(),
            uniform,
            conv_fans: None,
        }))
    }
}

/// The [`ModuleMapper`] that redraws parameters; `path` holds `(field, parent type)` pairs.
struct HostDraw<'a> {
    path: Vec<(String, String)>,
    uniform: &'a mut dyn FnMut() -> f64,
    /// The fans of the convolution weight drawn last: Burn draws a convolution's bias with its
    /// weight's fans, and `Conv2d` declares `weight` before `bias`.
    conv_fans: Option<(usize, usize)>,
}

/// How one parameter is drawn.
enum Draw {
    Uniform {
        bound: f64,
    },
    Normal {
        std: f64,
    },
    /// Not random (BatchNorm's affine parameters): left as Burn builds it.
    Keep,
}

impl HostDraw<'_> {
    /// The rule of the parameter at the current path with shape `dims`: the initializer its
    /// layer is built with (`layers::encoder_conv` for the encoders' convolutions, Burn's
    /// defaults for the decoder's and fusion's convolutions and the SE layers' linears), with
    /// the fans Burn's `Conv2dConfig::init` / `LinearConfig::init` pass.
    fn rule(&mut self, dims: &[usize]) -> Draw {
        let (field, parent) = self
            .path
            .last()
            .expect("a parameter is a field of a module");
        // The path starts with the `DepthNet` variant, then `equi_encoder`, `cube_encoder`,
        // `fusion` or `decoder`.
        let in_encoder = self.path.iter().any(|(f, _)| f.ends_with("_encoder"));
        let conv_initializer = || {
            if in_encoder {
                KAIMING_FAN_OUT
            } else {
                Conv2dConfig::new([1, 1], [1, 1]).initializer
            }
        };
        let (initializer, (fan_in, fan_out)) = match (parent.as_str(), field.as_str(), dims) {
            ("Struct:BatchNorm", ..) => return Draw::Keep,
            // [out, in / groups, kh, kw]: fan_in = in / groups · k, fan_out = out / groups · k.
            // The only grouped convolutions here are MobileNetV2's depthwise ones
            // (in / groups = 1, groups = out); no dense convolution has a single input channel.
            ("Struct:Conv2d", "weight", &[out, in_per_group, kh, kw]) => {
                let groups = if in_per_group == 1 { out } else { 1 };
                let fans = (in_per_group * kh * kw, out / groups * kh * kw);
                self.conv_fans = Some(fans);
                (conv_initializer(), fans)
            }
            ("Struct:Conv2d", "bias", &[_]) => (
                conv_initializer(),
                self.conv_fans
                    .expect("Conv2d declares its weight before its bias"),
            ),
            // [in, out].
            ("Struct:Linear", "weight", &[d_in, d_out]) => {
                (LinearConfig::new(1, 1).initializer, (d_in, d_out))
            }
            _ => panic!(
                "no host initialisation rule for {parent} field {field} {dims:?} at {}",
                self.path
                    .iter()
                    .map(|(f, _)| f.as_str())
                    .collect::<Vec<_>>()
                    .join(".")
            ),
        };
        distribution(&initializer, fan_in, fan_out)
    }
}

/// The distribution Burn's `Initializer::init_tensor` uses (burn-nn 0.22.1
/// `initializer.rs::Initializer::init_tensor`, `kaiming_std`): Kaiming uniform on
/// `±√3 · gain / √fan`, Kaiming normal with `std = gain / √fan`. Only the two kinds this
/// project's layers use are covered.
fn distribution(initializer: &Initializer, fan_in: usize, fan_out: usize) -> Draw {
    let fan = |fan_out_only: bool| (if fan_out_only { fan_out } else { fan_in }) as f64;
    match *initializer {
        Initializer::KaimingUniform { gain, fan_out_only } => Draw::Uniform {
            bound: 3f64.sqrt() * gain / fan(fan_out_only).sqrt(),
        },
        Initializer::KaimingNormal { gain, fan_out_only } => Draw::Normal {
            std: gain / fan(fan_out_only).sqrt(),
        },
        ref other => panic!("no host draw for initializer {other:?}"),
    }
}

impl ModuleMapper for HostDraw<'_> {
    fn enter_module(&mut self, name: &str, container_type: &str) {
        self.path
            .push((name.to_string(), container_type.to_string()));
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let dims = param.lazy_shape().to_vec();
        let n: usize = dims.iter().product();
        let values: Vec<f32> = match self.rule(&dims) {
            Draw::Keep => return param,
            Draw::Uniform { bound } => (0..n)
                .map(|_| ((2.0 * (self.uniform)() - 1.0) * bound) as f32)
                .collect(),
            Draw::Normal { std } => (0..n)
                .map(|_| (normal(self.uniform) * std) as f32)
                .collect(),
        };
        let device = param.lazy_device();
        let id = param.id;
        let tensor = Tensor::from_data(TensorData::new(values, dims), &device);
        param.transform_for_load(tensor, id)
    }
}

/// A standard normal number from two uniform ones (Box–Muller; `1 − u` keeps the logarithm
/// finite, as `uniform` may return 0).
fn normal(uniform: &mut dyn FnMut() -> f64) -> f64 {
    let (u, v) = (1.0 - uniform(), uniform());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use burn::module::ModuleVisitor;

    use super::*;
    use crate::{Backbone, FusionKind, NetKind};

    /// Every float parameter of a module, in visiting order.
    struct Values(Vec<Vec<f32>>);

    impl ModuleVisitor for Values {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            self.0.push(data.try_to_vec::<f32>().expect("f32"));
        }
    }

    fn values(net: &DepthNet) -> Vec<Vec<f32>> {
        let mut v = Values(Vec::new());
        net.visit(&mut v);
        v.0
    }

    /// A uniform source with a fixed stream (an LCG; the statistics below need nothing better).
    fn source(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn configs() -> [NetConfig; 3] {
        [
            NetConfig::unifuse(Backbone::ResNet18).with_size(64),
            NetConfig::unifuse(Backbone::MobileNetV2)
                .with_fusion(FusionKind::BiProj)
                .with_size(64),
            NetConfig::new(NetKind::Equi, Backbone::ResNet18).with_size(64),
        ]
    }

    /// The values come from the source alone: seeding the device's own generator differently
    /// changes nothing (a parameter left to Burn's random initializer would change).
    #[test]
    fn weights_do_not_depend_on_the_device_generator() {
        let device = Device::flex();
        let config = &configs()[1];
        device.seed(1);
        let a = values(&config.init_drawn(&device, &mut source(7)).unwrap());
        device.seed(2);
        let b = values(
            &config
                .init_drawn(&device.clone().autodiff(), &mut source(7))
                .unwrap(),
        );
        assert_eq!(a, b);
        let c = values(&config.init_drawn(&device, &mut source(8)).unwrap());
        assert_ne!(a, c, "another stream gives other weights");
    }

    /// Each parameter has the distribution Burn's initializer gives it: the same standard
    /// deviation (within 10 %, for parameters with at least 2000 values) and the same shape
    /// (uniform: nothing beyond √3·std; normal: about 7 % of values beyond 1.8·std).
    #[test]
    fn distributions_are_burns() {
        let device = Device::flex();
        device.seed(5);
        for config in configs() {
            let ours = values(&config.init_drawn(&device, &mut source(3)).unwrap());
            let burns = values(&config.init(&device).unwrap());
            assert_eq!(ours.len(), burns.len());
            let mut checked = 0;
            for (k, (a, b)) in ours.iter().zip(&burns).enumerate() {
                assert_eq!(a.len(), b.len(), "{config:?} parameter {k}");
                if a.len() < 2000 {
                    continue;
                }
                let std = |v: &[f32]| {
                    let n = v.len() as f64;
                    let m = v.iter().map(|&x| x as f64).sum::<f64>() / n;
                    (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / n).sqrt()
                };
                let tail = |v: &[f32], s: f64| {
                    v.iter().filter(|&&x| (x as f64).abs() > 1.8 * s).count() as f64
                        / v.len() as f64
                };
                let (sa, sb) = (std(a), std(b));
                assert!(
                    (sa / sb - 1.0).abs() < 0.1,
                    "{config:?} parameter {k}: std {sa} vs Burn's {sb}"
                );
                let (ta, tb) = (tail(a, sa), tail(b, sb));
                assert!(
                    (ta - tb).abs() < 0.03,
                    "{config:?} parameter {k}: tail {ta} vs Burn's {tb}"
                );
                checked += 1;
            }
            assert!(
                checked > 10,
                "{config:?}: only {checked} parameters checked"
            );
        }
    }
}
