//! The optimiser: Adam as the reference uses it (lr 1e-4, betas 0.9/0.999, eps 1e-8 — not Burn's
//! default 1e-5 — no weight decay, no schedule; UniFuse `trainer.py::Trainer.__init__`), with
//! options for the rest.

use burn::optim::{
    AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
    decay::WeightDecayConfig,
};
use burn::prelude::*;
use pano_kernels::AdamStep;
use serde::{Deserialize, Serialize};

/// Adam settings and the learning-rate schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimConfig {
    /// Learning rate (the reference's `--learning_rate`).
    pub lr: f64,
    /// Adam β₁.
    pub beta1: f32,
    /// Adam β₂.
    pub beta2: f32,
    /// Adam ε (PyTorch's 1e-8; Burn's default would be 1e-5).
    pub eps: f32,
    /// L2 weight decay added to the gradient (PyTorch `Adam(weight_decay=…)`); 0 = none.
    pub weight_decay: f32,
    /// How the learning rate changes over epochs.
    pub schedule: Schedule,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            schedule: Schedule::Constant,
        }
    }
}

/// A learning-rate schedule over epochs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Schedule {
    /// The reference: the same rate throughout.
    Constant,
    /// Multiply by `gamma` every `every` epochs.
    Step {
        /// Epochs between decays.
        every: usize,
        /// Factor applied at each decay.
        gamma: f64,
    },
    /// Cosine from `lr` at the first epoch down to `min_lr` at the last.
    Cosine {
        /// The rate at the last epoch.
        min_lr: f64,
    },
}

impl OptimConfig {
    /// A fresh Adam with these settings.
    pub fn init(&self) -> ModuleOptimizer {
        let decay = (self.weight_decay > 0.0).then(|| WeightDecayConfig::new(self.weight_decay));
        let burn = AdamConfig::new()
            .with_beta_1(self.beta1)
            .with_beta_2(self.beta2)
            .with_epsilon(self.eps)
            .with_weight_decay(decay)
            .build();
        ModuleOptimizer::from(Adam {
            burn,
            config: self.clone(),
        })
    }

