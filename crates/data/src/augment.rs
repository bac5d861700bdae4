//! Training augmentation, in the reference's order (UniFuse
//! `datasets/matterport3d.py::Matterport3D.__getitem__`): yaw roll (RGB and depth together) →
//! left-right flip with p = 0.5 (both) → colour jitter with p = 0.5 (network input only).
//!
//! **Difference from the reference:** the reference draws the jitter factors and
//! their order once, in the dataset constructor, so every jittered sample of a run gets the same
//! ones. Here they are drawn **per sample**, as torchvision's `ColorJitter` intends; the draw
//! depends only on (seed, epoch, position in the epoch), so runs are reproducible.
//!
//! The jitter follows torchvision 0.5 on PIL images, in float: brightness scales, contrast
//! blends with the mean grey level (rounded to 8 bit, as PIL does), saturation blends with the
//! per-pixel grey (`L = 0.299 R + 0.587 G + 0.114 B`), hue rotates the HSV hue; each step clips
//! to `[0, 1]`, and the result is rounded to 8-bit levels like the reference's `uint8` image.

use pano_geometry::Image;

use crate::rng::Rng;

/// Which augmentations run (the reference's three `--disable_*` flags, inverted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Augment {
    /// Random yaw roll by a whole number of columns.
    pub yaw: bool,
    /// Left-right flip, p = 0.5.
    pub flip: bool,
    /// Colour jitter on the network input, p = 0.5.
    pub color: bool,
}

impl Augment {
    /// All three (training).
    pub const ALL: Augment = Augment {
        yaw: true,
        flip: true,
        color: true,
    };
    /// None (validation, test, pictures).
    pub const NONE: Augment = Augment {
        yaw: false,
        flip: false,
        color: false,
    };
}

/// Brightness, contrast and saturation factors are drawn from `[0.8, 1.2]`.
pub const JITTER_FACTOR: (f64, f64) = (0.8, 1.2);
/// The hue shift (fraction of a turn) is drawn from `[-0.1, 0.1]`.
pub const JITTER_HUE: (f64, f64) = (-0.1, 0.1);

/// One colour-jitter operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JitterOp {
    /// Multiply by the brightness factor.
    Brightness,
    /// Blend with the mean grey.
    Contrast,
    /// Blend with the pixel's grey.
    Saturation,
    /// Rotate the hue.
    Hue,
}

/// One sample's jitter: factors and the random order they run in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jitter {
    /// Brightness factor.
    pub brightness: f32,
    /// Contrast factor.
    pub contrast: f32,
    /// Saturation factor.
    pub saturation: f32,
    /// Hue shift in turns.
    pub hue: f32,
    /// Order of the four operations.
    pub order: [JitterOp; 4],
}

/// What the augmentation decided for one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AugmentDraw {
    /// Columns to roll right (`np.roll(img, k, axis=1)`).
    pub roll: usize,
    /// Whether to flip left-right.
    pub flip: bool,
    /// The colour jitter, if this sample gets one.
    pub jitter: Option<Jitter>,
}

impl AugmentDraw {
    /// No change.
    pub const IDENTITY: AugmentDraw = AugmentDraw {
        roll: 0,
        flip: false,
        jitter: None,
    };

    /// Draw one sample's augmentation: roll in `0..=yaw_max` (if `aug.yaw`), flip with p = 0.5
    /// (if `aug.flip`), jitter with p = 0.5 (if `aug.color`). The same random numbers are drawn
    /// whatever the switches, so turning one off does not change the others.
    pub fn new(rng: &mut Rng, aug: Augment, yaw_max: usize) -> AugmentDraw {
        let roll = rng.inclusive(0, yaw_max);
        let flip = rng.chance(0.5);
        let jittered = rng.chance(0.5);
        let (lo, hi) = JITTER_FACTOR;
        let brightness = rng.range(lo, hi) as f32;
        let contrast = rng.range(lo, hi) as f32;
        let saturation = rng.range(lo, hi) as f32;
        let hue = rng.range(JITTER_HUE.0, JITTER_HUE.1) as f32;
        let mut order = [
            JitterOp::Brightness,
            JitterOp::Contrast,
            JitterOp::Saturation,
            JitterOp::Hue,
        ];
        rng.shuffle(&mut order);
        AugmentDraw {
            roll: if aug.yaw { roll } else { 0 },
            flip: aug.flip && flip,
            jitter: (aug.color && jittered).then_some(Jitter {
                brightness,
                contrast,
                saturation,
                hue,
                order,
            }),
        }
    }

    /// Apply the geometric part (roll, then flip) to an image (RGB or depth alike), in one
    /// pass; the identity returns `img` itself.
    pub fn geometric(&self, img: Image) -> Image {
        let k = self.roll % img.width;
        match (k, self.flip) {
            (0, false) => img,
            (_, false) => roll(&img, k),
            (_, true) => {
                // flip(roll(x, k))[j] = x[(w − 1 − j − k) mod w]
                let (w, c) = (img.width, img.channels);
                let mut data = Vec::with_capacity(img.data.len());
                for src in img.data.chunks_exact(w * c) {
                    for j in 0..w {
                        let s = (2 * w - 1 - j - k) % w;
                        data.extend_from_slice(&src[s * c..(s + 1) * c]);
                    }
                }
                Image::new(img.height, w, c, data)
            }
        }
    }
}

