//! The training and evaluation loops.
//!
//! [`train`] validates before the first epoch and after each one, writes the per-step loss and
//! per-epoch metrics as CSV, refreshes the figure `training.png` and a few validation pictures,
//! keeps `best/model.bpk` by validation AbsRel, and writes a complete checkpoint every
//! `save_every` epochs and after the last. Resuming continues exactly: an epoch's data order and
//! augmentation depend only on (seed, epoch), and a checkpoint holds the model, Adam's state and
//! the step count.

use std::path::{Path, PathBuf};

use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use pano_data::io::write_through;
use pano_data::{
    Augment, Batch, Dataset, DatasetKind, Loader, LoaderConfig, OpenOptions, Split, SplitSel,
    SyntheticSplits, open,
};
use pano_model::DepthNet;
use pano_model::weights::{Encoders, load_imagenet, save_checkpoint as save_net};

use crate::checkpoint::{
    RunLock, TrainState, checkpoints_dir, latest_checkpoint, load_checkpoint, save_checkpoint,
    write_atomic,
};
use crate::config::ExperimentConfig;
use crate::error::{Result, TrainError, io_error};
use crate::finite::{grads_are_finite, module_is_finite};
use crate::loss::BerhuPart;
use crate::metrics::{DepthMetrics, MetricMean};
use crate::plot::{TrainingCurves, training_figure};
use crate::progress::Progress;
use crate::samples::save_batch_pictures;

/// What a finished [`train`] reports.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// Validation metrics before the first step (`None` when a resumed run was past epoch 0).
    pub initial: Option<DepthMetrics>,
    /// Validation metrics after the last epoch.
    pub last: DepthMetrics,
    /// Best validation AbsRel and its epoch.
    pub best: (f64, usize),
    /// Batches without a valid pixel and (with `skip_nonfinite`) batches with a non-finite loss
    /// or gradient, no step taken for either, plus samples skipped with `skip_bad`.
    pub skipped: usize,
}

/// Open one split of the configured dataset at the network's size.
pub fn open_split(cfg: &ExperimentConfig, split: Split) -> Result<Dataset> {
    let data = &cfg.data;
    let sel = match data.dataset {
        DatasetKind::Synthetic => SplitSel::synthetic(split),
        kind => {
            let splits = data
                .splits
                .as_ref()
                .or(data.data_path.as_ref())
                .expect("validated: real datasets have a data path");
            SplitSel::list(
                split,
                splits.join(format!("{}_{}.txt", kind.name(), split.name())),
            )
        }
    };
    let [train, val, test] = data.synthetic;
    let options = OpenOptions {
        repeat: if split == Split::Train {
            data.train_repeat
        } else {
            None
        },
        synthetic: SyntheticSplits {
            seed: cfg.seed,
            train,
            val,
            test,
        },
    };
    let (h, w) = (cfg.model.height, cfg.model.width);
    Ok(open(
        data.dataset,
        data.data_path.as_deref(),
        sel,
        h,
        w,
        &options,
    )?)
}

/// The loader of one split: training shuffles, drops the last partial batch and augments as
/// configured; validation and test read every sample in order.
pub fn loader(cfg: &ExperimentConfig, split: Split, device: &Device) -> Result<Loader> {
    let d = &cfg.data;
    let mut lc = match split {
        Split::Train => LoaderConfig::train(cfg.batch_size, cfg.seed),
        _ => LoaderConfig::eval(cfg.batch_size),
    };
    if split == Split::Train {
        lc.augment = Augment {
            yaw: d.yaw,
            flip: d.flip,
            color: d.color,
        };
    }
    lc.workers = d.workers;
    lc.skip_bad = d.skip_bad;
    Ok(Loader::new(open_split(cfg, split)?, lc, device))
}

