//! Perspective views onto an ERP panorama, as the reference's copy of PanoBasic does it
//! (`UniFuse/Matterport3D/Projection/im2Sphere.m`, `combineViews.m`, `warpImageFast.m`), and
//! the per-view depth preparation of `stitch.m` (the crop, the z-depth → ray-depth factor).
//!
//! PanoBasic's frame is x right, y towards the panorama's centre column, z up: the
//! `pano-geometry` frame (x right, y up, z front) with y and z swapped, and the same ERP pixel
//! centres (`λ = (TX − W/2 − 0.5)/W · 2π` for 1-based `TX` is [`Erp::pixel_centre`]'s
//! longitude). A view looking at `(vx, vy)` has normal `n = (cos vy sin vx, cos vy cos vx,
//! sin vy)`, image x axis `e_x = (cos vx, −sin vx, 0)` and y axis `e_y = n × e_x`; a ray `r`
//! lands at the 1-based pixel `P = f·(r·e)/(r·n) + (size+1)/2`, `f = (imW/2)/tan(fov/2)`.

use pano_geometry::{Dir, Erp, Vec3};
use rayon::prelude::*;

type V3 = Vec3<f64>;

/// A `pano-geometry` direction in PanoBasic's frame.
pub fn panobasic(d: Dir) -> V3 {
    V3::new(d.x, d.z, d.y)
}

/// A perspective view placed on the sphere as `im2Sphere` places it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    n: V3,
    ex: V3,
    ey: V3,
    f: f64,
    width: usize,
    height: usize,
    /// Rays with `r·n` below this miss the view for sure (a cheap first test).
    cos_reach: f64,
}

impl Placement {
    /// A `width × height` view looking at longitude `vx`, latitude `vy` (PanoBasic's angles)
    /// with horizontal field of view `fov`.
    pub fn new(vx: f64, vy: f64, fov: f64, width: usize, height: usize) -> Self {
        assert!(
            width >= 2 && height >= 2 && fov > 0.0 && fov < std::f64::consts::PI,
            "a view needs 2×2 pixels and a field of view in (0, π), got {width}×{height}, {fov}"
        );
        let (sx, cx) = vx.sin_cos();
        let (sy, cy) = vy.sin_cos();
        let n = V3::new(cy * sx, cy * cx, sy);
        let ex = V3::new(cx, -sx, 0.0);
        let ey = n.cross(ex);
        let f = (width as f64 / 2.0) / (fov / 2.0).tan();
        // The farthest in-view ray is at a corner, half the size (plus one pixel) from the
        // centre.
        let (a, b) = ((width as f64 + 1.0) / 2.0, (height as f64 + 1.0) / 2.0);
        let cos_reach = f / (a * a + b * b + f * f).sqrt();
        Self {
            n,
            ex,
            ey,
            f,
            width,
            height,
            cos_reach,
        }
    }

    /// The 1-based continuous pixel `(Px, Py)` where the ray `r` (PanoBasic frame, unit) lands,
    /// if it faces the view (`r·n ≥ 0`) and lands inside `[1, width] × [1, height]`
    /// (MATLAB `interp2` gives NaN outside).
    #[inline]
    pub fn project(&self, r: V3) -> Option<(f64, f64)> {
        let d = r.dot(self.n);
        if d < self.cos_reach {
            return None;
        }
        let px = self.f * r.dot(self.ex) / d + (self.width as f64 + 1.0) / 2.0;
        let py = self.f * r.dot(self.ey) / d + (self.height as f64 + 1.0) / 2.0;
        let inside =
            (1.0..=self.width as f64).contains(&px) && (1.0..=self.height as f64).contains(&py);
        inside.then_some((px, py))
    }
}

/// Unit rays (PanoBasic frame) of the pixel centres of one ERP row, for every row: computed
/// once per panorama size.
pub struct ErpRays {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `(sin, cos)` of each column's longitude.
    lon: Vec<(f64, f64)>,
    /// `(sin, cos)` of each row's latitude.
    lat: Vec<(f64, f64)>,
}

