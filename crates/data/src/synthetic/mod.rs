//! The embedded `synthetic` dataset: indoor panoramas ray-cast on the fly, deterministic per
//! `(seed, index)`, at any resolution, with no file and no download.
//!
//! A scene ([`Scene::generate`]) is a box room of random size (its diagonal is at most 9.8 m,
//! so every depth is ≤ 10 m and valid), a camera at a random position and height, three to
//! eight pieces of furniture (boxes turned about the vertical, tables on four legs, cylinders,
//! pillars), doors, pictures and windows painted on the walls, a procedural texture on every
//! surface (planks, tiles, checks, stripes, value noise) and one to three ceiling lights with
//! shadows. Rendering ([`Scene::render`]) casts one analytic ray per ERP pixel centre (the
//! conventions of `pano-geometry`) and returns RGB plus the ray length in metres.
//!
//! **Brightness does not encode distance.** 3D60's renders light the scene from the camera, so
//! image brightness falls off with depth and a network can read depth off it. Here
//! light comes only from the ceiling lights and a uniform ambient term, never from the camera,
//! and each scene gets a random exposure; a test bounds the brightness–depth correlation.

use pano_geometry::{Erp, Image, Vec3};
use rayon::prelude::*;

use crate::rng::Rng;

mod generate;
mod texture;
mod trace;

pub use generate::MAX_ROOM_DIAGONAL;

type V3 = Vec3<f32>;

/// A procedural texture pattern, evaluated on surface coordinates in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// One colour with a soft low-frequency variation.
    Plain,
    /// Squares of side `scale`.
    Checker,
    /// Vertical stripes of width `scale` (wallpaper).
    Stripes,
    /// Floor boards `scale` wide, staggered, each with its own tint.
    Planks,
    /// Square tiles of side `scale` with grout lines.
    Tiles,
    /// Blotchy value noise at feature size `scale`.
    Noise,
}

/// A surface's look: two colours mixed by a pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Main colour (linear RGB albedo).
    pub base: V3,
    /// Second colour of the pattern.
    pub alt: V3,
    /// The pattern.
    pub pattern: Pattern,
    /// Pattern size in metres.
    pub scale: f32,
    /// Emitted light (windows, lamp shades): added unlit.
    pub emit: f32,
}

impl Material {
    /// A plain material of one colour.
    pub fn plain(base: V3) -> Self {
        Material {
            base,
            alt: base,
            pattern: Pattern::Plain,
            scale: 1.0,
            emit: 0.0,
        }
    }
}

/// A piece of furniture's shape. Boxes and cylinders stand upright.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box with centre `centre`, half sizes `half`, turned by `yaw` radians about +y.
    Box {
        /// Centre (m).
        centre: V3,
        /// Half sizes along its own x, y, z (m).
        half: V3,
        /// Turn about the vertical (radians).
        yaw: f32,
    },
    /// A vertical cylinder with axis at (`x`, `z`) from height `y0` to `y1`.
    Cylinder {
        /// Axis x (m).
        x: f32,
        /// Axis z (m).
        z: f32,
        /// Radius (m).
        radius: f32,
        /// Bottom (m).
        y0: f32,
        /// Top (m).
        y1: f32,
    },
}

/// A piece of furniture: a shape and its material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Object {
    /// Geometry.
    pub shape: Shape,
    /// Look.
    pub material: Material,
}

/// A rectangle painted on a wall (door, picture, window), in wall coordinates (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decal {
    /// Wall index: 0 = x = 0, 1 = x = max, 2 = z = 0, 3 = z = max.
    pub wall: usize,
    /// Horizontal extent along the wall.
    pub u: [f32; 2],
    /// Vertical extent.
    pub v: [f32; 2],
    /// Look.
    pub material: Material,
}

/// A point light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Position (m).
    pub pos: V3,
    /// Colour × intensity.
    pub power: V3,
}

