//! A run's CSV logs: `steps.csv` (one row per optimiser step) and `epochs.csv` (one row per
//! validation, the nine metrics under [`DepthMetrics::COLUMNS`]). Every change rewrites the file
//! atomically; a row a crash tore (no newline, or too few columns) is dropped on the next read,
//! so a resumed run appends to complete rows only.

use std::path::{Path, PathBuf};

use crate::error::{Result, io_error};
use crate::metrics::DepthMetrics;
use pano_data::io::write_atomic;

/// One CSV log of a run folder.
pub struct RunLog {
    path: PathBuf,
    header: String,
}

impl RunLog {
    /// `RUN/steps.csv`: `step,epoch,loss,lr`.
    pub fn steps(run: &Path) -> Self {
        Self {
            path: run.join("steps.csv"),
            header: "step,epoch,loss,lr".into(),
        }
    }

    /// `RUN/loss_parts.csv`: `step,supervised,pseudo`, the two parts of a step's loss in a run
    /// with pseudo-labels (`pano_train::distill`; the pseudo part unweighted).
    pub fn parts(run: &Path) -> Self {
        Self {
            path: run.join("loss_parts.csv"),
            header: "step,supervised,pseudo".into(),
        }
    }

    /// The row of one step's loss parts.
    pub fn parts_row(step: u64, (supervised, pseudo): (f64, f64)) -> String {
        format!("{step},{supervised:.6},{pseudo:.6}")
    }

    /// `RUN/epochs.csv`: `epoch,step,train_loss,lr`, the metrics, `skipped`.
    pub fn epochs(run: &Path) -> Self {
        Self {
            path: run.join("epochs.csv"),
            header: format!(
                "epoch,step,train_loss,lr,{},skipped",
                DepthMetrics::COLUMNS.join(",")
            ),
        }
    }

    /// The row of one optimiser step.
    pub fn step_row(step: u64, epoch: usize, loss: f64, lr: f64) -> String {
        format!("{step},{epoch},{loss:.6},{lr:e}")
    }

    /// The row of the validation after `epoch` (`None` for the loss and learning rate of the
    /// validation before training, written empty).
    pub fn epoch_row(
        epoch: usize,
        step: u64,
        train: Option<(f64, f64)>,
        metrics: &DepthMetrics,
        skipped: usize,
    ) -> String {
        let values = metrics.values().map(|v| format!("{v:.6}")).join(",");
        let (loss, lr) = train.map_or((String::new(), String::new()), |(loss, lr)| {
            (format!("{loss:.6}"), format!("{lr:e}"))
        });
        format!("{epoch},{step},{loss},{lr},{values},{skipped}")
    }

    /// The complete data rows: ending in a newline and with as many columns as the header.
    fn rows(&self) -> Result<Vec<String>> {
        if !self.path.exists() {
            return Ok(Vec::new());
        }
        let text = std::fs::read_to_string(&self.path).map_err(io_error(&self.path))?;
        let columns = self.header.split(',').count();
        Ok(text
            .split_inclusive('\n')
            .skip(1)
            .filter(|l| l.ends_with('\n') && l.trim_end().split(',').count() == columns)
            .map(|l| l.trim_end().to_string())
            .collect())
    }

    /// Write the header and `rows`, atomically.
    fn write(&self, rows: &[String]) -> Result<()> {
        let mut text = self.header.clone();
        text.push('\n');
        for row in rows {
            text.push_str(row);
            text.push('\n');
        }
        Ok(write_atomic(&self.path, text.as_bytes())?)
    }

    /// Add `rows` (the file is created if new).
    pub fn append(&self, rows: &[String]) -> Result<()> {
        let mut all = self.rows()?;
        all.extend_from_slice(rows);
        self.write(&all)
    }

    /// Keep the complete rows whose first column is at most `last` (drop what a crash left after
    /// the checkpoint a run resumes from, and a torn last row).
    pub fn truncate(&self, last: u64) -> Result<()> {
        if !self.path.exists() {
            return Ok(());
        }
        let kept: Vec<String> = self
            .rows()?
            .into_iter()
            .filter(|l| {
                l.split(',')
                    .next()
                    .and_then(|v| v.parse::<u64>().ok())
                    .is_some_and(|v| v <= last)
            })
            .collect();
        self.write(&kept)
    }

    /// Delete the file if it is there (the logs of a failed start are not the new run's).
    pub fn remove(&self) -> Result<()> {
        if self.path.exists() {
            std::fs::remove_file(&self.path).map_err(io_error(&self.path))?;
        }
        Ok(())
    }

    /// `(x, y)` of the columns named `x` and `y` in every complete row where both are numbers.
    pub fn points(&self, x: &str, y: &str) -> Result<Vec<(f64, f64)>> {
        let column = |name: &str| {
            self.header
                .split(',')
                .position(|c| c == name)
                .unwrap_or_else(|| panic!("{} has no column {name}", self.path.display()))
        };
        let (x, y) = (column(x), column(y));
        Ok(self
            .rows()?
            .iter()
            .filter_map(|l| {
                let cols: Vec<&str> = l.split(',').collect();
                Some((cols.get(x)?.parse().ok()?, cols.get(y)?.parse().ok()?))
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_testkit::temp_dir;

    #[test]
    fn headers_are_the_on_disk_format() {
        let run = Path::new("r");
        // Written out by hand: existing runs resume only if these never change.
        assert_eq!(RunLog::steps(run).header, "step,epoch,loss,lr");
        assert_eq!(
            RunLog::epochs(run).header,
            "epoch,step,train_loss,lr,MAE,AbsRel,SqRel,RMSE,RMSElog,log10,a1,a2,a3,skipped"
        );
        let m = DepthMetrics {
            abs_rel: 0.5,
            ..DepthMetrics::default()
        };
        assert_eq!(
            RunLog::epoch_row(0, 0, None, &m, 0),
            "0,0,,,0.000000,0.500000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,\
             0.000000,0"
        );
        assert_eq!(RunLog::step_row(3, 1, 0.25, 1e-4), "3,1,0.250000,1e-4");
    }

    #[test]
    fn torn_rows_are_dropped_and_columns_found_by_name() {
        let dir = temp_dir("runlog");
        let log = RunLog::steps(dir.path());
        std::fs::write(
            dir.path().join("steps.csv"),
            "step,epoch,loss,lr\n1,1,0.5,1e-3\n2,1,0.4,1e-3\n3,1,0.",
        )
        .unwrap();
        assert_eq!(
            log.points("step", "loss").unwrap(),
            [(1.0, 0.5), (2.0, 0.4)]
        );
        log.truncate(1).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.path().join("steps.csv")).unwrap(),
            "step,epoch,loss,lr\n1,1,0.5,1e-3\n"
        );
        log.append(&[RunLog::step_row(2, 1, 0.3, 1e-3)]).unwrap();
        assert_eq!(
            log.points("step", "loss").unwrap(),
            [(1.0, 0.5), (2.0, 0.3)]
        );
    }
}
