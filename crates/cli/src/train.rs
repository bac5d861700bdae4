//! `pano train` and `pano eval`: the paper's recipes are embedded (copied from `configs/`), so
//! both run anywhere with no file; every option of the reference's `train.py` and `evaluate.py`
//! has a flag here (README, "Reference options").

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use pano_data::{DatasetKind, Split};
use pano_model::checkpoint::load_model;
use pano_model::{Backbone, FusionKind, NetConfig, NetKind};
use pano_train::config::{ExperimentConfig, PseudoConfig};
use pano_train::evaluate::evaluate;
use pano_train::loaders::{loader, open_split};
use pano_train::protocol::Protocol;
use pano_train::run::{run_of, train_with};
use pano_train::samples::{SAMPLE_FILES, save_sample};

use crate::backend::Backend;
use crate::choice;
use crate::progress::Stderr;
use crate::score::{ScoreArgs, Scores, score_files};

/// The embedded recipes: `configs/<name>.json`.
const RECIPES: [(&str, &str); 9] = [
    ("synthetic", include_str!("../../../configs/synthetic.json")),
    (
        "unifuse_r18_matterport3d",
        include_str!("../../../configs/unifuse_r18_matterport3d.json"),
    ),
    (
        "unifuse_r18_stanford2d3d",
        include_str!("../../../configs/unifuse_r18_stanford2d3d.json"),
    ),
    (
        "unifuse_r18_3d60",
        include_str!("../../../configs/unifuse_r18_3d60.json"),
    ),
    (
        "unifuse_r18_panosuncg",
        include_str!("../../../configs/unifuse_r18_panosuncg.json"),
    ),
    (
        "equi_r18_matterport3d",
        include_str!("../../../configs/equi_r18_matterport3d.json"),
    ),
    (
        "equi_r18_stanford2d3d",
        include_str!("../../../configs/equi_r18_stanford2d3d.json"),
    ),
    (
        "equi_r18_3d60",
        include_str!("../../../configs/equi_r18_3d60.json"),
    ),
    (
        "equi_r18_panosuncg",
        include_str!("../../../configs/equi_r18_panosuncg.json"),
    ),
];

/// Where `cargo xtask train` puts a run when `--out` is not given: `runs/<dataset>`.
fn default_run_dir(dataset: DatasetKind) -> PathBuf {
    Path::new("runs").join(dataset.name())
}

/// Data options shared by `train` and `eval`.
#[derive(Args, Debug)]
pub struct DataArgs {
    /// Dataset (the reference's `--dataset`) [default: synthetic, or the config's].
    #[arg(long, value_parser = choice::dataset())]
    dataset: Option<DatasetKind>,
    /// The dataset's root folder (`--data_path`).
    #[arg(long)]
    data_path: Option<PathBuf>,
    /// Folder of the reference's split lists `<dataset>_{train,val,test}.txt` [default:
    /// --data-path].
    #[arg(long)]
    splits: Option<PathBuf>,
    /// Loader threads (`--num_workers`).
    #[arg(long)]
    workers: Option<usize>,
    /// Samples per batch (`--batch_size`).
    #[arg(long)]
    batch_size: Option<usize>,
    /// Skip unreadable samples instead of stopping at the first, and say how many were skipped.
    #[arg(long)]
    skip_bad: bool,
    /// Compute backend.
    #[arg(long, value_enum, default_value_t)]
    backend: Backend,
}

impl DataArgs {
    fn apply(&self, cfg: &mut ExperimentConfig) {
        if let Some(d) = self.dataset {
            cfg.data.dataset = d;
        }
        if let Some(p) = &self.data_path {
            cfg.data.data_path = Some(p.clone());
        }
        if let Some(p) = &self.splits {
            cfg.data.splits = Some(p.clone());
        }
        if let Some(w) = self.workers {
            cfg.data.workers = w;
        }
        if let Some(b) = self.batch_size {
            cfg.batch_size = b;
        }
        cfg.data.skip_bad |= self.skip_bad;
    }
}

