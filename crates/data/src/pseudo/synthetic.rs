//! Stand-in pseudo-labels from the synthetic rooms' ground truth, imperfect the way a teacher's
//! are: per cube face, the disparity along the face's axis with its own random scale and shift
//! (a relative teacher knows neither), multiplicative noise and holes.
//!
//! Per face: scale uniform in `[0.5, 2]`, shift uniform in `[−0.1, 0.3]` (in units of the
//! face's mean disparity), noise uniform `±5 %` per pixel, one rectangular hole of up to a third
//! of the face's side in each direction, and 2 % of the pixels dropped at random.

use std::path::Path;

use pano_geometry::depth::is_valid_depth;
use pano_geometry::{Image, Interp, SampleMap, ray_to_z_factor};

use super::{Entry, LabelKind, LabelLayout, LabelScale, MANIFEST, Manifest};
use crate::io::{write_atomic, write_rgb};
use crate::npy::write_npy;
use crate::synthetic::Scene;
use crate::{DataError, Rng};

/// Key of these labels' random draws ("teacher").
const TEACHER_STREAM: u64 = 0x0074_6561_6368_6572;

/// Write `count` synthetic rooms `first..first + count` of scene seed `seed` at `height ×
/// 2·height` with face pseudo-labels (see the module) into `dir`: `rgb/N.png`, `labels/N.npy`,
/// `masks/N.npy` and the manifest. Refuses to replace an existing manifest unless `force`.
pub fn write_synthetic_pseudo(
    dir: &Path,
    seed: u64,
    first: u64,
    count: usize,
    height: usize,
    force: bool,
) -> Result<(), DataError> {
    let manifest_path = dir.join(MANIFEST);
    if manifest_path.exists() && !force {
        return Err(DataError::WouldOverwrite {
            path: manifest_path,
            count: 1,
        });
    }
    for sub in ["rgb", "labels", "masks"] {
        let path = dir.join(sub);
        std::fs::create_dir_all(&path).map_err(|cause| DataError::Io { path, cause })?;
    }
    let mut panoramas = Vec::with_capacity(count);
    for i in 0..count {
        let index = first + i as u64;
        let (rgb, depth) = Scene::generate(seed, index).render(height, 2 * height);
        let mut rng = Rng::new(&[seed, TEACHER_STREAM, index]);
        let (label, mask) = teacher_faces(&face_disparity(&depth), &mut rng);
        let entry = Entry {
            rgb: format!("rgb/{i}.png").into(),
            label: format!("labels/{i}.npy").into(),
            mask: Some(format!("masks/{i}.npy").into()),
        };
        write_rgb(&dir.join(&entry.rgb), &rgb)?;
        write_npy(&dir.join(&entry.label), &label)?;
        write_npy(&dir.join(entry.mask.as_ref().expect("a mask")), &mask)?;
        panoramas.push(entry);
    }
    let manifest = Manifest {
        kind: LabelKind::Disparity,
        scale: LabelScale::Relative,
        layout: LabelLayout::Faces,
        panoramas,
    };
    let text = serde_json::to_string_pretty(&manifest).expect("a manifest serialises");
    write_atomic(&manifest_path, text.as_bytes())
}

/// The exact labels a perfect teacher gives for a ray-length panorama `depth` (`[h, 2h]`): per
/// cube face (strip F R B L U D, `[h/2, 3h]`, nearest E2C samples), the disparity along the
/// face's axis, 0 where the depth is invalid.
pub fn face_disparity(depth: &Image) -> Image {
    let n = depth.height / 2;
    let rays = SampleMap::e2c(depth.height, depth.width, n, Interp::Nearest).apply(depth);
    let z_factor = ray_to_z_factor(n);
    let data = rays
        .data
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            let (r, c) = (k / (6 * n), k % n);
            if is_valid_depth(d) {
                1.0 / (d * z_factor[r * n + c])
            } else {
                0.0
            }
        })
        .collect();
    Image::new(n, 6 * n, 1, data)
}

/// The label and mask strips `[n, 6n]` of an exact disparity strip (see the module).
fn teacher_faces(exact: &Image, rng: &mut Rng) -> (Image, Image) {
    let n = exact.height;
    let mut label = Image::zeros(n, 6 * n, 1);
    let mut mask = Image::zeros(n, 6 * n, 1);
    for face in 0..6 {
        let at = |r: usize, c: usize| r * 6 * n + face * n + c;
        let disparity = |r: usize, c: usize| Some(exact.data[at(r, c)]).filter(|&d| d > 0.0);
        let values: Vec<f32> = (0..n * n).filter_map(|k| disparity(k / n, k % n)).collect();
        let mean = values.iter().sum::<f32>() / values.len().max(1) as f32;
        let scale = rng.range(0.5, 2.0) as f32;
        let shift = rng.range(-0.1, 0.3) as f32 * mean;
        let (hh, hw) = (rng.inclusive(0, n / 3), rng.inclusive(0, n / 3));
        let (hr, hc) = (rng.inclusive(0, n - hh), rng.inclusive(0, n - hw));
        for r in 0..n {
            for c in 0..n {
                let noise = rng.range(0.95, 1.05) as f32;
                let hole = (hr..hr + hh).contains(&r) && (hc..hc + hw).contains(&c);
                let dropped = rng.chance(0.02);
                if let Some(d) = disparity(r, c).filter(|_| !hole && !dropped) {
                    label.data[at(r, c)] = scale * d * noise + shift;
                    mask.data[at(r, c)] = 1.0;
                }
            }
        }
    }
    (label, mask)
}
