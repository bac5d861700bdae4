//! The evaluation protocols of 360° depth papers, each defined once here with its source: what is
//! done to a prediction before the nine metrics ([`DepthMetrics`]), how much each pixel weighs,
//! and the breakdowns (a pole band, the ±180° seam) with the seam-discontinuity figure.
//!
//! Every protocol reads the pixels where the ground truth is valid (the reference's `val_mask`,
//! `0 < gt ≤ 10`) and, per image:
//! 1. fits its alignment (if it has one) to the raw prediction against the ground truth clamped
//!    to `[0.1, 10]`, each pixel weighing its [`Weight`];
//! 2. applies the alignment to every pixel of the prediction;
//! 3. clamps as the reference does (`gt, pred < 0.1 → 0.1`, `gt > 10 → 10`) and caps at 10 m:
//!    the ground truth where `pred > 10` for `unifuse` (the reference's line, as written), the
//!    prediction itself for every other protocol.
//!
//! A fit before the clamps is what DA² does (`eval/utils/infer.py::run_evaluation`: align, then
//! `np.clip` to the dataset's depth range); it is also the only order in which a prediction in
//! other units (millimetres, a relative depth of 0…1) can be aligned at all.

use pano_data::Rng;
use pano_data::prediction::PredKind;
use pano_geometry::Erp;
use pano_geometry::depth::{MAX_DEPTH, mask_is_valid};
use serde::Serialize;

use crate::metrics::{DepthMetrics, clamp_depth};

/// How a protocol aligns a prediction to the ground truth, per image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fit {
    /// None: the prediction is taken in metres.
    None,
    /// `pred · median(gt) / median(pred)`, lower medians (`torch.median`; weighted: the
    /// smallest value whose cumulative weight reaches half the total).
    Median,
    /// Least-squares scale on depth: `s = Σ w·p·g / Σ w·p²`.
    Scale,
    /// Least-squares scale and shift on depth: `s·p + t`.
    Affine,
    /// Least-squares scale and shift on disparity: `1 / (s·(1/p) + t)`, the aligned disparity
    /// floored at `1/10` so the depth stays within 10 m.
    AffineDisparity,
}

/// Where the 10 m cap applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cap {
    /// `gt[pred > 10] = 10` (UniFuse `metrics.py::compute_depth_metrics` as written; the
    /// prediction itself stays uncapped).
    GtWherePredAbove,
    /// `pred[pred > 10] = 10`.
    Pred,
}

/// One named protocol.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Protocol {
    /// Its name on the command line and in `metrics.json`.
    pub name: &'static str,
    /// The alignment.
    pub fit: Fit,
    /// The 10 m cap.
    pub cap: Cap,
    /// Where it comes from.
    pub source: &'static str,
}

impl Protocol {
    /// The reference exactly: UniFuse (Jiang et al., RA-L 2021) `metrics.py::
    /// compute_depth_metrics` with `median_align` off, per image as its `evaluate.py`, with its
    /// `gt[pred > 10] = 10` (meant for `pred`). What `pano eval` computes by default.
    pub const UNIFUSE: Protocol = Protocol {
        name: "unifuse",
        fit: Fit::None,
        cap: Cap::GtWherePredAbove,
        source: "UniFuse metrics.py::compute_depth_metrics (median_align off), per image as \
                 evaluate.py; its line gt[pred > 10] = 10 kept as written",
    };
    /// [`Protocol::UNIFUSE`] with the cap on the prediction, as the reference meant.
    pub const UNIFUSE_FIXED: Protocol = Protocol {
        name: "unifuse-fixed",
        fit: Fit::None,
        cap: Cap::Pred,
        source: "UniFuse metrics.py::compute_depth_metrics with pred[pred > 10] = 10",
    };
    /// Per-image median scaling: the reference's `--median_align`, BiFuse's and HoHoNet's
    /// protocol, DA²'s default (`eval/utils/alignment.py::align_depth_median`, which takes
    /// numpy's mean of the two middle values where this takes the lower one, as `torch.median`).
    pub const MEDIAN: Protocol = Protocol {
        name: "median",
        fit: Fit::Median,
        cap: Cap::Pred,
        source: "per-image pred * median(gt)/median(pred) (lower medians, torch.median), as \
                 UniFuse --median_align, BiFuse, HoHoNet and DA2 eval/utils/alignment.py::\
                 align_depth_median; aligned before the clamps",
    };
    /// Per-image least-squares scale on depth.
    pub const LSQ_SCALE: Protocol = Protocol {
        name: "lsq-scale",
        fit: Fit::Scale,
        cap: Cap::Pred,
        source: "per-image least-squares scale on depth, s = sum(p*g)/sum(p*p)",
    };
    /// Per-image least-squares scale and shift on depth: DA²'s `least_square` alignment
    /// (`eval/utils/alignment.py::align_depth_least_square`).
    pub const AFFINE: Protocol = Protocol {
        name: "affine",
        fit: Fit::Affine,
        cap: Cap::Pred,
        source: "per-image least-squares scale and shift on depth, as DA2 eval/utils/\
                 alignment.py::align_depth_least_square",
    };
    /// Per-image least-squares scale and shift on disparity, then inverted: the protocol of
    /// relative (affine-invariant disparity) models, MiDaS (Ranftl et al., TPAMI 2022, Sec. 5)
    /// and the Depth Anything family after it.
    pub const AFFINE_DISPARITY: Protocol = Protocol {
        name: "affine-disparity",
        fit: Fit::AffineDisparity,
        cap: Cap::Pred,
        source: "per-image least-squares scale and shift on disparity 1/d, then inverted with \
                 the disparity floored at 1/10 m (MiDaS, Ranftl et al. TPAMI 2022, Sec. 5)",
    };