/// The mean per-image metrics of `net` on every batch of `loader`, calling `each` on the first
/// `pictures` batches with the prediction (for pictures). `net` and `loader` share a device
/// without autodiff.
pub fn evaluate(
    net: &DepthNet,
    loader: &Loader,
    median_align: bool,
    mut each: impl FnMut(usize, &Batch, &Tensor<4>) -> Result<()>,
) -> Result<MetricMean> {
    let mut mean = MetricMean::default();
    let mut progress = Progress::new("eval", loader.len() as u64);
    for (k, batch) in loader.epoch(0).enumerate() {
        let batch = batch?;
        let pred = net.forward(batch.equi.clone(), batch.cube.clone());
        let [b, _, h, w] = pred.dims();
        let host = |t: &Tensor<4>| {
            t.clone()
                .into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .expect("f32 data")
        };
        let (p, g, m) = (host(&pred), host(&batch.depth), host(&batch.mask));
        for i in 0..b {
            let px = i * h * w..(i + 1) * h * w;
            if let Some(metrics) =
                DepthMetrics::of_image(&g[px.clone()], &p[px.clone()], &m[px], median_align)
            {
                mean.add(&metrics);
            }
        }
        each(k, &batch, &pred)?;
        progress.inc(&format!(
            "AbsRel {:.4}",
            mean.mean().map_or(f64::NAN, |m| m.abs_rel)
        ));
    }
    progress.finish(&format!("{} images", mean.images()));
    Ok(mean)
}

/// The key of the random stream of a run's initial weights (after the seed; the loader's streams
/// are keyed by seed, epoch and position).
const WEIGHTS_STREAM: u64 = u64::from_le_bytes(*b"weights\0");

/// Build the configured network on `device` with initial weights drawn on the host from the
/// run's seed ([`pano_model::NetConfig::init_drawn`]): the same seed gives the same weights on
/// every backend.
pub fn init_net(
    cfg: &ExperimentConfig,
    device: &Device,
) -> std::result::Result<DepthNet, pano_model::ConfigError> {
    let mut rng = pano_data::Rng::new(&[cfg.seed, WEIGHTS_STREAM]);
    cfg.model.init_drawn(device, &mut || rng.uniform())
}

/// Sample ranges of `batch` samples split over `n` devices: sizes differ by at most one, the
/// larger first.
fn shard_ranges(batch: usize, n: usize) -> Vec<std::ops::Range<usize>> {
    let (size, extra) = (batch / n, batch % n);
    let mut start = 0;
    (0..n)
        .map(|i| {
            let len = size + usize::from(i < extra);
            start += len;
            start - len..start
        })
        .collect()
}

/// A training step's loss with its batch split across devices (data parallelism as Burn's
/// `burn-train` runs it with `MultiDeviceOptim::OptimMainDevice`, `strategies/multi/epoch.rs`):
/// each device holds a replica of the network (`Module::fork`) and one shard of the batch.
/// The shards' BerHu shares use the threshold and valid pixel count of the whole batch, so the
/// loss is the whole batch's BerHu. BatchNorm normalises each shard by its own statistics (as
/// PyTorch's `DataParallel` and DDP without `SyncBatchNorm` do).
pub struct ShardedLoss {
    /// Each device's replica and its share of the loss.
    shards: Vec<(DepthNet, Tensor<1>)>,
    value: f64,
    /// Where the network lives and the gradients are summed.
    main: Device,
}

impl ShardedLoss {
    /// The forward pass and loss of `batch` (on `devices[0]`, where `net` lives) split over
    /// `devices` (one shard each, at least one sample per device), the devices running in
    /// parallel; `None` when the batch has no valid depth pixel.
    pub fn new(net: &DepthNet, batch: &Batch, devices: &[Device]) -> Option<Self> {
        let ranges = shard_ranges(batch.depth.dims()[0], devices.len());
        let forward = |i: usize| {
            let device = &devices[i];
            let r = ranges[i].clone();
            let shard = |t: &Tensor<4>| t.clone().narrow(0, r.start, r.len()).to_device(device);
            let replica = if i == 0 {
                net.clone()
            } else {
                net.clone().fork(device)
            };
            let pred = replica.forward(shard(&batch.equi), shard(&batch.cube));
            let part = BerhuPart::new(pred, shard(&batch.depth), shard(&batch.mask));
            (replica, part)
        };
        let (replicas, parts): (Vec<DepthNet>, Vec<BerhuPart>) =
            on_each((0..devices.len()).collect(), forward)
                .into_iter()
                .unzip();
        let (delta, count) = BerhuPart::batch(&parts)?;
        let shards: Vec<(DepthNet, Tensor<1>)> = replicas
            .into_iter()
            .zip(parts)
            .map(|(replica, part)| (replica, part.loss(delta, count)))
            .collect();
        let value = shards
            .iter()
            .map(|(_, loss)| loss.clone().into_scalar::<f32>() as f64)
            .sum();
        Some(Self {
            shards,
            value,
            main: devices[0].clone(),
        })
    }

