//! Evaluation: the reference's metrics of a network over a loader, and the validation pass of a
//! training run with its pictures.

use std::path::Path;

use pano_data::{Batch, Loader};
use pano_model::DepthNet;

use crate::error::{Result, TrainError};
use crate::metrics::{DepthMetrics, MetricMean};
use crate::protocol::Protocol;
use crate::reporter::Reporter;
use crate::samples::save_batch_pictures;
use pano_model::seam::HalfTurn;

/// The mean per-image metrics of `net` on every batch of `loader`, calling `each` with every
/// batch and its prediction read back to the host (`b·h·w` metres, for pictures). `net` and
/// `loader` share a device without autodiff. Only the prediction comes back from the device:
/// ground truth and mask are the batch's host copies. With `roll`, each prediction is the blend
/// of the panorama's and its half turn's ([`HalfTurn`]). The progress goes to `report`.
pub fn evaluate(
    net: &DepthNet,
    loader: &Loader,
    roll: bool,
    report: &dyn Reporter,
    mut each: impl FnMut(usize, &Batch, &[f32]) -> Result<()>,
) -> Result<MetricMean> {
    let mut mean = MetricMean::default();
    let mut progress = report.progress("eval", loader.len() as u64);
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

pub(crate) fn validate(
    net: &DepthNet,
    val: &Loader,
    run: &Path,
    epoch: usize,
    pictures: usize,
    report: &dyn Reporter,
) -> Result<DepthMetrics> {
    let samples = run.join("samples");
    let mut left = pictures;
    let mean = evaluate(net, val, false, report, |k, batch, pred| {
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