    /// Every protocol, in the order of the README's table.
    pub const ALL: [Protocol; 6] = [
        Protocol::UNIFUSE,
        Protocol::UNIFUSE_FIXED,
        Protocol::MEDIAN,
        Protocol::LSQ_SCALE,
        Protocol::AFFINE,
        Protocol::AFFINE_DISPARITY,
    ];

    /// The protocol of this name.
    pub fn by_name(name: &str) -> Option<Protocol> {
        Protocol::ALL.into_iter().find(|p| p.name == name)
    }

    /// The metrics of one image under this protocol, every pixel weighing the same, the
    /// prediction in metres. `None` if no pixel is valid.
    pub fn metrics(&self, gt: &[f32], pred: &[f32], mask: &[f32]) -> Option<DepthMetrics> {
        if gt.is_empty() {
            return None;
        }
        let view = ImageView {
            gt,
            pred,
            mask,
            erp: Erp::new(1, gt.len()),
        };
        let scoring = Scoring::default();
        self.score(&scoring, &view).map(|s| s.all)
    }

    /// The metrics of one image with its breakdowns and its seam figure. `None` if no pixel is
    /// valid.
    pub fn score(&self, scoring: &Scoring, image: &ImageView) -> Option<ImageScore> {
        let (erp, n) = (image.erp, image.gt.len());
        assert!(
            image.pred.len() == n && image.mask.len() == n && erp.height * erp.width == n,
            "gt, pred, mask and the {}×{} grid differ in size",
            erp.height,
            erp.width
        );
        let weights = scoring.weight.rows(erp);
        let weight = |i: usize| weights[i / erp.width];
        let valid: Vec<usize> = (0..n).filter(|&i| mask_is_valid(image.mask[i])).collect();
        if valid.is_empty() {
            return None;
        }
        let max = f64::from(MAX_DEPTH);
        let gt = |i: usize| clamp_depth(f64::from(image.gt[i])).min(max);
        let kind = scoring.pred_kind;
        let alignment = self.fit.estimate(
            &valid.iter().map(|&i| gt(i)).collect::<Vec<_>>(),
            &valid
                .iter()
                .map(|&i| kind.depth_of(image.pred[i]))
                .collect::<Vec<_>>(),
            &valid.iter().map(|&i| weight(i)).collect::<Vec<_>>(),
        );
        let evaluated: Vec<f64> = image
            .pred
            .iter()
            .map(|&p| self.finish(alignment.apply(self.fit, kind.depth_of(p))))
            .collect();
        let metrics_where = |keep: &dyn Fn(usize) -> bool| {
            let (mut g, mut p, mut w) = (Vec::new(), Vec::new(), Vec::new());
            for &i in valid.iter().filter(|&&i| keep(i)) {
                let quirk = self.cap == Cap::GtWherePredAbove && evaluated[i] > max;
                g.push(if quirk { max } else { gt(i) });
                p.push(evaluated[i]);
                w.push(weight(i));
            }
            DepthMetrics::of_pairs(&g, &p, &w)
        };
        let band = scoring.pole_band_deg.to_radians();
        let seam = std::f64::consts::PI * (1.0 - 2.0 * scoring.seam_fraction);
        Some(ImageScore {
            alignment,
            all: metrics_where(&|_| true)?,
            poles: metrics_where(&|i| erp.pixel_centre(i / erp.width, 0).lat.abs() > band),
            seam: metrics_where(&|i| erp.pixel_centre(0, i % erp.width).lon.abs() > seam),
            seam_jump: seam_jump(&evaluated, erp, &weights),
        })
    }

