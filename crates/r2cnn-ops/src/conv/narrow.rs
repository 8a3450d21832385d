//! Convolutions of few input channels (the stem's RGB or RGB-D input: 3 or 4 channels, a
//! 7x7 kernel at stride 2) as one product per tile of output rows over im2col columns built
//! in a thread-local buffer: `[O, C·KH·KW]` (the weight's own layout) by `[C·KH·KW, rows·W']`.
//!
//! What it replaces: the shifted-tap products of [`super::taps`] have an inner dimension of
//! `C` (3 here), far too short for the product kernels, and Burn's `conv2d` ran the stem at
//! about a fifth of the product's speed (0.085 s of a 1.1 s inference on a 2-core EPYC); here
//! the columns of one tile (about a megabyte) stay in cache between being written and read.

use rayon::prelude::*;

use super::Then;
use super::geometry::Geometry;
use crate::gemm::{Threads, View, matmul};

thread_local! {
    /// Each thread's columns and products for one tile, kept between tiles and calls (every
    /// element is written before it is read).
    static BUFFERS: std::cell::RefCell<(Vec<f32>, Vec<f32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// Floats of one tile's columns and products together.
const TILE_FLOATS: usize = 1 << 18;

/// `conv2d(x, weight)·scale + bias` then `then`, as [`super::taps::forward`] computes it.
pub(super) fn forward(
    x: &[f32],
    n: usize,
    weight: &[f32],
    scale: &[f32],
    bias: &[f32],
    g: &Geometry,
    then: Then<&[f32]>,
) -> Vec<f32> {
    let o = bias.len();
    let depth = g.c * g.kh * g.kw;
    assert_eq!(weight.len(), o * depth, "narrow conv: weight size");
    assert_eq!(scale.len(), o, "narrow conv: scale size");
    assert_eq!(x.len(), n * g.c * g.h * g.w, "narrow conv: input size");
    let positions = g.ho * g.wo;
    let mut y = vec![0.0f32; n * o * positions];
    if let Then::AddRelu(r) = then {
        assert_eq!(r.len(), y.len(), "narrow conv: residual size");
    }
    if y.is_empty() {
        return y;
    }
    let threads = rayon::current_num_threads().max(1);
    let by_cache = (TILE_FLOATS / ((depth + o) * g.wo).max(1)).max(1);
    let by_threads = (n * g.ho).div_ceil(4 * threads).max(1);
    let rows = by_cache.min(by_threads).clamp(1, g.ho);
    let row_tiles = g.ho.div_ceil(rows);
    // Tiles image-major; each holds its rows of every output channel.
    let mut tiles: Vec<(usize, usize, Vec<&mut [f32]>)> = (0..n * row_tiles)
        .map(|t| (t / row_tiles, (t % row_tiles) * rows, Vec::with_capacity(o)))
        .collect();
    for (index, channel) in y.chunks_mut(positions).enumerate() {
        let image = index / o;
        let mut rest = channel;
        for tile in &mut tiles[image * row_tiles..][..row_tiles] {
            let take = rows.min(g.ho - tile.1) * g.wo;
            let (head, tail) = rest.split_at_mut(take);
            tile.2.push(head);
            rest = tail;
        }
    }
    let chw = g.c * g.h * g.w;
    tiles.into_par_iter().for_each(|(image, r0, outs)| {
        let tile_rows = rows.min(g.ho - r0);
        let len = tile_rows * g.wo;
        BUFFERS.with_borrow_mut(|(cols, acc)| {
            if cols.len() < depth * len {
                cols.resize(depth * len, 0.0);
            }
            if acc.len() < o * len {
                acc.resize(o * len, 0.0);
            }
            let cols = &mut cols[..depth * len];
            let acc = &mut acc[..o * len];
            columns(&x[image * chw..][..chw], g, r0, tile_rows, cols);
            matmul(
                (&mut *acc, View::rows(0, o, len, len)),
                (weight, View::rows(0, o, depth, depth)),
                (&*cols, View::rows(0, depth, len, len)),
                false,
                Threads::One,
            );
            let rectify = |v: f32| if v < 0.0 { 0.0 } else { v };
            for (oc, out) in outs.into_iter().enumerate() {
                let (a, b) = (scale[oc], bias[oc]);
                let src = &acc[oc * len..][..len];
                match then {
                    Then::Nothing => {
                        for (d, s) in out.iter_mut().zip(src) {
                            *d = s * a + b;
                        }
                    }
                    Then::Relu => {
                        for (d, s) in out.iter_mut().zip(src) {
                            *d = rectify(s * a + b);
                        }
                    }
                    Then::AddRelu(residual) => {
                        let at = (image * o + oc) * positions + r0 * g.wo;
                        let res = &residual[at..][..len];
                        for ((d, s), r) in out.iter_mut().zip(src).zip(res) {
                            *d = rectify(s * a + b + r);
                        }
                    }
                }
            }
        });
    });
    y
}

/// The im2col columns of output rows `r0..r0 + rows` of one image `x: [C, H, W]`:
/// `cols[(c·KH + i)·KW + j][r·W' + q] = x[c][(r0 + r)·sh + i − ph][q·sw + j − pw]` (zero
/// outside the image).
fn columns(x: &[f32], g: &Geometry, r0: usize, rows: usize, cols: &mut [f32]) {
    let [sh, sw] = g.stride;
    let [ph, pw] = g.pad;
    let len = rows * g.wo;
    for c in 0..g.c {
        let plane = &x[c * g.h * g.w..][..g.h * g.w];
        for i in 0..g.kh {
            for j in 0..g.kw {
                let row = &mut cols[((c * g.kh + i) * g.kw + j) * len..][..len];
                // Output columns q whose input column q·sw + j − pw lies in 0..W.
                let q_lo = pw.saturating_sub(j).div_ceil(sw).min(g.wo);
                let q_hi = (g.w + pw)
                    .saturating_sub(j)
                    .div_ceil(sw)
                    .min(g.wo)
                    .max(q_lo);
                for r in 0..rows {
                    let dst = &mut row[r * g.wo..][..g.wo];
                    let iy = ((r0 + r) * sh + i).checked_sub(ph).filter(|&iy| iy < g.h);
                    let Some(iy) = iy else {
                        dst.fill(0.0);
                        continue;
                    };
                    let src = &plane[iy * g.w..][..g.w];
                    dst[..q_lo].fill(0.0);
                    dst[q_hi..].fill(0.0);
                    for (q, d) in dst[q_lo..q_hi].iter_mut().enumerate() {
                        *d = src[(q_lo + q) * sw + j - pw];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::ops::ConvOptions;

    #[test]
    fn matches_the_tap_products_on_the_stems_and_odd_shapes() {
        // The stem at 64 px (RGB and RGB-D), odd sizes, strides 1 and 2, padding 0..3, two
        // images, every epilogue. Integer-valued data: every sum exact, so equal, not close.
        for (n, c, o, h, w, k, s, p) in [
            (1, 3, 64, 64, 64, 7, 2, 3),
            (2, 4, 8, 33, 27, 7, 2, 3),
            (1, 3, 5, 9, 11, 3, 1, 1),
            (2, 2, 3, 6, 7, 3, 2, 0),
            (1, 1, 2, 4, 5, 1, 1, 0),
        ] {
            let g = Geometry::new(
                [n, c, h, w],
                [o, c, k, k],
                &ConvOptions::new([s, s], [p, p], [1, 1], 1),
            );
            let x: Vec<f32> = (0..n * c * h * w)
                .map(|v| ((v * 7) % 11) as f32 - 5.0)
                .collect();
            let wt: Vec<f32> = (0..o * c * k * k)
                .map(|v| ((v * 5) % 7) as f32 - 3.0)
                .collect();
            let scale: Vec<f32> = (0..o).map(|v| (v % 3) as f32 - 1.0).collect();
            let bias: Vec<f32> = (0..o).map(|v| v as f32 - 2.0).collect();
            let residual: Vec<f32> = (0..n * o * g.ho * g.wo)
                .map(|v| (v % 5) as f32 - 2.0)
                .collect();
            for then in [Then::Nothing, Then::Relu, Then::AddRelu(&residual[..])] {
                let want = super::super::taps::forward(&x, n, &wt, &scale, &bias, &g, then);
                let got = forward(&x, n, &wt, &scale, &bias, &g, then);
                assert_eq!(got, want, "{n}x{c}x{h}x{w} k{k} s{s} p{p}");
            }
        }
    }
}