impl ErpRays {
    /// The rays of an `height × width` ERP grid (`pano-geometry`'s pixel centres).
    pub fn new(height: usize, width: usize) -> Self {
        let erp = Erp::new(height, width);
        Self {
            height,
            width,
            lon: (0..width)
                .map(|j| erp.pixel_centre(0, j).lon.sin_cos())
                .collect(),
            lat: (0..height)
                .map(|i| erp.pixel_centre(i, 0).lat.sin_cos())
                .collect(),
        }
    }

    /// The ray of pixel (`row`, `col`).
    #[inline]
    pub fn ray(&self, row: usize, col: usize) -> V3 {
        let (sl, cl) = self.lat[row];
        let (so, co) = self.lon[col];
        panobasic(Dir {
            x: cl * so,
            y: sl,
            z: cl * co,
        })
    }
}

/// Run `per_pixel(row, col, ray, out)` for every ERP pixel in parallel over rows, each pixel
/// owning `channels` consecutive values of the output.
fn for_each_pixel<T: Send + Copy + Default>(
    rays: &ErpRays,
    channels: usize,
    per_pixel: impl Fn(V3, &mut [T]) + Sync,
) -> Vec<T> {
    let mut out = vec![T::default(); rays.height * rays.width * channels];
    out.par_chunks_mut(rays.width * channels)
        .enumerate()
        .for_each(|(row, line)| {
            for (col, px) in line.chunks_exact_mut(channels).enumerate() {
                per_pixel(rays.ray(row, col), px);
            }
        });
    out
}

/// An 8-bit RGB image, row-major `height × width × 3`.
pub struct Rgb8<'a> {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// The bytes.
    pub data: &'a [u8],
}

