//! One Adam step over a parameter in a single pass: the gradient (plus L2 decay), both moments and
//! the parameter are updated element by element, where a composition of tensor operations makes
//! about a dozen passes over memory.
//!
//! The arithmetic is Burn's `burn-optim` `optim/adam.rs` (`Adam::step`, `AdaptiveMomentum::
//! transform`), operation for operation in float32, so the two agree to the last bit.

use rayon::prelude::*;

/// Elements per parallel chunk.
const CHUNK: usize = 1 << 15;

/// The scalars of one Adam step, all as Burn's Adam rounds them to float32.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    /// The learning rate.
    pub lr: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// `bias_correction2_sqrt / (1 − β₁ᵗ)`.
    pub moment_scale: f32,
    /// `ε · bias_correction2_sqrt`.
    pub epsilon: f32,
    /// L2 weight decay added to the gradient (`g + decay · θ`); 0 for none.
    pub decay: f32,
}

impl AdamStep {
    /// The coefficients of step `time` (1-based) of Adam with these settings.
    pub fn new(lr: f64, beta1: f32, beta2: f32, epsilon: f32, decay: f32, time: usize) -> Self {
        let time = i32::try_from(time).expect("fewer than 2³¹ optimiser steps");
        let bias_correction2_sqrt = (1.0 - beta2.powi(time)).sqrt();
        Self {
            lr: lr as f32,
            beta1,
            beta2,
            moment_scale: bias_correction2_sqrt / (1.0 - beta1.powi(time)),
            epsilon: epsilon * bias_correction2_sqrt,
            decay,
        }
    }
}

/// Update `param`, `moment1` and `moment2` in place from `grad`.
pub fn update(
    step: &AdamStep,
    param: &mut [f32],
    moment1: &mut [f32],
    moment2: &mut [f32],
    grad: &[f32],
) {
    let n = param.len();
    assert!(
        moment1.len() == n && moment2.len() == n && grad.len() == n,
        "Adam: parameter, moments and gradient differ in length"
    );
    if n <= CHUNK {
        update_chunk(step, param, moment1, moment2, grad);
    } else {
        param
            .par_chunks_mut(CHUNK)
            .zip(moment1.par_chunks_mut(CHUNK))
            .zip(moment2.par_chunks_mut(CHUNK).zip(grad.par_chunks(CHUNK)))
            .for_each(|((p, m), (v, g))| update_chunk(step, p, m, v, g));
    }
}

fn update_chunk(s: &AdamStep, param: &mut [f32], m: &mut [f32], v: &mut [f32], grad: &[f32]) {
    let (keep1, keep2) = (s.beta1, s.beta2);
    let (take1, take2) = (1.0 - s.beta1, 1.0 - s.beta2);
    for (((p, m), v), &g) in param.iter_mut().zip(m).zip(v).zip(grad) {
        let g = if s.decay == 0.0 { g } else { g + *p * s.decay };
        *m = *m * keep1 + g * take1;
        *v = *v * keep2 + (g * g) * take2;
        let delta = (*m * s.moment_scale) / (v.sqrt() + s.epsilon);
        *p -= delta * s.lr;
    }
}
