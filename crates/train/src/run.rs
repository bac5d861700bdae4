//! The training and evaluation loops.
//!
//! [`train`] validates before the first epoch and after each one, writes the per-step loss and
//! per-epoch metrics as CSV, refreshes the figure `training.png` and a few validation pictures,
//! keeps `best/model.bpk` by validation AbsRel, and writes a complete checkpoint every
//! `save_every` epochs and after the last. Resuming continues exactly: an epoch's data order and
//! augmentation depend only on (seed, epoch), and a checkpoint holds the model, Adam's state and
//! the step count.

use std::path::{Path, PathBuf};

use burn::optim::{GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use pano_data::io::write_through;
use pano_data::{
    Augment, Batch, CubeStrip, Dataset, DatasetKind, Loader, LoaderConfig, OpenOptions, Split,
    SplitSpec, open,
};
use pano_model::DepthNet;
use pano_model::weights::{Encoders, load_imagenet, save_net};

use crate::checkpoint::{
    EpochProgress, RunLock, TrainState, checkpoints_dir, latest_checkpoint, load_run_checkpoint,
    save_run_checkpoint, write_atomic,
};
use crate::config::ExperimentConfig;
use crate::error::{Result, TrainError};
use crate::finite::{grads_are_finite, module_is_finite};
use crate::loss::BerhuPart;
use crate::metrics::{DepthMetrics, MetricMean};
use crate::plot::{TrainingCurves, training_figure};
use crate::progress::Progress;
use crate::protocol::Protocol;
use crate::runlog::RunLog;
use crate::samples::save_batch_pictures;
use crate::seam::HalfTurn;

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
        DatasetKind::Synthetic => SplitSpec::synthetic(split),
        kind => {
            let bad = |field: &str, reason: String| TrainError::Config {
                source_name: "data".into(),
                field: field.into(),
                reason,
            };
            let root = data.data_path.as_ref().ok_or_else(|| {
                bad(
                    "--data-path",
                    format!("dataset {kind} needs its folder (--data-path DIR)"),
                )
            })?;
            if !root.is_dir() {
                let reason = format!("{} is not a folder (the dataset's root)", root.display());
                return Err(bad("--data-path", reason));
            }
            let splits = data.splits.as_ref().unwrap_or(root);
            let list = splits.join(format!("{}_{}.txt", kind.name(), split.name()));
            if !list.is_file() {
                let reason = format!(
                    "split list {} not found: --splits DIR names the folder holding {}_{{train,\
                     val,test}}.txt (default: --data-path); the reference's lists are in \
                     alibaba/UniFuse-Unidirectional-Fusion, folder datasets/ (datasets/README.md)",
                    list.display(),
                    kind.name()
                );
                return Err(bad("--splits", reason));
            }
            SplitSpec::list(split, list)
        }
    };
    let options = OpenOptions {
        repeat: if split == Split::Train {
            data.train_repeat
        } else {
            None
        },
        synthetic: data.synthetic,
        synthetic_seed: cfg.seed,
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

/// The loader of one split: training shuffles, drops the last partial batch, augments as
/// configured and uploads the loss's targets; validation and test read every sample in order
/// and keep depth and mask on the host (the metrics read them there). `cube_strip`: where the
/// cube strip is computed (the caller knows its backend).
pub fn loader(
    cfg: &ExperimentConfig,
    split: Split,
    device: &Device,
    cube_strip: CubeStrip,
) -> Result<Loader> {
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
    lc.cube_strip = cube_strip;
    Ok(Loader::new(open_split(cfg, split)?, lc, device))
}

/// The mean per-image metrics of `net` on every batch of `loader`, calling `each` with every
/// batch and its prediction read back to the host (`b·h·w` metres, for pictures). `net` and
/// `loader` share a device without autodiff. Only the prediction comes back from the device:
/// ground truth and mask are the batch's host copies. With `roll`, each prediction is the blend
/// of the panorama's and its half turn's ([`HalfTurn`]).
pub fn evaluate(
    net: &DepthNet,
    loader: &Loader,
    roll: bool,
    mut each: impl FnMut(usize, &Batch, &[f32]) -> Result<()>,
) -> Result<MetricMean> {
    let mut mean = MetricMean::default();
    let mut progress = Progress::new("eval", loader.len() as u64);
    let mut turn = None;
    for (k, batch) in loader.epoch(0).enumerate() {
        let batch = batch?;
        let mut pred = net.forward(batch.equi.clone(), batch.cube.clone());
        if roll {
            let turn = turn.get_or_insert_with(|| HalfTurn::new(net, &batch.equi.device()));
            pred = turn.blend(net, batch.equi.clone(), pred);
        }
        let [b, _, h, w] = pred.dims();
        let p = pred
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("f32 data");
        let (g, m) = (&batch.host.depth, &batch.host.mask);
        for i in 0..b {
            let px = i * h * w..(i + 1) * h * w;
            if let Some(metrics) = Protocol::UNIFUSE.metrics(&g[px.clone()], &p[px.clone()], &m[px])
            {
                mean.add(&metrics);
            }
        }
        each(k, &batch, &p)?;
        progress.inc(&format!(
            "AbsRel {:.4}",
            mean.mean().map_or(f64::NAN, |m| m.abs_rel)
        ));
    }
    progress.finish(&format!("{} images", mean.images()));
    Ok(mean)
}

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
        let n = left.min(batch.host.len());
        left -= n;
        let title = format!("epoch {epoch}, validation image");
        save_batch_pictures(
            &samples,
            &format!("epoch-{epoch:04}-{k}-"),
            &title,
            batch,
            pred,
            n,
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
    let trained_on = Some(cfg.data.dataset.name());
    write_through(&path, |tmp| {
        Ok(save_net(&net, &cfg.model, trained_on, tmp)?)
    })
}

/// Refresh `training.png` from the run's CSV files (through a temporary file and a rename).
fn write_figure(run: &Path, cfg: &ExperimentConfig) -> Result<()> {
    let (steps, epochs) = (RunLog::steps(run), RunLog::epochs(run));
    let step_loss = steps.points("step", "loss")?;
    let epoch_loss = epochs.points("step", "train_loss")?;
    let abs_rel = epochs.points("step", "AbsRel")?;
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

/// The flag that asks [`train`] to stop: set (by the binary's Ctrl-C and SIGTERM handlers),
/// the run finishes its current step, writes a checkpoint of where it is inside the epoch and
/// returns [`TrainError::Stopped`]; `--resume` then goes on exactly as if it had not stopped.
pub fn stop_flag() -> &'static std::sync::Arc<std::sync::atomic::AtomicBool> {
    static FLAG: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
        std::sync::OnceLock::new();
    FLAG.get_or_init(Default::default)
}

/// Whether a stop was asked for ([`stop_flag`]).
fn stop_requested() -> bool {
    stop_flag().load(std::sync::atomic::Ordering::Relaxed)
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
    /// parallel; `None` when the batch has no valid depth pixel. Panics if the batch has no
    /// [`Batch::targets`] (its loader did not upload them).
    pub fn new(net: &DepthNet, batch: &Batch, devices: &[Device]) -> Option<Self> {
        let targets = batch.targets.as_ref().expect(
            "a training batch has its targets on the device (LoaderConfig::upload_targets)",
        );
        let ranges = shard_ranges(batch.equi.dims()[0], devices.len());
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
            let part = BerhuPart::new(pred, shard(&targets.depth), shard(&targets.mask));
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
    /// (`GradientsParams::to_device`, `GradientsAccumulator`). Every shard's loss was read in
    /// [`ShardedLoss::new`], so its device has run the forward pass: a plain `backward()` is
    /// safe here ([`crate::backward`] explains).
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

/// Whether a run folder holds a run that can go on: a complete checkpoint. A folder without
/// one (`config.json` and logs, perhaps `best/` and a half-written checkpoint) is a start that
/// failed before its first checkpoint was written (killed, or the disk full), which only a
/// fresh start can continue; it says so when that replaces a best model.
fn holds_progress(run: &Path) -> Result<bool> {
    if latest_checkpoint(run)?.is_some() {
        return Ok(true);
    }
    let best = run.join("best").join("model.bpk");
    if best.exists() {
        eprintln!(
            "{}: holds no complete checkpoint (its first one was never written), so it cannot \
             be resumed: starting it again; {} is replaced after the first epoch",
            run.display(),
            best.display()
        );
    }
    Ok(false)
}

/// Train `cfg` in the run directory `run`, or with `resume`, continue the run in `run` from its
/// newest checkpoint.
///
/// The folder is claimed ([`RunLock`]) for the whole run. A fresh start refuses a folder that
/// holds progress ([`holds_progress`]) but takes over one left by a failed start; everything
/// that can fail before training (every config value, the model, the pretrained weights, the
/// data, the batch size) is checked before `config.json` is written, and the leftovers of a
/// process stopped while writing (half-written checkpoints, temporary files) are removed. On resume, `cfg` is compared with the run's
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
    train_with(cfg, run, resume, devices, CubeStrip::default())
}

/// [`train`], with the cube strip computed where `cube_strip` says (the binary chooses
/// [`CubeStrip::Device`] on a GPU backend).
pub fn train_with(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    devices: &[Device],
    cube_strip: CubeStrip,
) -> Result<TrainSummary> {
    let config_path = run.join("config.json");
    // A fresh start's config.json does not exist yet: errors name what was given.
    let source_name = if resume {
        config_path.display().to_string()
    } else {
        GIVEN.to_string()
    };
    cfg.validate(GIVEN)?;
    let _lock = RunLock::claim(run)?;
    let cfg = run_config(cfg, run, resume, &config_path, &source_name)?;
    remove_leftovers(run)?;
    let device = devices.first().expect("at least one device");
    let ad: Vec<Device> = devices.iter().map(|d| d.clone().autodiff()).collect();
    check_split(&cfg, devices.len(), &source_name)?;
    let (mut net, mut optim, mut state) = starting_point(&cfg, run, resume, &ad[0], &source_name)?;
    let train_loader = loader(&cfg, Split::Train, &ad[0], cube_strip)?;
    let val_loader = loader(&cfg, Split::Val, device, cube_strip)?;
    if train_loader.is_empty() {
        return Err(TrainError::Config {
            source_name: "the recipe, config or --batch-size".into(),
            field: "batch_size".into(),
            reason: format!(
                "the training split has fewer samples than one batch ({}): pass a smaller \
                 --batch-size",
                cfg.batch_size
            ),
        });
    }
    // Nothing failed: now the folder's files change.
    prepare_folder(&cfg, run, resume, &state, &config_path)?;
    print_header(&cfg, run, &train_loader, &val_loader, devices, state.epoch);
    let mut estimate = Estimate::new(&cfg, state.epoch, train_loader.len());
    let initial = if state.epoch == 0 && state.in_epoch.is_none() {
        Some(validate_first(&net, &val_loader, run, &cfg, &mut estimate)?)
    } else {
        None
    };
    let mut last = initial;
    let mut skipped = 0;
    for epoch in state.epoch + 1..=cfg.epochs {
        let lr = cfg.optim.lr_at(epoch, cfg.epochs);
        let stats;
        (net, stats) = train_epoch(
            net,
            &mut optim,
            &mut state,
            (&train_loader, &ad),
            (epoch, lr),
            &cfg,
            &mut estimate,
        )?;
        if let Some(progress) = stats.stopped_at {
            return Err(stop(&cfg, run, &net, &optim, &mut state, &stats, progress));
        }
        skipped += stats.skipped();
        let m = end_epoch(
            &cfg,
            run,
            &net,
            &optim,
            &mut state,
            &val_loader,
            (epoch, lr),
            &stats,
        )?;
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

/// How errors name the configuration handed to [`train`] (the command line and its config).
const GIVEN: &str = "the configuration given";

/// Remove what processes stopped while writing in `run` left: half-written checkpoints and the
/// temporary files of the folders a run writes.
fn remove_leftovers(run: &Path) -> Result<()> {
    crate::checkpoint::remove_partial_checkpoints(run)?;
    for dir in [
        run.to_path_buf(),
        run.join("best"),
        run.join("samples"),
        checkpoints_dir(run),
    ] {
        pano_data::io::remove_stale_temps(&dir)?;
    }
    Ok(())
}

/// Refuse a batch that cannot give each of `devices` a sample.
fn check_split(cfg: &ExperimentConfig, devices: usize, source_name: &str) -> Result<()> {
    if cfg.batch_size < devices {
        return Err(TrainError::Config {
            source_name: source_name.into(),
            field: "batch_size".into(),
            reason: format!(
                "a batch of {} cannot be split across {devices} devices (one sample each at least)",
                cfg.batch_size
            ),
        });
    }
    Ok(())
}

/// The validation before the first step (epoch 0), logged and timed for the estimate.
fn validate_first(
    net: &DepthNet,
    val: &Loader,
    run: &Path,
    cfg: &ExperimentConfig,
    estimate: &mut Estimate,
) -> Result<DepthMetrics> {
    let start = std::time::Instant::now();
    let m = validate(&net.valid(), val, run, 0, cfg.pictures)?;
    estimate.validation = Some(start.elapsed().as_secs_f64());
    RunLog::epochs(run).append(&[RunLog::epoch_row(0, 0, None, &m, 0)])?;
    eprintln!("epoch 0: validation AbsRel {:.4}", m.abs_rel);
    Ok(m)
}

/// The configuration to train, validated: `cfg` for a fresh start (refusing a folder that
/// holds a run), or on resume the run's `config.json` with the safe changes of `cfg`.
fn run_config(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    config_path: &Path,
    source_name: &str,
) -> Result<ExperimentConfig> {
    if resume {
        if !config_path.exists() {
            return Err(TrainError::NoRun {
                path: run.to_path_buf(),
            });
        }
        let cfg = ExperimentConfig::load(config_path)?.resumed_with(cfg, source_name)?;
        cfg.validate(source_name)?;
        Ok(cfg)
    } else {
        if config_path.exists() && holds_progress(run)? {
            return Err(TrainError::RunExists {
                path: run.to_path_buf(),
            });
        }
        Ok(cfg.clone())
    }
}

/// The network, optimiser and state a run starts from: built (with the pretrained weights if
/// configured), or on resume the run's newest checkpoint, refused if the run already trained
/// all its epochs.
fn starting_point(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    device: &Device,
    source_name: &str,
) -> Result<(DepthNet, ModuleOptimizer, TrainState)> {
    let mut net = init_net(cfg, device).map_err(|source| TrainError::Model {
        source_name: source_name.into(),
        source,
    })?;
    let optim = cfg.optim.init();
    if !resume {
        if let Some(path) = &cfg.pretrained {
            net = load_imagenet(net, path, Encoders::All)?;
        }
        return Ok((net, optim, TrainState::default()));
    }
    let ckpt = latest_checkpoint(run)?.ok_or_else(|| TrainError::NoCheckpoint {
        path: run.to_path_buf(),
    })?;
    let (net, optim, state) = load_run_checkpoint(&ckpt, net, optim)?;
    if state.epoch >= cfg.epochs {
        return Err(TrainError::Finished {
            source_name: source_name.into(),
            epochs: state.epoch,
        });
    }
    Ok((net, optim, state))
}

/// The first change to the run folder: on resume the logs cut back to the checkpoint, on a
/// fresh start the logs of a failed start removed; then `config.json` written.
fn prepare_folder(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    state: &TrainState,
    config_path: &Path,
) -> Result<()> {
    let json = serde_json::to_vec_pretty(cfg).expect("config serialises");
    let (steps_log, epochs_log) = (RunLog::steps(run), RunLog::epochs(run));
    if resume {
        steps_log.truncate(state.step)?;
        epochs_log.truncate(state.epoch as u64)?;
        eprintln!(
            "resuming {} after epoch {} (step {})",
            run.display(),
            state.epoch,
            state.step
        );
    } else {
        steps_log.remove()?;
        epochs_log.remove()?;
    }
    Ok(write_atomic(config_path, &json)?)
}

/// What one epoch of training did.
#[derive(Default)]
struct EpochStats {
    /// Sum of the losses of the steps taken.
    loss_sum: f64,
    /// Steps taken.
    steps: usize,
    /// Batches without a valid pixel (no step).
    empty: usize,
    /// Steps skipped for a non-finite loss or gradient (with `skip_nonfinite`).
    nonfinite: usize,
    /// Samples that could not be read (with `skip_bad`).
    unreadable: usize,
    /// The `steps.csv` rows of the steps taken (in this process).
    rows: Vec<String>,
    /// Where a stop ([`stop_flag`]) ended the epoch early.
    stopped_at: Option<EpochProgress>,
}

/// The checkpoint of a run stopped inside epoch `state.epoch + 1` ([`stop_flag`]): the steps
/// taken logged, the model and optimiser saved with where the epoch stands; the error to
/// return says how to go on.
fn stop(
    cfg: &ExperimentConfig,
    run: &Path,
    net: &DepthNet,
    optim: &ModuleOptimizer,
    state: &mut TrainState,
    stats: &EpochStats,
    progress: EpochProgress,
) -> TrainError {
    let saved = RunLog::steps(run).append(&stats.rows).and_then(|()| {
        state.in_epoch = Some(progress);
        save_checkpoint(cfg, run, net, optim, state, state.epoch + 1)
    });
    match saved {
        Ok(path) => TrainError::Stopped {
            path,
            epoch: state.epoch + 1,
            batch: progress.batches,
            step: state.step,
        },
        Err(e) => e,
    }
}

/// Save a checkpoint of `state` (after `epoch`'s steps), refusing a non-finite model.
fn save_checkpoint(
    cfg: &ExperimentConfig,
    run: &Path,
    net: &DepthNet,
    optim: &ModuleOptimizer,
    state: &TrainState,
    epoch: usize,
) -> Result<PathBuf> {
    if !module_is_finite(&net.valid()) {
        return Err(TrainError::NonFiniteModel {
            path: checkpoints_dir(run),
            epoch,
        });
    }
    save_run_checkpoint(run, net, optim, state, cfg.keep_checkpoints)
}

impl EpochStats {
    /// The mean loss of the steps taken (NaN without any).
    fn mean_loss(&self) -> f64 {
        if self.steps > 0 {
            self.loss_sum / self.steps as f64
        } else {
            f64::NAN
        }
    }

    /// Where the epoch stands after `batches` batches.
    fn progress(&self, batches: usize) -> EpochProgress {
        EpochProgress {
            batches,
            loss_sum: self.loss_sum,
            steps: self.steps,
            empty: self.empty,
            nonfinite: self.nonfinite,
        }
    }

    /// Batches and samples passed over.
    fn skipped(&self) -> usize {
        self.empty + self.unreadable + self.nonfinite
    }
}

/// One epoch of optimiser steps at learning rate `lr`; a non-finite loss or gradient stops the
/// run (or, with `skip_nonfinite`, skips the step).
fn train_epoch(
    mut net: DepthNet,
    optim: &mut ModuleOptimizer,
    state: &mut TrainState,
    (loader, devices): (&Loader, &[Device]),
    (epoch, lr): (usize, f64),
    cfg: &ExperimentConfig,
    estimate: &mut Estimate,
) -> Result<(DepthNet, EpochStats)> {
    // A run stopped inside this epoch goes on from its batch, with its sums.
    let from = state.in_epoch.take().unwrap_or_default();
    let mut progress = Progress::new(
        &format!("epoch {epoch}/{}", cfg.epochs),
        loader.len().saturating_sub(from.batches) as u64,
    );
    let mut stats = EpochStats {
        loss_sum: from.loss_sum,
        steps: from.steps,
        empty: from.empty,
        nonfinite: from.nonfinite,
        ..EpochStats::default()
    };
    let mut batches = loader.epoch(epoch);
    for (k, batch) in (&mut batches).enumerate().skip(from.batches) {
        if stop_requested() {
            stats.stopped_at = Some(stats.progress(k));
            progress.println("stopping: writing a checkpoint of where the run is");
            break;
        }
        let batch = batch?;
        let Some(loss) = ShardedLoss::new(&net, &batch, devices) else {
            stats.empty += 1; // no valid pixel: no step (the reference's `losses.py::BerhuLoss` would crash here)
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
                stats.nonfinite += 1;
                progress.println(&format!("skipped: {e}"));
                progress.inc("non-finite step skipped");
                continue;
            }
            Err(e) => return Err(e),
        };
        net = optim.step(lr, net, grads);
        state.step += 1;
        stats.loss_sum += value;
        stats.steps += 1;
        stats
            .rows
            .push(RunLog::step_row(state.step, epoch, value, lr));
        progress.inc(&format!("loss {value:.4}"));
        if let Some(line) = estimate.step_done() {
            progress.println(&line);
        }
    }
    stats.unreadable = batches.skipped();
    progress.finish(&format!("mean loss {:.4}", stats.mean_loss()));
    Ok((net, stats))
}

/// After an epoch's steps: the logs, validation, the best model, the figure and (every
/// `save_every` epochs and after the last) a checkpoint. Returns the validation metrics.
#[allow(clippy::too_many_arguments)]
fn end_epoch(
    cfg: &ExperimentConfig,
    run: &Path,
    net: &DepthNet,
    optim: &ModuleOptimizer,
    state: &mut TrainState,
    val_loader: &Loader,
    (epoch, lr): (usize, f64),
    stats: &EpochStats,
) -> Result<DepthMetrics> {
    let train_loss = stats.mean_loss();
    if stats.skipped() > 0 {
        eprintln!(
            "epoch {epoch}: skipped {} batches without valid depth, {} with a non-finite loss or \
             gradient, and {} unreadable samples",
            stats.empty, stats.nonfinite, stats.unreadable
        );
    }
    RunLog::steps(run).append(&stats.rows)?;
    let m = validate(&net.valid(), val_loader, run, epoch, cfg.pictures)?;
    let row = RunLog::epoch_row(
        epoch,
        state.step,
        Some((train_loss, lr)),
        &m,
        stats.skipped(),
    );
    RunLog::epochs(run).append(&[row])?;
    eprintln!(
        "epoch {epoch}: train loss {train_loss:.4}, validation AbsRel {:.4}, δ1 {:.4}",
        m.abs_rel, m.a1
    );
    state.epoch = epoch;
    // A NaN AbsRel is never best (and `x < NaN` never replaces it).
    if m.abs_rel.is_finite() && state.best.is_none_or(|(b, _)| m.abs_rel < b) {
        state.best = Some((m.abs_rel, epoch));
        save_best(run, cfg, net, epoch)?;
    }
    write_figure(run, cfg)?;
    if epoch % cfg.save_every == 0 || epoch == cfg.epochs {
        save_checkpoint(cfg, run, net, optim, state, epoch)?;
    }
    Ok(m)
}

/// The run directory that `path` (a run directory, or a file or folder inside one such as
/// `best/model.bpk` or `checkpoints/epoch-0003/model.bpk`) belongs to: the nearest folder,
/// `path` itself or up to three levels above it, holding a `config.json`.
pub fn run_of(path: &Path) -> Option<PathBuf> {
    path.ancestors()
        .take(4)
        .find(|dir| dir.is_dir() && dir.join("config.json").is_file())
        .map(Path::to_path_buf)
}
