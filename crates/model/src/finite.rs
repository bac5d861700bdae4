//! Finiteness checks of a model's parameters and of a step's gradients: the training loop stops
//! (or skips the step) on a NaN or infinity instead of stepping with it, and never saves a
//! model holding one; inference refuses to load one ([`crate::checkpoint`]).

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;

/// Collects one sum per tensor, so that a single read back answers for all of them. A sum is
/// finite when every element is, unless finite elements overflow it (magnitudes near 1e38, a
/// diverged model anyway); one sum per tensor keeps unrelated tensors from adding up.
#[derive(Default)]
struct Sums {
    sums: Vec<Tensor<1>>,
}

impl Sums {
    fn push<const D: usize>(&mut self, t: Tensor<D>) {
        self.sums.push(t.sum());
    }

    /// Whether every collected sum is finite (true when there is none).
    fn all_finite(self) -> bool {
        if self.sums.is_empty() {
            return true;
        }
        Tensor::cat(self.sums, 0)
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("f32 data")
            .into_iter()
            .all(f32::is_finite)
    }
}

struct ParamSums(Sums);

impl ModuleVisitor for ParamSums {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.val());
    }
}

struct GradSums<'a> {
    grads: &'a GradientsParams,
    sums: Sums,
}

impl ModuleVisitor for GradSums<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.sums.push(g);
        }
    }
}

/// Whether every parameter and running statistic (BatchNorm's mean and variance) of `module`
/// is finite.
pub fn module_is_finite<M: Module>(module: &M) -> bool {
    let mut visitor = ParamSums(Sums::default());
    module.visit(&mut visitor);
    visitor.0.all_finite()
}

/// Whether every gradient in `grads` of `module`'s parameters is finite.
pub fn grads_are_finite<M: Module>(module: &M, grads: &GradientsParams) -> bool {
    let mut visitor = GradSums {
        grads,
        sums: Sums::default(),
    };
    module.visit(&mut visitor);
    visitor.sums.all_finite()
}

#[cfg(test)]
mod tests {
    use burn::nn::{Linear, LinearConfig};
    use burn::tensor::TensorData;

    use super::*;

    #[test]
    fn a_single_nan_or_infinity_is_found() {
        let device = Device::flex();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        assert!(module_is_finite(&model));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut w = vec![0.5f32; 6];
            w[4] = bad;
            let weight = Tensor::<2>::from_data(TensorData::new(w, [3, 2]), &device);
            let broken = Linear {
                weight: Param::from_tensor(weight),
                ..model.clone()
            };
            assert!(!module_is_finite(&broken), "{bad} not found");
        }
    }

    #[test]
    fn gradients_of_a_nan_loss_are_not_finite() {
        let device = Device::flex().autodiff();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 2.0, 3.0], [1, 3]), &device);
        let good = model.forward(x.clone()).sum();
        let grads = GradientsParams::from_grads(good.backward(), &model);
        assert!(grads_are_finite(&model, &grads));
        let nan = Tensor::<2>::from_data(TensorData::new(vec![f32::NAN; 3], [1, 3]), &device);
        let bad = model.forward(x.mul(nan)).sum();
        let grads = GradientsParams::from_grads(bad.backward(), &model);
        assert!(!grads_are_finite(&model, &grads));
    }
}
