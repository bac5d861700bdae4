//! Shared helpers for the cross-crate tests.

use std::path::Path;

/// Whether the file or folder `path` from `../shared` (the fixtures and split lists kept
/// outside the repository) is there. When it is not, a test skips itself, saying so, except
/// under CI (the `CI` variable set): CI has `../shared`, so a missing file there fails loudly
/// instead of letting the test pass without running.
pub fn shared_exists(path: &Path) -> bool {
    if path.exists() {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing and CI is set: CI must have ../shared",
        path.display()
    );
    eprintln!(
        "skipped: {} is not there (../shared is outside the repository)",
        path.display()
    );
    false
}

/// Patch the header of a PNG file's bytes to declare `w × h` pixels (the pixel data stays as
/// it is), with the header's CRC recomputed so that only the size is wrong.
pub fn declare_png_size(png: &mut [u8], w: u32, h: u32) {
    // 8-byte signature, then the IHDR chunk: length (4), "IHDR" (4), width (4), height (4), ...
    assert_eq!(&png[12..16], b"IHDR", "a PNG starts with its IHDR chunk");
    png[16..20].copy_from_slice(&w.to_be_bytes());
    png[20..24].copy_from_slice(&h.to_be_bytes());
    let crc = crc32(&png[12..29]); // over the chunk type and its 13 data bytes
    png[29..33].copy_from_slice(&crc.to_be_bytes());
}

/// CRC-32 (ISO-HDLC, reflected polynomial 0xEDB88320) as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Patch a baseline JPEG's frame header (SOF0) to declare `w × h` pixels.
pub fn declare_jpeg_size(jpeg: &mut [u8], w: u16, h: u16) {
    // Segments after the SOI marker: FF, marker, big-endian length (counting itself), data.
    let mut at = 2;
    while jpeg[at + 1] != 0xC0 {
        assert_eq!(jpeg[at], 0xFF, "a JPEG segment starts with FF");
        at += 2 + usize::from(u16::from_be_bytes([jpeg[at + 2], jpeg[at + 3]]));
    }
    // SOF0: FF C0, length (2), precision (1), height (2), width (2).
    jpeg[at + 5..at + 7].copy_from_slice(&h.to_be_bytes());
    jpeg[at + 7..at + 9].copy_from_slice(&w.to_be_bytes());
}

/// Patch an OpenEXR file's `dataWindow` to declare `w × h` pixels (the data stays small).
pub fn declare_exr_size(exr: &mut [u8], w: i32, h: i32) {
    let key = b"dataWindow\0box2i\0";
    let at = exr
        .windows(key.len())
        .position(|k| k == key)
        .expect("an EXR header has a dataWindow")
        + key.len()
        + 4; // the attribute's size
    for (k, v) in [0, 0, w - 1, h - 1].into_iter().enumerate() {
        exr[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
}
