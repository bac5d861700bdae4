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
    /// NVIDIA GPU through CUDA (feature `cuda`).
    Cuda,
}

impl Backend {
    /// Where the loader computes the cube strip: on its CPU threads for a CPU backend (about
    /// twice as fast there as the tensor gather), on the device for a GPU.
    pub fn cube_strip(self) -> CubeStrip {
        match self {
            Backend::Flex | Backend::Ndarray => CubeStrip::Workers,
            Backend::Wgpu | Backend::Cuda => CubeStrip::Device,
        }
    }

    /// The device of this backend, or an error naming the Cargo feature that compiles it.
    pub fn device(self) -> Result<Device> {
        Ok(self.devices(1)?.remove(0))
    }

    /// `n` devices of this backend for data-parallel training: GPUs `0 … n−1` (the default GPU
    /// when `n` is 1), or the one CPU device `n` times (Burn has a single flex or ndarray
    /// device; the batch is then split into `n` shards computed side by side).
    pub fn devices(self, n: usize) -> Result<Vec<Device>> {
        match self {
            Backend::Flex => Ok(vec![Device::flex(); n]),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)] // ndarray is offered beside flex, though deprecated
            Backend::Ndarray => Ok(vec![Device::ndarray(); n]),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(match n {
                1 => vec![Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)],
                n => (0..n)
                    .map(|i| Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(i)))
                    .collect(),
            }),
            #[cfg(feature = "cuda")]
            Backend::Cuda => {
                cuda_driver()?;
                Ok((0..n).map(Device::cuda).collect())
            }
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

/// Whether the NVIDIA driver loads and starts. cudarc loads `libcuda` on first use and panics
/// (in a Burn worker thread, past any error handling) when it is missing, so it is asked here
/// first, on this thread, with its panic message held back.
#[cfg(feature = "cuda")]
fn cuda_driver() -> Result<()> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let init = std::panic::catch_unwind(cudarc::driver::result::init);
    std::panic::set_hook(hook);
    match init {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => bail!(
            "--backend cuda: the NVIDIA driver is installed but does not start ({e:?}): is there \
             an NVIDIA GPU (nvidia-smi)?"
        ),
        Err(_) => bail!(
            "--backend cuda: no NVIDIA driver found (libcuda.so does not load): it needs an \
             NVIDIA GPU with its driver; use --backend wgpu or flex on this machine"
        ),
    }
}
