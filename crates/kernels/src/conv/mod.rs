//! 2-D convolution (groups 1) on NCHW `f32` slices: forward, input gradient, weight gradient and
//! bias gradient, as im2col tiles multiplied by the `gemm` crate's kernels.
//!
//! The tiles are whole output rows, sized to stay in a core's L2 cache; work is split across the
//! rayon pool by (image, tile) or (image, channel block), and `gemm` threads a product itself
//! only when there are too few of those to keep every core busy. Each piece writes disjoint
//! memory, so no tile needs a lock, and partial weight gradients are summed at the end.
//!
//! [`shape`] holds a convolution's shape and how it is tiled, [`forward`] the forward pass,
//! [`input_grad`] the input gradient and [`weight_grad`] the weight and bias gradients; this
//! file the pieces they share: the scratch buffers, im2col and the work split.

mod forward;
mod input_grad;
mod shape;
mod weight_grad;

use std::cell::RefCell;
use std::ops::Range;

use rayon::prelude::*;

use crate::raw::gemm::{Mat, MatMut, matmul};
use shape::{BATCH_FLOATS, MIN_TILE_PIXELS};

pub use forward::{Affine, forward};
pub use input_grad::backward_input;
pub use shape::ConvShape;
pub use weight_grad::{backward_bias, backward_weight};

thread_local! {
    /// Per-thread scratch, reused across calls so tiles do not fault in fresh pages each time.
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Run `f` on a per-thread scratch buffer of `len` floats (contents unspecified).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|cell| {
        // A nested call (none today) gets its own buffer rather than a borrow panic.
        let Ok(mut buf) = cell.try_borrow_mut() else {
            return f(&mut vec![0.0; len]);
        };
        if buf.len() < len {
            buf.resize(len, 0.0);
        }
        f(&mut buf[..len])
    })
}

/// Fill `col` (`taps × rows·out[1]`, row-major) with the input taps of output rows `rows` of
/// one image `x` (`[channels_in, height, width]`); padding reads as zero.
fn im2col(g: &ConvShape, x: &[f32], rows: Range<usize>, col: &mut [f32]) {
    let width = rows.len() * g.out[1];
    im2col_strided(g, x, rows, col, width);
}

/// [`im2col`] into a matrix whose tap rows are `stride` apart (`stride ≥ rows·out[1]`).
fn im2col_strided(g: &ConvShape, x: &[f32], rows: Range<usize>, col: &mut [f32], stride: usize) {
    let width = rows.len() * g.out[1];
    for (t, tap) in col.chunks_mut(stride).take(g.taps()).enumerate() {
        tap_row(g, x, t, rows.clone(), &mut tap[..width]);
    }
}

/// Row `t` of one image's im2col matrix (channel `t / kk`, kernel tap `t % kk`) for the output
/// rows `rows`: `rows.len()·out[1]` values; padding reads as zero.
fn tap_row(g: &ConvShape, x: &[f32], t: usize, rows: Range<usize>, out: &mut [f32]) {
    let (ow, kw) = (g.out[1], g.kernel[1]);
    let kk = g.kernel[0] * kw;
    let (c, i, j) = (t / kk, t % kk / kw, t % kw);
    let plane = &x[c * g.pixels_in()..][..g.pixels_in()];
    let offset = j * g.dilation[1];
    let valid = g.valid_columns(offset);
    for (seg, r) in out.chunks_exact_mut(ow).zip(rows) {
        let Some(h) = g.input_row(r, i) else {
            seg.fill(0.0);
            continue;
        };
        let src = &plane[h * g.input[1]..][..g.input[1]];
        seg[..valid.start].fill(0.0);
        seg[valid.end..].fill(0.0);
        let first = valid.start * g.stride[1] + offset - g.padding[1];
        if g.stride[1] == 1 {
            seg[valid.clone()].copy_from_slice(&src[first..][..valid.len()]);
        } else {
            for (k, q) in valid.clone().enumerate() {
                seg[q] = src[first + k * g.stride[1]];
            }
        }
    }
}

/// Whether `items` independent pieces keep the pool busy without threading each product.
fn enough_pieces(items: usize) -> bool {
    items >= 2 * rayon::current_num_threads()
}

/// Split `count` into about `parts` contiguous ranges.
fn blocks(count: usize, parts: usize) -> Vec<Range<usize>> {
    let size = count.div_ceil(parts.clamp(1, count.max(1))).max(1);
    (0..count)
        .step_by(size)
        .map(|s| s..(s + size).min(count))
        .collect()
}

/// Blocks of `count` channels so that `batch` images × blocks keep the pool busy.
fn channel_blocks(count: usize, batch: usize) -> Vec<Range<usize>> {
    let wanted = (2 * rayon::current_num_threads()).div_ceil(batch.max(1));
    blocks(count, wanted)
}

/// The weights `[channels_out, channels_in]` of kernel tap `tap` (row-major within the kernel).
fn tap_weights(g: &ConvShape, w: &[f32], tap: usize) -> Vec<f32> {
    let kk = g.kernel[0] * g.kernel[1];
    w.chunks_exact(kk).map(|taps| taps[tap]).collect()
}

