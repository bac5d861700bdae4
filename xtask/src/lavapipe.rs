//! `cargo xtask lavapipe`: an exact Vulkan device on the CPU for the GPU suite.
//!
//! Stock lavapipe (Mesa's llvmpipe-based Vulkan driver) ends every shader loop after 65 535
//! passes per invocation, silently: `LP_MAX_TGSI_LOOP_ITERATIONS` in Mesa's
//! `src/gallium/auxiliary/gallivm/lp_bld_limits.h`, one counter shared by all the loops of a
//! shader run (`lp_exec_endloop` in `lp_bld_ir_common.c`). Kernels that loop over more values
//! than that in one invocation (long reductions, direct convolutions with a large kernel) then
//! return wrong numbers with no error. This task builds the distribution's own Mesa source with
//! that limit raised beyond any kernel's needs, the software Vulkan driver only, into a cache
//! folder, and writes an ICD manifest for it; `cargo xtask test-wgpu --exact` runs the suite on
//! it through `VK_ICD_FILENAMES` (doc/gpu.md).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};

/// The header and the definition whose value is raised.
const LIMITS_HEADER: &str = "src/gallium/auxiliary/gallivm/lp_bld_limits.h";
const LIMIT_NAME: &str = "LP_MAX_TGSI_LOOP_ITERATIONS";
/// The raised limit: `i32::MAX` passes (the counter is a 32-bit signed integer).
const RAISED_LIMIT: &str = "0x7fffffff";
/// The library ninja builds, relative to the build folder.
const LIBRARY: &str = "src/gallium/targets/lavapipe/libvulkan_lvp.so";

/// The cache folder: `$PANO_LAVAPIPE_DIR`, default `~/.cache/pano-lavapipe`.
fn folder() -> PathBuf {
    std::env::var_os("PANO_LAVAPIPE_DIR").map_or_else(
        || {
            let home = std::env::var_os("HOME").unwrap_or_else(|| ".".into());
            Path::new(&home).join(".cache/pano-lavapipe")
        },
        PathBuf::from,
    )
}

/// The ICD manifest of the exact device (what `VK_ICD_FILENAMES` names).
pub fn manifest() -> PathBuf {
    folder().join("lvp_exact_icd.json")
}

fn run(what: &str, cmd: &mut Command) -> Result<()> {
    crate::step("lavapipe", what, cmd)
}

/// The programs the build needs; the error names the missing ones and the Debian command that
/// brings them (nothing is installed by this task).
fn check_tools() -> Result<()> {
    let missing: Vec<&str> = [
        "apt-get",
        "tar",
        "meson",
        "ninja",
        "llvm-config",
        "bison",
        "flex",
    ]
    .into_iter()
    .filter(|tool| {
        Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .map_or(true, |o| !o.status.success())
    })
    .collect();
    if !missing.is_empty() {
        bail!(
            "lavapipe: missing {}: on Debian, enable source packages (add `deb-src` to the \
             `Types:` line of /etc/apt/sources.list.d/debian.sources, then `apt-get update`) and \
             run `sudo apt-get build-dep mesa`; nothing was installed",
            missing.join(", ")
        );
    }
    Ok(())
}

/// The unpacked upstream source of the distribution's Mesa, downloaded with `apt-get source`.
fn source(dir: &Path) -> Result<PathBuf> {
    let downloads = dir.join("download");
    std::fs::create_dir_all(&downloads)?;
    let tarball = |d: &Path| -> Result<Option<PathBuf>> {
        Ok(std::fs::read_dir(d)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("mesa_") && n.ends_with(".orig.tar.gz"))
            }))
    };
    let tar = match tarball(&downloads)? {
        Some(t) => t,
        None => {
            run(
                "downloading Debian's Mesa source package (apt-get source --download-only mesa, ~27 MB)",
                Command::new("apt-get")
                    .args(["source", "--download-only", "mesa"])
                    .current_dir(&downloads),
            )
            .context(
                "apt-get source needs source packages enabled: add `deb-src` to the `Types:` \
                 line of /etc/apt/sources.list.d/debian.sources and run `apt-get update`",
            )?;
            tarball(&downloads)?.context("apt-get source wrote no mesa_*.orig.tar.gz")?
        }
    };
    let name = tar.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let version = name
        .trim_start_matches("mesa_")
        .trim_end_matches(".orig.tar.gz");
    let tree = dir.join(format!("mesa-{version}"));
    if !tree.join("meson.build").exists() {
        run(
            &format!("unpacking {name}"),
            Command::new("tar").arg("xf").arg(&tar).current_dir(dir),
        )?;
    }
    Ok(tree)
}

