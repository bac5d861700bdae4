//! Output buffers cleared piece by piece by the threads that then write them.

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// A vector of `len` floats made by `write(start, piece)` on consecutive pieces of `chunk`
/// floats (the last one shorter), in parallel: each piece is cleared to zero just before its
/// `write`, by the same thread, so the clearing happens in cache rather than as a pass of its own
/// over the whole buffer (that pass, [`crate::zeroed`], cost about a twentieth of a forward pass
/// in `perf`). `write` runs under `pulp`'s run-time choice of instruction set (AVX-512 where the
/// CPU has it), so the compiler may vectorise its loops wider than the baseline x86-64 build
/// (the BatchNorm row of `cargo xtask bench compare` went from 39–41 to 36.5–38.5 ms).
pub(crate) fn filled(
    len: usize,
    chunk: usize,
    write: impl Fn(usize, &mut [f32]) + Sync,
) -> Vec<f32> {
    assert!(chunk > 0, "pieces of at least one float");
    let arch = pulp::Arch::new();
    let mut v: Vec<f32> = Vec::with_capacity(len);
    v.spare_capacity_mut()[..len]
        .par_chunks_mut(chunk)
        .enumerate()
        .for_each(|(i, piece)| {
            piece.fill(MaybeUninit::new(0.0));
            // SAFETY: every element of `piece` was initialised on the line above, and
            // `MaybeUninit<f32>` has the layout of `f32`.
            let piece = unsafe { &mut *(piece as *mut [MaybeUninit<f32>] as *mut [f32]) };
            arch.dispatch(|| write(i * chunk, piece));
        });
    // SAFETY: the pieces cover `0..len` and each was initialised above; the capacity is `len`.
    unsafe { v.set_len(len) };
    v
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_piece_is_written_where_it_starts() {
        let v = super::filled(10, 4, |start, piece| {
            for (k, x) in piece.iter_mut().enumerate() {
                *x = (start + k) as f32;
            }
        });
        assert_eq!(v, (0..10).map(|i| i as f32).collect::<Vec<_>>());
        // a piece left alone reads as zeros
        assert_eq!(super::filled(5, 2, |_, _| {}), [0.0; 5]);
        assert!(super::filled(0, 3, |_, _| panic!("no piece")).is_empty());
    }
}
