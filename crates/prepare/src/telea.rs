//! Image inpainting by the fast marching method: A. Telea, "An Image Inpainting Technique Based
//! on the Fast Marching Method", Journal of Graphics Tools 9(1), 2004, in the form OpenCV's
//! `INPAINT_TELEA` computes it (opencv/opencv `modules/photo/src/inpaint.cpp`, `cv::inpaint`
//! and `icvTeleaInpaintFMM`), which is what the reference's Stanford2D3D preprocessing ran.
//!
//! The hole is filled from its boundary inwards in order of the arrival time `T` of a front
//! moving at unit speed (the paper's fast marching, §3: `solve` on the four quadrants of
//! 4-neighbours). Each pixel `p` is filled from the pixels `q` with a value within the
//! (integer) `radius`, weighted by the paper's three factors (§2) in OpenCV's form, with
//! `r = p − q`:
//!
//! * `dir = |r · ∇T(p)|`, taken as 10⁻⁶ when `|r · ∇T(p)| ≤ 0.01`,
//! * `dst = 1/|r|³`,
//! * `lev = 1/(1 + |T(q) − T(p)|)`, where outside the hole `T` is minus the distance from the
//!   hole's boundary (a second march outwards, over the ring of pixels within `radius`).
//!
//! The paper's first-order term `∇I(q)·(p − q)` enters only as OpenCV bounds it, as the unit
//! vector `J/|J|` with `J = −Σ w ∇I(q) ⊙ r`, whose two components are added to the weighted
//! mean (at most ±√2 levels); extrapolating with the full term, as the paper writes it, runs
//! away in holes a few tens of pixels wide. Gradients are differences over neighbours with a
//! value: central (`×2`, as OpenCV has it, which only weighs central against one-sided
//! differences inside `J/|J|`), one-sided, or 0. Values are 8-bit throughout; each filled
//! pixel is `saturate(round_half_even(mean + J_x/|J| + J_y/|J| + 0.5))`, OpenCV's rounding.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Flag {
    /// Has a value and a final `T`.
    Known,
    /// Has a value; on the front.
    Band,
    /// Still to be reached.
    Inside,
}

/// `T` as an orderable heap key (never NaN).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Key(f32);
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

type Heap = BinaryHeap<Reverse<(Key, usize)>>;

/// `T` of pixels not reached yet.
const FAR: f32 = 1e6;

/// A grid of flags and arrival times.
struct March {
    h: usize,
    w: usize,
    flag: Vec<Flag>,
    t: Vec<f32>,
}

impl March {
    fn index(&self, r: isize, c: isize) -> Option<usize> {
        (r >= 0 && c >= 0 && (r as usize) < self.h && (c as usize) < self.w)
            .then(|| r as usize * self.w + c as usize)
    }

    fn has_value(&self, r: isize, c: isize) -> bool {
        self.index(r, c)
            .is_some_and(|k| self.flag[k] != Flag::Inside)
    }

    /// The paper's `solve` for the quadrant of neighbours `a` (vertical) and `b` (horizontal).
    fn solve(&self, a: (isize, isize), b: (isize, isize)) -> f32 {
        let t = |p: (isize, isize)| {
            self.index(p.0, p.1)
                .filter(|&k| self.flag[k] != Flag::Inside)
                .map(|k| self.t[k])
        };
        match (t(a), t(b)) {
            (Some(t1), Some(t2)) if (t1 - t2).abs() >= 1.0 => 1.0 + t1.min(t2),
            (Some(t1), Some(t2)) => (t1 + t2 + (2.0 - (t1 - t2) * (t1 - t2)).sqrt()) / 2.0,
            (Some(t1), None) => 1.0 + t1,
            (None, Some(t2)) => 1.0 + t2,
            (None, None) => 1.0 + FAR,
        }
    }

    fn arrival(&self, r: isize, c: isize) -> f32 {
        let (up, down, left, right) = ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1));
        self.solve(up, left)
            .min(self.solve(down, left))
            .min(self.solve(up, right))
            .min(self.solve(down, right))
    }

    /// Difference of `f` along (dr, dc) at (r, c) over neighbours with a value: central
    /// (times `central`), one-sided, or 0.
    fn diff(
        &self,
        r: isize,
        c: isize,
        (dr, dc): (isize, isize),
        central: f32,
        f: &dyn Fn(usize) -> f32,
    ) -> f32 {
        let here = self.index(r, c).expect("a pixel of the grid");
        let before = self
            .index(r - dr, c - dc)
            .filter(|&k| self.flag[k] != Flag::Inside);
        let after = self
            .index(r + dr, c + dc)
            .filter(|&k| self.flag[k] != Flag::Inside);
        match (before, after) {
            (Some(a), Some(b)) => (f(b) - f(a)) * central,
            (None, Some(b)) => f(b) - f(here),
            (Some(a), None) => f(here) - f(a),
            (None, None) => 0.0,
        }
    }

    /// March from the pixels in `heap` over the `Inside` ones, calling `reach` on each pixel
    /// when its `T` is known and before it joins the band.
    fn run(&mut self, heap: &mut Heap, mut reach: impl FnMut(&Self, isize, isize)) {
        while let Some(Reverse((_, k))) = heap.pop() {
            if self.flag[k] == Flag::Known {
                continue;
            }
            self.flag[k] = Flag::Known;
            let (r, c) = ((k / self.w) as isize, (k % self.w) as isize);
            for (nr, nc) in [(r - 1, c), (r, c - 1), (r + 1, c), (r, c + 1)] {
                let Some(n) = self.index(nr, nc) else {
                    continue;
                };
                if self.flag[n] != Flag::Inside {
                    continue;
                }
                self.t[n] = self.arrival(nr, nc);
                reach(self, nr, nc);
                self.flag[n] = Flag::Band;
                heap.push(Reverse((Key(self.t[n]), n)));
            }
        }
    }
}

