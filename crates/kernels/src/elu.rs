//! ELU (α = 1) in one pass, and its gradient from the output: for `y = elu(x)`,
//! `dy/dx = 1` where `y > 0` and `y + 1 = eˣ` elsewhere.

/// `eˣ − 1` for `x ≤ 0`, to about 2 ulp, in straight-line code the compiler vectorises: a Taylor
/// series near zero (no cancellation), `2ⁿ·eʳ − 1` with Cody–Waite reduction elsewhere.
#[inline(always)]
fn exp_m1_nonpositive(x: f32) -> f32 {
    // Near zero: x + x²/2! + … + x⁹/9!, the truncation below 3e-9 for |x| ≤ 0.5.
    let near = x
        * (1.0
            + x * (1.0 / 2.0
                + x * (1.0 / 6.0
                    + x * (1.0 / 24.0
                        + x * (1.0 / 120.0
                            + x * (1.0 / 720.0
                                + x * (1.0 / 5040.0
                                    + x * (1.0 / 40320.0 + x * (1.0 / 362_880.0)))))))));
    // Far: x = n·ln2 + r with |r| ≤ ln2/2; eʳ by its series to r⁷ (error below 2e-8).
    let xc = x.max(-87.0);
    // Round to nearest by adding and removing 1.5·2²³ (exact for |t| < 2²²): two adds the
    // compiler vectorises, where `round` is a call per element without SSE4.1.
    const SHIFTER: f32 = 12_582_912.0;
    let n = (xc * std::f32::consts::LOG2_E + SHIFTER) - SHIFTER;
    let r = (xc - n * 0.693_145_75) - n * 1.428_606_8e-6;
    let er = 1.0
        + r * (1.0
            + r * (1.0 / 2.0
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    let far = er * scale - 1.0;
    if x > -0.5 { near } else { far }
}

/// `elu(x)` elementwise, in parallel.
pub fn forward(x: &[f32]) -> Vec<f32> {
    crate::map(x, |x| {
        let neg = exp_m1_nonpositive(x.min(0.0));
        if x > 0.0 { x } else { neg }
    })
}

/// The input gradient of [`forward`] from its output `y` and the output gradient `dy`.
pub fn backward(y: &[f32], dy: &[f32]) -> Vec<f32> {
    crate::zip_map(y, dy, |y, g| if y > 0.0 { g } else { g * (y + 1.0) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_definition_over_the_whole_range() {
        // f64 reference: eˣ − 1 through exp_m1, compared with a mixed tolerance.
        let xs: Vec<f32> = (-2000..=2000)
            .map(|i| i as f32 * 0.05)
            .chain([-1e-7, -100.0, -1e30, 0.0, 1e30])
            .collect();
        let y = forward(&xs);
        for (&x, &y) in xs.iter().zip(&y) {
            let want = if x > 0.0 {
                f64::from(x)
            } else {
                f64::from(x).exp_m1()
            };
            let err = (f64::from(y) - want).abs();
            assert!(
                err <= 1e-7 + 4e-7 * want.abs(),
                "elu({x}) = {y}, want {want}"
            );
        }
    }

    #[test]
    fn the_gradient_is_one_above_zero_and_the_exponential_below() {
        let xs = [-3.0f32, -0.25, 0.5, 2.0];
        let y = forward(&xs);
        let dx = backward(&y, &[2.0; 4]);
        let want = [2.0 * (-3.0f64).exp(), 2.0 * (-0.25f64).exp(), 2.0, 2.0];
        for (d, w) in dx.iter().zip(want) {
            assert!((f64::from(*d) - w).abs() < 1e-6, "{d} vs {w}");
        }
    }
}