/// Round values in `[0, 1]` to the nearest 8-bit level and clip, as storing them in a `uint8`
/// image does (the same as `Image::quantize_u8`, without the libm `roundf` call per value).
pub fn quantize_u8(values: &mut [f32]) {
    for v in values {
        // Non-negative after the clamp, so truncating x + 0.5 rounds half up = half away from 0.
        *v = ((v.clamp(0.0, 1.0) * 255.0 + 0.5) as u32) as f32 * (1.0 / 255.0);
    }
}

/// `np.roll(img, k, axis=1)`: column `j` moves to `(j + k) mod w` (content shifts right).
pub fn roll(img: &Image, k: usize) -> Image {
    let (w, c) = (img.width, img.channels);
    let k = k % w;
    let mut data = Vec::with_capacity(img.data.len());
    for src in img.data.chunks_exact(w * c) {
        data.extend_from_slice(&src[(w - k) * c..]);
        data.extend_from_slice(&src[..(w - k) * c]);
    }
    Image::new(img.height, w, c, data)
}

/// `cv2.flip(img, 1)`: mirror left-right.
pub fn flip(img: &Image) -> Image {
    let (w, c) = (img.width, img.channels);
    let mut out = Image::zeros(img.height, w, c);
    for r in 0..img.height {
        for j in 0..w {
            let s = (r * w + j) * c;
            let d = (r * w + w - 1 - j) * c;
            out.data[d..d + c].copy_from_slice(&img.data[s..s + c]);
        }
    }
    out
}

fn grey(p: &[f32]) -> f32 {
    0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
}

fn rgb_to_hsv(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        ((g - b) / d).rem_euclid(6.0) / 6.0
    } else if max == g {
        ((b - r) / d + 2.0) / 6.0
    } else {
        ((r - g) / d + 4.0) / 6.0
    };
    (h, s, max)
}

