//! 2-D convolution (groups 1) on NCHW `f32` slices: forward, input gradient, weight gradient and
//! bias gradient, as im2col tiles multiplied by the `gemm` crate's kernels.
//!
//! The tiles are whole output rows, sized to stay in a core's L2 cache; work is split across the
//! rayon pool by (image, tile) or (image, channel block), and `gemm` threads a product itself
//! only when there are too few of those to keep every core busy. Each piece writes disjoint
//! memory, so no tile needs a lock, and partial weight gradients are summed at the end.

use std::cell::RefCell;
use std::ops::Range;

use rayon::prelude::*;

use crate::raw::gemm::{Mat, MatMut, matmul, split_columns};

/// Floats of one im2col tile (256 KiB), so a tile and the weights' packed panel share L2.
const TILE_FLOATS: usize = 1 << 16;
/// The fewest output pixels per tile: narrower products waste the multiply kernels.
const MIN_TILE_PIXELS: usize = 256;
/// Floats of a taps matrix holding several images side by side (4 MiB).
const BATCH_FLOATS: usize = TILE_FLOATS * 16;

/// The shape of one convolution: `[batch, channels_in, height, width]` in,
/// `[batch, channels_out, out[0], out[1]]` out, weights `[channels_out, channels_in, kernel]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Images in the batch.
    pub batch: usize,
    /// Input channels.
    pub channels_in: usize,
    /// Input height and width.
    pub input: [usize; 2],
    /// Output channels.
    pub channels_out: usize,
    /// Kernel height and width.
    pub kernel: [usize; 2],
    /// Stride along height and width.
    pub stride: [usize; 2],
    /// Zero padding before the first row and column (the padding after is implied by `out`).
    pub padding: [usize; 2],
    /// Dilation along height and width.
    pub dilation: [usize; 2],
    /// Output height and width.
    pub out: [usize; 2],
}

impl ConvShape {
    /// Rows of the im2col matrix: `channels_in · kernel[0] · kernel[1]`.
    fn taps(&self) -> usize {
        self.channels_in * self.kernel[0] * self.kernel[1]
    }

    fn pixels_in(&self) -> usize {
        self.input[0] * self.input[1]
    }

    fn pixels_out(&self) -> usize {
        self.out[0] * self.out[1]
    }

    /// A 1×1 convolution with stride 1 and no padding: the image itself is the im2col matrix.
    fn is_pointwise(&self) -> bool {
        self.kernel == [1, 1]
            && self.stride == [1, 1]
            && self.padding == [0, 0]
            && self.out == self.input
    }

    /// For a 1×1 image and output (the cube faces' deepest layer), the one kernel tap that reads
    /// the pixel, all others reading padding: the convolution is then the 1×1 convolution
    /// [`Self::pointwise`] with that tap's weights ([`tap_weights`]), a ninth of the work of a 3×3.
    fn single_tap(&self) -> Option<usize> {
        if self.input != [1, 1] || self.out != [1, 1] || self.kernel == [1, 1] {
            return None;
        }
        let tap = |i: usize| {
            let (p, d) = (self.padding[i], self.dilation[i]);
            (p % d == 0 && p / d < self.kernel[i]).then_some(p / d)
        };
        Some(tap(0)? * self.kernel[1] + tap(1)?)
    }

    /// This shape with a 1×1 kernel, stride 1 and no padding.
    fn pointwise(&self) -> ConvShape {
        ConvShape {
            kernel: [1, 1],
            stride: [1, 1],
            padding: [0, 0],
            dilation: [1, 1],
            ..*self
        }
    }

    /// Images per product where the weights outweigh an image's taps many times (the deep
    /// layers, the cube faces: at least 16 output channels per output pixel): per-image products
    /// would spend more time packing the weights (`gemm` packs them on every call) than
    /// multiplying. Such images' taps go side by side into one matrix of at most
    /// [`BATCH_FLOATS`]; 1 otherwise, where per-image tiles parallelise better and stay in cache.
    /// (The threshold is measured: at 8 channels per pixel one product is already slower.)
    pub(crate) fn images_per_product(&self) -> usize {
        let p = self.pixels_out();
        if 16 * p > self.channels_out {
            return 1;
        }
        (BATCH_FLOATS / (self.taps() * p).max(1)).clamp(1, self.batch.max(1))
    }

    /// Output rows per im2col tile.
    fn tile_rows(&self) -> usize {
        let width = self.out[1].max(1);
        let by_cache = TILE_FLOATS / (self.taps() * width).max(1);
        let by_width = MIN_TILE_PIXELS.div_ceil(width);
        by_cache.max(by_width).clamp(1, self.out[0].max(1))
    }

    /// The output row ranges of the tiles of one image.
    fn tiles(&self) -> Vec<Range<usize>> {
        let rows = self.tile_rows();
        (0..self.out[0])
            .step_by(rows)
            .map(|r| r..(r + rows).min(self.out[0]))
            .collect()
    }

    /// Output columns `q` whose input column `q·stride + offset − padding` lies in the image.
    fn valid_columns(&self, offset: usize) -> Range<usize> {
        let (s, p, w) = (self.stride[1], self.padding[1], self.input[1]);
        let first = p.saturating_sub(offset).div_ceil(s);
        let end = (w + p).saturating_sub(offset).div_ceil(s).min(self.out[1]);
        first.min(end)..end
    }

    /// The convolution whose forward pass is this one's input gradient, for stride 1 and
    /// dilation 1 with a kernel larger than 1×1 and at most `kernel − 1` padding on each side:
    /// `dx = conv(dy, w̃)`, the "full" convolution of the output gradient by the rotated kernel
    /// [`rotated_weights`] with padding `kernel − 1 − padding` (the padding after follows from
    /// the sizes). The forward kernel's tiles run this faster than the im2col scatter of
    /// [`backward_input`]'s general path (measured on every stride-1 3×3 of UniFuse R18 at
    /// 2×3×256×512, e.g. 6.7 against 13.1 ms on 2×512×8×16).
    fn input_gradient_as_forward(&self) -> Option<ConvShape> {
        let fits = (0..2).all(|i| {
            let after =
                (self.out[i] + self.kernel[i] - 1).checked_sub(self.input[i] + self.padding[i]);
            self.padding[i] < self.kernel[i] && after.is_some_and(|a| a < self.kernel[i])
        });
        let plain = self.stride == [1, 1] && self.dilation == [1, 1] && self.kernel != [1, 1];
        (plain && fits).then(|| ConvShape {
            batch: self.batch,
            channels_in: self.channels_out,
            input: self.out,
            channels_out: self.channels_in,
            kernel: self.kernel,
            stride: [1, 1],
            padding: [0, 1].map(|i| self.kernel[i] - 1 - self.padding[i]),
            dilation: [1, 1],
            out: self.input,
        })
    }

    /// The input row of output row `r` and kernel row `i`, if inside the image.
    fn input_row(&self, r: usize, i: usize) -> Option<usize> {
        (r * self.stride[0] + i * self.dilation[0])
            .checked_sub(self.padding[0])
            .filter(|&h| h < self.input[0])
    }
}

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
    let (k, p, o) = (g.taps(), g.pixels_out(), g.channels_out);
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
    let bias = affine.prefill();
    if g.is_pointwise() {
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
                    data: &w[rows.start * k..],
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
        return;
    }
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
                    weights_t(&cb),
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
    });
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
