//! ReLU, and `relu(a + b)` in one pass (a residual block's output), with their gradient from the
//! output: `dy` where `y` is not ≤ 0, as Burn's `relu` backward (for both summands).

/// ReLU as Burn's `relu`: 0 where `x ≤ 0`, `x` elsewhere (NaN kept).
#[inline(always)]
pub(crate) fn relu(x: f32) -> f32 {
    if x <= 0.0 { 0.0 } else { x }
}

/// `relu(x)` elementwise, in parallel.
pub fn forward(x: &[f32]) -> Vec<f32> {
    crate::map(x, relu)
}

/// `relu(a + b)` elementwise, in parallel: 0 where the sum is ≤ 0, the sum elsewhere (NaN kept,
/// as Burn's `relu`).
pub fn add_forward(a: &[f32], b: &[f32]) -> Vec<f32> {
    crate::zip_map(a, b, |a, b| relu(a + b))
}

/// The gradient of [`forward`]'s input, or of each summand of [`add_forward`], from the output
/// `y` and the output gradient `dy`.
pub fn backward(y: &[f32], dy: &[f32]) -> Vec<f32> {
    crate::zip_map(y, dy, |y, d| if y <= 0.0 { 0.0 } else { d })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_sum_is_clipped_at_zero_and_the_gradient_gated_by_the_output() {
        let y = super::add_forward(&[1.0, -2.0, 0.5, f32::NAN], &[0.5, 1.0, -0.5, 1.0]);
        assert_eq!(&y[..3], &[1.5, 0.0, 0.0]);
        assert!(y[3].is_nan());
        let g = super::backward(&y, &[3.0, 4.0, 5.0, 6.0]);
        assert_eq!(g, vec![3.0, 0.0, 0.0, 6.0]);
    }
}
