//! Resampling maps between ERP images and cube strips, built once per size and applied to any
//! number of images (here on the CPU, or on a device with [`crate::tensor::Resampler`]).

use rayon::prelude::*;

use crate::cube::{Face, face_type, face_uv};
use crate::image::Image;
use crate::sphere::Erp;

/// How a map interpolates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interp {
    /// Bilinear over the four neighbours (RGB, features).
    Bilinear,
    /// The nearest pixel (depth, labels): values are never mixed.
    Nearest,
}

/// A gather table: each destination pixel is a weighted sum of `taps` source pixels.
///
/// `index[p·taps + k]` is the flat source pixel (`row · src_width + col`) of tap `k` of
/// destination pixel `p` (row-major), `weight[p·taps + k]` its weight; weights of a pixel sum to 1.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleMap {
    /// Source rows.
    pub src_height: usize,
    /// Source columns.
    pub src_width: usize,
    /// Destination rows.
    pub dst_height: usize,
    /// Destination columns.
    pub dst_width: usize,
    /// Source pixels per destination pixel: 4 (bilinear) or 1 (nearest).
    pub taps: usize,
    /// Flat source pixel of each tap.
    pub index: Vec<u32>,
    /// Weight of each tap.
    pub weight: Vec<f32>,
}

/// The source pixels and weights along one axis for a continuous coordinate `p` (pixel centres
/// at integers) on an axis of `n` pixels: periodic if `wrap`, else clamped to the border.
fn axis_taps(p: f64, n: usize, wrap: bool, interp: Interp) -> ([usize; 2], [f64; 2]) {
    let last = (n - 1) as f64;
    match (interp, wrap) {
        (Interp::Nearest, true) => (
            [(p.round() as i64).rem_euclid(n as i64) as usize; 2],
            [1.0, 0.0],
        ),
        (Interp::Nearest, false) => ([p.round().clamp(0.0, last) as usize; 2], [1.0, 0.0]),
        (Interp::Bilinear, true) => {
            let f = p.floor();
            let i0 = (f as i64).rem_euclid(n as i64) as usize;
            ([i0, (i0 + 1) % n], [1.0 - (p - f), p - f])
        }
        (Interp::Bilinear, false) => {
            let p = p.clamp(0.0, last);
            let i0 = p.floor() as usize;
            (
                [i0, (i0 + 1).min(n - 1)],
                [1.0 - (p - i0 as f64), p - i0 as f64],
            )
        }
    }
}

impl SampleMap {
    fn with_capacity(src: (usize, usize), dst: (usize, usize), interp: Interp) -> Self {
        let taps = match interp {
            Interp::Bilinear => 4,
            Interp::Nearest => 1,
        };
        let n = dst.0 * dst.1 * taps;
        Self {
            src_height: src.0,
            src_width: src.1,
            dst_height: dst.0,
            dst_width: dst.1,
            taps,
            index: Vec::with_capacity(n),
            weight: Vec::with_capacity(n),
        }
    }

    /// Append the taps of one destination pixel from per-axis taps; `col_offset` shifts the
    /// columns (the face's place in a strip).
    fn push(
        &mut self,
        rows: ([usize; 2], [f64; 2]),
        cols: ([usize; 2], [f64; 2]),
        col_offset: usize,
    ) {
        let flat = |r: usize, c: usize| (r * self.src_width + col_offset + c) as u32;
        let ((ry, wy), (cx, wx)) = (rows, cols);
        if self.taps == 1 {
            self.index.push(flat(ry[0], cx[0]));
            self.weight.push(1.0);
            return;
        }
        for (r, w_r) in ry.into_iter().zip(wy) {
            for (c, w_c) in cx.into_iter().zip(wx) {
                self.index.push(flat(r, c));
                self.weight.push((w_r * w_c) as f32);
            }
        }
    }

