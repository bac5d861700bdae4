//! Image resizing with the semantics of OpenCV's `cv2.resize`, which the reference uses on every
//! sample (UniFuse `datasets/*.py`, `__getitem__`): RGB `INTER_CUBIC` or `INTER_LINEAR`, depth
//! `INTER_NEAREST`.
//!
//! * Nearest: source index `floor(dst · src/dst)` (every 2nd or 4th pixel, not block centres).
//! * Linear and cubic: half-pixel centres, `x_src = (x_dst + 0.5) · src/dst − 0.5`, border
//!   pixels replicated; cubic uses Keys' kernel with `A = −0.75`.
//!
//! Computed in `f32` (OpenCV uses fixed point on `uint8`, so a value can differ by one level
//! after rounding back to 8 bit). Separable: rows first, then columns, as OpenCV does.

use pano_geometry::Image;

/// A `cv2.resize` interpolation mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    /// `INTER_NEAREST` (depth).
    Nearest,
    /// `INTER_LINEAR` (bilinear).
    Linear,
    /// `INTER_CUBIC` (bicubic, `A = −0.75`).
    Cubic,
}

/// Source taps of one axis: `taps` indices and weights per destination index.
struct Axis {
    taps: usize,
    index: Vec<usize>,
    weight: Vec<f32>,
}

fn cubic_coeffs(x: f32) -> [f32; 4] {
    const A: f32 = -0.75;
    let c0 = ((A * (x + 1.0) - 5.0 * A) * (x + 1.0) + 8.0 * A) * (x + 1.0) - 4.0 * A;
    let c1 = ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
    let c2 = ((A + 2.0) * (1.0 - x) - (A + 3.0)) * (1.0 - x) * (1.0 - x) + 1.0;
    [c0, c1, c2, 1.0 - c0 - c1 - c2]
}

fn axis(src: usize, dst: usize, filter: Filter) -> Axis {
    // OpenCV: inv_scale = dst/src, scale = 1/inv_scale, in double.
    let scale = 1.0 / (dst as f64 / src as f64);
    let last = src as i64 - 1;
    let clamp = |i: i64| i.clamp(0, last) as usize;
    let taps = match filter {
        Filter::Nearest => 1,
        Filter::Linear => 2,
        Filter::Cubic => 4,
    };
    let mut index = Vec::with_capacity(dst * taps);
    let mut weight = Vec::with_capacity(dst * taps);
    for d in 0..dst {
        match filter {
            Filter::Nearest => {
                index.push(clamp((d as f64 * scale).floor() as i64));
                weight.push(1.0);
            }
            Filter::Linear | Filter::Cubic => {
                let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
                let mut s = f.floor() as i64;
                let mut t = f - s as f32;
                if filter == Filter::Linear {
                    if s < 0 {
                        (s, t) = (0, 0.0);
                    }
                    if s >= last {
                        (s, t) = (last, 0.0);
                    }
                    index.extend([clamp(s), clamp(s + 1)]);
                    weight.extend([1.0 - t, t]);
                } else {
                    index.extend((-1..=2).map(|k| clamp(s + k)));
                    weight.extend(cubic_coeffs(t));
                }
            }
        }
    }
    Axis {
        taps,
        index,
        weight,
    }
}

/// The horizontal pass for `C` channels (unrolled per pixel).
fn rows<const C: usize>(img: &Image, width: usize, ax: &Axis) -> Vec<f32> {
    let mut tmp = Vec::with_capacity(img.height * width * C);
    for src in img.data.chunks_exact(img.width * C) {
        for x in 0..width {
            let mut acc = [0f32; C];
            for k in x * ax.taps..(x + 1) * ax.taps {
                let (i, w) = (ax.index[k] * C, ax.weight[k]);
                for ch in 0..C {
                    acc[ch] += w * src[i + ch];
                }
            }
            tmp.extend_from_slice(&acc);
        }
    }
    tmp
}

/// The horizontal pass for any channel count.
fn rows_any(img: &Image, width: usize, ax: &Axis) -> Vec<f32> {
    let c = img.channels;
    let mut tmp = vec![0f32; img.height * width * c];
    for (src, dst) in img
        .data
        .chunks_exact(img.width * c)
        .zip(tmp.chunks_exact_mut(width * c))
    {
        for x in 0..width {
            let px = &mut dst[x * c..(x + 1) * c];
            for k in x * ax.taps..(x + 1) * ax.taps {
                let (i, w) = (ax.index[k], ax.weight[k]);
                for (d, s) in px.iter_mut().zip(&src[i * c..(i + 1) * c]) {
                    *d += w * s;
                }
            }
        }
    }
    tmp
}

