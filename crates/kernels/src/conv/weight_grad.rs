//! The weight and bias gradients: per-image products of the output gradient with the im2col
//! taps, summed.

use rayon::prelude::*;

use super::*;
use crate::raw::gemm::{Mat, MatMut, matmul};

/// The weight gradient (`[channels_out, channels_in, kh, kw]`) of [`forward`] for the output
/// gradient `dy`, summed over the batch.
pub fn backward_weight(g: &ConvShape, x: &[f32], dy: &[f32]) -> Vec<f32> {
    if let Some(tap) = g.single_tap() {
        // The taps that read padding have no gradient.
        let kk = g.kernel[0] * g.kernel[1];
        let mut dw = crate::zeroed(g.channels_out * g.taps());
        for (taps, v) in dw
            .chunks_exact_mut(kk)
            .zip(backward_weight(&g.pointwise(), x, dy))
        {
            taps[tap] = v;
        }
        return dw;
    }
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
    let tiles = g.tiles();
    if k * g.batch * p <= BATCH_FLOATS || !enough_pieces(g.batch * tiles.len()) {
        return backward_weight_whole_batch(g, x, dy);
    }
    let xlen = g.channels_in * g.pixels_in();
    let pieces: Vec<(usize, Range<usize>)> = (0..g.batch)
        .flat_map(|n| tiles.iter().map(move |t| (n, t.clone())))
        .collect();
    let ow = g.out[1];
    // At most one partial sum per thread: they are as large as the weights. Each is `dwᵀ`
    // (`[taps, channels_out]`) from the output gradient's tile made pixel-major: `gemm` is
    // fastest with both operands column-major (3× for the narrow decoder layers).
    let per_thread = pieces.len().div_ceil(rayon::current_num_threads());
    let dw_t = pieces
        .into_par_iter()
        .with_min_len(per_thread)
        .fold(
            || vec![0.0f32; o * k],
            |mut acc, (n, tile)| {
                let width = tile.len() * ow;
                let (xn, dyn_) = (&x[n * xlen..][..xlen], &dy[n * o * p..][..o * p]);
                let grad_t = transpose(&dyn_[tile.start * ow..], o, width, p);
                if g.is_pointwise() {
                    let taps_t = Mat {
                        data: &xn[tile.start * ow..],
                        rows: width,
                        cols: k,
                        row_stride: 1,
                        col_stride: p,
                    };
                    accumulate_dw_t(&mut acc, &grad_t, o, taps_t);
                } else {
                    with_scratch(k * width, |col| {
                        im2col(g, xn, tile, col);
                        let taps_t = Mat {
                            data: col,
                            rows: width,
                            cols: k,
                            row_stride: 1,
                            col_stride: width,
                        };
                        accumulate_dw_t(&mut acc, &grad_t, o, taps_t);
                    });
                }
                acc
            },
        )
        .reduce_with(add_partials)
        .unwrap_or_else(|| crate::zeroed(o * k));
    transpose(&dw_t, k, o, o)
}

/// [`backward_weight`] for small images (the deep layers, the cube faces): the whole batch's
/// taps side by side and products `dy · colᵀ` with the batch's pixels as their inner
/// dimension, instead of per-image partial sums as large as the weights.
fn backward_weight_whole_batch(g: &ConvShape, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let (k, o, all) = (g.taps(), g.channels_out, g.batch * g.pixels_out());
    let col = group_taps(g, x, g.batch);
    let grad = side_by_side(dy, o, g.pixels_out(), g.batch);
    let grad = Mat {
        data: &grad,
        rows: o,
        cols: all,
        row_stride: all,
        col_stride: 1,
    };
    let col_t = Mat {
        data: &col,
        rows: all,
        cols: k,
        row_stride: 1,
        col_stride: all,
    };
    // A long inner dimension (many pixels) is split over the threads, one single-threaded
    // product and one partial sum each; a short one (the deepest layers, whose partial sums
    // would be as large as their weights) splits the output rows instead.
    let threads = rayon::current_num_threads();
    if all < threads * MIN_TILE_PIXELS {
        let mut dw = crate::zeroed(o * k);
        matmul_by_rows(&mut dw, grad, col_t);
        return dw;
    }
    blocks(all, threads)
        .into_par_iter()
        .map(|part| {
            let mut dw = vec![0.0f32; o * k];
            matmul(
                MatMut {
                    data: &mut dw,
                    rows: o,
                    cols: k,
                    row_stride: k,
                    col_stride: 1,
                },
                false,
                Mat {
                    data: &grad.data[part.start..],
                    cols: part.len(),
                    ..grad
                },
                Mat {
                    data: &col_t.data[part.start..],
                    rows: part.len(),
                    ..col_t
                },
                false,
            );
            dw
        })
        .reduce_with(add_partials)
        .expect("at least one part")
}

/// Two threads' partial weight gradients summed into the first.
fn add_partials(mut a: Vec<f32>, b: Vec<f32>) -> Vec<f32> {
    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
    a
}

/// `dw_t += (grad_t)ᵀ · taps_t` stored transposed: `dw_t` `[taps, channels_out]`, `grad_t`
/// `[pixels, channels_out]` (pixel-major), `taps_t` `pixels × taps`; on one core.
fn accumulate_dw_t(dw_t: &mut [f32], grad_t: &[f32], channels_out: usize, taps_t: Mat<'_>) {
    let (o, k) = (channels_out, taps_t.cols);
    matmul(
        MatMut {
            data: dw_t,
            rows: o,
            cols: k,
            row_stride: 1,
            col_stride: o,
        },
        true,
        Mat {
            data: grad_t,
            rows: o,
            cols: taps_t.rows,
            row_stride: 1,
            col_stride: o,
        },
        taps_t,
        false,
    );
}

/// The transpose (`[cols, rows]`, row-major) of the `rows × cols` matrix at the start of `m`,
/// whose rows are `stride` apart.
fn transpose(m: &[f32], rows: usize, cols: usize, stride: usize) -> Vec<f32> {
    const BLOCK: usize = 16;
    let mut t = crate::zeroed(rows * cols);
    for r0 in (0..rows).step_by(BLOCK) {
        for c0 in (0..cols).step_by(BLOCK) {
            for r in r0..(r0 + BLOCK).min(rows) {
                let src = &m[r * stride..];
                for c in c0..(c0 + BLOCK).min(cols) {
                    t[c * rows + r] = src[c];
                }
            }
        }
    }
    t
}

/// The bias gradient (`[channels_out]`): `dy` summed over the batch and the pixels.
pub fn backward_bias(g: &ConvShape, dy: &[f32]) -> Vec<f32> {
    let (p, o) = (g.pixels_out(), g.channels_out);
    (0..o)
        .into_par_iter()
        .map(|oc| {
            (0..g.batch)
                .map(|n| {
                    dy[(n * o + oc) * p..][..p]
                        .iter()
                        .map(|&v| f64::from(v))
                        .sum::<f64>()
                })
                .sum::<f64>() as f32
        })
        .collect()
}
