//! One epoch of a run: the optimiser steps, then the logs, validation, the best model, the
//! figure and the checkpoints; and the checkpoint of a run stopped inside an epoch.

use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use pano_data::Loader;
use pano_data::io::write_through;
use pano_model::DepthNet;
use pano_model::finite::{grads_are_finite, module_is_finite};
use pano_model::weights::save_net;

use crate::checkpoint::{EpochProgress, TrainState, checkpoints_dir, save_run_checkpoint};
use crate::config::ExperimentConfig;
use crate::distill::{PseudoFeed, StepLoss};
use crate::error::{Result, TrainError};
use crate::evaluate::validate;
use crate::metrics::DepthMetrics;
use crate::report::{Estimate, write_figure};
use crate::reporter::Reporter;
use crate::run::stop_requested;
use crate::runlog::RunLog;

/// The validation before the first step (epoch 0), logged and timed for the estimate.
pub(crate) fn validate_first(
    net: &DepthNet,
    val: &Loader,
    run: &Path,
    cfg: &ExperimentConfig,
    estimate: &mut Estimate,
    report: &dyn Reporter,
) -> Result<DepthMetrics> {
    let start = std::time::Instant::now();
    let m = validate(&net.valid(), val, run, 0, cfg.pictures, report)?;
    estimate.validation = Some(start.elapsed().as_secs_f64());
    RunLog::epochs(run).append(&[RunLog::epoch_row(0, 0, None, &m, 0)])?;
    report.line(&format!("epoch 0: validation AbsRel {:.4}", m.abs_rel));
    Ok(m)
}

/// What one epoch of training did.
#[derive(Default)]
pub(crate) struct EpochStats {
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
    /// Their `loss_parts.csv` rows (runs with pseudo-labels).
    parts: Vec<String>,
    /// Where a stop ([`crate::run::stop_flag`]) ended the epoch early.
    pub(crate) stopped_at: Option<EpochProgress>,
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

    /// Append the steps' rows to the run's logs.
    fn append_logs(&self, run: &Path) -> Result<()> {
        RunLog::steps(run).append(&self.rows)?;
        if !self.parts.is_empty() {
            RunLog::parts(run).append(&self.parts)?;
        }
        Ok(())
    }

    /// Batches and samples passed over.
    pub(crate) fn skipped(&self) -> usize {
        self.empty + self.unreadable + self.nonfinite
    }
}

/// One epoch of optimiser steps at learning rate `lr`; a non-finite loss or gradient stops the
/// run (or, with `skip_nonfinite`, skips the step).
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_epoch(
    mut net: DepthNet,
    optim: &mut ModuleOptimizer,
    state: &mut TrainState,
    (loader, devices, pseudo): (&Loader, &[Device], Option<&PseudoFeed>),
    (epoch, lr): (usize, f64),
    cfg: &ExperimentConfig,
    estimate: &mut Estimate,
    report: &dyn Reporter,
) -> Result<(DepthNet, EpochStats)> {
    // A run stopped inside this epoch goes on from its batch, with its sums.
    let from = state.in_epoch.take().unwrap_or_default();
    let mut progress = report.progress(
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
            progress.line("stopping: writing a checkpoint of where the run is");
            break;
        }
        let batch = batch?;
        let Some(loss) = StepLoss::new(&net, &batch, devices, pseudo, (epoch, k))? else {
            stats.empty += 1; // no valid pixel: no step (the reference's `losses.py::BerhuLoss` would crash here)
            progress.inc("batch without valid depth skipped");
            continue;
        };
        let (value, loss_parts) = (loss.value(), loss.parts());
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
                progress.line(&format!("skipped: {e}"));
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
        if let Some(parts) = loss_parts {
            stats.parts.push(RunLog::parts_row(state.step, parts));
        }
        progress.inc(&format!("loss {value:.4}"));
        if let Some(line) = estimate.step_done() {
            progress.line(&line);
        }
    }
    stats.unreadable = batches.skipped();
    progress.finish(&format!("mean loss {:.4}", stats.mean_loss()));
    Ok((net, stats))
}

/// After an epoch's steps: the logs, validation, the best model, the figure and (every
/// `save_every` epochs and after the last) a checkpoint. Returns the validation metrics.
#[allow(clippy::too_many_arguments)]
pub(crate) fn end_epoch(
    cfg: &ExperimentConfig,
    run: &Path,
    net: &DepthNet,
    optim: &ModuleOptimizer,
    state: &mut TrainState,
    val_loader: &Loader,
    (epoch, lr): (usize, f64),
    stats: &EpochStats,
    report: &dyn Reporter,
) -> Result<DepthMetrics> {
    let train_loss = stats.mean_loss();
    if stats.skipped() > 0 {
        report.line(&format!(
            "epoch {epoch}: skipped {} batches without valid depth, {} with a non-finite loss or \
             gradient, and {} unreadable samples",
            stats.empty, stats.nonfinite, stats.unreadable
        ));
    }
    stats.append_logs(run)?;
    let m = validate(&net.valid(), val_loader, run, epoch, cfg.pictures, report)?;
    let row = RunLog::epoch_row(
        epoch,
        state.step,
        Some((train_loss, lr)),
        &m,
        stats.skipped(),
    );
    RunLog::epochs(run).append(&[row])?;
    report.line(&format!(
        "epoch {epoch}: train loss {train_loss:.4}, validation AbsRel {:.4}, δ1 {:.4}",
        m.abs_rel, m.a1
    ));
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

/// The checkpoint of a run stopped inside epoch `state.epoch + 1` ([`crate::run::stop_flag`]): the steps
/// taken logged, the model and optimiser saved with where the epoch stands; the error to
/// return says how to go on.
pub(crate) fn stop(
    cfg: &ExperimentConfig,
    run: &Path,
    net: &DepthNet,
    optim: &ModuleOptimizer,
    state: &mut TrainState,
    stats: &EpochStats,
    progress: EpochProgress,
) -> TrainError {
    let saved = stats.append_logs(run).and_then(|()| {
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
