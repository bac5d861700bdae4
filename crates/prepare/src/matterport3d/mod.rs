//! Matterport3D panoramas from the official download, as the reference's MATLAB scripts make
//! them (`UniFuse/Matterport3D/stitch.m` with its modified PanoBasic), so that the reference's
//! split lists work unchanged:
//!
//! ```text
//! <out>/<scan>/pano_skybox_color/<uuid>.jpg   the six skybox faces → ERP (bilinear, averaged
//!                                             where faces overlap), JPEG quality 75
//! <out>/<scan>/pano_depth/<uuid>.png          the 18 undistorted depth views → ERP (cropped about
//!                                             the principal point, z-depth × the reference's ray
//!                                             factor, nearest, averaged), uint16 metres × 4000
//! ```
//!
//! Per panorama: the 18 poses of the `.conf` ([`conf`]) give the panorama frame and each view's
//! direction ([`frame`]); each view is cropped and placed on the sphere, and the views are
//! combined ([`project`]). Only the skybox faces, the depth views and the `.conf` are read: the
//! colour views feed the reference's `pano_color`, which no split list names.
//!
//! Choices beyond the reference (all off by default, for parity): the exact Euclidean depth
//! conversion ([`Options::exact_depth`]), another output size, another JPEG quality.

pub mod conf;
pub mod frame;
pub mod mock;
pub mod project;
pub mod raw;

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use image::{ColorType, DynamicImage, ImageBuffer, Luma};
use rayon::prelude::*;

use self::conf::{Panorama, View};
use self::frame::{Frame, centre, rigid_error, rotation};
use self::project::{
    DepthView, ErpRays, Placement, RayFactor, Rgb8, crop, matlab_uint16, stitch_depth, stitch_rgb,
};
use self::raw::ScanFiles;
use crate::{
    Done, Job, Outcome, PrepareError, RunOptions, Summary, encode_jpeg, encode_png, run_jobs,
};
use pano_data::io::{decode_bytes, write_atomic};
use pano_data::{DataError, describe};

/// Depth units per metre in Matterport3D's PNGs (input and output).
pub const PER_METRE: f64 = 4000.0;

/// Skybox face `k` looks at PanoBasic longitude `SKYBOX_VX[k]`, latitude `SKYBOX_VY[k]`
/// (`stitch.m`): 0 up, 1 front, 2 right of 1, 3 back, 4 left, 5 down.
pub const SKYBOX_VX: [f64; 6] = [-PI / 2.0, -PI / 2.0, 0.0, PI / 2.0, PI, -PI / 2.0];
/// See [`SKYBOX_VX`].
pub const SKYBOX_VY: [f64; 6] = [PI / 2.0, 0.0, 0.0, 0.0, 0.0, -PI / 2.0];
/// The skybox faces' field of view in `stitch.m`: a little over 90°, so neighbours overlap.
pub const SKYBOX_FOV: f64 = PI / 2.0 + 0.001;
/// A pose whose rotation block is further than this from orthonormal is refused.
const ROTATION_TOLERANCE: f64 = 1e-3;

/// How to make each panorama.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Output width (height is half); the reference's is 2048.
    pub width: usize,
    /// JPEG quality of the RGB (MATLAB's `imwrite` default is 75).
    pub jpeg_quality: u8,
    /// Convert z-depth to the exact Euclidean distance (`|K⁻¹ (x, y, 1)|` with the view's own
    /// intrinsics) instead of the reference's approximation, which is up to 3.6 % short at the
    /// view edges. Off by default, for parity with the reference's data.
    pub exact_depth: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            width: 2048,
            jpeg_quality: 75,
            exact_depth: false,
        }
    }
}

/// The RGB and depth files of one panorama under `out`, as the split lists name them.
pub fn output_paths(out: &Path, scan: &str, uuid: &str) -> (PathBuf, PathBuf) {
    let dir = out.join(scan);
    (
        dir.join("pano_skybox_color").join(format!("{uuid}.jpg")),
        dir.join("pano_depth").join(format!("{uuid}.png")),
    )
}

/// One panorama to make.
pub struct PanoramaJob {
    files: std::sync::Arc<ScanFiles>,
    conf_path: PathBuf,
    panorama: Panorama,
    out: PathBuf,
    options: Options,
}

/// What a run will do: the panoramas found, and the scans or panoramas already known to be
/// bad (with `skip_bad`).
pub struct Plan {
    /// Panoramas to make, scan by scan in name order, in `.conf` order within a scan.
    pub jobs: Vec<PanoramaJob>,
    /// Scans or panoramas that cannot be made, with the reason.
    pub failed: Vec<Done>,
}

