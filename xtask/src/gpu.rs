//! `cargo xtask test-wgpu` and `cargo xtask gpu-check`: the GPU suite (`crates/cli/tests/gpu.rs`)
//! here on wgpu, and a folder that runs it and the GPU timings on an NVIDIA machine without Rust.
//!
//! Both build `pano` with the GPU features in a target directory of their own (a cold build
//! compiles Burn's GPU stack, ~40 min on 2 cores), so the CPU build of the README's commands is
//! never invalidated.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// The features of the GPU suite's build: wgpu, and ndarray, whose parity tests run in this
/// suite rather than in the default one (README, "Backends").
const FEATURES: &str = "wgpu,ndarray";

/// The features of the GPU check's build: the suite's, cuda (which links the LLVM of
/// `cargo xtask cuda-llvm`) and Burn's `autotune-checks` (every autotuned call runs all its
/// candidates while autotune logging is on; `gpu_check.py` turns the logging off in a
/// `cubecl.toml` except for its checks run).
const CHECK_FEATURES: &str = "wgpu,ndarray,cuda,burn/autotune-checks";

/// The folder `gpu-check` writes, at the workspace root (ignored by git).
const FOLDER: &str = "gpu-check";

/// What may travel to a GPU machine with the working tree, bytes.
const TRAVEL_LIMIT: u64 = 64 * 1024 * 1024;

pub const HELP_TEST: &str = "usage: cargo xtask test-wgpu [--exact] [--features F] [TEST FILTER...]
  checks for Vulkan, builds pano with --features wgpu,ndarray (plus F) in its own target
  directory ($PANO_GPU_TARGET_DIR, default ~/.cache/pano-target-gpu; the first build takes
  ~40 min on 2 cores), names the Vulkan device and runs the GPU suite
  (crates/cli/tests/gpu.rs) on Device::wgpu; --exact runs it on the lavapipe that
  `cargo xtask lavapipe` built (no shader loop limit)";

pub const HELP_CHECK: &str = "usage: cargo xtask gpu-check
  builds (as test-wgpu does, plus --features cuda, which needs `cargo xtask cuda-llvm` first)
  the pano binary and the GPU suite (with its timings), strips them and packs them into
  gpu-check/bin.tar.xz with gpu_check.py, the PyTorch twin and CUDA's libdevice; on a machine
  with an NVIDIA GPU, `python3 gpu-check/gpu_check.py` runs the parity checks on cuda and wgpu
  and times pano and PyTorch side by side (doc/gpu.md). The cuda build binds CUDA 12.4's
  driver API (CUDARC_CUDA_VERSION=12040; set it to bind another)";

fn target_dir() -> PathBuf {
    std::env::var_os("PANO_GPU_TARGET_DIR").map_or_else(
        || {
            let home = std::env::var_os("HOME").unwrap_or_else(|| ".".into());
            Path::new(&home).join(".cache/pano-target-gpu")
        },
        PathBuf::from,
    )
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// The CUDA API version the cuda build binds (cudarc's `CUDARC_CUDA_VERSION`; without it and
/// without nvcc, cudarc binds its newest, 13.4, which drivers older than 13.4 lack): 12.4,
/// which every driver since 550 provides. The environment variable overrides it.
const CUDA_API: &str = "12040";

/// `cargo ARGS` in the GPU target directory, with the GPU builds' environment.
fn cargo_command(args: &[&str]) -> Command {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(args)
        .env("CARGO_TARGET_DIR", target_dir())
        .env(
            "CUDARC_CUDA_VERSION",
            std::env::var("CUDARC_CUDA_VERSION").unwrap_or_else(|_| CUDA_API.into()),
        )
        .current_dir(workspace());
    cmd
}

/// `cargo ARGS` in the GPU target directory; with `json`, the executables of the test targets
/// cargo reports (not the binaries a test depends on).
fn cargo(args: &[&str], json: bool) -> Result<Vec<PathBuf>> {
    let mut cmd = cargo_command(args);
    if !json {
        let status = cmd.status().context("running cargo")?;
        if !status.success() {
            bail!("`cargo {}` failed ({status})", args.join(" "));
        }
        return Ok(Vec::new());
    }
    cmd.arg("--message-format=json-render-diagnostics")
        .stderr(std::process::Stdio::inherit());
    let out = cmd.output().context("running cargo")?;
    if !out.status.success() {
        bail!("`cargo {}` failed ({})", args.join(" "), out.status);
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|m| {
            m["target"]["kind"]
                .as_array()
                .is_some_and(|kinds| kinds.iter().any(|k| k == "test"))
        })
        .filter_map(|m| m["executable"].as_str().map(PathBuf::from))
        .collect())
}