/// Resize `img` to `height × width` with `filter`, as `cv2.resize(img, (width, height),
/// interpolation=filter)` does. Same size: a copy.
pub fn resize(img: &Image, height: usize, width: usize, filter: Filter) -> Image {
    assert!(height > 0 && width > 0, "resize to an empty image");
    if (img.height, img.width) == (height, width) {
        return img.clone();
    }
    let c = img.channels;
    // Rows: src_h × width.
    let ax = axis(img.width, width, filter);
    let tmp = match c {
        1 => rows::<1>(img, width, &ax),
        3 => rows::<3>(img, width, &ax),
        _ => rows_any(img, width, &ax),
    };
    // Columns: height × width.
    let ay = axis(img.height, height, filter);
    let row_len = width * c;
    let mut out = vec![0f32; height * row_len];
    for y in 0..height {
        let dst = &mut out[y * row_len..(y + 1) * row_len];
        for k in 0..ay.taps {
            let (i, w) = (ay.index[y * ay.taps + k], ay.weight[y * ay.taps + k]);
            for (d, s) in dst.iter_mut().zip(&tmp[i * row_len..(i + 1) * row_len]) {
                *d += w * s;
            }
        }
    }
    Image::new(height, width, c, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: &[f32]) -> Image {
        Image::new(1, v.len(), 1, v.to_vec())
    }

    /// OpenCV nearest picks floor(dst · scale): 8 → 4 takes 0, 2, 4, 6; 3 → 2 takes 0, 1.
    #[test]
    fn nearest_takes_floor_indices() {
        let src: Vec<f32> = (0..8).map(|v| v as f32).collect();
        let out = resize(&row(&src), 1, 4, Filter::Nearest);
        assert_eq!(out.data, vec![0.0, 2.0, 4.0, 6.0]);
        let out = resize(&row(&[10.0, 20.0, 30.0]), 1, 2, Filter::Nearest);
        assert_eq!(out.data, vec![10.0, 20.0]);
        // Up: 2 → 4 repeats.
        let out = resize(&row(&[1.0, 2.0]), 1, 4, Filter::Nearest);
        assert_eq!(out.data, vec![1.0, 1.0, 2.0, 2.0]);
    }

    /// Linear, 4 → 2: x_src = 0.5 and 2.5 (pair averages); up 2 → 4: x_src = −0.25 (clamped),
    /// 0.25, 0.75, 1.25 (clamped): 1, 1.25, 1.75, 2.
    #[test]
    fn linear_uses_half_pixel_centres_and_replicated_borders() {
        let out = resize(&row(&[0.0, 2.0, 4.0, 8.0]), 1, 2, Filter::Linear);
        assert_eq!(out.data, vec![1.0, 6.0]);
        let out = resize(&row(&[1.0, 2.0]), 1, 4, Filter::Linear);
        assert_eq!(out.data, vec![1.0, 1.25, 1.75, 2.0]);
    }

    /// Cubic, 8 → 4: x_src = 2d + 0.5, weights at t = 0.5 are (−0.09375, 0.59375, 0.59375,
    /// −0.09375) by hand from Keys' kernel with A = −0.75; borders replicate.
    #[test]
    fn cubic_matches_hand_computed_weights() {
        assert_eq!(cubic_coeffs(0.5), [-0.09375, 0.59375, 0.59375, -0.09375]);
        assert_eq!(cubic_coeffs(0.0), [0.0, 1.0, 0.0, 0.0]);
        let src: Vec<f32> = (0..8).map(|v| (v * v) as f32).collect();
        let out = resize(&row(&src), 1, 4, Filter::Cubic);
        let w = [-0.09375f32, 0.59375, 0.59375, -0.09375];
        let at = |i: i64| src[i.clamp(0, 7) as usize];
        for d in 0..4i64 {
            let s = 2 * d;
            let want: f32 = (0..4).map(|k| w[k as usize] * at(s - 1 + k)).sum();
            assert!(
                (out.data[d as usize] - want).abs() < 1e-4,
                "{d}: {out:?} vs {want}"
            );
        }
        // A constant stays constant (weights sum to 1), in 2-D too.
        let flat = Image::new(6, 10, 3, vec![0.25; 180]);
        let out = resize(&flat, 3, 7, Filter::Cubic);
        assert!(out.data.iter().all(|v| (v - 0.25).abs() < 1e-6));
    }
}
