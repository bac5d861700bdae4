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

/// The features of the GPU check's build: the suite's and cuda. cubecl-cuda loads the CUDA
/// driver and NVRTC at run time, but its cubecl-llvm dependency downloads an LLVM bundle from
/// GitHub (tracel-llvm) when it is built, into `~/.local/share/tracel`: the first such build
/// needs the network.
const CHECK_FEATURES: &str = "wgpu,ndarray,cuda";

/// The folder `gpu-check` writes, at the workspace root (ignored by git).
const FOLDER: &str = "gpu-check";

/// What may travel to a GPU machine with the working tree, bytes.
const TRAVEL_LIMIT: u64 = 64 * 1024 * 1024;

pub const HELP_TEST: &str = "usage: cargo xtask test-wgpu
  checks for Vulkan, builds pano with --features wgpu,ndarray in its own target directory
  ($PANO_GPU_TARGET_DIR, default ~/.cache/pano-target-gpu; the first build takes ~40 min on
  2 cores) and runs the GPU suite (crates/cli/tests/gpu.rs) on Device::wgpu";

pub const HELP_CHECK: &str = "usage: cargo xtask gpu-check
  builds (as test-wgpu does, plus --features cuda: the first build downloads cubecl-llvm's LLVM
  bundle from GitHub) the pano binary and the GPU suite (with its timings), strips and
  compresses them into gpu-check/ with benches/gpu_check.py and the PyTorch twin; on a machine
  with an NVIDIA GPU, `python3 gpu-check/gpu_check.py` runs the parity checks on cuda and wgpu
  and times pano and PyTorch side by side (README, \"GPU check\"). Without nvcc here, the
  cuda build binds CUDA 13.4's API: set CUDARC_CUDA_VERSION (e.g. 12080) to the GPU machine's
  toolkit version";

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

/// `cargo ARGS` in the GPU target directory; with `json`, the executables cargo reports.
fn cargo(args: &[&str], json: bool) -> Result<Vec<PathBuf>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.args(args)
        .env("CARGO_TARGET_DIR", target_dir())
        .current_dir(workspace());
    if !json {
        let status = cmd.status().with_context(|| format!("running {cargo}"))?;
        if !status.success() {
            bail!("`cargo {}` failed ({status})", args.join(" "));
        }
        return Ok(Vec::new());
    }
    cmd.arg("--message-format=json-render-diagnostics")
        .stderr(std::process::Stdio::inherit());
    let out = cmd.output().with_context(|| format!("running {cargo}"))?;
    if !out.status.success() {
        bail!("`cargo {}` failed ({})", args.join(" "), out.status);
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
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

/// `cargo xtask test-wgpu`.
pub fn test_wgpu() -> Result<()> {
    check_vulkan()?;
    let start = std::time::Instant::now();
    eprintln!(
        "building pano --features {FEATURES} in {} (a first build takes ~40 min on 2 cores)",
        target_dir().display()
    );
    let build = [
        "test",
        "--release",
        "-p",
        "pano",
        "--features",
        FEATURES,
        "--test",
        "gpu",
    ];
    cargo(&[&build[..], &["--no-run"]].concat(), false)?;
    let built = start.elapsed();
    // One test at a time: each test's figures stay together, and the device is not shared.
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(build)
        .args(["--", "--nocapture", "--test-threads", "1"])
        .env("CARGO_TARGET_DIR", target_dir())
        .env("PANO_GPU_BACKEND", "wgpu")
        .current_dir(workspace())
        .status()
        .context("running cargo test")?;
    eprintln!(
        "GPU suite on wgpu: {} (build {:.0} s, tests {:.0} s)",
        if status.success() { "passed" } else { "FAILED" },
        built.as_secs_f64(),
        (start.elapsed() - built).as_secs_f64()
    );
    if !status.success() {
        bail!("the GPU suite failed");
    }
    Ok(())
}

/// Copy `from` to `to` with its symbols stripped (`strip`), then xz-compress it to `to.xz`.
fn pack(from: &Path, to: &Path) -> Result<u64> {
    let status = Command::new("strip")
        .arg("--strip-all")
        .arg(from)
        .arg("-o")
        .arg(to)
        .status()
        .context("running strip (binutils)")?;
    if !status.success() {
        bail!("strip {} failed", from.display());
    }
    let status = Command::new("xz")
        .args(["-9", "-T0", "-f"])
        .arg(to)
        .status()
        .context("running xz")?;
    if !status.success() {
        bail!("xz {} failed", to.display());
    }
    let packed = to.with_extension("xz");
    Ok(std::fs::metadata(&packed)?.len())
}

/// `cargo xtask gpu-check`.
pub fn gpu_check() -> Result<()> {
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
    let bin = folder.join("bin");
    std::fs::create_dir_all(&bin)?;
    let mut total = 0;
    // The suite's binary also holds the timings (its ignored test `timing`): each binary carries
    // Burn's whole GPU stack, so a third would not fit the 64 MiB.
    for (from, name) in [(&pano, "pano"), (tests, "gpu-tests")] {
        let size = pack(from, &bin.join(name))?;
        eprintln!("{name}: {:.1} MiB compressed", size as f64 / 1048576.0);
        total += size;
    }
    let ws = workspace();
    for (from, to) in [
        ("tests/benches/gpu_check.py", "gpu_check.py"),
        ("tests/benches/compare.py", "benches/compare.py"),
        ("tests/golden/pano_ref.py", "golden/pano_ref.py"),
    ] {
        let to = folder.join(to);
        std::fs::create_dir_all(to.parent().expect("a file in the folder"))?;
        total += std::fs::copy(ws.join(from), &to)?;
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