/// A room: the box `[0, size.x] × [0, size.y] × [0, size.z]` (y up), its contents and lights.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Room size (m): x, height y, z.
    pub size: V3,
    /// Camera centre (m), inside the room.
    pub camera: V3,
    /// Walls x = 0, x = max, z = 0, z = max, then floor, then ceiling.
    pub surfaces: [Material; 6],
    /// Furniture.
    pub objects: Vec<Object>,
    /// Doors, pictures, windows.
    pub decals: Vec<Decal>,
    /// Lights.
    pub lights: Vec<Light>,
    /// Uniform ambient light.
    pub ambient: f32,
    /// Linear scale before the display gamma.
    pub exposure: f32,
}

/// A uniform draw from `[lo, hi)` as `f32`.
fn uniform_f32(rng: &mut Rng, lo: f64, hi: f64) -> f32 {
    rng.range(lo, hi) as f32
}

impl Scene {
    /// An empty room of `size` with plain grey surfaces, one light in the ceiling centre and
    /// the camera at `camera` (for tests and examples; `[x, y, z]` arrays or [`Vec3`]s).
    pub fn empty_room(size: impl Into<V3>, camera: impl Into<V3>) -> Scene {
        let (size, camera) = (size.into(), camera.into());
        Scene {
            size,
            camera,
            surfaces: [Material::plain(V3::splat(0.6)); 6],
            objects: Vec::new(),
            decals: Vec::new(),
            lights: vec![Light {
                pos: V3::new(size.x / 2.0, size.y - 0.1, size.z / 2.0),
                power: V3::splat(4.0),
            }],
            ambient: 0.2,
            exposure: 1.0,
        }
    }

    /// Linear radiance (times exposure) and depth, without the display transform.
    fn render_linear(&self, height: usize, width: usize) -> (Image, Image) {
        let erp = Erp::new(height, width);
        let cols: Vec<(f32, f32)> = (0..width)
            .map(|j| {
                let lon = erp.pixel_centre(0, j).lon as f32;
                lon.sin_cos()
            })
            .collect();
        let mut rgb = vec![0f32; height * width * 3];
        let mut depth = vec![0f32; height * width];
        let tracer = self.tracer();
        rgb.par_chunks_mut(width * 3)
            .zip(depth.par_chunks_mut(width))
            .enumerate()
            .for_each(|(i, (rgb_row, depth_row))| {
                let (sl, cl) = (erp.pixel_centre(i, 0).lat as f32).sin_cos();
                for (j, &(so, co)) in cols.iter().enumerate() {
                    let d = V3::new(cl * so, sl, cl * co);
                    let (c, t) = self.shade(&tracer, d);
                    for k in 0..3 {
                        rgb_row[j * 3 + k] = c[k] * self.exposure;
                    }
                    depth_row[j] = t;
                }
            });
        (
            Image::new(height, width, 3, rgb),
            Image::new(height, width, 1, depth),
        )
    }

    /// Render the `height × width` ERP panorama seen from the camera: RGB in `[0, 1]` (gamma
    /// 2.2, clipped, rounded to 8-bit levels like a stored image) and the ray length in metres
    /// from the camera centre to the first surface, for every pixel centre.
    pub fn render(&self, height: usize, width: usize) -> (Image, Image) {
        let (mut rgb, depth) = self.render_linear(height, width);
        for v in &mut rgb.data {
            *v = display(*v);
        }
        (rgb, depth)
    }

    /// RGB (as [`Scene::render`] makes it) and the ray length in metres along each of `dirs`
    /// (any length, not zero) from `origin` instead of the camera: other cameras in the same
    /// room, e.g. the perspective views and skybox faces of a Matterport3D-like rig.
    pub fn render_rays(&self, origin: V3, dirs: &[V3]) -> (Vec<V3>, Vec<f32>) {
        let scene = Scene {
            camera: origin,
            ..self.clone()
        };
        let tracer = scene.tracer();
        dirs.par_iter()
            .map(|&d| {
                let (c, t) = scene.shade(&tracer, d.normalized());
                (c.map(|v| display(v * scene.exposure)), t)
            })
            .unzip()
    }
}

