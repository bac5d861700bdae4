//! A safe, bounds-checked front for the `gemm` crate's matrix multiply (the kernels burn-flex
//! uses): the only module of the workspace with `unsafe`.

#![allow(unsafe_code)]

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
    let parallelism = if threaded {
        Parallelism::Rayon(0)
    } else {
        Parallelism::None
    };
    // SAFETY: every element the product reads or writes lies inside its slice (the `fits`
    // checks above, with non-negative strides); `dst` is an exclusive borrow, so it overlaps
    // neither input, and no two of its elements alias (`injective`), so the threaded kernel's
    // concurrent writes are disjoint. Strides fit `isize` because each view fits its slice.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr(),
            dst.col_stride as isize,
            dst.row_stride as isize,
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
