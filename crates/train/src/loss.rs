//! The reverse Huber (BerHu) loss, exactly as the reference's UniFuse
//! `losses.py::BerhuLoss(threshold=0.2)`.

use burn::prelude::*;

/// The BerHu threshold as a fraction of the batch's largest absolute error.
pub const BERHU_THRESHOLD: f32 = 0.2;

/// BerHu over the valid pixels of a batch: with `d = |gt − pred|` and `δ = 0.2 · max d` over the
/// batch (detached), each pixel costs `d` if `d < δ`, `(d² + δ²)/(2δ)` if `d > δ`, and 0 if
/// `d == δ` (the reference's two `F.threshold` calls); the loss is the mean over valid pixels.
/// A pixel is valid where `mask` is 1 and `gt > 0`.
///
/// Returns `None` when the batch has no valid pixel: there is nothing to learn from it and the
/// caller skips the step (the reference would crash on `max` of an empty tensor).
///
/// # Shapes
/// - `pred`, `gt`, `mask`: `[batch, 1, height, width]` (mask 1.0 valid, 0.0 invalid)
/// - output: `[1]`
pub fn berhu(pred: Tensor<4>, gt: Tensor<4>, mask: Tensor<4>) -> Option<Tensor<1>> {
    let part = BerhuPart::new(pred, gt, mask);
    let (delta, count) = BerhuPart::batch(std::slice::from_ref(&part))?;
    Some(part.loss(delta, count))
}

/// One shard of a batch for [`berhu`] split across devices: the loss of the whole batch is the
/// sum of [`BerhuPart::loss`] over its shards, with the threshold and pixel count of the whole
/// batch ([`BerhuPart::batch`]).
pub struct BerhuPart {
    /// `|gt − pred|`, 0 on invalid pixels.
    diff: Tensor<4>,
    /// Valid pixels of the shard.
    count: f64,
    /// Largest `diff` of the shard.
    max: f32,
}

impl BerhuPart {
    /// The shard's absolute errors, its valid pixel count and largest error (both read to the
    /// host: δ is a constant of the step, numpy in the reference).
    pub fn new(pred: Tensor<4>, gt: Tensor<4>, mask: Tensor<4>) -> Self {
        // `gt > 0` is false for NaN; invalid pixels are filled, not multiplied (NaN · 0 = NaN).
        let valid = gt
            .clone()
            .greater_elem(0.0)
            .bool_and(mask.greater_elem(0.5));
        let count = valid.clone().float().sum().into_scalar::<f32>() as f64;
        let diff = (gt - pred).abs().mask_fill(valid.bool_not(), 0.0);
        let max = if count > 0.0 {
            diff.clone().max().into_scalar::<f32>()
        } else {
            0.0
        };
        Self { diff, count, max }
    }

    /// The batch's threshold δ and valid pixel count from its shards, or `None` when no shard
    /// has a valid pixel.
    pub fn batch(parts: &[BerhuPart]) -> Option<(f32, f64)> {
        let count: f64 = parts.iter().map(|p| p.count).sum();
        // A NaN error (a diverged prediction) stays NaN, as `max` of the tensor would give.
        let max = parts
            .iter()
            .map(|p| p.max)
            .fold(0.0f32, |a, b| if b > a || b.is_nan() { b } else { a });
        (count > 0.0).then_some((BERHU_THRESHOLD * max, count))
    }