    /// Step 3 of the module's recipe on an aligned prediction: the low clamp, and the 10 m cap
    /// if it falls on the prediction (NaN stays NaN).
    fn finish(&self, p: f64) -> f64 {
        let max = f64::from(MAX_DEPTH);
        let p = clamp_depth(p);
        if self.cap == Cap::Pred && p > max {
            max
        } else {
            p
        }
    }
}

/// How much each pixel counts in an image's metrics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Weight {
    /// Every pixel the same (every paper's default).
    #[default]
    Uniform,
    /// Its solid angle ([`Erp::pixel_solid_angle`]: cos-latitude, the grid summing to 4π), so
    /// the poles, which ERP oversamples, count as much as they cover (Pano3D, Albanis et al.,
    /// CVPRW 2021).
    SolidAngle,
}

impl Weight {
    /// Both weightings.
    pub const ALL: [Weight; 2] = [Weight::Uniform, Weight::SolidAngle];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Weight::Uniform => "uniform",
            Weight::SolidAngle => "solid-angle",
        }
    }

    /// The weight of a pixel of each row.
    pub fn rows(self, erp: Erp) -> Vec<f64> {
        (0..erp.height)
            .map(|r| match self {
                Weight::Uniform => 1.0,
                Weight::SolidAngle => erp.pixel_solid_angle(r),
            })
            .collect()
    }
}

/// The settings shared by every protocol of one evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Scoring {
    /// Pixel weights.
    pub weight: Weight,
    /// What the predictions hold.
    pub pred_kind: PredKind,
    /// The pole band: pixels with |latitude| above this many degrees.
    pub pole_band_deg: f64,
    /// The seam band: the columns within this fraction of the width of ±180°, on each side.
    pub seam_fraction: f64,
}

impl Default for Scoring {
    fn default() -> Self {
        Self {
            weight: Weight::Uniform,
            pred_kind: PredKind::Depth,
            pole_band_deg: 60.0,
            seam_fraction: 0.02,
        }
    }
}

/// One image to score: ground truth (metres), raw prediction and validity mask, row-major on
/// the ERP grid `erp`.
#[derive(Clone, Copy, Debug)]
pub struct ImageView<'a> {
    /// Ground truth, metres.
    pub gt: &'a [f32],
    /// The prediction as stored ([`PredKind`]).
    pub pred: &'a [f32],
    /// 1.0 where the ground truth is valid.
    pub mask: &'a [f32],
    /// The grid.
    pub erp: Erp,
}

/// An alignment `scale · x + shift` (on depth, or on disparity for [`Fit::AffineDisparity`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Alignment {
    /// Scale.
    pub scale: f64,
    /// Shift (metres, or 1/metres on disparity).
    pub shift: f64,
}

impl Alignment {
    const IDENTITY: Alignment = Alignment {
        scale: 1.0,
        shift: 0.0,
    };

    /// The aligned depth of a raw depth `d`.
    fn apply(self, fit: Fit, d: f64) -> f64 {
        if fit != Fit::AffineDisparity {
            return self.scale * d + self.shift;
        }
        let floor = 1.0 / f64::from(MAX_DEPTH);
        let disparity = self.scale / d + self.shift;
        1.0 / if disparity < floor { floor } else { disparity }
    }
}

