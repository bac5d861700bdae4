//! The scale-and-shift-invariant loss on pseudo-labels (Depth Anywhere, Wang et al. 2024; code
//! `albert100121/Depth-Anywhere`, `utils/metric.py::affine_invariant_loss_V2_CUBE` and, for the
//! closed-form fit, `utils/metric.py::compute_scale_and_shift`).
//!
//! The student's ERP depth is taken to the label's pixels, in disparity: for face labels the
//! device E2C ([`Resampler::e2c`], bilinear, faces of the label's size) takes the ray length to
//! the faces, the per-pixel factor of [`ray_to_z_factor`] makes it the depth along the face's
//! axis (what a perspective teacher sees; Depth Anywhere's `train.py::ProcessDABatch`
//! takes the face's axis coordinate of the back-projected points), and `1 / z` its disparity.
//! Then each face (for ERP labels: each image) is a group. In a group with valid pixels `m`,
//! the prediction's disparity `p` is fitted to the label `g` by least squares,
//! `min_{s,t} Σ m (s·p + t − g)²` (closed form: `s = cov(p, g) / var(p)`,
//! `t = ḡ − s·p̄`, with gradients through `s` and `t`), and the group costs
//! `mean_m |s·p + t − g| / σ(g)`: the L1 of the aligned maps in units of the label's own
//! spread, so every face weighs the same whatever scale its teacher gave it (the paper
//! normalises both maps by their median and mean absolute deviation instead; a least-squares
//! fit is what the task asks, and dividing by `σ(g)` keeps its scale invariance).
//!
//! A degenerate group gives no loss, never NaN: fewer than [`MIN_VALID`] valid pixels, or a
//! prediction or label with (relative) variance below [`MIN_REL_VAR`]. The loss is the mean
//! over the groups that are not degenerate; `None` when every group is.

use burn::prelude::*;
use pano_geometry::tensor::Resampler;
use pano_geometry::{Interp, ray_to_z_factor};

/// Fewest valid pixels a group needs to be fitted.
pub const MIN_VALID: f32 = 16.0;
/// Smallest variance a group's prediction and label need, relative to their squared mean
/// (plus one, so that zero-mean maps are judged absolutely): below it the fit is undefined.
pub const MIN_REL_VAR: f32 = 1e-8;
/// Depths below this (metres) are taken as this before inverting.
pub const MIN_DEPTH: f32 = 1e-3;

/// The student's ERP depth as disparity on cube faces of a label's size, on the device.
#[derive(Module, Debug)]
pub struct FaceDisparity {
    e2c: Resampler,
    /// Ray length to depth along the face axis, `[1, 1, n, 6n]`.
    z_factor: Tensor<4>,
}

impl FaceDisparity {
    /// For ERP predictions `erp_h × erp_w` and faces of `face_size` pixels.
    pub fn new(erp_h: usize, erp_w: usize, face_size: usize, device: &Device) -> Self {
        let n = face_size;
        let face = ray_to_z_factor(n);
        let mut strip = Vec::with_capacity(6 * n * n);
        for row in face.chunks_exact(n) {
            for _ in 0..6 {
                strip.extend_from_slice(row);
            }
        }
        Self {
            e2c: Resampler::e2c(erp_h, erp_w, n, Interp::Bilinear, device),
            z_factor: Tensor::from_data(TensorData::new(strip, [1, 1, n, 6 * n]), device),
        }
    }

    /// ERP depth `[b, 1, h, w]` (ray length, metres) → disparity strip `[b, 1, n, 6n]`.
    pub fn forward(&self, depth: Tensor<4>) -> Tensor<4> {
        let z = self.e2c.forward(depth) * self.z_factor.clone();
        z.clamp_min(MIN_DEPTH).recip()
    }
}

/// A face strip `[b, 1, n, 6n]` as groups `[6b, n²]`, batch-major (row `i·6 + face`).
pub fn face_groups(strip: Tensor<4>) -> Tensor<2> {
    let [b, _, n, w] = strip.dims();
    assert_eq!(
        w,
        6 * n,
        "a face strip is [b, 1, n, 6n], got {:?}",
        strip.dims()
    );
    strip
        .reshape([b, n, 6, n])
        .swap_dims(1, 2)
        .reshape([b * 6, n * n])
}

/// ERP maps `[b, 1, h, w]` as groups `[b, h·w]`.
pub fn image_groups(erp: Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = erp.dims();
    erp.reshape([b, c * h * w])
}

/// The loss of the module docs over groups: prediction disparity `pred`, label disparity
/// `label` and validity `valid` (1 or 0), all `[groups, pixels]`. Returns the loss and how many
/// groups were fitted; `None` when none was.
pub fn ssi_l1(pred: Tensor<2>, label: Tensor<2>, valid: Tensor<2>) -> Option<(Tensor<1>, usize)> {
    let m = valid.greater_elem(0.5).float();
    let count = m.clone().sum_dim(1); // [G, 1]
    let n = count.clone().clamp_min(1.0);
    // Invalid pixels are filled, not multiplied: NaN · 0 is NaN.
    let off = m.clone().lower_elem(0.5);
    let p = pred.mask_fill(off.clone(), 0.0);
    let g = label.mask_fill(off, 0.0).detach();
    let mean = |x: Tensor<2>| (x * m.clone()).sum_dim(1) / n.clone();
    let p_mean = mean(p.clone());
    let g_mean = mean(g.clone());
    let dp = (p.clone() - p_mean.clone()) * m.clone();
    let dg = (g.clone() - g_mean.clone()) * m.clone();
    let var_p = mean(dp.clone().powi_scalar(2));
    let var_g = mean(dg.clone().powi_scalar(2));
    let cov = mean(dp * dg);
    let enough = |var: Tensor<2>, mu: Tensor<2>| {
        var.greater(mu.powi_scalar(2).add_scalar(1.0).mul_scalar(MIN_REL_VAR))
    };
    let fitted = count
        .greater_equal_elem(MIN_VALID)
        .bool_and(enough(var_p.clone().detach(), p_mean.clone().detach()))
        .bool_and(enough(var_g.clone(), g_mean.clone()));
    let groups = fitted.clone().int().sum().into_scalar::<i64>() as usize;
    if groups == 0 {
        return None;
    }
    let unfit = fitted.bool_not();
    // Degenerate groups divide by 1 instead; their cost is dropped below.
    let s = cov / var_p.mask_fill(unfit.clone(), 1.0);
    let t = g_mean - s.clone() * p_mean;
    let sigma = var_g.mask_fill(unfit.clone(), 1.0).sqrt();
    let residual = ((p * s + t - g).abs() * m).sum_dim(1) / n / sigma;
    let cost = residual.mask_fill(unfit, 0.0);
    Some((cost.sum() / groups as f32, groups))
}

/// The loss of a batch of student depths `[b, 1, h, w]` against pseudo-labels: disparity and
/// validity as face strips `[b, 1, n, 6n]` when `faces` is given (made for that `n`), else as
/// ERP maps `[b, 1, h, w]`. See [`ssi_l1`] for what is returned.
pub fn pseudo_loss(
    depth: Tensor<4>,
    label: Tensor<4>,
    valid: Tensor<4>,
    faces: Option<&FaceDisparity>,
) -> Option<(Tensor<1>, usize)> {
    match faces {
        Some(f) => ssi_l1(
            face_groups(f.forward(depth)),
            face_groups(label),
            face_groups(valid),
        ),
        None => ssi_l1(
            image_groups(depth.clamp_min(MIN_DEPTH).recip()),
            image_groups(label),
            image_groups(valid),
        ),
    }
}

#[cfg(test)]
mod tests;
