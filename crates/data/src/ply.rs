//! Coloured point clouds from ERP depth, as binary little-endian PLY files (the form MeshLab,
//! Open3D and CloudCompare read), and a reader for the files written here.
//!
//! A pixel with ray length `d` becomes the point `d · dir(pixel centre)`, `dir` being the
//! geometry crate's pixel-centre direction ([`Erp::pixel_centre`]). The file's axes are those of
//! the reference's `saver.py::Saver.save_as_point_cloud` (UniFuse repository): `X = −x`, `Y = y`,
//! `Z = z` in the geometry frame, i.e. X left, Y up, Z front with the camera at the origin. The
//! geometry frame itself (x right, y up, z front) is left-handed, and the viewers above are
//! right-handed: written as it is, every room would show as its mirror image.

use std::path::Path;

use pano_geometry::depth::is_measured;
use pano_geometry::{Erp, Image};

use crate::DataError;
use crate::io::write_atomic;

/// Points (metres, file axes: X left, Y up, Z front) and their 8-bit RGB colours.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions.
    pub points: Vec<[f32; 3]>,
    /// One colour per point.
    pub colours: Vec<[u8; 3]>,
}

impl PointCloud {
    /// One point per pixel of `depth` (ray length, metres) whose value is finite and positive
    /// (so 0 leaves a pixel out), coloured by the same pixel of `rgb` (`[0, 1]`, same size).
    pub fn from_depth(depth: &Image, rgb: &Image) -> Self {
        assert!(
            depth.channels == 1
                && rgb.channels == 3
                && [depth.height, depth.width] == [rgb.height, rgb.width],
            "a point cloud needs depth h×w×1 and RGB h×w×3 of one size, got {}×{}×{} and {}×{}×{}",
            depth.height,
            depth.width,
            depth.channels,
            rgb.height,
            rgb.width,
            rgb.channels
        );
        let erp = Erp::new(depth.height, depth.width);
        let mut cloud = PointCloud::default();
        for row in 0..depth.height {
            for col in 0..depth.width {
                let d = depth.get(row, col, 0);
                if !is_measured(d) {
                    continue;
                }
                let dir = erp.pixel_centre(row, col).dir();
                let d = d as f64;
                // saver.py's X = depth·sinθ·sin(−φ) with φ our longitude: X = −x.
                cloud
                    .points
                    .push([(-dir.x * d) as f32, (dir.y * d) as f32, (dir.z * d) as f32]);
                cloud.colours.push(std::array::from_fn(|ch| {
                    (rgb.get(row, col, ch) * 255.0).round().clamp(0.0, 255.0) as u8
                }));
            }
        }
        cloud
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

const HEADER_END: &str = "end_header\n";

/// Write `cloud` to `path` (through a temporary file and a rename): a vertex element with
/// `float x, y, z` and `uchar red, green, blue`.
pub fn write_ply(path: &Path, cloud: &PointCloud) -> Result<(), DataError> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment pano: metres, camera at the origin, \
         X left, Y up, Z front\nelement vertex {}\nproperty float x\nproperty float y\n\
         property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
         {HEADER_END}",
        cloud.len()
    );
    let mut bytes = Vec::with_capacity(header.len() + 15 * cloud.len());
    bytes.extend_from_slice(header.as_bytes());
    for (p, c) in cloud.points.iter().zip(&cloud.colours) {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(c);
    }
    write_atomic(path, &bytes)
}