    /// The reference's E2C sample coordinates `(coor_x, coor_y)` in an `erp_h × erp_w` image for
    /// every pixel of the `face_size × 6·face_size` strip F R B L U D (row-major; UniFuse
    /// `datasets/util.py::Equirec2Cube`).
    pub fn e2c_coords(erp_h: usize, erp_w: usize, face_size: usize) -> Vec<(f64, f64)> {
        assert!(face_size > 0, "the face size must be at least 1");
        let erp = Erp::new(erp_h, erp_w);
        let strip_w = 6 * face_size;
        (0..face_size * strip_w)
            .map(|p| {
                let (row, col) = (p / strip_w, p % strip_w);
                let face = Face::ALL[col / face_size];
                erp.to_pixel(face.direction(row, col % face_size, face_size).lonlat())
            })
            .collect()
    }

    /// ERP (`erp_h × erp_w`) → strip F R B L U D (`face_size × 6·face_size`), UniFuse
    /// `datasets/util.py::Equirec2Cube`.
    ///
    /// Longitude wraps around the seam and latitude clamps at the poles. For the reference's sizes
    /// (`erp_w = 2·erp_h`, `face_size = erp_h/2`) every sample lies inside the image, so this is
    /// exactly the reference's `map_coordinates(order=1)` (without its rounding to `uint8`).
    pub fn e2c(erp_h: usize, erp_w: usize, face_size: usize, interp: Interp) -> Self {
        let mut map = Self::with_capacity((erp_h, erp_w), (face_size, 6 * face_size), interp);
        for (x, y) in Self::e2c_coords(erp_h, erp_w, face_size) {
            map.push(
                axis_taps(y, erp_h, false, interp),
                axis_taps(x, erp_w, true, interp),
                0,
            );
        }
        map
    }

    /// The E2C of a network input (`erp_h × erp_w`): bilinear, faces of `erp_h / 2` pixels, the
    /// cube strip both UniFuse encoders see (UniFuse `datasets/util.py::Equirec2Cube`, built by
    /// every dataset with `cube_h = equi_h // 2`).
    pub fn network_e2c(erp_h: usize, erp_w: usize) -> Self {
        Self::e2c(erp_h, erp_w, erp_h / 2, Interp::Bilinear)
    }

    /// Strip F R B L U D (`face_size × 6·face_size`) → ERP (`erp_h × erp_w`), UniFuse
    /// `networks/layers.py::Cube2Equirec`: each ERP pixel samples the face [`face_type`] assigns it
    /// at [`face_uv`], with `align_corners = true` (u = −1 is the centre of the face's first
    /// column) and border clamping; faces never blend.
    pub fn c2e(face_size: usize, erp_h: usize, erp_w: usize, interp: Interp) -> Self {
        assert!(face_size > 0, "the face size must be at least 1");
        let mut map = Self::with_capacity((face_size, 6 * face_size), (erp_h, erp_w), interp);
        let tp = face_type(erp_h, erp_w);
        let scale = (face_size - 1) as f64 / 2.0;
        for (face, (u, v)) in tp.iter().zip(face_uv(&tp, erp_h, erp_w)) {
            let rows = axis_taps((v + 1.0) * scale, face_size, false, interp);
            let cols = axis_taps((u + 1.0) * scale, face_size, false, interp);
            map.push(rows, cols, face.index() * face_size);
        }
        map
    }

