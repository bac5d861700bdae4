//! On-device resampling: a [`SampleMap`] uploaded once as constant tensors and applied to batches
//! of images or feature maps on any Burn device, differentiably (gradients flow to the input).
//!
//! The network's C2E (`Resampler::c2e`, one per feature level) and the data pipeline's GPU-side
//! E2C (`Resampler::e2c`) are the same mechanism: gather `taps` source pixels per destination
//! pixel and sum them with the map's weights.

use burn::prelude::*;

use crate::map::{Interp, SampleMap};

/// A resampling map on a device. Its tensors are constants: not parameters, never saved, rebuilt
/// from the sizes by the constructors.
#[derive(Module, Debug)]
pub struct Resampler {
    /// Flat source pixel of each tap, `[dst_h · dst_w · taps]`.
    index: Tensor<1, Int>,
    /// Tap weights, `[1, dst_h · dst_w, taps, 1]`.
    weight: Tensor<4>,
    src_height: usize,
    src_width: usize,
    dst_height: usize,
    dst_width: usize,
}

impl Resampler {
    /// Upload `map` to `device`.
    pub fn new(map: &SampleMap, device: &Device) -> Self {
        let n = map.dst_height * map.dst_width;
        let index: Vec<i64> = map.index.iter().map(|&i| i as i64).collect();
        Self {
            index: Tensor::from_data(TensorData::new(index, [n * map.taps]), device),
            weight: Tensor::from_data(
                TensorData::new(map.weight.clone(), [1, n, map.taps, 1]),
                device,
            ),
            src_height: map.src_height,
            src_width: map.src_width,
            dst_height: map.dst_height,
            dst_width: map.dst_width,
        }
    }

    /// Cube strip `[b, c, n, 6n]` (faces F R B L U D) → ERP `[b, c, erp_h, erp_w]`, the
    /// reference's `Cube2Equirec` (UniFuse `networks/layers.py`): bilinear inside the face chosen
    /// per pixel.
    pub fn c2e(face_size: usize, erp_h: usize, erp_w: usize, device: &Device) -> Self {
        Self::new(
            &SampleMap::c2e(face_size, erp_h, erp_w, Interp::Bilinear),
            device,
        )
    }

    /// ERP `[b, c, erp_h, erp_w]` → cube strip `[b, c, n, 6n]`, the reference's `Equirec2Cube`
    /// (UniFuse `datasets/util.py::Equirec2Cube`) in float.
    pub fn e2c(
        erp_h: usize,
        erp_w: usize,
        face_size: usize,
        interp: Interp,
        device: &Device,
    ) -> Self {
        Self::new(&SampleMap::e2c(erp_h, erp_w, face_size, interp), device)
    }

    /// [`SampleMap::network_e2c`] on `device`.
    pub fn network_e2c(erp_h: usize, erp_w: usize, device: &Device) -> Self {
        Self::new(&SampleMap::network_e2c(erp_h, erp_w), device)
    }

    /// The `[height, width]` this resampler reads.
    pub fn src_size(&self) -> [usize; 2] {
        [self.src_height, self.src_width]
    }

    /// Resample a batch.
    ///
    /// # Shapes
    /// - input: `[batch, channels, src_h, src_w]`
    /// - output: `[batch, channels, dst_h, dst_w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [_, _, h, w] = x.dims();
        assert_eq!(
            [h, w],
            self.src_size(),
            "resampler built for a {}×{} input got {h}×{w}",
            self.src_height,
            self.src_width
        );
        pano_kernels::resample(
            x,
            self.index.clone(),
            self.weight.clone(),
            [self.dst_height, self.dst_width],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    fn to_tensor(img: &Image, device: &Device) -> Tensor<4> {
        // HWC → [1, c, h, w]
        Tensor::<3>::from_data(
            TensorData::new(img.data.clone(), [img.height, img.width, img.channels]),
            device,
        )
        .permute([2, 0, 1])
        .unsqueeze()
    }

    #[test]
    fn device_c2e_equals_cpu_map() {
        let device = Device::flex();
        let (n, h, w) = (4, 8, 16);
        let mut strip = Image::zeros(n, 6 * n, 2);
        for (k, v) in strip.data.iter_mut().enumerate() {
            *v = ((k * 37) % 101) as f32 / 10.0;
        }
        let cpu = SampleMap::c2e(n, h, w, Interp::Bilinear).apply(&strip);
        let gpu = Resampler::c2e(n, h, w, &device).forward(to_tensor(&strip, &device));
        assert_eq!(gpu.dims(), [1, 2, h, w]);
        let want = TensorData::new(cpu.data, [1, h, w, 2]);
        gpu.permute([0, 2, 3, 1])
            .into_data()
            .assert_approx_eq::<f32>(&want, burn::tensor::Tolerance::absolute(1e-5));
    }

    #[test]
    #[should_panic = "resampler built for a 4×24 input got 4×20"]
    fn wrong_input_size_is_refused() {
        let device = Device::flex();
        Resampler::c2e(4, 8, 16, &device).forward(Tensor::zeros([1, 1, 4, 20], &device));
    }

    /// Central finite differences of `sum(c2e(x) · r)` for a fixed random `r` against the
    /// autodiff gradient with respect to the cube features `x`.
    #[test]
    fn c2e_gradient_matches_finite_differences() {
        let device = Device::flex().autodiff();
        device.seed(7);
        let (n, h, w) = (3, 8, 16);
        let c2e = Resampler::c2e(n, h, w, &device);
        let x0 = Tensor::<4>::random(
            [1, 2, n, 6 * n],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        let r = Tensor::<4>::random(
            [1, 2, h, w],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        let x = x0.clone().require_grad();
        let loss = (c2e.forward(x.clone()) * r.clone()).sum();
        let grads = loss.backward();
        let grad = x.grad(&grads).expect("gradient reaches the cube features");
        let grad = grad.into_data().try_to_vec::<f32>().unwrap();
        let base = x0.clone().inner().into_data().try_to_vec::<f32>().unwrap();
        let plain = device.clone().without_autodiff();
        let c2e_plain = Resampler::c2e(n, h, w, &plain);
        let r_plain = r.inner();
        let f = |v: &[f32]| {
            let t = Tensor::<4>::from_data(TensorData::new(v.to_vec(), [1, 2, n, 6 * n]), &plain);
            (c2e_plain.forward(t) * r_plain.clone())
                .sum()
                .into_scalar::<f32>() as f64
        };
        let eps = 1e-2;
        for k in (0..base.len()).step_by(5) {
            let mut plus = base.clone();
            plus[k] += eps;
            let mut minus = base.clone();
            minus[k] -= eps;
            let fd = (f(&plus) - f(&minus)) / (2.0 * eps as f64);
            assert!(
                (fd - grad[k] as f64).abs() < 2e-3,
                "element {k}: fd {fd} vs autodiff {}",
                grad[k]
            );
        }
        assert!(
            grad.iter().any(|g| g.abs() > 1e-3),
            "gradient is not all zero"
        );
    }
}
