//! The one place that names a backend: `--backend` picks among the compiled ones.

use anyhow::{Result, bail};
use burn::prelude::Device;
use clap::ValueEnum;
use pano_data::CubeStrip;

/// A compute backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum Backend {
    /// Burn's pure-Rust CPU backend (always compiled; the default).
    #[default]
    Flex,
    /// Burn's deprecated ndarray CPU backend (feature `ndarray`).
    Ndarray,
    /// GPU through wgpu: Vulkan, Metal, DX12 (feature `wgpu`).
    Wgpu,
}

impl Backend {
    /// Where the loader computes the cube strip: on its CPU threads for a CPU backend (about
    /// twice as fast there as the tensor gather), on the device for a GPU.
    pub fn cube_strip(self) -> CubeStrip {
        match self {
            Backend::Flex | Backend::Ndarray => CubeStrip::Workers,
            Backend::Wgpu => CubeStrip::Device,
        }
    }

    /// The device of this backend, or an error naming the Cargo feature that compiles it.
    pub fn device(self) -> Result<Device> {
        match self {
            Backend::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)] // the user asked for ndarray; flex is the default
            Backend::Ndarray => Ok(Device::ndarray()),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[allow(unreachable_patterns)]
            other => {
                let feature = format!("{other:?}").to_lowercase();
                bail!(
                    "this pano was built without the {feature} backend; rebuild with \
                     `--features {feature}` (e.g. `cargo xtask train --features {feature}`)"
                )
            }
        }
    }
}
