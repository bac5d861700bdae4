//! Stanford2D3D RGB with its black poles filled, as the UniFuse authors made it for training
//! (`UniFuse/preprocess_s2d3d.py` in HalleyJiang/UniFuse-Unidirectional-Fusion): the reference's
//! numbers are reached with this `rgb_` folder, not with the raw RGB. Depth is not changed.
//!
//! Per 2048 × 1024 panorama:
//! 1. project the north and south pole regions to 768 × 768 pinhole views with a 90° field of
//!    view looking straight up and down (`grid_sample`: bilinear, zero padding,
//!    `align_corners = False`);
//! 2. mask the view pixels whose three channels sum to 0 (the north view after truncation to
//!    `uint8`, the south view before it, as the script does), dilate the mask once with a
//!    15 × 15 square;
//! 3. inpaint the masked pixels with Telea's method, radius 11 ([`super::telea`]);
//! 4. project both views back onto the panorama where the view's axis component of the
//!    pixel's ray is at least 0.2, and add them (`p`);
//! 5. blend per channel: `w = 1/(1 + exp(−(I − p))/10)` (the exp divided by 10, as written),
//!    `out = w·I + (1 − w)·p`, clamped to `[0, 255]` and rounded.
//!
//! The script's grids map a pixel centre `u` to `2u/size − 1`, which `grid_sample` with
//! `align_corners = False` reads at `u − 0.5`: every sample lands half a pixel up and left of
//! where the geometry puts it. Kept for parity. Away from the poles `p = 0` and the blend
//! returns `I` to within its rounding (`w·I` with `w ≥ 1/1.1`, exact for `I = 0` and within 0.04
//! of `I` otherwise).
//!
//! Inputs of another size than 2048 × 1024 (the official release is 4096 × 2048) are first
//! resized to it (bilinear, which for exactly half the size is the 2 × 2 mean), and their depth
//! with OpenCV's nearest rule, so that `rgb_` and `depth` agree in size as the loader requires.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::{DynamicImage, ImageBuffer, Luma, RgbImage};
use pano_geometry::{Dir, Erp, Image};
use rayon::prelude::*;

use crate::{Done, Job, Outcome, PrepareError, RunOptions, Summary, encode_png, run_jobs, telea};
use pano_data::DataError;
use pano_data::io::{DepthFormat, decode_bytes, read_depth, write_atomic};
use pano_data::resize::{Filter, resize};

/// The panorama size the authors' script works at.
pub const WIDTH: usize = 2048;
/// See [`WIDTH`].
pub const HEIGHT: usize = 1024;
/// Side of the pole views.
pub const VIEW: usize = 768;
/// Side of the square that dilates the mask.
pub const DILATE: usize = 15;
/// Telea's neighbourhood radius.
pub const RADIUS: usize = 11;
/// Back-projection only where the ray's component along the view axis is at least this.
pub const MIN_AXIS: f64 = 0.2;

/// A bilinear gather with zero padding: per destination pixel, the continuous source position
/// (pixel centres at integers), or `None` for "0".
struct Gather {
    src_h: usize,
    src_w: usize,
    at: Vec<Option<(f64, f64)>>,
}

impl Gather {
    /// `grid_sample(bilinear, zeros)` of `src` (`src_h × src_w × 3` values).
    fn apply(&self, src: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0f32; self.at.len() * 3];
        out.par_chunks_mut(3).zip(&self.at).for_each(|(px, at)| {
            let Some((x, y)) = *at else { return };
            let (x0, y0) = (x.floor(), y.floor());
            let (tx, ty) = ((x - x0) as f32, (y - y0) as f32);
            for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
                for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                    let (r, c) = (y0 as i64 + dy, x0 as i64 + dx);
                    if r < 0 || c < 0 || r >= self.src_h as i64 || c >= self.src_w as i64 {
                        continue;
                    }
                    let k = (r as usize * self.src_w + c as usize) * 3;
                    for ch in 0..3 {
                        px[ch] += wy * wx * src[k + ch];
                    }
                }
            }
        });
        out
    }
}

/// The four sample maps of the script, built once: panorama → north and south views, and back.
pub struct PoleMaps {
    to_view: [Gather; 2],
    from_view: [Gather; 2],
}

