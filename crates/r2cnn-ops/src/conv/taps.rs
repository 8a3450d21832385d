//! Convolution as a sum of shifted matrix products over phase planes of the padded input —
//! an implicit GEMM, without im2col columns.
//!
//! Stride 1: zero-pad the input and flatten each channel row by row (row length
//! `Wq = W + 2·pad`). Kernel tap `(i, j)` of output position `(r, q)` reads input
//! `(r + i)·Wq + (q + j) = e + (i·Wq + j)` with `e = r·Wq + q`: one fixed shift of the
//! flattened planes per tap. On the *extended* output grid of `H' x Wq` positions (each row's
//! last `Wq − W'` positions are computed and dropped) the convolution is
//! `Y = Σ_taps W_tap · X[:, e + shift_tap]`, `KH·KW` products `[O, C] x [C, H'·Wq]` whose right
//! operand is a window of one buffer.
//! Stride `s`: the padded input splits into phase planes, plane `(a, b)` holding rows `a, a+s,
//! …` and columns `b, b+s, …`; tap `(i, j)` reads plane `(i mod s, j mod s)` shifted by
//! `(i div s, j div s)`, stride 1 again. Only the phases some tap reads are built (a strided
//! 1x1 convolution builds one, a quarter of the input).
//!
//! What it replaces: columns cost `KH·KW` copies of the input, written to memory and read back
//! by the product; for the 64- and 128-channel 3x3 convolutions of ResNet's `layer1`/`layer2`
//! that traffic took as long as the product itself, and flex's own `conv2d` (tiled im2col on
//! an NHWC copy) was no faster. Here the extended output is computed in tiles of whole rows,
//! small enough to stay in cache while all taps add into them, one tile per rayon task
//! (single-threaded products); each tile is written out with the bias — and, outside
//! autodiff graphs, the ReLU and the residual sum that follow ([`Then`]: `max(·, 0)` keeps NaN; the residual `[N, O, H', W']` contiguous) — in one pass.

use std::borrow::Cow;

use rayon::prelude::*;

use super::Then;
use super::geometry::Geometry;
use crate::gemm::{Threads, View, matmul};

/// Where each kernel tap's input lies in the phase planes of one image.
#[derive(Debug, Clone, Copy)]
pub(super) struct Planes {
    g: Geometry,
    /// Phases built along each axis: `min(stride, kernel)`.
    phases: [usize; 2],
    /// Rows and row length of one plane.
    hq: usize,
    wq: usize,
}

impl Planes {
    pub fn new(g: &Geometry) -> Self {
        let [sh, sw] = g.stride;
        // Tap (i, j) reads rows r + i/sh, columns q + j/sw of its plane.
        let (dh, dw) = ((g.kh - 1) / sh, (g.kw - 1) / sw);
        let wq = g.wo + dw;
        // The extended grid's dropped positions of the last row read up to dw cells past the
        // last row a tap needs: one spare row of zeros when dw > 0.
        let hq = g.ho + dh + usize::from(dw > 0);
        Self {
            g: *g,
            phases: [sh.min(g.kh), sw.min(g.kw)],
            hq,
            wq,
        }
    }

    /// Elements of one channel's plane.
    fn plane(&self) -> usize {
        self.hq * self.wq
    }

    /// Positions of the extended output grid of one image: `H'·Wq`.
    pub fn extended(&self) -> usize {
        self.g.ho * self.wq
    }

    /// Where channel 0 of tap `(i, j)` reads extended position 0.
    fn tap_offset(&self, i: usize, j: usize) -> usize {
        let [sh, sw] = self.g.stride;
        let phase = (i % sh) * self.phases[1] + j % sw;
        phase * self.g.c * self.plane() + (i / sh) * self.wq + j / sw
    }

    /// The input under tap `(i, j)` for extended positions `e0..e0 + len`: a `[C, len]` view
    /// of [`Planes::fill`]'s buffer.
    fn tap_view(&self, i: usize, j: usize, e0: usize, len: usize) -> View {
        View::rows(self.tap_offset(i, j) + e0, self.g.c, len, self.plane())
    }

