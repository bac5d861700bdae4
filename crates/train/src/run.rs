//! The training loop.
//!
//! [`train`] validates before the first epoch and after each one, writes the per-step loss and
//! per-epoch metrics as CSV, refreshes the figure `training.png` and a few validation pictures,
//! keeps `best/model.bpk` by validation AbsRel, and writes a complete checkpoint every
//! `save_every` epochs and after the last. Resuming continues exactly: an epoch's data order and
//! augmentation depend only on (seed, epoch), and a checkpoint holds the model, Adam's state and
//! the step count. The start ([`crate::start`]), one epoch ([`crate::epoch`]), the sharded step
//! ([`crate::shard`]), the evaluation ([`crate::evaluate`]) and what a run prints and draws
//! ([`crate::report`]) live beside this file.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use pano_data::{CubeStrip, Split};

use crate::checkpoint::RunLock;
use crate::config::ExperimentConfig;
use crate::distill::pseudo_feed;
use crate::epoch::{end_epoch, stop, train_epoch, validate_first};
use crate::error::Result;
use crate::loaders::loader;
use crate::metrics::DepthMetrics;
use crate::report::{Estimate, header};
use crate::reporter::{Quiet, Reporter};
use crate::start::{
    check_one_batch, check_split, prepare_folder, remove_leftovers, run_config, starting_point,
};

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

/// The flag that asks [`train`] to stop: set (by the binary's Ctrl-C and SIGTERM handlers),
/// the run finishes its current step, writes a checkpoint of where it is inside the epoch and
/// returns [`crate::TrainError::Stopped`]; `--resume` then goes on exactly as if it had not stopped.
pub fn stop_flag() -> &'static std::sync::Arc<std::sync::atomic::AtomicBool> {
    static FLAG: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
        std::sync::OnceLock::new();
    FLAG.get_or_init(Default::default)
}

/// Whether a stop was asked for ([`stop_flag`]).
pub(crate) fn stop_requested() -> bool {
    stop_flag().load(std::sync::atomic::Ordering::Relaxed)
}

/// Train `cfg` in the run directory `run`, or with `resume`, continue the run in `run` from its
/// newest checkpoint.
///
/// The folder is claimed ([`RunLock`]) for the whole run. A fresh start refuses a folder that
/// holds progress ([`crate::start::holds_progress`]) but takes over one left by a failed start; everything
/// that can fail before training (every config value, the model, the pretrained weights, the
/// data, the batch size) is checked before `config.json` is written, and the leftovers of a
/// process stopped while writing (half-written checkpoints, temporary files) are removed. On resume, `cfg` is compared with the run's
/// `config.json` ([`ExperimentConfig::resumed_with`]: safe changes apply and are saved, the
/// others are refused), and the pretrained weights are not read again.
///
/// `devices[0]` is the main device: it holds the network, the optimiser and the validation
/// passes; every training batch is split across all of `devices` ([`crate::shard::ShardedLoss`]).
///
/// Nothing is reported ([`Quiet`]); [`train_with`] sends the header, the progress and each
/// epoch's results to a [`Reporter`].
pub fn train(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    devices: &[Device],
) -> Result<TrainSummary> {
    train_with(cfg, run, resume, devices, CubeStrip::default(), &Quiet)
}

/// [`train`], with the cube strip computed where `cube_strip` says (the binary chooses
/// [`CubeStrip::Device`] on a GPU backend), telling `report` what the run does as it goes.
pub fn train_with(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    devices: &[Device],
    cube_strip: CubeStrip,
    report: &dyn Reporter,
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
    let cfg = run_config(cfg, run, resume, &config_path, &source_name, report)?;
    remove_leftovers(run, report)?;
    let device = devices.first().expect("at least one device");
    let ad: Vec<Device> = devices.iter().map(|d| d.clone().autodiff()).collect();
    check_split(&cfg, devices.len(), &source_name)?;
    let (mut net, mut optim, mut state) =
        starting_point(&cfg, run, resume, &ad[0], &source_name, report)?;
    let train_loader = loader(&cfg, Split::Train, &ad[0], cube_strip)?;
    let val_loader = loader(&cfg, Split::Val, device, cube_strip)?;
    check_one_batch(&cfg, &train_loader)?;
    let pseudo = pseudo_feed(&cfg, &ad, &source_name)?;
    // Nothing failed: now the folder's files change.
    prepare_folder(&cfg, run, resume, &state, &config_path, report)?;
    report.line(&header(
        &cfg,
        run,
        &train_loader,
        &val_loader,
        devices,
        state.epoch,
    ));
    let mut estimate = Estimate::new(&cfg, state.epoch, train_loader.len());
    let initial = if state.epoch == 0 && state.in_epoch.is_none() {
        Some(validate_first(
            &net,
            &val_loader,
            run,
            &cfg,
            &mut estimate,
            report,
        )?)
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
            (&train_loader, &ad, pseudo.as_ref()),
            (epoch, lr),
            &cfg,
            &mut estimate,
            report,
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
            report,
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

/// The run directory that `path` (a run directory, or a file or folder inside one such as
/// `best/model.bpk` or `checkpoints/epoch-0003/model.bpk`) belongs to: the nearest folder,
/// `path` itself or up to three levels above it, holding a `config.json`.
pub fn run_of(path: &Path) -> Option<PathBuf> {
    path.ancestors()
        .take(4)
        .find(|dir| dir.is_dir() && dir.join("config.json").is_file())
        .map(Path::to_path_buf)
}
