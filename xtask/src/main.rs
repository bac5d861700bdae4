//! `cargo xtask`: thin automation around cargo. It depends on nothing but `anyhow`, `serde_json`
//! and std, so it builds in seconds; the real work runs in the `pano` binary and the benches,
//! always in release mode.
//!
//! ```text
//! cargo xtask train [--features F] [ARGS...]   = cargo run --release -p pano [--features F] -- train ARGS
//! cargo xtask eval  [--features F] [ARGS...]   = cargo run --release -p pano [--features F] -- eval ARGS
//! cargo xtask bench geometry|model|data|train|backends
//! cargo xtask bench compare [--quick] [--only TEXT] [--threads N]   pano vs PyTorch, one table
//! cargo xtask ci                               fmt --check, clippy -D warnings, the test suite
//! ```

mod compare;

use std::process::Command;

use anyhow::{Context, Result, bail};

const HELP: &str = "usage: cargo xtask <train|eval|bench NAME|ci> [--features F] [ARGS...]
  train   train a model (all ARGS go to `pano train`, see `cargo xtask train --help`)
  eval    evaluate a checkpoint (ARGS go to `pano eval`)
  bench   geometry | model | data | train | backends (backends also builds the ndarray backend)
          | compare: pano vs PyTorch on the same work (`cargo xtask bench compare --help`)
  ci      cargo fmt --check, cargo clippy -D warnings, and the README's test command
  --features F   extra Cargo features of the pano binary, e.g. wgpu or ndarray";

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
                [name @ ("geometry" | "model" | "data" | "train" | "backends")] => *name,
                _ => bail!(
                    "bench takes one of geometry, model, data, train, backends, compare\n{HELP}"
                ),
            };
            let mut cmd = vec!["bench", "-p", "pano-tests", "--bench", name];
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
        "-h" | "--help" | "help" => {
            eprintln!("{HELP}");
            Ok(())
        }
        other => bail!("unknown task `{other}`\n{HELP}"),
    }
}