/// Arguments of `pano train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Experiment config (JSON, see configs/) [default: the embedded recipe of --dataset and
    /// --net].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run folder [default: runs/<dataset>] (`--log_dir`/`--model_name`; `--run-dir` is the
    /// same flag).
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "run-dir",
        value_name = "DIR"
    )]
    run_dir: Option<PathBuf>,
    /// Continue the run in --out from its newest checkpoint (`--load_weights_dir`).
    #[arg(long)]
    resume: bool,
    /// Devices of --backend to split each batch across (data parallel; the reference's
    /// `--gpu_devices`): GPUs 0 … N−1 (cuda, wgpu's discrete GPUs); on flex and ndarray, N
    /// shards on the one CPU device.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    devices: u16,
    /// Network (`--net`).
    #[arg(long, value_parser = choice::net())]
    net: Option<NetKind>,
    /// Encoder (`--num_layers`: resnet18, resnet34, resnet50, resnet101, resnet152, mobilenetv2).
    #[arg(long)]
    backbone: Option<Backbone>,
    /// Fusion (`--fusion`: cee, cat, biproj).
    #[arg(long)]
    fusion: Option<FusionKind>,
    /// Turn SE off in CEE fusion (the reference's CLI default; the paper and its checkpoints use
    /// SE).
    #[arg(long)]
    no_se: bool,
    /// Input height; the width is twice that (`--height`, `--width`).
    #[arg(long)]
    height: Option<usize>,
    /// Epochs (`--num_epochs`).
    #[arg(long)]
    epochs: Option<usize>,
    /// Learning rate (`--learning_rate`).
    #[arg(long)]
    lr: Option<f64>,
    /// ImageNet weights for both encoders, torchvision .pth/.safetensors (`--imagenet_pretrained`).
    #[arg(long)]
    pretrained: Option<PathBuf>,
    /// Checkpoint every N epochs (`--save_frequency`).
    #[arg(long)]
    save_every: Option<usize>,
    /// Seed of weights, data order and augmentation.
    #[arg(long)]
    seed: Option<u64>,
    /// No colour jitter (`--disable_color_augmentation`).
    #[arg(long)]
    no_color: bool,
    /// No left-right flip (`--disable_LR_filp_augmentation`).
    #[arg(long)]
    no_flip: bool,
    /// No yaw rotation (`--disable_yaw_rotation_augmentation`).
    #[arg(long)]
    no_yaw: bool,
    /// Skip (and count) a step whose loss or gradient is NaN or infinite, instead of stopping.
    #[arg(long)]
    skip_nonfinite: bool,
    /// Pseudo-label folder (its `manifest.json`; `pano data synthesize-pseudo` or
    /// tools/teacher.py write one) mixed into every training batch (`data.pseudo.folder`).
    #[arg(long, value_name = "DIR")]
    pseudo_labels: Option<PathBuf>,
    /// Pseudo-labelled panoramas per labelled sample of a batch (`data.pseudo.ratio`) [default:
    /// 1].
    #[arg(long)]
    pseudo_ratio: Option<f64>,
    /// Weight of the pseudo-label loss (`data.pseudo.weight`) [default: 1].
    #[arg(long)]
    pseudo_weight: Option<f64>,
}

/// `--pseudo-labels`, `--pseudo-ratio` and `--pseudo-weight` applied to `cfg.data.pseudo`.
fn apply_pseudo(args: &TrainArgs, cfg: &mut ExperimentConfig) -> Result<()> {
    if let Some(dir) = &args.pseudo_labels {
        match &mut cfg.data.pseudo {
            Some(p) => p.folder = dir.clone(),
            None => {
                cfg.data.pseudo = Some(PseudoConfig {
                    folder: dir.clone(),
                    ratio: 1.0,
                    weight: 1.0,
                })
            }
        }
    }
    if args.pseudo_ratio.is_none() && args.pseudo_weight.is_none() {
        return Ok(());
    }
    let Some(p) = &mut cfg.data.pseudo else {
        bail!(
            "--pseudo-ratio and --pseudo-weight need --pseudo-labels (or data.pseudo in the config)"
        );
    };
    if let Some(r) = args.pseudo_ratio {
        p.ratio = r;
    }
    if let Some(w) = args.pseudo_weight {
        p.weight = w;
    }
    Ok(())
}

