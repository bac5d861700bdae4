//! Two `[batch, ·, h, w]` tensors joined along the channel axis, and the joined gradient split
//! back: per sample, `a`'s block of `ca·h·w` floats then `b`'s, copied in parallel pieces.

use rayon::prelude::*;

/// Copy every `(destination, source)` pair, [`crate::CHUNK`] floats per task.
fn copy_pieces<'a>(pairs: impl IntoIterator<Item = (&'a mut [f32], &'a [f32])>) {
    let pieces: Vec<_> = pairs
        .into_iter()
        .flat_map(|(dst, src)| dst.chunks_mut(crate::CHUNK).zip(src.chunks(crate::CHUNK)))
        .collect();
    pieces
        .into_par_iter()
        .for_each(|(dst, src)| dst.copy_from_slice(src));
}

/// `[batch, ca + cb, …]` from `a` `[batch, ca, …]` and `b` `[batch, cb, …]`.
pub fn forward(a: &[f32], b: &[f32], batch: usize) -> Vec<f32> {
    let (sa, sb) = (a.len() / batch, b.len() / batch);
    assert!(
        sa > 0 && sb > 0 && sa * batch == a.len() && sb * batch == b.len(),
        "cat: two non-empty tensors of {batch} samples"
    );
    let mut out = crate::zeroed(a.len() + b.len());
    copy_pieces(
        out.chunks_mut(sa + sb)
            .zip(a.chunks(sa).zip(b.chunks(sb)))
            .flat_map(|(out, (a, b))| {
                let (oa, ob) = out.split_at_mut(sa);
                [(oa, a), (ob, b)]
            }),
    );
    out
}

/// The gradients of [`forward`]'s `a` and `b` from the output gradient `dy`, where `a` has `sa`
/// floats per sample.
pub fn backward(dy: &[f32], batch: usize, sa: usize) -> (Vec<f32>, Vec<f32>) {
    let s = dy.len() / batch;
    assert!(
        0 < sa && sa < s && s * batch == dy.len(),
        "cat backward: a split inside each of the {batch} samples"
    );
    let (mut da, mut db) = (crate::zeroed(batch * sa), crate::zeroed(batch * (s - sa)));
    copy_pieces(
        da.chunks_mut(sa)
            .zip(db.chunks_mut(s - sa))
            .zip(dy.chunks(s))
            .flat_map(|((da, db), dy)| {
                let (ya, yb) = dy.split_at(sa);
                [(da, ya), (db, yb)]
            }),
    );
    (da, db)
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_sample_holds_a_then_b_and_the_gradient_splits_back() {
        // two samples: a has 2 floats each, b has 3
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0];
        let y = super::forward(&a, &b, 2);
        assert_eq!(y, [1.0, 2.0, 10.0, 11.0, 12.0, 3.0, 4.0, 13.0, 14.0, 15.0]);
        let (da, db) = super::backward(&y, 2, 2);
        assert_eq!((da.as_slice(), db.as_slice()), (&a[..], &b[..]));
    }
}