    /// The batch loss.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// The gradients of the batch loss on `net`'s device: each replica's backward pass on its
    /// own device, then its gradients moved to the main device and summed
    /// (`GradientsParams::to_device`, `GradientsAccumulator`).
    pub fn grads(self, net: &DepthNet) -> GradientsParams {
        let main = &self.main;
        let grads = on_each(self.shards, |(replica, loss)| {
            GradientsParams::from_grads(loss.backward(), &replica).to_device(main, &replica)
        });
        let mut sum = GradientsAccumulator::<DepthNet>::new();
        for g in grads {
            sum.accumulate(net, g);
        }
        sum.grads()
    }
}

/// `f` of each item, each on its own thread (the first on this one), in order: one item per
/// device, so that the devices work at the same time.
fn on_each<I: Send, T: Send>(items: Vec<I>, f: impl Fn(I) -> T + Sync) -> Vec<T> {
    let mut items = items.into_iter();
    let first = items.next().expect("at least one device");
    std::thread::scope(|scope| {
        let f = &f;
        let others: Vec<_> = items.map(|item| scope.spawn(move || f(item))).collect();
        let mut out = vec![f(first)];
        out.extend(
            others
                .into_iter()
                .map(|h| h.join().expect("a device's step panicked")),
        );
        out
    })
}

/// The data rows of a CSV written here that are complete: ending in a newline and with as many
/// columns as `header` (a file from before a crash may end in a torn row).
fn csv_rows(path: &Path, header: &str) -> Result<Vec<String>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    let columns = header.split(',').count();
    Ok(text
        .split_inclusive('\n')
        .skip(1)
        .filter(|l| l.ends_with('\n') && l.trim_end().split(',').count() == columns)
        .map(|l| l.trim_end().to_string())
        .collect())
}

/// Write `header` and `rows` as the CSV file `path`, atomically.
fn write_csv(path: &Path, header: &str, rows: &[String]) -> Result<()> {
    let mut text = String::from(header);
    text.push('\n');
    for row in rows {
        text.push_str(row);
        text.push('\n');
    }
    Ok(write_atomic(path, text.as_bytes())?)
}

/// Add `lines` to the CSV file `path` (created with `header` if new), rewriting it atomically.
fn append_csv(path: &Path, header: &str, lines: &[String]) -> Result<()> {
    let mut rows = csv_rows(path, header)?;
    rows.extend_from_slice(lines);
    write_csv(path, header, &rows)
}

/// Keep the complete rows of a CSV whose first column is at most `last` (drop what a crash left
/// after the checkpoint we resume from, and a torn last row).
fn truncate_csv(path: &Path, header: &str, last: u64) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let kept: Vec<String> = csv_rows(path, header)?
        .into_iter()
        .filter(|l| {
            l.split(',')
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .is_some_and(|v| v <= last)
        })
        .collect();
    write_csv(path, header, &kept)
}

/// Read `(x, y)` pairs of two columns of a CSV written here.
fn csv_points(path: &Path, x: usize, y: usize) -> Result<Vec<(f64, f64)>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    Ok(text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let cols: Vec<&str> = l.split(',').collect();
            Some((cols.get(x)?.parse().ok()?, cols.get(y)?.parse().ok()?))
        })
        .collect())
}

