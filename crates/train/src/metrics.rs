//! The reference's nine depth metrics (UniFuse `metrics.py::compute_depth_metrics`), per image, and
//! their average.

use serde::{Deserialize, Serialize};

/// Depths are clamped to `[MIN_DEPTH, MAX_DEPTH]` metres before the metrics, as the reference does.
pub const MIN_DEPTH: f64 = 0.1;

/// The nine metrics of one image (or their mean over images), in the reference's printed order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DepthMetrics {
    /// Mean absolute error, metres (`abs_`).
    pub mae: f64,
    /// Mean `|gt − pred| / gt`.
    pub abs_rel: f64,
    /// Mean `(gt − pred)² / gt`.
    pub sq_rel: f64,
    /// Root mean squared error, metres.
    pub rmse: f64,
    /// Root mean squared error of `log10` depths (the reference uses log10, not ln).
    pub rmse_log: f64,
    /// Mean `|log10(pred / gt)|`.
    pub log10: f64,
    /// Fraction with `max(gt/pred, pred/gt) < 1.25`.
    pub a1: f64,
    /// … `< 1.25²`.
    pub a2: f64,
    /// … `< 1.25³`.
    pub a3: f64,
}

impl DepthMetrics {
    /// Column names, in the order of [`DepthMetrics::values`].
    pub const NAMES: [&'static str; 9] = [
        "MAE",
        "AbsRel",
        "SqRel",
        "RMSE",
        "RMSElog",
        "log10",
        "δ<1.25",
        "δ<1.25²",
        "δ<1.25³",
    ];

    /// The column names of the metrics in `epochs.csv`, in the order of [`DepthMetrics::values`]
    /// (ASCII: `a1` for `δ<1.25`, ...). Part of the on-disk format: runs resume by them.
    pub const COLUMNS: [&'static str; 9] = [
        "MAE", "AbsRel", "SqRel", "RMSE", "RMSElog", "log10", "a1", "a2", "a3",
    ];

    /// The values in the order of [`DepthMetrics::NAMES`].
    pub fn values(&self) -> [f64; 9] {
        [
            self.mae,
            self.abs_rel,
            self.sq_rel,
            self.rmse,
            self.rmse_log,
            self.log10,
            self.a1,
            self.a2,
            self.a3,
        ]
    }

    fn from_values(v: [f64; 9]) -> Self {
        let [mae, abs_rel, sq_rel, rmse, rmse_log, log10, a1, a2, a3] = v;
        Self {
            mae,
            abs_rel,
            sq_rel,
            rmse,
            rmse_log,
            log10,
            a1,
            a2,
            a3,
        }
    }

    /// The metrics of pairs `(gt, pred)` already clamped, each pixel weighing `weight` (the
    /// weighted mean of each per-pixel term; all weights 1 gives the reference's plain mean, to
    /// the bit). `None` if there is no pair or the weights sum to 0.
    pub fn of_pairs(gt: &[f64], pred: &[f64], weight: &[f64]) -> Option<Self> {
        assert!(
            gt.len() == pred.len() && gt.len() == weight.len(),
            "gt, pred and weight sizes differ"
        );
        let total: f64 = weight.iter().sum();
        if gt.is_empty() || total <= 0.0 {
            return None;
        }
        let mean = |f: &dyn Fn(f64, f64) -> f64| {
            gt.iter()
                .zip(pred)
                .zip(weight)
                .map(|((&g, &p), &w)| f(g, p) * w)
                .sum::<f64>()
                / total
        };
        let ratio = |g: f64, p: f64| (g / p).max(p / g);
        Some(Self {
            mae: mean(&|g, p| (g - p).abs()),
            abs_rel: mean(&|g, p| (g - p).abs() / g),
            sq_rel: mean(&|g, p| (g - p).powi(2) / g),
            rmse: mean(&|g, p| (g - p).powi(2)).sqrt(),
            rmse_log: mean(&|g, p| (g.log10() - p.log10()).powi(2)).sqrt(),
            log10: mean(&|g, p| (p / g).log10().abs()),
            a1: mean(&|g, p| f64::from(ratio(g, p) < 1.25)),
            a2: mean(&|g, p| f64::from(ratio(g, p) < 1.25f64.powi(2))),
            a3: mean(&|g, p| f64::from(ratio(g, p) < 1.25f64.powi(3))),
        })
    }
}

/// The reference's `x[x < 0.1] = 0.1`: unlike `max`, a NaN stays NaN (and shows in the metrics).
pub(crate) fn clamp_depth(x: f64) -> f64 {
    if x < MIN_DEPTH { MIN_DEPTH } else { x }
}

/// The mean of per-image metrics: every image weighs the same, whatever its number of valid
/// pixels (the reference's `evaluate.py` protocol, so numbers compare with published ones).
#[derive(Clone, Debug, Default)]
pub struct MetricMean {
    sum: [f64; 9],
    images: usize,
}