fn recipe(name: &str) -> Result<ExperimentConfig> {
    let (_, text) = RECIPES
        .iter()
        .find(|(n, _)| *n == name)
        .with_context(|| format!("no embedded recipe `{name}`"))?;
    Ok(ExperimentConfig::from_json(
        text,
        &format!("embedded recipe {name}"),
    )?)
}

/// The config the flags apply to, and how errors name it: `--config`; else, when resuming, the
/// run's own `config.json`; else the embedded recipe of `--dataset` and `--net`.
fn base_config(args: &TrainArgs) -> Result<(ExperimentConfig, String)> {
    if let Some(path) = &args.config {
        return Ok((ExperimentConfig::parse(path)?, path.display().to_string()));
    }
    if args.resume {
        let saved =
            run_dir(args, args.data.dataset.unwrap_or(DatasetKind::Synthetic)).join("config.json");
        if saved.exists() {
            return Ok((
                ExperimentConfig::parse(&saved)?,
                saved.display().to_string(),
            ));
        }
    }
    let name = match args.data.dataset.unwrap_or(DatasetKind::Synthetic) {
        DatasetKind::Synthetic => "synthetic".to_string(),
        kind => {
            let net = args.net.unwrap_or(NetKind::UniFuse).name().to_lowercase();
            format!("{net}_r18_{}", kind.name())
        }
    };
    Ok((recipe(&name)?, format!("embedded recipe {name}")))
}

/// How validation errors name a config that flags may have changed.
fn with_flags(name: &str) -> String {
    format!("{name} (with the flags given)")
}

/// The run folder: `--out`, else `runs/<dataset>`.
fn run_dir(args: &TrainArgs, dataset: DatasetKind) -> PathBuf {
    args.run_dir
        .clone()
        .unwrap_or_else(|| default_run_dir(dataset))
}

fn train_config(args: &TrainArgs) -> Result<ExperimentConfig> {
    let (mut cfg, name) = base_config(args)?;
    args.data.apply(&mut cfg);
    let m = &mut cfg.model;
    if let Some(n) = args.net {
        m.net = n;
    }
    if let Some(b) = args.backbone {
        m.backbone = b;
    }
    if let Some(f) = args.fusion {
        m.fusion = f;
    }
    m.se &= !args.no_se;
    if let Some(h) = args.height {
        m.height = h;
        m.width = 2 * h;
    }
    if let Some(e) = args.epochs {
        cfg.epochs = e;
    }
    if let Some(lr) = args.lr {
        cfg.optim.lr = lr;
    }
    if let Some(p) = &args.pretrained {
        cfg.pretrained = Some(p.clone());
    }
    if let Some(s) = args.save_every {
        cfg.save_every = s;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    cfg.data.color &= !args.no_color;
    cfg.data.flip &= !args.no_flip;
    cfg.data.yaw &= !args.no_yaw;
    cfg.skip_nonfinite |= args.skip_nonfinite;
    apply_pseudo(args, &mut cfg)?;
    cfg.validate(&with_flags(&name))?;
    Ok(cfg)
}

/// Ctrl-C and SIGTERM: the first asks the run to stop after its current step, with a
/// checkpoint of where it is ([`pano_train::run::stop_flag`]); a second ends the process at once
/// (exit status 130).
fn stop_on_signals() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = pano_train::run::stop_flag();
    for signal in [SIGINT, SIGTERM] {
        // In this order: the shutdown fires only when the flag was already set.
        signal_hook::flag::register_conditional_shutdown(signal, 130, flag.clone())?;
        signal_hook::flag::register(signal, flag.clone())?;
    }
    Ok(())
}

