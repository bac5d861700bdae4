//! `pano render`: a picture of a PLY point cloud (ours, or any with float x y z and uchar
//! colours) seen from outside, so a cloud can be checked without a 3-D viewer.
//!
//! A pinhole camera orbits the cloud's centre (the median of each axis) at `--yaw` degrees about
//! the vertical and `--pitch` degrees above the horizon, far enough to see the room (the 98th
//! percentile of the points' distance from the centre fits the narrower field of view).
//! Each point is a square splat of `--point-size` pixels with a depth buffer: the nearest wins;
//! by default the side grows as the cloud thins (`auto_point_size`), so a 64×128 prediction's
//! 8 192 points close up into surfaces as a 512×1024 one's half million do at one pixel.
//!
//! A panorama's cloud is seen from its camera at the origin, so from outside the near walls and
//! the ceiling would hide the room. The points are culled like back faces: with the surface at
//! a point facing the origin (its normal along the ray), a point is drawn only where the viewer
//! is on the origin's side, `p · (eye − p) < 0`; this cuts the room open like a dollhouse.
//! `--all-points` turns it off (for clouds not seen from the origin).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use pano_data::io::write_rgb;
use pano_data::ply::{PointCloud, read_ply};
use pano_geometry::{Image, Vec3};

use crate::output::create_parent;

/// Arguments of `pano render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The point cloud (binary little-endian PLY).
    input: PathBuf,
    /// The picture to write (PNG; its folder is created if missing).
    output: PathBuf,
    /// Picture width in pixels.
    #[arg(long, default_value_t = 960, value_parser = parse_pixels)]
    width: usize,
    /// Picture height in pixels.
    #[arg(long, default_value_t = 540, value_parser = parse_pixels)]
    height: usize,
    /// Camera azimuth about the vertical, degrees (0: behind the cloud's front, +Z, looking
    /// forward along it).
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true, value_parser = parse_yaw)]
    yaw: f64,
    /// Camera elevation above the horizon, degrees, in (−90, 90).
    #[arg(long, default_value_t = 35.0, allow_negative_numbers = true, value_parser = parse_pitch)]
    pitch: f64,
    /// Vertical field of view, degrees, in (0, 180).
    #[arg(long, default_value_t = 50.0, value_parser = parse_fov)]
    fov: f64,
    /// Draw every point (no culling of surfaces that face away from the viewer).
    #[arg(long)]
    all_points: bool,
    /// Side of each point's square, pixels [default: from the picture's pixels per point,
    /// 1 to 12].
    #[arg(long, value_parser = parse_point_size)]
    point_size: Option<usize>,
}

/// The point side used without `--point-size`: about the side of the picture's share of pixels
/// per point, `√(width · height / points)`, from 1 to 12 pixels.
pub fn auto_point_size(width: usize, height: usize, points: usize) -> usize {
    let share = (width * height) as f64 / points.max(1) as f64;
    (share.sqrt().round() as usize).clamp(1, 12)
}

/// The largest point square: each point costs its square's pixels.
const MAX_POINT_SIZE: usize = 64;

fn parse_point_size(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(v) if (1..=MAX_POINT_SIZE).contains(&v) => Ok(v),
        _ => Err(format!(
            "`{s}` is not a whole number of pixels from 1 to {MAX_POINT_SIZE}"
        )),
    }
}

fn parse_pixels(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(v) if (1..=8192).contains(&v) => Ok(v),
        _ => Err(format!(
            "`{s}` is not a whole number of pixels from 1 to 8192"
        )),
    }
}

fn parse_angle(s: &str, lo: f64, hi: f64) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > lo && v < hi => Ok(v),
        _ => Err(format!(
            "`{s}` is not an angle in degrees strictly between {lo} and {hi}"
        )),
    }
}

fn parse_yaw(s: &str) -> std::result::Result<f64, String> {
    parse_angle(s, -360.0, 360.0)
}

fn parse_pitch(s: &str) -> std::result::Result<f64, String> {
    parse_angle(s, -90.0, 90.0)
}

fn parse_fov(s: &str) -> std::result::Result<f64, String> {
    parse_angle(s, 0.0, 180.0)
}

/// Where the camera is and what it sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Picture size.
    pub width: usize,
    /// Picture size.
    pub height: usize,
    /// Azimuth, degrees.
    pub yaw: f64,
    /// Elevation, degrees.
    pub pitch: f64,
    /// Vertical field of view, degrees.
    pub fov: f64,
    /// Splat side, pixels.
    pub point_size: usize,
    /// Leave out the points whose surface faces away from the viewer (see the module docs).
    pub cull: bool,
}