    /// Whether the planes are the input itself (a 1x1 convolution, stride 1, no padding).
    fn is_input(&self) -> bool {
        let g = &self.g;
        (g.kh, g.kw, g.stride, g.pad) == (1, 1, [1, 1], [0, 0])
    }

    /// The phase planes of one image `x: [C, H, W]`, `[phases, C, Hq, Wq]` with zeros where
    /// the padded input has them.
    pub fn fill<'a>(&self, x: &'a [f32]) -> Cow<'a, [f32]> {
        let g = &self.g;
        if self.is_input() {
            return Cow::Borrowed(x);
        }
        let [sh, sw] = g.stride;
        let [ph, pw] = g.pad;
        let (plane, c) = (self.plane(), g.c);
        let mut out = vec![0.0f32; self.phases[0] * self.phases[1] * c * plane];
        out.par_chunks_mut(plane)
            .enumerate()
            .for_each(|(index, dst)| {
                let (phase, ch) = (index / c, index % c);
                let (a, b) = (phase / self.phases[1], phase % self.phases[1]);
                let src = &x[ch * g.h * g.w..][..g.h * g.w];
                // Plane column q holds input column q·sw + b − pw: q in q_lo..q_hi.
                let q_lo = pw.saturating_sub(b).div_ceil(sw);
                let q_hi = (g.w + pw).saturating_sub(b).div_ceil(sw).min(self.wq);
                if q_lo >= q_hi {
                    return;
                }
                for r in 0..self.hq {
                    let Some(iy) = (r * sh + a).checked_sub(ph).filter(|&iy| iy < g.h) else {
                        continue;
                    };
                    let row = &src[iy * g.w..][..g.w];
                    let d = &mut dst[r * self.wq..][q_lo..q_hi];
                    let ix0 = q_lo * sw + b - pw;
                    if sw == 1 {
                        d.copy_from_slice(&row[ix0..ix0 + d.len()]);
                    } else {
                        for (k, v) in d.iter_mut().enumerate() {
                            *v = row[ix0 + k * sw];
                        }
                    }
                }
            });
        Cow::Owned(out)
    }

    /// `(channels, rows)` per tile of an `o`-channel output: channel blocks of
    /// [`CHANNEL_BLOCK`] for wide layers (accumulators of up to `2·TILE_FLOATS`), else all
    /// channels and [`Planes::rows_per_tile`].
    fn tiling(&self, o: usize) -> (usize, usize) {
        if o * self.g.c < CHANNEL_BLOCKS_FROM || o <= CHANNEL_BLOCK {
            return (o.max(1), self.rows_per_tile(o).clamp(1, self.g.ho.max(1)));
        }
        let rows = (2 * TILE_FLOATS) / (CHANNEL_BLOCK * self.wq).max(1);
        (CHANNEL_BLOCK, rows.clamp(1, self.g.ho.max(1)))
    }

    /// Rows of output per tile: each tile's `O x rows·Wq` accumulator within [`TILE_FLOATS`]
    /// where tiles stay [`MIN_TILE_COLUMNS`] wide, the tile count a multiple of rayon's thread count, preferably one
    /// that divides the rows evenly (so every thread gets the same number of rows).
    fn rows_per_tile(&self, o: usize) -> usize {
        let ho = self.g.ho.max(1);
        let threads = rayon::current_num_threads().max(1);
        let by_cache = (o * self.extended()).div_ceil(TILE_FLOATS);
        let most = (self.extended() / MIN_TILE_COLUMNS).max(threads);
        let base = by_cache.min(most).max(1).div_ceil(threads) * threads;
        // Prefer a tile count that divides the rows evenly (up to twice as many tiles).
        let tiles = (base..=2 * base)
            .find(|t| ho.is_multiple_of(*t))
            .unwrap_or(base)
            .min(ho);
        ho.div_ceil(tiles)
    }
}

/// Extended positions from which a tile pays for packing each tap's `[O, C]` weights once
/// more: the RPN's 1024-channel 3x3 convolution (1088 extended positions, 2 threads) took
/// 0.13 s in 4-row tiles, 0.10 s in 8-row and 0.085 s in 16-row ones.
const MIN_TILE_COLUMNS: usize = 512;

