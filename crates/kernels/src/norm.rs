//! BatchNorm over NCHW `f32` slices in two passes each way: per-channel statistics, then one
//! fused scale-and-shift (and ReLU, where the network applies one next); backward, per-channel
//! sums of `dy` and `dy·x̂`, then one pass for `dx`.

use rayon::prelude::*;

use crate::relu::relu;

/// Elements per block of [`pair_sums`], summed in float32 before joining the float64 total.
const BLOCK: usize = 256;
/// Independent float32 partial sums in a block: vector lanes, and no chain of dependent adds.
const LANES: usize = 16;

/// `(Σ f(a, b).0, Σ f(a, b).1)` over the pairs of `a` and `b`, in float64 across blocks of
/// [`BLOCK`], each summed in [`LANES`] float32 partials (vectorised; a strict float64 chain runs
/// at one add per 4 cycles).
fn pair_sums(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> (f32, f32)) -> (f64, f64) {
    let mut total = (0.0f64, 0.0f64);
    for (a, b) in a.chunks(BLOCK).zip(b.chunks(BLOCK)) {
        let (mut s, mut t) = ([0.0f32; LANES], [0.0f32; LANES]);
        for (a, b) in a.chunks(LANES).zip(b.chunks(LANES)) {
            for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
                let (u, v) = f(x, y);
                s[i] += u;
                t[i] += v;
            }
        }
        total.0 += s.iter().map(|&v| f64::from(v)).sum::<f64>();
        total.1 += t.iter().map(|&v| f64::from(v)).sum::<f64>();
    }
    total
}

/// Per-channel mean and biased variance of `x` (`[batch, channels, pixels]`), accumulated in
/// `f64` across blocks: `[mean_0 … mean_c, var_0 … var_c]`.
pub fn channel_stats(x: &[f32], batch: usize, channels: usize) -> Vec<f32> {
    let pixels = x.len() / (batch * channels).max(1);
    let count = (batch * pixels) as f64;
    let sums: Vec<(f64, f64)> = (0..channels)
        .into_par_iter()
        .map(|c| {
            (0..batch).fold((0.0, 0.0), |(s, q), n| {
                let plane = &x[(n * channels + c) * pixels..][..pixels];
                let (ps, pq) = pair_sums(plane, plane, |v, _| (v, v * v));
                (s + ps, q + pq)
            })
        })
        .collect();
    let mean = sums.iter().map(|&(s, _)| (s / count) as f32);
    let var = sums.iter().map(|&(s, q)| {
        let m = s / count;
        (q / count - m * m).max(0.0) as f32
    });
    mean.chain(var).collect()
}

/// The per-channel affine map `y = a·x + b` of BatchNorm with statistics `stats` (as
/// [`channel_stats`] lays them out).
fn affine(gamma: &[f32], beta: &[f32], stats: &[f32], epsilon: f64) -> (Vec<f32>, Vec<f32>) {
    let channels = gamma.len();
    (0..channels)
        .map(|c| {
            let inv_std = 1.0 / (f64::from(stats[channels + c]) + epsilon).sqrt();
            let a = f64::from(gamma[c]) * inv_std;
            (
                a as f32,
                (f64::from(beta[c]) - f64::from(stats[c]) * a) as f32,
            )
        })
        .unzip()
}

/// `y = γ·(x − mean)/√(var + ε) + β` per channel, then `max(y, 0)` with `relu`.
pub fn forward(
    x: &[f32],
    batch: usize,
    gamma: &[f32],
    beta: &[f32],
    stats: &[f32],
    epsilon: f64,
    relu_after: bool,
) -> Vec<f32> {
    let channels = gamma.len();
    let (a, b) = affine(gamma, beta, stats, epsilon);
    let pixels = (x.len() / (batch * channels).max(1)).max(1);
    crate::raw::filled(x.len(), pixels, |start, y| {
        let (i, x) = (start / pixels, &x[start..]);
        let (a, b) = (a[i % channels], b[i % channels]);
        if relu_after {
            y.iter_mut().zip(x).for_each(|(y, &x)| *y = relu(a * x + b));
        } else {
            y.iter_mut().zip(x).for_each(|(y, &x)| *y = a * x + b);
        }
    })
}

/// Gradients of [`forward`]: `(dx, dγ, dβ)`. With `batch_stats` the statistics are those of `x`
/// itself (training), and `dx` carries their dependence on `x`; otherwise they are constants
/// (running statistics). `relu_beta` is β where the forward pass applied ReLU: the output is
/// recomputed from `x` exactly as [`forward`] does, and `dy` passes only where it is not ≤ 0
/// (Burn's `relu` backward).
#[allow(clippy::too_many_arguments)]
pub fn backward(
    x: &[f32],
    batch: usize,
    gamma: &[f32],
    stats: &[f32],
    epsilon: f64,
    batch_stats: bool,
    relu_beta: Option<&[f32]>,
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let channels = gamma.len();
    // Per channel, the forward map `y = a·x + b` whose sign gates `dy` (ReLU), if any.
    let gate: Option<(Vec<f32>, Vec<f32>)> =
        relu_beta.map(|beta| affine(gamma, beta, stats, epsilon));
    let gate = |c: usize| gate.as_ref().map(|(a, b)| (a[c], b[c]));
    let gated = |ab: Option<(f32, f32)>, x: f32, g: f32| match ab {
        Some((a, b)) if a * x + b <= 0.0 => 0.0,
        _ => g,
    };
    let pixels = (x.len() / (batch * channels).max(1)).max(1);
    let count = (batch * pixels) as f64;
    let inv_std: Vec<f64> = (0..channels)
        .map(|c| 1.0 / (f64::from(stats[channels + c]) + epsilon).sqrt())
        .collect();
    // Σ dy and Σ dy·x̂ per channel.
    let sums: Vec<(f64, f64)> = (0..channels)
        .into_par_iter()
        .map(|c| {
            let (mean, inv, ab) = (stats[c], inv_std[c] as f32, gate(c));
            (0..batch).fold((0.0, 0.0), |(s, t), n| {
                let at = (n * channels + c) * pixels;
                let (xp, gp) = (&x[at..][..pixels], &dy[at..][..pixels]);
                let (ps, pt) = pair_sums(xp, gp, |x, g| {
                    let g = gated(ab, x, g);
                    (g, g * (x - mean) * inv)
                });
                (s + ps, t + pt)
            })
        })
        .collect();
    let dx = crate::raw::filled(x.len(), pixels, |start, dx| {
        let (x, dy) = (&x[start..][..dx.len()], &dy[start..][..dx.len()]);
        let c = (start / pixels) % channels;
        let ab = gate(c);
        let scale = (f64::from(gamma[c]) * inv_std[c]) as f32;
        if !batch_stats {
            for ((d, &x), &g) in dx.iter_mut().zip(x).zip(dy) {
                *d = scale * gated(ab, x, g);
            }
            return;
        }
        let (mean, inv) = (stats[c], inv_std[c] as f32);
        let mean_dy = (sums[c].0 / count) as f32;
        let mean_dy_xhat = (sums[c].1 / count) as f32;
        for ((d, &x), &g) in dx.iter_mut().zip(x).zip(dy) {
            let xhat = (x - mean) * inv;
            *d = scale * (gated(ab, x, g) - mean_dy - xhat * mean_dy_xhat);
        }
    });
    let dgamma = sums.iter().map(|&(_, t)| t as f32).collect();
    let dbeta = sums.iter().map(|&(s, _)| s as f32).collect();
    (dx, dgamma, dbeta)
}
