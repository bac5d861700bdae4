//! `cargo xtask bench compare`: pano and a PyTorch twin of the same computation, side by side.
//!
//! Each row runs in a child process of its own on each side, so that its peak memory is its
//! own: pano's side is the bench `tests/benches/compare.rs`, PyTorch's `tests/benches/compare.py`
//! (the project's own PyTorch networks, `tests/golden/pano_ref.py`). Both take a row name and
//! print one JSON line; the two sides alternate row by row (and which goes first alternates too),
//! so drift on the machine hits both. The per-op rows are the convolutions of UniFuse R18 at
//! 1×3×512×1024 (or `--ops BxH`) as they occur in the network, listed by `compare.py ops` from
//! hooks on its modules.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// The whole-network rows: (row, label): the speed issue's five, and the default run's step
/// (`cargo xtask train`: 64×128, batch 4). The `x256` ones are the `--quick` set.
const NET_ROWS: [(&str, &str); 6] = [
    (
        "forward:unifuse:1x512",
        "forward UniFuse R18 CEE+SE, 1×3×512×1024",
    ),
    (
        "forward:unifuse:1x256",
        "forward UniFuse R18 CEE+SE, 1×3×256×512",
    ),
    ("forward:equi:1x512", "forward Equi R18, 1×3×512×1024"),
    (
        "train:unifuse:2x256",
        "training step UniFuse R18 CEE+SE, 2×3×256×512",
    ),
    (
        "train:unifuse:1x512",
        "training step UniFuse R18 CEE+SE, 1×3×512×1024",
    ),
    (
        "train:unifuse:4x64",
        "training step UniFuse R18 CEE+SE, 4×3×64×128 (the default run's)",
    ),
];

/// Where the bench venv goes unless `PANO_BENCH_PYTHON` names an interpreter.
const VENV: &str = ".cache/pano-bench-venv";

/// PyTorch's CPU-only wheels (the default PyPI wheels bundle CUDA, several GiB).
const TORCH_INDEX: &str = "https://download.pytorch.org/whl/cpu";

pub const HELP: &str = "usage: cargo xtask bench compare [--quick] [--only TEXT] [--threads N]
  times pano and its PyTorch twin (tests/benches/compare.{rs,py}) on the same rows and prints
  a markdown table: the six network rows, then every convolution of UniFuse R18 at 1×3×512×1024
  (forward, input gradient, weight gradient), BatchNorm and ELU; ~15 min on 2 cores
  --quick      only the two 256×512 network rows
  --only TEXT  only the rows whose name contains TEXT (e.g. `conv:6,` or `train`)
  --ops BxH    the per-op rows at batch B and height H instead of 1x512 (e.g. 2x256: the shapes
               of the 2x256 training row)
  --threads N  threads on both sides (default 2: RAYON_NUM_THREADS, torch.set_num_threads)
  PyTorch runs in ~/.cache/pano-bench-venv, created on first use (python3 -m venv, pip install
  CPU torch, torchvision, numpy, safetensors), or in the interpreter PANO_BENCH_PYTHON names";

struct Options {
    quick: bool,
    only: Option<String>,
    threads: usize,
    /// The network input of the per-op rows, `BxH`.
    ops: String,
}

fn parse(args: &[&str]) -> Result<Options> {
    let mut options = Options {
        quick: false,
        only: None,
        threads: 2,
        ops: "1x512".into(),
    };
    let mut args = args.iter();
    while let Some(&arg) = args.next() {
        match arg {
            "--quick" => options.quick = true,
            "--only" => {
                options.only = Some(args.next().context("--only needs a value")?.to_string())
            }
            "--ops" => {
                let size = args.next().context("--ops needs a value such as 2x256")?;
                let valid = size
                    .split_once('x')
                    .is_some_and(|(b, h)| b.parse::<usize>().is_ok() && h.parse::<usize>().is_ok());
                if !valid {
                    bail!("--ops takes BxH, e.g. 2x256, not `{size}`");
                }
                options.ops = size.to_string();
            }
            "--threads" => {
                let n = args.next().context("--threads needs a value")?;
                options.threads =
                    n.parse().ok().filter(|&n| n > 0).with_context(|| {
                        format!("--threads takes a positive integer, not `{n}`")
                    })?;
            }
            other => bail!("unknown option `{other}`\n{HELP}"),
        }
    }
    Ok(options)
}

