//! Ray casting: the nearest surface along a ray (the room's slabs, boxes turned about the
//! vertical, upright cylinders, each culled by a bounding sphere), shadows and shading.

use super::*;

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
        let tca = self.oc.dot(d);
        let r2 = self.r * self.r;
        !(self.oc2 - tca * tca > r2 || (tca < 0.0 && self.oc2 > r2) || tca - self.r > t_max)
    }
}

/// Everything a render reuses for every ray: the shapes and their culling data from the camera
/// and from each light (shadow rays are cast from the light towards the surface, so their
/// origin is fixed too).
pub(super) struct Tracer {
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
            Shape::Box { centre, half, yaw } => (yaw, centre, half.norm()),
            Shape::Cylinder {
                x,
                z,
                radius,
                y0,
                y1,
            } => {
                let hh = (y1 - y0) / 2.0;
                (
                    0.0,
                    V3::new(x, y0 + hh, z),
                    (radius * radius + hh * hh).sqrt(),
                )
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
        let oc = self.centre - o;
        Cull {
            oc,
            oc2: oc.dot(oc),
            r: self.radius,
        }
    }

    /// Nearest intersection with `t > EPS`: (t, normal, uv).
    fn intersect(&self, o: V3, d: V3) -> Option<(f32, V3, (f32, f32))> {
        match self.shape {
            Shape::Box { centre, half, .. } => self.intersect_box(centre, half, o, d),
            Shape::Cylinder {
                x,
                z,
                radius,
                y0,
                y1,
            } => intersect_cylinder([x, z], radius, [y0, y1], o, d),
        }
    }

    /// [`Prim::intersect`] of a box (its turn is `self.sin`, `self.cos`): the slab method in
    /// the box's frame.
    fn intersect_box(&self, centre: V3, half: V3, o: V3, d: V3) -> Option<(f32, V3, (f32, f32))> {
        let (s, c) = (self.sin, self.cos);
        // World → box frame: rotate by −yaw about y.
        let rel = o - centre;
        let lo = V3::new(c * rel.x - s * rel.z, rel.y, s * rel.x + c * rel.z);
        let ld = V3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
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
        let mut ln = V3::ZERO;
        ln[axis] = -ld[axis].signum();
        // Box frame → world: rotate by +yaw.
        let normal = V3::new(c * ln.x + s * ln.z, ln.y, -s * ln.x + c * ln.z);
        let p = lo + ld * tn;
        let uv = match axis {
            0 => (p.z + half.z, p.y + half.y),
            1 => (p.x + half.x, p.z + half.z),
            _ => (p.x + half.x, p.y + half.y),
        };
        Some((tn, normal, uv))
    }
}

/// [`Prim::intersect`] of an upright cylinder over `[y0, y1]` around `(x, z)`: the side (seen
/// from outside) and the cap facing the origin.
fn intersect_cylinder(
    [x, z]: [f32; 2],
    radius: f32,
    [y0, y1]: [f32; 2],
    o: V3,
    d: V3,
) -> Option<(f32, V3, (f32, f32))> {
    let (ox, oz) = (o.x - x, o.z - z);
    let mut best: Option<(f32, V3, (f32, f32))> = None;
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-12 {
        let b = ox * d.x + oz * d.z;
        let c = ox * ox + oz * oz - radius * radius;
        let disc = b * b - a * c;
        if disc >= 0.0 && c > 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let y = o.y + t * d.y;
            if t > EPS && (y0..=y1).contains(&y) {
                let (px, pz) = (ox + t * d.x, oz + t * d.z);
                let n = V3::new(px / radius, 0.0, pz / radius);
                best = Some((t, n, (pz.atan2(px) * radius, y)));
            }
        }
    }
    if d.y.abs() > 1e-12 {
        for (cap, ny) in [(y1, 1.0f32), (y0, -1.0)] {
            // Only the side facing the origin can be hit first.
            if (o.y - cap) * ny <= 0.0 {
                continue;
            }
            let t = (cap - o.y) / d.y;
            let (px, pz) = (ox + t * d.x, oz + t * d.z);
            if t > EPS && px * px + pz * pz <= radius * radius && best.is_none_or(|b| t < b.0) {
                best = Some((t, V3::new(0.0, ny, 0.0), (px, pz)));
            }
        }
    }
    best
}

impl Scene {
    pub(super) fn tracer(&self) -> Tracer {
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
            normal: V3::ZERO,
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
                let mut normal = V3::ZERO;
                normal[a] = n;
                let p = o + d * t;
                let uv = match a {
                    0 => (p.z, p.y),
                    1 => (p.x, p.z),
                    _ => (p.x, p.y),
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
        self.trace(&self.tracer(), d.normalized()).t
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
    pub(super) fn shade(&self, tr: &Tracer, d: V3) -> (V3, f32) {
        let hit = self.trace(tr, d);
        let p = self.camera + d * hit.t;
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
                        let (dx, dz) = (l.pos.x - p.x, l.pos.z - p.z);
                        dx * dx + dz * dz < 0.15 * 0.15
                    })
                {
                    return (V3::splat(3.0), hit.t); // the lamp itself
                }
                (m, id as u32)
            }
            Surface::Object(i) => (self.objects[i].material, 100 + i as u32),
        };
        let albedo = material.albedo(u, v, seed);
        let mut light = V3::splat(self.ambient);
        let q = p + hit.normal * 1e-3;
        for (li, l) in self.lights.iter().enumerate() {
            let to = l.pos - q;
            let dist2 = to.dot(to);
            let dist = dist2.sqrt();
            let dir = to / dist;
            let cos = hit.normal.dot(dir);
            if cos <= 0.0 || self.occluded(tr, li, -dir, dist) {
                continue;
            }
            light += l.power * (cos / (1.0 + dist2 / 4.0));
        }
        (albedo.mul_elem(light) + albedo * material.emit, hit.t)
    }
}
