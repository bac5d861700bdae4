//! A synthetic Matterport3D scan in the official raw layout, ray-cast from a [`Scene`]: per
//! tripod spot 18 perspective views (colour JPEG, z-depth × 4000 PNG) of a three-camera rig
//! (cameras tilted up, level and down, stacked a few centimetres apart, each a little off the
//! rotation axis along its view direction) turning in six 60° steps, the six skybox faces, and
//! the scan's `.conf`. No real Matterport3D data can be committed or redistributed; this
//! stands in for it in tests and benchmarks of `pano data prepare matterport3d`.
//!
//! Conventions as in the real data (niessner/Matterport `data_organization.md`): world z up,
//! metres; poses camera-to-world, camera x right, y up, looking along −z; yaw index `j` turns
//! clockwise seen from above (as in the real excerpt of niessner/Matterport issue #66); skybox
//! face 1 has the orientation of camera `_1_5` (Matterport3D Simulator
//! `scripts/depth_to_skybox.py`), 2 is right of it, 3 behind, 4 left, 0 up, 5 down.
//! The scene's frame is y up: world `(x, y, z)` is scene `(x, z, y)`.

use std::fmt::Write as _;
use std::path::Path;

use image::{ImageBuffer, Luma};
use pano_geometry::{Erp, Image, Vec3};

use super::project::panobasic;
use pano_data::DataError;
use pano_data::io::write_rgb;
use pano_data::synthetic::Scene;

type V3 = Vec3<f64>;

/// Image sizes and intrinsics of the synthetic views.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sizes {
    /// View width (Matterport: 1280).
    pub view_width: usize,
    /// View height (1024).
    pub view_height: usize,
    /// Focal lengths and principal point (pixels, 0-based).
    pub fx: f64,
    /// See `fx`.
    pub fy: f64,
    /// See `fx`.
    pub cx: f64,
    /// See `fx`.
    pub cy: f64,
    /// Skybox face size (1024).
    pub skybox: usize,
}

impl Sizes {
    /// Matterport's: 1280 × 1024 views with the intrinsics of the real excerpt in
    /// niessner/Matterport issue #66, 1024² skybox faces.
    pub const REAL: Sizes = Sizes {
        view_width: 1280,
        view_height: 1024,
        fx: 1076.45,
        fy: 1077.19,
        cx: 631.116,
        cy: 509.202,
        skybox: 1024,
    };

    /// Every size divided by `k` (pixel centres kept in place), for fast tests.
    pub fn reduced(k: usize) -> Sizes {
        let r = Sizes::REAL;
        let s = k as f64;
        Sizes {
            view_width: r.view_width / k,
            view_height: r.view_height / k,
            fx: r.fx / s,
            fy: r.fy / s,
            cx: (r.cx + 0.5) / s - 0.5,
            cy: (r.cy + 0.5) / s - 0.5,
            skybox: r.skybox / k,
        }
    }
}

/// One tripod spot: where the rig stands and how it is turned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rig {
    /// Centre of the 18 camera centres (world, metres).
    pub centre: V3,
    /// Turn about the world vertical (radians).
    pub yaw: f64,
    /// Lean of the rig's axis from the vertical (radians, about the rig's x axis).
    pub lean: f64,
    /// Camera centres' distance from the rig's axis, along each view direction (metres).
    pub radius: f64,
    /// Heights of cameras 0 and 2 above and below camera 1 (metres).
    pub spacing: f64,
    /// Tilt of cameras 0 (up) and 2 (down) (radians).
    pub tilt: f64,
}

impl Rig {
    /// A rig at `centre` with Matterport-like geometry: 42° camera tilt, 1.5 cm radius, 2 cm
    /// spacing, the given turn and lean.
    pub fn at(centre: V3, yaw: f64, lean: f64) -> Rig {
        Rig {
            centre,
            yaw,
            lean,
            radius: 0.015,
            spacing: 0.02,
            tilt: 42f64.to_radians(),
        }
    }

