//! Cube faces in the reference's order and orientation, the C2E face-id and uv maps, and cubemap
//! layouts (UniFuse `datasets/util.py::Equirec2Cube`, `networks/layers.py::Cube2Equirec`).

use std::f64::consts::PI;

use crate::image::Image;
use crate::sphere::{Dir, Erp};

/// A cube face. The discriminant is the face's index in the horizontal strip F R B L U D.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Face {
    /// Front, `z = +0.5`, lon −45°..45°.
    Front = 0,
    /// Right, `x = +0.5`, lon 45°..135°.
    Right = 1,
    /// Back, `z = −0.5`, lon 135°..−135°.
    Back = 2,
    /// Left, `x = −0.5`, lon −135°..−45°.
    Left = 3,
    /// Up, `y = +0.5`; its bottom edge touches F's top edge.
    Up = 4,
    /// Down, `y = −0.5`; its top edge touches F's bottom edge.
    Down = 5,
}

impl Face {
    /// The faces in strip order.
    pub const ALL: [Face; 6] = [
        Face::Front,
        Face::Right,
        Face::Back,
        Face::Left,
        Face::Up,
        Face::Down,
    ];

    /// The face's index in the strip.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The direction through pixel (`row`, `col`) of a face of `size × size` pixels, as the
    /// reference's `Equirec2Cube._xyzcube` builds it (UniFuse `datasets/util.py`): `rng[k] = −0.5 +
    /// k/(size−1)`, so the face's edge pixels sit exactly on the cube's edges.
    pub fn direction(self, row: usize, col: usize, size: usize) -> Dir {
        assert!(
            row < size && col < size,
            "pixel ({row}, {col}) outside a face of size {size}"
        );
        let rng = |k: usize| {
            if size == 1 {
                -0.5
            } else {
                -0.5 + k as f64 / (size - 1) as f64
            }
        };
        let (r, c) = (rng(row), rng(col));
        let (x, y, z) = match self {
            Face::Front => (c, -r, 0.5),
            Face::Right => (0.5, -r, -c),
            Face::Back => (-c, -r, -0.5),
            Face::Left => (-0.5, -r, c),
            Face::Up => (c, 0.5, r),
            Face::Down => (c, -0.5, -r),
        };
        Dir { x, y, z }
    }
}

/// The reference's face id of every pixel of an `h × w` ERP grid (row-major), as
/// py360convert's `equirect_facetype` computes it (as UniFuse `networks/layers.py::Cube2Equirec`
/// uses it, step 1): four column bands F R B L rolled right by `3w/8`, and a ceiling mask `j = h/2
/// − round(atan(cos t)·h/π)` per band column (`t = linspace(−π, π, w/4)/4`, NumPy's
/// round-half-to-even) whose rows `< j` are U and whose vertical mirror is D. At small sizes the
/// U/D boundary is a coarse stair-step; that is the reference's behaviour and the released
/// checkpoints were trained with it.
pub fn face_type(h: usize, w: usize) -> Vec<Face> {
    assert!(
        h > 0 && w >= 4 && w.is_multiple_of(4),
        "face_type needs h > 0 and w a multiple of 4, got {h}×{w}"
    );
    let band = w / 4;
    let shift = 3 * w / 8;
    let sides = [Face::Front, Face::Right, Face::Back, Face::Left];
    // Ceiling rows per band column, before the roll.
    let ceiling: Vec<usize> = (0..band)
        .map(|i| {
            let t = if band == 1 {
                -PI
            } else {
                -PI + 2.0 * PI * i as f64 / (band - 1) as f64
            } / 4.0;
            let rows = (t.cos().atan() * h as f64 / PI).round_ties_even() as i64;
            (h as i64 / 2 - rows).clamp(0, h as i64) as usize
        })
        .collect();
    let mut tp = Vec::with_capacity(h * w);
    for row in 0..h {
        for col in 0..w {
            // np.roll by `shift`: output column `col` holds input column `col − shift`.
            let src = (col + w - shift % w) % w;
            let j = ceiling[src % band];
            tp.push(if h - 1 - row < j {
                Face::Down
            } else if row < j {
                Face::Up
            } else {
                sides[src / band]
            });
        }
    }
    tp
}

