//! UniFuse ("UniFuse: Unidirectional Fusion for 360° Panorama Depth Estimation", Jiang et al.,
//! RA-L 2021) and its Equi baseline in Burn: a port of the reference's `networks/`, with
//! weight import from its PyTorch checkpoints.
//!
//! ```text
//!  equi [b,3,h,w] ──► equi encoder ──► feat0..4 ─────────────┐
//!                                                            fusion(k) ──► decoder ──► depth [b,1,h,w]
//!  cube [b,3,h/2,3h] ─► faces [6b,3,h/2,h/2] ─► cube encoder ─► C2E(k) ┘
//! ```
//!
//! # Use
//! ```no_run
//! use burn::prelude::*;
//! use pano_model::{Backbone, NetConfig};
//!
//! let device = Device::flex();
//! let config = NetConfig::unifuse(Backbone::ResNet18).with_size(256);
//! let net = config.init(&device).expect("256×512 is a valid size");
//! let equi = Tensor::<4>::zeros([1, 3, 256, 512], &device); // ImageNet-normalised RGB
//! let depth = net.forward_equi(equi); // [1, 1, 256, 512], metres in (0, 10)
//! ```
//! The training loop uses [`NetConfig::init_drawn`] (weights drawn on the host, the same on
//! every backend), [`DepthNet::forward`], Burn's `Module` methods, and
//! [`weights::save_net`] / [`weights::load_net`].
//!
//! # Modules
//! - [`resnet`], [`mobilenet`]: torchvision encoders cut into five stages; [`encoder`] picks one.
//! - [`layers`]: `Conv3x3`, `ConvBlock`, `upsample`; [`decoder`]: the shared decoder and head.
//! - [`fusion`]: CEE (± SE), Concat, BiProj.
//! - [`net`]: `UniFuse`, `Equi`, the [`DepthNet`] enum and [`NetConfig`].
//! - [`padding`]: zero or circular horizontal padding of the equirectangular branch.
//! - [`init`]: random initial weights drawn on the host.
//! - [`weights`]: PyTorch import (reference checkpoints, torchvision ImageNet weights) and our
//!   burnpack checkpoints.
//! - [`checkpoint`]: a training run's checkpoint folders as inference reads them
//!   ([`checkpoint::load_model`]: the network a `--checkpoint` argument names, verified).
//! - [`finite`]: finiteness checks of a network's parameters and of a step's gradients.

// Variants are Burn enum modules (`Encoder`, `Block`, `Fusion`, `DepthNet`, ...), built once and
// moved only when a model is loaded; their sizes do not matter.
#![allow(clippy::large_enum_variant)]

pub mod checkpoint;
pub mod decoder;
pub mod encoder;
pub mod finite;
pub mod fusion;
pub mod init;
pub mod layers;
pub mod mobilenet;
pub mod net;
pub mod padding;
pub mod resnet;
pub mod seam;
pub mod weights;

pub use encoder::Backbone;
pub use fusion::FusionKind;
pub use net::{
    ConfigError, DepthNet, MAX_NET_HEIGHT, NetConfig, NetKind, SIZE_MULTIPLE, is_supported_height,
};
pub use padding::ErpPadding;
pub use weights::WeightsError;

/// The crate README's example, compiled and run as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctest;