impl Fit {
    /// The alignment of predictions `p` (depths) to ground truths `g`, pixel weights `w`.
    pub fn estimate(self, g: &[f64], p: &[f64], w: &[f64]) -> Alignment {
        match self {
            Fit::None => Alignment::IDENTITY,
            Fit::Median => Alignment {
                scale: weighted_lower_median(g, w) / weighted_lower_median(p, w),
                shift: 0.0,
            },
            Fit::Scale => {
                let dot = |a: &[f64], b: &[f64]| -> f64 {
                    a.iter().zip(b).zip(w).map(|((x, y), w)| x * y * w).sum()
                };
                Alignment {
                    scale: dot(p, g) / dot(p, p),
                    shift: 0.0,
                }
            }
            Fit::Affine => least_squares_line(p, g, w),
            Fit::AffineDisparity => {
                let inv = |v: &[f64]| v.iter().map(|x| 1.0 / x).collect::<Vec<_>>();
                least_squares_line(&inv(p), &inv(g), w)
            }
        }
    }
}

/// The weighted least-squares line `y ≈ scale·x + shift` (centred normal equations). A constant
/// `x` gives scale 0 and the weighted mean of `y`.
fn least_squares_line(x: &[f64], y: &[f64], w: &[f64]) -> Alignment {
    let total: f64 = w.iter().sum();
    let mean = |v: &[f64]| v.iter().zip(w).map(|(v, w)| v * w).sum::<f64>() / total;
    let (mx, my) = (mean(x), mean(y));
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for ((x, y), w) in x.iter().zip(y).zip(w) {
        sxy += w * (x - mx) * (y - my);
        sxx += w * (x - mx) * (x - mx);
    }
    let scale = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    Alignment {
        scale,
        shift: my - scale * mx,
    }
}

/// The smallest value whose cumulative weight reaches half the total: with equal weights the
/// lower median (`torch.median`). A NaN sorts last.
fn weighted_lower_median(v: &[f64], w: &[f64]) -> f64 {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let half = w.iter().sum::<f64>() / 2.0;
    let mut acc = 0.0;
    for &i in &order {
        acc += w[i];
        if acc >= half {
            return v[i];
        }
    }
    v[order[order.len() - 1]]
}

/// The seam-discontinuity figure of a depth map: over the rows (weighted as the pixels), the
/// mean of `|a − b| / ((a + b)/2)` between the first column's depth `a` and the last's `b`,
/// which are neighbours on the sphere. 0 for a map whose rows wrap around smoothly.
pub fn seam_jump(depth: &[f64], erp: Erp, row_weights: &[f64]) -> f64 {
    let w = erp.width;
    let (mut sum, mut total) = (0.0, 0.0);
    for (r, &rw) in row_weights.iter().enumerate() {
        let (a, b) = (depth[r * w], depth[r * w + w - 1]);
        sum += rw * (a - b).abs() / ((a + b) / 2.0);
        total += rw;
    }
    sum / total
}

/// One image's result under one protocol.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageScore {
    /// The fitted alignment (identity without a fit).
    pub alignment: Alignment,
    /// The metrics over all valid pixels.
    pub all: DepthMetrics,
    /// Over the valid pixels of the pole band, if any.
    pub poles: Option<DepthMetrics>,
    /// Over the valid pixels of the seam band, if any.
    pub seam: Option<DepthMetrics>,
    /// [`seam_jump`] of the evaluated prediction.
    pub seam_jump: f64,
}

/// The metrics of one band, averaged over the images with valid pixels in it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Breakdown {
    /// Images with valid pixels in the band.
    pub images: usize,
    /// Their mean metrics.
    pub metrics: DepthMetrics,
}

/// Resamples of the bootstrap intervals.
pub const BOOTSTRAP_RESAMPLES: usize = 1000;

/// The summary of one protocol over a split: per-image means (each image weighing the same, as
/// the reference's `evaluate.py`), the breakdowns' means over the images that have pixels there,
/// and 95 % bootstrap intervals.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Images scored.
    pub images: usize,
    /// The nine metrics.
    pub metrics: DepthMetrics,
    /// The pole band's.
    pub poles: Option<Breakdown>,
    /// The seam band's.
    pub seam: Option<Breakdown>,
    /// The mean seam-discontinuity figure.
    pub seam_jump: f64,
    /// 95 % bootstrap interval of AbsRel.
    pub abs_rel_ci95: [f64; 2],
    /// 95 % bootstrap interval of δ<1.25.
    pub a1_ci95: [f64; 2],
}

