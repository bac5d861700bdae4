//! Panorama geometry: equirectangular (ERP) images, cubemaps, and the resampling maps between them,
//! with exactly the conventions of the UniFuse reference (Jiang et al., RA-L 2021; code:
//! `datasets/util.py::Equirec2Cube`, `networks/layers.py::Cube2Equirec`).
//!
//! The core is pure Rust: no Burn, no IO, no `Result`. Invalid sizes are programmer errors and
//! panic with a message naming the invariant. The optional `tensor` feature adds
//! [`tensor::Resampler`], which applies the same maps to Burn tensors on any device.
//!
//! # Conventions
//!
//! ```text
//!            up = +y
//!              |   front = +z
//!              |  /
//!              | /
//!              +------ right = +x        (a left-handed frame, as in the reference)
//!
//!   lon = atan2(x, z)  in (-π, π],  0 = front, +π/2 = right
//!   lat = atan2(y, sqrt(x² + z²)) in [-π/2, π/2], +π/2 = up
//!
//!   ERP pixel (row i, col j) of an h × w image has its centre at
//!     lon = ((j + 0.5) / w − 0.5) · 2π        (col 0 is behind, at the left edge)
//!     lat = −((i + 0.5) / h − 0.5) · π        (row 0 is the top)
//!
//!   Cube faces, strip order F R B L U D (indices 0..5), each stored as seen from inside on the
//!   unfolded cross ("dice") with F in the middle:
//!
//!                 +---+
//!                 | U |
//!             +---+---+---+---+
//!             | L | F | R | B |
//!             +---+---+---+---+
//!                 | D |
//!                 +---+
//! ```
//!
//! * E2C (ERP → cube, [`SampleMap::e2c`]) samples face pixel `(r, c)` of a face of `n` pixels at
//!   `rng[k] = −0.5 + k/(n−1)`: face edges are sample centres (UniFuse
//!   `datasets/util.py::Equirec2Cube`).
//! * C2E (cube → ERP, [`SampleMap::c2e`]) uses the reference's face-id map ([`face_type`], with
//!   its coarse ceiling mask) and per-face uv ([`face_uv`]), then samples bilinearly inside the
//!   chosen face with `align_corners = true` and border clamping; faces never blend (UniFuse
//!   `networks/layers.py::Cube2Equirec`).
//! * Depth in a cubemap face can be ray length or z-depth; [`ray_to_z_factor`] converts.
//! * [`Vec3`] is the one 3-vector of the workspace (directions, points, axes, the synthetic
//!   rooms' `f32` rays and colours); [`Dir`] is a `Vec3<f64>`.

mod cube;
pub mod depth;
mod image;
mod map;
mod names;
mod sphere;
mod strip;
#[cfg(feature = "tensor")]
pub mod tensor;
mod vec3;

pub use cube::{Face, dice_to_strip, face_type, face_uv, ray_to_z_factor, strip_to_dice};
pub use image::Image;
pub use map::{Interp, SampleMap};
pub use sphere::{Dir, Erp, LonLat};
pub use strip::{strip_flip, strip_yaw};
pub use vec3::{Scalar, Vec3};