    /// Resample `src` (which must have the map's source size) into a new image.
    pub fn apply(&self, src: &Image) -> Image {
        assert_eq!(
            (src.height, src.width),
            (self.src_height, self.src_width),
            "image size does not match the map's source size"
        );
        let (c, t) = (src.channels, self.taps);
        let mut out = Image::zeros(self.dst_height, self.dst_width, c);
        let row_len = (self.dst_width * c).max(1);
        out.data
            .par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(row, dst)| {
                let taps = row * self.dst_width * t..(row + 1) * self.dst_width * t;
                let (index, weight) = (&self.index[taps.clone()], &self.weight[taps]);
                for ((px, ii), ww) in dst
                    .chunks_exact_mut(c)
                    .zip(index.chunks_exact(t))
                    .zip(weight.chunks_exact(t))
                {
                    for (&i, &w) in ii.iter().zip(ww) {
                        let s = &src.data[i as usize * c..][..c];
                        for (d, v) in px.iter_mut().zip(s) {
                            *d += w * v;
                        }
                    }
                }
            });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// A vector printed by the reference's code: `Equirec2Cube(8, 16, 4)` sample coordinates of the
    /// F and U faces.
    #[test]
    fn e2c_coords_match_spec_vector() {
        let coords = SampleMap::e2c_coords(8, 16, 4);
        let at = |face: usize, r: usize, c: usize| coords[r * 24 + face * 4 + c];
        let f_x = [5.5, 6.6807, 8.3193, 9.5];
        let f_y = [
            [1.9327, 1.567, 1.567, 1.9327],
            [2.9105, 2.7201, 2.7201, 2.9105],
            [4.0895, 4.2799, 4.2799, 4.0895],
            [5.0673, 5.433, 5.433, 5.0673],
        ];
        let u_x = [
            [1.5, 0.3193, 14.6807, 13.5],
            [2.6807, 1.5, 13.5, 12.3193],
            [4.3193, 5.5, 9.5, 10.6807],
            [5.5, 6.6807, 8.3193, 9.5],
        ];
        let u_y = [
            [1.9327, 1.567, 1.567, 1.9327],
            [1.567, 0.6218, 0.6218, 1.567],
            [1.567, 0.6218, 0.6218, 1.567],
            [1.9327, 1.567, 1.567, 1.9327],
        ];
        for r in 0..4 {
            for c in 0..4 {
                let (x, y) = at(0, r, c);
                assert!(
                    close(x, f_x[c], 6e-5) && close(y, f_y[r][c], 6e-5),
                    "F ({r},{c}): {x},{y}"
                );
                let (x, y) = at(4, r, c);
                assert!(
                    close(x, u_x[r][c], 6e-5) && close(y, u_y[r][c], 6e-5),
                    "U ({r},{c}): {x},{y}"
                );
            }
        }
    }

    /// The test image of the reference's vectors, `img[i, j, c] = (16i + 3j + 50c) mod 256`, scaled
    /// to `[0, 1]`.
    fn integer_image() -> Image {
        let mut img = Image::zeros(8, 16, 3);
        for i in 0..8 {
            for j in 0..16 {
                for c in 0..3 {
                    img.data[(i * 16 + j) * 3 + c] =
                        ((16 * i + 3 * j + 50 * c) % 256) as f32 / 255.0;
                }
            }
        }
        img
    }

    const E2C_CH0: [[u8; 24]; 4] = [
        [
            47, 45, 50, 59, 59, 57, 62, 71, 71, 69, 26, 35, 35, 33, 38, 47, 35, 26, 69, 71, 98,
            107, 112, 110,
        ],
        [
            63, 64, 68, 75, 75, 76, 80, 87, 87, 88, 44, 51, 51, 52, 56, 63, 33, 14, 50, 62, 100,
            119, 131, 119,
        ],
        [
            82, 89, 93, 94, 94, 101, 105, 106, 106, 113, 69, 70, 70, 77, 81, 82, 38, 26, 38, 57,
            95, 107, 143, 124,
        ],
        [
            98, 107, 112, 110, 110, 119, 124, 122, 122, 131, 88, 86, 86, 95, 100, 98, 47, 45, 50,
            59, 86, 88, 131, 122,
        ],
    ];

    /// A vector printed by the reference's code: E2C of the integer image, rounded to `uint8` as
    /// the reference does, channel 0.
    #[test]
    fn e2c_of_integer_image_matches_spec_vector() {
        let mut strip = SampleMap::e2c(8, 16, 4, Interp::Bilinear).apply(&integer_image());
        strip.quantize_u8();
        for r in 0..4 {
            let got: Vec<u8> = (0..24)
                .map(|c| (strip.get(r, c, 0) * 255.0).round() as u8)
                .collect();
            assert_eq!(got, E2C_CH0[r], "strip row {r}");
        }
    }

