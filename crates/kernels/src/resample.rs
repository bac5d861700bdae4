//! A fixed sparse linear map from one image grid to another, per channel plane: each output
//! pixel is a weighted sum of `taps` input pixels (bilinear C2E/E2C). Planes are independent, so
//! forward (gather) and backward (scatter-add into the plane's own gradient) run one plane per
//! task with no transposes and no races.

use rayon::prelude::*;

/// An index of the map as a position (maps are built by the geometry crate, never negative).
#[inline(always)]
fn at<I: Into<i64>>(i: I) -> usize {
    i.into() as usize
}

/// `y[plane][p] = Σₜ weight[p·taps + t] · x[plane][index[p·taps + t]]` for the planes of
/// `src` input and `index.len() / taps` output pixels.
pub fn forward<I: Copy + Into<i64> + Sync>(
    x: &[f32],
    src: usize,
    index: &[I],
    weight: &[f32],
    taps: usize,
) -> Vec<f32> {
    let dst = index.len() / taps;
    let planes = x.len() / src;
    let mut y = crate::zeroed(planes * dst);
    y.par_chunks_mut(dst)
        .zip(x.par_chunks(src))
        .for_each(|(y, x)| {
            for ((y, idx), w) in y
                .iter_mut()
                .zip(index.chunks_exact(taps))
                .zip(weight.chunks_exact(taps))
            {
                *y = idx.iter().zip(w).map(|(&i, &w)| w * x[at(i)]).sum();
            }
        });
    y
}

/// The input gradient of [`forward`]: `dx[plane][index[p·taps + t]] += weight[…] · dy[plane][p]`.
pub fn backward<I: Copy + Into<i64> + Sync>(
    dy: &[f32],
    src: usize,
    index: &[I],
    weight: &[f32],
    taps: usize,
) -> Vec<f32> {
    let dst = index.len() / taps;
    let planes = dy.len() / dst;
    let mut dx = crate::zeroed(planes * src);
    dx.par_chunks_mut(src)
        .zip(dy.par_chunks(dst))
        .for_each(|(dx, dy)| {
            for ((&g, idx), w) in dy
                .iter()
                .zip(index.chunks_exact(taps))
                .zip(weight.chunks_exact(taps))
            {
                for (&i, &w) in idx.iter().zip(w) {
                    dx[at(i)] += w * g;
                }
            }
        });
    dx
}
