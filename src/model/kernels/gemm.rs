//! One safe wrapper over the `gemm` crate's matrix product, for the CPU
//! kernels: slices with strides, every index checked before the unsafe call.
use super::flex_data::Real;

/// A read-only matrix view: `rows` x `cols`, element (i, j) at
/// `data[i * row_stride + j * col_stride]`.
#[derive(Debug, Clone, Copy)]
pub struct View<'a, T> {
    /// The elements.
    pub data: &'a [T],
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Distance between rows.
    pub row_stride: usize,
    /// Distance between columns.
    pub col_stride: usize,
}

impl<'a, T> View<'a, T> {
    /// A row-major `rows` x `cols` matrix.
    pub fn rows(data: &'a [T], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose (no copy).
    pub fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
        }
    }

    fn check(&self, what: &str) {
        if self.rows > 0 && self.cols > 0 {
            let last = (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride;
            assert!(
                last < self.data.len(),
                "gemm: {what} view {}x{} (strides {}, {}) overruns its {} elements",
                self.rows,
                self.cols,
                self.row_stride,
                self.col_stride,
                self.data.len()
            );
        }
    }
}

/// A writable matrix view with unit column stride: element (i, j) at
/// `data[i * row_stride + j]` (rows and columns from the product).
#[derive(Debug)]
pub struct ViewMut<'a, T> {
    /// The elements.
    pub data: &'a mut [T],
    /// Distance between rows.
    pub row_stride: usize,
}

/// dst [m, n] (row-major) = dst (when `accumulate`, else 0) + a [m, k] b [k, n].
/// `parallel` lets gemm split the product over rayon's threads; inside a
/// parallel loop over images pass false.
pub fn matmul<T: Real>(
    dst: &mut [T],
    a: View<'_, T>,
    b: View<'_, T>,
    accumulate: bool,
    parallel: bool,
) {
    let n = b.cols;
    matmul_into(
        &mut ViewMut {
            data: dst,
            row_stride: n,
        },
        a,
        b,
        accumulate,
        parallel,
    );
}

/// [`matmul`] into a strided destination: dst [m, n] = (dst) + a b.
pub fn matmul_into<T: Real>(
    dst: &mut ViewMut<'_, T>,
    a: View<'_, T>,
    b: View<'_, T>,
    accumulate: bool,
    parallel: bool,
) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let rs = dst.row_stride;
    let dst = &mut *dst.data;
    assert_eq!(b.rows, k, "gemm: a is {m}x{k}, b is {}x{n}", b.rows);
    assert!(
        n <= rs && (m == 0 || n == 0 || (m - 1) * rs + n <= dst.len()),
        "gemm: dst of {} elements, row stride {rs}, cannot hold {m}x{n}",
        dst.len()
    );
    a.check("a");
    b.check("b");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for row in dst.chunks_mut(rs).take(m) {
                row[..n].fill(T::zero());
            }
        }
        return;
    }
    let par = if parallel {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: every index the product reads or writes lies inside the
    // slices (checked above: the views' last elements and dst's last row), the
    // slices do not alias (dst is borrowed mutably), and T is f32 or f64,
    // which gemm dispatches on.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            rs as isize,
            accumulate,
            a.data.as_ptr(),
            a.col_stride as isize,
            a.row_stride as isize,
            b.data.as_ptr(),
            b.col_stride as isize,
            b.row_stride as isize,
            T::one(),
            T::one(),
            false,
            false,
            false,
            par,
        );
    }
}