/// `dst ← lhs · rhs` into the row-major `dst` (`lhs.rows × rhs.cols`), its rows split into one
/// block per thread, each a single-threaded product. (`gemm`'s own threading was measured
/// slower than one core on these shapes, and slower still than this split.)
fn matmul_by_rows(dst: &mut [f32], lhs: Mat<'_>, rhs: Mat<'_>) {
    let n = rhs.cols;
    let rows = blocks(lhs.rows, rayon::current_num_threads());
    let pieces = split_rows(dst, n, &rows);
    pieces.into_par_iter().for_each(|(rows, out)| {
        matmul(
            MatMut {
                data: out,
                rows: rows.len(),
                cols: n,
                row_stride: n,
                col_stride: 1,
            },
            false,
            Mat {
                data: &lhs.data[rows.start * lhs.row_stride..],
                rows: rows.len(),
                ..lhs
            },
            rhs,
            false,
        );
    });
}

/// The taps of `images` images `x` side by side: `[taps, images·pixels_out]`, in parallel over
/// the taps.
fn group_taps(g: &ConvShape, x: &[f32], images: usize) -> Vec<f32> {
    let (p, image) = (g.pixels_out(), g.channels_in * g.pixels_in());
    let all = images * p;
    let mut col = crate::zeroed(g.taps() * all);
    col.par_chunks_mut(all).enumerate().for_each(|(t, row)| {
        for (xn, out) in x.chunks_exact(image).zip(row.chunks_exact_mut(p)) {
            tap_row(g, xn, t, 0..g.out[0], out);
        }
    });
    col
}

/// `images` images' `[channels, pixels]` planes of `data` side by side: `[channels,
/// images·pixels]`.
fn side_by_side(data: &[f32], channels: usize, pixels: usize, images: usize) -> Vec<f32> {
    let all = images * pixels;
    let mut out = crate::zeroed(channels * all);
    for (n, image) in data
        .chunks_exact(channels * pixels)
        .take(images)
        .enumerate()
    {
        for (c, plane) in image.chunks_exact(pixels).enumerate() {
            out[c * all + n * pixels..][..pixels].copy_from_slice(plane);
        }
    }
    out
}

/// Split a batch `[batch, channels, pixels]` into (image, channel block, that block's planes).
fn channel_pieces<'a>(
    data: &'a mut [f32],
    channels: usize,
    pixels: usize,
    blocks: &[Range<usize>],
) -> Vec<(usize, Range<usize>, &'a mut [f32])> {
    data.chunks_exact_mut(channels * pixels)
        .enumerate()
        .flat_map(|(n, image)| {
            split_rows(image, pixels, blocks)
                .into_iter()
                .map(move |(r, s)| (n, r, s))
        })
        .collect()
}

/// Split a row-major `[rows, width]` slice into the row blocks `blocks`.
fn split_rows<'a>(
    data: &'a mut [f32],
    width: usize,
    blocks: &[Range<usize>],
) -> Vec<(Range<usize>, &'a mut [f32])> {
    let mut rest = data;
    blocks
        .iter()
        .map(|b| {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(b.len() * width);
            rest = tail;
            (b.clone(), head)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_3x3_convolution_by_hand() {
        // x = [[1, 2, 3], [4, 5, 6]] (one channel), w = all ones 3×3, padding 1, bias 0.5:
        // every output is the sum of its 3×3 neighbourhood (zeros outside), plus 0.5.
        let g = ConvShape {
            batch: 1,
            channels_in: 1,
            input: [2, 3],
            channels_out: 1,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            dilation: [1, 1],
            out: [2, 3],
        };
        let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut y = [0.0; 6];
        let bias = Affine {
            scale: None,
            bias: Some(&[0.5]),
        };
        forward(&g, &x, &[1.0; 9], bias, &mut y);
        assert_eq!(y, [12.5, 21.5, 16.5, 12.5, 21.5, 16.5]);
        // stride 2: output (1, 2) samples the centres (0, 0) and (0, 2)
        let g2 = ConvShape {
            stride: [2, 2],
            out: [1, 2],
            ..g
        };
        let mut y2 = [0.0; 2];
        forward(&g2, &x, &[1.0; 9], Affine::default(), &mut y2);
        assert_eq!(y2, [12.0, 16.0]);
        // scaled by 2 and shifted by −1
        let affine = Affine {
            scale: Some(&[2.0]),
            bias: Some(&[-1.0]),
        };
        forward(&g2, &x, &[1.0; 9], affine, &mut y2);
        assert_eq!(y2, [23.0, 31.0]);
        // the weight gradient of a 1×1 output-gradient at (0, 0) is the padded 3×3 patch there
        let mut dy = [0.0; 6];
        dy[0] = 1.0;
        assert_eq!(
            backward_weight(&g, &x, &dy),
            [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 4.0, 5.0]
        );
        let mut dx = [0.0; 6];
        backward_input(&g, &[1.0; 9], &dy, &mut dx);
        assert_eq!(dx, [1.0, 1.0, 0.0, 1.0, 1.0, 0.0]);
        assert_eq!(backward_bias(&g, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), [21.0]);
    }
}