/// Vulkan's loader and at least one driver manifest (ICD), on Linux; elsewhere wgpu picks
/// Metal or DX12 and nothing is checked.
fn check_vulkan() -> Result<()> {
    if !cfg!(target_os = "linux") {
        return Ok(());
    }
    let loader = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
    ]
    .iter()
    .any(|d| Path::new(d).join("libvulkan.so.1").exists());
    let icd = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d"]
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "json")));
    if !loader || !icd {
        bail!(
            "Vulkan is missing ({}): install the loader and a driver, e.g. on Debian or Ubuntu \
             `sudo apt-get install libvulkan1 mesa-vulkan-drivers` (mesa-vulkan-drivers brings \
             lavapipe, a Vulkan device on the CPU, where there is no GPU driver); nothing was \
             installed",
            if loader {
                "no driver manifest in /usr/share/vulkan/icd.d or /etc/vulkan/icd.d"
            } else {
                "no libvulkan.so.1"
            }
        );
    }
    Ok(())
}

/// The Vulkan device the suite will run on, as `vulkaninfo --summary` names it (with the same
/// `VK_ICD_FILENAMES`), or why it cannot tell.
fn vulkan_device(icd: Option<&Path>) -> String {
    let mut cmd = Command::new("vulkaninfo");
    cmd.arg("--summary");
    if let Some(icd) = icd {
        cmd.env("VK_ICD_FILENAMES", icd);
    }
    match cmd.output() {
        Ok(out) if out.status.success() => {
            let text = String::from_utf8_lossy(&out.stdout);
            let field = |name: &str| {
                text.lines()
                    .find_map(|l| l.trim().strip_prefix(name))
                    .map(|v| v.trim_start_matches([' ', '=']).trim().to_string())
            };
            format!(
                "{} ({})",
                field("deviceName").unwrap_or_else(|| "unnamed device".into()),
                field("driverInfo").unwrap_or_else(|| "no driver info".into())
            )
        }
        Ok(out) => format!("unknown (vulkaninfo failed: {})", out.status),
        Err(_) => "unknown (no vulkaninfo: Debian's vulkan-tools has it)".into(),
    }
}

/// `cargo xtask test-wgpu [--exact] [TEST FILTER...]`: with `--exact`, on the lavapipe that
/// `cargo xtask lavapipe` built; `features` are added to the suite's.
pub fn test_wgpu(args: &[&str], features: Option<&str>) -> Result<()> {
    check_vulkan()?;
    let exact = args.contains(&"--exact");
    let filters: Vec<&str> = args.iter().copied().filter(|a| *a != "--exact").collect();
    let icd = exact.then(crate::lavapipe::manifest);
    if let Some(icd) = &icd
        && !icd.exists()
    {
        bail!(
            "--exact: {} does not exist: build the exact device first with `cargo xtask lavapipe`",
            icd.display()
        );
    }
    let features = features.map_or(FEATURES.to_string(), |f| format!("{FEATURES},{f}"));
    let start = std::time::Instant::now();
    eprintln!(
        "building pano --features {features} in {} (a first build takes ~40 min on 2 cores)",
        target_dir().display()
    );
    let build = [
        "test",
        "--release",
        "-p",
        "pano",
        "--features",
        &features,
        "--test",
        "gpu",
    ];
    cargo(&[&build[..], &["--no-run"]].concat(), false)?;
    let built = start.elapsed();
    let device = match &icd {
        Some(icd) => format!(
            "{}, the exact build of `cargo xtask lavapipe` (VK_ICD_FILENAMES={})",
            vulkan_device(Some(icd)),
            icd.display()
        ),
        None => format!("{}, the system's driver", vulkan_device(None)),
    };
    eprintln!("GPU suite device: {device}");
    // One test at a time: each test's figures stay together, and the device is not shared.
    let mut cmd = cargo_command(&build);
    cmd.arg("--")
        .args(&filters)
        .args(["--nocapture", "--test-threads", "1"])
        .env("PANO_GPU_BACKEND", "wgpu");
    if let Some(icd) = &icd {
        cmd.env("VK_ICD_FILENAMES", icd);
    }
    let status = cmd.status().context("running cargo test")?;
    eprintln!(
        "GPU suite on wgpu, {device}: {} (build {:.0} s, tests {:.0} s)",
        if status.success() { "passed" } else { "FAILED" },
        built.as_secs_f64(),
        (start.elapsed() - built).as_secs_f64()
    );
    if !status.success() {
        bail!("the GPU suite failed");
    }
    Ok(())
}

