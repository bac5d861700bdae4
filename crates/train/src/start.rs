//! The start of a run: its configuration (fresh or resumed), the checks before anything is
//! written, the network and optimiser it starts from, and the first change to its folder.

use std::path::Path;

use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use pano_data::Loader;
use pano_data::io::write_atomic;
use pano_model::DepthNet;
use pano_model::weights::{Encoders, load_imagenet};

use crate::checkpoint::{TrainState, checkpoints_dir, latest_checkpoint, load_run_checkpoint};
use crate::config::ExperimentConfig;
use crate::error::{Result, TrainError};
use crate::reporter::Reporter;
use crate::runlog::RunLog;

/// Whether a run folder holds a run that can go on: a complete checkpoint. A folder without
/// one (`config.json` and logs, perhaps `best/` and a half-written checkpoint) is a start that
/// failed before its first checkpoint was written (killed, or the disk full), which only a
/// fresh start can continue; it says so when that replaces a best model.
pub(crate) fn holds_progress(run: &Path, report: &dyn Reporter) -> Result<bool> {
    if latest_checkpoint(run, report)?.is_some() {
        return Ok(true);
    }
    let best = run.join("best").join("model.bpk");
    if best.exists() {
        report.line(&format!(
            "{}: holds no complete checkpoint (its first one was never written), so it cannot \
             be resumed: starting it again; {} is replaced after the first epoch",
            run.display(),
            best.display()
        ));
    }
    Ok(false)
}

/// The configuration to train, validated: `cfg` for a fresh start (refusing a folder that
/// holds a run), or on resume the run's `config.json` with the safe changes of `cfg`.
pub(crate) fn run_config(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    config_path: &Path,
    source_name: &str,
    report: &dyn Reporter,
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
        if config_path.exists() && holds_progress(run, report)? {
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
pub(crate) fn starting_point(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    device: &Device,
    source_name: &str,
    report: &dyn Reporter,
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
    let ckpt = latest_checkpoint(run, report)?.ok_or_else(|| TrainError::NoCheckpoint {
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

/// Remove what processes stopped while writing in `run` left: half-written checkpoints and the
/// temporary files of the folders a run writes, saying so to `report`.
pub(crate) fn remove_leftovers(run: &Path, report: &dyn Reporter) -> Result<()> {
    crate::checkpoint::remove_partial_checkpoints(run, report)?;
    for dir in [
        run.to_path_buf(),
        run.join("best"),
        run.join("samples"),
        checkpoints_dir(run),
    ] {
        if let Some(notice) = pano_data::io::remove_stale_temps(&dir)?.notice() {
            report.line(&notice);
        }
    }
    Ok(())
}

/// Refuse a training split with fewer samples than one batch.
pub(crate) fn check_one_batch(cfg: &ExperimentConfig, train: &Loader) -> Result<()> {
    if train.is_empty() {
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
    Ok(())
}

/// Refuse a batch that cannot give each of `devices` a sample.
pub(crate) fn check_split(cfg: &ExperimentConfig, devices: usize, source_name: &str) -> Result<()> {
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

/// The first change to the run folder: on resume the logs cut back to the checkpoint, on a
/// fresh start the logs of a failed start removed; then `config.json` written.
pub(crate) fn prepare_folder(
    cfg: &ExperimentConfig,
    run: &Path,
    resume: bool,
    state: &TrainState,
    config_path: &Path,
    report: &dyn Reporter,
) -> Result<()> {
    let json = serde_json::to_vec_pretty(cfg).expect("config serialises");
    let (steps_log, epochs_log) = (RunLog::steps(run), RunLog::epochs(run));
    let parts_log = RunLog::parts(run);
    if resume {
        steps_log.truncate(state.step)?;
        parts_log.truncate(state.step)?;
        epochs_log.truncate(state.epoch as u64)?;
        report.line(&format!(
            "resuming {} after epoch {} (step {})",
            run.display(),
            state.epoch,
            state.step
        ));
    } else {
        steps_log.remove()?;
        parts_log.remove()?;
        epochs_log.remove()?;
    }
    Ok(write_atomic(config_path, &json)?)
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
