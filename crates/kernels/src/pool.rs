//! The ResNet stem's 3×3 max-pooling at stride 2 with padding 1 on NCHW planes, forward only
//! (inference): per output row the column-wise maximum of its three input rows, then the
//! maximum of three neighbours of that. Burn's flex version tracks the winning index of every
//! window even when no gradient is wanted.

/// `a` unless `b` is larger or NaN: NaN spreads, as in PyTorch's and Burn's max-pooling.
#[inline(always)]
fn larger(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}

/// The window's side, its stride and the padding on each side (the stem's `MaxPool2d`).
pub const KERNEL: usize = 3;
/// See [`KERNEL`].
pub const STRIDE: usize = 2;
/// See [`KERNEL`].
pub const PADDING: usize = 1;

/// The output size of one axis of `n` inputs: `⌊(n + 2·PADDING − KERNEL) / STRIDE⌋ + 1`.
pub fn out_size(n: usize) -> usize {
    (n + 2 * PADDING - KERNEL) / STRIDE + 1
}

/// Each `[h, w]` plane of `x` max-pooled to `[out_size(h), out_size(w)]`; padding never wins.
pub fn forward(x: &[f32], h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (out_size(h), out_size(w));
    let planes = x.len() / (h * w);
    crate::raw::filled(planes * oh * ow, oh * ow, |start, out| {
        let plane = &x[start / (oh * ow) * h * w..][..h * w];
        let mut column = vec![0.0f32; w];
        for (r, out) in out.chunks_exact_mut(ow).enumerate() {
            // input rows 2r − 1, 2r, 2r + 1, those inside the plane
            let rows = window(r, h);
            column.copy_from_slice(&plane[rows.start * w..][..w]);
            for row in rows.skip(1) {
                for (m, &v) in column.iter_mut().zip(&plane[row * w..][..w]) {
                    *m = larger(*m, v);
                }
            }
            for (q, o) in out.iter_mut().enumerate() {
                *o = column[window(q, w)]
                    .iter()
                    .copied()
                    .reduce(larger)
                    .expect("a column");
            }
        }
    })
}

/// The inputs of output `i` along an axis of `n`: `STRIDE·i − PADDING ..` for `KERNEL`, cut to
/// the axis.
fn window(i: usize, n: usize) -> std::ops::Range<usize> {
    let start = STRIDE * i;
    start.saturating_sub(PADDING)..(start + KERNEL - PADDING).min(n)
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