    /// The rig's axes in world coordinates: x (towards camera `_1_0`), y, z (up the axis).
    pub fn axes(&self) -> [V3; 3] {
        let (sy, cy) = self.yaw.sin_cos();
        let (sl, cl) = self.lean.sin_cos();
        // Rotate about world z by yaw, then about the rig's own x by lean.
        let x = V3::new(cy, sy, 0.0);
        let y = V3::new(-sy * cl, cy * cl, sl);
        let z = x.cross(y);
        [x, y, z]
    }

    /// Camera-to-world rotation (columns: right, up, back) and centre of view `cam`_`yaw`.
    pub fn view(&self, cam: usize, yaw: usize) -> ([V3; 3], V3) {
        let beta = -(yaw as f64) * std::f64::consts::PI / 3.0;
        let tilt = [self.tilt, 0.0, -self.tilt][cam];
        let height = [self.spacing, 0.0, -self.spacing][cam];
        let (sb, cb) = beta.sin_cos();
        let (st, ct) = tilt.sin_cos();
        let axes = self.axes();
        let look = V3::new(ct * cb, ct * sb, st).in_basis(&axes);
        let right = V3::new(sb, -cb, 0.0).in_basis(&axes);
        let up = right.cross(look);
        let offset = V3::new(self.radius * cb, self.radius * sb, height).in_basis(&axes);
        ([right, up, -look], self.centre + offset)
    }

    /// Camera-to-world rotation (columns) of skybox face `k`.
    pub fn skybox_face(&self, k: usize) -> [V3; 3] {
        let ([x, y, z], _) = self.view(1, 5);
        match k {
            0 => [x, z, -y],
            1 => [x, y, z],
            2 => [z, y, -x],
            3 => [-x, y, -z],
            4 => [-z, y, x],
            5 => [x, -z, y],
            _ => panic!("skybox faces are 0..5, got {k}"),
        }
    }

    /// The world direction of a panorama ray given in PanoBasic's frame (x right, y front,
    /// z up): the panorama frame of the reference's `parse_para_file.m` is the rig's, and
    /// PanoBasic's is it turned by +120° about the axis (derived from `stitch.m`'s
    /// `vx = 5π/6 + atan2(−v_y, v_x)`).
    pub fn panobasic_to_world(&self, r: V3) -> V3 {
        let (s, c) = (-120f64).to_radians().sin_cos();
        V3::new(c * r.x - s * r.y, s * r.x + c * r.y, r.z).in_basis(&self.axes())
    }
}

fn to_scene(v: V3) -> Vec3<f32> {
    Vec3::new(v.x as f32, v.z as f32, v.y as f32)
}

/// Pixel rays of a pinhole camera with rotation `rot` (columns right, up, back), in scene
/// coordinates, and each ray's length per unit of z-depth.
fn pinhole_rays(
    rot: &[V3; 3],
    w: usize,
    h: usize,
    (fx, fy, cx, cy): (f64, f64, f64, f64),
) -> (Vec<Vec3<f32>>, Vec<f64>) {
    let mut dirs = Vec::with_capacity(w * h);
    let mut per_z = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let cam = V3::new((x as f64 - cx) / fx, -(y as f64 - cy) / fy, -1.0);
            dirs.push(to_scene(cam.in_basis(rot)));
            per_z.push((cam.x * cam.x + cam.y * cam.y + 1.0).sqrt());
        }
    }
    (dirs, per_z)
}

fn rgb_image(h: usize, w: usize, rgb: Vec<Vec3<f32>>) -> Image {
    Image::new(
        h,
        w,
        3,
        rgb.into_iter().flat_map(<[f32; 3]>::from).collect(),
    )
}

fn create_dir(dir: &Path) -> Result<(), DataError> {
    std::fs::create_dir_all(dir).map_err(|cause| DataError::Io {
        path: dir.to_path_buf(),
        cause,
    })
}