/// The reference's normalised face coordinates `(u, v)` in `[−1, 1]` of every pixel of an
/// `h × w` ERP grid for the faces of `tp` (from [`face_type`]), as `Cube2Equirec._equirect_faceuv`
/// computes them (`networks/layers.py::Cube2Equirec`, step 2). `u` runs along the face's columns,
/// `v` along its rows.
pub fn face_uv(tp: &[Face], h: usize, w: usize) -> Vec<(f64, f64)> {
    assert_eq!(
        tp.len(),
        h * w,
        "face-id map has {} entries, expected {h}×{w}",
        tp.len()
    );
    let erp = Erp::new(h, w);
    tp.iter()
        .enumerate()
        .map(|(k, &face)| {
            let ll = erp.pixel_centre(k / w, k % w);
            let (u, v) = match face {
                Face::Up => {
                    let c = 0.5 * (PI / 2.0 - ll.lat).tan();
                    (c * ll.lon.sin(), c * ll.lon.cos())
                }
                Face::Down => {
                    let c = 0.5 * (PI / 2.0 - ll.lat.abs()).tan();
                    (c * ll.lon.sin(), -c * ll.lon.cos())
                }
                side => {
                    let rel = ll.lon - PI * side.index() as f64 / 2.0;
                    (0.5 * rel.tan(), -0.5 * ll.lat.tan() / rel.cos())
                }
            };
            (u.clamp(-0.5, 0.5) * 2.0, v.clamp(-0.5, 0.5) * 2.0)
        })
        .collect()
}

/// Per face pixel, the factor that turns ray length into z-depth (distance along the face's
/// normal): `1 / sqrt((2u)² + (2v)² + 1)` with `u, v` the pixel's face coordinates in
/// `[−0.5, 0.5]` (the reference's `cosmaps`). Row-major `size × size`, the same for every face.
/// Divide by it to go from z-depth back to ray length.
pub fn ray_to_z_factor(size: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(size * size);
    for row in 0..size {
        for col in 0..size {
            let d = Face::Front.direction(row, col, size);
            out.push((1.0 / ((2.0 * d.x).powi(2) + (2.0 * d.y).powi(2) + 1.0).sqrt()) as f32);
        }
    }
    out
}

/// Where each face of the strip goes in the dice (cross) layout, in face-size units `(col, row)`.
const DICE_CELL: [(usize, usize); 6] = [(1, 1), (2, 1), (3, 1), (0, 1), (1, 0), (1, 2)];

/// Rearrange a horizontal strip F R B L U D (`n × 6n`) into the dice cross (`3n × 4n`, empty
/// cells zero). Faces keep their orientation: the strip already stores them as seen on the cross.
pub fn strip_to_dice(strip: &Image) -> Image {
    let n = strip.height;
    assert_eq!(
        strip.width,
        6 * n,
        "a strip is n × 6n, got {}×{}",
        n,
        strip.width
    );
    let mut dice = Image::zeros(3 * n, 4 * n, strip.channels);
    for face in Face::ALL {
        let (cx, cy) = DICE_CELL[face.index()];
        dice.paste(&strip.crop(0, face.index() * n, n, n), cy * n, cx * n);
    }
    dice
}