fn hsv_to_rgb(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = h.rem_euclid(1.0) * 6.0;
    let i = h6.floor();
    let f = h6 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i as i32 % 6 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

impl Jitter {
    /// Jitter an RGB image in `[0, 1]` in place (see the module docs for the formulas).
    pub fn apply(&self, img: &mut Image) {
        assert_eq!(img.channels, 3, "colour jitter needs RGB");
        for op in self.order {
            match op {
                JitterOp::Brightness => {
                    for v in &mut img.data {
                        *v = (*v * self.brightness).clamp(0.0, 1.0);
                    }
                }
                JitterOp::Contrast => {
                    let n = (img.height * img.width) as f64;
                    let mean = img
                        .data
                        .chunks_exact(3)
                        .map(|p| grey(p) as f64)
                        .sum::<f64>()
                        / n;
                    let m = ((mean * 255.0 + 0.5).floor() / 255.0) as f32; // PIL: int(mean + 0.5)
                    for v in &mut img.data {
                        *v = (m + self.contrast * (*v - m)).clamp(0.0, 1.0);
                    }
                }
                JitterOp::Saturation => {
                    for p in img.data.chunks_exact_mut(3) {
                        let g = grey(p);
                        for v in p.iter_mut() {
                            *v = (g + self.saturation * (*v - g)).clamp(0.0, 1.0);
                        }
                    }
                }
                JitterOp::Hue => {
                    for p in img.data.chunks_exact_mut(3) {
                        let (h, s, v) = rgb_to_hsv(p[0], p[1], p[2]);
                        p.copy_from_slice(&hsv_to_rgb(h + self.hue, s, v));
                    }
                }
            }
        }
        quantize_u8(&mut img.data);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(h: usize, w: usize, c: usize) -> Image {
        Image::new(h, w, c, (0..h * w * c).map(|k| k as f32).collect())
    }

    #[test]
    fn roll_shifts_content_right_like_np_roll() {
        let img = Image::new(1, 4, 1, vec![0.0, 1.0, 2.0, 3.0]);
        assert_eq!(roll(&img, 1).data, vec![3.0, 0.0, 1.0, 2.0]);
        assert_eq!(roll(&img, 4).data, img.data);
        let rgb = ramp(2, 3, 3);
        let r = roll(&rgb, 2);
        // Pixel (row 1, col 0) moves to col 2.
        assert_eq!(r.data[(3 + 2) * 3..(3 + 2) * 3 + 3], rgb.data[9..12]);
    }

    /// The one-pass roll-then-flip equals the two steps.
    #[test]
    fn geometric_is_roll_then_flip() {
        let img = ramp(2, 7, 3);
        for roll_by in [0, 1, 3, 7, 9] {
            for flipped in [false, true] {
                let d = AugmentDraw {
                    roll: roll_by,
                    flip: flipped,
                    jitter: None,
                };
                let r = roll(&img, roll_by);
                let want = if flipped { flip(&r) } else { r };
                assert_eq!(
                    d.geometric(img.clone()),
                    want,
                    "roll {roll_by} flip {flipped}"
                );
            }
        }
    }

    #[test]
    fn flip_twice_is_identity() {
        let img = ramp(3, 8, 3);
        let f = flip(&img);
        assert_ne!(f, img);
        assert_eq!(f.data[0..3], img.data[7 * 3..8 * 3]);
        assert_eq!(flip(&f), img);
    }

    #[test]
    fn hsv_round_trip_and_hue_rotation() {
        for p in [
            [0.2f32, 0.5, 0.9],
            [1.0, 0.0, 0.0],
            [0.3, 0.3, 0.3],
            [0.9, 0.8, 0.1],
        ] {
            let (h, s, v) = rgb_to_hsv(p[0], p[1], p[2]);
            let back = hsv_to_rgb(h, s, v);
            assert!(
                p.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-6),
                "{p:?} {back:?}"
            );
        }
        // Red rotated by a third of a turn is green.
        let (h, s, v) = rgb_to_hsv(1.0, 0.0, 0.0);
        let g = hsv_to_rgb(h + 1.0 / 3.0, s, v);
        assert!((g[0]).abs() < 1e-6 && (g[1] - 1.0).abs() < 1e-6 && g[2].abs() < 1e-6);
    }

    /// By hand: brightness 1.2 on 0.5 → 0.6; contrast 0.8 around the rounded mean grey;
    /// saturation 0 gives grey.
    #[test]
    fn jitter_ops_follow_the_pil_formulas() {
        // One operation with factor `f`; the others are identities (brightness, contrast and
        // saturation 1; the three remaining slots rotate the hue by 0).
        let one = |op, f: f32, img: &Image| {
            let mut j = Jitter {
                brightness: 1.0,
                contrast: 1.0,
                saturation: 1.0,
                hue: 0.0,
                order: [op, JitterOp::Hue, JitterOp::Hue, JitterOp::Hue],
            };
            match op {
                JitterOp::Brightness => j.brightness = f,
                JitterOp::Contrast => j.contrast = f,
                JitterOp::Saturation => j.saturation = f,
                JitterOp::Hue => unreachable!("hue is tested on its own"),
            }
            let mut out = img.clone();
            j.apply(&mut out);
            out
        };
        let img = Image::new(1, 2, 3, vec![0.5, 0.5, 0.5, 1.0, 0.0, 0.0]);
        let b = one(JitterOp::Brightness, 1.2, &img);
        assert!((b.data[0] - 153.0 / 255.0).abs() < 1e-6 && b.data[3] == 1.0);
        // grey = (0.5 + 0.299)/2 = 0.3995 → ×255 = 101.87 → 102/255.
        let m = 102.0 / 255.0;
        let c = one(JitterOp::Contrast, 0.8, &img);
        let want = ((m + 0.8 * (1.0 - m)) * 255.0f32).round() / 255.0;
        assert!((c.data[3] - want).abs() < 1e-6, "{} vs {want}", c.data[3]);
        let s = one(JitterOp::Saturation, 0.0, &img);
        let g = (0.299f32 * 255.0).round() / 255.0;
        assert!(
            s.data[3..6].iter().all(|v| (v - g).abs() < 1e-6),
            "{:?}",
            &s.data[3..6]
        );
    }

    #[test]
    fn draws_respect_switches_and_ranges() {
        for k in 0..200u64 {
            let all = AugmentDraw::new(&mut Rng::new(&[k]), Augment::ALL, 16);
            let none = AugmentDraw::new(&mut Rng::new(&[k]), Augment::NONE, 16);
            assert_eq!(none, AugmentDraw::IDENTITY);
            assert!(all.roll <= 16);
            let only_flip = AugmentDraw::new(
                &mut Rng::new(&[k]),
                Augment {
                    flip: true,
                    ..Augment::NONE
                },
                16,
            );
            assert_eq!(only_flip.flip, all.flip);
            if let Some(j) = all.jitter {
                for f in [j.brightness, j.contrast, j.saturation] {
                    assert!((0.8..=1.2).contains(&f));
                }
                assert!((-0.1..=0.1).contains(&j.hue));
            }
        }
        // Both halves of p = 0.5 and the ends of the roll range occur.
        let draws: Vec<AugmentDraw> = (0..400u64)
            .map(|k| AugmentDraw::new(&mut Rng::new(&[k]), Augment::ALL, 4))
            .collect();
        assert!(draws.iter().any(|d| d.flip) && draws.iter().any(|d| !d.flip));
        assert!(
            draws.iter().any(|d| d.jitter.is_some()) && draws.iter().any(|d| d.jitter.is_none())
        );
        assert!(draws.iter().any(|d| d.roll == 0) && draws.iter().any(|d| d.roll == 4));
    }
}