/// The unit ray of pixel (`u`, `v`) of the north (`up`) or south view: `x` = column, `y` = row
/// offsets from the centre in half-sizes, ray `(x, 1, y)` (north) or `(x, −1, −y)` (south) in
/// `pano-geometry`'s frame (x right, y up, z front).
fn view_ray(u: usize, v: usize, up: bool) -> Dir {
    let half = VIEW as f64 / 2.0;
    let x = (u as f64 - half + 0.5) / half;
    let y = (v as f64 - half + 0.5) / half;
    let d = if up {
        Dir { x, y: 1.0, z: y }
    } else {
        Dir { x, y: -1.0, z: -y }
    };
    d.normalized()
}

impl Default for PoleMaps {
    fn default() -> Self {
        let erp = Erp::new(HEIGHT, WIDTH);
        let to_view = [true, false].map(|up| Gather {
            src_h: HEIGHT,
            src_w: WIDTH,
            at: (0..VIEW * VIEW)
                .map(|k| {
                    let (x, y) = erp.to_pixel(view_ray(k % VIEW, k / VIEW, up).lonlat());
                    Some((x - 0.5, y - 0.5))
                })
                .collect(),
        });
        let from_view = [true, false].map(|up| Gather {
            src_h: VIEW,
            src_w: VIEW,
            at: (0..HEIGHT * WIDTH)
                .map(|k| {
                    let d: Dir = erp.pixel_centre(k / WIDTH, k % WIDTH).dir();
                    // Axis component, and the ray's (x, y) on the view's image plane.
                    let (axis, x, y) = if up {
                        (d.y, d.x / d.y, d.z / d.y)
                    } else {
                        (-d.y, d.x / -d.y, d.z / d.y)
                    };
                    let half = VIEW as f64 / 2.0;
                    (axis >= MIN_AXIS).then_some((x * half + half - 1.0, y * half + half - 1.0))
                })
                .collect(),
        });
        Self { to_view, from_view }
    }
}

