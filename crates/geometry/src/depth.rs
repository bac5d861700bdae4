//! The depth conventions that the data, the network and the metrics share: one range, one
//! validity rule, one mask threshold.
//!
//! The reference (Jiang et al., UniFuse, RA-L 2021) uses `max_depth_meters = 10.0` for every
//! dataset: in the network head (`networks/unifuse.py::UniFuse.forward`, `max_depth *
//! sigmoid(...)`), in the datasets' `val_mask` (`datasets/matterport3d.py::
//! Matterport3D.__getitem__` and its three siblings: `gt > 0 & gt <= 10 & !isnan(gt)`) and in
//! the clamp of the metrics (`metrics.py::compute_depth_metrics`).

/// Depths lie in `(0, MAX_DEPTH]` metres: the network's output range and the largest valid
/// ground truth.
pub const MAX_DEPTH: f32 = 10.0;

/// Whether a depth value is a measurement at all (finite and positive): what colour maps and
/// point clouds show and what dataset statistics count.
pub fn is_measured(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// The reference's validity mask: `0 < d <= MAX_DEPTH` (false for NaN). Pixels outside it
/// count neither in the loss nor in the metrics.
pub fn is_valid_depth(d: f32) -> bool {
    d > 0.0 && d <= MAX_DEPTH
}

/// Whether a pixel of a validity mask (1.0 valid, 0.0 not, as the loader writes it) is valid.
pub fn mask_is_valid(m: f32) -> bool {
    m > 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validity_is_the_half_open_range_and_measured_is_wider() {
        for (d, valid, measured) in [
            (0.0, false, false),
            (-1.0, false, false),
            (f32::NAN, false, false),
            (f32::INFINITY, false, false),
            (0.001, true, true),
            (10.0, true, true),
            (10.001, false, true),
            (11.0, false, true),
        ] {
            assert_eq!(is_valid_depth(d), valid, "{d}");
            assert_eq!(is_measured(d), measured, "{d}");
        }
        assert!(mask_is_valid(1.0) && !mask_is_valid(0.0) && !mask_is_valid(f32::NAN));
    }
}
