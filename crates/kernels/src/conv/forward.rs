//! The forward pass: `y = affine(conv(x, w))`, pointwise convolutions as one product per
//! block of output channels, others as im2col tiles.

use std::ops::Range;

use rayon::prelude::*;

use super::*;
use crate::raw::gemm::{Mat, MatMut, matmul, split_columns};

/// The map from a convolution's sums to its output, per output channel `oc`:
/// `y = scale[oc]·(w ∗ x) + bias[oc]`, a missing scale being 1 and a missing bias 0. A scale is
/// BatchNorm with running statistics folded into the convolution: applied to each tile of the
/// output while it is in cache, instead of to every weight before each call (a serial pass over
/// the whole encoder's weights per forward pass, ~9 % of UniFuse's at 256×512).
#[derive(Clone, Copy, Debug, Default)]
pub struct Affine<'a> {
    /// Per output channel factors.
    pub scale: Option<&'a [f32]>,
    /// Per output channel terms.
    pub bias: Option<&'a [f32]>,
}

impl Affine<'_> {
    /// The bias to write before the product accumulates onto it, when there is no scale.
    fn prefill(&self) -> Option<&[f32]> {
        self.bias.filter(|_| self.scale.is_none())
    }

    /// Scale and shift output channel `oc`'s `row` of sums, where there is a scale.
    fn finish(&self, oc: usize, row: &mut [f32]) {
        if self.scale.is_some() {
            let (a, b) = self.channel(oc);
            row.iter_mut().for_each(|v| *v = *v * a + b);
        }
    }

    /// `(scale, bias)` of output channel `oc`.
    fn channel(&self, oc: usize) -> (f32, f32) {
        (
            self.scale.map_or(1.0, |s| s[oc]),
            self.bias.map_or(0.0, |b| b[oc]),
        )
    }
}

/// `y = affine(conv(x, w))` ([`Affine`]). `x`: `[batch, channels_in, h, w]`, `w`:
/// `[channels_out, channels_in, kh, kw]`, `y`: `[batch, channels_out, out[0], out[1]]`, all
/// contiguous.
pub fn forward(g: &ConvShape, x: &[f32], w: &[f32], affine: Affine<'_>, y: &mut [f32]) {
    if let Some(tap) = g.single_tap() {
        return forward(&g.pointwise(), x, &tap_weights(g, w, tap), affine, y);
    }
    let (k, o) = (g.taps(), g.channels_out);
    let weights = Mat {
        data: w,
        rows: o,
        cols: k,
        row_stride: k,
        col_stride: 1,
    };
    let per = g.images_per_product();
    if per > 1 {
        return forward_by_groups(g, x, weights, affine, y, per);
    }
    if g.is_pointwise() {
        forward_pointwise(g, x, weights, affine, y);
    } else {
        forward_by_tiles(g, x, weights, affine, y);
    }
}

/// [`forward`] of a 1×1 kernel with stride 1 and no padding, one image per product.
fn forward_pointwise(
    g: &ConvShape,
    x: &[f32],
    weights: Mat<'_>,
    affine: Affine<'_>,
    y: &mut [f32],
) {
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
    let bias = affine.prefill();
    // y[n][oc] = w[oc] · x[n]: blocks of output channels, written in place.
    let blocks = channel_blocks(o, g.batch);
    let pieces = channel_pieces(y, o, p, &blocks);
    let threaded = !enough_pieces(pieces.len());
    pieces.into_par_iter().for_each(|(n, rows, out)| {
        if let Some(b) = bias {
            for (row, &v) in out.chunks_exact_mut(p).zip(&b[rows.clone()]) {
                row.fill(v);
            }
        }
        let xn = &x[n * k * p..][..k * p];
        matmul(
            MatMut {
                data: out,
                rows: rows.len(),
                cols: p,
                row_stride: p,
                col_stride: 1,
            },
            bias.is_some(),
            Mat {
                data: &weights.data[rows.start * k..],
                rows: rows.len(),
                ..weights
            },
            Mat {
                data: xn,
                rows: k,
                cols: p,
                row_stride: p,
                col_stride: 1,
            },
            threaded,
        );
        for (oc, row) in rows.zip(out.chunks_exact_mut(p)) {
            affine.finish(oc, row);
        }
    });
}

/// [`forward`] of a wider kernel, one image per product: im2col tiles of whole output rows.
fn forward_by_tiles(g: &ConvShape, x: &[f32], weights: Mat<'_>, affine: Affine<'_>, y: &mut [f32]) {
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
    let bias = affine.prefill();
    let tiles = g.tiles();
    if !enough_pieces(g.batch * tiles.len()) {
        // Too few tiles to keep the threads busy: the products split by rows instead.
        return forward_by_groups(g, x, weights, affine, y, g.batch);
    }
    let ow = g.out[1];
    let columns: Vec<Range<usize>> = tiles.iter().map(|t| t.start * ow..t.end * ow).collect();
    // Each (image, tile) piece owns the tile's columns of the image's `[channels_out, pixels]`.
    let pieces: Vec<_> = y
        .chunks_exact_mut(o * p)
        .enumerate()
        .flat_map(|(n, yn)| {
            let blocks = split_columns(yn, o, p, &columns);
            tiles
                .iter()
                .cloned()
                .zip(blocks)
                .map(move |(tile, block)| (n, tile, block))
        })
        .collect();
    // Enough pieces (checked above), so each product runs on one core.
    let image = g.channels_in * g.pixels_in();
    pieces.into_par_iter().for_each(|(n, tile, mut out)| {
        let width = tile.len() * ow;
        if let Some(b) = bias {
            (0..o).for_each(|oc| out.row(oc).fill(b[oc]));
        }
        with_scratch(k * width, |col| {
            im2col(g, &x[n * image..][..image], tile, col);
            out.matmul(
                bias.is_some(),
                weights,
                Mat {
                    data: col,
                    rows: k,
                    cols: width,
                    row_stride: width,
                    col_stride: 1,
                },
                false,
            );
            (0..o).for_each(|oc| affine.finish(oc, out.row(oc)));
        });
    });
}

/// [`forward`] for small images: `per` images' taps side by side, one product `w · col` for
/// them all, then each image's share copied out with its bias.
fn forward_by_groups(
    g: &ConvShape,
    x: &[f32],
    weights: Mat<'_>,
    affine: Affine<'_>,
    y: &mut [f32],
    per: usize,
) {
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
    let image = g.channels_in * g.pixels_in();
    for (group, ys) in y.chunks_mut(per * o * p).enumerate() {
        let images = ys.len() / (o * p);
        let (first, all) = (group * per, images * p);
        let col = group_taps(g, &x[first * image..][..images * image], images);
        let mut out = crate::zeroed(o * all);
        matmul_by_rows(
            &mut out,
            weights,
            Mat {
                data: &col,
                rows: k,
                cols: all,
                row_stride: all,
                col_stride: 1,
            },
        );
        for (n, yn) in ys.chunks_exact_mut(o * p).enumerate() {
            for (oc, row) in yn.chunks_exact_mut(p).enumerate() {
                let (scale, shift) = affine.channel(oc);
                for (v, &s) in row.iter_mut().zip(&out[oc * all + n * p..][..p]) {
                    *v = s * scale + shift;
                }
            }
        }
    }
}