/// Raise the loop limit in the source tree (a no-op when already raised).
fn patch(tree: &Path) -> Result<()> {
    let path = tree.join(LIMITS_HEADER);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut found = false;
    let patched: Vec<String> = text
        .lines()
        .map(|line| {
            let mut words = line.split_whitespace();
            if words.next() == Some("#define") && words.next() == Some(LIMIT_NAME) {
                found = true;
                format!("#define {LIMIT_NAME} {RAISED_LIMIT}")
            } else {
                line.to_string()
            }
        })
        .collect();
    if !found {
        bail!(
            "{} has no `#define {LIMIT_NAME}`: this Mesa is laid out differently, and the \
             limit cannot be raised",
            path.display()
        );
    }
    eprintln!("lavapipe: {LIMIT_NAME} set to {RAISED_LIMIT} in {LIMITS_HEADER}");
    std::fs::write(&path, patched.join("\n") + "\n")?;
    Ok(())
}

/// `cargo xtask lavapipe`: build the exact device (once) and print its manifest.
pub fn build() -> Result<()> {
    let dir = folder();
    let library = dir.join("build").join(LIBRARY);
    if library.exists() && manifest().exists() {
        eprintln!(
            "lavapipe: the exact device is built: VK_ICD_FILENAMES={}",
            manifest().display()
        );
        return Ok(());
    }
    check_tools()?;
    let start = Instant::now();
    eprintln!(
        "lavapipe: building Mesa's software Vulkan driver with the loop limit raised, in {} \
         (about 10 min on 2 cores)",
        dir.display()
    );
    let tree = source(&dir)?;
    patch(&tree)?;
    let build = dir.join("build");
    // Meson runs Mesa's generators with the system Python (they need its mako).
    let path = format!("/usr/bin:{}", std::env::var("PATH").unwrap_or_default());
    if !build.join("build.ninja").exists() {
        let options = [
            "-Dbuildtype=release",
            "-Dvulkan-drivers=swrast",
            "-Dgallium-drivers=swrast",
            "-Dplatforms=",
            "-Dglx=disabled",
            "-Degl=disabled",
            "-Dgbm=disabled",
            "-Dgles1=disabled",
            "-Dgles2=disabled",
            "-Dopengl=false",
            "-Dllvm=enabled",
            "-Dshared-llvm=enabled",
            "-Dvalgrind=disabled",
            "-Dlibunwind=disabled",
            "-Dzstd=disabled",
        ];
        run(
            "meson setup (the software Vulkan driver only)",
            Command::new("meson")
                .arg("setup")
                .arg(&build)
                .args(options)
                .current_dir(&tree)
                .env("PATH", &path),
        )?;
    }
    run(
        &format!("ninja {LIBRARY}"),
        Command::new("ninja")
            .arg("-C")
            .arg(&build)
            .arg(LIBRARY)
            .env("PATH", &path),
    )?;
    let icd = serde_json::json!({
        "file_format_version": "1.0.0",
        "ICD": { "library_path": library, "api_version": "1.3.230" }
    });
    std::fs::write(manifest(), serde_json::to_string_pretty(&icd)? + "\n")?;
    eprintln!(
        "lavapipe: built in {:.1} min: VK_ICD_FILENAMES={}",
        start.elapsed().as_secs_f64() / 60.0,
        manifest().display()
    );
    Ok(())
}
