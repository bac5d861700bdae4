//! NumPy `.npy` files of one depth map: written as float32 `[height, width]` (what `pano predict`
//! writes), read as float32 or float64, `[h, w]`, `[1, h, w]` or `[h, w, 1]`, C order, little
//! endian (format versions 1–3, numpy's `lib/format.py` layout: magic, version, header length,
//! a Python dict literal, the data).

use std::path::Path;

use pano_geometry::Image;

use crate::DataError;
use crate::io::write_atomic;

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// Write a float32 C-order `.npy` file of shape `[height, width]` (atomically).
pub fn write_npy(path: &Path, depth: &Image) -> Result<(), DataError> {
    assert_eq!(depth.channels, 1, "write_npy takes a single-channel image");
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        depth.height, depth.width
    );
    // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + 4 * depth.data.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&[1, 0]);
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in &depth.data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    write_atomic(path, &bytes)
}

/// Read a `.npy` depth map (see the module) as a single-channel [`Image`]; float64 values are
/// rounded to float32.
pub fn read_npy(path: &Path) -> Result<Image, DataError> {
    let bytes = std::fs::read(path).map_err(|cause| DataError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let wrong = |found: String| DataError::Format {
        path: path.to_path_buf(),
        expected: "a .npy array of float32 or float64, shape [h, w], [1, h, w] or [h, w, 1], \
                   C order, little endian"
            .into(),
        found,
    };
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(wrong("no .npy magic number".into()));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(wrong(format!("format version {v}"))),
    };
    let header = bytes
        .get(start..start + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| wrong("a truncated or non-text header".into()))?;
    let field = |key: &str| {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let descr = field("descr")
        .and_then(|r| r.strip_prefix('\''))
        .and_then(|r| r.split('\'').next())
        .ok_or_else(|| wrong(format!("header {header}")))?;
    let width = match descr {
        "<f4" => 4,
        "<f8" => 8,
        other => return Err(wrong(format!("dtype {other}"))),
    };
    if field("fortran_order").is_some_and(|r| r.starts_with("True")) {
        return Err(wrong("Fortran order".into()));
    }
    let shape: Vec<usize> = field("shape")
        .and_then(|r| r.strip_prefix('('))
        .and_then(|r| r.split(')').next())
        .map(|dims| {
            dims.split(',')
                .map(str::trim)
                .filter(|d| !d.is_empty())
                .map(|d| d.parse().unwrap_or(0))
                .collect()
        })
        .ok_or_else(|| wrong(format!("header {header}")))?;
    let (h, w) = match shape[..] {
        [h, w] | [1, h, w] | [h, w, 1] if h > 0 && w > 0 => (h, w),
        _ => return Err(wrong(format!("shape {shape:?}"))),
    };
    let data = &bytes[start + len..];
    if data.len() != h * w * width {
        return Err(wrong(format!(
            "{} data bytes for shape {shape:?} ({} expected)",
            data.len(),
            h * w * width
        )));
    }
    let values = if width == 4 {
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        data.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
            .collect()
    };
    Ok(Image::new(h, w, 1, values))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_testkit::temp_dir;

    /// A header as numpy 2.x writes it for `np.save(f, np.zeros((2, 3), '<f8'))`, with the
    /// values 0.5, 1, …, 3 after it.
    fn numpy_f8() -> Vec<u8> {
        let mut header = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }".to_string();
        let unpadded = 10 + header.len() + 1;
        header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        for i in 1..=6 {
            bytes.extend_from_slice(&(0.5 * i as f64).to_le_bytes());
        }
        bytes
    }

    #[test]
    fn float32_round_trip_and_float64_reads() {
        let dir = temp_dir("npy");
        let path = dir.path().join("d.npy");
        let img = Image::new(2, 4, 1, vec![0.5, 1.0, 2.0, 4.0, 8.0, 9.5, 0.0, 0.25]);
        write_npy(&path, &img).unwrap();
        assert_eq!(read_npy(&path).unwrap(), img);
        std::fs::write(&path, numpy_f8()).unwrap();
        let got = read_npy(&path).unwrap();
        assert_eq!((got.height, got.width), (2, 3));
        assert_eq!(got.data, [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
    }

    #[test]
    fn the_written_header_is_numpys_and_aligned() {
        let dir = temp_dir("npy");
        let path = dir.path().join("a.npy");
        let depth = Image::new(2, 3, 1, vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
        write_npy(&path, &depth).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(header.ends_with('\n'));
        let values: Vec<f32> = bytes[10 + len..]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(values, depth.data);
    }

    #[test]
    fn bad_files_name_what_they_hold() {
        let dir = temp_dir("npy");
        let path = dir.path().join("d.npy");
        let cases: [(Vec<u8>, &str); 4] = [
            (b"PK\x03\x04 not npy".to_vec(), "magic"),
            (numpy_f8().replace("<f8", "<i8"), "dtype <i8"),
            (numpy_f8().replace("(2, 3)", "(3, 3)"), "48 data bytes"),
            (numpy_f8().replace("(2, 3)", "(2,3,2)"), "shape [2, 3, 2]"),
        ];
        for (bytes, want) in cases {
            std::fs::write(&path, bytes).unwrap();
            let err = read_npy(&path).unwrap_err().to_string();
            assert!(err.contains("d.npy") && err.contains(want), "{err}");
        }
    }

    trait Replace {
        fn replace(self, from: &str, to: &str) -> Vec<u8>;
    }

    impl Replace for Vec<u8> {
        /// Replace text in the header (same length keeps the data where it was).
        fn replace(self, from: &str, to: &str) -> Vec<u8> {
            let at = self
                .windows(from.len())
                .position(|w| w == from.as_bytes())
                .expect("text in the header");
            [&self[..at], to.as_bytes(), &self[at + from.len()..]].concat()
        }
    }
}
