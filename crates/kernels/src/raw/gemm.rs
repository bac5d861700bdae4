//! A safe, bounds-checked front for the `gemm` crate's matrix multiply (the kernels burn-flex
//! uses).

use std::marker::PhantomData;
use std::ops::Range;

use gemm::Parallelism;

/// A read-only strided matrix view: element `(i, j)` is `data[i·row_stride + j·col_stride]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mat<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

/// A writable strided matrix view, laid out as [`Mat`].
#[derive(Debug)]
pub(crate) struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

/// Whether `rows × cols` elements at these strides fit in `len` values.
fn fits(len: usize, rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> bool {
    rows == 0 || cols == 0 || (rows - 1) * row_stride + (cols - 1) * col_stride < len
}

/// Whether no two elements of the view share a memory location (one stride spans the whole
/// other dimension), so that writes through it cannot race.
fn injective(rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> bool {
    rows <= 1 && (cols <= 1 || col_stride > 0)
        || cols <= 1 && row_stride > 0
        || (col_stride > 0 && row_stride >= cols * col_stride)
        || (row_stride > 0 && col_stride >= rows * row_stride)
}

/// `dst ← lhs · rhs`, or `dst ← dst + lhs · rhs` with `accumulate`. `threaded` lets `gemm` split
/// the product over the rayon pool (for products too large for one core that no caller splits).
///
/// # Panics
/// On mismatched dimensions or a view that does not fit its slice: programmer errors.
pub(crate) fn matmul(
    dst: MatMut<'_>,
    accumulate: bool,
    lhs: Mat<'_>,
    rhs: Mat<'_>,
    threaded: bool,
) {
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    assert!(
        lhs.rows == m && rhs.rows == k && rhs.cols == n,
        "matmul of [{m}, {n}] = [{}, {}] · [{}, {}]",
        lhs.rows,
        lhs.cols,
        rhs.rows,
        rhs.cols
    );
    assert!(
        fits(dst.data.len(), m, n, dst.row_stride, dst.col_stride),
        "dst view out of bounds"
    );
    assert!(
        injective(m, n, dst.row_stride, dst.col_stride),
        "dst view aliases itself"
    );
    assert!(
        fits(lhs.data.len(), m, k, lhs.row_stride, lhs.col_stride),
        "lhs view out of bounds"
    );
    assert!(
        fits(rhs.data.len(), k, n, rhs.row_stride, rhs.col_stride),
        "rhs view out of bounds"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                for j in 0..n {
                    dst.data[i * dst.row_stride + j * dst.col_stride] = 0.0;
                }
            }
        }
        return;
    }
    // SAFETY: `dst` is an exclusive borrow whose `m × n` view fits it (`fits`) and never names
    // one element twice (`injective`); it overlaps neither input, being a `&mut`.
    unsafe {
        product(
            dst.data.as_mut_ptr(),
            [m, n],
            [dst.row_stride, dst.col_stride],
            accumulate,
            lhs,
            rhs,
            threaded,
        )
    }
}

/// `dst ← lhs · rhs` (or `dst + lhs · rhs` with `accumulate`) through `gemm`, `dst` given by its
/// first element and `[row, column]` strides; `m`, `n` and `k` are all non-zero and the inputs'
/// views fit their slices (checked by the callers).
///
/// # Safety
/// `dst` must address `size[0] × size[1]` elements at `strides`, all distinct, valid for writes
/// and used by nothing else for the duration of the call.
unsafe fn product(
    dst: *mut f32,
    size: [usize; 2],
    strides: [usize; 2],
    accumulate: bool,
    lhs: Mat<'_>,
    rhs: Mat<'_>,
    threaded: bool,
) {
    let parallelism = if threaded {
        Parallelism::Rayon(0)
    } else {
        Parallelism::None
    };
    // SAFETY: the caller vouches for `dst`; the inputs are read inside their slices (the callers'
    // `fits` checks, non-negative strides), and strides fit `isize` because each view fits its
    // slice.
    unsafe {
        gemm::gemm(
            size[0],
            size[1],
            lhs.cols,
            dst,
            strides[1] as isize,
            strides[0] as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// A block of columns of a row-major matrix, written by one thread while other threads write
/// the other blocks of the same matrix (see [`split_columns`]).
#[derive(Debug)]
pub(crate) struct ColumnBlock<'a> {
    /// The block's first element, `(0, columns.start)` of the matrix.
    ptr: *mut f32,
    rows: usize,
    cols: usize,
    row_stride: usize,
    _borrow: PhantomData<&'a mut [f32]>,
}

// SAFETY: a block is an exclusive borrow of elements no other block holds (`split_columns`), so
// it may move to another thread like the `&mut [f32]` it stands for.
unsafe impl Send for ColumnBlock<'_> {}

/// Split the row-major `rows × width` matrix `data` into the column blocks `blocks`, which
/// must be sorted, disjoint and inside `0..width`.
pub(crate) fn split_columns<'a>(
    data: &'a mut [f32],
    rows: usize,
    width: usize,
    blocks: &[Range<usize>],
) -> Vec<ColumnBlock<'a>> {
    assert!(
        data.len() >= rows * width,
        "a {rows}×{width} matrix in {} values",
        data.len()
    );
    let mut end = 0;
    for b in blocks {
        assert!(
            b.start >= end && b.start <= b.end && b.end <= width,
            "column blocks overlap or leave the matrix"
        );
        end = b.end;
    }
    let base = data.as_mut_ptr();
    blocks
        .iter()
        .map(|b| ColumnBlock {
            // SAFETY: `b.start ≤ width ≤ data.len()` (checked above), so the offset stays
            // inside the allocation (or one past its end for an empty block).
            ptr: unsafe { base.add(b.start.min(data.len())) },
            rows,
            cols: b.len(),
            row_stride: width,
            _borrow: PhantomData,
        })
        .collect()
}