/// `O·C` from which tiles split the output channels into blocks of [`CHANNEL_BLOCK`] rather
/// than the rows: each block packs its rows of every tap's weights once, where row tiles each
/// packed all of them. The RPN's 1024-channel 3x3 convolution (2 threads, alternating runs):
/// 0.080 / 0.091 / 0.083 s in four 256-channel blocks of all 32 rows, 0.116 / 0.122 / 0.084 s
/// in two 16-row tiles of all channels.
const CHANNEL_BLOCKS_FROM: usize = 512 * 512;

/// Output channels per block, see [`CHANNEL_BLOCKS_FROM`].
const CHANNEL_BLOCK: usize = 256;

/// Accumulator floats per tile: 1 MiB, about what one core's L2 keeps next to the operands'
/// packed panels.
const TILE_FLOATS: usize = 1 << 18;

thread_local! {
    /// Each thread's tile accumulator, kept between tiles and calls: the first tap's
    /// product overwrites it, so it needs no zeroing (a fresh `vec![0.0; n]` per tile
    /// cost a memset of every output once more).
    static TILE: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One tile of the output: image `image`, output rows `r0..r0 + rows`, one slice of `rows·W'`
/// values per output channel.
struct Tile<'a> {
    image: usize,
    /// First output channel and how many.
    o0: usize,
    on: usize,
    r0: usize,
    rows: usize,
    outs: Vec<&'a mut [f32]>,
}

/// `conv2d(x, weight)·scale + bias` (per output channel) for `n` images `x: [N, C, H, W]`,
/// `weight: [O, C, KH, KW]`, `scale` and `bias: [O]`, all contiguous, then `then`. Returns
/// `[N, O, H', W']`. (A frozen batch norm's scale applied here costs nothing; folded into the
/// weight it is one more pass over every weight, every call.)
pub(super) fn forward(
    x: &[f32],
    n: usize,
    weight: &[f32],
    scale: &[f32],
    bias: &[f32],
    g: &Geometry,
    then: Then<&[f32]>,
) -> Vec<f32> {
    let p = Planes::new(g);
    let taps = g.kh * g.kw;
    let o = bias.len();
    assert_eq!(weight.len(), o * g.c * taps, "conv taps: weight size");
    assert_eq!(scale.len(), o, "conv taps: scale size");
    let chw = g.c * g.h * g.w;
    let planes: Vec<Cow<[f32]>> = (0..n).map(|i| p.fill(&x[i * chw..][..chw])).collect();
    let positions = g.ho * g.wo;
    let (o_block, rows_per_tile) = p.tiling(o);
    let row_tiles = g.ho.div_ceil(rows_per_tile);
    let o_blocks = o.div_ceil(o_block.max(1));
    let mut y = vec![0.0f32; n * o * positions];
    // Tiles image-major, then channel block, then rows.
    let mut tiles: Vec<Tile> = Vec::with_capacity(n * o_blocks * row_tiles);
    for image in 0..n {
        for b in 0..o_blocks {
            for k in 0..row_tiles {
                let (o0, r0) = (b * o_block, k * rows_per_tile);
                tiles.push(Tile {
                    image,
                    o0,
                    on: o_block.min(o - o0),
                    r0,
                    rows: rows_per_tile.min(g.ho - r0),
                    outs: Vec::with_capacity(o_block),
                });
            }
        }
    }
    if let Then::AddRelu(r) = then {
        assert_eq!(r.len(), y.len(), "conv taps: residual size");
    }
    if positions > 0 {
        for (index, channel) in y.chunks_mut(positions).enumerate() {
            let (image, oc) = (index / o, index % o);
            let first = (image * o_blocks + oc / o_block) * row_tiles;
            let mut rest = channel;
            for tile in &mut tiles[first..][..row_tiles] {
                let (head, tail) = rest.split_at_mut(tile.rows * g.wo);
                tile.outs.push(head);
                rest = tail;
            }
        }
    }
    tiles.into_par_iter().for_each(|tile| {
        let len = tile.rows * p.wq;
        let e0 = tile.r0 * p.wq;
        TILE.with_borrow_mut(|buffer| {
            if buffer.len() < tile.on * len {
                buffer.resize(tile.on * len, 0.0);
            }
            let acc = &mut buffer[..tile.on * len];
            for i in 0..g.kh {
                for j in 0..g.kw {
                    // Tap t of every (o, c): the weight's own layout, read with stride `taps` (a
                    // tap-major copy cost the RPN's 38 MB weight 0.02 s, more than the strided
                    // packing saves).
                    let t = i * g.kw + j;
                    let w_tap = View {
                        offset: tile.o0 * g.c * taps + t,
                        rows: tile.on,
                        cols: g.c,
                        row_stride: g.c * taps,
                        col_stride: taps,
                    };
                    matmul(
                        (&mut *acc, View::rows(0, tile.on, len, len)),
                        (weight, w_tap),
                        (&planes[tile.image], p.tap_view(i, j, e0, len)),
                        t > 0,
                        Threads::One,
                    );
                }
            }
            let rectify = |v: f32| if v < 0.0 { 0.0 } else { v };
            for (k, out) in tile.outs.into_iter().enumerate() {
                let (oc, acc_row) = (tile.o0 + k, k);
                let (a, b) = (scale[oc], bias[oc]);
                for r in 0..tile.rows {
                    let src = &acc[acc_row * len + r * p.wq..][..g.wo];
                    let dst = &mut out[r * g.wo..][..g.wo];
                    match then {
                        Then::Nothing => {
                            for (d, s) in dst.iter_mut().zip(src) {
                                *d = s * a + b;
                            }
                        }
                        Then::Relu => {
                            for (d, s) in dst.iter_mut().zip(src) {
                                *d = rectify(s * a + b);
                            }
                        }
                        Then::AddRelu(residual) => {
                            let at = (tile.image * o + oc) * positions + (tile.r0 + r) * g.wo;
                            let res = &residual[at..][..g.wo];
                            for ((d, s), r) in dst.iter_mut().zip(src).zip(res) {
                                *d = rectify(s * a + b + r);
                            }
                        }
                    }
                }
            }
        });
    });
    y
}

