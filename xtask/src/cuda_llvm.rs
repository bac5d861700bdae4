//! `cargo xtask cuda-llvm`: the LLVM that `--features cuda` links, from PyPI instead of GitHub.
//!
//! burn-cuda 0.22.1 compiles its kernels with LLVM's NVPTX backend (cubecl-cuda's default
//! `CudaBackend::Llvm`), linked statically through cubecl-llvm, whose build script
//! (tracel-llvm-bundler) downloads an LLVM 23.1 bundle from GitHub unless
//! `<data_local_dir>/tracel/tracel-llvm-<version>/.tracel-llvm-installed` exists; then it reads
//! everything from that folder's `bin/llvm-config`. The PyPI package `mlc-llvm-static` is a
//! static LLVM 23.1 with the NVPTX target in that layout. This task installs it into a cache
//! venv, with the wheel that carries CUDA's `libdevice.10.bc` (the math functions the kernels
//! link at run time), and links it where the bundler looks.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The bundle cubecl-llvm's build script asks for (tracel-llvm-bundler in Cargo.lock).
const BUNDLE: &str = "tracel-llvm-23.1.0-4";
/// The build script's marker of an installed bundle.
const SENTINEL: &str = ".tracel-llvm-installed";
/// The PyPI packages: static LLVM 23.1 with NVPTX, and CUDA's compiler wheel for libdevice.
const PACKAGES: [&str; 2] = [
    "mlc-llvm-static[all]==23.1.1.post0",
    "nvidia-cuda-nvcc-cu12==12.9.86",
];

fn home() -> PathBuf {
    std::env::var_os("HOME").map_or_else(|| ".".into(), PathBuf::from)
}

/// The venv: `$PANO_CUDA_LLVM_DIR`, default `~/.cache/pano-llvm-venv`.
fn venv() -> PathBuf {
    std::env::var_os("PANO_CUDA_LLVM_DIR")
        .map_or_else(|| home().join(".cache/pano-llvm-venv"), PathBuf::from)
}

/// Where the bundler looks: `dirs::data_local_dir()` (`$XDG_DATA_HOME` or `~/.local/share` on
/// Linux) `/tracel/<bundle>`.
pub fn bundle_dir() -> PathBuf {
    let data = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .unwrap_or_else(|| home().join(".local/share"));
    data.join("tracel").join(BUNDLE)
}

/// Whether the bundler will find an installed LLVM.
pub fn installed() -> bool {
    bundle_dir().join(SENTINEL).exists()
}

/// `libdevice.10.bc` in the venv, if the CUDA compiler wheel is installed.
pub fn libdevice() -> Option<PathBuf> {
    let lib = venv().join("lib");
    std::fs::read_dir(&lib)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| {
            e.path()
                .join("site-packages/nvidia/cuda_nvcc/nvvm/libdevice/libdevice.10.bc")
        })
        .find(|p| p.exists())
}

fn output(what: &str, cmd: &mut Command) -> Result<String> {
    let out = cmd
        .output()
        .with_context(|| format!("cuda-llvm: {what}: could not start"))?;
    if !out.status.success() {
        bail!(
            "cuda-llvm: {what} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn run(what: &str, cmd: &mut Command) -> Result<()> {
    crate::step("cuda-llvm", what, cmd)
}

/// `cargo xtask cuda-llvm`.
pub fn install() -> Result<()> {
    let venv = venv();
    let python = venv.join("bin/python");
    if !python.exists() {
        run(
            &format!("creating the venv {}", venv.display()),
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
        )?;
    }
    run(
        &format!("pip install {} (about 500 MB)", PACKAGES.join(" ")),
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet"])
            .args(PACKAGES),
    )?;
    let prefix = PathBuf::from(output(
        "asking mlc_llvm_static for its prefix",
        Command::new(&python).args(["-m", "mlc_llvm_static.config", "--prefix"]),
    )?);
    let config = prefix.join("bin/llvm-config");
    let version = output(
        "llvm-config --version",
        Command::new(&config).arg("--version"),
    )?;
    let targets = output(
        "llvm-config --targets-built",
        Command::new(&config).arg("--targets-built"),
    )?;
    if !version.starts_with("23.1") || !targets.split_whitespace().any(|t| t == "NVPTX") {
        bail!(
            "cuda-llvm: {} is LLVM {version} with targets {targets}; cubecl-llvm needs 23.1 \
             with NVPTX",
            config.display()
        );
    }
    eprintln!(
        "cuda-llvm: LLVM {version} with NVPTX at {}",
        prefix.display()
    );
    link(&prefix)?;
    std::fs::write(prefix.join(SENTINEL), b"")
        .with_context(|| format!("writing {}", prefix.join(SENTINEL).display()))?;
    eprintln!(
        "cuda-llvm: {} -> {} (with {SENTINEL}): `cargo build --release -p pano --features \
         cuda` now links it; libdevice: {}",
        bundle_dir().display(),
        prefix.display(),
        libdevice().map_or("missing".into(), |p| p.display().to_string())
    );
    Ok(())
}

/// Point the bundler's folder at `prefix`, refusing to replace anything but a link.
fn link(prefix: &Path) -> Result<()> {
    let dir = bundle_dir();
    match std::fs::symlink_metadata(&dir) {
        Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(&dir)?,
        Ok(_) => bail!(
            "cuda-llvm: {} exists and is not a link (a bundle the build script downloaded?): \
             nothing was changed; remove it to use the PyPI LLVM",
            dir.display()
        ),
        Err(_) => {}
    }
    std::fs::create_dir_all(dir.parent().expect("a parent"))?;
    #[cfg(unix)]
    return std::os::unix::fs::symlink(prefix, &dir)
        .with_context(|| format!("linking {}", dir.display()));
    #[cfg(not(unix))]
    bail!(
        "cuda-llvm: linking {} to {} is implemented on Linux only",
        dir.display(),
        prefix.display()
    )
}