impl ColumnBlock<'_> {
    /// Row `r` of the block.
    pub(crate) fn row(&mut self, r: usize) -> &mut [f32] {
        assert!(r < self.rows, "row {r} of {}", self.rows);
        // SAFETY: the row's `cols` elements lie inside the matrix (`split_columns` checked the
        // block against its width and the matrix against the slice) and belong to this block
        // alone; `&mut self` keeps the returned slice unique.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r * self.row_stride), self.cols) }
    }

    /// `block ← lhs · rhs`, or `block ← block + lhs · rhs` with `accumulate`, as [`matmul`].
    pub(crate) fn matmul(&mut self, accumulate: bool, lhs: Mat<'_>, rhs: Mat<'_>, threaded: bool) {
        let (m, n, k) = (self.rows, self.cols, lhs.cols);
        assert!(
            lhs.rows == m && rhs.rows == k && rhs.cols == n,
            "block product dimensions"
        );
        assert!(
            fits(lhs.data.len(), m, k, lhs.row_stride, lhs.col_stride),
            "lhs view out of bounds"
        );
        assert!(
            fits(rhs.data.len(), k, n, rhs.row_stride, rhs.col_stride),
            "rhs view out of bounds"
        );
        if m == 0 || n == 0 || k == 0 {
            if !accumulate {
                (0..m).for_each(|r| self.row(r).fill(0.0));
            }
            return;
        }
        // SAFETY: the block's elements are its own (`split_columns`), and rows of `cols ≤
        // row_stride` elements at distinct row offsets never name one element twice.
        unsafe {
            product(
                self.ptr,
                [m, n],
                [self.row_stride, 1],
                accumulate,
                lhs,
                rhs,
                threaded,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_product_matches_hand_values() {
        // [[1, 2, 3], [4, 5, 6]] · [[1, 0], [0, 1], [1, 1]] = [[4, 5], [10, 11]]
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let mut c = [100.0; 4];
        let lhs = Mat {
            data: &a,
            rows: 2,
            cols: 3,
            row_stride: 3,
            col_stride: 1,
        };
        let rhs = Mat {
            data: &b,
            rows: 3,
            cols: 2,
            row_stride: 2,
            col_stride: 1,
        };
        let dst = MatMut {
            data: &mut c,
            rows: 2,
            cols: 2,
            row_stride: 2,
            col_stride: 1,
        };
        matmul(dst, false, lhs, rhs, false);
        assert_eq!(c, [4.0, 5.0, 10.0, 11.0]);
        // accumulate, into a column-major destination
        let mut d = [1.0; 4];
        let dst = MatMut {
            data: &mut d,
            rows: 2,
            cols: 2,
            row_stride: 1,
            col_stride: 2,
        };
        matmul(dst, true, lhs, rhs, true);
        assert_eq!(d, [5.0, 11.0, 6.0, 12.0]);
    }

    #[test]
    fn column_blocks_write_their_own_columns() {
        // [[1, 2], [3, 4]] · [[1, 0, 2], [0, 1, 1]] = [[1, 2, 4], [3, 4, 10]], in blocks 0..1, 1..3
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [1.0, 0.0, 2.0, 0.0, 1.0, 1.0];
        let mut c = [0.0; 6];
        let mut blocks = split_columns(&mut c, 2, 3, &[0..1, 1..3]);
        let lhs = Mat {
            data: &a,
            rows: 2,
            cols: 2,
            row_stride: 2,
            col_stride: 1,
        };
        for (blk, cols) in blocks.iter_mut().zip([0..1usize, 1..3]) {
            let rhs = Mat {
                data: &b[cols.start..],
                rows: 2,
                cols: cols.len(),
                row_stride: 3,
                col_stride: 1,
            };
            blk.row(1).fill(100.0);
            blk.matmul(true, lhs, rhs, false);
        }
        assert_eq!(c, [1.0, 2.0, 4.0, 103.0, 104.0, 110.0]);
    }

    #[test]
    #[should_panic(expected = "overlap")]
    fn overlapping_column_blocks_are_refused() {
        let mut c = [0.0; 6];
        split_columns(&mut c, 2, 3, &[0..2, 1..3]);
    }

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn a_view_past_its_slice_is_refused() {
        let a = [0.0; 5];
        let lhs = Mat {
            data: &a,
            rows: 2,
            cols: 3,
            row_stride: 3,
            col_stride: 1,
        };
        let rhs = Mat {
            data: &a,
            rows: 3,
            cols: 1,
            row_stride: 1,
            col_stride: 1,
        };
        let mut c = [0.0; 2];
        let dst = MatMut {
            data: &mut c,
            rows: 2,
            cols: 1,
            row_stride: 1,
            col_stride: 1,
        };
        matmul(dst, false, lhs, rhs, false);
    }

    #[test]
    #[should_panic(expected = "aliases")]
    fn an_aliasing_destination_is_refused() {
        let a = [1.0; 4];
        let lhs = Mat {
            data: &a,
            rows: 2,
            cols: 2,
            row_stride: 2,
            col_stride: 1,
        };
        let mut c = [0.0; 4];
        let dst = MatMut {
            data: &mut c,
            rows: 2,
            cols: 2,
            row_stride: 1,
            col_stride: 1,
        };
        matmul(dst, false, lhs, lhs, false);
    }
}