/// The output gradient of one image `[O, H'·W']` on the extended grid `[O, H'·Wq]`, zeros in
/// the dropped positions (so that they add nothing to either gradient).
fn extend<'a>(dy: &'a [f32], o: usize, p: &Planes) -> Cow<'a, [f32]> {
    let (wo, wq) = (p.g.wo, p.wq);
    if wq == wo {
        return Cow::Borrowed(dy);
    }
    let mut out = vec![0.0f32; o * p.extended()];
    out.par_chunks_mut(p.extended())
        .zip(dy.par_chunks(p.g.ho * wo))
        .for_each(|(dst, src)| {
            for (d, s) in dst.chunks_mut(wq).zip(src.chunks(wo)) {
                d[..wo].copy_from_slice(s);
            }
        });
    Cow::Owned(out)
}

/// Adds the phase-plane gradient of one image into its input gradient `dx: [C, H, W]`: each
/// input cell sits in at most one plane cell (none when no tap reads it).
fn unplane(dp: &[f32], p: &Planes, dx: &mut [f32]) {
    let g = &p.g;
    let [sh, sw] = g.stride;
    let [ph, pw] = g.pad;
    dx.par_chunks_mut(g.h * g.w)
        .enumerate()
        .for_each(|(ch, plane)| {
            for (iy, row) in plane.chunks_mut(g.w).enumerate() {
                let (a, r) = ((iy + ph) % sh, (iy + ph) / sh);
                if a >= p.phases[0] || r >= p.hq {
                    continue;
                }
                for (ix, d) in row.iter_mut().enumerate() {
                    let (b, q) = ((ix + pw) % sw, (ix + pw) / sw);
                    if b < p.phases[1] && q < p.wq {
                        let phase = a * p.phases[1] + b;
                        *d += dp[(phase * g.c + ch) * p.plane() + r * p.wq + q];
                    }
                }
            }
        });
}