/// `mask` dilated by the square of side `2·radius + 1`.
fn dilate_square(mask: &[bool], h: usize, w: usize, radius: usize) -> Vec<bool> {
    let mut rows = vec![false; h * w];
    for y in 0..h {
        for x in 0..w {
            let (lo, hi) = (x.saturating_sub(radius), (x + radius).min(w - 1));
            rows[y * w + x] = mask[y * w + lo..=y * w + hi].iter().any(|&m| m);
        }
    }
    (0..h * w)
        .map(|k| {
            let (y, x) = (k / w, k % w);
            (y.saturating_sub(radius)..=(y + radius).min(h - 1)).any(|yy| rows[yy * w + x])
        })
        .collect()
}

/// Inpaint the pixels of `img` (`h × w × c` bytes, row-major) where `mask` is true, with
/// neighbourhood `radius` (pixels), in place.
pub fn inpaint(img: &mut [u8], h: usize, w: usize, c: usize, mask: &[bool], radius: usize) {
    assert!(
        img.len() == h * w * c && mask.len() == h * w && c >= 1 && radius >= 1,
        "inpaint: {h}×{w}×{c} image with {} values, a mask of {}, radius {radius}",
        img.len(),
        mask.len()
    );
    let near_hole = |k: usize| {
        let (r, col) = (k / w, k % w);
        (r > 0 && mask[k - w])
            || (r + 1 < h && mask[k + w])
            || (col > 0 && mask[k - 1])
            || (col + 1 < w && mask[k + 1])
    };
    let band: Vec<bool> = (0..h * w).map(|k| !mask[k] && near_hole(k)).collect();
    let outside = outside_distances(mask, &band, h, w, radius);

    // Inwards, filling each pixel as it is reached.
    let mut m = March {
        h,
        w,
        flag: (0..h * w)
            .map(|k| {
                if mask[k] {
                    Flag::Inside
                } else if band[k] {
                    Flag::Band
                } else {
                    Flag::Known
                }
            })
            .collect(),
        t: (0..h * w)
            .map(|k| {
                if band[k] {
                    0.0
                } else if mask[k] {
                    FAR
                } else {
                    outside[k]
                }
            })
            .collect(),
    };
    let mut heap = band_heap(&band);
    m.run(&mut heap, |m, r, col| fill_pixel(m, img, c, radius, r, col));
}

/// The heap of a march's start: every pixel of the band at `T = 0`.
fn band_heap(band: &[bool]) -> Heap {
    let mut heap = Heap::new();
    for (k, _) in band.iter().enumerate().filter(|(_, b)| **b) {
        heap.push(Reverse((Key(0.0), k)));
    }
    heap
}

/// Outwards: minus the distance from the band, over the ring within `radius` of the hole
/// ([`FAR`] elsewhere).
fn outside_distances(mask: &[bool], band: &[bool], h: usize, w: usize, radius: usize) -> Vec<f32> {
    let t0: Vec<f32> = band.iter().map(|&b| if b { 0.0 } else { FAR }).collect();
    let ring = dilate_square(mask, h, w, radius);
    let mut out = March {
        h,
        w,
        flag: (0..h * w)
            .map(|k| {
                if ring[k] && !mask[k] && !band[k] {
                    Flag::Inside
                } else {
                    Flag::Known
                }
            })
            .collect(),
        t: t0,
    };
    let mut heap = band_heap(band);
    for k in 0..h * w {
        if band[k] {
            out.flag[k] = Flag::Band;
        }
    }
    out.run(&mut heap, |_, _, _| {});
    (0..h * w)
        .map(|k| {
            if ring[k] && !mask[k] && out.t[k] < FAR {
                -out.t[k]
            } else {
                FAR
            }
        })
        .collect()
}