impl MetricMean {
    /// Add one image's metrics.
    pub fn add(&mut self, m: &DepthMetrics) {
        for (s, v) in self.sum.iter_mut().zip(m.values()) {
            *s += v;
        }
        self.images += 1;
    }

    /// Images added so far.
    pub fn images(&self) -> usize {
        self.images
    }

    /// The mean, or `None` before the first image.
    pub fn mean(&self) -> Option<DepthMetrics> {
        (self.images > 0)
            .then(|| DepthMetrics::from_values(self.sum.map(|s| s / self.images as f64)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Protocol;

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    /// A 2×2 image worked by hand: gt = [1, 2, 4, 0 (invalid)], pred = [2, 2, 3, 5].
    #[test]
    fn hand_computed_example() {
        let m = Protocol::UNIFUSE
            .metrics(
                &[1.0, 2.0, 4.0, 0.0],
                &[2.0, 2.0, 3.0, 5.0],
                &[1.0, 1.0, 1.0, 0.0],
            )
            .unwrap();
        close(m.mae, (1.0 + 0.0 + 1.0) / 3.0);
        close(m.abs_rel, (1.0 + 0.0 + 0.25) / 3.0);
        close(m.sq_rel, (1.0 + 0.0 + 0.25) / 3.0);
        close(m.rmse, (2.0f64 / 3.0).sqrt());
        let l = |x: f64| x.log10();
        close(
            m.rmse_log,
            ((l(2.0).powi(2) + l(4.0 / 3.0).powi(2)) / 3.0).sqrt(),
        );
        close(m.log10, (l(2.0) + l(4.0 / 3.0)) / 3.0);
        // ratios 2, 1, 4/3: below 1.25 only the middle one; below 1.5625 two; below 1.953 two.
        close(m.a1, 1.0 / 3.0);
        close(m.a2, 2.0 / 3.0);
        close(m.a3, 2.0 / 3.0);
    }

    #[test]
    fn clamps_are_the_references() {
        // gt 0.05 → 0.1 and pred 0.02 → 0.1: a perfect match after clamping; gt 10.5 (valid
        // by mask here) → 10.
        let m = Protocol::UNIFUSE
            .metrics(&[0.05, 10.5], &[0.02, 10.0], &[1.0, 1.0])
            .unwrap();
        close(m.mae, 0.0);
        close(m.a1, 1.0);
    }

    #[test]
    fn per_image_mean_differs_from_pooling() {
        // Image A: 1 pixel, error 1 m. Image B: 3 pixels, error 0.
        let a = Protocol::UNIFUSE.metrics(&[2.0], &[3.0], &[1.0]).unwrap();
        let b = Protocol::UNIFUSE
            .metrics(&[2.0; 3], &[2.0; 3], &[1.0; 3])
            .unwrap();
        let mut mean = MetricMean::default();
        mean.add(&a);
        mean.add(&b);
        let per_image = mean.mean().unwrap();
        let pooled = Protocol::UNIFUSE
            .metrics(&[2.0; 4], &[3.0, 2.0, 2.0, 2.0], &[1.0; 4])
            .unwrap();
        close(per_image.mae, 0.5);
        close(pooled.mae, 0.25);
        close(per_image.rmse, 0.5);
        close(pooled.rmse, 0.5);
        close(per_image.a1, 0.5);
        close(pooled.a1, 0.75);
    }

    #[test]
    fn median_alignment_uses_lower_medians() {
        // gt medians: lower of [1, 2, 3, 4] is 2; pred [2, 4, 6, 8] lower median 4 → scale 0.5:
        // a perfect fit after alignment.
        let gt = [1.0, 2.0, 3.0, 4.0];
        let m = Protocol::MEDIAN
            .metrics(&gt, &[2.0, 4.0, 6.0, 8.0], &[1.0; 4])
            .unwrap();
        close(m.abs_rel, 0.0);
        let unaligned = Protocol::UNIFUSE
            .metrics(&gt, &[2.0, 4.0, 6.0, 8.0], &[1.0; 4])
            .unwrap();
        close(unaligned.abs_rel, 1.0);
    }

    #[test]
    fn a_nan_prediction_shows_as_nan() {
        let m = Protocol::UNIFUSE
            .metrics(&[1.0, 2.0], &[f32::NAN, 2.0], &[1.0, 1.0])
            .unwrap();
        assert!(m.abs_rel.is_nan() && m.rmse.is_nan());
    }

    #[test]
    fn no_valid_pixel_gives_none() {
        assert!(Protocol::UNIFUSE.metrics(&[1.0], &[1.0], &[0.0]).is_none());
        assert!(MetricMean::default().mean().is_none());
    }
}