/// The mask dilated once by a `DILATE × DILATE` square (`cv2.dilate`: the image border adds
/// nothing).
fn dilate(mask: &[bool], h: usize, w: usize) -> Vec<bool> {
    let r = (DILATE / 2) as isize;
    // Separable: rows, then columns.
    let mut rows = vec![false; h * w];
    for y in 0..h {
        for x in 0..w {
            let lo = (x as isize - r).max(0) as usize;
            let hi = (x as isize + r).min(w as isize - 1) as usize;
            rows[y * w + x] = mask[y * w + lo..=y * w + hi].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; h * w];
    for y in 0..h {
        let lo = (y as isize - r).max(0) as usize;
        let hi = (y as isize + r).min(h as isize - 1) as usize;
        for x in 0..w {
            out[y * w + x] = (lo..=hi).any(|yy| rows[yy * w + x]);
        }
    }
    out
}

/// One pole view inpainted, as the script does it; `mask_before_truncation` picks the south
/// view's order (mask of the float view) over the north's (mask of the `uint8` view).
fn inpaint_view(view: Vec<f32>, mask_before_truncation: bool) -> Vec<f32> {
    let n = VIEW * VIEW;
    // NumPy's `astype(np.uint8)` truncates.
    let mut img: Vec<u8> = view.iter().map(|v| v.clamp(0.0, 255.0) as u8).collect();
    let mask: Vec<bool> = (0..n)
        .map(|k| {
            if mask_before_truncation {
                view[3 * k..3 * k + 3].iter().sum::<f32>() == 0.0
            } else {
                img[3 * k..3 * k + 3].iter().all(|&v| v == 0)
            }
        })
        .collect();
    let mask = dilate(&mask, VIEW, VIEW);
    telea::inpaint(&mut img, VIEW, VIEW, 3, &mask, RADIUS);
    img.iter().map(|&v| v as f32).collect()
}

/// Fill the poles of a `HEIGHT × WIDTH` 8-bit RGB panorama (`preprocess_s2d3d.py`).
pub fn fill_poles(rgb: &[u8], maps: &PoleMaps) -> Vec<u8> {
    assert_eq!(
        rgb.len(),
        HEIGHT * WIDTH * 3,
        "a {WIDTH}×{HEIGHT} RGB panorama"
    );
    let img: Vec<f32> = rgb.iter().map(|&v| v as f32).collect();
    let (up, down) = rayon::join(
        || inpaint_view(maps.to_view[0].apply(&img), false),
        || inpaint_view(maps.to_view[1].apply(&img), true),
    );
    let p_up = maps.from_view[0].apply(&up);
    let p_down = maps.from_view[1].apply(&down);
    img.iter()
        .zip(p_up.iter().zip(&p_down))
        .map(|(&i, (&a, &b))| {
            let p = a + b;
            let w = 1.0 / (1.0 + (-(i - p)).exp() / 10.0);
            (w * i + (1.0 - w) * p).clamp(0.0, 255.0).round_ties_even() as u8
        })
        .collect()
}

/// One panorama: its RGB and depth, in and out.
pub struct PanoramaJob {
    area: String,
    name: String,
    rgb: PathBuf,
    depth: PathBuf,
    rgb_out: PathBuf,
    depth_out: PathBuf,
    maps: Arc<PoleMaps>,
}

/// The RGB folder of an area in either layout: `<area>/rgb` (as the reference's lists have it)
/// or `<area>/pano/rgb` (the official release).
fn rgb_dir(area: &Path) -> Option<PathBuf> {
    [area.join("rgb"), area.join("pano").join("rgb")]
        .into_iter()
        .find(|d| d.is_dir())
}

/// The panoramas under `raw` (`area_*/rgb/*_rgb.png` or `area_*/pano/rgb/*_rgb.png`), each to
/// be written to `<out>/<area>/rgb_/` with its depth in `<out>/<area>/depth/` (the layout of
/// the reference's split lists). `out` may be `raw`.
pub fn plan(raw: &Path, out: &Path) -> Result<Vec<PanoramaJob>, PrepareError> {
    let list = |dir: &Path| -> Result<Vec<PathBuf>, PrepareError> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|cause| DataError::Io {
                path: dir.to_path_buf(),
                cause,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        v.sort();
        Ok(v)
    };
    let maps = Arc::new(PoleMaps::default());
    let mut jobs = Vec::new();
    for area in list(raw)? {
        let name = area.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(area_name) = name.filter(|n| n.starts_with("area_")) else {
            continue;
        };
        let Some(rgb) = rgb_dir(&area) else { continue };
        let depth_dir = rgb.with_file_name("depth");
        for file in list(&rgb)? {
            let Some(stem) = file
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_suffix("_rgb.png"))
            else {
                continue;
            };
            let depth_name = format!("{stem}_depth.png");
            let out_area = out.join(&area_name);
            jobs.push(PanoramaJob {
                area: area_name.clone(),
                name: stem.to_string(),
                rgb_out: out_area.join("rgb_").join(format!("{stem}_rgb.png")),
                depth_out: out_area.join("depth").join(&depth_name),
                depth: depth_dir.join(depth_name),
                rgb: file,
                maps: maps.clone(),
            });
        }
    }
    if jobs.is_empty() {
        return Err(PrepareError::Config(format!(
            "no Stanford2D3D panorama under {} (expected area_N/rgb/*_rgb.png or \
             area_N/pano/rgb/*_rgb.png)",
            raw.display()
        )));
    }
    Ok(jobs)
}

/// Fill the poles of every panorama of `jobs` on `opts.workers` threads.
pub fn run(
    jobs: &[PanoramaJob],
    opts: &RunOptions,
    on_done: &(dyn Fn(&Done) + Sync),
) -> Result<Summary, PrepareError> {
    run_jobs(jobs, Vec::new(), opts, on_done)
}

impl Job for PanoramaJob {
    fn name(&self) -> String {
        format!("{}/{}", self.area, self.name)
    }

    fn run(&self, opts: &RunOptions) -> Result<Outcome, PrepareError> {
        self.make(opts).map_err(|e| PrepareError::Panorama {
            scan: self.area.clone(),
            panorama: self.name.clone(),
            source: Box::new(e),
        })
    }
}

impl PanoramaJob {
    fn make(&self, opts: &RunOptions) -> Result<Outcome, PrepareError> {
        if opts.skip_existing && self.rgb_out.is_file() && self.depth_out.is_file() {
            return Ok(Outcome::Skipped);
        }
        let bytes = std::fs::read(&self.rgb).map_err(|cause| DataError::Io {
            path: self.rgb.clone(),
            cause,
        })?;
        let mut rgb = decode_bytes(&self.rgb, &bytes)?.into_rgb8();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        if w != 2 * h {
            return Err(PrepareError::Input {
                path: self.rgb.clone(),
                message: format!("a {w}×{h} panorama is not 2:1"),
            });
        }
        if (w, h) != (WIDTH, HEIGHT) {
            let img = Image::new(
                h,
                w,
                3,
                rgb.as_raw().iter().map(|&v| v as f32 / 255.0).collect(),
            );
            let small = resize(&img, HEIGHT, WIDTH, Filter::Linear);
            let bytes = small
                .data
                .iter()
                .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect();
            rgb = RgbImage::from_raw(WIDTH as u32, HEIGHT as u32, bytes)
                .expect("buffer length matches the panorama");
        }
        let depth = self.depth_bytes((w, h))?;
        let filled = fill_poles(rgb.as_raw(), &self.maps);
        let filled = RgbImage::from_raw(WIDTH as u32, HEIGHT as u32, filled)
            .expect("buffer length matches the panorama");
        let png = encode_png(&self.rgb_out, DynamicImage::ImageRgb8(filled))?;
        if let Some(depth) = depth {
            write_atomic(&self.depth_out, &depth)?;
        }
        write_atomic(&self.rgb_out, &png)?;
        Ok(Outcome::Written)
    }

