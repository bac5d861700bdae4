//! Unit directions, longitude/latitude, and equirectangular pixel coordinates (UniFuse
//! `datasets/util.py::Equirec2Cube`).

use std::f64::consts::PI;

use crate::vec3::Vec3;

/// A direction in the reference's frame: `x` right, `y` up, `z` front. Not necessarily unit length.
pub type Dir = Vec3<f64>;

/// Longitude and latitude in radians: `lon = 0` is front, `+π/2` right; `lat = +π/2` is up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LonLat {
    /// Longitude in `(-π, π]`.
    pub lon: f64,
    /// Latitude in `[-π/2, π/2]`.
    pub lat: f64,
}

impl Dir {
    /// `lon = atan2(x, z)`, `lat = atan2(y, sqrt(x² + z²))`, as the reference computes them.
    pub fn lonlat(self) -> LonLat {
        LonLat {
            lon: self.x.atan2(self.z),
            lat: self.y.atan2(self.x.hypot(self.z)),
        }
    }
}

impl LonLat {
    /// The unit direction with this longitude and latitude.
    pub fn dir(self) -> Dir {
        let (sl, cl) = self.lat.sin_cos();
        let (so, co) = self.lon.sin_cos();
        Dir {
            x: cl * so,
            y: sl,
            z: cl * co,
        }
    }
}

/// An equirectangular grid of `height` rows and `width` columns covering the whole sphere.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Erp {
    /// Rows (latitude).
    pub height: usize,
    /// Columns (longitude).
    pub width: usize,
}

impl Erp {
    /// The grid of `height × width` pixels. Panics if either is zero.
    pub fn new(height: usize, width: usize) -> Self {
        assert!(
            height > 0 && width > 0,
            "an ERP grid needs at least one pixel, got {height}×{width}"
        );
        Self { height, width }
    }

    /// Longitude and latitude of the centre of pixel (`row`, `col`).
    pub fn pixel_centre(&self, row: usize, col: usize) -> LonLat {
        LonLat {
            lon: ((col as f64 + 0.5) / self.width as f64 - 0.5) * 2.0 * PI,
            lat: -((row as f64 + 0.5) / self.height as f64 - 0.5) * PI,
        }
    }

    /// The solid angle (steradians) of one pixel of `row`: the integral of `cos(lat)` over the
    /// pixel, `(2π / w) · (sin(lat_top) − sin(lat_bottom))`. The pixels of the grid sum to 4π;
    /// the ERP grid oversamples the poles by `1 / cos(lat)`, which these weights undo.
    pub fn pixel_solid_angle(&self, row: usize) -> f64 {
        let lat = |edge: usize| PI / 2.0 - edge as f64 * PI / self.height as f64;
        2.0 * PI / self.width as f64 * (lat(row).sin() - lat(row + 1).sin())
    }

    /// Continuous pixel coordinates `(x, y)` of a direction, with pixel centres at integers:
    /// `x = (lon/2π + 0.5)·w − 0.5`, `y = (−lat/π + 0.5)·h − 0.5` (the reference's `coor_x`,
    /// `coor_y`). `x` lies in `[−0.5, w − 0.5]`, `y` in `[−0.5, h − 0.5]`.
    pub fn to_pixel(&self, ll: LonLat) -> (f64, f64) {
        (
            (ll.lon / (2.0 * PI) + 0.5) * self.width as f64 - 0.5,
            (-ll.lat / PI + 0.5) * self.height as f64 - 0.5,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_direction_pixel_round_trip() {
        let erp = Erp::new(37, 74);
        for row in 0..erp.height {
            for col in 0..erp.width {
                let (x, y) = erp.to_pixel(erp.pixel_centre(row, col).dir().lonlat());
                assert!((x - col as f64).abs() < 1e-9, "col {col}: got x = {x}");
                assert!((y - row as f64).abs() < 1e-9, "row {row}: got y = {y}");
            }
        }
    }

    #[test]
    fn axes_match_the_reference() {
        let erp = Erp::new(8, 16);
        // The image centre is front (+z); a quarter to the right is +x; the top row is up.
        let front = LonLat { lon: 0.0, lat: 0.0 }.dir();
        assert!((front.z - 1.0).abs() < 1e-12);
        let right = LonLat {
            lon: PI / 2.0,
            lat: 0.0,
        }
        .dir();
        assert!((right.x - 1.0).abs() < 1e-12);
        assert!(erp.pixel_centre(0, 8).lat > 0.0 && erp.pixel_centre(0, 8).dir().y > 0.9);
        assert!(
            erp.pixel_centre(4, 0).lon < -2.9,
            "column 0 is behind, at the left edge"
        );
        let (x, _) = erp.to_pixel(LonLat { lon: 0.0, lat: 0.0 });
        assert_eq!(x, 7.5, "lon 0 lies between columns w/2 − 1 and w/2");
    }

    #[test]
    fn solid_angles_sum_to_the_sphere_and_follow_cos_latitude() {
        for (h, w) in [(1, 1), (7, 14), (64, 128), (512, 1024)] {
            let erp = Erp::new(h, w);
            let total: f64 = (0..h).map(|r| w as f64 * erp.pixel_solid_angle(r)).sum();
            assert!((total - 4.0 * PI).abs() < 1e-9, "{h}×{w}: {total}");
        }
        // A fine grid: each pixel is cos(lat) · dlon · dlat to second order.
        let erp = Erp::new(512, 1024);
        let cell = (PI / 512.0) * (2.0 * PI / 1024.0);
        for row in [0, 100, 255, 256, 511] {
            let want = erp.pixel_centre(row, 0).lat.cos() * cell;
            let got = erp.pixel_solid_angle(row);
            assert!(
                (got - want).abs() < 1e-5 * want,
                "row {row}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn seam_is_continuous_at_lon_180() {
        // The last and the first column are neighbours on the sphere: their centres are one
        // column apart across lon ±180°, as any two adjacent columns are.
        let erp = Erp::new(16, 32);
        let step = erp.pixel_centre(8, 1).dir();
        let a = erp.pixel_centre(8, 0).dir();
        let b = erp.pixel_centre(8, 31).dir();
        let dist = |p: Dir, q: Dir| (p - q).norm();
        assert!((dist(a, b) - dist(a, step)).abs() < 1e-12);
        assert!(a.z < 0.0 && b.z < 0.0 && a.x < 0.0 && b.x > 0.0);
    }
}
