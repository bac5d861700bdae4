//! What a run tells while it trains: the header before the first step, the estimate of the time
//! left, and the training figure.

use std::path::Path;

use burn::prelude::*;
use pano_data::io::write_through;
use pano_data::{DatasetKind, Loader};

use crate::config::ExperimentConfig;
use crate::error::Result;
use crate::plot::{TrainingCurves, training_figure};
use crate::runlog::RunLog;

/// The name of a device's backend as `--backend` spells it (`flex`, `ndarray`, `wgpu`,
/// `cuda`), from its dispatch variant (a GPU's is `Cube(<runtime>(...))`).
fn backend_name(device: &Device) -> String {
    let dispatch = format!("{:?}", device.clone().without_autodiff().as_dispatch());
    dispatch
        .split(|c: char| !c.is_alphanumeric())
        .find(|word| !word.is_empty() && *word != "Cube")
        .unwrap_or("?")
        .to_lowercase()
}

/// `n` and `noun`, plural when `n` is not 1.
fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// What a run is about to do, before its first (long) step: network, data, schedule, backend,
/// run folder.
pub(crate) fn header(
    cfg: &ExperimentConfig,
    run: &Path,
    train: &Loader,
    val: &Loader,
    devices: &[Device],
    done: usize,
) -> String {
    let steps = train.len();
    let resumed = if done > 0 {
        format!(", resuming after epoch {done}")
    } else {
        String::new()
    };
    format!(
        "pano train  {}\n  data      {} training and {} validation panoramas{}\n  schedule  \
         {} × {} = {}{resumed}; validation before training and after each epoch\n  backend   {}\n  run       {} ({FIGURE}, samples/, best/model.bpk)\n  \
         time      estimated after the first steps",
        cfg.summary(),
        train.dataset().len(),
        val.dataset().len(),
        if cfg.data.dataset == DatasetKind::Synthetic {
            " (rendered on the fly)"
        } else {
            ""
        },
        count(cfg.epochs, "epoch"),
        count(steps, "step"),
        count(cfg.epochs * steps, "step"),
        match devices.len() {
            1 => backend_name(&devices[0]),
            n => format!(
                "{} × {n} devices (each batch split across them)",
                backend_name(&devices[0])
            ),
        },
        run.display(),
    )
}

/// The remaining time of a run, printed once from the first timed training steps.
pub(crate) struct Estimate {
    /// Steps left when timing starts.
    steps_left: usize,
    /// Validation passes left (one per epoch still to train).
    validations_left: usize,
    /// Seconds of one validation pass, when one ran in this process.
    pub(crate) validation: Option<f64>,
    /// Steps timed so far, and when the timing started (after the first step, which pays for
    /// allocations).
    timed: usize,
    since: Option<std::time::Instant>,
}

/// Steps timed for the estimate (after the first one).
const TIMED_STEPS: usize = 3;

impl Estimate {
    pub(crate) fn new(cfg: &ExperimentConfig, done_epochs: usize, steps_per_epoch: usize) -> Self {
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
    pub(crate) fn step_done(&mut self) -> Option<String> {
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

/// Refresh `training.png` from the run's CSV files (through a temporary file and a rename).
pub(crate) fn write_figure(run: &Path, cfg: &ExperimentConfig) -> Result<()> {
    let (steps, epochs) = (RunLog::steps(run), RunLog::epochs(run));
    let step_loss = steps.points("step", "loss")?;
    let epoch_loss = epochs.points("step", "train_loss")?;
    let abs_rel = epochs.points("step", "AbsRel")?;
    let parts = RunLog::parts(run);
    let (labelled, pseudo) = (
        parts.points("step", "supervised")?,
        parts.points("step", "pseudo")?,
    );
    let name = run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let title = format!("run {name}: {}", cfg.summary());
    let curves = TrainingCurves {
        step_loss: &step_loss,
        epoch_loss: &epoch_loss,
        abs_rel: &abs_rel,
        parts: [&labelled, &pseudo],
    };
    let figure = training_figure(&title, curves, 1000, 640);
    Ok(write_through(&run.join(FIGURE), |tmp| {
        pano_data::io::write_rgb(tmp, &figure)
    })?)
}

/// The training figure in a run directory.
pub const FIGURE: &str = "training.png";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_spells_the_backend_as_its_flag_and_counts_in_words() {
        assert_eq!(backend_name(&Device::flex()), "flex");
        assert_eq!(backend_name(&Device::flex().autodiff()), "flex");
        assert_eq!(count(1, "step"), "1 step");
        assert_eq!(count(100, "epoch"), "100 epochs");
        assert_eq!(count(0, "step"), "0 steps");
    }
}