    /// The depth file to write (the input's bytes, or nearest-resized to the output size when
    /// the RGB was resized), or `None` when the output is the input itself.
    fn depth_bytes(&self, rgb_size: (usize, usize)) -> Result<Option<Vec<u8>>, PrepareError> {
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if !self.depth.is_file() {
            return Err(PrepareError::Missing {
                path: self.depth.clone(),
            });
        }
        if rgb_size == (WIDTH, HEIGHT) {
            if same(&self.depth, &self.depth_out) {
                return Ok(None);
            }
            let bytes = std::fs::read(&self.depth).map_err(|cause| DataError::Io {
                path: self.depth.clone(),
                cause,
            })?;
            return Ok(Some(bytes));
        }
        // Stanford2D3D depth: uint16, 1/512 m; resized in stored units.
        let d = read_depth(&self.depth, DepthFormat::U16Png { per_metre: 1.0 })?;
        if (d.width, d.height) != rgb_size {
            return Err(PrepareError::Input {
                path: self.depth.clone(),
                message: format!(
                    "depth is {}×{}, its RGB {}×{}",
                    d.width, d.height, rgb_size.0, rgb_size.1
                ),
            });
        }
        let small = resize(&d, HEIGHT, WIDTH, Filter::Nearest);
        let raw: Vec<u16> = small.data.iter().map(|&v| v as u16).collect();
        let buf = ImageBuffer::<Luma<u16>, _>::from_raw(WIDTH as u32, HEIGHT as u32, raw)
            .expect("buffer length matches the panorama");
        Ok(Some(encode_png(
            &self.depth_out,
            DynamicImage::ImageLuma16(buf),
        )?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_geometry::LonLat;
    use pano_testkit::temp_dir;

    /// The latitude (degrees) of the top edge of an ERP row.
    fn row_top_latitude(row: usize) -> f64 {
        let erp = Erp::new(HEIGHT, WIDTH);
        let LonLat { lat, .. } = erp.pixel_centre(row, 0);
        lat.to_degrees() + 90.0 / HEIGHT as f64
    }

    /// A synthetic panorama: a smooth colourful pattern, black above 60° and below −65° of
    /// latitude (Stanford2D3D's poles are black where the scanner saw nothing).
    fn panorama() -> Vec<u8> {
        let mut rgb = vec![0u8; HEIGHT * WIDTH * 3];
        for row in 0..HEIGHT {
            let lat = row_top_latitude(row) - 90.0 / HEIGHT as f64;
            if !(-65.0..=60.0).contains(&lat) {
                continue;
            }
            for col in 0..WIDTH {
                let k = (row * WIDTH + col) * 3;
                let t = col as f64 / WIDTH as f64 * std::f64::consts::TAU;
                rgb[k] = (120.0 + 80.0 * t.sin()) as u8;
                rgb[k + 1] = (100.0 + 60.0 * (2.0 * t).cos() + lat) as u8;
                rgb[k + 2] = (90.0 + 0.5 * lat) as u8;
            }
        }
        rgb
    }

    #[test]
    fn poles_are_filled_and_the_rest_is_unchanged() {
        let maps = PoleMaps::default();
        let rgb = panorama();
        let out = fill_poles(&rgb, &maps);
        let mut changed_far = 0;
        for row in 0..HEIGHT {
            let lat = row_top_latitude(row);
            for col in 0..WIDTH {
                let k = (row * WIDTH + col) * 3;
                let black = out[k..k + 3].iter().all(|&v| v == 0);
                assert!(!black, "pixel ({row}, {col}) at lat {lat:.1} is black");
                if lat.abs() < 30.0 && out[k..k + 3] != rgb[k..k + 3] {
                    changed_far += 1;
                }
            }
        }
        // Below 30° of latitude no view reaches (its corners are at 35.3°): unchanged.
        assert_eq!(changed_far, 0);
    }

    /// A one-pixel mask grows to a 15 × 15 square, clipped at the border.
    #[test]
    fn dilation_by_a_15_square() {
        let (h, w) = (20, 30);
        let mut mask = vec![false; h * w];
        mask[10 * w + 12] = true;
        mask[w + 29] = true;
        let d = dilate(&mask, h, w);
        for y in 0..h {
            for x in 0..w {
                let a = (3..=17).contains(&y) && (5..=19).contains(&x);
                let b = y <= 8 && x >= 22;
                assert_eq!(d[y * w + x], a || b, "({y}, {x})");
            }
        }
    }

    /// The maps follow the script's geometry: the north view's centre pixel pair looks
    /// straight up (the panorama's top row), and a panorama pixel at 60° latitude, front,
    /// lands on the north view's centre column, below its centre (z front is the view's +y).
    #[test]
    fn pole_view_geometry() {
        let maps = PoleMaps::default();
        let c = VIEW / 2;
        let (_, y) = maps.to_view[0].at[c * VIEW + c].unwrap();
        assert!(y < 0.0, "the zenith is above the first row's centre: {y}");
        // Row of latitude ≈ 60°, column at lon ≈ 0.
        let row = (HEIGHT as f64 * (30.0 / 180.0)) as usize;
        let (x, y) = maps.from_view[0].at[row * WIDTH + WIDTH / 2].unwrap();
        let half = VIEW as f64 / 2.0;
        assert!((x - (half - 1.0)).abs() < 2.0, "{x}");
        assert!(y > half, "{y}");
        assert!(maps.from_view[0].at[(HEIGHT / 2) * WIDTH].is_none());
    }

    /// The official layout in, the reference's out: `area_N/pano/rgb` → `area_N/rgb_` with the
    /// depth copied beside it; a panorama without its depth is an error naming the file, and
    /// with `skip_bad` the others are still made.
    #[test]
    fn official_layout_to_the_lists_layout() {
        let root_tmp = temp_dir("s2d3d");
        let root = root_tmp.path().to_path_buf();
        let (raw, out) = (root.join("raw"), root.join("out"));
        let pano = raw.join("area_3/pano");
        std::fs::create_dir_all(pano.join("rgb")).unwrap();
        std::fs::create_dir_all(pano.join("depth")).unwrap();
        let rgb = RgbImage::from_raw(WIDTH as u32, HEIGHT as u32, panorama()).unwrap();
        let names = [
            "camera_a_office_1_frame_equirectangular_domain",
            "camera_b_hall_2_frame_equirectangular_domain",
        ];
        for name in names {
            rgb.save(pano.join(format!("rgb/{name}_rgb.png"))).unwrap();
        }
        let depth = ImageBuffer::<Luma<u16>, _>::from_raw(8, 4, vec![512u16; 32]).unwrap();
        depth
            .save(pano.join(format!("depth/{}_depth.png", names[0])))
            .unwrap();
        let jobs = plan(&raw, &out).unwrap();
        assert_eq!(jobs.len(), 2);
        let opts = RunOptions {
            workers: 2,
            skip_existing: false,
            skip_bad: false,
        };
        let err = pano_data::describe(&run(&jobs, &opts, &|_| {}).unwrap_err());
        assert!(
            err.starts_with("scan area_3, panorama camera_b_hall_2_frame_equirectangular_domain: ")
                && err.ends_with("camera_b_hall_2_frame_equirectangular_domain_depth.png: missing"),
            "{err}"
        );
        let s = run(
            &jobs,
            &RunOptions {
                skip_bad: true,
                ..opts
            },
            &|_| {},
        )
        .unwrap();
        assert_eq!((s.written, s.failed.len()), (1, 1));
        let done = out.join("area_3");
        let filled = image::open(done.join(format!("rgb_/{}_rgb.png", names[0]))).unwrap();
        assert_eq!(
            (filled.width(), filled.height()),
            (WIDTH as u32, HEIGHT as u32)
        );
        assert_eq!(
            std::fs::read(done.join(format!("depth/{}_depth.png", names[0]))).unwrap(),
            std::fs::read(pano.join(format!("depth/{}_depth.png", names[0]))).unwrap()
        );
        assert!(!done.join(format!("rgb_/{}_rgb.png", names[1])).exists());
    }
}
