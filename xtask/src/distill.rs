//! `cargo xtask distill`: does learning from pseudo-labels help? On the synthetic rooms, for
//! each seed, (a) trains on a small labelled set alone and (b) on the same set plus rooms that
//! only have stand-in pseudo-labels (`pano data synthesize-pseudo`: per face, disparity with a
//! random scale and shift, noise, holes), with the same config, seed and number of steps;
//! then evaluates both best models on the synthetic test split and prints AbsRel and δ1 as
//! mean ± standard deviation over the seeds. The defaults are those of the README's row; how
//! they were chosen (a pilot on another seed): doc/distill.md.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::{pano_binary, step};

const HELP: &str =
    "usage: cargo xtask distill [--seeds N] [--first-seed S] [--labelled N] [--repeat N]
                           [--pseudo N] [--ratio R] [--weight W] [--epochs N] [--out DIR]
  --seeds N       seeds S..S+N−1 (default 3)
  --first-seed S  the first seed (default 1)
  --labelled N    labelled training rooms (default 8)
  --repeat N      times the labelled rooms are read per epoch (data.train_repeat, default 5;
                  batch 4, so 10 steps per epoch with 8 rooms)
  --pseudo N      pseudo-labelled rooms (default 128), rooms 1000.. of each seed: in no split
  --ratio R       pseudo-labelled panoramas per labelled one in a batch (default 1)
  --weight W      weight of the pseudo-label loss (default 1)
  --epochs N      epochs of both runs (default 10)
  --out DIR       where the runs go (default runs/distill; replaced)";

/// Settings of the comparison.
struct Options {
    seeds: u64,
    first_seed: u64,
    labelled: usize,
    repeat: usize,
    pseudo: usize,
    ratio: f64,
    weight: f64,
    epochs: usize,
    out: PathBuf,
}

fn parse(args: &[&str]) -> Result<Options> {
    let mut o = Options {
        seeds: 3,
        first_seed: 1,
        labelled: 8,
        repeat: 5,
        pseudo: 128,
        ratio: 1.0,
        weight: 1.0,
        epochs: 10,
        out: PathBuf::from("runs/distill"),
    };
    let mut k = 0;
    while k < args.len() {
        let flag = args[k];
        if flag == "-h" || flag == "--help" {
            bail!("{HELP}");
        }
        let v = *args
            .get(k + 1)
            .with_context(|| format!("{flag} needs a value\n{HELP}"))?;
        let number = || -> Result<usize> {
            match v.parse::<usize>() {
                Ok(n) if n > 0 => Ok(n),
                _ => bail!("{flag} takes a positive whole number, got `{v}`"),
            }
        };
        let real = || -> Result<f64> {
            match v.parse::<f64>() {
                Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
                _ => bail!("{flag} takes a positive number, got `{v}`"),
            }
        };
        match flag {
            "--seeds" => o.seeds = number()? as u64,
            "--first-seed" => o.first_seed = number()? as u64,
            "--labelled" => o.labelled = number()?,
            "--repeat" => o.repeat = number()?,
            "--ratio" => o.ratio = real()?,
            "--weight" => o.weight = real()?,
            "--pseudo" => o.pseudo = number()?,
            "--epochs" => o.epochs = number()?,
            "--out" => o.out = PathBuf::from(v),
            other => bail!("unknown option `{other}`\n{HELP}"),
        }
        k += 2;
    }
    Ok(o)
}

/// The synthetic recipe with `labelled` training rooms read `repeat` times an epoch, 16
/// validation and 64 test rooms, `epochs` and `seed`.
fn config(o: &Options, seed: u64) -> Result<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/synthetic.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut c: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    c["data"]["synthetic"] = serde_json::json!([o.labelled, 16, 64]);
    c["data"]["train_repeat"] = o.repeat.into();
    c["epochs"] = o.epochs.into();
    c["seed"] = seed.into();
    c["save_every"] = o.epochs.into();
    c["pictures"] = 0.into();
    Ok(serde_json::to_string_pretty(&c)?)
}