/// Find the scans under `raw` (all of them, or those named in `scans`), read their `.conf`
/// files and list their panoramas. A bad scan or panorama is an error naming it and the file,
/// or with `skip_bad` an entry of [`Plan::failed`].
pub fn plan(
    raw: &Path,
    scans: Option<&[String]>,
    out: &Path,
    options: Options,
    skip_bad: bool,
) -> Result<Plan, PrepareError> {
    if options.width < 4 || !options.width.is_multiple_of(2) {
        return Err(PrepareError::Config(format!(
            "the output width must be even and at least 4, got {}",
            options.width
        )));
    }
    let root = raw::scans_root(raw);
    let names = match scans {
        Some(list) => list.to_vec(),
        None => raw::list_scans(&root)?,
    };
    if names.is_empty() {
        return Err(PrepareError::Config(format!(
            "no Matterport3D scan under {} (expected <scan>/{}.zip or <scan>/{}/ ...)",
            root.display(),
            raw::SKYBOX,
            raw::SKYBOX
        )));
    }
    let mut plan = Plan {
        jobs: Vec::new(),
        failed: Vec::new(),
    };
    for scan in names {
        let scan_error = |e: PrepareError| PrepareError::Scan {
            scan: scan.clone(),
            source: Box::new(e),
        };
        let (files, conf) = match read_scan(&root, &scan) {
            Ok(v) => v,
            Err(e) if skip_bad => {
                plan.failed.push(Done {
                    name: scan.clone(),
                    outcome: Outcome::Failed(describe(&scan_error(e))),
                });
                continue;
            }
            Err(e) => return Err(scan_error(e)),
        };
        let files = std::sync::Arc::new(files);
        for (uuid, panorama) in conf.panoramas {
            match panorama {
                Ok(panorama) => plan.jobs.push(PanoramaJob {
                    files: files.clone(),
                    conf_path: conf.path.clone(),
                    panorama,
                    out: out.to_path_buf(),
                    options,
                }),
                Err(e) => {
                    let e = PrepareError::Panorama {
                        scan: scan.clone(),
                        panorama: uuid.clone(),
                        source: Box::new(e),
                    };
                    if !skip_bad {
                        return Err(e);
                    }
                    plan.failed.push(Done {
                        name: format!("{scan}/{uuid}"),
                        outcome: Outcome::Failed(describe(&e)),
                    });
                }
            }
        }
    }
    Ok(plan)
}

/// The files of `scan` under `root` and its `.conf`, parsed.
fn read_scan(root: &Path, scan: &str) -> Result<(ScanFiles, conf::Conf), PrepareError> {
    let files = ScanFiles::locate(root, scan)?;
    let conf_file = format!("{scan}.conf");
    let mut store = files.camera.open()?;
    let conf_path = store.name(&conf_file);
    let bytes = store.read(&conf_file)?;
    let text = String::from_utf8(bytes).map_err(|_| PrepareError::Input {
        path: conf_path.clone(),
        message: "not a text file".into(),
    })?;
    Ok((files, conf::parse(&conf_path, &text)?))
}

/// Make every panorama of `plan` on `opts.workers` threads, calling `on_done` after each.
pub fn run(
    plan: Plan,
    opts: &RunOptions,
    on_done: &(dyn Fn(&Done) + Sync),
) -> Result<Summary, PrepareError> {
    run_jobs(&plan.jobs, plan.failed, opts, on_done)
}

impl Job for PanoramaJob {
    fn name(&self) -> String {
        format!("{}/{}", self.files.scan, self.panorama.uuid)
    }

    fn run(&self, opts: &RunOptions) -> Result<Outcome, PrepareError> {
        self.make(opts).map_err(|e| PrepareError::Panorama {
            scan: self.files.scan.clone(),
            panorama: self.panorama.uuid.clone(),
            source: Box::new(e),
        })
    }
}

