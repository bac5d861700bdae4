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
//! image brightness falls off with depth and a network can read depth off it (spec §5). Here
//! light comes only from the ceiling lights and a uniform ambient term, never from the camera,
//! and each scene gets a random exposure; a test bounds the brightness–depth correlation.

use std::f32::consts::PI;

use pano_geometry::{Erp, Image};
use rayon::prelude::*;

use crate::rng::Rng;

type V3 = [f32; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add_scaled(a: V3, d: V3, t: f32) -> V3 {
    [a[0] + d[0] * t, a[1] + d[1] * t, a[2] + d[2] * t]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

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

/// Which surface a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Surface {
    Room(usize),
    Object(usize),
}

#[derive(Clone, Copy, Debug)]
struct Hit {
    t: f32,
    normal: V3,
    surface: Surface,
    uv: (f32, f32),
}

const EPS: f32 = 1e-4;

/// A bounding sphere seen from a fixed ray origin: `oc` = centre − origin.
#[derive(Clone, Copy, Debug)]
struct Cull {
    oc: V3,
    oc2: f32,
    r: f32,
}

impl Cull {
    /// Whether a ray along unit `d` can hit the sphere at `0 < t < t_max` (conservative).
    fn may_hit(&self, d: V3, t_max: f32) -> bool {
        let tca = dot(self.oc, d);
        let r2 = self.r * self.r;
        !(self.oc2 - tca * tca > r2 || (tca < 0.0 && self.oc2 > r2) || tca - self.r > t_max)
    }
}

/// Everything a render reuses for every ray: the shapes and their culling data from the camera
/// and from each light (shadow rays are cast from the light towards the surface, so their
/// origin is fixed too).
struct Tracer {
    prims: Vec<Prim>,
    from_camera: Vec<Cull>,
    from_lights: Vec<Vec<Cull>>,
}

/// A shape ready for tracing: its turn precomputed, and a bounding sphere for cheap misses.
#[derive(Clone, Copy, Debug)]
struct Prim {
    shape: Shape,
    sin: f32,
    cos: f32,
    centre: V3,
    radius: f32,
}

impl Prim {
    fn new(shape: Shape) -> Prim {
        let (yaw, centre, radius) = match shape {
            Shape::Box { centre, half, yaw } => (yaw, centre, dot(half, half).sqrt()),
            Shape::Cylinder {
                x,
                z,
                radius,
                y0,
                y1,
            } => {
                let hh = (y1 - y0) / 2.0;
                (0.0, [x, y0 + hh, z], (radius * radius + hh * hh).sqrt())
            }
        };
        let (sin, cos) = yaw.sin_cos();
        Prim {
            shape,
            sin,
            cos,
            centre,
            radius,
        }
    }

    /// The bounding-sphere test data for rays from `o`.
    fn cull_from(&self, o: V3) -> Cull {
        let oc = sub(self.centre, o);
        Cull {
            oc,
            oc2: dot(oc, oc),
            r: self.radius,
        }
    }

    /// Nearest intersection with `t > EPS`: (t, normal, uv).
    fn intersect(&self, o: V3, d: V3) -> Option<(f32, V3, (f32, f32))> {
        match self.shape {
            Shape::Box { centre, half, .. } => {
                let (s, c) = (self.sin, self.cos);
                // World → box frame: rotate by −yaw about y.
                let rel = sub(o, centre);
                let lo = [c * rel[0] - s * rel[2], rel[1], s * rel[0] + c * rel[2]];
                let ld = [c * d[0] - s * d[2], d[1], s * d[0] + c * d[2]];
                let (mut tn, mut tf, mut axis) = (f32::NEG_INFINITY, f32::INFINITY, 0);
                for a in 0..3 {
                    if ld[a].abs() < 1e-12 {
                        if lo[a].abs() > half[a] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[a];
                    let (mut t0, mut t1) = ((-half[a] - lo[a]) * inv, (half[a] - lo[a]) * inv);
                    if t0 > t1 {
                        std::mem::swap(&mut t0, &mut t1);
                    }
                    if t0 > tn {
                        tn = t0;
                        axis = a;
                    }
                    tf = tf.min(t1);
                }
                if tn > tf || tn <= EPS {
                    return None; // missed, or the origin is inside
                }
                let mut ln = [0.0; 3];
                ln[axis] = -ld[axis].signum();
                // Box frame → world: rotate by +yaw.
                let normal = [c * ln[0] + s * ln[2], ln[1], -s * ln[0] + c * ln[2]];
                let p = add_scaled(lo, ld, tn);
                let uv = match axis {
                    0 => (p[2] + half[2], p[1] + half[1]),
                    1 => (p[0] + half[0], p[2] + half[2]),
                    _ => (p[0] + half[0], p[1] + half[1]),
                };
                Some((tn, normal, uv))
            }
            Shape::Cylinder {
                x,
                z,
                radius,
                y0,
                y1,
            } => {
                let (ox, oz) = (o[0] - x, o[2] - z);
                let mut best: Option<(f32, V3, (f32, f32))> = None;
                let a = d[0] * d[0] + d[2] * d[2];
                if a > 1e-12 {
                    let b = ox * d[0] + oz * d[2];
                    let c = ox * ox + oz * oz - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 && c > 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let y = o[1] + t * d[1];
                        if t > EPS && (y0..=y1).contains(&y) {
                            let (px, pz) = (ox + t * d[0], oz + t * d[2]);
                            let n = [px / radius, 0.0, pz / radius];
                            best = Some((t, n, (pz.atan2(px) * radius, y)));
                        }
                    }
                }
                if d[1].abs() > 1e-12 {
                    for (cap, ny) in [(y1, 1.0f32), (y0, -1.0)] {
                        // Only the side facing the origin can be hit first.
                        if (o[1] - cap) * ny <= 0.0 {
                            continue;
                        }
                        let t = (cap - o[1]) / d[1];
                        let (px, pz) = (ox + t * d[0], oz + t * d[2]);
                        if t > EPS
                            && px * px + pz * pz <= radius * radius
                            && best.is_none_or(|b| t < b.0)
                        {
                            best = Some((t, [0.0, ny, 0.0], (px, pz)));
                        }
                    }
                }
                best
            }
        }
    }
}

impl Shape {
    /// The footprint's centre and the radius of a circle around it (for placement checks).
    fn footprint(&self) -> ([f32; 2], f32) {
        match *self {
            Shape::Box { centre, half, .. } => ([centre[0], centre[2]], half[0].hypot(half[2])),
            Shape::Cylinder { x, z, radius, .. } => ([x, z], radius),
        }
    }
}

/// `x.floor()` without the libm call (baseline x86-64 has no rounding instruction).
fn floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    if t > x { t - 1.0 } else { t }
}