/// The range a scene's mean linear brightness is exposed to (drawn uniformly per scene).
pub const EXPOSURE_TARGETS: (f64, f64) = (0.16, 0.32);

/// The display gamma of the rendered images: display value `x^(1/GAMMA)`.
pub const GAMMA: f32 = 2.2;

/// Linear radiance (times exposure) → display value `x^(1/GAMMA)`, clipped to `[0, 1]` and
/// rounded to 8-bit levels.
fn display(v: f32) -> f32 {
    let lut = gamma_lut();
    lut[(v.clamp(0.0, 1.0) * (lut.len() - 1) as f32 + 0.5) as usize]
}

/// Linear `[0, 1]` (in 4096 steps) → display value `x^(1/GAMMA)` rounded to 8-bit levels.
fn gamma_lut() -> &'static [f32; 4096] {
    static LUT: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| {
        std::array::from_fn(|i| ((i as f32 / 4095.0).powf(1.0 / GAMMA) * 255.0).round() / 255.0)
    })
}

#[cfg(test)]
mod tests {
    use std::f32::consts::PI;

    use super::*;
    use pano_geometry::depth::is_valid_depth;

    /// A 4 × 3 × 6 m room, camera at (1, 1.5, 2); the 32 × 64 pixel (15, 32) looks at
    /// lon = lat = π/64, so it hits the front wall z = 6 at t = 4 / (cos(π/64)·cos(π/64)).
    #[test]
    fn depth_equals_the_analytic_distance_to_a_known_wall() {
        let scene = Scene::empty_room([4.0, 3.0, 6.0], [1.0, 1.5, 2.0]);
        let (_, depth) = scene.render(32, 64);
        let c = (PI / 64.0).cos();
        let want = 4.0 / (c * c); // 4.00966
        let got = depth.get(15, 32, 0);
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        // Straight-ish down (last row) hits the floor at about the camera height.
        let down = depth.get(31, 0, 0);
        let lat = PI / 2.0 - PI / 64.0;
        assert!((down - 1.5 / lat.sin()).abs() < 1e-4, "{down}");
        // A box in front: its near face z = 3.5 is at 1.5 / cos² along the same pixel.
        let mut scene = scene;
        scene.objects.push(Object {
            shape: Shape::Box {
                centre: V3::new(1.0, 1.5, 4.0),
                half: V3::splat(0.5),
                yaw: 0.0,
            },
            material: Material::plain(V3::splat(0.5)),
        });
        let (_, depth) = scene.render(32, 64);
        assert!((depth.get(15, 32, 0) - 1.5 / (c * c)).abs() < 1e-4);
    }

    /// Rays cast from the camera along the ERP pixel centres give what `render` gives.
    #[test]
    fn render_rays_from_the_camera_is_render() {
        let scene = Scene::generate(2, 5);
        let (rgb, depth) = scene.render(16, 32);
        let erp = Erp::new(16, 32);
        let dirs: Vec<V3> = (0..16 * 32)
            .map(|k| {
                let d = erp.pixel_centre(k / 32, k % 32).dir();
                d.map(|v| v as f32)
            })
            .collect();
        let (c, t) = scene.render_rays(scene.camera, &dirs);
        for k in 0..16 * 32 {
            assert!((t[k] - depth.data[k]).abs() < 1e-4, "pixel {k}");
            for ch in 0..3 {
                assert!((c[k][ch] - rgb.data[3 * k + ch]).abs() <= 1.0 / 255.0 + 1e-6);
            }
        }
    }