/// `combineViews` for colour: every view sampled bilinearly (`interp2 '*linear'`) where it is
/// valid, valid samples averaged, 0 where there is none; rounded to 8 bit as MATLAB's `imwrite`
/// of a `double` image does (`round(255·x)`). Returns `h × w × 3` bytes.
pub fn stitch_rgb(views: &[(Placement, Rgb8<'_>)], rays: &ErpRays) -> Vec<u8> {
    for (p, img) in views {
        assert!(
            p.width == img.width && p.height == img.height,
            "placement and image sizes differ"
        );
    }
    for_each_pixel(rays, 3, |r, out: &mut [u8]| {
        let mut sum = [0.0f64; 3];
        let mut count = 0u32;
        for (p, img) in views {
            let Some((px, py)) = p.project(r) else {
                continue;
            };
            // 0-based; the last pixel's right neighbour gets weight 0 at the border.
            let (x, y) = (px - 1.0, py - 1.0);
            let x0 = (x.floor() as usize).min(img.width - 2);
            let y0 = (y.floor() as usize).min(img.height - 2);
            let (tx, ty) = (x - x0 as f64, y - y0 as f64);
            let at =
                |yy: usize, xx: usize, c: usize| img.data[(yy * img.width + xx) * 3 + c] as f64;
            for (c, s) in sum.iter_mut().enumerate() {
                let top = at(y0, x0, c) * (1.0 - tx) + at(y0, x0 + 1, c) * tx;
                let bottom = at(y0 + 1, x0, c) * (1.0 - tx) + at(y0 + 1, x0 + 1, c) * tx;
                *s += top * (1.0 - ty) + bottom * ty;
            }
            count += 1;
        }
        if count > 0 {
            for c in 0..3 {
                out[c] = (sum[c] / count as f64).round().clamp(0.0, 255.0) as u8;
            }
        }
    })
}

/// The reference's crop of one view about its principal point (`stitch.m`): along an axis of
/// `size` pixels with principal point `c`, `new = round(2·min(c, size − c))` pixels starting at
/// 1-based index 1 if `size − c ≥ c`, else at `size − new + 1`. Returns the 0-based start and
/// the length. MATLAB's `round` rounds halves away from zero, as [`f64::round`] does.
pub fn crop(size: usize, c: f64) -> Option<(usize, usize)> {
    let rest = size as f64 - c;
    let new = (2.0 * c.min(rest)).round();
    if !(new >= 2.0 && new <= size as f64) {
        return None;
    }
    let new = new as usize;
    let start = if rest >= c { 0 } else { size - new };
    Some((start, new))
}

/// The reference's z-depth → ray-depth factor at 1-based pixel (`x`, `y`) of a cropped view of
/// `w × h` (`stitch.m`): `√(X² + Y² + 1)` with `X = (x − w/2 − 0.5)/w`, `Y = (y − h/2 − 0.5)/h`.
/// It divides by the image size where the focal length belongs, so it is up to ~3.6 % below
/// the true factor at Matterport's view edges; kept for parity.
pub fn reference_ray_factor(x: usize, y: usize, w: usize, h: usize) -> f64 {
    let xx = (x as f64 - w as f64 / 2.0 - 0.5) / w as f64;
    let yy = (y as f64 - h as f64 / 2.0 - 0.5) / h as f64;
    (xx * xx + yy * yy + 1.0).sqrt()
}

/// The exact z-depth → Euclidean factor at 0-based pixel (`x`, `y`) of the uncropped view:
/// `|K⁻¹ (x, y, 1)|` = `√(((x − cx)/fx)² + ((y − cy)/fy)² + 1)` (Matterport's intrinsics use
/// 0-based pixel centres, as OpenCV's do).
pub fn exact_ray_factor(x: usize, y: usize, fx: f64, fy: f64, cx: f64, cy: f64) -> f64 {
    let xx = (x as f64 - cx) / fx;
    let yy = (y as f64 - cy) / fy;
    (xx * xx + yy * yy + 1.0).sqrt()
}

/// How a depth view's stored z-depth becomes ray depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RayFactor {
    /// The reference's [`reference_ray_factor`] (the default, for parity).
    Reference,
    /// The exact [`exact_ray_factor`] with the view's own intrinsics.
    Exact {
        /// Focal length x.
        fx: f64,
        /// Focal length y.
        fy: f64,
        /// Principal point x (0-based, uncropped).
        cx: f64,
        /// Principal point y.
        cy: f64,
    },
}

/// A depth view ready for stitching: its placement, its cropped z-depth (stored units) and how
/// each value becomes ray depth in metres.
pub struct DepthView {
    /// Where it lands (its size is the crop's).
    pub placement: Placement,
    /// Cropped values, row-major, `placement.height × placement.width`, 0 = no reading.
    pub values: Vec<u16>,
    /// 0-based (column, row) of the crop's first pixel in the uncropped view.
    pub origin: (usize, usize),
    /// Stored units per metre (Matterport3D: 4000).
    pub per_metre: f64,
    /// The z → ray factor.
    pub factor: RayFactor,
}

impl DepthView {
    /// Ray depth in metres at 0-based cropped pixel (`x`, `y`), computed as `stitch.m` does:
    /// `double(value)/4000 .* R` in double precision.
    #[inline]
    fn metres(&self, x: usize, y: usize, raw: u16) -> f64 {
        let (w, h) = (self.placement.width, self.placement.height);
        let r = match self.factor {
            RayFactor::Reference => reference_ray_factor(x + 1, y + 1, w, h),
            RayFactor::Exact { fx, fy, cx, cy } => {
                exact_ray_factor(x + self.origin.0, y + self.origin.1, fx, fy, cx, cy)
            }
        };
        raw as f64 / self.per_metre * r
    }
}

/// `combineViews` for depth: every view sampled at the nearest pixel (`interp2 'nearest'`)
/// where it is valid and non-zero, valid samples averaged (in metres), 0 where there is none.
pub fn stitch_depth(views: &[DepthView], rays: &ErpRays) -> Vec<f64> {
    for_each_pixel(rays, 1, |r, out: &mut [f64]| {
        let mut sum = 0.0f64;
        let mut count = 0u32;
        for v in views {
            let Some((px, py)) = v.placement.project(r) else {
                continue;
            };
            // Nearest 1-based pixel is round(P); P ≥ 1, so floor(P + 0.5) − 1 is 0-based.
            let x = ((px + 0.5).floor() as usize - 1).min(v.placement.width - 1);
            let y = ((py + 0.5).floor() as usize - 1).min(v.placement.height - 1);
            let raw = v.values[y * v.placement.width + x];
            if raw != 0 {
                sum += v.metres(x, y, raw);
                count += 1;
            }
        }
        if count > 0 {
            out[0] = sum / count as f64;
        }
    })
}

/// MATLAB's `uint16(x)`: round halves away from zero, saturate to `[0, 65535]`, NaN → 0.
pub fn matlab_uint16(x: f64) -> u16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(0.0, 65535.0) as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// PanoBasic `im2Sphere` example by hand: a view looking at (vx, vy) = (0, 0) has n = (0, 1,
    /// 0), e_x = (1, 0, 0), e_y = n × e_x = (0, 0, −1). With imW = 100, fov = 90°: f = 50. The ray
    /// (0.1, 1, −0.2)/|·| lands at Px = 50·0.1 + 50.5 = 55.5, Py = 50·0.2 + (80+1)/2 = 50.5.
    #[test]
    fn pixel_of_a_ray_by_hand() {
        let p = Placement::new(0.0, 0.0, PI / 2.0, 100, 80);
        let n = (1.0f64 + 0.01 + 0.04).sqrt();
        let (px, py) = p.project(V3::new(0.1 / n, 1.0 / n, -0.2 / n)).unwrap();
        assert!(
            (px - 55.5).abs() < 1e-12 && (py - 50.5).abs() < 1e-12,
            "{px} {py}"
        );
        // Behind the view, or outside it: nothing.
        assert_eq!(p.project(V3::new(0.0, -1.0, 0.0)), None);
        assert_eq!(p.project(V3::new(0.8f64.sqrt(), 0.2f64.sqrt(), 0.0)), None); // Px = 50·2 + 50.5
        // Looking at vx = π/2 (PanoBasic +x = geometry right): e_x = (0, −1, 0), so a ray a
        // little towards the front (+y) lands left of the centre.
        let p = Placement::new(PI / 2.0, 0.0, PI / 2.0, 100, 80);
        let n = (1.0f64 + 0.01).sqrt();
        let (px, _) = p.project(V3::new(1.0 / n, 0.1 / n, 0.0)).unwrap();
        assert!((px - (50.5 - 5.0)).abs() < 1e-12, "{px}");
    }

    /// ERP pixel ↔ ray: the centre column of row h/2 − 1 looks just right of front and just
    /// above the horizon, in PanoBasic's frame y front, z up.
    #[test]
    fn erp_rays_use_the_geometry_pixel_centres() {
        let rays = ErpRays::new(4, 8);
        // Row 1 of 4: lat = −((1.5)/4 − 0.5)π = π/8; col 4 of 8: lon = (4.5/8 − 0.5)·2π = π/8.
        let r = rays.ray(1, 4);
        let (s, c) = (PI / 8.0).sin_cos();
        assert!((r[0] - c * s).abs() < 1e-12 && (r[1] - c * c).abs() < 1e-12);
        assert!((r[2] - s).abs() < 1e-12);
        // The spec's formula with 1-based TX = 5, TY = 2, W = 8, H = 4:
        // λ = (5 − 4 − 0.5)/8 · 2π = π/8, φ = −(2 − 2 − 0.5)/4 · π = π/8.
    }

    /// Matterport's intrinsics: cx = 631.116 of 1280 → new_w = round(1262.232) = 1262 from
    /// column 1; cy = 509.202 of 1024 → 1018 from row 1; a principal point right of the
    /// centre, cx = 700.4: new_w = round(2·579.6) = 1159, starting at 1280 − 1159 + 1 = 122.
    #[test]
    fn crop_by_hand() {
        assert_eq!(crop(1280, 631.116), Some((0, 1262)));
        assert_eq!(crop(1024, 509.202), Some((0, 1018)));
        assert_eq!(crop(1280, 700.4), Some((121, 1159)));
        // Halves round away from zero: 2·10.25 = 20.5 → 21.
        assert_eq!(crop(40, 10.25), Some((0, 21)));
        assert_eq!(crop(100, -3.0), None);
    }

    /// `√(X² + Y² + 1)` by hand: at the centre pixel of an even crop X = −0.5/w; at the
    /// corner (1, 1) of a 4 × 2 view, X = (1 − 2 − 0.5)/4 = −0.375, Y = (1 − 1 − 0.5)/2 =
    /// −0.25: √(1.203125) = 1.0968728.
    #[test]
    fn ray_factors_by_hand() {
        assert!((reference_ray_factor(1, 1, 4, 2) - 1.203125f64.sqrt()).abs() < 1e-15);
        assert!(
            (reference_ray_factor(3, 2, 4, 2) - (1.0 + 0.125f64.powi(2) + 0.0625).sqrt()).abs()
                < 1e-15
        );
        // The exact factor at the left edge centre of a Matterport view: x = 0, y = cy:
        // √((631.116/1076.45)² + 1) = 1.159198.
        let f = exact_ray_factor(0, 509, 1076.45, 1077.19, 631.116, 509.0);
        assert!((f - 1.159_198).abs() < 1e-6, "{f}");
        // The reference's there: X = (1 − 631 − 0.5)/1262 = −0.499604, Y = 0.5/1018:
        // 1.117857, 3.57 % below.
        let r = reference_ray_factor(1, 510, 1262, 1018);
        assert!(
            (r - 1.117_857).abs() < 1e-6 && (1.0 - r / f - 0.0357).abs() < 1e-4,
            "{r}"
        );
    }

    #[test]
    fn uint16_rounds_half_away_and_saturates() {
        assert_eq!(matlab_uint16(2.5), 3);
        assert_eq!(matlab_uint16(2.4999), 2);
        assert_eq!(matlab_uint16(65534.5), 65535);
        assert_eq!(matlab_uint16(70000.0), 65535);
        assert_eq!(matlab_uint16(-3.0), 0);
        assert_eq!(matlab_uint16(f64::NAN), 0);
        // 16.38375 m (65535 / 4000) is the largest depth; 17 m saturates.
        assert_eq!(matlab_uint16(16.38375 * 4000.0), 65535);
        assert_eq!(matlab_uint16(17.0 * 4000.0), 65535);
        assert_eq!(matlab_uint16(4000.5), 4001);
    }

    /// Two overlapping constant views average (a huge focal length makes the factor 1);
    /// pixels no view reaches stay 0.
    #[test]
    fn stitching_averages_valid_samples() {
        let rays = ErpRays::new(16, 32);
        let a = Placement::new(0.0, 0.0, PI / 2.0, 8, 8);
        let b = Placement::new(0.3, 0.0, PI / 2.0, 8, 8);
        let views = [
            DepthView {
                placement: a,
                values: vec![4000; 64],
                origin: (0, 0),
                per_metre: 4000.0,
                factor: RayFactor::Exact {
                    fx: 1e12,
                    fy: 1e12,
                    cx: 0.0,
                    cy: 0.0,
                },
            },
            DepthView {
                placement: b,
                values: vec![8000; 64],
                origin: (0, 0),
                per_metre: 4000.0,
                factor: RayFactor::Exact {
                    fx: 1e12,
                    fy: 1e12,
                    cx: 0.0,
                    cy: 0.0,
                },
            },
        ];
        let d = stitch_depth(&views, &rays);
        let both = (0..16 * 32)
            .filter(|&k| {
                let r = rays.ray(k / 32, k % 32);
                a.project(r).is_some() && b.project(r).is_some()
            })
            .collect::<Vec<_>>();
        assert!(!both.is_empty());
        for k in 0..16 * 32 {
            let r = rays.ray(k / 32, k % 32);
            let want = match (a.project(r).is_some(), b.project(r).is_some()) {
                (true, true) => 1.5,
                (true, false) => 1.0,
                (false, true) => 2.0,
                (false, false) => 0.0,
            };
            assert!((d[k] - want).abs() < 1e-6, "pixel {k}: {} vs {want}", d[k]);
        }
        // A zero reading is not a sample.
        let mut holes = views;
        holes[1].values = vec![0; 64];
        let d = stitch_depth(&holes, &rays);
        for &k in &both {
            assert!((d[k] - 1.0).abs() < 1e-6);
        }
    }
}
