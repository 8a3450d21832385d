//! A bounds-checked matrix product over strided views of `f32` slices, on the `gemm` crate
//! flex itself multiplies with (same version, same kernels: AVX-512 under `x86-v4`).
//!
//! Why not `Flex::float_matmul`: it allocates its output and overwrites it. The shifted-tap
//! convolution ([`super::conv::taps`]) adds nine products into one cache-sized tile, reads its
//! operands through strided windows of one buffer and computes weight gradients straight
//! into a strided view of the weight's layout; `gemm::gemm` does all of that (strides of
//! either sign, `dst = dst + lhs·rhs`), but it is an `unsafe fn` over raw pointers. This
//! module is the compute seam's only `unsafe`: [`matmul`] checks that every element the product
//! reads or writes lies inside its slice, so the call is sound for any arguments.
#![allow(unsafe_code)]

use rayon::prelude::*;

/// Whether a product runs on the calling thread or on rayon's pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Threads {
    /// On the calling thread (the caller parallelises over tiles).
    One,
    /// On rayon's global pool.
    Pool,
    /// On rayon's global pool, one single-threaded product per block of the destination's
    /// columns (at least [`MIN_BLOCK_COLUMNS`] wide, one block per thread): each thread packs
    /// the left operand once and its own columns of the right one, with no synchronisation
    /// inside the product. For fc1's `[300, 12544] x [12544, 1024]` (2 threads, Zen 3 EPYC,
    /// 2026-12-22): 0.045 s (171 GFLOP/s) against 0.052 s (150) on the pool's own split, 0.048
    /// s split by rows.
    Columns,
}

/// The narrowest column block of [`Threads::Columns`].
pub(crate) const MIN_BLOCK_COLUMNS: usize = 128;

/// A `rows x cols` matrix whose element `(r, c)` is `data[offset + r·row_stride + c·col_stride]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View {
    /// First element.
    pub offset: usize,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Distance between rows.
    pub row_stride: usize,
    /// Distance between columns.
    pub col_stride: usize,
}

impl View {
    /// A row-major `rows x cols` matrix whose rows lie `row_stride` apart from `offset`.
    pub fn rows(offset: usize, rows: usize, cols: usize, row_stride: usize) -> Self {
        Self {
            offset,
            rows,
            cols,
            row_stride,
            col_stride: 1,
        }
    }

    /// This view transposed (no data moves).
    pub fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }

    /// One past the largest index the view touches (its offset when it is empty); `None`
    /// when that does not fit a `usize`.
    fn end(&self) -> Option<usize> {
        if self.rows == 0 || self.cols == 0 {
            return Some(self.offset);
        }
        let last_row = (self.rows - 1).checked_mul(self.row_stride)?;
        let last_col = (self.cols - 1).checked_mul(self.col_stride)?;
        self.offset
            .checked_add(last_row)?
            .checked_add(last_col)?
            .checked_add(1)
    }

    /// Whether the view lies inside a slice of `len` elements.
    fn within(&self, len: usize) -> bool {
        self.end().is_some_and(|end| end <= len)
    }
}