/// Background grey of the picture.
const BACKGROUND: f32 = 0.12;

type V3 = Vec3<f64>;

/// The `q`-quantile of `values` (sorted in place; `values` is not empty).
fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

/// The picture of `cloud` from `view` (RGB in `[0, 1]`; an empty cloud gives the background).
pub fn render(cloud: &PointCloud, view: &View) -> Image {
    let (w, h) = (view.width, view.height);
    let mut img = Image::new(h, w, 3, vec![BACKGROUND; w * h * 3]);
    // A NaN or infinite point (a file of another program) has no place in the picture.
    let (points, colours): (Vec<V3>, Vec<[u8; 3]>) = cloud
        .points
        .iter()
        .zip(&cloud.colours)
        .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
        .map(|(p, c)| (V3::from(p.map(f64::from)), *c))
        .unzip();
    if points.is_empty() {
        return img;
    }
    let centre = V3::from(std::array::from_fn(|k| {
        quantile(&mut points.iter().map(|p| p[k]).collect::<Vec<_>>(), 0.5)
    }));
    let radius = quantile(
        &mut points
            .iter()
            .map(|p| (*p - centre).norm())
            .collect::<Vec<_>>(),
        0.98,
    )
    .max(1e-3);
    let half_fov = (view.fov / 2.0).to_radians();
    let half_hfov = (half_fov.tan() * w as f64 / h as f64).atan();
    let distance = radius / half_fov.min(half_hfov).sin();
    let (yaw, pitch) = (view.yaw.to_radians(), view.pitch.to_radians());
    // Yaw 0, pitch 0: the camera on the −Z side of the centre, looking along +Z.
    let back = V3::new(
        -pitch.cos() * yaw.sin(),
        pitch.sin(),
        -pitch.cos() * yaw.cos(),
    );
    let eye = centre + back * distance;
    let forward = (centre - eye).normalized();
    // The file frame is right-handed (X left, Y up, Z front): right = forward × up.
    let right = forward.cross(V3::new(0.0, 1.0, 0.0)).normalized();
    let up = right.cross(forward);
    let focal = (h as f64 / 2.0) / half_fov.tan();
    let mut zbuf = vec![f64::INFINITY; w * h];
    let s = view.point_size as i64;
    for (p, c) in points.iter().zip(&colours) {
        let d = *p - eye;
        let z = d.dot(forward);
        // p · (eye − p) = −p · d.
        if z <= 1e-6 || (view.cull && p.dot(d) < 0.0) {
            continue;
        }
        let u = w as f64 / 2.0 + focal * d.dot(right) / z;
        let v = h as f64 / 2.0 - focal * d.dot(up) / z;
        let (u0, v0) = (
            (u - s as f64 / 2.0).round() as i64,
            (v - s as f64 / 2.0).round() as i64,
        );
        for y in v0.max(0)..(v0 + s).min(h as i64) {
            for x in u0.max(0)..(u0 + s).min(w as i64) {
                let k = y as usize * w + x as usize;
                if z < zbuf[k] {
                    zbuf[k] = z;
                    for ch in 0..3 {
                        img.data[3 * k + ch] = c[ch] as f32 / 255.0;
                    }
                }
            }
        }
    }
    img
}