pub fn run_train(args: TrainArgs) -> Result<()> {
    stop_on_signals()?;
    let devices = args.data.backend.devices(args.devices.into())?;
    let cfg = train_config(&args)?;
    let run = run_dir(&args, cfg.data.dataset);
    let start = std::time::Instant::now();
    let cube_strip = args.data.backend.cube_strip();
    let summary = train_with(&cfg, &run, args.resume, &devices, cube_strip, &Stderr)?;
    if let Some(initial) = summary.initial {
        eprintln!(
            "validation AbsRel {:.4} before training, {:.4} after ({:.0}% of it)",
            initial.abs_rel,
            summary.last.abs_rel,
            100.0 * summary.last.abs_rel / initial.abs_rel
        );
    }
    eprintln!(
        "best AbsRel {:.4} at epoch {}; run {} in {:.0} s",
        summary.best.0,
        summary.best.1,
        run.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Arguments of `pano eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    data: DataArgs,
    /// A run directory (its best model) or a checkpoint file: ours (.bpk) or the reference's
    /// model.pth (`--load_weights_dir`) [default: runs/<dataset>].
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Which split.
    #[arg(long, value_parser = choice::split(), default_value = "test")]
    split: Split,
    /// Scale each prediction by median(gt)/median(pred) first (`--median_align`): the same as
    /// `--protocol median`.
    #[arg(long)]
    median_align: bool,
    /// Run each panorama also turned by half a turn of yaw and blend the two predictions, so
    /// that no pixel comes mostly from a pass with its seam nearby (README, "Comparing
    /// methods").
    #[arg(long, conflicts_with = "predictions")]
    roll: bool,
    /// Write each image's picture (RGB, ground truth, prediction and absolute error with colour
    /// bars and its AbsRel) and PLY point clouds, a folder per image (`--save_samples`).
    #[arg(long)]
    save_samples: bool,
    /// Output folder for metrics.json, per_image.csv and samples [default:
    /// <run>/eval-<split>[-<protocols>] for a run or a checkpoint inside one, else
    /// runs/<dataset>-eval-<split>[-<protocols>]; or in the --predictions folder].
    #[arg(short, long, value_name = "DIR")]
    out: Option<PathBuf>,
    #[command(flatten)]
    score: ScoreArgs,
}

pub fn run_eval(args: EvalArgs) -> Result<()> {
    if let Some(dir) = args.score.predictions() {
        return eval_files(&args, dir);
    }
    let device = args.data.backend.device()?;
    let given = args
        .checkpoint
        .clone()
        .unwrap_or_else(|| default_run_dir(args.data.dataset.unwrap_or(DatasetKind::Synthetic)));
    refuse_missing(&args, &given)?;
    let protocols = args.score.protocols(args.median_align);
    let plain = NetConfig::unifuse_resnet18().with_size(args.score.height());
    let (net_cfg, net, ckpt) = load_model(&given, &device, &plain)?;
    let cfg = eval_config(&args, &given, net_cfg)?;
    let out = args.out.clone().unwrap_or_else(|| {
        default_eval_dir(
            &given,
            &ckpt,
            cfg.data.dataset,
            &eval_folder(&args, &protocols),
        )
    });
    let loader = loader(&cfg, args.split, &device, args.data.backend.cube_strip())?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut scores = Scores::new(protocols, args.score.scoring());
    let mut index = 0;
    evaluate(&net, &loader, args.roll, &Stderr, |_, batch, pred| {
        let name = |i: usize| loader.dataset().sample_name(batch.indices[i]);
        scores.add_batch(batch, pred, name);
        if args.save_samples {
            for i in 0..batch.host.len() {
                let title = format!("{} image {index}", args.split.name());
                save_sample(&out.join(format!("{index:04}")), &title, batch, pred, i)?;
                index += 1;
            }
        }
        Ok(())
    })?;
    let title = format!(
        "{}{} on {} {}",
        ckpt.display(),
        if args.roll { " with --roll" } else { "" },
        cfg.data.dataset.name(),
        args.split.name()
    );
    let about = serde_json::json!({
        "checkpoint": ckpt, "dataset": cfg.data.dataset.name(), "split": args.split.name(),
        "roll": args.roll,
    });
    if args.save_samples && index > 0 {
        eprintln!(
            "wrote {index} samples to {}/0000 … {:04} (each: {SAMPLE_FILES})",
            out.display(),
            index - 1
        );
    }
    scores.write(&title, about, &out)
}

/// Refuse a `--checkpoint` (or the default run) that does not exist, saying how to make one.
fn refuse_missing(args: &EvalArgs, given: &Path) -> Result<()> {
    if !given.exists() {
        let dataset = args.data.dataset.unwrap_or(DatasetKind::Synthetic);
        let train = match dataset {
            DatasetKind::Synthetic => "`cargo xtask train`".to_string(),
            kind => format!("`pano train --dataset {kind} --data-path DIR`"),
        };
        match &args.checkpoint {
            Some(_) => bail!("checkpoint {} does not exist", given.display()),
            None => bail!(
                "{} does not exist: train first ({train}), or pass --checkpoint FILE (a run's \
             best/model.bpk, or the paper's model.pth: README.md, section \"Depth from your \
             own panoramas\")",
                given.display()
            ),
        }
    }
    Ok(())
}

/// The configuration of an evaluation of the network `net_cfg`: the data settings of its run
/// (when `given` is a run directory or a model inside one: `RUN/best/model.bpk`,
/// `RUN/checkpoints/epoch-N`), else those of the flags; validated.
fn eval_config(args: &EvalArgs, given: &Path, net_cfg: NetConfig) -> Result<ExperimentConfig> {
    let (mut cfg, name) = if let Some(run) = run_of(given) {
        let path = run.join("config.json");
        (ExperimentConfig::load(&path)?, path.display().to_string())
    } else {
        let mut c = recipe("synthetic")?;
        c.data.dataset = args
            .data
            .dataset
            .context("--dataset is needed with a checkpoint file")?;
        (c, "the --dataset's settings".to_string())
    };
    cfg.model = net_cfg;
    cfg.batch_size = 8; // the reference's evaluate.py default
    args.data.apply(&mut cfg);
    cfg.validate(&with_flags(&name))?;
    Ok(cfg)
}

/// The default output folder's name: `eval-<split>`, then the protocols unless only the
/// reference's.
fn eval_folder(args: &EvalArgs, protocols: &[Protocol]) -> String {
    format!(
        "eval-{}{}{}",
        args.split.name(),
        args.score.folder_tag(protocols),
        if args.roll { "-roll" } else { "" }
    )
}

/// `pano eval --predictions DIR`: the files in DIR against the split's ground truth at
/// `--height` × 2·`--height`.
fn eval_files(args: &EvalArgs, dir: &Path) -> Result<()> {
    let mut cfg = recipe("synthetic")?;
    cfg.data.dataset = args.data.dataset.unwrap_or(DatasetKind::Synthetic);
    cfg.model.height = args.score.height();
    cfg.model.width = 2 * args.score.height();
    args.data.apply(&mut cfg);
    cfg.validate(&with_flags("the --dataset's settings"))?;
    let protocols = args.score.protocols(args.median_align);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| dir.join(eval_folder(args, &protocols)));
    let dataset = open_split(&cfg, args.split)?;
    let mut scores = Scores::new(protocols, args.score.scoring());
    score_files(dir, &dataset, &args.score, &mut scores)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let title = format!(
        "{} on {} {} at {}×{}",
        dir.display(),
        cfg.data.dataset.name(),
        args.split.name(),
        cfg.model.height,
        cfg.model.width
    );
    let about = serde_json::json!({
        "predictions": dir, "dataset": cfg.data.dataset.name(), "split": args.split.name(),
        "height": cfg.model.height, "width": cfg.model.width,
    });
    scores.write(&title, about, &out)
}

/// Where `eval` writes without `--out`: the folder `name` ([`eval_folder`]) in the run folder
/// given, or beside a file inside a run; for a checkpoint of a run (which pruning deletes),
/// `RUN/<name>-epoch-N`; for a file outside any run (a download, maybe read-only, is never
/// written beside), `runs/<dataset>-<name>`.
fn default_eval_dir(given: &Path, ckpt: &Path, dataset: DatasetKind, name: &str) -> PathBuf {
    if run_of(given).is_none() {
        return Path::new("runs").join(format!("{}-{name}", dataset.name()));
    }
    let base = if given.is_dir() && !given.join("state.json").exists() {
        given
    } else {
        ckpt.parent().unwrap_or(Path::new("."))
    };
    match (base.parent(), base.file_name()) {
        (Some(checkpoints), Some(epoch)) if checkpoints.ends_with("checkpoints") => checkpoints
            .parent()
            .unwrap_or(Path::new("."))
            .join(format!("{name}-{}", epoch.to_string_lossy())),
        _ => base.join(name),
    }
}
