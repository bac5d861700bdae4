//! A cube strip F R B L U D that follows its panorama through a yaw by quarter turns or a
//! left-right flip, without resampling: the faces are permuted, turned and mirrored (derived
//! from [`Face::direction`]; the tests check every pixel's direction).
//!
//! Rolling the panorama right by `w/4` columns (`np.roll(img, w/4, axis=1)`) shows at longitude
//! `lon` what was at `lon − 90°`: the new R face is the old F, B the old R, L the old B, F the
//! old L, and U and D turn in place. Flipping it left-right (`cv2.flip(img, 1)`) shows at `lon`
//! what was at `−lon` (x ↦ −x): R and L swap, and every face is mirrored left-right.

use crate::cube::Face;
use crate::image::Image;

/// The strip (`n × 6n`, any channels) of the panorama rolled right by `quarter_turns · w/4`
/// columns.
pub fn strip_yaw(strip: &Image, quarter_turns: usize) -> Image {
    let mut out = strip.clone();
    for _ in 0..quarter_turns % 4 {
        out = remap(&out, |face, r, c, n| match face {
            // new side s shows old side s − 1 (new R = old F), pixel for pixel
            Face::Front | Face::Right | Face::Back | Face::Left => {
                (Face::ALL[(face.index() + 3) % 4], r, c)
            }
            Face::Up => (Face::Up, c, n - 1 - r),
            Face::Down => (Face::Down, n - 1 - c, r),
        });
    }
    out
}

/// The strip (`n × 6n`, any channels) of the panorama flipped left-right.
pub fn strip_flip(strip: &Image) -> Image {
    remap(strip, |face, r, c, n| {
        let source = match face {
            Face::Right => Face::Left,
            Face::Left => Face::Right,
            other => other,
        };
        (source, r, n - 1 - c)
    })
}

/// A strip whose pixel (`face`, `r`, `c`) is `strip`'s pixel `source(face, r, c, n)`.
fn remap(
    strip: &Image,
    source: impl Fn(Face, usize, usize, usize) -> (Face, usize, usize),
) -> Image {
    let n = strip.height;
    assert_eq!(
        strip.width,
        6 * n,
        "a cube strip is n × 6n, this one is {n}×{}",
        strip.width
    );
    let ch = strip.channels;
    let mut out = Image::zeros(n, 6 * n, ch);
    for face in Face::ALL {
        for r in 0..n {
            for c in 0..n {
                let (f, sr, sc) = source(face, r, c, n);
                let s = (sr * 6 * n + f.index() * n + sc) * ch;
                let d = (r * 6 * n + face.index() * n + c) * ch;
                out.data[d..d + ch].copy_from_slice(&strip.data[s..s + ch]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sphere::Dir;

    const N: usize = 5;

    /// A strip whose value at each pixel is the pixel's index.
    fn ids() -> Image {
        Image::new(N, 6 * N, 1, (0..6 * N * N).map(|k| k as f32).collect())
    }

    /// The direction through strip pixel `k` (row-major over `N × 6N`).
    fn direction(k: usize) -> Dir {
        let (r, col) = (k / (6 * N), k % (6 * N));
        Face::ALL[col / N].direction(r, col % N, N)
    }

    fn assert_close(a: Dir, b: Dir, what: &str) {
        let d = (a.x - b.x).abs() + (a.y - b.y).abs() + (a.z - b.z).abs();
        assert!(d < 1e-12, "{what}: {a:?} vs {b:?}");
    }

    /// After the panorama turns by `m` quarter turns, each strip pixel shows the scene in the
    /// direction that was `m · 90°` of longitude to its left: rotating the source pixel's
    /// direction by `m · 90°` (lon = atan2(x, z) grows) gives the pixel's own direction.
    #[test]
    fn yaw_moves_every_pixel_to_its_direction_turned_by_quarter_turns() {
        for m in 0..6 {
            let turned = strip_yaw(&ids(), m);
            for (k, &src) in turned.data.iter().enumerate() {
                let mut d = direction(src as usize);
                for _ in 0..m % 4 {
                    // +90° of longitude: (x, z) = (sin lon, cos lon) → (cos lon, −sin lon)
                    d = Dir {
                        x: d.z,
                        y: d.y,
                        z: -d.x,
                    };
                }
                assert_close(d, direction(k), &format!("m {m}, pixel {k}"));
            }
        }
    }

    /// After a left-right flip each pixel shows the scene at its direction mirrored (x ↦ −x).
    #[test]
    fn flip_moves_every_pixel_to_its_mirrored_direction() {
        let flipped = strip_flip(&ids());
        for (k, &src) in flipped.data.iter().enumerate() {
            let d = direction(src as usize);
            assert_close(Dir { x: -d.x, ..d }, direction(k), &format!("pixel {k}"));
        }
        assert_eq!(strip_flip(&flipped), ids());
    }

    #[test]
    fn four_quarter_turns_are_the_identity_and_channels_travel_together() {
        let rgb = Image::new(N, 6 * N, 3, (0..18 * N * N).map(|k| k as f32).collect());
        assert_eq!(strip_yaw(&rgb, 4), rgb);
        let once = strip_yaw(&rgb, 1);
        assert_ne!(once, rgb);
        for px in once.data.chunks_exact(3) {
            assert!(px[1] == px[0] + 1.0 && px[2] == px[0] + 2.0);
        }
        assert_eq!(strip_yaw(&strip_yaw(&rgb, 1), 3), rgb);
    }
}