/// Byte size of a PLY scalar type, or `None` for a name PLY does not define.
fn scalar_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "int32" | "uint32" | "float" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Read a binary little-endian PLY point cloud whose vertices have `float x, y, z` and
/// `uchar red, green, blue` (other scalar vertex properties are skipped; a file with any
/// element but `vertex` is refused).
pub fn read_ply(path: &Path) -> Result<PointCloud, DataError> {
    let bad = |reason: String| DataError::Ply {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|cause| DataError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let end = bytes
        .windows(HEADER_END.len())
        .position(|w| w == HEADER_END.as_bytes())
        .ok_or_else(|| bad("no `end_header` line: not a PLY file".into()))?;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| bad("the header is not text".into()))?;
    let (count, props, stride) = parse_header(header, &bad)?;
    let offset = |name: &str, types: &[&str]| {
        props
            .iter()
            .find(|(n, _, _)| n == name)
            .filter(|(_, _, t)| types.contains(&t.as_str()))
            .map(|(_, o, _)| *o)
            .ok_or_else(|| bad(format!("needs a vertex property `{}` {name}", types[0])))
    };
    let xyz = [
        offset("x", &["float", "float32"])?,
        offset("y", &["float", "float32"])?,
        offset("z", &["float", "float32"])?,
    ];
    let rgb = [
        offset("red", &["uchar", "uint8"])?,
        offset("green", &["uchar", "uint8"])?,
        offset("blue", &["uchar", "uint8"])?,
    ];
    let body = &bytes[end + HEADER_END.len()..];
    if count.checked_mul(stride) != Some(body.len()) {
        let need = (count as u128) * (stride as u128);
        return Err(bad(format!(
            "{count} vertices of {stride} bytes need {need} bytes after the header, found {}",
            body.len()
        )));
    }
    let mut cloud = PointCloud::default();
    for record in body.chunks_exact(stride) {
        let f = |o: usize| f32::from_le_bytes(record[o..o + 4].try_into().expect("4 bytes"));
        cloud.points.push(xyz.map(f));
        cloud.colours.push(rgb.map(|o| record[o]));
    }
    Ok(cloud)
}

/// A vertex property: its name, its byte offset in a record, its type.
type Property = (String, usize, String);