/// One row: its name, what the table calls it, and where it occurs (op rows).
struct Row {
    name: String,
    label: String,
    place: Option<(String, u64)>,
}

/// Both sides' results of one row; `Err` holds why a side has none.
struct Timed {
    row: Row,
    pano: Result<Value, String>,
    torch: Result<Value, String>,
}

/// Run the comparison with the options `args`, building the bench with `cargo_features`.
#[allow(clippy::print_stdout)] // the table is the command's output (progress goes to stderr)
pub fn run(args: &[&str], cargo_features: &[&str]) -> Result<()> {
    let options = parse(args)?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .context("the workspace root")?;
    let script = root.join("tests/benches/compare.py");
    let python = python()?;
    let exe = build_bench(cargo_features)?;
    let threads = options.threads.to_string();
    let child = |program: &Path| {
        let mut cmd = Command::new(program);
        cmd.env("RAYON_NUM_THREADS", &threads)
            .env("OMP_NUM_THREADS", &threads)
            .env("PYTHONDONTWRITEBYTECODE", "1");
        cmd
    };
    let python_row = |row: &str| {
        let mut cmd = child(&python);
        cmd.arg(&script).arg(row);
        cmd
    };

    let rows = select_rows(&options, || {
        output_json(python_row(&format!("ops:{}", options.ops)))
    })?;
    let load_start = load_average();
    let total = rows.len();
    let mut results = Vec::with_capacity(total);
    for (i, row) in rows.into_iter().enumerate() {
        let mut pano_cmd = child(&exe);
        pano_cmd.arg(&row.name);
        let (pano, torch) = if i % 2 == 0 {
            let p = output_json(pano_cmd);
            (p, output_json(python_row(&row.name)))
        } else {
            let t = output_json(python_row(&row.name));
            (output_json(pano_cmd), t)
        };
        eprintln!(
            "[{}/{total}] {}: pano {}, PyTorch {}",
            i + 1,
            row.name,
            brief(&pano),
            brief(&torch)
        );
        results.push(Timed { row, pano, torch });
    }
    let load = [load_start, load_average()];
    println!("{}", report(&results, options.threads, load));
    Ok(())
}

/// The rows that `options` ask for; `list_ops` runs `compare.py ops`.
fn select_rows(
    options: &Options,
    list_ops: impl FnOnce() -> Result<Value, String>,
) -> Result<Vec<Row>> {
    let mut rows: Vec<Row> = NET_ROWS
        .iter()
        .filter(|(name, _)| !options.quick || name.ends_with("x256"))
        .map(|&(name, label)| Row {
            name: name.into(),
            label: label.into(),
            place: None,
        })
        .collect();
    if !options.quick {
        eprintln!(
            "listing the ops of UniFuse R18 at {} (compare.py ops:{0})",
            options.ops
        );
        rows.extend(op_rows(&list_ops().map_err(anyhow::Error::msg)?)?);
    }
    if let Some(only) = &options.only {
        rows.retain(|r| r.name.contains(only.as_str()));
    }
    if rows.is_empty() {
        bail!("no row matches");
    }
    Ok(rows)
}