/// The per-step log of a run, and its columns.
const STEPS: &str = "steps.csv";
const STEP_HEADER: &str = "step,epoch,loss,lr";
/// The per-epoch log of a run, and its columns.
const EPOCHS: &str = "epochs.csv";
const EPOCH_HEADER: &str =
    "epoch,step,train_loss,lr,MAE,AbsRel,SqRel,RMSE,RMSElog,log10,a1,a2,a3,skipped";

fn validate(
    net: &DepthNet,
    val: &Loader,
    run: &Path,
    epoch: usize,
    pictures: usize,
) -> Result<DepthMetrics> {
    let samples = run.join("samples");
    let mut left = pictures;
    let mean = evaluate(net, val, false, |k, batch, pred| {
        if left == 0 {
            return Ok(());
        }
        let n = left.min(batch.rgb.dims()[0]);
        left -= n;
        let take = |t: &Tensor<4>| t.clone().narrow(0, 0, n);
        save_batch_pictures(
            &samples,
            &format!("epoch-{epoch:04}-{k}-"),
            &take(&batch.rgb),
            &take(&batch.depth),
            &take(&batch.mask),
            &take(pred),
        )
    })?;
    mean.mean().ok_or_else(|| TrainError::Config {
        source_name: "validation split".into(),
        field: "data".into(),
        reason: "no validation image has a valid depth pixel".into(),
    })
}

fn save_best(run: &Path, cfg: &ExperimentConfig, net: &DepthNet, epoch: usize) -> Result<()> {
    let path = run.join("best").join("model.bpk");
    let net = net.valid();
    if !module_is_finite(&net) {
        return Err(TrainError::NonFiniteModel { path, epoch });
    }
    write_through(&path, |tmp| {
        save_net(&net, &cfg.model, tmp).map_err(|e| TrainError::Checkpoint {
            path: tmp.to_path_buf(),
            reason: e.to_string(),
        })
    })
}

/// Refresh `training.png` from the run's CSV files (through a temporary file and a rename).
fn write_figure(run: &Path, cfg: &ExperimentConfig) -> Result<()> {
    let step_loss = csv_points(&run.join(STEPS), 0, 2)?;
    let epoch_loss = csv_points(&run.join(EPOCHS), 1, 2)?;
    let abs_rel = csv_points(&run.join(EPOCHS), 1, 5)?;
    let name = run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let title = format!("run {name}: {}", cfg.summary());
    let curves = TrainingCurves {
        step_loss: &step_loss,
        epoch_loss: &epoch_loss,
        abs_rel: &abs_rel,
    };
    let figure = training_figure(&title, curves, 1000, 640);
    Ok(write_through(&run.join(FIGURE), |tmp| {
        pano_data::io::write_rgb(tmp, &figure)
    })?)
}

/// The training figure in a run directory.
pub const FIGURE: &str = "training.png";

/// The name of a device's backend (`Flex`, `NdArray`, `Cube`, ...), from its dispatch variant.
fn backend_name(device: &Device) -> String {
    let dispatch = format!("{:?}", device.clone().without_autodiff().as_dispatch());
    dispatch
        .split(|c: char| !c.is_alphanumeric())
        .next()
        .unwrap_or("?")
        .to_string()
}

/// What a run is about to do, before its first (long) step: network, data, schedule, backend,
/// run folder.
fn print_header(
    cfg: &ExperimentConfig,
    run: &Path,
    train: &Loader,
    val: &Loader,
    devices: &[Device],
    done: usize,
) {
    let steps = train.len();
    let resumed = if done > 0 {
        format!(", resuming after epoch {done}")
    } else {
        String::new()
    };
    eprintln!(
        "pano train  {}\n  data      {} training and {} validation panoramas{}\n  schedule  \
         {} epochs × {steps} steps = {} steps{resumed}; validation before training and after \
         each epoch\n  backend   {}\n  run       {} ({FIGURE}, samples/, best/model.bpk)\n  \
         time      estimated after the first steps",
        cfg.summary(),
        train.dataset().len(),
        val.dataset().len(),
        if cfg.data.dataset == DatasetKind::Synthetic {
            " (rendered on the fly)"
        } else {
            ""
        },
        cfg.epochs,
        cfg.epochs * steps,
        match devices.len() {
            1 => backend_name(&devices[0]),
            n => format!(
                "{} × {n} devices (each batch split across them)",
                backend_name(&devices[0])
            ),
        },
        run.display(),
    );
}