/// The vertex count, properties and record size of a PLY header (`header`, the text before
/// `end_header`); `bad` makes the error naming the file.
fn parse_header(
    header: &str,
    bad: &impl Fn(String) -> DataError,
) -> Result<(usize, Vec<Property>, usize), DataError> {
    let mut lines = header.lines();
    if lines.next() != Some("ply") {
        return Err(bad("does not start with `ply`".into()));
    }
    let mut count = None;
    // (name, offset, type) of each vertex property, and the record size.
    let mut props: Vec<Property> = Vec::new();
    let mut stride = 0;
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", "binary_little_endian", "1.0"] => {}
            ["format", other @ ..] => {
                return Err(bad(format!(
                    "format `{}`: only binary_little_endian 1.0 is read",
                    other.join(" ")
                )));
            }
            ["comment", ..] | ["obj_info", ..] => {}
            ["element", "vertex", n] if count.is_none() => {
                count = Some(
                    n.parse::<usize>()
                        .map_err(|_| bad(format!("vertex count `{n}` is not a number")))?,
                );
            }
            ["element", name, ..] => {
                return Err(bad(format!(
                    "element `{name}`: only a single vertex element is read"
                )));
            }
            ["property", ty, name] if count.is_some() => {
                let size = scalar_size(ty)
                    .ok_or_else(|| bad(format!("property `{name}` has unknown type `{ty}`")))?;
                props.push((name.to_string(), stride, ty.to_string()));
                stride += size;
            }
            _ => return Err(bad(format!("unexpected header line `{line}`"))),
        }
    }
    let count = count.ok_or_else(|| bad("no `element vertex` line".into()))?;
    Ok((count, props, stride))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_testkit::{TempDir, temp_dir};

    /// A fresh temporary folder (removed when dropped, even if the test panics) and the path
    /// of `cloud.ply` in it.
    fn temp(name: &str) -> (TempDir, std::path::PathBuf) {
        let dir = temp_dir(&format!("ply-{name}"));
        let path = dir.path().join("cloud.ply");
        (dir, path)
    }

    #[test]
    fn points_follow_the_spherical_formula_and_skip_unmeasured_pixels() {
        // 2×4 panorama at 2 m, one pixel NaN and one 0 (missing).
        let mut depth = Image::new(2, 4, 1, vec![2.0; 8]);
        depth.data[1] = f32::NAN;
        depth.data[2] = 0.0;
        let rgb = Image::new(2, 4, 3, (0..24).map(|v| v as f32 / 23.0).collect());
        let cloud = PointCloud::from_depth(&depth, &rgb);
        assert_eq!(cloud.len(), 6);
        // Pixel (0, 0): lon = (0.5/4 − 0.5)·360° = −135°, lat = +45°. By hand: x = cos45·sin(−135)
        // = −0.5, y = sin45, z = cos45·cos(−135) = −0.5; at 2 m, file X = −x = 1, Y = √2, Z = −1.
        let [x, y, z] = cloud.points[0];
        assert!((x - 1.0).abs() < 1e-6 && (y - 2f32.sqrt()).abs() < 1e-6 && (z + 1.0).abs() < 1e-6);
        // Pixel (0, 3) (the third point): lon = +135°: file X = −1, Y = √2, Z = −1.
        let [x, y, z] = cloud.points[1];
        assert!((x + 1.0).abs() < 1e-6 && (y - 2f32.sqrt()).abs() < 1e-6 && (z + 1.0).abs() < 1e-6);
        // Pixel (1, 1): lon = −45°, lat = −45°: X = 1, Y = −√2, Z = 1.
        let [x, y, z] = cloud.points[3];
        assert!((x - 1.0).abs() < 1e-6 && (y + 2f32.sqrt()).abs() < 1e-6 && (z - 1.0).abs() < 1e-6);
        // Colour of pixel (0, 3): channels 9, 10, 11 of 23 → round(255·k/23).
        assert_eq!(cloud.colours[1], [100, 111, 122]);
    }

    #[test]
    fn write_then_read_gives_the_same_cloud_and_a_standard_header() {
        let (_dir, path) = temp("round-trip");
        let cloud = PointCloud {
            points: vec![[1.5, -2.25, 3.0], [0.0, 1e-3, -7.75]],
            colours: vec![[0, 128, 255], [7, 8, 9]],
        };
        write_ply(&path, &cloud).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let header = &text[..text.find("end_header\n").unwrap() + 11];
        assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
        assert!(header.contains(
            "element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        ));
        assert_eq!(bytes.len(), header.len() + 2 * 15);
        assert_eq!(read_ply(&path).unwrap(), cloud);
    }

    #[test]
    fn reader_skips_extra_properties_and_refuses_other_files() {
        let (_dir, path) = temp("others");
        // x y z as floats with an extra float `intensity` between z and the colours.
        let mut bytes =
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n\
            property float y\nproperty float z\nproperty float intensity\nproperty uchar red\n\
            property uchar green\nproperty uchar blue\nend_header\n"
                .to_vec();
        for v in [1.0f32, 2.0, 3.0, 9.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&[4, 5, 6]);
        std::fs::write(&path, &bytes).unwrap();
        let cloud = read_ply(&path).unwrap();
        assert_eq!(cloud.points, vec![[1.0, 2.0, 3.0]]);
        assert_eq!(cloud.colours, vec![[4, 5, 6]]);
        // Truncated body.
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        let err = read_ply(&path).unwrap_err().to_string();
        assert!(
            err.contains("need 19 bytes after the header, found 18"),
            "{err}"
        );
        // A count whose byte size does not fit 64 bits: 2^60 + 1 vertices of 19 bytes would
        // wrap around to 19 bytes, one vertex.
        let huge = format!("element vertex {}\n", (1u64 << 60) + 1);
        let body_at = bytes.len() - 19;
        let header = std::str::from_utf8(&bytes[..body_at]).unwrap();
        let mut wrapped = header.replace("element vertex 1\n", &huge).into_bytes();
        wrapped.extend_from_slice(&bytes[body_at..]);
        std::fs::write(&path, &wrapped).unwrap();
        let err = read_ply(&path).unwrap_err().to_string();
        assert!(
            err.contains("need 21905508587530092563 bytes after the header, found 19"),
            "{err}"
        );
        // ASCII PLY.
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n",
        )
        .unwrap();
        let err = read_ply(&path).unwrap_err().to_string();
        assert!(err.contains("format `ascii 1.0`"), "{err}");
        // A mesh.
        std::fs::write(
            &path,
            "ply\nformat binary_little_endian 1.0\nelement vertex 0\nelement face 0\nend_header\n",
        )
        .unwrap();
        let err = read_ply(&path).unwrap_err().to_string();
        assert!(err.contains("element `face`"), "{err}");
        std::fs::write(&path, "not a ply").unwrap();
        assert!(
            read_ply(&path)
                .unwrap_err()
                .to_string()
                .contains("not a PLY file")
        );
    }
}
