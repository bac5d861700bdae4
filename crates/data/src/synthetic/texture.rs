//! Procedural textures: value noise and the patterns of [`Material`], and random materials.

use super::*;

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

pub(super) fn mix(a: V3, b: V3, t: f32) -> V3 {
    a + (b - a) * t
}

impl Material {
    /// Albedo at surface coordinates `(u, v)` in metres.
    pub(super) fn albedo(&self, u: f32, v: f32, seed: u32) -> V3 {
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
pub(super) fn colour(rng: &mut Rng, sat: (f64, f64), val: (f64, f64)) -> V3 {
    let h = rng.uniform() as f32;
    let s = rng.range(sat.0, sat.1) as f32;
    let v = rng.range(val.0, val.1) as f32;
    let k = |n: f32| {
        let k = (n + h * 6.0) % 6.0;
        v - v * s * k.min(4.0 - k).clamp(0.0, 1.0)
    };
    V3::new(k(5.0), k(3.0), k(1.0))
}

/// A random material of one of `patterns`, its colours' saturation and value in `sat`, `val`.
pub(super) fn random_material(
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
