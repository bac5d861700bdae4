//! The ±180° seam: the ERP encoders pad with zeros (as the reference does), so the left and
//! right borders, neighbours on the sphere, are predicted without each other and a predicted
//! depth map shows a seam there. [`HalfTurn`] runs the panorama a second time turned by half a
//! turn of yaw (its columns rolled by `w/2`, where that pass has its own seam at the image
//! centre), turns that prediction back and blends the two, each pixel weighing the direct pass
//! by `cos²(lon/2)` and the turned one by `sin²(lon/2)`: each pixel comes mostly from the pass
//! whose seam is farthest from it, and the blend is continuous across ±180°.

use crate::DepthNet;
use burn::prelude::*;
use pano_geometry::Erp;
use pano_geometry::tensor::Resampler;

/// The direct pass's weight at each column: `cos²(lon/2)` of the column centre (1 at the
/// centre, 0 at the border; the turned pass gets the rest).
pub fn direct_weights(width: usize) -> Vec<f32> {
    let erp = Erp::new(1, width);
    (0..width)
        .map(|c| (erp.pixel_centre(0, c).lon / 2.0).cos().powi(2) as f32)
        .collect()
}

/// Both passes of a network and their blend.
pub struct HalfTurn {
    /// E2C of the turned panorama (UniFuse only).
    e2c: Option<Resampler>,
    /// `[1, 1, 1, w]` direct weights.
    weights: Tensor<4>,
    width: usize,
}

impl HalfTurn {
    /// For `net` on `device`.
    pub fn new(net: &DepthNet, device: &Device) -> Self {
        let [h, w] = net.input_size();
        assert!(
            w.is_multiple_of(2),
            "a half turn needs an even width, got {w}"
        );
        Self {
            e2c: matches!(net, DepthNet::UniFuse(_)).then(|| Resampler::network_e2c(h, w, device)),
            weights: Tensor::from_data(TensorData::new(direct_weights(w), [1, 1, 1, w]), device),
            width: w,
        }
    }

    /// The blended prediction `[b, 1, h, w]` of the normalised panoramas `equi`, given the
    /// direct pass's prediction `direct` of them.
    pub fn blend(&self, net: &DepthNet, equi: Tensor<4>, direct: Tensor<4>) -> Tensor<4> {
        let half = self.width / 2;
        let turned_in = equi.roll_dim(half as i64, 3);
        let turned = match &self.e2c {
            Some(e2c) => net.forward(turned_in.clone(), e2c.forward(turned_in)),
            None => net.forward_equi(turned_in),
        };
        let back = turned.roll_dim(half as i64, 3);
        let w = self.weights.clone();
        direct * w.clone() + back * (w.neg() + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_favour_the_pass_whose_seam_is_far() {
        let w = direct_weights(8);
        // Column centres at lon = ±157.5°, ±112.5°, ±67.5°, ±22.5°: cos²(lon/2).
        let want = [78.75f64, 56.25, 33.75, 11.25].map(|d| d.to_radians().cos().powi(2) as f32);
        for (got, want) in w.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!(w[0] < 0.05 && w[3] > 0.95, "{w:?}");
        // Symmetric about the centre, and the turned pass's weights are the same turned.
        for c in 0..8 {
            assert!((w[c] - w[7 - c]).abs() < 1e-6);
            assert!((1.0 - w[c] - w[(c + 4) % 8]).abs() < 1e-6, "column {c}");
        }
    }
}
