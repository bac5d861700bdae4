//! The training augmentation of pseudo-labelled panoramas, with the labels following the image
//! so that they stay true: yaw roll, left-right flip, colour jitter ([`crate::augment`], drawn
//! the same way as for labelled samples).
//!
//! ERP labels roll and flip with the panorama. Face labels cannot follow an arbitrary roll
//! (the faces would have to be resampled from a panorama the teacher never saw), so for the
//! `faces` layout the yaw is drawn in whole quarter turns, a roll by `w/4 · k`, `k` in 0..=3,
//! which permutes the four side faces and turns U and D ([`pano_geometry::strip_yaw`]); a flip
//! mirrors every face and swaps R and L ([`pano_geometry::strip_flip`]). Colour jitter
//! changes the image only.

use pano_geometry::{strip_flip, strip_yaw};

use super::{LabelLayout, PseudoSample};
use crate::Rng;
use crate::augment::{Augment, AugmentDraw};

/// One pseudo-labelled panorama's augmentation for a panorama `width` columns wide: as
/// [`AugmentDraw::new`] with rolls in `0..=width` for ERP labels and in whole quarter turns
/// (`0, w/4, w/2, 3w/4`) for face labels.
pub fn pseudo_draw(rng: &mut Rng, aug: Augment, layout: LabelLayout, width: usize) -> AugmentDraw {
    match layout {
        LabelLayout::Erp => AugmentDraw::new(rng, aug, width),
        LabelLayout::Faces => {
            let quarter = AugmentDraw::new(rng, aug, 3);
            AugmentDraw {
                roll: quarter.roll * (width / 4),
                ..quarter
            }
        }
    }
}

impl PseudoSample {
    /// The sample with `draw` applied: the image rolled, flipped and jittered, its labels of
    /// `layout` rolled and flipped with it. Panics if a face-layout draw does not roll by a
    /// multiple of `w/4` (draw it with [`pseudo_draw`]).
    pub fn augmented(self, layout: LabelLayout, draw: &AugmentDraw) -> PseudoSample {
        let mut rgb = draw.geometric(self.rgb);
        if let Some(j) = &draw.jitter {
            j.apply(&mut rgb);
        }
        let label = |img| match layout {
            LabelLayout::Erp => draw.geometric(img),
            LabelLayout::Faces => {
                let quarter = rgb.width / 4;
                assert!(
                    rgb.width.is_multiple_of(4) && draw.roll.is_multiple_of(quarter),
                    "face labels roll by quarter turns ({quarter} columns), not {}",
                    draw.roll
                );
                let turned = strip_yaw(&img, draw.roll / quarter);
                if draw.flip {
                    strip_flip(&turned)
                } else {
                    turned
                }
            }
        };
        PseudoSample {
            disparity: label(self.disparity),
            valid: label(self.valid),
            rgb,
        }
    }
}

#[cfg(test)]
mod tests {
    use pano_geometry::{Image, SampleMap};

    use super::*;
    use crate::pseudo::synthetic::face_disparity;
    use crate::synthetic::Scene;

    const H: usize = 32;

    /// A room's panorama with exact labels of `layout`: face disparity from the pseudo-label
    /// maker without its errors, or ERP disparity `1/depth`.
    fn exact_sample(rgb: Image, depth: &Image, layout: LabelLayout) -> PseudoSample {
        let disparity = match layout {
            LabelLayout::Faces => face_disparity(depth),
            LabelLayout::Erp => {
                let data = depth
                    .data
                    .iter()
                    .map(|&d| if d > 0.0 { 1.0 / d } else { 0.0 });
                Image::new(depth.height, depth.width, 1, data.collect())
            }
        };
        let valid = disparity.data.iter().map(|&d| f32::from(d > 0.0)).collect();
        let valid = Image::new(disparity.height, disparity.width, 1, valid);
        PseudoSample {
            rgb,
            disparity,
            valid,
        }
    }

    /// The face-strip pixels whose E2C sample lies exactly between two ERP columns (to 1e-9
    /// of a column): the face edges at ±45° and ±135° of longitude and the diagonals of U and
    /// D. There both columns are equally true, and which one nearest sampling picks is decided
    /// by rounding, so a turned or mirrored panorama may pick the other one.
    fn between_columns() -> Vec<bool> {
        SampleMap::e2c_coords(H, 2 * H, H / 2)
            .iter()
            .map(|&(x, _)| {
                let f = (x + 0.5).rem_euclid(1.0);
                f.min(1.0 - f) < 1e-9
            })
            .collect()
    }