/// The bench venv's interpreter, made on first use, or the one `PANO_BENCH_PYTHON` names.
fn python() -> Result<PathBuf> {
    if let Some(python) = std::env::var_os("PANO_BENCH_PYTHON") {
        let python = PathBuf::from(python);
        eprintln!("PyTorch side: {} (PANO_BENCH_PYTHON)", python.display());
        check_imports(&python)?;
        return Ok(python);
    }
    let home = std::env::var_os("HOME").context("HOME is not set (or set PANO_BENCH_PYTHON)")?;
    let venv = Path::new(&home).join(VENV);
    let python = venv.join("bin/python");
    if python.exists() && check_imports(&python).is_ok() {
        eprintln!("PyTorch side: reusing the venv {}", venv.display());
        return Ok(python);
    }
    eprintln!(
        "PyTorch side: creating the venv {} with CPU PyTorch (once; a few hundred MB of downloads)",
        venv.display()
    );
    let py = python.to_str().context("a UTF-8 venv path")?;
    let venv_arg = venv.to_str().context("a UTF-8 venv path")?;
    step(&["python3", "-m", "venv", venv_arg])?;
    let torch = [py, "-m", "pip", "install", "torch", "torchvision"];
    if let Err(e) = step(&[&torch[..], &["--index-url", TORCH_INDEX]].concat()) {
        eprintln!(
            "{e}; installing PyTorch from the default index instead (a CUDA build, several GB; \
             it runs on the CPU, but its GPU libraries count in its peak RSS)"
        );
        step(&torch)?;
    }
    step(&[py, "-m", "pip", "install", "numpy", "safetensors"])?;
    check_imports(&python)?;
    Ok(python)
}

/// Print and run one step of making the venv.
fn step(command: &[&str]) -> Result<()> {
    eprintln!("+ {}", command.join(" "));
    let status = Command::new(command[0])
        .args(&command[1..])
        .status()
        .with_context(|| format!("running {}", command[0]))?;
    if !status.success() {
        bail!("`{}` failed ({status})", command.join(" "));
    }
    Ok(())
}

/// Fail unless `python` imports what compare.py and pano_ref.py need.
fn check_imports(python: &Path) -> Result<()> {
    let status = Command::new(python)
        .args(["-c", "import torch, torchvision, numpy, safetensors"])
        .status()
        .with_context(|| format!("running {}", python.display()))?;
    if !status.success() {
        bail!(
            "{} cannot import torch, torchvision, numpy and safetensors",
            python.display()
        );
    }
    Ok(())
}

/// Build the bench `compare` in release mode and return its executable.
fn build_bench(cargo_features: &[&str]) -> Result<PathBuf> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.args([
        "bench",
        "-p",
        "pano-tests",
        "--bench",
        "compare",
        "--no-run",
    ])
    .args(["--message-format", "json-render-diagnostics"])
    .args(cargo_features)
    .stderr(Stdio::inherit());
    let out = cmd.output().with_context(|| format!("running {cargo}"))?;
    if !out.status.success() {
        bail!("building the bench `compare` failed ({})", out.status);
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| serde_json::from_str::<Value>(line).ok())
        .filter(|m| m["reason"] == "compiler-artifact" && m["target"]["name"] == "compare")
        .find_map(|m| m["executable"].as_str().map(PathBuf::from))
        .context("cargo named no executable for the bench `compare`")
}

/// Run `cmd` (stderr passed through) and parse the last line of its stdout as JSON.
fn output_json(mut cmd: Command) -> Result<Value, String> {
    let out = cmd
        .stderr(Stdio::inherit())
        .output()
        .map_err(|e| format!("cannot run {:?}: {e}", cmd.get_program()))?;
    if !out.status.success() {
        return Err(format!("failed ({})", out.status));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).map_err(|e| format!("printed no JSON line ({e}): `{last}`"))
}

/// The rows of `compare.py ops`: `[{"row", "where", "uses"}, ...]`.
fn op_rows(ops: &Value) -> Result<Vec<Row>> {
    let ops = ops.as_array().context("compare.py ops prints a list")?;
    ops.iter()
        .map(|op| {
            let name = op["row"].as_str().context("an op row name")?.to_string();
            let place = op["where"]
                .as_str()
                .context("where the op occurs")?
                .to_string();
            let uses = op["uses"].as_u64().context("how often the op occurs")?;
            Ok(Row {
                label: op_label(&name)?,
                name,
                place: Some((place, uses)),
            })
        })
        .collect()
}