    /// A vector printed by the reference's code: C2E of that (rounded) strip back to 8 × 16,
    /// channel 0, rows 0 and 3, to 1e-4.
    #[test]
    fn c2e_of_strip_matches_spec_vector() {
        let mut strip = Image::zeros(4, 24, 1);
        for r in 0..4 {
            for c in 0..24 {
                strip.data[r * 24 + c] = E2C_CH0[r][c] as f32;
            }
        }
        let erp = SampleMap::c2e(4, 8, 16, Interp::Bilinear).apply(&strip);
        let row0 = [
            30.1942, 27.0347, 25.059, 24.5679, 25.3856, 27.0329, 29.0086, 31.0118, 32.9882,
            34.9914, 36.9671, 38.6144, 39.4321, 38.941, 36.9653, 33.8058,
        ];
        let row3 = [
            57.7664, 50.6194, 54.6012, 57.7012, 60.0881, 62.6194, 66.6012, 69.7012, 72.0881,
            74.6194, 78.6012, 81.7012, 84.0881, 86.6194, 90.6012, 84.0229,
        ];
        for c in 0..16 {
            assert!(
                close(erp.get(0, c, 0) as f64, row0[c], 1e-4),
                "row 0 col {c}: {}",
                erp.get(0, c, 0)
            );
            assert!(
                close(erp.get(3, c, 0) as f64, row3[c], 1e-4),
                "row 3 col {c}: {}",
                erp.get(3, c, 0)
            );
        }
    }

    fn smooth(h: usize, w: usize) -> Image {
        // A smooth function of the direction (so continuous across the seam and the poles).
        let erp = Erp::new(h, w);
        let mut img = Image::zeros(h, w, 1);
        for r in 0..h {
            for c in 0..w {
                let d = erp.pixel_centre(r, c).dir();
                img.data[r * w + c] = (0.5 + 0.3 * d.x + 0.2 * d.y * d.z - 0.1 * d.z) as f32;
            }
        }
        img
    }

    /// e2c then c2e reproduces a smooth image away from the poles: at 128 × 256 with faces of 64,
    /// within 2e-3 between latitudes ±60° (the function's range is about 1).
    #[test]
    fn e2c_then_c2e_round_trip_on_a_smooth_image() {
        let (h, w, n) = (128, 256, 64);
        let img = smooth(h, w);
        let strip = SampleMap::e2c(h, w, n, Interp::Bilinear).apply(&img);
        let back = SampleMap::c2e(n, h, w, Interp::Bilinear).apply(&strip);
        let mut worst: f32 = 0.0;
        for r in h / 6..h - h / 6 {
            for c in 0..w {
                worst = worst.max((back.get(r, c, 0) - img.get(r, c, 0)).abs());
            }
        }
        assert!(worst < 2e-3, "round-trip error {worst}");
    }

    #[test]
    fn e2c_samples_across_the_seam_continuously() {
        // The Back face straddles lon ±180°: its middle columns must be as smooth as elsewhere.
        let (h, w, n) = (64, 128, 32);
        let strip = SampleMap::e2c(h, w, n, Interp::Bilinear).apply(&smooth(h, w));
        let back = 2 * n;
        let jump =
            |c: usize| (strip.get(n / 2, back + c + 1, 0) - strip.get(n / 2, back + c, 0)).abs();
        let at_seam = jump(n / 2 - 1);
        let typical = jump(n / 4);
        assert!(
            at_seam < 3.0 * typical + 1e-4,
            "seam step {at_seam} vs {typical}"
        );
    }

    #[test]
    fn nearest_map_copies_source_values() {
        let img = integer_image();
        let strip = SampleMap::e2c(8, 16, 4, Interp::Nearest).apply(&img);
        for v in strip.data.chunks(3) {
            assert!(
                img.data.chunks(3).any(|s| s == v),
                "{v:?} is not a source pixel"
            );
        }
    }

    #[test]
    fn weights_of_each_pixel_sum_to_one() {
        let map = SampleMap::c2e(5, 16, 32, Interp::Bilinear);
        for w in map.weight.chunks(4) {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
    }
}
