//! Random rooms: [`Scene::generate`], one step a function, every draw from one [`Rng`] in a
//! fixed order (so a scene is a pure function of `(seed, index)`).

use std::f32::consts::PI;

use super::texture::{colour, mix, random_material};
use super::*;

/// The room diagonal limit: no point of the room is farther than this from the camera.
pub const MAX_ROOM_DIAGONAL: f32 = 9.8;

impl Scene {
    /// The scene of `index` for `seed`: a pure function of both.
    pub fn generate(seed: u64, index: u64) -> Scene {
        let mut rng = Rng::new(&[0x5ce7e, seed, index]);
        let size = room_size(&mut rng);
        let camera = camera_position(&mut rng, size);
        let surfaces = room_surfaces(&mut rng);
        let objects = furniture(&mut rng, size, camera);
        let decals = wall_decals(&mut rng, size);
        let lights = ceiling_lights(&mut rng, size, &objects);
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
}

/// A box room whose diagonal is at most [`MAX_ROOM_DIAGONAL`].
fn room_size(rng: &mut Rng) -> V3 {
    loop {
        let s = V3::new(
            uniform_f32(rng, 2.5, 7.5),
            uniform_f32(rng, 2.4, 3.4),
            uniform_f32(rng, 2.5, 7.5),
        );
        if s.norm() <= MAX_ROOM_DIAGONAL {
            return s;
        }
    }
}

/// The camera: away from the walls, at a person's or a tripod's height.
fn camera_position(rng: &mut Rng, size: V3) -> V3 {
    V3::new(
        uniform_f32(rng, 0.6, (size.x - 0.6) as f64),
        uniform_f32(rng, 0.9, (size.y - 0.5).min(1.9) as f64),
        uniform_f32(rng, 0.6, (size.z - 0.6) as f64),
    )
}

/// Walls (one of them, sometimes, an accent wall), floor and ceiling.
fn room_surfaces(rng: &mut Rng) -> [Material; 6] {
    use Pattern::*;
    let wall = random_material(
        rng,
        &[Plain, Plain, Stripes, Noise],
        (0.05, 0.45),
        (0.45, 0.9),
    );
    let mut surfaces = [wall; 6];
    if rng.chance(0.4) {
        let accent = rng.inclusive(0, 3);
        surfaces[accent] = random_material(rng, &[Plain, Stripes, Checker], (0.2, 0.7), (0.3, 0.8));
    }
    surfaces[4] = random_material(
        rng,
        &[Planks, Planks, Tiles, Checker, Noise],
        (0.2, 0.7),
        (0.2, 0.7),
    );
    surfaces[5] = random_material(rng, &[Plain, Tiles], (0.0, 0.1), (0.75, 0.95));
    surfaces
}

/// Three to eight pieces of furniture, none too close to the camera.
fn furniture(rng: &mut Rng, size: V3, camera: V3) -> Vec<Object> {
    use Pattern::*;
    let mut objects: Vec<Object> = Vec::new();
    let patterns = &[Plain, Noise, Checker, Stripes, Planks];
    let n = rng.inclusive(3, 8);
    let mut tries = 0;
    while count_pieces(&objects) < n && tries < 60 {
        tries += 1;
        let material = random_material(rng, patterns, (0.1, 0.8), (0.15, 0.85));
        let kind = rng.uniform();
        let against_wall = rng.chance(0.5);
        let yaw = if rng.chance(0.6) {
            0.0
        } else {
            uniform_f32(rng, 0.0, PI as f64)
        };
        let Some(pieces) = piece_of_furniture(rng, kind, size, yaw, against_wall) else {
            continue;
        };
        let clear = pieces.iter().all(|p| {
            let (c, r) = p.footprint();
            (c[0] - camera.x).hypot(c[1] - camera.z) > r + 0.35
        });
        if clear {
            objects.extend(pieces.into_iter().map(|shape| Object { shape, material }));
        }
    }
    objects
}

/// The shapes of one piece of furniture of `kind` (a draw in `[0, 1)`), or `None` if it does
/// not fit the room.
fn piece_of_furniture(
    rng: &mut Rng,
    kind: f64,
    size: V3,
    yaw: f32,
    against_wall: bool,
) -> Option<Vec<Shape>> {
    let sy = size.y;
    Some(if kind < 0.45 {
        // Cabinet, bed, sofa, shelf: a box on the floor.
        let half = V3::new(
            uniform_f32(rng, 0.2, 1.0),
            uniform_f32(rng, 0.15, 0.9_f64.min((sy as f64 - 0.2) / 2.0)),
            uniform_f32(rng, 0.2, 0.6),
        );
        let (x, z) = place(rng, size, half.x.hypot(half.z), against_wall)?;
        vec![Shape::Box {
            centre: V3::new(x, half.y, z),
            half,
            yaw,
        }]
    } else if kind < 0.7 {
        table(rng, size, yaw)?
    } else if kind < 0.92 {
        // Stool, bin, round table base.
        let radius = uniform_f32(rng, 0.12, 0.45);
        let height = uniform_f32(rng, 0.3, 1.1);
        let (x, z) = place(rng, size, radius, against_wall)?;
        vec![Shape::Cylinder {
            x,
            z,
            radius,
            y0: 0.0,
            y1: height,
        }]
    } else {
        // Pillar to the ceiling.
        let radius = uniform_f32(rng, 0.12, 0.3);
        let (x, z) = place(rng, size, radius, true)?;
        vec![Shape::Cylinder {
            x,
            z,
            radius,
            y0: 0.0,
            y1: sy,
        }]
    })
}

/// A table: a top on four legs.
fn table(rng: &mut Rng, size: V3, yaw: f32) -> Option<Vec<Shape>> {
    let (hx, hz) = (uniform_f32(rng, 0.3, 0.8), uniform_f32(rng, 0.25, 0.45));
    let top = uniform_f32(rng, 0.68, 0.78);
    let (x, z) = place(rng, size, hx.hypot(hz), false)?;
    let (s, c) = yaw.sin_cos();
    let mut v = vec![Shape::Box {
        centre: V3::new(x, top - 0.02, z),
        half: V3::new(hx, 0.02, hz),
        yaw,
    }];
    for (lx, lz) in [(-1.0f32, -1.0f32), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        let (ax, az) = (lx * (hx - 0.05), lz * (hz - 0.05));
        // Box frame → world: rotate by +yaw.
        let (wx, wz) = (c * ax + s * az, -s * ax + c * az);
        v.push(Shape::Box {
            centre: V3::new(x + wx, (top - 0.04) / 2.0, z + wz),
            half: V3::new(0.025, (top - 0.04) / 2.0, 0.025),
            yaw,
        });
    }
    Some(v)
}

/// One to four doors, pictures and windows on the walls.
fn wall_decals(rng: &mut Rng, size: V3) -> Vec<Decal> {
    (0..rng.inclusive(1, 4))
        .filter_map(|_| wall_decal(rng, size))
        .collect()
}

/// A door, picture or window on a random wall, or `None` if it is wider than the wall.
fn wall_decal(rng: &mut Rng, size: V3) -> Option<Decal> {
    let (sx, sy, sz) = (size.x, size.y, size.z);
    use Pattern::*;
    let wall = rng.inclusive(0, 3);
    let len = if wall < 2 { sz } else { sx };
    let kind = rng.uniform();
    let (w, v, material) = if kind < 0.3 {
        // A door.
        let m = random_material(rng, &[Plain, Planks, Noise], (0.1, 0.6), (0.15, 0.6));
        (
            uniform_f32(rng, 0.8, 1.0),
            [0.0, uniform_f32(rng, 1.95, 2.15)],
            m,
        )
    } else if kind < 0.7 {
        // A picture.
        let m = random_material(
            rng,
            &[Noise, Checker, Stripes, Plain],
            (0.3, 0.9),
            (0.1, 0.9),
        );
        let h = uniform_f32(rng, 0.3, 0.9);
        let y = uniform_f32(rng, 1.1, (sy - h - 0.2).max(1.2) as f64);
        (uniform_f32(rng, 0.3, 1.4), [y, y + h], m)
    } else {
        // A window: bright, bluish, cloudy.
        let mut m = Material::plain(mix(
            colour(rng, (0.05, 0.3), (0.8, 1.0)),
            V3::new(0.8, 0.9, 1.0),
            0.5,
        ));
        m.pattern = Pattern::Noise;
        m.alt = V3::new(0.9, 0.95, 1.0);
        m.scale = 0.5;
        m.emit = uniform_f32(rng, 0.6, 1.2);
        let y0 = uniform_f32(rng, 0.8, 1.1);
        (
            uniform_f32(rng, 0.6, 1.8),
            [y0, (y0 + uniform_f32(rng, 0.9, 1.4)).min(sy - 0.2)],
            m,
        )
    };
    if w + 0.2 >= len {
        return None;
    }
    let u0 = uniform_f32(rng, 0.1, (len - w - 0.1) as f64);
    Some(Decal {
        wall,
        u: [u0, u0 + w],
        v,
        material,
    })
}

/// One to three ceiling lights, none inside a piece of furniture's footprint.
fn ceiling_lights(rng: &mut Rng, size: V3, objects: &[Object]) -> Vec<Light> {
    let mut lights = Vec::new();
    let n_lights = rng.inclusive(1, 3);
    for _ in 0..20 {
        if lights.len() == n_lights {
            break;
        }
        let pos = V3::new(
            uniform_f32(rng, 0.4, (size.x - 0.4) as f64),
            size.y - 0.12,
            uniform_f32(rng, 0.4, (size.z - 0.4) as f64),
        );
        let inside = objects.iter().any(|o| {
            let (c, r) = o.shape.footprint();
            (c[0] - pos.x).hypot(c[1] - pos.z) < r + 0.1
        });
        if inside {
            continue;
        }
        let warmth = uniform_f32(rng, -0.15, 0.15);
        let power = uniform_f32(rng, 2.0, 6.0) / n_lights as f32;
        lights.push(Light {
            pos,
            power: V3::new(power * (1.0 + warmth), power, power * (1.0 - warmth)),
        });
    }
    lights
}

impl Shape {
    /// The footprint's centre and the radius of a circle around it (for placement checks).
    fn footprint(&self) -> ([f32; 2], f32) {
        match *self {
            Shape::Box { centre, half, .. } => ([centre.x, centre.z], half.x.hypot(half.z)),
            Shape::Cylinder { x, z, radius, .. } => ([x, z], radius),
        }
    }
}

fn count_pieces(objects: &[Object]) -> usize {
    // A table's top and legs count as one piece.
    objects
        .iter()
        .filter(|o| !matches!(o.shape, Shape::Box { half, .. } if half.x < 0.03 && half.z < 0.03))
        .count()
}

/// A random footprint centre keeping a circle of `radius` inside the room (or, if
/// `against_wall`, touching a random wall).
fn place(rng: &mut Rng, size: V3, radius: f32, against_wall: bool) -> Option<(f32, f32)> {
    let (sx, sz) = (size.x, size.z);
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
