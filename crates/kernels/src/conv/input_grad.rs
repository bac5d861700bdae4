//! The input gradient: the convolution of the output gradient with the rotated weights, its
//! taps added back into the input's layout (col2im).

use rayon::prelude::*;

use super::*;
use crate::raw::gemm::{Mat, MatMut, matmul};

/// `w` `[channels_out, channels_in, kh, kw]` as `[channels_in, channels_out, kh, kw]` turned by
/// half a turn: `w̃[ci, co, a, b] = w[co, ci, kh − 1 − a, kw − 1 − b]`.
fn rotated_weights(g: &ConvShape, w: &[f32]) -> Vec<f32> {
    let (ci_n, co_n, kk) = (g.channels_in, g.channels_out, g.kernel[0] * g.kernel[1]);
    let mut out = crate::zeroed(w.len());
    out.par_chunks_mut(co_n * kk)
        .enumerate()
        .for_each(|(ci, row)| {
            for (co, taps) in row.chunks_mut(kk).enumerate() {
                let src = &w[(co * ci_n + ci) * kk..][..kk];
                for (t, v) in taps.iter_mut().enumerate() {
                    *v = src[kk - 1 - t];
                }
            }
        });
    out
}

/// The input gradient `dx` (`[batch, channels_in, h, w]`, overwritten) of [`forward`] for the
/// output gradient `dy`.
pub fn backward_input(g: &ConvShape, w: &[f32], dy: &[f32], dx: &mut [f32]) {
    if let Some(tap) = g.single_tap() {
        return backward_input(&g.pointwise(), &tap_weights(g, w, tap), dy, dx);
    }
    if let Some(full) = g.input_gradient_as_forward() {
        return forward(&full, dy, &rotated_weights(g, w), Affine::default(), dx);
    }
    let per = g.images_per_product();
    if per > 1 {
        return backward_input_by_groups(g, w, dy, dx, per);
    }
    let (k, p, o, c) = (g.taps(), g.pixels_out(), g.channels_out, g.channels_in);
    let kk = g.kernel[0] * g.kernel[1];
    let pin = g.pixels_in();
    let blocks = channel_blocks(c, g.batch);
    let pieces = channel_pieces(dx, c, pin, &blocks);
    let threaded = !enough_pieces(pieces.len());
    // wᵀ restricted to the taps of channels `cb`: element (tap, oc) is w[oc·k + tap].
    let weights_t = |cb: &Range<usize>| Mat {
        data: &w[cb.start * kk..],
        rows: cb.len() * kk,
        cols: o,
        row_stride: 1,
        col_stride: k,
    };
    pieces.into_par_iter().for_each(|(n, cb, dxn)| {
        let dyn_ = &dy[n * o * p..][..o * p];
        if g.is_pointwise() {
            matmul(
                MatMut {
                    data: dxn,
                    rows: cb.len(),
                    cols: p,
                    row_stride: p,
                    col_stride: 1,
                },
                false,
                weights_t(&cb),
                Mat {
                    data: dyn_,
                    rows: o,
                    cols: p,
                    row_stride: p,
                    col_stride: 1,
                },
                threaded,
            );
            return;
        }
        input_planes_by_tiles(g, weights_t(&cb), dyn_, cb, dxn, threaded);
    });
}