/// `conv:1,3,512,1024:64,7,2,3,0` → `7×7 /2, 3→64`; `bn:…` → `BatchNorm (training)`.
fn op_label(name: &str) -> Result<String> {
    let parts: Vec<&str> = name.split(':').collect();
    Ok(match parts.as_slice() {
        ["conv", _, conv] => {
            let v: Vec<&str> = conv.split(',').collect();
            let [out, k, stride, _, bias] = v.as_slice() else {
                bail!("bad conv row `{name}`");
            };
            let [_, c, ..] = parts[1].split(',').collect::<Vec<_>>()[..] else {
                bail!("bad conv row `{name}`");
            };
            let stride = if *stride == "1" {
                String::new()
            } else {
                format!(" /{stride}")
            };
            let bias = if *bias == "1" { " +bias" } else { "" };
            format!("{k}×{k}{stride}, {c}→{out}{bias}")
        }
        ["bn", _] => "BatchNorm (training), forward+backward".into(),
        ["elu", _] => "ELU, forward+backward".into(),
        _ => bail!("unknown op row `{name}`"),
    })
}

/// The input shape of an op row, `1×3×512×1024`.
fn op_shape(name: &str) -> String {
    name.split(':').nth(1).unwrap_or_default().replace(',', "×")
}

fn secs(result: &Result<Value, String>, key: &str) -> Option<f64> {
    result.as_ref().ok()?["secs"][key].as_f64()
}

/// A short progress summary of one side's result.
fn brief(result: &Result<Value, String>) -> String {
    match result {
        Ok(v) => {
            let parts: Vec<String> = ["run", "fwd", "dx", "dw"]
                .iter()
                .filter_map(|k| Some(format!("{k} {}", fmt_secs(Some(v["secs"][k].as_f64()?)))))
                .collect();
            parts.join(", ")
        }
        Err(e) => e.clone(),
    }
}

fn fmt_secs(s: Option<f64>) -> String {
    match s {
        None => "—".into(),
        Some(s) if s >= 1.0 => format!("{s:.2} s"),
        Some(s) if s >= 0.1 => format!("{:.0} ms", s * 1e3),
        Some(s) if s >= 0.01 => format!("{:.1} ms", s * 1e3),
        Some(s) => format!("{:.2} ms", s * 1e3),
    }
}

fn fmt_ratio(pano: Option<f64>, torch: Option<f64>) -> String {
    match (pano, torch) {
        (Some(p), Some(t)) if t > 0.0 => format!("{:.2}×", p / t),
        _ => "—".into(),
    }
}

fn fmt_rss(result: &Result<Value, String>) -> String {
    match result
        .as_ref()
        .ok()
        .and_then(|v| v["peak_rss_mib"].as_f64())
    {
        Some(m) if m >= 1024.0 => format!("{:.2} GiB", m / 1024.0),
        Some(m) => format!("{m:.0} MiB"),
        None => "—".into(),
    }
}

/// The cells pano, PyTorch, pano / PyTorch of one timing.
fn cells(pano: Option<f64>, torch: Option<f64>) -> String {
    format!(
        "{} | {} | {}",
        fmt_secs(pano),
        fmt_secs(torch),
        fmt_ratio(pano, torch)
    )
}

/// [`cells`] of the timing `key` of one row.
fn timing_cells(t: &Timed, key: &str) -> String {
    cells(secs(&t.pano, key), secs(&t.torch, key))
}

/// The markdown report: a header naming the machine, then the network table, the conv table
/// and the BatchNorm/ELU table (each only if it has rows).
fn report(results: &[Timed], threads: usize, load: [String; 2]) -> String {
    let torch = results
        .iter()
        .find_map(|t| t.torch.as_ref().ok()?["torch"].as_str())
        .unwrap_or("?");
    let mut out = format!(
        "pano vs PyTorch, `cargo xtask bench compare`: {}, {}, {threads} threads on both sides, \
         PyTorch {torch} on the CPU; median of 3 runs after a warm-up, each row in processes of \
         its own; peak RSS = the process's VmHWM; load average {} at the start, {} at the end.\n",
        today(),
        cpu_model(),
        load[0],
        load[1]
    );
    if torch.contains("+cu") {
        out += "\nThis PyTorch is a CUDA build: its GPU libraries count in its peak RSS.\n";
    }
    out += &problems(results, threads);
    let (net, ops): (Vec<&Timed>, Vec<&Timed>) =
        results.iter().partition(|t| t.row.place.is_none());
    let (convs, others): (Vec<&Timed>, Vec<&Timed>) = ops
        .into_iter()
        .partition(|t| t.row.name.starts_with("conv:"));
    if !net.is_empty() {
        out += &net_table(&net);
    }
    if !convs.is_empty() {
        out += &conv_table(&convs);
    }
    if !others.is_empty() {
        out += &op_table(&others);
    }
    out
}

