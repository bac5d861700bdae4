//! The backward pass, after the device has run what is queued before it.
//!
//! With Burn 0.22.1's kernel fusion on wgpu, a forward pass and its backward pass queued
//! together, with nothing read in between, give wrong outputs and gradients (measured on
//! lavapipe, stock and exact alike; doc/gpu.md, "Forward and backward queued together"). Reading
//! a value of the forward, or synchronising the device, before `backward()` avoids it. Every
//! backward pass of pano whose forward output is not read first goes through [`backward`];
//! the training step reads its loss first ([`crate::shard::ShardedLoss`]).

use burn::prelude::*;
use burn::tensor::Gradients;

use crate::{Result, TrainError};

/// The gradients of `loss`, computed after `loss`'s device has finished its queued work.
pub fn backward<const D: usize>(loss: Tensor<D>) -> Result<Gradients> {
    let device = loss.device();
    device.sync().map_err(|e| TrainError::Device {
        device: format!("{device:?}"),
        source: Box::new(e),
    })?;
    Ok(loss.backward())
}