/// Strip `binaries` (path, name in the archive) into `staging`, then pack them into one
/// `.tar.xz` at `to`, with an LZMA dictionary larger than both: each binary links the same
/// static LLVM and GPU stack, and a dictionary that spans the first lets the second's copy be
/// encoded as back-references (two separately compressed binaries would not fit 64 MiB).
fn pack(binaries: &[(&Path, &str)], staging: &Path, to: &Path) -> Result<u64> {
    std::fs::create_dir_all(staging)?;
    for (from, name) in binaries {
        let status = Command::new("strip")
            .arg("--strip-all")
            .arg(from)
            .arg("-o")
            .arg(staging.join(name))
            .status()
            .context("running strip (binutils)")?;
        if !status.success() {
            bail!("strip {} failed", from.display());
        }
        let size = std::fs::metadata(staging.join(name))?.len();
        eprintln!("{name}: {:.1} MiB stripped", size as f64 / 1048576.0);
    }
    let names: Vec<&str> = binaries.iter().map(|(_, n)| *n).collect();
    let status = Command::new("tar")
        .arg("-cf")
        .arg(to)
        .arg("--use-compress-program=xz -T1 --lzma2=preset=9,dict=512MiB")
        .arg("-C")
        .arg(staging)
        .args(&names)
        .status()
        .context("running tar and xz")?;
    if !status.success() {
        bail!("packing {} failed", to.display());
    }
    Ok(std::fs::metadata(to)?.len())
}

/// `cargo xtask gpu-check`.
pub fn gpu_check() -> Result<()> {
    if !crate::cuda_llvm::installed() {
        bail!(
            "the cuda build needs LLVM 23.1 where cubecl-llvm's build script looks ({}): run \
             `cargo xtask cuda-llvm` first (it installs it from PyPI)",
            crate::cuda_llvm::bundle_dir().display()
        );
    }
    let common = ["--release", "-p", "pano", "--features", CHECK_FEATURES];
    let tests = cargo(
        &[&["test"][..], &common, &["--test", "gpu", "--no-run"]].concat(),
        true,
    )?;
    cargo(&[&["build"][..], &common].concat(), false)?;
    let pano = target_dir().join("release").join("pano");
    let Some(tests) = tests.first() else {
        bail!("cargo reported no test executable");
    };
    let folder = workspace().join(FOLDER);
    let _ = std::fs::remove_dir_all(&folder);
    std::fs::create_dir_all(&folder)?;
    // The suite's binary also holds the timings (its ignored test `timing`).
    let staging = target_dir().join("gpu-check-staging");
    let mut total = pack(
        &[(&pano, "pano"), (tests, "gpu-tests")],
        &staging,
        &folder.join("bin.tar.xz"),
    )?;
    eprintln!("bin.tar.xz: {:.1} MiB", total as f64 / 1048576.0);
    let ws = workspace();
    let mut files = vec![
        (ws.join("tests/benches/gpu_check.py"), "gpu_check.py"),
        (ws.join("tests/benches/compare.py"), "benches/compare.py"),
        (ws.join("tests/golden/pano_ref.py"), "golden/pano_ref.py"),
    ];
    match crate::cuda_llvm::libdevice() {
        Some(libdevice) => files.push((libdevice, "cuda/nvvm/libdevice/libdevice.10.bc")),
        None => eprintln!(
            "no libdevice.10.bc in the cuda-llvm venv: the GPU machine's CUDA toolkit must \
             have one (CUDA_PATH or /usr/local/cuda)"
        ),
    }
    for (from, to) in files {
        let to = folder.join(to);
        std::fs::create_dir_all(to.parent().expect("a file in the folder"))?;
        total +=
            std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
    }
    eprintln!(
        "{FOLDER}/: {:.1} MiB in all (limit {} MiB with the working tree); on the GPU machine \
         run `python3 {FOLDER}/gpu_check.py`",
        total as f64 / 1048576.0,
        TRAVEL_LIMIT / 1048576
    );
    if total > TRAVEL_LIMIT {
        bail!("{FOLDER}/ is larger than what may travel to the GPU machine");
    }
    Ok(())
}