    /// Check every value against what Adam and the schedules need; an error is the field (as a
    /// config names it) and what was expected.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let beta = |v: f32| (0.0..1.0).contains(&v);
        let mut checks = vec![
            ("optim.lr", positive(self.lr), "a positive number", self.lr),
            (
                "optim.beta1",
                beta(self.beta1),
                "in [0, 1)",
                self.beta1.into(),
            ),
            (
                "optim.beta2",
                beta(self.beta2),
                "in [0, 1)",
                self.beta2.into(),
            ),
            (
                "optim.eps",
                positive(self.eps.into()),
                "a positive number",
                self.eps.into(),
            ),
            (
                "optim.weight_decay",
                self.weight_decay.is_finite() && self.weight_decay >= 0.0,
                "a number ≥ 0 (0: none)",
                self.weight_decay.into(),
            ),
        ];
        match self.schedule {
            Schedule::Constant => {}
            Schedule::Step { every, gamma } => checks.extend([
                (
                    "optim.schedule.every",
                    every >= 1,
                    "at least 1",
                    every as f64,
                ),
                (
                    "optim.schedule.gamma",
                    positive(gamma),
                    "a positive number",
                    gamma,
                ),
            ]),
            Schedule::Cosine { min_lr } => checks.push((
                "optim.schedule.min_lr",
                min_lr.is_finite() && (0.0..=self.lr).contains(&min_lr),
                "a number from 0 to lr",
                min_lr,
            )),
        }
        for (field, ok, expected, got) in checks {
            if !ok {
                return Err((field, format!("must be {expected}, got {got}")));
            }
        }
        Ok(())
    }

    /// The learning rate for epoch `epoch` (1-based) of `epochs`.
    pub fn lr_at(&self, epoch: usize, epochs: usize) -> f64 {
        match self.schedule {
            Schedule::Constant => self.lr,
            Schedule::Step { every, gamma } => {
                self.lr * gamma.powi(((epoch - 1) / every.max(1)) as i32)
            }
            Schedule::Cosine { min_lr } => {
                let t = if epochs > 1 {
                    (epoch - 1) as f64 / (epochs - 1) as f64
                } else {
                    0.0
                };
                min_lr + 0.5 * (self.lr - min_lr) * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

/// Burn's Adam, with each parameter's step in one pass over memory where the parameter lives on
/// flex ([`pano_kernels::adam`]; about a dozen tensor operations otherwise, a quarter of a small
/// training step). The state is Burn's `AdamState`, so an `optim.bpk` is Burn's format either way.
#[derive(Clone)]
struct Adam {
    /// Burn's Adam with the same settings: the step on other backends.
    burn: burn::optim::Adam,
    config: OptimConfig,
}

impl Optimizer for Adam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        if !pano_kernels::runs_kernels(&tensor.device()) {
            return self.burn.step(lr, tensor, grad, state);
        }
        let (time, moment1, moment2) = match state {
            Some(AdamState { momentum }) => (momentum.time, momentum.moment_1, momentum.moment_2),
            None => (0, grad.zeros_like(), grad.zeros_like()),
        };
        let c = &self.config;
        let step = AdamStep::new(lr, c.beta1, c.beta2, c.eps, c.weight_decay, time + 1);
        let (tensor, moment1, moment2) =
            pano_kernels::adam(tensor, grad, moment1, moment2, step).expect("a parameter on flex");
        let momentum = AdaptiveMomentumState::new(time + 1, moment1, moment2);
        (tensor, Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        burn::optim::Adam::to_device(state, device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_references() {
        let c = OptimConfig::default();
        assert_eq!(
            (c.lr, c.beta1, c.beta2, c.eps, c.weight_decay),
            (1e-4, 0.9, 0.999, 1e-8, 0.0)
        );
        assert_eq!(c.lr_at(30, 30), 1e-4);
    }

    /// Three steps of ours and of Burn's `Adam` with the same settings, with a save and reload in
    /// between: the same parameters to the last bit (the fused kernel does Burn's arithmetic),
    /// and Burn's optimiser resumes from our `optim.bpk`.
    #[test]
    fn fused_adam_is_burns_adam() {
        use burn::nn::{Linear, LinearConfig};
        use burn::optim::GradientsParams;
        let device = Device::flex().autodiff();
        device.seed(3);
        let config = OptimConfig {
            weight_decay: 0.01,
            ..Default::default()
        };
        let start: Linear = LinearConfig::new(300, 200).init(&device);
        let x = Tensor::<2>::random([4, 300], burn::tensor::Distribution::Default, &device);
        let grads = |net: &Linear| {
            let loss = net.forward(x.clone()).powi_scalar(2).sum();
            GradientsParams::from_grads(loss.backward(), net)
        };
        let burns = || {
            AdamConfig::new()
                .with_epsilon(config.eps)
                .with_weight_decay(Some(WeightDecayConfig::new(config.weight_decay)))
                .init()
        };
        let (mut ours, mut theirs) = (config.init(), burns());
        let (mut a, mut b) = (start.clone(), start);
        for step in 0..3 {
            if step == 2 {
                // Each side resumes from the other's saved state.
                let (ours_bytes, theirs_bytes) =
                    (ours.into_bytes().unwrap(), theirs.into_bytes().unwrap());
                ours = config.init().from_bytes(theirs_bytes).unwrap();
                theirs = burns().from_bytes(ours_bytes).unwrap();
            }
            let (ga, gb) = (grads(&a), grads(&b));
            a = ours.step(1e-2, a, ga);
            b = theirs.step(1e-2, b, gb);
            let values = |net: &Linear| net.weight.val().into_data().try_to_vec::<f32>().unwrap();
            assert_eq!(values(&a), values(&b), "step {step}");
        }
    }

    #[test]
    fn schedules() {
        let step = OptimConfig {
            schedule: Schedule::Step {
                every: 10,
                gamma: 0.5,
            },
            ..Default::default()
        };
        assert_eq!(step.lr_at(10, 30), 1e-4);
        assert_eq!(step.lr_at(11, 30), 0.5e-4);
        let cos = OptimConfig {
            schedule: Schedule::Cosine { min_lr: 0.0 },
            ..Default::default()
        };
        assert!((cos.lr_at(1, 5) - 1e-4).abs() < 1e-12 && cos.lr_at(5, 5).abs() < 1e-12);
        assert!((cos.lr_at(3, 5) - 0.5e-4).abs() < 1e-12);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err =
            serde_json::from_str::<OptimConfig>(r#"{"lr": 1e-3, "momentum": 0.9}"#).unwrap_err();
        assert!(err.to_string().contains("momentum"), "{err}");
        let c: OptimConfig =
            serde_json::from_str(r#"{"schedule": {"kind": "step", "every": 5, "gamma": 0.1}}"#)
                .unwrap();
        assert_eq!(
            c.schedule,
            Schedule::Step {
                every: 5,
                gamma: 0.1
            }
        );
    }
}