/// Write scan `scan` under `root` (`root/<scan>/<folder>/...`, the unpacked layout) with one
/// panorama per `(uuid, rig)`, rendered from `scene` at `sizes`.
pub fn write_scan(
    root: &Path,
    scan: &str,
    scene: &Scene,
    panoramas: &[(String, Rig)],
    sizes: Sizes,
) -> Result<(), DataError> {
    let base = root.join(scan);
    let folder = |name: &str| base.join(name);
    for f in [
        "undistorted_depth_images",
        "undistorted_color_images",
        "matterport_skybox_images",
        "undistorted_camera_parameters",
    ] {
        create_dir(&folder(f))?;
    }
    let Sizes {
        view_width: w,
        view_height: h,
        fx,
        fy,
        cx,
        cy,
        skybox: n,
    } = sizes;
    let mut conf = format!(
        "dataset matterport\nn_images {}\ndepth_directory undistorted_depth_images\n\
         color_directory undistorted_color_images\n\n",
        18 * panoramas.len()
    );
    for (uuid, rig) in panoramas {
        for cam in 0..3 {
            writeln!(conf, "intrinsics_matrix {fx} 0 {cx}  0 {fy} {cy}  0 0 1").expect("string");
            for yaw in 0..6 {
                let (rot, centre) = rig.view(cam, yaw);
                let (dirs, per_z) = pinhole_rays(&rot, w, h, (fx, fy, cx, cy));
                let (rgb, t) = scene.render_rays(to_scene(centre), &dirs);
                let depth: Vec<u16> = t
                    .iter()
                    .zip(&per_z)
                    .map(|(&t, &k)| (t as f64 / k * 4000.0).round().clamp(0.0, 65535.0) as u16)
                    .collect();
                let depth_file = format!("{uuid}_d{cam}_{yaw}.png");
                let color_file = format!("{uuid}_i{cam}_{yaw}.jpg");
                let path = folder("undistorted_depth_images").join(&depth_file);
                ImageBuffer::<Luma<u16>, _>::from_raw(w as u32, h as u32, depth)
                    .expect("buffer length matches the view")
                    .save(&path)
                    .map_err(|cause| DataError::Encode { path, cause })?;
                let path = folder("undistorted_color_images").join(&color_file);
                write_rgb(&path, &rgb_image(h, w, rgb))?;
                let m = |r: usize, c: usize| if c < 3 { rot[c][r] } else { centre[r] };
                write!(conf, "scan {depth_file} {color_file}").expect("string");
                for r in 0..3 {
                    for c in 0..4 {
                        write!(conf, " {:.6}", m(r, c)).expect("string");
                    }
                }
                writeln!(conf, " 0 0 0 1").expect("string");
            }
            conf.push('\n');
        }
        let c = (n as f64 - 1.0) / 2.0;
        let f = n as f64 / 2.0;
        for k in 0..6 {
            let (dirs, _) = pinhole_rays(&rig.skybox_face(k), n, n, (f, f, c, c));
            let (rgb, _) = scene.render_rays(to_scene(rig.centre), &dirs);
            let path =
                folder("matterport_skybox_images").join(format!("{uuid}_skybox{k}_sami.jpg"));
            write_rgb(&path, &rgb_image(n, n, rgb))?;
        }
    }
    let path = folder("undistorted_camera_parameters").join(format!("{scan}.conf"));
    std::fs::write(&path, conf).map_err(|cause| DataError::Io { path, cause })
}

/// The `height × 2·height` ERP panorama the scene shows from the rig's centre in the
/// reference's panorama frame: RGB, and the ray length in metres (the ground truth that
/// stitching the scan's views should reproduce).
pub fn render_panorama(scene: &Scene, rig: &Rig, height: usize) -> (Image, Image) {
    let erp = Erp::new(height, 2 * height);
    let dirs: Vec<Vec3<f32>> = (0..height * 2 * height)
        .map(|k| {
            let d = erp.pixel_centre(k / erp.width, k % erp.width).dir();
            to_scene(rig.panobasic_to_world(panobasic(d)))
        })
        .collect();
    let (rgb, t) = scene.render_rays(to_scene(rig.centre), &dirs);
    (
        rgb_image(height, 2 * height, rgb),
        Image::new(height, 2 * height, 1, t),
    )
}