/// The remaining time of a run, printed once from the first timed training steps.
struct Estimate {
    /// Steps left when timing starts.
    steps_left: usize,
    /// Validation passes left (one per epoch still to train).
    validations_left: usize,
    /// Seconds of one validation pass, when one ran in this process.
    validation: Option<f64>,
    /// Steps timed so far, and when the timing started (after the first step, which pays for
    /// allocations).
    timed: usize,
    since: Option<std::time::Instant>,
}

/// Steps timed for the estimate (after the first one).
const TIMED_STEPS: usize = 3;

impl Estimate {
    fn new(cfg: &ExperimentConfig, done_epochs: usize, steps_per_epoch: usize) -> Self {
        let epochs_left = cfg.epochs.saturating_sub(done_epochs);
        Self {
            steps_left: epochs_left * steps_per_epoch,
            validations_left: epochs_left,
            validation: None,
            timed: 0,
            since: None,
        }
    }

    /// Count a finished step; after the timed ones, the line to print.
    fn step_done(&mut self) -> Option<String> {
        let Some(since) = self.since else {
            self.since = Some(std::time::Instant::now());
            return None;
        };
        self.timed += 1;
        if self.timed != TIMED_STEPS {
            return None;
        }
        let per_step = since.elapsed().as_secs_f64() / TIMED_STEPS as f64;
        let left = self.steps_left.saturating_sub(TIMED_STEPS + 1);
        let validation = self.validation.map_or(String::new(), |v| {
            format!(" + {} validations × {v:.0} s", self.validations_left)
        });
        let total =
            per_step * left as f64 + self.validation.unwrap_or(0.0) * self.validations_left as f64;
        Some(format!(
            "  time      about {} to go ({per_step:.2} s per step × {left} steps{validation})",
            duration(total)
        ))
    }
}

/// A rough duration for people: seconds, minutes or hours.
fn duration(secs: f64) -> String {
    if secs < 90.0 {
        format!("{secs:.0} s")
    } else if secs < 5400.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        format!("{:.1} h", secs / 3600.0)
    }
}

/// Whether a run folder holds training worth keeping: a checkpoint or a best model. A folder
/// with only `config.json` and logs is a start that failed before its first epoch ended.
fn holds_progress(run: &Path) -> Result<bool> {
    Ok(latest_checkpoint(run)?.is_some() || run.join("best").join("model.bpk").exists())
}