/// `dst = lhs · rhs` (or `dst += lhs · rhs` with `accumulate`), each operand a slice with the
/// [`View`] of it that takes part.
///
/// # Panics
/// If the shapes do not chain (`lhs: [m, k]`, `rhs: [k, n]`, `dst: [m, n]`), if a view
/// reaches past its slice, or if `dst`'s view maps two elements to one place (strides that
/// overlap would make the product's result depend on its order of writes).
pub(crate) fn matmul(
    (dst, d): (&mut [f32], View),
    (lhs, l): (&[f32], View),
    (rhs, r): (&[f32], View),
    accumulate: bool,
    threads: Threads,
) {
    let (m, k, n) = (l.rows, l.cols, r.cols);
    assert!(
        r.rows == k && d.rows == m && d.cols == n,
        "matmul: [{}, {}] = [{m}, {k}] x [{}, {n}] does not chain",
        d.rows,
        d.cols,
        r.rows
    );
    assert!(
        d.within(dst.len()) && l.within(lhs.len()) && r.within(rhs.len()),
        "matmul: a view reaches past its slice"
    );
    // Distinct (row, col) of dst must be distinct elements: one stride must exceed the whole
    // extent of the other axis.
    let distinct = m <= 1
        || n <= 1
        || (d.col_stride >= 1 && d.row_stride > (n - 1) * d.col_stride)
        || (d.row_stride >= 1 && d.col_stride > (m - 1) * d.row_stride);
    assert!(distinct, "matmul: the destination view overlaps itself");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                for j in 0..n {
                    dst[d.offset + i * d.row_stride + j * d.col_stride] = 0.0;
                }
            }
        }
        return;
    }
    let (alpha, beta) = (if accumulate { 1.0 } else { 0.0 }, 1.0);
    let product = |n: usize, dst: usize, rhs: usize, parallelism: gemm::Parallelism| {
        // SAFETY: every element gemm touches is (offset + i·row_stride + j·col_stride) for
        // i < rows, j < cols of its view, at most `end() - 1` (computed without overflow),
        // checked above to lie inside the slice the pointer comes from; a column block is
        // columns `j0..j0 + n` of its view, so inside it too. dst is exclusively borrowed and
        // its view does not overlap itself, so column blocks of it (on other threads) are
        // disjoint; the three slices are distinct borrows, so dst aliases neither operand.
        // With `read_dst = false` (not accumulating) gemm never reads dst.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                dst as *mut f32,
                d.col_stride as isize,
                d.row_stride as isize,
                accumulate,
                lhs.as_ptr().add(l.offset),
                l.col_stride as isize,
                l.row_stride as isize,
                rhs as *const f32,
                r.col_stride as isize,
                r.row_stride as isize,
                alpha,
                beta,
                false,
                false,
                false,
                parallelism,
            );
        }
    };
    // Addresses, not pointers, so that the column blocks can cross threads.
    let dst0 = dst[d.offset..].as_mut_ptr() as usize;
    let rhs0 = rhs[r.offset..].as_ptr() as usize;
    match threads {
        Threads::One => product(n, dst0, rhs0, gemm::Parallelism::None),
        Threads::Pool => product(n, dst0, rhs0, gemm::Parallelism::Rayon(0)),
        Threads::Columns => {
            let blocks = rayon::current_num_threads()
                .min(n.div_ceil(MIN_BLOCK_COLUMNS))
                .max(1);
            let width = n.div_ceil(blocks);
            let size = std::mem::size_of::<f32>();
            (0..n.div_ceil(width)).into_par_iter().for_each(|b| {
                let j0 = b * width;
                product(
                    width.min(n - j0),
                    dst0 + j0 * d.col_stride * size,
                    rhs0 + j0 * r.col_stride * size,
                    gemm::Parallelism::None,
                );
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The product by definition, for checking.
    fn naive(lhs: &[f32], l: View, rhs: &[f32], r: View) -> Vec<f32> {
        let mut out = vec![0.0f32; l.rows * r.cols];
        for i in 0..l.rows {
            for j in 0..r.cols {
                out[i * r.cols + j] = (0..l.cols)
                    .map(|p| {
                        lhs[l.offset + i * l.row_stride + p * l.col_stride]
                            * rhs[r.offset + p * r.row_stride + j * r.col_stride]
                    })
                    .sum();
            }
        }
        out
    }

    #[test]
    fn strided_views_and_accumulation_match_the_definition() {
        // Integer-valued data: every partial sum is exact, so the comparison is exact.
        let data = |n: usize, s: usize| -> Vec<f32> {
            (0..n).map(|v| ((v * s) % 9) as f32 - 4.0).collect()
        };
        let lhs = data(200, 7);
        let rhs = data(300, 5);
        // lhs: 5x6 from offset 3, rows 13 apart; rhs: a transposed window (6x7, columns 11 apart).
        let l = View::rows(3, 5, 6, 13);
        let r = View::rows(10, 7, 6, 11).t();
        let want = naive(&lhs, l, &rhs, r);
        for threads in [Threads::One, Threads::Pool, Threads::Columns] {
            // dst: a 5x7 window of a 9-wide buffer, prefilled.
            let mut dst = vec![1.0f32; 9 * 6];
            let d = View::rows(2, 5, 7, 9);
            matmul((&mut dst, d), (&lhs, l), (&rhs, r), true, threads);
            for i in 0..5 {
                for j in 0..7 {
                    assert_eq!(dst[2 + i * 9 + j], want[i * 7 + j] + 1.0, "({i}, {j})");
                }
            }
            // Outside the window nothing changed.
            assert_eq!(dst[0], 1.0);
            assert_eq!(dst[1], 1.0);
            assert_eq!(dst[2 + 7], 1.0);
            matmul((&mut dst, d), (&lhs, l), (&rhs, r), false, threads);
            assert_eq!(dst[2 + 9 + 3], want[7 + 3]);
            // A transposed destination (column-major) gives the same values.
            let mut dt = vec![0.0f32; 35];
            matmul(
                (&mut dt, View::rows(0, 7, 5, 5).t()),
                (&lhs, l),
                (&rhs, r),
                false,
                threads,
            );
            for i in 0..5 {
                for j in 0..7 {
                    assert_eq!(dt[j * 5 + i], want[i * 7 + j]);
                }
            }
        }
    }

    #[test]
    fn column_blocks_cover_every_column_once() {
        // Wide enough for several blocks of at least MIN_BLOCK_COLUMNS, with a ragged last
        // one; row-major and column-major destinations inside a larger buffer, on pools of
        // 1, 2, 3 and 16 threads. Integer-valued data: exact sums.
        let (m, k, n) = (5, 9, 3 * MIN_BLOCK_COLUMNS + 17);
        let lhs: Vec<f32> = (0..m * k).map(|v| ((v * 7) % 9) as f32 - 4.0).collect();
        let rhs: Vec<f32> = (0..k * n).map(|v| ((v * 5) % 7) as f32 - 3.0).collect();
        let (l, r) = (View::rows(0, m, k, k), View::rows(0, k, n, n));
        let want = naive(&lhs, l, &rhs, r);
        for threads in [1, 2, 3, 16] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                for (d, at) in [
                    (View::rows(1, m, n, n + 2), (n + 2, 1)),
                    (View::rows(0, n, m, m + 1).t(), (1, m + 1)),
                ] {
                    let mut dst = vec![0.5f32; (n + 2) * (m + 1)];
                    matmul((&mut dst, d), (&lhs, l), (&rhs, r), true, Threads::Columns);
                    let mut inside = vec![false; dst.len()];
                    for i in 0..m {
                        for j in 0..n {
                            let at = d.offset + i * at.0 + j * at.1;
                            inside[at] = true;
                            assert_eq!(
                                dst[at],
                                want[i * n + j] + 0.5,
                                "({i}, {j}), {threads} threads"
                            );
                        }
                    }
                    for (index, v) in dst.iter().enumerate() {
                        assert!(
                            inside[index] || *v == 0.5,
                            "{threads} threads: wrote {index}"
                        );
                    }
                }
            });
        }
    }

    #[test]
    #[should_panic(expected = "reaches past")]
    fn a_view_past_its_slice_panics() {
        let (lhs, rhs) = (vec![0.0f32; 6], vec![0.0f32; 6]);
        let mut dst = vec![0.0f32; 3];
        let v = View::rows(0, 2, 3, 3);
        // dst needs 2x2 = 4 elements, it has 3.
        matmul(
            (&mut dst, View::rows(0, 2, 2, 2)),
            (&lhs, v),
            (&rhs, v.t()),
            false,
            Threads::One,
        );
    }

    #[test]
    #[should_panic(expected = "overlaps itself")]
    fn an_overlapping_destination_panics() {
        let (lhs, rhs) = (vec![1.0f32; 4], vec![1.0f32; 4]);
        let mut dst = vec![0.0f32; 8];
        let v = View::rows(0, 2, 2, 2);
        // Rows 1 apart with 2 columns 1 apart: (0, 1) and (1, 0) are the same element.
        matmul(
            (&mut dst, View::rows(0, 2, 2, 1)),
            (&lhs, v),
            (&rhs, v),
            false,
            Threads::One,
        );
    }
}