/// `n` zeros, *written*: products accumulate into these buffers, and a zero-initialised
/// allocation (`vec![0.0; n]`, fresh pages from the kernel) read before it is written maps the
/// shared zero page first and copies it on the first write, each copy flushing other
/// threads' TLBs — the RPN's 38 MB weight gradient took 0.30 s that way and 0.085 s in a
/// buffer written first.
fn written_zeros(n: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(n);
    v.resize(n, 0.0f32);
    v
}

/// `[taps, O, C]` → `[O, C, taps]` (the weight's layout).
fn from_tap_major(dw: &[f32], o: usize, c: usize, taps: usize) -> Vec<f32> {
    if taps == 1 {
        return dw.to_vec();
    }
    let mut out = vec![0.0f32; dw.len()];
    out.par_chunks_mut(c * taps)
        .enumerate()
        .for_each(|(oc, row)| {
            for (t, tap) in dw.chunks(o * c).enumerate() {
                for (ci, v) in tap[oc * c..][..c].iter().enumerate() {
                    row[ci * taps + t] = *v;
                }
            }
        });
    out
}

/// Per-tap `O·C` from which weight-gradient products run on gemm's own threads; below, the
/// positions are split across threads (layer1's 1x1 256→64 weight gradient, 16384 positions:
/// 0.0035 s split, 0.0088 s threaded by gemm; a scratch benchmark, 2 threads).
const POOLED_WEIGHT_GRADIENT_FROM: usize = 512 * 512;

