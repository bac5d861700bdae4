//! The ResNet stem's 3×3 max-pooling at stride 2 with padding 1 on NCHW planes, forward only
//! (inference): per output row the column-wise maximum of its three input rows, then the
//! maximum of three neighbours of that. Burn's flex version tracks the winning index of every
//! window even when no gradient is wanted.

use rayon::prelude::*;

/// `a` unless `b` is larger or NaN: NaN spreads, as in PyTorch's and Burn's max-pooling.
#[inline(always)]
fn larger(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}

/// The output size of one axis of `n` inputs: `⌊(n + 2 − 3) / 2⌋ + 1`.
pub fn out_size(n: usize) -> usize {
    (n - 1) / 2 + 1
}

/// Each `[h, w]` plane of `x` max-pooled to `[out_size(h), out_size(w)]`; padding never wins.
pub fn forward(x: &[f32], h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (out_size(h), out_size(w));
    let planes = x.len() / (h * w);
    let mut y = crate::zeroed(planes * oh * ow);
    y.par_chunks_mut(oh * ow)
        .zip(x.par_chunks(h * w))
        .for_each(|(out, plane)| {
            let mut column = vec![0.0f32; w];
            for (r, out) in out.chunks_exact_mut(ow).enumerate() {
                // input rows 2r − 1, 2r, 2r + 1, those inside the plane
                let rows = (2 * r).saturating_sub(1)..(2 * r + 2).min(h);
                column.copy_from_slice(&plane[rows.start * w..][..w]);
                for row in rows.skip(1) {
                    for (m, &v) in column.iter_mut().zip(&plane[row * w..][..w]) {
                        *m = larger(*m, v);
                    }
                }
                for (q, o) in out.iter_mut().enumerate() {
                    let cols = (2 * q).saturating_sub(1)..(2 * q + 2).min(w);
                    *o = column[cols]
                        .iter()
                        .copied()
                        .reduce(larger)
                        .expect("a column");
                }
            }
        });
    y
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_output_is_the_largest_of_its_window_inside_the_plane() {
        // 3×4 plane: outputs 2×2, windows rows {0,1}/{1,2} × columns {0,1}/{1,2,3}
        let x = [
            1.0, 9.0, 2.0, 0.0, //
            3.0, 4.0, 8.0, 5.0, //
            7.0, 6.0, 0.0, 1.0,
        ];
        assert_eq!(super::forward(&x, 3, 4), [9.0, 9.0, 7.0, 8.0]);
        // all negative: padding (which would be 0 or −∞) never wins; NaN spreads
        let y = super::forward(&[-3.0, -1.0, -2.0, f32::NAN], 2, 2);
        assert_eq!(y.len(), 1);
        assert!(y[0].is_nan());
        assert_eq!(super::forward(&[-3.0, -1.0, -2.0, -5.0], 2, 2), [-1.0]);
    }
}
