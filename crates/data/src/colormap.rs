//! Colour maps for depth pictures: [`colorize`] maps metres to Google's Turbo colours (colour
//! map by Anton Mikhailov, Google 2019, through Ruofei Du's polynomial approximation), invalid
//! pixels to black.
//!
//! Used by `pano data preview`, by prediction pictures and by training logs, so that every depth
//! picture of the project reads the same way: near is blue, far is red.

use pano_geometry::Image;
use pano_geometry::depth::is_measured;

/// Turbo colour of `x` in `[0, 1]` (clamped): dark blue at 0, green-yellow at 0.5, dark red at 1.
/// The degree-5 polynomial fit of the Turbo table by Ruofei Du (Google 2019, "Turbo Colormap
/// Polynomial Approximation in GLSL", gist `mikhailov-work/0d177465a8151eb6ede1768d51d476c7`;
/// the colour map itself is Anton Mikhailov's). Against the published 256-entry table it is off
/// by up to 0.125 at the blue end (x = 0), 0.086 at the red end and 0.08 in between: close
/// enough for pictures, not a substitute for the table.
pub fn turbo(x: f32) -> [f32; 3] {
    const R: [f32; 6] = [
        0.135_721_38,
        4.615_392_6,
        -42.660_323,
        132.131_08,
        -152.942_4,
        59.286_38,
    ];
    const G: [f32; 6] = [
        0.091_402_61,
        2.194_188_4,
        4.842_966_6,
        -14.185_033,
        4.277_298_6,
        2.829_566,
    ];
    const B: [f32; 6] = [
        0.106_673_3,
        12.641_946,
        -60.582_05,
        110.362_77,
        -89.903_11,
        27.348_25,
    ];
    let x = x.clamp(0.0, 1.0);
    let poly = |c: &[f32; 6]| {
        let v = c.iter().rev().fold(0.0f32, |acc, &k| acc * x + k);
        v.clamp(0.0, 1.0)
    };
    [poly(&R), poly(&G), poly(&B)]
}

/// Colour a single-channel depth image (metres): `min` maps to the blue end, `max` to the red
/// end (values outside are clamped), and pixels that are not measured ([`is_measured`]) are
/// black. Returns an RGB image in `[0, 1]` of the same size.
///
/// Panics if `depth` has more than one channel or `max <= min`.
pub fn colorize(depth: &Image, min: f32, max: f32) -> Image {
    assert_eq!(
        depth.channels, 1,
        "colorize takes a single-channel depth image"
    );
    assert!(max > min, "colorize needs max > min, got {min}..{max}");
    let data = depth
        .data
        .iter()
        .flat_map(|&d| {
            if is_measured(d) {
                turbo((d - min) / (max - min))
            } else {
                [0.0; 3]
            }
        })
        .collect();
    Image::new(depth.height, depth.width, 3, data)
}

/// The percentiles of a robust range: the 2 % nearest and the 2 % farthest pixels are left out,
/// so a few stray values (a lamp, a window to the sky, a pole artefact) do not squeeze the rest
/// of the room into one colour.
pub const ROBUST_PERCENTILES: (f64, f64) = (0.02, 0.98);

/// The narrowest robust range, metres: a flat image gets this span around its value.
const MIN_SPAN: f32 = 0.1;

/// The value at quantile `q` in `[0, 1]` of sorted values (the nearest rank, `round(q·(n−1))`).
fn quantile(sorted: &[f32], q: f64) -> f32 {
    let k = (q * (sorted.len() - 1) as f64).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

/// The [`ROBUST_PERCENTILES`] of the measured values of `values` (metres), widened to at least
/// `MIN_SPAN` (0.1 m) around their middle, or `None` if none is measured: the per-image range of
/// a depth picture, e.g. for [`colorize`]`(d, lo, hi)`.
pub fn robust_range(values: &[f32]) -> Option<(f32, f32)> {
    let mut v: Vec<f32> = values.iter().copied().filter(|&d| is_measured(d)).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    let (lo, hi) = (
        quantile(&v, ROBUST_PERCENTILES.0),
        quantile(&v, ROBUST_PERCENTILES.1),
    );
    if hi - lo >= MIN_SPAN {
        return Some((lo, hi));
    }
    let mid = 0.5 * (lo + hi);
    let lo = (mid - 0.5 * MIN_SPAN).max(0.0);
    Some((lo, lo + MIN_SPAN))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Entries `i` of Google's published Turbo table (`turbo_srgb_floats[i]`, Mikhailov 2019),
    /// at `x = i / 255`: the polynomial stays within its documented error of them.
    #[test]
    fn turbo_follows_the_published_table() {
        let table: [(usize, [f32; 3]); 9] = [
            (0, [0.18995, 0.07176, 0.23217]),
            (32, [0.27628, 0.42118, 0.89123]),
            (64, [0.15844, 0.73551, 0.92305]),
            (96, [0.19659, 0.94901, 0.59466]),
            (128, [0.64362, 0.98999, 0.23356]),
            (160, [0.93301, 0.81236, 0.22667]),
            (192, [0.98360, 0.49291, 0.12849]),
            (224, [0.81608, 0.18462, 0.01809]),
            (255, [0.47960, 0.01583, 0.01055]),
        ];
        for (i, want) in table {
            let got = turbo(i as f32 / 255.0);
            let err = got
                .iter()
                .zip(want)
                .map(|(g, w)| (g - w).abs())
                .fold(0.0, f32::max);
            let bound = if i == 0 { 0.126 } else { 0.087 };
            assert!(
                err <= bound,
                "entry {i}: {got:?} vs {want:?} (off by {err})"
            );
        }
        assert_eq!(turbo(-3.0), turbo(0.0));
        assert_eq!(turbo(7.0), turbo(1.0));
    }

    #[test]
    fn colorize_maps_range_and_blacks_out_invalid() {
        let d = Image::new(1, 5, 1, vec![1.0, 3.0, 0.0, f32::NAN, 9.0]);
        let c = colorize(&d, 1.0, 3.0);
        assert_eq!((c.height, c.width, c.channels), (1, 5, 3));
        assert_eq!(c.data[0..3], turbo(0.0));
        assert_eq!(c.data[3..6], turbo(1.0));
        assert_eq!(c.data[6..12], [0.0; 6]);
        assert_eq!(c.data[12..15], turbo(1.0)); // clamped
    }

    #[test]
    fn robust_range_leaves_out_the_extreme_two_percent() {
        // 1, 2, …, 100 m and two unmeasured pixels: ranks round(0.02·99) = 2 and
        // round(0.98·99) = 97 of the sorted 100 values are 3 m and 98 m.
        let mut d: Vec<f32> = (1..=100).rev().map(|v| v as f32).collect();
        d.extend([0.0, f32::NAN]);
        assert_eq!(robust_range(&d), Some((3.0, 98.0)));
        // One far outlier among 99 pixels at 2 m does not stretch the range.
        let mut room = vec![2.0f32; 99];
        room.push(80.0);
        let (lo, hi) = robust_range(&room).unwrap();
        assert!(
            (lo - 1.95).abs() < 1e-6 && (hi - 2.05).abs() < 1e-6,
            "{lo}..{hi}"
        );
        // Near 0 the widened range stays non-negative.
        assert_eq!(robust_range(&[0.01; 10]), Some((0.0, 0.1)));
        assert_eq!(robust_range(&[0.0, f32::NAN]), None);
    }
}