pub fn run(args: RenderArgs) -> Result<()> {
    let cloud = read_ply(&args.input)?;
    let view = View {
        width: args.width,
        height: args.height,
        yaw: args.yaw,
        pitch: args.pitch,
        fov: args.fov,
        point_size: args
            .point_size
            .unwrap_or_else(|| auto_point_size(args.width, args.height, cloud.len())),
        cull: !args.all_points,
    };
    let picture = render(&cloud, &view);
    create_parent(&args.output)?;
    write_rgb(&args.output, &picture)?;
    eprintln!(
        "{}: {} points seen from yaw {}°, pitch {}° → {}",
        args.input.display(),
        cloud.len(),
        args.yaw,
        args.pitch,
        args.output.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const VIEW: View = View {
        width: 64,
        height: 48,
        yaw: 0.0,
        pitch: 0.0,
        fov: 60.0,
        point_size: 1,
        cull: false,
    };

    fn colour_at(img: &Image, x: usize, y: usize) -> [f32; 3] {
        std::array::from_fn(|c| img.get(y, x, c))
    }

    #[test]
    fn nearer_points_hide_farther_ones_and_left_is_left() {
        // Three points on the Z axis around the centre 0 and one to the left (+X).
        let cloud = PointCloud {
            points: vec![
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -1.0],
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
            ],
            colours: vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]],
        };
        let img = render(&cloud, &VIEW);
        // Yaw 0, pitch 0: the camera is on the −Z side looking along +Z, so the green point
        // (Z = −1) is nearest and covers the centre pixel.
        assert_eq!(colour_at(&img, 32, 24), [0.0, 1.0, 0.0]);
        // +X is left in the file frame, so the white point is left of the centre, on its row.
        let white: Vec<usize> = (0..64)
            .filter(|&x| colour_at(&img, x, 24) == [1.0; 3])
            .collect();
        assert_eq!(white.len(), 1);
        assert!(white[0] < 32, "{white:?}");
        // From the other side (yaw 180) the red point is in front, and the white one is right.
        let img = render(&cloud, &View { yaw: 180.0, ..VIEW });
        assert_eq!(colour_at(&img, 32, 24), [1.0, 0.0, 0.0]);
        assert!((33..64).any(|x| colour_at(&img, x, 24) == [1.0; 3]));
    }

    #[test]
    fn looking_down_puts_the_front_at_the_top() {
        // Pitch 80°: from above and slightly behind; the point at +Z (front) is seen higher
        // in the picture than the one at −Z.
        let cloud = PointCloud {
            points: vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]],
            colours: vec![[255, 0, 0], [0, 255, 0]],
        };
        let img = render(
            &cloud,
            &View {
                pitch: 80.0,
                ..VIEW
            },
        );
        let row = |rgb: [f32; 3]| {
            (0..48)
                .find(|&y| (0..64).any(|x| colour_at(&img, x, y) == rgb))
                .unwrap()
        };
        assert!(row([1.0, 0.0, 0.0]) < row([0.0, 1.0, 0.0]));
    }

    #[test]
    fn culling_opens_the_near_wall_and_keeps_the_far_one() {
        // Two walls of a room around the origin: Z = −1 (near the viewer at −Z) and Z = +1.
        let cloud = PointCloud {
            points: vec![[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]],
            colours: vec![[0, 255, 0], [255, 0, 0]],
        };
        let open = render(&cloud, &View { cull: true, ..VIEW });
        assert_eq!(colour_at(&open, 32, 24), [1.0, 0.0, 0.0]);
        let closed = render(&cloud, &VIEW);
        assert_eq!(colour_at(&closed, 32, 24), [0.0, 1.0, 0.0]);
    }

    #[test]
    fn the_default_point_side_fills_the_picture_s_share_per_point() {
        // 960 × 540 = 518 400 pixels: 8 192 points get √63.3 ≈ 8, half a million get 1, a
        // handful the cap of 12.
        assert_eq!(auto_point_size(960, 540, 8192), 8);
        assert_eq!(auto_point_size(960, 540, 524_288), 1);
        assert_eq!(auto_point_size(960, 540, 10), 12);
        assert_eq!(auto_point_size(960, 540, 0), 12);
    }

    #[test]
    fn a_room_wider_than_tall_stays_in_a_narrow_picture() {
        // 100 points on a unit circle in the horizontal plane, seen from the side in a picture
        // four times taller than wide: the vertical field of view alone would put the circle's
        // left and right ends outside; fitted to the horizontal one, every point is drawn.
        let points: Vec<[f32; 3]> = (0..100)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / 100.0;
                [a.cos(), 0.0, a.sin()]
            })
            .collect();
        let cloud = PointCloud {
            colours: vec![[255, 255, 255]; points.len()],
            points,
        };
        let narrow = View {
            width: 24,
            height: 96,
            ..VIEW
        };
        let img = render(&cloud, &narrow);
        let lit = |x: usize| (0..96).any(|y| colour_at(&img, x, y) == [1.0; 3]);
        assert!(lit(0) || lit(1), "the left end is cut off");
        assert!(lit(22) || lit(23), "the right end is cut off");
    }

    #[test]
    fn an_empty_cloud_is_the_background() {
        let img = render(&PointCloud::default(), &VIEW);
        assert!(img.data.iter().all(|&v| v == BACKGROUND));
        // Non-finite points are not drawn, and do not move the view.
        let odd = PointCloud {
            points: vec![[f32::NAN, 0.0, 0.0], [0.0, f32::INFINITY, 0.0]],
            colours: vec![[255, 0, 0], [0, 255, 0]],
        };
        let img = render(&odd, &VIEW);
        assert!(img.data.iter().all(|&v| v == BACKGROUND));
        let one = PointCloud {
            points: vec![[0.0, 0.0, -1.0]],
            colours: vec![[0, 255, 0]],
        };
        let mut with_nan = one.clone();
        with_nan.points.push([f32::NAN; 3]);
        with_nan.colours.push([255, 0, 0]);
        assert_eq!(render(&with_nan, &VIEW).data, render(&one, &VIEW).data);
    }
}