    /// Augmenting a room's labels equals labelling the rolled and flipped room: exactly, and
    /// for face labels at every pixel whose sample is not exactly between two ERP columns.
    fn assert_labels_follow(layout: LabelLayout, rolls: &[usize]) {
        let ambiguous = match layout {
            LabelLayout::Faces => between_columns(),
            LabelLayout::Erp => vec![false; 2 * H * H],
        };
        let tied = ambiguous.iter().filter(|&&a| a).count();
        if layout == LabelLayout::Faces {
            // 4 side faces × 2 edge columns × 16 rows, and 2 × 2 diagonals of 16 on U and D.
            assert_eq!(tied, 4 * 2 * 16 + 2 * 2 * 16, "H = {H}");
        }
        for (index, &roll) in rolls.iter().enumerate() {
            let (rgb, depth) = Scene::generate(7, index as u64).render(H, 2 * H);
            for flip in [false, true] {
                let draw = AugmentDraw {
                    roll,
                    flip,
                    jitter: None,
                };
                let got = exact_sample(rgb.clone(), &depth, layout).augmented(layout, &draw);
                let want = exact_sample(
                    draw.geometric(rgb.clone()),
                    &draw.geometric(depth.clone()),
                    layout,
                );
                let what = format!("{layout:?}, roll {roll}, flip {flip}");
                assert_eq!(got.rgb, want.rgb, "{what}");
                let differ = |a: &Image, b: &Image| {
                    (0..a.data.len())
                        .filter(|&k| !ambiguous[k] && a.data[k] != b.data[k])
                        .count()
                };
                assert_eq!(differ(&got.disparity, &want.disparity), 0, "{what}");
                assert_eq!(differ(&got.valid, &want.valid), 0, "{what}");
                if roll % (2 * H) != 0 || flip {
                    let plain = exact_sample(rgb.clone(), &depth, layout);
                    assert!(differ(&got.disparity, &plain.disparity) > 0, "{what}");
                }
            }
        }
    }

    #[test]
    fn face_labels_follow_quarter_turns_and_flips_exactly() {
        let q = 2 * H / 4;
        assert_labels_follow(LabelLayout::Faces, &[0, q, 2 * q, 3 * q]);
    }

    #[test]
    fn erp_labels_follow_any_roll_and_flips_exactly() {
        assert_labels_follow(LabelLayout::Erp, &[0, 1, 5, 2 * H - 1, 2 * H]);
    }

    #[test]
    #[should_panic(expected = "quarter turns")]
    fn face_labels_refuse_a_roll_that_is_not_a_quarter_turn() {
        let (rgb, depth) = Scene::generate(7, 0).render(H, 2 * H);
        let draw = AugmentDraw {
            roll: 3,
            ..AugmentDraw::IDENTITY
        };
        exact_sample(rgb, &depth, LabelLayout::Faces).augmented(LabelLayout::Faces, &draw);
    }

    /// Colour jitter changes the image and leaves the labels as they are.
    #[test]
    fn jitter_touches_only_the_image() {
        let (rgb, depth) = Scene::generate(7, 1).render(H, 2 * H);
        let plain = exact_sample(rgb, &depth, LabelLayout::Faces);
        let jittered = (0..64u64)
            .map(|k| pseudo_draw(&mut Rng::new(&[k]), Augment::ALL, LabelLayout::Faces, 2 * H))
            .find(|d| d.jitter.is_some() && d.roll == 0 && !d.flip)
            .expect("a draw with jitter only");
        let got = plain.clone().augmented(LabelLayout::Faces, &jittered);
        assert_ne!(got.rgb, plain.rgb);
        assert_eq!((got.disparity, got.valid), (plain.disparity, plain.valid));
    }

    /// Face-layout draws roll by whole quarter turns, all four of them; ERP draws by any
    /// column count up to the width; flips and jitter as for labelled samples.
    #[test]
    fn draws_roll_by_quarter_turns_for_faces_and_by_columns_for_erp() {
        let w = 2 * H;
        let draws = |layout| -> Vec<AugmentDraw> {
            (0..400u64)
                .map(|k| pseudo_draw(&mut Rng::new(&[k]), Augment::ALL, layout, w))
                .collect()
        };
        let faces = draws(LabelLayout::Faces);
        for k in 0..4 {
            assert!(
                faces.iter().any(|d| d.roll == k * w / 4),
                "quarter turn {k}"
            );
        }
        assert!(faces.iter().all(|d| d.roll % (w / 4) == 0 && d.roll < w));
        let erp = draws(LabelLayout::Erp);
        assert!(erp.iter().any(|d| d.roll % (w / 4) != 0) && erp.iter().all(|d| d.roll <= w));
        for (f, e) in faces.iter().zip(&erp) {
            assert_eq!((f.flip, f.jitter), (e.flip, e.jitter));
        }
        let none = pseudo_draw(&mut Rng::new(&[1]), Augment::NONE, LabelLayout::Faces, w);
        assert_eq!(none, AugmentDraw::IDENTITY);
    }
}