/// One piece of [`backward_input`] for a kernel wider than one tap: image gradient `dyn_`
/// through `weights_t` (`wᵀ` restricted to the taps of channels `cb`), tile by tile, added into
/// those channels' planes `dxn`.
fn input_planes_by_tiles(
    g: &ConvShape,
    weights_t: Mat<'_>,
    dyn_: &[f32],
    cb: Range<usize>,
    dxn: &mut [f32],
    threaded: bool,
) {
    let (p, o) = (g.pixels_out(), g.channels_out);
    let kk = g.kernel[0] * g.kernel[1];
    // Zeroed here, each piece its own planes in order, although the caller's buffer may be
    // zero already: a fresh buffer's pages faulted in by the scattered adds below instead
    // made the input gradient of 3×3 96→32 at 256×512 3× slower.
    dxn.fill(0.0);
    for tile in g.tiles() {
        let width = tile.len() * g.out[1];
        let taps = cb.len() * kk;
        with_scratch(taps * width, |col| {
            matmul(
                MatMut {
                    data: col,
                    rows: taps,
                    cols: width,
                    row_stride: width,
                    col_stride: 1,
                },
                false,
                weights_t,
                Mat {
                    data: &dyn_[tile.start * g.out[1]..],
                    rows: o,
                    cols: width,
                    row_stride: p,
                    col_stride: 1,
                },
                threaded,
            );
            col2im_add(g, col, tile, cb.clone(), dxn);
        });
    }
}

/// [`backward_input`] for small images: `per` images' output gradients side by side, one
/// product `wᵀ · dy` for them all, then each image's columns added back into its planes
/// (in parallel over images).
fn backward_input_by_groups(g: &ConvShape, w: &[f32], dy: &[f32], dx: &mut [f32], per: usize) {
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
    let image = g.channels_in * g.pixels_in();
    for (group, dxs) in dx.chunks_mut(per * image).enumerate() {
        let images = dxs.len() / image;
        let all = images * p;
        let grad = side_by_side(&dy[group * per * o * p..], o, p, images);
        let mut col = crate::zeroed(k * all);
        matmul_by_rows(
            &mut col,
            Mat {
                data: w,
                rows: k,
                cols: o,
                row_stride: 1,
                col_stride: k,
            },
            Mat {
                data: &grad,
                rows: o,
                cols: all,
                row_stride: all,
                col_stride: 1,
            },
        );
        dxs.par_chunks_exact_mut(image)
            .enumerate()
            .for_each(|(n, dxn)| {
                dxn.fill(0.0);
                col2im_add_strided(g, &col[n * p..], 0..g.out[0], 0..g.channels_in, dxn, all);
            });
    }
}

/// Add `col` (`taps × rows·out[1]`, restricted to the channels `channels`) back into the input
/// gradient planes `dx` of those channels: the adjoint of [`im2col`].
fn col2im_add(
    g: &ConvShape,
    col: &[f32],
    rows: Range<usize>,
    channels: Range<usize>,
    dx: &mut [f32],
) {
    let width = rows.len() * g.out[1];
    col2im_add_strided(g, col, rows, channels, dx, width);
}

/// [`col2im_add`] from a matrix whose tap rows are `stride` apart, the adjoint of
/// [`im2col_strided`].
fn col2im_add_strided(
    g: &ConvShape,
    col: &[f32],
    rows: Range<usize>,
    channels: Range<usize>,
    dx: &mut [f32],
    stride: usize,
) {
    let (ow, [kh, kw]) = (g.out[1], g.kernel);
    let width = rows.len() * ow;
    for (cb, _) in channels.enumerate() {
        let plane = &mut dx[cb * g.pixels_in()..][..g.pixels_in()];
        for i in 0..kh {
            for j in 0..kw {
                let offset = j * g.dilation[1];
                let valid = g.valid_columns(offset);
                let tap = &col[((cb * kh + i) * kw + j) * stride..][..width];
                for (seg, r) in tap.chunks_exact(ow).zip(rows.clone()) {
                    let Some(h) = g.input_row(r, i) else { continue };
                    let dst = &mut plane[h * g.input[1]..][..g.input[1]];
                    let first = valid.start * g.stride[1] + offset - g.padding[1];
                    if g.stride[1] == 1 {
                        for (d, s) in dst[first..][..valid.len()]
                            .iter_mut()
                            .zip(&seg[valid.clone()])
                        {
                            *d += s;
                        }
                    } else {
                        for (k, q) in valid.clone().enumerate() {
                            dst[first + k * g.stride[1]] += seg[q];
                        }
                    }
                }
            }
        }
    }
}