/// The inverse of [`strip_to_dice`]: the dice cross (`3n × 4n`) to the strip F R B L U D.
pub fn dice_to_strip(dice: &Image) -> Image {
    let n = dice.width / 4;
    assert!(
        dice.width == 4 * n && dice.height == 3 * n && n > 0,
        "a dice cross is 3n × 4n, got {}×{}",
        dice.height,
        dice.width
    );
    let mut strip = Image::zeros(n, 6 * n, dice.channels);
    for face in Face::ALL {
        let (cx, cy) = DICE_CELL[face.index()];
        strip.paste(&dice.crop(cy * n, cx * n, n, n), 0, face.index() * n);
    }
    strip
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vector printed by the reference's code: the face-id map of `Cube2Equirec(face_w=4,
    /// equ_h=8, equ_w=16)`.
    #[test]
    fn face_type_matches_spec_vector() {
        let expected: [[u8; 16]; 8] = [
            [4; 16],
            [4; 16],
            [2, 2, 3, 3, 3, 3, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2],
            [2, 2, 3, 3, 3, 3, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2],
            [2, 2, 3, 3, 3, 3, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2],
            [2, 2, 3, 3, 3, 3, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2],
            [5; 16],
            [5; 16],
        ];
        let tp = face_type(8, 16);
        for (row, exp) in expected.iter().enumerate() {
            let got: Vec<u8> = tp[row * 16..(row + 1) * 16]
                .iter()
                .map(|f| *f as u8)
                .collect();
            assert_eq!(got, exp, "row {row}");
        }
    }

    /// A vector printed by the reference's code: u and v, rows 0 and 3, of the same grid (printed
    /// to 4 decimals).
    #[test]
    fn face_uv_matches_spec_vector() {
        let uv = face_uv(&face_type(8, 16), 8, 16);
        let u0 = [
            -0.0388, -0.1105, -0.1654, -0.1951, -0.1951, -0.1654, -0.1105, -0.0388, 0.0388, 0.1105,
            0.1654, 0.1951, 0.1951, 0.1654, 0.1105, 0.0388,
        ];
        let v0 = [
            -0.1951, -0.1654, -0.1105, -0.0388, 0.0388, 0.1105, 0.1654, 0.1951, 0.1951, 0.1654,
            0.1105, 0.0388, -0.0388, -0.1105, -0.1654, -0.1951,
        ];
        let u3 = [0.1989, 0.6682, -0.6682, -0.1989];
        let v3 = [-0.2028, -0.2392, -0.2392, -0.2028];
        for col in 0..16 {
            let (u, v) = uv[col];
            assert!((u - u0[col]).abs() < 6e-5, "u row 0 col {col}: {u}");
            assert!((v - v0[col]).abs() < 6e-5, "v row 0 col {col}: {v}");
            let (u, v) = uv[3 * 16 + col];
            assert!((u - u3[col % 4]).abs() < 6e-5, "u row 3 col {col}: {u}");
            assert!((v - v3[col % 4]).abs() < 6e-5, "v row 3 col {col}: {v}");
        }
    }

    #[test]
    fn face_centres_point_along_the_axes() {
        let centre = |f: Face| f.direction(2, 2, 5).normalized();
        let expect = [
            (0., 0., 1.),
            (1., 0., 0.),
            (0., 0., -1.),
            (-1., 0., 0.),
            (0., 1., 0.),
            (0., -1., 0.),
        ];
        for (face, (x, y, z)) in Face::ALL.into_iter().zip(expect) {
            let d = centre(face);
            assert!(
                (d.x - x).abs() + (d.y - y).abs() + (d.z - z).abs() < 1e-12,
                "{face:?}: {d:?}"
            );
        }
    }

    /// Each of the 12 cube edges is sampled by one pixel row or column of both faces that share
    /// it; both faces must sample the same directions there, in matching order.
    #[test]
    fn shared_cube_edges_sample_the_same_directions() {
        #[derive(Clone, Copy, Debug)]
        enum Side {
            Top,
            Bottom,
            Left,
            Right,
        }
        use Side::*;
        let n = 7;
        let pixel = |side: Side, k: usize, reversed: bool| {
            let k = if reversed { n - 1 - k } else { k };
            match side {
                Top => (0, k),
                Bottom => (n - 1, k),
                Left => (k, 0),
                Right => (k, n - 1),
            }
        };
        // (face a, its edge, face b, its edge, whether b runs the other way)
        let pairs = [
            (Face::Front, Right, Face::Right, Left, false),
            (Face::Right, Right, Face::Back, Left, false),
            (Face::Back, Right, Face::Left, Left, false),
            (Face::Left, Right, Face::Front, Left, false),
            (Face::Front, Top, Face::Up, Bottom, false),
            (Face::Front, Bottom, Face::Down, Top, false),
            (Face::Back, Top, Face::Up, Top, true),
            (Face::Back, Bottom, Face::Down, Bottom, true),
            (Face::Right, Top, Face::Up, Right, true),
            (Face::Left, Top, Face::Up, Left, false),
            (Face::Right, Bottom, Face::Down, Right, false),
            (Face::Left, Bottom, Face::Down, Left, true),
        ];
        for (fa, ea, fb, eb, reversed) in pairs {
            for k in 0..n {
                let (ra, ca) = pixel(ea, k, false);
                let (rb, cb) = pixel(eb, k, reversed);
                let a = fa.direction(ra, ca, n);
                let b = fb.direction(rb, cb, n);
                assert!(
                    (a.x - b.x).abs() + (a.y - b.y).abs() + (a.z - b.z).abs() < 1e-12,
                    "{fa:?} {ea:?} ({ra},{ca}) = {a:?} but {fb:?} {eb:?} ({rb},{cb}) = {b:?}"
                );
            }
        }
    }

    #[test]
    fn ray_to_z_factor_is_one_at_the_centre_and_1_over_sqrt3_at_corners() {
        let f = ray_to_z_factor(5);
        assert!((f[2 * 5 + 2] - 1.0).abs() < 1e-7);
        assert!((f[0] - 1.0 / 3f32.sqrt()).abs() < 1e-7);
    }

    #[test]
    fn dice_round_trip() {
        let n = 3;
        let mut strip = Image::zeros(n, 6 * n, 1);
        for (k, v) in strip.data.iter_mut().enumerate() {
            *v = k as f32 + 1.0;
        }
        let dice = strip_to_dice(&strip);
        assert_eq!((dice.height, dice.width), (3 * n, 4 * n));
        assert_eq!(dice.get(0, 0, 0), 0.0, "empty cells are zero");
        assert_eq!(
            dice.get(n, n, 0),
            strip.get(0, 0, 0),
            "F sits in the middle"
        );
        assert_eq!(dice_to_strip(&dice), strip);
    }
}