    #[test]
    fn a_cylinder_in_front_is_at_its_analytic_distance() {
        let mut scene = Scene::empty_room([4.0, 3.0, 6.0], [1.0, 1.5, 2.0]);
        scene.objects.push(Object {
            shape: Shape::Cylinder {
                x: 1.0,
                z: 4.0,
                radius: 0.5,
                y0: 0.0,
                y1: 3.0,
            },
            material: Material::plain(V3::splat(0.5)),
        });
        assert!((scene.ray_length(V3::new(0.0, 0.0, 1.0)) - 1.5).abs() < 1e-5);
        // Looking down from above onto a cap: camera at 1.5, cap at 1.0, straight down: 0.5.
        scene.camera = V3::new(1.0, 1.5, 4.0);
        scene.objects[0].shape = Shape::Cylinder {
            x: 1.0,
            z: 4.0,
            radius: 0.5,
            y0: 0.0,
            y1: 1.0,
        };
        assert!((scene.ray_length(V3::new(0.0, -1.0, 0.0)) - 0.5).abs() < 1e-5);
    }

    #[test]
    fn generated_scenes_are_valid_deterministic_and_distinct() {
        let (h, w) = (32, 64);
        let mut previous: Option<Image> = None;
        for index in 0..12 {
            let scene = Scene::generate(3, index);
            assert!(scene.size.norm() <= MAX_ROOM_DIAGONAL);
            let (rgb, depth) = scene.render(h, w);
            assert!(
                depth.data.iter().all(|&d| is_valid_depth(d)),
                "scene {index}"
            );
            assert!(rgb.data.iter().all(|v| (0.0..=1.0).contains(v)));
            let (rgb2, depth2) = Scene::generate(3, index).render(h, w);
            assert_eq!(
                (&rgb, &depth),
                (&rgb2, &depth2),
                "scene {index} not reproducible"
            );
            if let Some(p) = &previous {
                assert_ne!(p, &rgb, "scenes {} and {index} look the same", index - 1);
            }
            previous = Some(rgb);
        }
        assert_ne!(Scene::generate(3, 0), Scene::generate(4, 0));
    }

    /// A scene lit from the camera (3D60's flaw) has a strongly negative brightness–depth
    /// correlation; ours must not. Mean over scenes of the per-image Pearson r.
    #[test]
    fn brightness_does_not_encode_distance() {
        fn pearson(a: &[f32], b: &[f32]) -> f64 {
            let n = a.len() as f64;
            let (ma, mb) = (
                a.iter().map(|&x| x as f64).sum::<f64>() / n,
                b.iter().map(|&x| x as f64).sum::<f64>() / n,
            );
            let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
            for (&x, &y) in a.iter().zip(b) {
                let (dx, dy) = (x as f64 - ma, y as f64 - mb);
                sab += dx * dy;
                saa += dx * dx;
                sbb += dy * dy;
            }
            sab / (saa * sbb).sqrt().max(1e-12)
        }
        let luminance = |rgb: &Image| -> Vec<f32> {
            rgb.data
                .chunks_exact(3)
                .map(|p| p[0] + p[1] + p[2])
                .collect()
        };
        let n = 16;
        let mut ours = 0.0;
        let mut headlight = 0.0;
        for index in 0..n {
            let mut scene = Scene::generate(11, index);
            let (rgb, depth) = scene.render(32, 64);
            ours += pearson(&luminance(&rgb), &depth.data) / n as f64;
            // The flaw, for contrast: a single light at the camera.
            scene.lights = vec![Light {
                pos: scene.camera,
                power: V3::splat(4.0),
            }];
            scene.ambient = 0.0;
            let (rgb, depth) = scene.render(32, 64);
            headlight += pearson(&luminance(&rgb), &depth.data) / n as f64;
        }
        assert!(
            headlight < -0.4,
            "the contrast case should correlate: {headlight}"
        );
        assert!(ours.abs() < 0.25, "brightness–depth correlation {ours}");
    }
}