/// A line for every side that failed or ran with another thread count than asked for.
fn problems(results: &[Timed], threads: usize) -> String {
    let mut out = String::new();
    for t in results {
        for (side, result) in [("pano", &t.pano), ("PyTorch", &t.torch)] {
            match result.as_ref().map(|v| v["threads"].as_u64()) {
                Ok(Some(n)) if n as usize == threads => {}
                Ok(n) => out += &format!("\n**{}: {side} ran with {n:?} threads.**\n", t.row.name),
                Err(e) => out += &format!("\n**{}: {side} {e}.**\n", t.row.name),
            }
        }
    }
    out
}

fn net_table(rows: &[&Timed]) -> String {
    let mut out =
        "\n| work | pano | PyTorch | pano / PyTorch | peak RSS pano | peak RSS PyTorch |\n\
                   |---|---|---|---|---|---|\n"
            .to_string();
    for t in rows {
        out += &format!(
            "| {} | {} | {} | {} |\n",
            t.row.label,
            timing_cells(t, "run"),
            fmt_rss(&t.pano),
            fmt_rss(&t.torch)
        );
    }
    out
}

/// Forward, input gradient and weight gradient of every conv, and their sums weighted by uses.
fn conv_table(rows: &[&Timed]) -> String {
    let mut out = "\nConvolutions of UniFuse R18 as they occur in its forward (input: the \
                   op's; the cube branch has 6 faces per sample; uses = how often the shape \
                   occurs in one forward):\n\n\
                   | conv | input | first use (uses) | forward pano | PyTorch | ratio \
                   | input grad pano | PyTorch | ratio | weight grad pano | PyTorch | ratio |\n\
                   |---|---|---|---|---|---|---|---|---|---|---|---|\n"
        .to_string();
    for t in rows {
        out += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            t.row.label,
            op_shape(&t.row.name),
            place(&t.row),
            timing_cells(t, "fwd"),
            timing_cells(t, "dx"),
            timing_cells(t, "dw")
        );
    }
    let total = |side: fn(&Timed) -> &Result<Value, String>, key: &str| {
        rows.iter()
            .map(|t| Some(secs(side(t), key)? * t.row.place.as_ref()?.1 as f64))
            .sum::<Option<f64>>()
    };
    let cells: Vec<String> = ["fwd", "dx", "dw"]
        .iter()
        .map(|key| cells(total(|t| &t.pano, key), total(|t| &t.torch, key)))
        .collect();
    out + &format!("| all, × uses | | | {} |\n", cells.join(" | "))
}

/// BatchNorm and ELU.
fn op_table(rows: &[&Timed]) -> String {
    let mut out = "\n| op | input | where | pano | PyTorch | pano / PyTorch |\n\
                   |---|---|---|---|---|---|\n"
        .to_string();
    for t in rows {
        out += &format!(
            "| {} | {} | {} | {} |\n",
            t.row.label,
            op_shape(&t.row.name),
            place(&t.row),
            timing_cells(t, "run")
        );
    }
    out
}

fn place(row: &Row) -> String {
    row.place
        .as_ref()
        .map_or(String::new(), |(name, uses)| format!("`{name}` ({uses})"))
}

/// The CPU's model name from /proc/cpuinfo.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            let line = info.lines().find(|l| l.starts_with("model name"))?;
            Some(line.split_once(':')?.1.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The 1-minute load average (/proc/loadavg): above 0.5 or so, the figures are not to be
/// published.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| Some(l.split_whitespace().next()?.to_string()))
        .unwrap_or_else(|| "?".into())
}

/// Today's date (UTC), from `date`.
fn today() -> String {
    Command::new("date")
        .args(["-u", "+%Y-%m-%d"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| "unknown date".into())
}