/// Gradients of `conv2d(x, weight)` (`x: [N, C, H, W]`, `weight: [O, C, KH, KW]`) for the
/// output gradient `dy: [N, O, H', W']`, all contiguous: `(dx, dweight)`, each only if asked
/// for. The same shifted windows as [`forward`], now as the second operand's transpose:
/// `dW_tap = Σ_n dY_n · X_n[:, e + shift_tap]ᵀ` (written straight into the weight layout's
/// tap-strided view) and `dX_n[:, e + shift_tap] += W_tapᵀ · dY_n`, one product per tap over
/// the whole extended grid on rayon's pool — no columns, no col2im.
pub(super) fn backward(
    x: &[f32],
    n: usize,
    weight: &[f32],
    dy: &[f32],
    g: &Geometry,
    want_x: bool,
    want_w: bool,
) -> (Option<Vec<f32>>, Option<Vec<f32>>) {
    let p = Planes::new(g);
    let taps = g.kh * g.kw;
    let o = weight.len() / (g.c * taps);
    let (chw, positions, ext) = (g.c * g.h * g.w, g.ho * g.wo, p.extended());
    let dys: Vec<Cow<[f32]>> = (0..n)
        .map(|i| extend(&dy[i * o * positions..][..o * positions], o, &p))
        .collect();
    let dy_view = View::rows(0, o, ext, ext);
    let dw = want_w.then(|| {
        let planes: Vec<Cow<[f32]>> = (0..n).map(|i| p.fill(&x[i * chw..][..chw])).collect();
        // dW_tap += dY[:, e0..e0+len] · X_tap[:, e0..e0+len]ᵀ, tap-major (`[taps, O, C]`:
        // into the weight's own layout the products would write with stride `taps`, which
        // cost the RPN's weight gradient 0.23 s instead of 0.09 s).
        // `fresh`: dw holds nothing yet — the products overwrite rather than add (so the
        // buffer needs no zeroing pass; see [`written_zeros`]).
        let add = |dw: &mut [f32], image: usize, e0: usize, len: usize, fresh: bool, threads| {
            for i in 0..g.kh {
                for j in 0..g.kw {
                    let dw_tap = View::rows((i * g.kw + j) * o * g.c, o, g.c, g.c);
                    let dy_part = View::rows(e0, o, len, ext);
                    let x_part = p.tap_view(i, j, e0, len).t();
                    let (a, b) = (&dys[image], &planes[image]);
                    matmul((dw, dw_tap), (a, dy_part), (b, x_part), !fresh, threads);
                }
            }
        };
        if o * g.c >= POOLED_WEIGHT_GRADIENT_FROM {
            let mut dw = vec![0.0f32; weight.len()];
            for image in 0..n {
                add(&mut dw, image, 0, ext, image == 0, Threads::Pool);
            }
            return from_tap_major(&dw, o, g.c, taps);
        }
        // Small [O, C] products over a long inner dimension: gemm threads them poorly
        // (layer1's 1x1 weight gradient ran at 60 GFLOP/s), so the positions are split
        // into pieces, each summed on one thread into its own partial gradient.
        let per_image = (2 * rayon::current_num_threads()).clamp(1, ext.max(1));
        let step = ext.div_ceil(per_image);
        let pieces: Vec<(usize, usize, usize)> = (0..n)
            .flat_map(|image| {
                (0..ext)
                    .step_by(step.max(1))
                    .map(move |e0| (image, e0, step.min(ext - e0)))
            })
            .collect();
        pieces
            .into_par_iter()
            .fold(
                || None,
                |dw: Option<Vec<f32>>, (image, e0, len)| {
                    let fresh = dw.is_none();
                    let mut dw = dw.unwrap_or_else(|| vec![0.0f32; weight.len()]);
                    add(&mut dw, image, e0, len, fresh, Threads::One);
                    Some(dw)
                },
            )
            .flatten()
            .reduce_with(|mut a, b| {
                for (x, y) in a.iter_mut().zip(&b) {
                    *x += y;
                }
                a
            })
            .map(|dw| from_tap_major(&dw, o, g.c, taps))
            .unwrap_or_else(|| vec![0.0f32; weight.len()])
    });
    let mut dx = want_x.then(|| written_zeros(n * chw));
    for (image, dy_ext) in dys.iter().enumerate() {
        if let Some(dx) = dx.as_mut() {
            let add_taps = |dp: &mut [f32]| {
                for i in 0..g.kh {
                    for j in 0..g.kw {
                        let t = i * g.kw + j;
                        let w_tap_t = View {
                            offset: t,
                            rows: g.c,
                            cols: o,
                            row_stride: taps,
                            col_stride: g.c * taps,
                        };
                        let dst = p.tap_view(i, j, 0, ext);
                        matmul(
                            (dp, dst),
                            (weight, w_tap_t),
                            (dy_ext, dy_view),
                            true,
                            Threads::Pool,
                        );
                    }
                }
            };
            let dx = &mut dx[image * chw..][..chw];
            if p.is_input() {
                add_taps(dx);
            } else {
                let mut dp = written_zeros(p.phases[0] * p.phases[1] * g.c * p.plane());
                add_taps(&mut dp);
                unplane(&dp, &p, dx);
            }
        }
    }
    (dx, dw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::ops::ConvOptions;

    /// The convolution by definition (f64 sums), `[N, O, H', W']`.
    fn naive(x: &[f32], n: usize, w: &[f32], b: &[f32], g: &Geometry) -> Vec<f32> {
        let o = b.len();
        let mut y = vec![0.0f32; n * o * g.ho * g.wo];
        for img in 0..n {
            for oc in 0..o {
                for r in 0..g.ho {
                    for q in 0..g.wo {
                        let mut s = b[oc] as f64;
                        for c in 0..g.c {
                            for i in 0..g.kh {
                                for j in 0..g.kw {
                                    let iy = (r * g.stride[0] + i) as isize - g.pad[0] as isize;
                                    let ix = (q * g.stride[1] + j) as isize - g.pad[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= g.h as isize || ix >= g.w as isize
                                    {
                                        continue;
                                    }
                                    let xv = x
                                        [((img * g.c + c) * g.h + iy as usize) * g.w + ix as usize];
                                    let wv = w[((oc * g.c + c) * g.kh + i) * g.kw + j];
                                    s += xv as f64 * wv as f64;
                                }
                            }
                        }
                        y[((img * o + oc) * g.ho + r) * g.wo + q] = s as f32;
                    }
                }
            }
        }
        y
    }

    /// `(N, C, O, H, W, kernel, stride, padding)`: kernels 1, 3, 7; strides 1 and 2 (odd
    /// sizes, where a strided window ends short of the border); padding 0..3; one and two
    /// images; an output smaller than the kernel.
    const GEOMETRIES: &[[usize; 8]] = &[
        [2, 3, 5, 9, 11, 3, 1, 1],
        [1, 4, 3, 9, 8, 3, 2, 1],
        [2, 3, 4, 15, 13, 7, 2, 3],
        [1, 2, 3, 6, 6, 3, 1, 0],
        [2, 5, 6, 7, 9, 1, 1, 0],
        [1, 5, 7, 7, 9, 1, 2, 0],
        [1, 3, 2, 2, 3, 3, 1, 1],
    ];

    /// One geometry's convolution with integer-valued input and weights (every sum exact in
    /// f32, so comparisons can be exact), and its name for messages.
    struct Case {
        g: Geometry,
        x: Vec<f32>,
        wt: Vec<f32>,
        case: String,
    }

    impl Case {
        fn new([n, c, o, h, w, k, s, pad]: [usize; 8]) -> Self {
            let options = ConvOptions::new([s, s], [pad, pad], [1, 1], 1);
            Self {
                g: Geometry::new([n, c, h, w], [o, c, k, k], &options),
                x: (0..n * c * h * w)
                    .map(|v| ((v * 7) % 11) as f32 - 5.0)
                    .collect(),
                wt: (0..o * c * k * k)
                    .map(|v| ((v * 5) % 7) as f32 - 3.0)
                    .collect(),
                case: format!("{n}x{c}x{h}x{w} k{k} s{s} p{pad}"),
            }
        }
    }

    #[test]
    fn matches_the_definition_for_every_geometry_of_the_network() {
        // Every GEOMETRIES case, exactly; with a scale, the ReLU and the residual sum.
        for &geometry in GEOMETRIES {
            let [n, _, o, ..] = geometry;
            let Case { g, x, wt, case } = Case::new(geometry);
            let b: Vec<f32> = (0..o).map(|v| v as f32 - 2.0).collect();
            let want = naive(&x, n, &wt, &b, &g);
            let ones = vec![1.0f32; o];
            assert_eq!(
                forward(&x, n, &wt, &ones, &b, &g, Then::Nothing),
                want,
                "{case}"
            );
            // A per-channel scale multiplies the products before the bias.
            let scale: Vec<f32> = (0..o).map(|v| (v % 3) as f32 - 1.0).collect();
            let unbiased = naive(&x, n, &wt, &vec![0.0; o], &g);
            let scaled: Vec<f32> = unbiased
                .iter()
                .enumerate()
                .map(|(i, v)| v * scale[(i / (g.ho * g.wo)) % o] + b[(i / (g.ho * g.wo)) % o])
                .collect();
            assert_eq!(
                forward(&x, n, &wt, &scale, &b, &g, Then::Nothing),
                scaled,
                "{case}"
            );
            let rectified: Vec<f32> = want.iter().map(|v| v.max(0.0)).collect();
            assert_eq!(
                forward(&x, n, &wt, &ones, &b, &g, Then::Relu),
                rectified,
                "{case}"
            );
            let residual: Vec<f32> = (0..want.len()).map(|v| (v % 5) as f32 - 2.0).collect();
            let summed: Vec<f32> = want
                .iter()
                .zip(&residual)
                .map(|(v, r)| (v + r).max(0.0))
                .collect();
            let got = forward(&x, n, &wt, &ones, &b, &g, Then::AddRelu(&residual));
            assert_eq!(got, summed, "{case}");
        }
    }

    #[test]
    fn the_backward_pass_is_the_adjoint_of_the_forward_pass() {
        // conv(x, w) is bilinear: <conv(x, w), dy> = <x, dx> = <w, dw> for dx, dw the
        // backward pass's gradients of <conv(x, w), dy>. Integer-valued data keeps every sum
        // exact, so the three must be equal, not close.
        for &geometry in GEOMETRIES {
            let [n, _, o, h, w, _, _, _] = geometry;
            let Case { g, x, wt, case } = Case::new(geometry);
            let zero = vec![0.0f32; o];
            let ones = vec![1.0f32; o];
            let y = forward(&x, n, &wt, &ones, &zero, &g, Then::Nothing);
            let dy: Vec<f32> = (0..y.len()).map(|v| ((v * 3) % 5) as f32 - 2.0).collect();
            let (dx, dw) = backward(&x, n, &wt, &dy, &g, true, true);
            let (dx, dw) = (dx.unwrap(), dw.unwrap());
            let dot = |a: &[f32], b: &[f32]| -> f64 {
                a.iter().zip(b).map(|(a, b)| *a as f64 * *b as f64).sum()
            };
            assert_eq!(dot(&y, &dy), dot(&x, &dx), "{case}: input gradient");
            assert_eq!(dot(&y, &dy), dot(&wt, &dw), "{case}: weight gradient");
            // And each gradient is the definition's (a perturbed coordinate moves the output
            // by exactly the gradient for a bilinear map): spot-check every input cell of
            // image 0, channel 0.
            for cell in 0..h * w {
                let mut xp = x.clone();
                xp[cell] += 1.0;
                let yp = forward(&xp, n, &wt, &ones, &zero, &g, Then::Nothing);
                let moved = dot(&yp, &dy) - dot(&y, &dy);
                assert_eq!(moved, dx[cell] as f64, "{case}: dx[{cell}]");
            }
            // Only what is asked for.
            let (none_x, some_w) = backward(&x, n, &wt, &dy, &g, false, true);
            assert!(none_x.is_none() && some_w == Some(dw));
        }
    }

    #[test]
    fn relu_keeps_nan() {
        let options = ConvOptions::new([1, 1], [0, 0], [1, 1], 1);
        let g = Geometry::new([1, 1, 1, 2], [1, 1, 1, 1], &options);
        let y = forward(&[f32::NAN, -1.0], 1, &[1.0], &[1.0], &[0.0], &g, Then::Relu);
        assert!(y[0].is_nan());
        assert_eq!(y[1], 0.0);
    }

    #[test]
    fn wide_layers_tile_by_channel_blocks() {
        // The RPN's 3x3 1024 -> 1024 at 32x32: four 256-channel blocks of all 32 rows; layer3's
        // 3x3 256 -> 256 keeps all channels in row tiles.
        let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        let rpn = Geometry::new([1, 1024, 32, 32], [1024, 1024, 3, 3], &options);
        assert_eq!(Planes::new(&rpn).tiling(1024), (CHANNEL_BLOCK, 32));
        let l3 = Geometry::new([1, 256, 32, 32], [256, 256, 3, 3], &options);
        let (channels, _) = Planes::new(&l3).tiling(256);
        assert_eq!(channels, 256);
        // And a block count that does not divide the channels still covers them all (the
        // forward test has no wide layer; this one checks values against the definition).
        let odd = Geometry::new([1, 520, 3, 3], [600, 520, 1, 1], &options);
        let (channels, _) = Planes::new(&odd).tiling(600);
        assert_eq!(channels, CHANNEL_BLOCK);
        let x: Vec<f32> = (0..520 * 9).map(|v| ((v * 7) % 11) as f32 - 5.0).collect();
        let w: Vec<f32> = (0..600 * 520).map(|v| ((v * 5) % 7) as f32 - 3.0).collect();
        let b: Vec<f32> = (0..600).map(|v| (v % 3) as f32).collect();
        assert_eq!(
            forward(&x, 1, &w, &vec![1.0; 600], &b, &odd, Then::Nothing),
            naive(&x, 1, &w, &b, &odd)
        );
    }

    #[test]
    fn tiles_split_the_rows_evenly_across_threads() {
        let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        // layer3's 3x3 at 512 px (32 rows) and the RPN's: every tile the same height.
        for o in [256, 1024] {
            let g = Geometry::new([1, o, 32, 32], [o, o, 3, 3], &options);
            let rows = Planes::new(&g).rows_per_tile(o);
            assert_eq!(32 % rows, 0, "{o} channels: {rows} rows per tile");
            assert!(o * rows * 34 <= TILE_FLOATS || rows * 34 >= MIN_TILE_COLUMNS);
        }
    }
}