    /// This shard's share of the batch loss: its pixels' costs summed, over the batch's `count`.
    pub fn loss(self, delta: f32, count: f64) -> Tensor<1> {
        let diff = self.diff;
        let l2 =
            (diff.clone().powi_scalar(2) + delta * delta) / (2.0 * delta).max(f32::MIN_POSITIVE);
        let cost = diff
            .clone()
            .mask_where(diff.clone().greater_elem(delta), l2)
            .mask_fill(diff.equal_elem(delta), 0.0);
        cost.sum() / count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(values: &[f32], device: &Device) -> Tensor<4> {
        Tensor::from_data(
            TensorData::new(values.to_vec(), [1, 1, 1, values.len()]),
            device,
        )
    }

    /// A vector printed by the reference's code: gt = [1, 2, 3, 0, 5], pred = [1.1, 2, 4, 9, 4.8] →
    /// 0.725, gradient [0.25, 0, 1.25, 0, −0.25].
    #[test]
    fn matches_spec_vector_value_and_gradient() {
        let device = Device::flex().autodiff();
        let pred = row(&[1.1, 2.0, 4.0, 9.0, 4.8], &device).require_grad();
        let gt = row(&[1.0, 2.0, 3.0, 0.0, 5.0], &device);
        let mask = gt.clone().greater_elem(0.0).float();
        let loss = berhu(pred.clone(), gt, mask).expect("four valid pixels");
        let value = loss.clone().into_scalar::<f32>();
        assert!((value - 0.725).abs() < 1e-6, "loss {value}");
        let grads = loss.backward();
        let want = TensorData::new(vec![0.25f32, 0.0, 1.25, 0.0, -0.25], pred.dims());
        pred.grad(&grads)
            .unwrap()
            .into_data()
            .assert_approx_eq::<f32>(&want, burn::tensor::Tolerance::absolute(1e-6));
    }

    #[test]
    fn all_invalid_batch_gives_no_loss() {
        let device = Device::flex();
        let gt = row(&[0.0, 12.0, 3.0], &device);
        let mask = row(&[1.0, 0.0, 0.0], &device); // gt = 0 where the mask is set
        assert!(berhu(row(&[1.0, 1.0, 1.0], &device), gt, mask).is_none());
    }

    #[test]
    fn one_valid_pixel_lies_in_the_l2_zone() {
        // d = δ/0.2 = 5δ > δ: the L2 zone, (d² + δ²)/(2δ) with d = 2, δ = 0.4 → 5.2.
        let device = Device::flex();
        let gt = row(&[3.0, 0.0], &device);
        let mask = row(&[1.0, 1.0], &device);
        let loss = berhu(row(&[1.0, 7.0], &device), gt, mask)
            .unwrap()
            .into_scalar::<f32>();
        assert!((loss - 5.2).abs() < 1e-5, "loss {loss}");
    }

    #[test]
    fn nan_ground_truth_outside_the_mask_does_not_poison_the_loss() {
        let device = Device::flex().autodiff();
        let pred = row(&[1.5, 2.0], &device).require_grad();
        let gt = row(&[1.0, f32::NAN], &device);
        let mask = row(&[1.0, 0.0], &device);
        let loss = berhu(pred.clone(), gt, mask).unwrap();
        // One valid pixel, d = 0.5 > δ = 0.1: (d² + δ²)/(2δ) = 1.3, gradient d/δ = 5.
        assert!((loss.clone().into_scalar::<f32>() - 1.3).abs() < 1e-5);
        let grad = pred
            .grad(&loss.backward())
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!((grad[0] - 5.0).abs() < 1e-4 && grad[1] == 0.0, "{grad:?}");
    }

    #[test]
    fn a_perfect_prediction_costs_zero_and_is_finite() {
        let device = Device::flex().autodiff();
        let gt = row(&[1.0, 2.0], &device);
        let pred = gt.clone().require_grad();
        let loss = berhu(pred.clone(), gt.clone(), gt.ones_like()).unwrap();
        assert_eq!(loss.clone().into_scalar::<f32>(), 0.0);
        let grad = pred
            .grad(&loss.backward())
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(grad.iter().all(|g| g.is_finite()), "{grad:?}");
    }

    /// The spec's vector split into two shards (pixels 0–1 and 2–4) gives the whole batch's loss
    /// and gradient: δ comes from the largest error of either shard (pixel 3's 9 is invalid; the
    /// largest valid error, 1 at pixel 2, lies in the second shard).
    #[test]
    fn shards_sum_to_the_whole_batch() {
        let device = Device::flex().autodiff();
        let pred = row(&[1.1, 2.0, 4.0, 9.0, 4.8], &device).require_grad();
        let gt = row(&[1.0, 2.0, 3.0, 0.0, 5.0], &device);
        let mask = gt.clone().greater_elem(0.0).float();
        let shard = |t: &Tensor<4>, r: std::ops::Range<usize>| t.clone().slice(s![.., .., .., r]);
        let parts: Vec<BerhuPart> = [0..2, 2..5]
            .into_iter()
            .map(|r| {
                BerhuPart::new(
                    shard(&pred, r.clone()),
                    shard(&gt, r.clone()),
                    shard(&mask, r),
                )
            })
            .collect();
        let (delta, count) = BerhuPart::batch(&parts).unwrap();
        assert_eq!((delta, count), (0.2, 4.0));
        let loss = parts
            .into_iter()
            .map(|p| p.loss(delta, count))
            .reduce(|a, b| a + b)
            .unwrap();
        assert!((loss.clone().into_scalar::<f32>() - 0.725).abs() < 1e-6);
        let grad = pred.grad(&loss.backward()).unwrap().into_data();
        for (g, e) in grad
            .try_to_vec::<f32>()
            .unwrap()
            .iter()
            .zip([0.25, 0.0, 1.25, 0.0, -0.25])
        {
            assert!((g - e).abs() < 1e-6, "gradient {g} vs {e}");
        }
    }
}