/// Fill the hole pixel `(r, col)` that the inward march `m` has reached: each channel the
/// weighted mean of the known pixels within `radius`, plus their gradient's correction.
fn fill_pixel(m: &March, img: &mut [u8], c: usize, radius: usize, r: isize, col: isize) {
    let w = m.w;
    let reach = radius as isize;
    let p = r as usize * w + col as usize;
    let t = |k: usize| m.t[k];
    let grad_t = (
        m.diff(r, col, (0, 1), 0.5, &t),
        m.diff(r, col, (1, 0), 0.5, &t),
    );
    for ch in 0..c {
        let (mut sum, mut total, mut jx, mut jy) = (0.0f32, 1e-20f32, 0.0f32, 0.0f32);
        for qr in r - reach..=r + reach {
            for qc in col - reach..=col + reach {
                let (rx, ry) = ((col - qc) as f32, (r - qr) as f32);
                let d2 = rx * rx + ry * ry;
                if d2 > (radius * radius) as f32 || !m.has_value(qr, qc) {
                    continue;
                }
                let q = qr as usize * w + qc as usize;
                let dst = 1.0 / (d2 * d2.sqrt());
                let lev = 1.0 / (1.0 + (m.t[q] - m.t[p]).abs());
                let mut dir = rx * grad_t.0 + ry * grad_t.1;
                if dir.abs() <= 0.01 {
                    dir = 1e-6;
                }
                let wgt = (dst * lev * dir).abs();
                let value = |k: usize| img[k * c + ch] as f32;
                let gx = m.diff(qr, qc, (0, 1), 2.0, &value);
                let gy = m.diff(qr, qc, (1, 0), 2.0, &value);
                sum += wgt * value(q);
                jx -= wgt * gx * rx;
                jy -= wgt * gy * ry;
                total += wgt;
            }
        }
        let v = sum / total + (jx + jy) / ((jx * jx + jy * jy).sqrt() + 1e-20) + 0.5;
        img[p * c + ch] = v.round_ties_even().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One hole pixel (2, 2) in a 5 × 5 image, radius 1: its four neighbours (the band, T = 0)
    /// give it T = (0 + 0 + √2)/2, and ∇T(p) = 0, so all four weigh the same (dir = 10⁻⁶,
    /// dst = 1, lev = 1/(1 + √2/2)): the mean of W 90, E 110, N 100, S 120 is 105. The
    /// gradients along r (outer ring 20; one-sided, the hole has no value): W 90 − 20 = 70,
    /// r_x = +1; E 20 − 110 = −90, r_x = −1; N 100 − 20 = 80, r_y = +1; S 20 − 120 = −100,
    /// r_y = −1. J_x = −(70 + 90)w, J_y = −(80 + 100)w: J/|J| sums to −340/√(160² + 180²) =
    /// −1.41178. 105 − 1.41178 + 0.5 = 104.09 → 104.
    #[test]
    fn a_single_pixel_hole_by_hand() {
        #[rustfmt::skip]
        let mut img: Vec<u8> = vec![
            20, 20,  20,  20, 20,
            20, 60, 100,  60, 20,
            20, 90,  33, 110, 20,
            20, 60, 120,  60, 20,
            20, 20,  20,  20, 20,
        ];
        let mut mask = vec![false; 25];
        mask[12] = true;
        let before = img.clone();
        inpaint(&mut img, 5, 5, 1, &mask, 1);
        assert_eq!(img[12], 104);
        img[12] = before[12];
        assert_eq!(img, before, "pixels outside the hole are untouched");
    }

    /// A constant image stays constant to within two levels, whatever the hole: the mean is
    /// the constant (up to `f32` sums), but OpenCV's `+ 0.5` before rounding half to even can
    /// add one level, and once a neighbour differs by one, `J/|J|` adds up to ±√2.
    #[test]
    fn a_constant_image_stays_constant() {
        let (h, w) = (21, 25);
        let mask: Vec<bool> = (0..h * w)
            .map(|k| (3..18).contains(&(k / w)) && (4..19).contains(&(k % w)))
            .collect();
        let mut img: Vec<u8> = (0..h * w)
            .flat_map(|k| if mask[k] { [0, 0] } else { [100, 42] })
            .collect();
        inpaint(&mut img, h, w, 2, &mask, 5);
        for (k, p) in img.chunks(2).enumerate() {
            assert!(
                (98..=102).contains(&p[0]) && (40..=44).contains(&p[1]),
                "{k}: {p:?}"
            );
        }
    }

    /// A smooth ramp is filled smoothly: inside a 15-pixel-wide hole the values stay within
    /// the ramp's range and close to it (the weighted mean of the nearby known values).
    #[test]
    fn a_ramp_is_filled_within_its_range() {
        let (h, w) = (30, 40);
        let ramp = |c: usize| (60 + 3 * c) as u8;
        let mask: Vec<bool> = (0..h * w)
            .map(|k| (8..23).contains(&(k / w)) && (12..27).contains(&(k % w)))
            .collect();
        let mut img: Vec<u8> = (0..h * w)
            .map(|k| if mask[k] { 0 } else { ramp(k % w) })
            .collect();
        inpaint(&mut img, h, w, 1, &mask, 11);
        for k in (0..h * w).filter(|&k| mask[k]) {
            let (got, want) = (img[k] as i32, ramp(k % w) as i32);
            assert!((got - want).abs() <= 20, "pixel {k}: {got} vs {want}");
            assert!((60..=180).contains(&got));
        }
    }
}