impl Summary {
    /// The summary of per-image scores; `None` without any.
    pub fn of(scores: &[ImageScore]) -> Option<Summary> {
        let mean_of = |part: &dyn Fn(&ImageScore) -> Option<DepthMetrics>| {
            let mut mean = crate::metrics::MetricMean::default();
            scores.iter().filter_map(part).for_each(|m| mean.add(&m));
            mean.mean().map(|metrics| Breakdown {
                images: mean.images(),
                metrics,
            })
        };
        let Breakdown { metrics, images } = mean_of(&|s| Some(s.all))?;
        Some(Summary {
            images,
            metrics,
            poles: mean_of(&|s| s.poles),
            seam: mean_of(&|s| s.seam),
            seam_jump: scores.iter().map(|s| s.seam_jump).sum::<f64>() / images as f64,
            abs_rel_ci95: bootstrap_ci95(&scores.iter().map(|s| s.all.abs_rel).collect::<Vec<_>>()),
            a1_ci95: bootstrap_ci95(&scores.iter().map(|s| s.all.a1).collect::<Vec<_>>()),
        })
    }
}

/// The 95 % percentile bootstrap interval of the mean of `values`: [`BOOTSTRAP_RESAMPLES`]
/// resamples of the images with replacement (seeded, so a table reproduces), the 2.5th and
/// 97.5th percentiles of their means (0-based ranks 25 and 974 of 1000).
pub fn bootstrap_ci95(values: &[f64]) -> [f64; 2] {
    let n = values.len();
    let mut rng = Rng::new(&[0x5EED, n as u64]);
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| (0..n).map(|_| values[rng.inclusive(0, n - 1)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let rank = |q: f64| ((BOOTSTRAP_RESAMPLES as f64 * q).ceil() as usize).saturating_sub(1);
    [means[BOOTSTRAP_RESAMPLES / 40], means[rank(0.975)]]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 16×32 ground truth in `[0.5, 9]` with a few invalid pixels.
    fn room() -> (Erp, Vec<f32>, Vec<f32>) {
        let erp = Erp::new(16, 32);
        let mut rng = Rng::new(&[7]);
        let gt: Vec<f32> = (0..16 * 32).map(|_| rng.range(0.5, 9.0) as f32).collect();
        let mask = (0..16 * 32)
            .map(|i| if i % 11 == 3 { 0.0 } else { 1.0 })
            .collect();
        (erp, gt, mask)
    }

    fn score(protocol: Protocol, kind: PredKind, pred: &[f32]) -> ImageScore {
        let (erp, gt, mask) = room();
        let scoring = Scoring {
            pred_kind: kind,
            ..Scoring::default()
        };
        let view = ImageView {
            gt: &gt,
            pred,
            mask: &mask,
            erp,
        };
        protocol.score(&scoring, &view).unwrap()
    }

    #[test]
    fn a_scaled_prediction_scores_zero_under_the_scale_fits() {
        let (_, gt, _) = room();
        let pred: Vec<f32> = gt.iter().map(|g| 1.7 * g).collect();
        for protocol in [Protocol::MEDIAN, Protocol::LSQ_SCALE, Protocol::AFFINE] {
            let s = score(protocol, PredKind::Depth, &pred);
            assert!(s.all.abs_rel < 1e-6, "{}: {}", protocol.name, s.all.abs_rel);
            assert_eq!(s.all.a1, 1.0, "{}", protocol.name);
            assert!((s.alignment.scale - 1.0 / 1.7).abs() < 1e-6);
        }
        // Unaligned, 1.7 × gt is 70 % off wherever 1.7 gt stays under the 10 m cap.
        let s = score(Protocol::UNIFUSE_FIXED, PredKind::Depth, &pred);
        assert!(s.all.abs_rel > 0.5, "{}", s.all.abs_rel);
    }

    #[test]
    fn an_affine_map_of_disparity_scores_zero_under_affine_disparity() {
        let (_, gt, _) = room();
        // A relative model's output: 0.02 · (1/gt) + 0.3, stored as a disparity.
        let disparity: Vec<f32> = gt.iter().map(|g| 0.02 / g + 0.3).collect();
        let s = score(Protocol::AFFINE_DISPARITY, PredKind::Disparity, &disparity);
        assert!(s.all.abs_rel < 1e-4, "{}", s.all.abs_rel);
        assert!((s.alignment.scale - 50.0).abs() < 1e-2, "{:?}", s.alignment);
        assert!((s.alignment.shift + 15.0).abs() < 1e-3, "{:?}", s.alignment);
        // The same values read as depth: no protocol with depth-space fits gets it right.
        let s = score(Protocol::AFFINE, PredKind::Disparity, &disparity);
        assert!(s.all.abs_rel > 0.01, "{}", s.all.abs_rel);
    }

    #[test]
    fn a_roll_invariant_map_has_no_seam_and_a_jump_is_measured() {
        let erp = Erp::new(4, 8);
        let weights = Weight::SolidAngle.rows(erp);
        // Constant along each row: any yaw roll leaves it as it is.
        let rows: Vec<f64> = (0..32).map(|i| 1.0 + (i / 8) as f64).collect();
        assert_eq!(seam_jump(&rows, erp, &weights), 0.0);
        // The last column at 3 m where the first is 1 m: |1 − 3| / 2 = 1 on every row.
        let mut jump = vec![1.0; 32];
        (0..4).for_each(|r| jump[r * 8 + 7] = 3.0);
        assert!((seam_jump(&jump, erp, &weights) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn solid_angle_weights_cover_the_sphere() {
        let erp = Erp::new(64, 128);
        let total: f64 = Weight::SolidAngle.rows(erp).iter().sum::<f64>() * 128.0;
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-9, "{total}");
        assert!(Weight::Uniform.rows(erp).iter().all(|&w| w == 1.0));
    }

    #[test]
    fn the_lower_median_is_torchs_and_weights_move_it() {
        assert_eq!(weighted_lower_median(&[4.0, 1.0, 3.0, 2.0], &[1.0; 4]), 2.0);
        assert_eq!(weighted_lower_median(&[5.0, 1.0, 3.0], &[1.0; 3]), 3.0);
        assert_eq!(
            weighted_lower_median(&[1.0, 2.0, 3.0], &[1.0, 1.0, 5.0]),
            3.0
        );
    }

    #[test]
    fn unifuse_keeps_the_references_quirk_and_unifuse_fixed_caps_the_prediction() {
        // gt 4 m, pred 12 m: the reference sets gt to 10 (error 2 m); the fix caps pred (6 m).
        let m = Protocol::UNIFUSE.metrics(&[4.0], &[12.0], &[1.0]).unwrap();
        assert!((m.mae - 2.0).abs() < 1e-12);
        let m = Protocol::UNIFUSE_FIXED
            .metrics(&[4.0], &[12.0], &[1.0])
            .unwrap();
        assert!((m.mae - 6.0).abs() < 1e-12);
    }

    #[test]
    fn every_protocol_has_a_distinct_name_and_a_source() {
        for (i, p) in Protocol::ALL.iter().enumerate() {
            assert_eq!(Protocol::by_name(p.name), Some(*p));
            assert!(!p.source.is_empty());
            assert!(Protocol::ALL[..i].iter().all(|q| q.name != p.name));
        }
        assert_eq!(Protocol::by_name("midas"), None);
    }

    #[test]
    fn bootstrap_intervals_follow_the_normal_approximation() {
        // 400 images, values with mean 0.2 and standard deviation 0.05: the interval's half
        // width is ≈ 1.96 · 0.05 / √400 = 0.0049 (within sampling error of 1000 resamples).
        let mut rng = Rng::new(&[3]);
        let values: Vec<f64> = (0..400)
            .map(|_| 0.2 + 0.05 * 3f64.sqrt() * rng.range(-1.0, 1.0))
            .collect();
        let mean = values.iter().sum::<f64>() / 400.0;
        let [lo, hi] = bootstrap_ci95(&values);
        assert!(lo < mean && mean < hi, "{lo} {mean} {hi}");
        let half = (hi - lo) / 2.0;
        assert!((half - 0.0049).abs() < 0.0008, "half width {half}");
        // All images alike: no spread.
        assert_eq!(bootstrap_ci95(&[0.25; 8]), [0.25, 0.25]);
    }
}
