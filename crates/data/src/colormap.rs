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

/// The smallest and largest measured values of a depth image, or `None` if it has none (or
/// all are equal), e.g. for [`colorize`]`(d, lo, hi)` with a per-image range.
pub fn measured_range(depth: &Image) -> Option<(f32, f32)> {
    let (lo, hi) = depth
        .data
        .iter()
        .filter(|&&d| is_measured(d))
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &d| {
            (lo.min(d), hi.max(d))
        });
    (hi > lo).then_some((lo, hi))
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
        assert_eq!(measured_range(&d), Some((1.0, 9.0)));
        assert_eq!(measured_range(&Image::zeros(2, 2, 1)), None);
    }
}
