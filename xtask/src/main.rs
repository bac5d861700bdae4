//! `cargo xtask`: thin automation around cargo. It depends on nothing but `anyhow`, `serde_json`
//! and std, so it builds in seconds; the real work runs in the `pano` binary and the benches,
//! always in release mode.
//!
//! ```text
//! cargo xtask train [--features F] [ARGS...]   = cargo run --release -p pano [--features F] -- train ARGS
//! cargo xtask eval  [--features F] [ARGS...]   = cargo run --release -p pano [--features F] -- eval ARGS
//! cargo xtask bench geometry|model|data|prepare|train|backends|predict
//! cargo xtask bench compare [--quick] [--only TEXT] [--threads N]   pano vs PyTorch, one table
//! cargo xtask ci                               fmt --check, clippy -D warnings, the test suite
//! cargo xtask distill [--seeds N] ...          labelled only vs + pseudo-labels, synthetic rooms
//! cargo xtask lavapipe                         build an exact lavapipe (Mesa's CPU Vulkan driver)
//! cargo xtask test-wgpu [--exact]              the GPU suite on wgpu (its own target dir)
//! cargo xtask cuda-llvm                        install the LLVM that --features cuda links
//! cargo xtask gpu-check                        prepare gpu-check/ for an NVIDIA machine
//! ```

mod compare;
mod cuda_llvm;
mod distill;
mod gpu;
mod lavapipe;

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

const HELP: &str = "usage: cargo xtask <train|eval|bench NAME|ci|distill|lavapipe|test-wgpu|cuda-llvm|gpu-check> [--features F] [ARGS...]
  train   train a model (all ARGS go to `pano train`, see `cargo xtask train --help`)
  eval    evaluate a checkpoint (ARGS go to `pano eval`)
  bench   geometry | model | data | prepare | train | backends | predict (backends also builds ndarray)
          | compare: pano vs PyTorch on the same work (`cargo xtask bench compare --help`)
  ci      cargo fmt --check, cargo clippy -D warnings, and the README's test command
  distill synthetic rooms: a small labelled set alone vs with pseudo-labelled rooms, over seeds
  lavapipe   build Mesa's CPU Vulkan driver without its shader loop limit (an exact test device)
  test-wgpu  the GPU suite on wgpu (Vulkan; lavapipe on a machine without a GPU; --exact: the
             device `lavapipe` built)
  cuda-llvm  install LLVM 23.1 (NVPTX) from PyPI where `--features cuda` builds look for it
  gpu-check  prepare gpu-check/, the GPU check for a machine with an NVIDIA GPU
  --features F   extra Cargo features of the pano binary, e.g. wgpu or ndarray";

/// Run one step of a task's build, printed as `TASK: WHAT` first; an error names both.
pub(crate) fn step(task: &str, what: &str, cmd: &mut Command) -> Result<()> {
    eprintln!("{task}: {what}");
    let status = cmd
        .status()
        .with_context(|| format!("{task}: {what}: could not start"))?;
    if !status.success() {
        bail!("{task}: {what} failed ({status})");
    }
    Ok(())
}

fn cargo(args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(&cargo)
        .args(args)
        .status()
        .with_context(|| format!("running {cargo}"))?;
    if !status.success() {
        bail!("`cargo {}` failed ({status})", args.join(" "));
    }
    Ok(())
}

/// Where cargo puts the release `pano` binary: `$CARGO_TARGET_DIR` or the workspace's `target/`.
fn pano_binary() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"),
        PathBuf::from,
    );
    target
        .join("release")
        .join(format!("pano{}", std::env::consts::EXE_SUFFIX))
}

fn main() -> Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let features = match args.iter().position(|a| a == "--features") {
        Some(i) if i + 1 < args.len() => {
            let f = args.remove(i + 1);
            args.remove(i);
            Some(f)
        }
        Some(_) => bail!("--features needs a value\n{HELP}"),
        None => None,
    };
    let Some(task) = args.first().cloned() else {
        bail!("no task given\n{HELP}");
    };
    let rest: Vec<&str> = args[1..].iter().map(String::as_str).collect();
    let mut feature_args = Vec::new();
    if let Some(f) = &features {
        feature_args = vec!["--features", f.as_str()];
    }
    match task.as_str() {
        "train" | "eval" => {
            // Build first, with cargo's progress showing: a first build takes minutes.
            if !pano_binary().exists() {
                eprintln!(
                    "building the pano binary in release mode: the first build compiles Burn \
                     and takes about 10 minutes on 2 cores (later builds take seconds)"
                );
            }
            let mut build = vec!["build", "--release", "-p", "pano"];
            build.extend(&feature_args);
            cargo(&build)?;
            let mut cmd = vec!["run", "--release", "--quiet", "-p", "pano"];
            cmd.extend(&feature_args);
            cmd.extend(["--", task.as_str()]);
            cmd.extend(rest);
            cargo(&cmd)
        }
        "bench" => {
            let name = match rest.as_slice() {
                ["compare", options @ ..]
                    if options.iter().any(|o| *o == "--help" || *o == "-h") =>
                {
                    eprintln!("{}", compare::HELP);
                    return Ok(());
                }
                ["compare", options @ ..] => return compare::run(options, &feature_args),
                [
                    name @ ("geometry" | "model" | "data" | "prepare" | "train" | "backends"
                    | "predict"),
                ] => *name,
                _ => bail!(
                    "bench takes one of geometry, model, data, prepare, train, backends, predict, compare\n{HELP}"
                ),
            };
            // The predict bench runs the binary, so it lives in the binary's package.
            let package = if name == "predict" {
                "pano"
            } else {
                "pano-tests"
            };
            let mut cmd = vec!["bench", "-p", package, "--bench", name];
            if name == "backends" && features.is_none() {
                cmd.extend(["--features", "ndarray"]);
            }
            cmd.extend(&feature_args);
            cargo(&cmd)
        }
        "ci" => {
            cargo(&["fmt", "--all", "--", "--check"])?;
            cargo(&[
                "clippy",
                "--release",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ])?;
            cargo(&["test", "--release", "--workspace"])
        }
        "test-wgpu" | "gpu-check" if rest.iter().any(|a| *a == "--help" || *a == "-h") => {
            eprintln!(
                "{}",
                if task == "test-wgpu" {
                    gpu::HELP_TEST
                } else {
                    gpu::HELP_CHECK
                }
            );
            Ok(())
        }
        "distill" => {
            cargo(&["build", "--release", "-p", "pano"]).and_then(|()| distill::run(&rest))
        }
        "lavapipe" => lavapipe::build(),
        "cuda-llvm" => cuda_llvm::install(),
        "test-wgpu" => gpu::test_wgpu(&rest, features.as_deref()),
        "gpu-check" => gpu::gpu_check(),
        "-h" | "--help" | "help" => {
            eprintln!("{HELP}");
            Ok(())
        }
        other => bail!("unknown task `{other}`\n{HELP}"),
    }
}
