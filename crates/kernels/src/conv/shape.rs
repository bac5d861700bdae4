//! The shape of a convolution and how its work is tiled.

use std::ops::Range;

/// Floats of one im2col tile (256 KiB), so a tile and the weights' packed panel share L2.
pub(super) const TILE_FLOATS: usize = 1 << 16;

/// The fewest output pixels per tile: narrower products waste the multiply kernels.
pub(super) const MIN_TILE_PIXELS: usize = 256;

/// Floats of a taps matrix holding several images side by side (4 MiB).
pub(super) const BATCH_FLOATS: usize = TILE_FLOATS * 16;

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
    pub(super) fn taps(&self) -> usize {
        self.channels_in * self.kernel[0] * self.kernel[1]
    }

    pub(super) fn pixels_in(&self) -> usize {
        self.input[0] * self.input[1]
    }

    pub(super) fn pixels_out(&self) -> usize {
        self.out[0] * self.out[1]
    }

    /// A 1×1 convolution with stride 1 and no padding: the image itself is the im2col matrix.
    pub(super) fn is_pointwise(&self) -> bool {
        self.kernel == [1, 1]
            && self.stride == [1, 1]
            && self.padding == [0, 0]
            && self.out == self.input
    }

    /// For a 1×1 image and output (the cube faces' deepest layer), the one kernel tap that reads
    /// the pixel, all others reading padding: the convolution is then the 1×1 convolution
    /// [`Self::pointwise`] with that tap's weights ([`tap_weights`]), a ninth of the work of a 3×3.
    pub(super) fn single_tap(&self) -> Option<usize> {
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
    pub(super) fn pointwise(&self) -> ConvShape {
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
    pub(super) fn tile_rows(&self) -> usize {
        let width = self.out[1].max(1);
        let by_cache = TILE_FLOATS / (self.taps() * width).max(1);
        let by_width = MIN_TILE_PIXELS.div_ceil(width);
        by_cache.max(by_width).clamp(1, self.out[0].max(1))
    }

    /// The output row ranges of the tiles of one image.
    pub(super) fn tiles(&self) -> Vec<Range<usize>> {
        let rows = self.tile_rows();
        (0..self.out[0])
            .step_by(rows)
            .map(|r| r..(r + rows).min(self.out[0]))
            .collect()
    }

    /// Output columns `q` whose input column `q·stride + offset − padding` lies in the image.
    pub(super) fn valid_columns(&self, offset: usize) -> Range<usize> {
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
    pub(super) fn input_gradient_as_forward(&self) -> Option<ConvShape> {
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
    pub(super) fn input_row(&self, r: usize, i: usize) -> Option<usize> {
        (r * self.stride[0] + i * self.dilation[0])
            .checked_sub(self.padding[0])
            .filter(|&h| h < self.input[0])
    }
}
