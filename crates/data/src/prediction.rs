//! What a prediction file holds: depth, or disparity (the kind `pano predict --output-kind`
//! writes and `pano score --pred-kind` reads, in any of the formats of [`crate::npy`] and
//! [`crate::io`]).

use serde::Serialize;

/// What a prediction file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PredKind {
    /// Depth (metres, or any unit an alignment then fixes).
    #[default]
    Depth,
    /// Disparity, `1/d` up to a scale (or an affine map, for `affine-disparity`).
    Disparity,
}

impl PredKind {
    /// Both kinds.
    pub const ALL: [PredKind; 2] = [PredKind::Depth, PredKind::Disparity];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PredKind::Depth => "depth",
            PredKind::Disparity => "disparity",
        }
    }

    /// The stored value as a depth (`1/v` for a disparity).
    pub fn depth_of(self, v: f32) -> f64 {
        match self {
            PredKind::Depth => f64::from(v),
            PredKind::Disparity => 1.0 / f64::from(v),
        }
    }
}
