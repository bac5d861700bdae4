//! A fixed sparse linear map from one image grid to another, per channel plane: each output
//! pixel is a weighted sum of `taps` input pixels (bilinear C2E/E2C). Planes are independent, so
//! forward (gather) and backward (scatter-add into the plane's own gradient) run one plane per
//! task with no transposes and no races.

use rayon::prelude::*;

/// `y[plane][p] = Σₜ weight[p·taps + t] · x[plane][index[p·taps + t]]` for `planes` planes of
/// `src` input and `index.len() / taps` output pixels.
pub fn forward(x: &[f32], src: usize, index: &[i64], weight: &[f32], taps: usize) -> Vec<f32> {
    let dst = index.len() / taps;
    let planes = x.len() / src;
    let mut y = vec![0.0; planes * dst];
    y.par_chunks_mut(dst)
        .zip(x.par_chunks(src))
        .for_each(|(y, x)| {
            for ((y, idx), w) in y
                .iter_mut()
                .zip(index.chunks_exact(taps))
                .zip(weight.chunks_exact(taps))
            {
                *y = idx.iter().zip(w).map(|(&i, &w)| w * x[i as usize]).sum();
            }
        });
    y
}

/// The input gradient of [`forward`]: `dx[plane][index[p·taps + t]] += weight[…] · dy[plane][p]`.
pub fn backward(dy: &[f32], src: usize, index: &[i64], weight: &[f32], taps: usize) -> Vec<f32> {
    let dst = index.len() / taps;
    let planes = dy.len() / dst;
    let mut dx = vec![0.0; planes * src];
    dx.par_chunks_mut(src)
        .zip(dy.par_chunks(dst))
        .for_each(|(dx, dy)| {
            for ((&g, idx), w) in dy
                .iter()
                .zip(index.chunks_exact(taps))
                .zip(weight.chunks_exact(taps))
            {
                for (&i, &w) in idx.iter().zip(w) {
                    dx[i as usize] += w * g;
                }
            }
        });
    dx
}