fn hash(a: i32, b: i32, seed: u32) -> f32 {
    let mut h = (a as u32).wrapping_mul(0x8da6_b343) ^ (b as u32).wrapping_mul(0xd816_3841) ^ seed;
    h = (h ^ (h >> 13)).wrapping_mul(0x85eb_ca6b);
    h ^= h >> 16;
    (h & 0xffff) as f32 / 65535.0
}

/// Smooth value noise in `[0, 1]` at unit feature size.
fn value_noise(u: f32, v: f32, seed: u32) -> f32 {
    let (iu, iv) = (floor(u), floor(v));
    let (fu, fv) = (u - iu, v - iv);
    let (su, sv) = (fu * fu * (3.0 - 2.0 * fu), fv * fv * (3.0 - 2.0 * fv));
    let (i, j) = (iu as i32, iv as i32);
    let (h00, h10) = (hash(i, j, seed), hash(i + 1, j, seed));
    let (h01, h11) = (hash(i, j + 1, seed), hash(i + 1, j + 1, seed));
    let a = h00 + su * (h10 - h00);
    let b = h01 + su * (h11 - h01);
    a + sv * (b - a)
}

fn mix(a: V3, b: V3, t: f32) -> V3 {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

impl Material {
    /// Albedo at surface coordinates `(u, v)` in metres.
    fn albedo(&self, u: f32, v: f32, seed: u32) -> V3 {
        let (su, sv) = (u / self.scale, v / self.scale);
        match self.pattern {
            Pattern::Plain => {
                let n = value_noise(u * 1.5, v * 1.5, seed);
                self.base.map(|c| c * (0.93 + 0.14 * n))
            }
            Pattern::Checker => {
                let odd = (floor(su) as i64 + floor(sv) as i64) & 1 == 1;
                if odd { self.alt } else { self.base }
            }
            Pattern::Stripes => {
                if (floor(su) as i64) & 1 == 1 {
                    self.alt
                } else {
                    self.base
                }
            }
            Pattern::Planks => {
                let row = floor(sv);
                let len = 4.0;
                let along = su / len + hash(row as i32, 7, seed);
                let plank = floor(along);
                let tint = hash(row as i32, plank as i32, seed);
                let (fu, fv) = (along - plank, sv - row);
                let gap = !(0.01..=0.99).contains(&fu) || !(0.04..=0.96).contains(&fv);
                let g = fv * 6.0 + 0.5 * value_noise(su * 2.0, sv, seed);
                let grain = 0.9 + 0.2 * (g - floor(g) - 0.5).abs();
                let c = mix(self.base, self.alt, tint).map(|x| x * grain);
                if gap { c.map(|x| x * 0.45) } else { c }
            }
            Pattern::Tiles => {
                let (fu, fv) = (su - floor(su), sv - floor(sv));
                let grout = fu < 0.04 || fv < 0.04;
                if grout {
                    self.alt
                } else {
                    let t = 0.9 + 0.1 * hash(floor(su) as i32, floor(sv) as i32, seed);
                    self.base.map(|x| x * t)
                }
            }
            Pattern::Noise => {
                let n = 0.6 * value_noise(su, sv, seed)
                    + 0.4 * value_noise(su * 3.1, sv * 3.1, seed ^ 9);
                mix(self.base, self.alt, n)
            }
        }
    }
}

/// A random colour: hue anywhere, saturation and value in the given ranges (linear RGB).
fn colour(rng: &mut Rng, sat: (f64, f64), val: (f64, f64)) -> V3 {
    let h = rng.uniform() as f32;
    let s = rng.range(sat.0, sat.1) as f32;
    let v = rng.range(val.0, val.1) as f32;
    let k = |n: f32| {
        let k = (n + h * 6.0) % 6.0;
        v - v * s * k.min(4.0 - k).clamp(0.0, 1.0)
    };
    [k(5.0), k(3.0), k(1.0)]
}

fn random_material(
    rng: &mut Rng,
    patterns: &[Pattern],
    sat: (f64, f64),
    val: (f64, f64),
) -> Material {
    let pattern = patterns[rng.inclusive(0, patterns.len() - 1)];
    let base = colour(rng, sat, val);
    let alt = match pattern {
        Pattern::Tiles => base.map(|c| c * 0.5),
        _ if rng.chance(0.5) => {
            let f = uniform_f32(rng, 0.5, 0.8);
            base.map(|c| c * f)
        }
        _ => colour(rng, sat, val),
    };
    let scale = match pattern {
        Pattern::Plain => 1.0,
        Pattern::Checker | Pattern::Tiles => uniform_f32(rng, 0.2, 0.6),
        Pattern::Stripes => uniform_f32(rng, 0.05, 0.3),
        Pattern::Planks => uniform_f32(rng, 0.12, 0.25),
        Pattern::Noise => uniform_f32(rng, 0.3, 1.2),
    };
    Material {
        base,
        alt,
        pattern,
        scale,
        emit: 0.0,
    }
}

/// A uniform draw from `[lo, hi)` as `f32`.
fn uniform_f32(rng: &mut Rng, lo: f64, hi: f64) -> f32 {
    rng.range(lo, hi) as f32
}

/// The room diagonal limit: no point of the room is farther than this from the camera.
pub const MAX_ROOM_DIAGONAL: f32 = 9.8;

impl Scene {
    /// An empty room of `size` with plain grey surfaces, one light in the ceiling centre and
    /// the camera at `camera` (for tests and examples).
    pub fn empty_room(size: V3, camera: V3) -> Scene {
        Scene {
            size,
            camera,
            surfaces: [Material::plain([0.6; 3]); 6],
            objects: Vec::new(),
            decals: Vec::new(),
            lights: vec![Light {
                pos: [size[0] / 2.0, size[1] - 0.1, size[2] / 2.0],
                power: [4.0; 3],
            }],
            ambient: 0.2,
            exposure: 1.0,
        }
    }

    /// The scene of `index` for `seed`: a pure function of both.
    pub fn generate(seed: u64, index: u64) -> Scene {
        let mut rng = Rng::new(&[0x5ce7e, seed, index]);
        let size = loop {
            let s = [
                uniform_f32(&mut rng, 2.5, 7.5),
                uniform_f32(&mut rng, 2.4, 3.4),
                uniform_f32(&mut rng, 2.5, 7.5),
            ];
            if dot(s, s).sqrt() <= MAX_ROOM_DIAGONAL {
                break s;
            }
        };
        let (sx, sy, sz) = (size[0], size[1], size[2]);
        let camera = [
            uniform_f32(&mut rng, 0.6, (sx - 0.6) as f64),
            uniform_f32(&mut rng, 0.9, (sy - 0.5).min(1.9) as f64),
            uniform_f32(&mut rng, 0.6, (sz - 0.6) as f64),
        ];
        use Pattern::*;
        let wall = random_material(
            &mut rng,
            &[Plain, Plain, Stripes, Noise],
            (0.05, 0.45),
            (0.45, 0.9),
        );
        let mut surfaces = [wall; 6];
        if rng.chance(0.4) {
            let accent = rng.inclusive(0, 3);
            surfaces[accent] =
                random_material(&mut rng, &[Plain, Stripes, Checker], (0.2, 0.7), (0.3, 0.8));
        }
        surfaces[4] = random_material(
            &mut rng,
            &[Planks, Planks, Tiles, Checker, Noise],
            (0.2, 0.7),
            (0.2, 0.7),
        );
        surfaces[5] = random_material(&mut rng, &[Plain, Tiles], (0.0, 0.1), (0.75, 0.95));

        let mut objects: Vec<Object> = Vec::new();
        let furniture = &[Plain, Noise, Checker, Stripes, Planks];
        let n = rng.inclusive(3, 8);
        let mut tries = 0;
        while count_pieces(&objects) < n && tries < 60 {
            tries += 1;
            let mat = random_material(&mut rng, furniture, (0.1, 0.8), (0.15, 0.85));
            let kind = rng.uniform();
            let against_wall = rng.chance(0.5);
            let yaw = if rng.chance(0.6) {
                0.0
            } else {
                uniform_f32(&mut rng, 0.0, PI as f64)
            };
            let pieces: Vec<Shape> = if kind < 0.45 {
                // Cabinet, bed, sofa, shelf: a box on the floor.
                let half = [
                    uniform_f32(&mut rng, 0.2, 1.0),
                    uniform_f32(&mut rng, 0.15, 0.9_f64.min((sy as f64 - 0.2) / 2.0)),
                    uniform_f32(&mut rng, 0.2, 0.6),
                ];
                let Some((x, z)) = place(&mut rng, size, half[0].hypot(half[2]), against_wall)
                else {
                    continue;
                };
                vec![Shape::Box {
                    centre: [x, half[1], z],
                    half,
                    yaw,
                }]
            } else if kind < 0.7 {
                // Table: a top on four legs.
                let (hx, hz) = (
                    uniform_f32(&mut rng, 0.3, 0.8),
                    uniform_f32(&mut rng, 0.25, 0.45),
                );
                let top = uniform_f32(&mut rng, 0.68, 0.78);
                let Some((x, z)) = place(&mut rng, size, hx.hypot(hz), false) else {
                    continue;
                };
                let (s, c) = yaw.sin_cos();
                let mut v = vec![Shape::Box {
                    centre: [x, top - 0.02, z],
                    half: [hx, 0.02, hz],
                    yaw,
                }];
                for (lx, lz) in [(-1.0f32, -1.0f32), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                    let (ax, az) = (lx * (hx - 0.05), lz * (hz - 0.05));
                    // Box frame → world: rotate by +yaw.
                    let (wx, wz) = (c * ax + s * az, -s * ax + c * az);
                    v.push(Shape::Box {
                        centre: [x + wx, (top - 0.04) / 2.0, z + wz],
                        half: [0.025, (top - 0.04) / 2.0, 0.025],
                        yaw,
                    });
                }
                v
            } else if kind < 0.92 {
                // Stool, bin, round table base.
                let radius = uniform_f32(&mut rng, 0.12, 0.45);
                let height = uniform_f32(&mut rng, 0.3, 1.1);
                let Some((x, z)) = place(&mut rng, size, radius, against_wall) else {
                    continue;
                };
                vec![Shape::Cylinder {
                    x,
                    z,
                    radius,
                    y0: 0.0,
                    y1: height,
                }]
            } else {
                // Pillar to the ceiling.
                let radius = uniform_f32(&mut rng, 0.12, 0.3);
                let Some((x, z)) = place(&mut rng, size, radius, true) else {
                    continue;
                };
                vec![Shape::Cylinder {
                    x,
                    z,
                    radius,
                    y0: 0.0,
                    y1: sy,
                }]
            };
            let clear = pieces.iter().all(|p| {
                let (c, r) = p.footprint();
                (c[0] - camera[0]).hypot(c[1] - camera[2]) > r + 0.35
            });
            if clear {
                objects.extend(pieces.into_iter().map(|shape| Object {
                    shape,
                    material: mat,
                }));
            }
        }

        let mut decals = Vec::new();
        for _ in 0..rng.inclusive(1, 4) {
            let wall = rng.inclusive(0, 3);
            let len = if wall < 2 { sz } else { sx };
            let kind = rng.uniform();
            let (w, v, material) = if kind < 0.3 {
                let m = random_material(&mut rng, &[Plain, Planks, Noise], (0.1, 0.6), (0.15, 0.6));
                (
                    uniform_f32(&mut rng, 0.8, 1.0),
                    [0.0, uniform_f32(&mut rng, 1.95, 2.15)],
                    m,
                )
            } else if kind < 0.7 {
                let m = random_material(
                    &mut rng,
                    &[Noise, Checker, Stripes, Plain],
                    (0.3, 0.9),
                    (0.1, 0.9),
                );
                let h = uniform_f32(&mut rng, 0.3, 0.9);
                let y = uniform_f32(&mut rng, 1.1, (sy - h - 0.2).max(1.2) as f64);
                (uniform_f32(&mut rng, 0.3, 1.4), [y, y + h], m)
            } else {
                let mut m = Material::plain(mix(
                    colour(&mut rng, (0.05, 0.3), (0.8, 1.0)),
                    [0.8, 0.9, 1.0],
                    0.5,
                ));
                m.pattern = Pattern::Noise;
                m.alt = [0.9, 0.95, 1.0];
                m.scale = 0.5;
                m.emit = uniform_f32(&mut rng, 0.6, 1.2);
                let y0 = uniform_f32(&mut rng, 0.8, 1.1);
                (
                    uniform_f32(&mut rng, 0.6, 1.8),
                    [y0, (y0 + uniform_f32(&mut rng, 0.9, 1.4)).min(sy - 0.2)],
                    m,
                )
            };
            if w + 0.2 >= len {
                continue;
            }
            let u0 = uniform_f32(&mut rng, 0.1, (len - w - 0.1) as f64);
            decals.push(Decal {
                wall,
                u: [u0, u0 + w],
                v,
                material,
            });
        }

        let mut lights = Vec::new();
        let n_lights = rng.inclusive(1, 3);
        for _ in 0..20 {
            if lights.len() == n_lights {
                break;
            }
            let pos = [
                uniform_f32(&mut rng, 0.4, (sx - 0.4) as f64),
                sy - 0.12,
                uniform_f32(&mut rng, 0.4, (sz - 0.4) as f64),
            ];
            let inside = objects.iter().any(|o| {
                let (c, r) = o.shape.footprint();
                (c[0] - pos[0]).hypot(c[1] - pos[2]) < r + 0.1
            });
            if inside {
                continue;
            }
            let warmth = uniform_f32(&mut rng, -0.15, 0.15);
            let power = uniform_f32(&mut rng, 2.0, 6.0) / n_lights as f32;
            lights.push(Light {
                pos,
                power: [power * (1.0 + warmth), power, power * (1.0 - warmth)],
            });
        }
        let ambient = uniform_f32(&mut rng, 0.08, 0.25);
        let mut scene = Scene {
            size,
            camera,
            surfaces,
            objects,
            decals,
            lights,
            ambient,
            exposure: 1.0,
        };
        // Random exposure: scale a coarse render's mean linear brightness to a random target, so
        // overall brightness says nothing about the room.
        let target = uniform_f32(&mut rng, EXPOSURE_TARGETS.0, EXPOSURE_TARGETS.1);
        let (lin, _) = scene.render_linear(16, 32);
        let mean = lin.data.iter().sum::<f32>() / lin.data.len() as f32;
        scene.exposure = if mean > 1e-6 { target / mean } else { 1.0 };
        scene
    }

    fn tracer(&self) -> Tracer {
        let prims: Vec<Prim> = self.objects.iter().map(|o| Prim::new(o.shape)).collect();
        let from = |o: V3| prims.iter().map(|p| p.cull_from(o)).collect::<Vec<_>>();
        Tracer {
            from_camera: from(self.camera),
            from_lights: self.lights.iter().map(|l| from(l.pos)).collect(),
            prims,
        }
    }

    /// The nearest surface along the unit direction `d` from the camera.
    fn trace(&self, tr: &Tracer, d: V3) -> Hit {
        let o = self.camera;
        // The room: exit through the nearest of the three slabs.
        let mut hit = Hit {
            t: f32::INFINITY,
            normal: [0.0; 3],
            surface: Surface::Room(0),
            uv: (0.0, 0.0),
        };
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                continue;
            }
            let (t, id, n) = if d[a] > 0.0 {
                ((self.size[a] - o[a]) / d[a], [1, 5, 3][a], -1.0)
            } else {
                (-o[a] / d[a], [0, 4, 2][a], 1.0)
            };
            if t < hit.t {
                let mut normal = [0.0; 3];
                normal[a] = n;
                let p = add_scaled(o, d, t);
                let uv = match a {
                    0 => (p[2], p[1]),
                    1 => (p[0], p[2]),
                    _ => (p[0], p[1]),
                };
                hit = Hit {
                    t,
                    normal,
                    surface: Surface::Room(id),
                    uv,
                };
            }
        }
        for (i, (prim, cull)) in tr.prims.iter().zip(&tr.from_camera).enumerate() {
            if !cull.may_hit(d, hit.t) {
                continue;
            }
            if let Some((t, normal, uv)) = prim.intersect(o, d)
                && t < hit.t
            {
                hit = Hit {
                    t,
                    normal,
                    surface: Surface::Object(i),
                    uv,
                };
            }
        }
        hit
    }

    /// The ray length in metres from the camera along direction `d` (any length, not zero).
    pub fn ray_length(&self, d: V3) -> f32 {
        let n = dot(d, d).sqrt();
        self.trace(&self.tracer(), d.map(|c| c / n)).t
    }

    /// Whether a shape blocks light `l` before it reaches distance `dist` along unit `d`
    /// (from the light towards the surface).
    fn occluded(&self, tr: &Tracer, l: usize, d: V3, dist: f32) -> bool {
        let o = self.lights[l].pos;
        tr.prims.iter().zip(&tr.from_lights[l]).any(|(prim, cull)| {
            cull.may_hit(d, dist)
                && prim
                    .intersect(o, d)
                    .is_some_and(|(t, _, _)| t < dist - 1e-3)
        })
    }

    /// Linear radiance along `d` and the ray length.
    fn shade(&self, tr: &Tracer, d: V3) -> (V3, f32) {
        let hit = self.trace(tr, d);
        let p = add_scaled(self.camera, d, hit.t);
        let (u, v) = hit.uv;
        let (material, seed) = match hit.surface {
            Surface::Room(id) => {
                let mut m = self.surfaces[id];
                if id < 4 {
                    if let Some(dc) = self.decals.iter().find(|dc| {
                        dc.wall == id
                            && (dc.u[0]..dc.u[1]).contains(&u)
                            && (dc.v[0]..dc.v[1]).contains(&v)
                    }) {
                        m = dc.material;
                    } else if v < 0.09 {
                        m = Material::plain(m.base.map(|c| c * 0.55)); // skirting board
                    }
                } else if id == 5
                    && self.lights.iter().any(|l| {
                        let (dx, dz) = (l.pos[0] - p[0], l.pos[2] - p[2]);
                        dx * dx + dz * dz < 0.15 * 0.15
                    })
                {
                    return ([3.0; 3], hit.t); // the lamp itself
                }
                (m, id as u32)
            }
            Surface::Object(i) => (self.objects[i].material, 100 + i as u32),
        };
        let albedo = material.albedo(u, v, seed);
        let mut light = [self.ambient; 3];
        let q = add_scaled(p, hit.normal, 1e-3);
        for (li, l) in self.lights.iter().enumerate() {
            let to = sub(l.pos, q);
            let dist2 = dot(to, to);
            let dist = dist2.sqrt();
            let dir = to.map(|c| c / dist);
            let cos = dot(hit.normal, dir);
            if cos <= 0.0 || self.occluded(tr, li, dir.map(|c| -c), dist) {
                continue;
            }
            let f = cos / (1.0 + dist2 / 4.0);
            for k in 0..3 {
                light[k] += l.power[k] * f;
            }
        }
        let mut c = [0.0; 3];
        for k in 0..3 {
            c[k] = albedo[k] * light[k] + material.emit * albedo[k];
        }
        (c, hit.t)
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
                    let d = [cl * so, sl, cl * co];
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
    pub fn render_rays(&self, origin: [f32; 3], dirs: &[[f32; 3]]) -> (Vec<[f32; 3]>, Vec<f32>) {
        let scene = Scene {
            camera: origin,
            ..self.clone()
        };
        let tracer = scene.tracer();
        dirs.par_iter()
            .map(|&d| {
                let n = dot(d, d).sqrt();
                let (c, t) = scene.shade(&tracer, d.map(|x| x / n));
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

fn count_pieces(objects: &[Object]) -> usize {
    // A table's top and legs count as one piece.
    objects
        .iter()
        .filter(|o| !matches!(o.shape, Shape::Box { half, .. } if half[0] < 0.03 && half[2] < 0.03))
        .count()
}

/// A random footprint centre keeping a circle of `radius` inside the room (or, if
/// `against_wall`, touching a random wall).
fn place(rng: &mut Rng, size: V3, radius: f32, against_wall: bool) -> Option<(f32, f32)> {
    let (sx, sz) = (size[0], size[2]);
    let m = radius + 0.02;
    if 2.0 * m >= sx.min(sz) {
        return None;
    }
    let mut x = uniform_f32(rng, m as f64, (sx - m) as f64);
    let mut z = uniform_f32(rng, m as f64, (sz - m) as f64);
    if against_wall {
        match rng.inclusive(0, 3) {
            0 => x = m,
            1 => x = sx - m,
            2 => z = m,
            _ => z = sz - m,
        }
    }
    Some((x, z))
}

#[cfg(test)]
mod tests {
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
        assert!((want - 4.00966).abs() < 1e-4);
        // Straight-ish down (last row) hits the floor at about the camera height.
        let down = depth.get(31, 0, 0);
        let lat = PI / 2.0 - PI / 64.0;
        assert!((down - 1.5 / lat.sin()).abs() < 1e-4, "{down}");
        // A box in front: its near face z = 3.5 is at 1.5 / cos² along the same pixel.
        let mut scene = scene;
        scene.objects.push(Object {
            shape: Shape::Box {
                centre: [1.0, 1.5, 4.0],
                half: [0.5, 0.5, 0.5],
                yaw: 0.0,
            },
            material: Material::plain([0.5; 3]),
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
                [d.x as f32, d.y as f32, d.z as f32]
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
            material: Material::plain([0.5; 3]),
        });
        assert!((scene.ray_length([0.0, 0.0, 1.0]) - 1.5).abs() < 1e-5);
        // Looking down from above onto a cap: camera at 1.5, cap at 1.0, straight down: 0.5.
        scene.camera = [1.0, 1.5, 4.0];
        scene.objects[0].shape = Shape::Cylinder {
            x: 1.0,
            z: 4.0,
            radius: 0.5,
            y0: 0.0,
            y1: 1.0,
        };
        assert!((scene.ray_length([0.0, -1.0, 0.0]) - 0.5).abs() < 1e-5);
    }

    #[test]
    fn generated_scenes_are_valid_deterministic_and_distinct() {
        let (h, w) = (32, 64);
        let mut previous: Option<Image> = None;
        for index in 0..12 {
            let scene = Scene::generate(3, index);
            assert!(dot(scene.size, scene.size).sqrt() <= MAX_ROOM_DIAGONAL);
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
                power: [4.0; 3],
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