impl PanoramaJob {
    fn make(&self, opts: &RunOptions) -> Result<Outcome, PrepareError> {
        let (rgb_path, depth_path) = output_paths(&self.out, &self.files.scan, &self.panorama.uuid);
        if opts.skip_existing && rgb_path.is_file() && depth_path.is_file() {
            return Ok(Outcome::Skipped);
        }
        let (w, h) = (self.options.width, self.options.width / 2);
        let rays = ErpRays::new(h, w);
        let frame = self.frame()?;

        let views = &self.panorama.views;
        let mut store = self.files.depth.open()?;
        let files = views
            .iter()
            .map(|v| Ok((store.name(&v.depth_file), store.read(&v.depth_file)?)))
            .collect::<Result<Vec<_>, PrepareError>>()?;
        let depth_views = files
            .into_par_iter()
            .zip(views)
            .map(|((path, bytes), view)| self.depth_view(&path, &bytes, view, &frame))
            .collect::<Result<Vec<_>, _>>()?;
        let metres = stitch_depth(&depth_views, &rays);
        drop(depth_views);
        let raw: Vec<u16> = metres
            .iter()
            .map(|&m| matlab_uint16(m * PER_METRE))
            .collect();
        let depth = ImageBuffer::<Luma<u16>, _>::from_raw(w as u32, h as u32, raw)
            .expect("buffer length matches the panorama");
        let depth_png = encode_png(&depth_path, DynamicImage::ImageLuma16(depth))?;

        let mut store = self.files.skybox.open()?;
        let names: Vec<String> = (0..6)
            .map(|k| format!("{}_skybox{k}_sami.jpg", self.panorama.uuid))
            .collect();
        let files = names
            .iter()
            .map(|n| Ok((store.name(n), store.read(n)?)))
            .collect::<Result<Vec<_>, PrepareError>>()?;
        let faces = files
            .into_par_iter()
            .map(|(path, bytes)| {
                let img = decode_bytes(&path, &bytes)?.into_rgb8();
                if img.width() < 2 || img.height() < 2 {
                    return Err(PrepareError::Input {
                        path,
                        message: format!("a {}×{} skybox face", img.width(), img.height()),
                    });
                }
                Ok(img)
            })
            .collect::<Result<Vec<_>, PrepareError>>()?;
        let placed: Vec<(Placement, Rgb8<'_>)> = faces
            .iter()
            .enumerate()
            .map(|(k, img)| {
                let (fw, fh) = (img.width() as usize, img.height() as usize);
                let p = Placement::new(SKYBOX_VX[k], SKYBOX_VY[k], SKYBOX_FOV, fw, fh);
                let rgb = Rgb8 {
                    height: fh,
                    width: fw,
                    data: img.as_raw(),
                };
                (p, rgb)
            })
            .collect();
        let rgb = stitch_rgb(&placed, &rays);
        let rgb_jpg = encode_jpeg(&rgb_path, &rgb, h, w, self.options.jpeg_quality)?;

        write_atomic(&depth_path, &depth_png)?;
        write_atomic(&rgb_path, &rgb_jpg)?;
        Ok(Outcome::Written)
    }

    /// The panorama frame, after checking every pose is a rigid transform.
    fn frame(&self) -> Result<Frame, PrepareError> {
        for v in &self.panorama.views {
            if let Some(why) = rigid_error(&v.pose, ROTATION_TOLERANCE) {
                return Err(PrepareError::Conf {
                    path: self.conf_path.clone(),
                    line: v.line,
                    message: format!(
                        "the pose of {} is not a rigid transform: {why}",
                        v.depth_file
                    ),
                });
            }
        }
        let centres: Vec<_> = self
            .panorama
            .views
            .iter()
            .map(|v| centre(&v.pose))
            .collect();
        Frame::from_centres(&centres).ok_or_else(|| PrepareError::Conf {
            path: self.conf_path.clone(),
            line: self.panorama.views[0].line,
            message: "the 18 camera centres give no panorama frame (they coincide, or camera \
                      1_0 lies on their principal axis)"
                .into(),
        })
    }

    /// One depth view decoded, cropped and placed (`stitch.m`'s loop body).
    fn depth_view(
        &self,
        path: &Path,
        bytes: &[u8],
        view: &View,
        frame: &Frame,
    ) -> Result<DepthView, PrepareError> {
        let img = decode_bytes(path, bytes)?;
        if img.color() != ColorType::L16 {
            return Err(DataError::Format {
                path: path.to_path_buf(),
                expected: "a 16-bit single-channel PNG".into(),
                found: format!("{:?}", img.color()),
            }
            .into());
        }
        let img = img.into_luma16();
        let (vw, vh) = (img.width() as usize, img.height() as usize);
        let k = view.intrinsics;
        let (Some((x0, cw)), Some((y0, ch))) = (crop(vw, k.cx), crop(vh, k.cy)) else {
            return Err(PrepareError::Input {
                path: path.to_path_buf(),
                message: format!(
                    "the principal point ({}, {}) leaves no crop of the {vw}×{vh} view",
                    k.cx, k.cy
                ),
            });
        };
        let all = img.as_raw();
        let mut values = Vec::with_capacity(cw * ch);
        for row in y0..y0 + ch {
            values.extend_from_slice(&all[row * vw + x0..row * vw + x0 + cw]);
        }
        let fov = 2.0 * (cw as f64 / k.fx / 2.0).atan();
        let (vx, vy) = frame.view_angles(&rotation(&view.pose));
        let factor = if self.options.exact_depth {
            RayFactor::Exact {
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
            }
        } else {
            RayFactor::Reference
        };
        Ok(DepthView {
            placement: Placement::new(vx, vy, fov, cw, ch),
            values,
            origin: (x0, y0),
            per_metre: PER_METRE,
            factor,
        })
    }
}

#[cfg(test)]
mod tests;