/// AbsRel and δ1 of `run`'s best model on the synthetic test split.
fn evaluate(run: &Path) -> Result<(f64, f64)> {
    let out = run.join("eval-test");
    step(
        "distill",
        &format!("evaluating {}", run.display()),
        Command::new(pano_binary())
            .args(["eval", "--checkpoint"])
            .arg(run)
            .arg("-o")
            .arg(&out),
    )?;
    let path = out.join("metrics.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let metric = |name: &str| {
        v["metrics"][name]
            .as_f64()
            .with_context(|| format!("{}: no metrics.{name}", path.display()))
    };
    Ok((metric("abs_rel")?, metric("a1")?))
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

/// Run the comparison (see the module) and print its table.
pub fn run(args: &[&str]) -> Result<()> {
    let o = parse(args)?;
    if o.out.exists() {
        std::fs::remove_dir_all(&o.out).with_context(|| format!("removing {}", o.out.display()))?;
    }
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let start = std::time::Instant::now();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for seed in o.first_seed..o.first_seed + o.seeds {
        let dir = o.out.join(format!("seed-{seed}"));
        let pseudo = dir.join("pseudo");
        let cfg = dir.join("config.json");
        std::fs::create_dir_all(&dir)?;
        std::fs::write(&cfg, config(&o, seed)?)?;
        step(
            "distill",
            &format!("seed {seed}: {} pseudo-labelled rooms", o.pseudo),
            Command::new(pano_binary())
                .args([
                    "data",
                    "synthesize-pseudo",
                    "--first",
                    "1000",
                    "--height",
                    "64",
                ])
                .args([
                    "--count",
                    &o.pseudo.to_string(),
                    "--seed",
                    &seed.to_string(),
                ])
                .arg("-o")
                .arg(&pseudo),
        )?;
        for (name, with_pseudo) in [("labelled", false), ("pseudo", true)] {
            let run = dir.join(name);
            let mut cmd = Command::new(pano_binary());
            cmd.args(["train", "--config"])
                .arg(&cfg)
                .arg("--run-dir")
                .arg(&run);
            if with_pseudo {
                cmd.arg("--pseudo-labels").arg(&pseudo).args([
                    "--pseudo-ratio",
                    &o.ratio.to_string(),
                    "--pseudo-weight",
                    &o.weight.to_string(),
                ]);
            }
            step(
                "distill",
                &format!("seed {seed}: training ({name})"),
                &mut cmd,
            )?;
            let m = evaluate(&run)?;
            if with_pseudo { &mut b } else { &mut a }.push(m);
        }
    }
    print_table(&o, &a, &b, start.elapsed().as_secs_f64());
    Ok(())
}

fn print_table(o: &Options, a: &[(f64, f64)], b: &[(f64, f64)], secs: f64) {
    let row = |name: &str, r: &[(f64, f64)]| {
        let (abs_rel, sd_abs) = mean_std(&r.iter().map(|m| m.0).collect::<Vec<_>>());
        let (a1, sd_a1) = mean_std(&r.iter().map(|m| m.1).collect::<Vec<_>>());
        let each: Vec<String> = r.iter().map(|m| format!("{:.4}/{:.3}", m.0, m.1)).collect();
        format!(
            "| {name} | {abs_rel:.4} ± {sd_abs:.4} | {a1:.3} ± {sd_a1:.3} | {} |",
            each.join(", ")
        )
    };
    let mut out = std::io::stdout().lock();
    let text = format!(
        "synthetic test split (64 rooms per seed), {} labelled rooms × {} per epoch, {} epochs, \
         pseudo ratio {} weight {}, seeds {}..={}, mean ± std over seeds; {:.0} s\n\
         | training | AbsRel | δ1 | per seed (AbsRel/δ1) |\n|---|---|---|---|\n{}\n{}\n",
        o.labelled,
        o.repeat,
        o.epochs,
        o.ratio,
        o.weight,
        o.first_seed,
        o.first_seed + o.seeds - 1,
        secs,
        row("(a) labelled only", a),
        row(&format!("(b) + {} pseudo-labelled rooms", o.pseudo), b),
    );
    let _ = std::io::Write::write_all(&mut out, text.as_bytes());
}