/// Train `cfg` in the run directory `run`, or with `resume`, continue the run in `run` from its
/// newest checkpoint.
///
/// The folder is claimed ([`RunLock`]) for the whole run. A fresh start refuses a folder that
/// holds progress ([`holds_progress`]) but takes over one left by a failed start; everything
/// that can fail before training (the model, the pretrained weights, the data, the batch size)
/// is checked before `config.json` is written. On resume, `cfg` is compared with the run's
/// `config.json` ([`ExperimentConfig::resumed_with`]: safe changes apply and are saved, the
/// others are refused), and the pretrained weights are not read again.
///
/// `devices[0]` is the main device: it holds the network, the optimiser and the validation
/// passes; every training batch is split across all of `devices` ([`ShardedLoss`]).
pub fn train(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    devices: &[Device],
) -> Result<TrainSummary> {
    let _lock = RunLock::claim(run)?;
    let config_path = run.join("config.json");
    let source_name = config_path.display().to_string();
    let cfg = if resume {
        if !config_path.exists() {
            return Err(TrainError::Checkpoint {
                path: run.to_path_buf(),
                reason: "holds no run to resume (no config.json): start it without --resume".into(),
            });
        }
        ExperimentConfig::load(&config_path)?.resumed_with(cfg, &source_name)?
    } else {
        if config_path.exists() && holds_progress(run)? {
            return Err(TrainError::Checkpoint {
                path: run.to_path_buf(),
                reason: "already holds a run: pass --resume to continue it, or another --run-dir"
                    .into(),
            });
        }
        cfg.clone()
    };
    let device = devices.first().expect("at least one device");
    let ad: Vec<Device> = devices.iter().map(|d| d.clone().autodiff()).collect();
    if cfg.batch_size < devices.len() {
        return Err(TrainError::Config {
            source_name: source_name.clone(),
            field: "batch_size".into(),
            reason: format!(
                "a batch of {} cannot be split across {} devices (one sample each at least)",
                cfg.batch_size,
                devices.len()
            ),
        });
    }
    let mut net = init_net(&cfg, &ad[0]).map_err(|e| TrainError::Config {
        source_name: source_name.clone(),
        field: "model".into(),
        reason: e.to_string(),
    })?;
    let mut optim = cfg.optim.init();
    let mut state = TrainState::default();
    if resume {
        let ckpt = latest_checkpoint(run)?.ok_or_else(|| TrainError::Checkpoint {
            path: run.to_path_buf(),
            reason: "has no checkpoint to resume from (its first epoch never finished): start \
                     it again without --resume"
                .into(),
        })?;
        (net, optim, state) = load_checkpoint(&ckpt, net, optim)?;
        if state.epoch >= cfg.epochs {
            return Err(TrainError::Config {
                source_name,
                field: "epochs".into(),
                reason: format!(
                    "the run has already finished {} epochs; pass --epochs with more to extend it",
                    state.epoch
                ),
            });
        }
    } else if let Some(path) = &cfg.pretrained {
        net = load_imagenet(net, path, Encoders::All).map_err(|e| TrainError::Checkpoint {
            path: path.clone(),
            reason: e.to_string(),
        })?;
    }
    let train_loader = loader(&cfg, Split::Train, &ad[0])?;
    let val_loader = loader(&cfg, Split::Val, device)?;
    if train_loader.is_empty() {
        return Err(TrainError::Config {
            source_name,
            field: "batch_size".into(),
            reason: format!(
                "the training split has fewer samples than one batch ({})",
                cfg.batch_size
            ),
        });
    }
    // Nothing failed: now the folder's files change.
    let json = serde_json::to_vec_pretty(&cfg).expect("config serialises");
    if resume {
        truncate_csv(&run.join(STEPS), STEP_HEADER, state.step)?;
        truncate_csv(&run.join(EPOCHS), EPOCH_HEADER, state.epoch as u64)?;
        eprintln!(
            "resuming {} after epoch {} (step {})",
            run.display(),
            state.epoch,
            state.step
        );
    } else {
        // The logs of a failed start are not this run's.
        for stale in [STEPS, EPOCHS] {
            let path = run.join(stale);
            if path.exists() {
                std::fs::remove_file(&path).map_err(io_error(&path))?;
            }
        }
    }
    write_atomic(&config_path, &json)?;
    print_header(&cfg, run, &train_loader, &val_loader, devices, state.epoch);
    let mut initial = None;
    let mut last = None;
    let mut estimate = Estimate::new(&cfg, state.epoch, train_loader.len());
    if state.epoch == 0 {
        let start = std::time::Instant::now();
        let m = validate(&net.valid(), &val_loader, run, 0, cfg.pictures)?;
        estimate.validation = Some(start.elapsed().as_secs_f64());
        let row = format!("0,0,,,{}", m.values().map(|v| format!("{v:.6}")).join(","));
        append_csv(&run.join(EPOCHS), EPOCH_HEADER, &[row + ",0"])?;
        eprintln!("epoch 0: validation AbsRel {:.4}", m.abs_rel);
        initial = Some(m);
        last = Some(m);
    }
    let mut skipped = 0;
    for epoch in state.epoch + 1..=cfg.epochs {
        let lr = cfg.optim.lr_at(epoch, cfg.epochs);
        let mut progress = Progress::new(
            &format!("epoch {epoch}/{}", cfg.epochs),
            train_loader.len() as u64,
        );
        let mut rows = Vec::new();
        let (mut sum, mut count, mut empty, mut nonfinite) = (0.0, 0usize, 0usize, 0usize);
        let mut batches = train_loader.epoch(epoch);
        for (k, batch) in (&mut batches).enumerate() {
            let batch = batch?;
            let Some(loss) = ShardedLoss::new(&net, &batch, &ad) else {
                empty += 1; // no valid pixel: no step (spec §3 would crash here)
                progress.inc("batch without valid depth skipped");
                continue;
            };
            let value = loss.value();
            let diverged = |what| TrainError::Diverged {
                epoch,
                batch: k + 1,
                step: state.step + 1,
                what,
            };
            let grads = if value.is_finite() {
                let grads = loss.grads(&net);
                grads_are_finite(&net, &grads)
                    .then_some(grads)
                    .ok_or_else(|| diverged("gradient"))
            } else {
                Err(diverged("loss"))
            };
            let grads = match grads {
                Ok(grads) => grads,
                Err(e) if cfg.skip_nonfinite => {
                    nonfinite += 1;
                    progress.println(&format!("skipped: {e}"));
                    progress.inc("non-finite step skipped");
                    continue;
                }
                Err(e) => return Err(e),
            };
            net = optim.step(lr, net, grads);
            state.step += 1;
            sum += value;
            count += 1;
            rows.push(format!("{},{epoch},{value:.6},{lr:e}", state.step));
            progress.inc(&format!("loss {value:.4}"));
            if let Some(line) = estimate.step_done() {
                progress.println(&line);
            }
        }
        let bad = batches.skipped();
        let passed = empty + bad + nonfinite;
        skipped += passed;
        let train_loss = if count > 0 {
            sum / count as f64
        } else {
            f64::NAN
        };
        progress.finish(&format!("mean loss {train_loss:.4}"));
        if passed > 0 {
            eprintln!(
                "epoch {epoch}: skipped {empty} batches without valid depth, {nonfinite} with a \
                 non-finite loss or gradient, and {bad} unreadable samples"
            );
        }
        append_csv(&run.join(STEPS), STEP_HEADER, &rows)?;
        let m = validate(&net.valid(), &val_loader, run, epoch, cfg.pictures)?;
        let values = m.values().map(|v| format!("{v:.6}")).join(",");
        let row = format!(
            "{epoch},{},{train_loss:.6},{lr:e},{values},{}",
            state.step, passed
        );
        append_csv(&run.join(EPOCHS), EPOCH_HEADER, &[row])?;
        eprintln!(
            "epoch {epoch}: train loss {train_loss:.4}, validation AbsRel {:.4}, δ1 {:.4}",
            m.abs_rel, m.a1
        );
        state.epoch = epoch;
        // A NaN AbsRel is never best (and `x < NaN` never replaces it).
        if m.abs_rel.is_finite() && state.best.is_none_or(|(b, _)| m.abs_rel < b) {
            state.best = Some((m.abs_rel, epoch));
            save_best(run, &cfg, &net, epoch)?;
        }
        write_figure(run, &cfg)?;
        if epoch % cfg.save_every == 0 || epoch == cfg.epochs {
            if !module_is_finite(&net.valid()) {
                return Err(TrainError::NonFiniteModel {
                    path: checkpoints_dir(run),
                    epoch,
                });
            }
            save_checkpoint(run, &net, &optim, &state, cfg.keep_checkpoints)?;
        }
        last = Some(m);
    }
    let last = last.expect("a fresh run validates first, a resumed one trains an epoch");
    Ok(TrainSummary {
        initial,
        last,
        best: state.best.unwrap_or((last.abs_rel, 0)),
        skipped,
    })
}

/// The best model of a run directory, or the file itself.
pub fn checkpoint_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("best").join("model.bpk")
    } else {
        path.to_path_buf()
    }
}

/// The run directory that `path` (a run directory, or a file inside one such as
/// `best/model.bpk`) belongs to: the nearest folder, `path` itself or up to two levels above
/// it, holding a `config.json`.
pub fn run_of(path: &Path) -> Option<PathBuf> {
    path.ancestors()
        .take(3)
        .find(|dir| dir.is_dir() && dir.join("config.json").is_file())
        .map(Path::to_path_buf)
}
