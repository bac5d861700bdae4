//! A minimal float image buffer: the unit the CPU resampling works on.

/// An image of `height × width` pixels with `channels` interleaved `f32` values per pixel
/// (row-major HWC). RGB is in `[0, 1]` by convention, depth in metres; resampling does not care.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Values per pixel.
    pub channels: usize,
    /// `height · width · channels` values, HWC.
    pub data: Vec<f32>,
}

impl Image {
    /// An image over `data` (HWC). Panics if the length does not match.
    pub fn new(height: usize, width: usize, channels: usize, data: Vec<f32>) -> Self {
        assert_eq!(
            data.len(),
            height * width * channels,
            "image data length for {height}×{width}×{channels}"
        );
        Self {
            height,
            width,
            channels,
            data,
        }
    }

    /// An all-zero image.
    pub fn zeros(height: usize, width: usize, channels: usize) -> Self {
        Self::new(
            height,
            width,
            channels,
            vec![0.0; height * width * channels],
        )
    }

    /// The value of channel `ch` at (`row`, `col`).
    pub fn get(&self, row: usize, col: usize, ch: usize) -> f32 {
        self.data[(row * self.width + col) * self.channels + ch]
    }

    /// The `h × w` block whose top-left pixel is (`row`, `col`).
    pub fn crop(&self, row: usize, col: usize, h: usize, w: usize) -> Image {
        assert!(
            row + h <= self.height && col + w <= self.width,
            "crop outside the image"
        );
        let c = self.channels;
        let mut data = Vec::with_capacity(h * w * c);
        for r in row..row + h {
            let start = (r * self.width + col) * c;
            data.extend_from_slice(&self.data[start..start + w * c]);
        }
        Image::new(h, w, c, data)
    }

    /// Copy `src` into this image with its top-left pixel at (`row`, `col`).
    pub fn paste(&mut self, src: &Image, row: usize, col: usize) {
        assert!(
            src.channels == self.channels
                && row + src.height <= self.height
                && col + src.width <= self.width,
            "paste outside the image or with another channel count"
        );
        let c = self.channels;
        for r in 0..src.height {
            let dst = ((row + r) * self.width + col) * c;
            self.data[dst..dst + src.width * c]
                .copy_from_slice(&src.data[r * src.width * c..(r + 1) * src.width * c]);
        }
    }

    /// Round every value in `[0, 1]` to the nearest of the 256 levels of an 8-bit image (and clip),
    /// as the reference does when its E2C returns `uint8` (UniFuse
    /// `datasets/util.py::Equirec2Cube`). Resampling never does this by itself.
    pub fn quantize_u8(&mut self) {
        for v in &mut self.data {
            *v = (*v * 255.0).round().clamp(0.0, 255.0) / 255.0;
        }
    }
}
