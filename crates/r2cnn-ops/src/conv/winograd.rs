//! Winograd convolution F(m×m, 3×3) for 3x3 stride-1 layers: fewer multiplications than
//! the shifted-tap products of [`super::taps`] (F(2x2, 3x3): 16 products of `[O, C]` by
//! `[C, tiles]` per 4 output positions, 2.25x fewer; F(4x4, 3x3): 36 per 16, 4x fewer).
//!
//! The output is cut into `m x m` tiles, each read from an `(m+2) x (m+2)` patch of the
//! zero-padded input. With `Bᵀ`, `G`, `Aᵀ` the transform matrices of Lavin & Gray ("Fast
//! Algorithms for Convolutional Neural Networks", 2016; interpolation points 0, ±1, ±2 and
//! infinity for m = 4), one tile of one output channel is
//! `Aᵀ [ Σ_c (G g_{o,c} Gᵀ) ⊙ (Bᵀ d_c B) ] A`: the sum over channels, element by element of
//! the `(m+2)²` transformed positions, is one matrix product per position,
//! `M_k = U_k · V_k` with `U_k: [O, C]` (the transformed weights) and `V_k: [C, tiles]` (the
//! transformed input patches).
//!
//! The input is transformed once per call (every image and channel, in parallel); the
//! output channels are then taken in chunks whose transformed weights stay within 16 MiB
//! (they change every training step, so they are transformed on each call), each chunk split
//! into tasks of (image, a block of whole tile rows, a block of output channels) that run the
//! `(m+2)²` products into a thread-local buffer and write their output rows through the
//! direct path's epilogue (scale, bias, then ReLU or the residual sum and ReLU: [`Then`]).
//! The input gradient reads the weight turned in place, with no turned copy.
//!
//! Rounding: the transforms add and subtract values of different sizes (for m = 4 with
//! coefficients up to 8), so results differ from the direct convolution in the last bits;
//! the tests bound the difference on every ResNet-50 shape the path is chosen for.

use std::borrow::Cow;

use rayon::prelude::*;

use super::Then;
use super::geometry::Geometry;
use crate::gemm::{Threads, View, matmul};

/// Tiles transformed together: one `[f32; LANES]` lane per tile, so the transforms run as
/// vector arithmetic across tiles.
const LANES: usize = 16;

/// A lane vector: one value of `LANES` tiles.
#[derive(Clone, Copy)]
struct Lane([f32; LANES]);

impl Lane {
    const ZERO: Lane = Lane([0.0; LANES]);

    #[inline(always)]
    fn map2(self, other: Lane, f: impl Fn(f32, f32) -> f32) -> Lane {
        let mut out = [0.0f32; LANES];
        for ((o, a), b) in out.iter_mut().zip(self.0).zip(other.0) {
            *o = f(a, b);
        }
        Lane(out)
    }
}

impl std::ops::Add for Lane {
    type Output = Lane;
    #[inline(always)]
    fn add(self, other: Lane) -> Lane {
        self.map2(other, |a, b| a + b)
    }
}

impl std::ops::Sub for Lane {
    type Output = Lane;
    #[inline(always)]
    fn sub(self, other: Lane) -> Lane {
        self.map2(other, |a, b| a - b)
    }
}

impl std::ops::Mul<f32> for Lane {
    type Output = Lane;
    #[inline(always)]
    fn mul(self, k: f32) -> Lane {
        let mut out = self.0;
        for v in &mut out {
            *v *= k;
        }
        Lane(out)
    }
}

/// The two tile sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Variant {
    /// F(2x2, 3x3): 4x4 patches.
    F2,
    /// F(4x4, 3x3): 6x6 patches.
    F4,
}

/// One tile size's transforms, each a 1-D transform of `[Lane; 6]` (the first `A` or `M`
/// entries used) applied along both axes.
trait Tile {
    /// Output tile side.
    const M: usize;
    /// Input patch side, `M + 2`.
    const A: usize;
    /// `Bᵀ d` for a column `d` of `A` values.
    fn input(d: [Lane; 6]) -> [Lane; 6];
    /// `G g` for a column `g` of 3 values.
    fn weight(g: [Lane; 3]) -> [Lane; 6];
    /// `Aᵀ m` for a column `m` of `A` values (`M` results).
    fn output(m: [Lane; 6]) -> [Lane; 6];
    /// `A d` for a column `d` of `M` values (`A` results): the adjoint of [`Tile::output`],
    /// how the weight gradient carries an output gradient into the products' positions.
    fn output_adjoint(d: [Lane; 6]) -> [Lane; 6];
    /// `Gᵀ u` for a column `u` of `A` values: the adjoint of [`Tile::weight`], how the weight
    /// gradient carries the products' gradient back to the kernel's taps.
    fn weight_adjoint(u: [Lane; 6]) -> [Lane; 3];
}

struct F2;
struct F4;

impl Tile for F2 {
    const M: usize = 2;
    const A: usize = 4;
    #[inline(always)]
    fn input(d: [Lane; 6]) -> [Lane; 6] {
        let z = Lane::ZERO;
        [d[0] - d[2], d[1] + d[2], d[2] - d[1], d[1] - d[3], z, z]
    }
    #[inline(always)]
    fn weight(g: [Lane; 3]) -> [Lane; 6] {
        let z = Lane::ZERO;
        let (even, odd) = (g[0] + g[2], g[1]);
        [g[0], (even + odd) * 0.5, (even - odd) * 0.5, g[2], z, z]
    }
    #[inline(always)]
    fn output(m: [Lane; 6]) -> [Lane; 6] {
        let z = Lane::ZERO;
        [m[0] + m[1] + m[2], m[1] - m[2] - m[3], z, z, z, z]
    }
    #[inline(always)]
    fn output_adjoint(d: [Lane; 6]) -> [Lane; 6] {
        let z = Lane::ZERO;
        [d[0], d[0] + d[1], d[0] - d[1], z - d[1], z, z]
    }
    #[inline(always)]
    fn weight_adjoint(u: [Lane; 6]) -> [Lane; 3] {
        let (s, d) = ((u[1] + u[2]) * 0.5, (u[1] - u[2]) * 0.5);
        [u[0] + s, d, s + u[3]]
    }
}

impl Tile for F4 {
    const M: usize = 4;
    const A: usize = 6;
    #[inline(always)]
    fn input(d: [Lane; 6]) -> [Lane; 6] {
        // Bᵀ rows: [4 0 -5 0 1 0], [0 -4 -4 1 1 0], [0 4 -4 -1 1 0], [0 -2 -1 2 1 0],
        // [0 2 -1 -2 1 0], [0 4 0 -5 0 1].
        let a = d[4] - d[2] * 4.0; // -4 d2 + d4
        let b = d[3] - d[1] * 4.0; // -4 d1 + d3
        let c = d[4] - d[2]; // -d2 + d4
        let e = (d[3] - d[1]) * 2.0; // -2 d1 + 2 d3
        [
            d[0] * 4.0 - d[2] * 5.0 + d[4],
            a + b,
            a - b,
            c + e,
            c - e,
            d[1] * 4.0 - d[3] * 5.0 + d[5],
        ]
    }
    #[inline(always)]
    fn weight(g: [Lane; 3]) -> [Lane; 6] {
        // G rows: [1/4 0 0], [-1/6 -1/6 -1/6], [-1/6 1/6 -1/6], [1/24 1/12 1/6],
        // [1/24 -1/12 1/6], [0 0 1].
        let even = g[0] + g[2];
        let far = g[0] * (1.0 / 24.0) + g[2] * (1.0 / 6.0);
        let mid = g[1] * (1.0 / 12.0);
        [
            g[0] * 0.25,
            (even + g[1]) * (-1.0 / 6.0),
            (even - g[1]) * (-1.0 / 6.0),
            far + mid,
            far - mid,
            g[2],
        ]
    }
    #[inline(always)]
    fn output(m: [Lane; 6]) -> [Lane; 6] {
        // Aᵀ rows: [1 1 1 1 1 0], [0 1 -1 2 -2 0], [0 1 1 4 4 0], [0 1 -1 8 -8 1].
        let (s12, d12) = (m[1] + m[2], m[1] - m[2]);
        let (s34, d34) = (m[3] + m[4], m[3] - m[4]);
        let z = Lane::ZERO;
        [
            m[0] + s12 + s34,
            d12 + d34 * 2.0,
            s12 + s34 * 4.0,
            d12 + d34 * 8.0 + m[5],
            z,
            z,
        ]
    }
    #[inline(always)]
    fn output_adjoint(d: [Lane; 6]) -> [Lane; 6] {
        // Columns of Aᵀ (see `output`): [1 0 0 0], [1 1 1 1], [1 -1 1 -1], [1 2 4 8],
        // [1 -2 4 -8], [0 0 0 1].
        let (even, odd) = (d[0] + d[2], d[1] + d[3]);
        let (even4, odd8) = (d[0] + d[2] * 4.0, d[1] * 2.0 + d[3] * 8.0);
        [
            d[0],
            even + odd,
            even - odd,
            even4 + odd8,
            even4 - odd8,
            d[3],
        ]
    }
    #[inline(always)]
    fn weight_adjoint(u: [Lane; 6]) -> [Lane; 3] {
        // Columns of G (see `weight`): [1/4 -1/6 -1/6 1/24 1/24 0], [0 -1/6 1/6 1/12 -1/12 0],
        // [0 -1/6 -1/6 1/6 1/6 1].
        let (s12, d12) = (u[1] + u[2], u[2] - u[1]);
        let (s34, d34) = (u[3] + u[4], u[3] - u[4]);
        [
            u[0] * 0.25 - s12 * (1.0 / 6.0) + s34 * (1.0 / 24.0),
            d12 * (1.0 / 6.0) + d34 * (1.0 / 12.0),
            (s34 - s12) * (1.0 / 6.0) + u[5],
        ]
    }
}

impl Variant {
    /// Transformed positions per kernel, `A²`: a weight's transform holds this many values
    /// per kernel (16, 36).
    pub(crate) fn positions(self) -> usize {
        match self {
            Variant::F2 => F2::A * F2::A,
            Variant::F4 => F4::A * F4::A,
        }
    }

    /// `winograd-f2`, `winograd-f4` (the profile's kernel names).
    pub(crate) fn name(self) -> &'static str {
        match self {
            Variant::F2 => "winograd-f2",
            Variant::F4 => "winograd-f4",
        }
    }
}

/// Which variant, if any, serves a convolution of `o` output channels: 3x3 kernels, stride
/// 1, padding at most 2 (so that the input gradient is one too), at least 16 input and
/// output channels (narrower products gain nothing from fewer of them). Overridden by the
/// environment variable `R2GRASP_WINOGRAD` (`off`, `f2` or `f4`), read once, for A/B runs.
pub(crate) fn choose(g: &Geometry, o: usize) -> Option<Variant> {
    let fits = (g.kh, g.kw) == (3, 3)
        && g.stride == [1, 1]
        && g.pad[0] <= 2
        && g.pad[1] <= 2
        && g.c >= 16
        && o >= 16
        && g.ho >= 2
        && g.wo >= 2;
    if !fits {
        return None;
    }
    match override_from_env() {
        Some(forced) => forced,
        None => Some(Variant::F4),
    }
}

/// Which variant, if any, computes the weight gradient of a convolution: [`choose`]'s, unless
/// `R2GRASP_WINOGRAD_WEIGHTS` (`off`, `f2`, `f4`; read once) overrides it for this pass alone
/// (an A/B of the weight gradient; `R2GRASP_WINOGRAD` wins over it). F(4x4, 3x3) was the
/// faster on every shape in the training step's profile (2026-12-22, AMD EPYC, 2 threads,
/// weight-gradient seconds F4 / F2 / tap products: layer2's 3x3 0.017 / 0.024 / 0.031, layer3's
/// 0.029 / 0.077 / 0.050, the RPN 0.121 / 0.163 / 0.160): fewer, larger tiles mean smaller
/// transformed operands to write and read.
pub(crate) fn choose_weight_gradient(g: &Geometry, o: usize) -> Option<Variant> {
    let variant = choose(g, o)?;
    match (override_from_env(), weights_override_from_env()) {
        (None, Some(forced)) => forced,
        _ => Some(variant),
    }
}

/// `R2GRASP_WINOGRAD`: `Some(None)` for `off`, `Some(Some(v))` for a variant, `None` when
/// unset or unknown.
fn override_from_env() -> Option<Option<Variant>> {
    static FORCED: std::sync::OnceLock<Option<Option<Variant>>> = std::sync::OnceLock::new();
    *FORCED.get_or_init(|| parse_override("R2GRASP_WINOGRAD"))
}

/// `R2GRASP_WINOGRAD_WEIGHTS`, as [`override_from_env`].
fn weights_override_from_env() -> Option<Option<Variant>> {
    static FORCED: std::sync::OnceLock<Option<Option<Variant>>> = std::sync::OnceLock::new();
    *FORCED.get_or_init(|| parse_override("R2GRASP_WINOGRAD_WEIGHTS"))
}

fn parse_override(var: &str) -> Option<Option<Variant>> {
    match std::env::var(var).ok()?.as_str() {
        "off" => Some(None),
        "f2" => Some(Some(Variant::F2)),
        "f4" => Some(Some(Variant::F4)),
        _ => None,
    }
}

/// The kernels a call convolves with, `(out, in)` → 9 taps: a weight `[O, C, 3, 3]` itself,
/// or turned by 180° with its channel axes swapped (the input gradient's: kernel `(c, o)` is
/// `weight[o][c]` turned), read in place.
#[derive(Debug, Clone, Copy)]
enum Kernels<'a> {
    Plain(&'a [f32]),
    /// The weight, and its `C` (the outputs of the turned convolution).
    Turned(&'a [f32], usize),
    /// The weight and its transform `[O, A², C]` ([`transformed_weights`]), made before.
    Prepared(&'a [f32], &'a [f32]),
}

impl Kernels<'_> {
    /// Tap `t` (`i·3 + j`) of kernel `(out, in)` of a convolution with `ins` inputs.
    #[inline(always)]
    fn tap(&self, out: usize, input: usize, ins: usize, t: usize) -> f32 {
        match *self {
            Kernels::Plain(w) | Kernels::Prepared(w, _) => w[(out * ins + input) * 9 + t],
            Kernels::Turned(w, outs) => w[(input * outs + out) * 9 + 8 - t],
        }
    }
}

/// `conv2d(x, weight)·scale + bias` then `then`, as [`super::taps::forward`] computes it,
/// for a 3x3 stride-1 convolution ([`choose`]); with `transformed`, the weight's
/// [`transformed_weights`] for `variant`, made before (kept by [`super::weight_cache`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn forward(
    variant: Variant,
    x: &[f32],
    n: usize,
    weight: &[f32],
    transformed: Option<&[f32]>,
    scale: &[f32],
    bias: &[f32],
    g: &Geometry,
    then: Then<&[f32]>,
) -> Vec<f32> {
    assert_eq!(weight.len(), bias.len() * g.c * 9, "winograd: weight size");
    let kernels = match transformed {
        Some(u) => {
            assert_eq!(
                u.len(),
                weight.len() / 9 * variant.positions(),
                "winograd: transformed size"
            );
            Kernels::Prepared(weight, u)
        }
        None => Kernels::Plain(weight),
    };
    match variant {
        Variant::F2 => forward_with::<F2>(x, n, kernels, scale, bias, g, then),
        Variant::F4 => forward_with::<F4>(x, n, kernels, scale, bias, g, then),
    }
}

/// `U: [O, A², C]`, the transform `G g Gᵀ` of every kernel of `weight: [O, C, 3, 3]` that
/// [`forward`] multiplies with (made there chunk by chunk of output channels otherwise).
pub(super) fn transformed_weights(variant: Variant, weight: &[f32], c: usize) -> Vec<f32> {
    let o = weight.len() / (c * 9).max(1);
    let kernels = Kernels::Plain(weight);
    match variant {
        Variant::F2 => transform_weights::<F2>(kernels, 0, o, c),
        Variant::F4 => transform_weights::<F4>(kernels, 0, o, c),
    }
}

/// The input gradient of a 3x3 stride-1 convolution ([`choose`]) for the output gradient
/// `dy: [N, O, H', W']`: the convolution of `dy` with the kernel turned by 180° and its
/// channel axes swapped, padded by `2 − pad`, which is again a 3x3 stride-1 convolution.
pub(super) fn input_gradient(
    variant: Variant,
    dy: &[f32],
    n: usize,
    weight: &[f32],
    g: &Geometry,
) -> Vec<f32> {
    let o = weight.len() / (g.c * 9);
    let back = Geometry {
        c: o,
        h: g.ho,
        w: g.wo,
        kh: 3,
        kw: 3,
        stride: [1, 1],
        pad: [2 - g.pad[0], 2 - g.pad[1]],
        ho: g.h,
        wo: g.w,
    };
    let ones = vec![1.0f32; g.c];
    let zeros = vec![0.0f32; g.c];
    let kernels = Kernels::Turned(weight, g.c);
    match variant {
        Variant::F2 => forward_with::<F2>(dy, n, kernels, &ones, &zeros, &back, Then::Nothing),
        Variant::F4 => forward_with::<F4>(dy, n, kernels, &ones, &zeros, &back, Then::Nothing),
    }
}

/// The weight gradient `[O, C, 3, 3]` of a 3x3 stride-1 convolution ([`choose`]) of
/// `x: [N, C, H, W]` for the output gradient `dy: [N, O, H', W']`.
///
/// Per tile the forward pass is `Y = Aᵀ (U ⊙ V) A` with `U = G g Gᵀ` and `V = Bᵀ d B`, so
/// the gradient of the products is `dP = A dY Aᵀ` and `dU = Σ_tiles dP ⊙ V`: one product per
/// transformed position `k`, `dU_k = dP_k · V_kᵀ` (`[O, tiles] x [tiles, C]`, the tiles as
/// the inner dimension), then `dg = Gᵀ dU G` per kernel. Image by image (the last step is
/// linear, so each image's `dU` is carried back and added), the output channels in chunks
/// whose `dU` stays within [`WEIGHT_CHUNK_FLOATS`]: the RPN's (1024 x 1024, F(4x4, 3x3))
/// holds one image's transformed input (9.4 MB), a chunk's transformed output gradient
/// (1 MB) and its `dU` (16 MB) at a time.
pub(super) fn weight_gradient(
    variant: Variant,
    x: &[f32],
    n: usize,
    dy: &[f32],
    o: usize,
    g: &Geometry,
) -> Vec<f32> {
    match variant {
        Variant::F2 => weight_gradient_with::<F2>(x, n, dy, o, g),
        Variant::F4 => weight_gradient_with::<F4>(x, n, dy, o, g),
    }
}

fn weight_gradient_with<T: Tile>(
    x: &[f32],
    n: usize,
    dy: &[f32],
    o: usize,
    g: &Geometry,
) -> Vec<f32> {
    let (m, a) = (T::M, T::A);
    let positions = a * a;
    let c = g.c;
    let (chw, out_positions) = (c * g.h * g.w, g.ho * g.wo);
    assert_eq!(x.len(), n * chw, "winograd: input size");
    assert_eq!(
        dy.len(),
        n * o * out_positions,
        "winograd: output gradient size"
    );
    let mut dw = vec![0.0f32; o * c * 9];
    if dw.is_empty() || out_positions == 0 {
        return dw;
    }
    let (th, tw) = (g.ho.div_ceil(m), g.wo.div_ceil(m));
    let tiles = th * tw;
    let row = tiles.next_multiple_of(LANES);
    let chunk = chunk_channels(o, c, positions);
    let mut v = vec![0.0f32; c * positions * row];
    let mut dp = vec![0.0f32; chunk * positions * row];
    let mut du = vec![0.0f32; positions * chunk * c];
    for image in 0..n {
        v.par_chunks_mut(positions * row)
            .enumerate()
            .for_each(|(ch, out)| {
                let plane = &x[image * chw + ch * g.h * g.w..][..g.h * g.w];
                transform_plane::<T>(plane, g, tw, tiles, out, row);
            });
        for c0 in (0..o).step_by(chunk) {
            let cn = chunk.min(o - c0);
            let dp = &mut dp[..cn * positions * row];
            dp.par_chunks_mut(positions * row)
                .enumerate()
                .for_each(|(k, out)| {
                    let plane = &dy[(image * o + c0 + k) * out_positions..][..out_positions];
                    transform_gradient_plane::<T>(plane, g, tw, tiles, out, row);
                });
            let du = &mut du[..positions * cn * c];
            du.par_chunks_mut(cn * c).enumerate().for_each(|(k, dst)| {
                // dU_k = dP_k · V_kᵀ: [cn, tiles] x [tiles, C].
                let lhs = View::rows(k * row, cn, tiles, positions * row);
                let rhs = View::rows(k * row, c, tiles, positions * row).t();
                matmul(
                    (dst, View::rows(0, cn, c, c)),
                    (dp, lhs),
                    (&v, rhs),
                    false,
                    Threads::One,
                );
            });
            let du = &*du;
            dw[c0 * c * 9..(c0 + cn) * c * 9]
                .par_chunks_mut(c * 9)
                .enumerate()
                .for_each(|(k, kernels)| untransform_weights::<T>(du, cn, k, c, kernels));
        }
    }
    dw
}

/// `A dY Aᵀ` of every `M x M` tile of one channel's output gradient `plane: [H', W']` (zeros
/// past its edges) into `out: [A², row]` (position-major, one tile per column).
fn transform_gradient_plane<T: Tile>(
    plane: &[f32],
    g: &Geometry,
    tw: usize,
    tiles: usize,
    out: &mut [f32],
    row: usize,
) {
    let (m, a) = (T::M, T::A);
    for group in (0..tiles).step_by(LANES) {
        let mut d = [Lane::ZERO; 16]; // [M][M]
        for l in 0..LANES.min(tiles - group) {
            let t = group + l;
            let (ty, tx) = (t / tw, t % tw);
            for i in 0..m.min(g.ho - ty * m) {
                let src = &plane[(ty * m + i) * g.wo + tx * m..];
                for (j, val) in src.iter().take(m.min(g.wo - tx * m)).enumerate() {
                    d[i * 4 + j].0[l] = *val;
                }
            }
        }
        // Columns (A d), then rows ((A d) Aᵀ).
        let mut cols = [Lane::ZERO; 24]; // [A][M]
        for j in 0..m {
            let t = T::output_adjoint(std::array::from_fn(|i| {
                if i < m { d[i * 4 + j] } else { Lane::ZERO }
            }));
            for (xi, val) in t.iter().enumerate().take(a) {
                cols[xi * 4 + j] = *val;
            }
        }
        for xi in 0..a {
            let t = T::output_adjoint(std::array::from_fn(|j| {
                if j < m { cols[xi * 4 + j] } else { Lane::ZERO }
            }));
            for (nu, val) in t.iter().enumerate().take(a) {
                out[(xi * a + nu) * row + group..][..LANES].copy_from_slice(&val.0);
            }
        }
    }
}

/// Adds `Gᵀ dU G` of output channel `k` of a chunk's `du: [A², cn, C]` into its kernels
/// `[C, 3, 3]`, `LANES` input channels at a time.
fn untransform_weights<T: Tile>(du: &[f32], cn: usize, k: usize, c: usize, kernels: &mut [f32]) {
    let a = T::A;
    for c0 in (0..c).step_by(LANES) {
        let lanes = LANES.min(c - c0);
        let mut u = [Lane::ZERO; 36]; // [A][A]
        for (pos, lane) in u.iter_mut().enumerate().take(a * a) {
            lane.0[..lanes].copy_from_slice(&du[(pos * cn + k) * c + c0..][..lanes]);
        }
        // Columns (Gᵀ u), then rows ((Gᵀ u) G).
        let mut cols = [[Lane::ZERO; 6]; 3]; // [3][A]
        for nu in 0..a {
            let t = T::weight_adjoint(std::array::from_fn(|xi| {
                if xi < a { u[xi * a + nu] } else { Lane::ZERO }
            }));
            for (i, val) in t.iter().enumerate() {
                cols[i][nu] = *val;
            }
        }
        for (i, col) in cols.iter().enumerate() {
            let t = T::weight_adjoint(*col);
            for (j, val) in t.iter().enumerate() {
                for (l, v) in val.0[..lanes].iter().enumerate() {
                    kernels[(c0 + l) * 9 + i * 3 + j] += v;
                }
            }
        }
    }
}

thread_local! {
    /// Each thread's products for one task, kept between tasks and calls (every element is
    /// written before it is read).
    static PRODUCTS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Floats of transformed weights at a time: the output channels are taken in chunks whose
/// `[chunk, A², C]` weights stay within this (16 MiB), so that the RPN's 1024 x 1024 kernels
/// (151 MB transformed for F(4x4, 3x3)) never exist transformed all at once.
const WEIGHT_CHUNK_FLOATS: usize = 1 << 22;

/// Floats of one task's products: about what one core's L2 holds beside the products'
/// packed operands.
const TASK_FLOATS: usize = 1 << 18;

/// Tiles per task where an image has them, see [`tiling`].
const MIN_TASK_TILES: usize = 64;

/// Output channels per task at least, when channels are split for parallelism.
const MIN_TASK_CHANNELS: usize = 32;

/// Output channels per chunk of transformed weights: a multiple of 32 within
/// [`WEIGHT_CHUNK_FLOATS`] (at least 32), the chunks as even as that allows.
fn chunk_channels(o: usize, c: usize, positions: usize) -> usize {
    let most = (WEIGHT_CHUNK_FLOATS / (positions * c).max(1)) / 32 * 32;
    let chunks = o.div_ceil(most.max(32));
    o.div_ceil(chunks).next_multiple_of(32).min(o).max(1)
}

/// `(output channels, tile rows)` per task for a chunk of `o` output channels. Each task's
/// products are `[channels, C]` by `[C, tiles]`: at least [`MIN_TASK_TILES`] tiles where
/// the image has them (a product packs its `[channels, C]` operand once per call, so narrow
/// ones spend their time packing), more while its products stay within [`TASK_FLOATS`]; the
/// channels split into blocks when there are fewer than two such tasks per thread (the
/// 32x32 maps of layer3 and the RPN: 64 tiles of F(4x4, 3x3) per image).
fn tiling(n: usize, o: usize, th: usize, tw: usize, positions: usize) -> (usize, usize) {
    let threads = rayon::current_num_threads().max(1);
    let wanted = 2 * threads;
    let min_rows = MIN_TASK_TILES.div_ceil(tw.max(1)).clamp(1, th.max(1));
    let row_tasks = n * th.div_ceil(min_rows);
    let mut o_block = o;
    if row_tasks < wanted {
        let split = wanted.div_ceil(row_tasks);
        o_block = o
            .div_ceil(split)
            .next_multiple_of(16)
            .max(MIN_TASK_CHANNELS)
            .min(o);
    }
    let o_blocks = o.div_ceil(o_block);
    let per_tile_row = positions * tw.next_multiple_of(LANES) * o_block;
    let by_cache = (TASK_FLOATS / per_tile_row.max(1)).max(min_rows);
    let by_threads = (n * o_blocks * th).div_ceil(wanted).max(min_rows);
    (o_block, by_cache.min(by_threads).clamp(1, th.max(1)))
}

/// One task: image, tile rows `ty0..ty0 + tile_rows`, output channels `o0..o0 + on` (of
/// the whole output), and its output rows, one slice per channel.
struct Task<'a> {
    image: usize,
    ty0: usize,
    tile_rows: usize,
    o0: usize,
    on: usize,
    outs: Vec<&'a mut [f32]>,
}

fn forward_with<T: Tile>(
    x: &[f32],
    n: usize,
    kernels: Kernels,
    scale: &[f32],
    bias: &[f32],
    g: &Geometry,
    then: Then<&[f32]>,
) -> Vec<f32> {
    let (m, a) = (T::M, T::A);
    let positions = a * a;
    let o = bias.len();
    let c = g.c;
    assert_eq!(scale.len(), o, "winograd: scale size");
    assert_eq!(x.len(), n * c * g.h * g.w, "winograd: input size");
    let (th, tw) = (g.ho.div_ceil(m), g.wo.div_ceil(m));
    let out_positions = g.ho * g.wo;
    let mut y = vec![0.0f32; n * o * out_positions];
    if let Then::AddRelu(r) = then {
        assert_eq!(r.len(), y.len(), "winograd: residual size");
    }
    if y.is_empty() || c == 0 {
        return y;
    }
    // The transformed input of every image once, `[N, C, A², row]`: one row of tiles per
    // position, zeros past the last tile (a task's lanes may read up to LANES past its own).
    let tiles_per_image = th * tw;
    let row = tiles_per_image.next_multiple_of(LANES) + LANES;
    let mut v = vec![0.0f32; n * c * positions * row];
    let chw = g.h * g.w;
    v.par_chunks_mut(positions * row)
        .enumerate()
        .for_each(|(index, out)| {
            let (image, ch) = (index / c, index % c);
            let plane = &x[(image * c + ch) * chw..][..chw];
            transform_plane::<T>(plane, g, tw, tiles_per_image, out, row);
        });
    let chunk = chunk_channels(o, c, positions);
    // Few tiles and channels per chunk (the RPN: 64 tiles, 96-channel chunks) run each
    // chunk's products position by position across threads instead, then the output
    // transform channel block by channel block.
    let (fused_block, fused_rows) = tiling(n, chunk.min(o), th, tw, positions);
    let by_position = n * th.div_ceil(fused_rows) * chunk.min(o).div_ceil(fused_block)
        < 2 * rayon::current_num_threads()
        || fused_block < 64.min(o);
    let (o_block, tile_rows) = if by_position {
        (16.min(o), th)
    } else {
        (fused_block, fused_rows)
    };
    let row_blocks = th.div_ceil(tile_rows);
    // Tasks chunk by chunk, then image, channel block and tile rows.
    let mut tasks: Vec<Vec<Task>> = Vec::new();
    let mut block_of = vec![(0usize, 0usize); o]; // (chunk, index of the channel's block)
    for (ci, c0) in (0..o).step_by(chunk).enumerate() {
        let cn = chunk.min(o - c0);
        let mut list = Vec::new();
        for image in 0..n {
            for (bi, b0) in (0..cn).step_by(o_block).enumerate() {
                if image == 0 {
                    for slot in &mut block_of[c0 + b0..c0 + (b0 + o_block).min(cn)] {
                        *slot = (ci, bi);
                    }
                }
                for k in 0..row_blocks {
                    let ty0 = k * tile_rows;
                    list.push(Task {
                        image,
                        ty0,
                        tile_rows: tile_rows.min(th - ty0),
                        o0: c0 + b0,
                        on: o_block.min(cn - b0),
                        outs: Vec::with_capacity(o_block),
                    });
                }
            }
        }
        tasks.push(list);
    }
    let blocks_per_chunk: Vec<usize> = (0..o)
        .step_by(chunk)
        .map(|c0| chunk.min(o - c0).div_ceil(o_block))
        .collect();
    for (index, channel) in y.chunks_mut(out_positions).enumerate() {
        let (image, oc) = (index / o, index % o);
        let (ci, bi) = block_of[oc];
        let first = (image * blocks_per_chunk[ci] + bi) * row_blocks;
        let mut rest = channel;
        for task in &mut tasks[ci][first..][..row_blocks] {
            let rows = ((task.ty0 + task.tile_rows) * m).min(g.ho) - task.ty0 * m;
            let (head, tail) = rest.split_at_mut(rows * g.wo);
            task.outs.push(head);
            rest = tail;
        }
    }
    for (ci, list) in tasks.into_iter().enumerate() {
        let c0 = ci * chunk;
        let cn = chunk.min(o - c0);
        let u: Cow<[f32]> = match kernels {
            Kernels::Prepared(_, all) => {
                Cow::Borrowed(&all[c0 * positions * c..][..cn * positions * c])
            }
            _ => Cow::Owned(transform_weights::<T>(kernels, c0, cn, c)),
        };
        if by_position {
            // Per image: the products of every position `[A², cn, padded]`, then the tasks
            // (channel blocks of all rows) read their rows of them.
            let padded = tiles_per_image.next_multiple_of(LANES);
            let mut prod = vec![0.0f32; positions * cn * padded];
            let mut list = list.into_iter().peekable();
            for image in 0..n {
                let image_v = &v[image * c * positions * row..][..c * positions * row];
                prod.par_chunks_mut(cn * padded)
                    .enumerate()
                    .for_each(|(k, dst)| {
                        let lhs = View {
                            offset: k * c,
                            rows: cn,
                            cols: c,
                            row_stride: positions * c,
                            col_stride: 1,
                        };
                        let rhs = View {
                            offset: k * row,
                            rows: c,
                            cols: padded,
                            row_stride: positions * row,
                            col_stride: 1,
                        };
                        matmul(
                            (dst, View::rows(0, cn, padded, padded)),
                            (&u, lhs),
                            (image_v, rhs),
                            false,
                            Threads::One,
                        );
                    });
                let mine: Vec<Task> =
                    std::iter::from_fn(|| list.next_if(|task| task.image == image)).collect();
                mine.into_par_iter().for_each(|task| {
                    let first = task.o0 - c0;
                    let layout = (cn, first, padded);
                    write_outputs::<T>(task, &prod, layout, tw, g, scale, bias, then, o);
                });
            }
            continue;
        }
        list.into_par_iter().for_each(|task| {
            let tiles = task.tile_rows * tw;
            let padded = tiles.next_multiple_of(LANES);
            let t0 = task.ty0 * tw;
            PRODUCTS.with_borrow_mut(|prod| {
                if prod.len() < positions * task.on * padded {
                    prod.resize(positions * task.on * padded, 0.0);
                }
                let prod = &mut prod[..positions * task.on * padded];
                let image_v = &v[task.image * c * positions * row..][..c * positions * row];
                for k in 0..positions {
                    let lhs = View {
                        offset: (task.o0 - c0) * positions * c + k * c,
                        rows: task.on,
                        cols: c,
                        row_stride: positions * c,
                        col_stride: 1,
                    };
                    let rhs = View {
                        offset: k * row + t0,
                        rows: c,
                        cols: padded,
                        row_stride: positions * row,
                        col_stride: 1,
                    };
                    matmul(
                        (
                            &mut *prod,
                            View::rows(k * task.on * padded, task.on, padded, padded),
                        ),
                        (&u, lhs),
                        (image_v, rhs),
                        false,
                        Threads::One,
                    );
                }
                let layout = (task.on, 0, padded);
                write_outputs::<T>(task, prod, layout, tw, g, scale, bias, then, o);
            });
        });
    }
    y
}

/// A task's outputs from products `prod: [A², rows, padded]` whose rows `first..first + on`
/// are the task's channels (`layout = (rows, first, padded)`): `Aᵀ M A`, then the scale, the
/// bias and `then`, into its rows of each channel.
#[allow(clippy::too_many_arguments)]
fn write_outputs<T: Tile>(
    task: Task,
    prod: &[f32],
    (k_rows, first, padded): (usize, usize, usize),
    tw: usize,
    g: &Geometry,
    scale: &[f32],
    bias: &[f32],
    then: Then<&[f32]>,
    o: usize,
) {
    let (m, positions) = (T::M, T::A * T::A);
    let out_positions = g.ho * g.wo;
    let tiles = task.tile_rows * tw;
    let row0 = task.ty0 * m;
    let rectify = |v: f32| if v < 0.0 { 0.0 } else { v };
    for (k, out) in task.outs.into_iter().enumerate() {
        let oc = task.o0 + k;
        let (sa, sb) = (scale[oc], bias[oc]);
        let residual = match then {
            Then::AddRelu(r) => &r[(task.image * o + oc) * out_positions..][..out_positions],
            _ => &[][..],
        };
        for group in (0..tiles).step_by(LANES) {
            let mut mm = [Lane::ZERO; 36];
            for (kk, lane) in mm.iter_mut().enumerate().take(positions) {
                lane.0
                    .copy_from_slice(&prod[(kk * k_rows + first + k) * padded + group..][..LANES]);
            }
            let ys = untransform::<T>(&mm);
            for l in 0..LANES.min(tiles - group) {
                let t = group + l;
                let (ty, tx) = (t / tw, t % tw);
                for i in 0..m {
                    // The row within the task's output rows.
                    let r = ty * m + i;
                    if row0 + r >= g.ho {
                        break;
                    }
                    for j in 0..m {
                        let col = tx * m + j;
                        if col >= g.wo {
                            break;
                        }
                        let s = ys[i * 4 + j].0[l] * sa + sb;
                        out[r * g.wo + col] = match then {
                            Then::Nothing => s,
                            Then::Relu => rectify(s),
                            Then::AddRelu(_) => rectify(s + residual[(row0 + r) * g.wo + col]),
                        };
                    }
                }
            }
        }
    }
}

/// `U: [count, A², C]`: `G g Gᵀ` of kernels `(out, c)` for `out` in `start..start + count`,
/// `LANES` input channels at a time.
fn transform_weights<T: Tile>(kernels: Kernels, start: usize, count: usize, c: usize) -> Vec<f32> {
    let positions = T::A * T::A;
    let mut u = vec![0.0f32; count * positions * c];
    u.par_chunks_mut(positions * c)
        .enumerate()
        .for_each(|(index, row)| {
            let out = start + index;
            for c0 in (0..c).step_by(LANES) {
                let lanes = LANES.min(c - c0);
                let mut k = [[Lane::ZERO; 3]; 3];
                for l in 0..lanes {
                    for (i, taps) in k.iter_mut().enumerate() {
                        for (j, tap) in taps.iter_mut().enumerate() {
                            tap.0[l] = kernels.tap(out, c0 + l, c, i * 3 + j);
                        }
                    }
                }
                // Columns first (G g), then rows ((G g) Gᵀ).
                let mut cols = [[Lane::ZERO; 3]; 6];
                for j in 0..3 {
                    let t = T::weight([k[0][j], k[1][j], k[2][j]]);
                    for (xi, v) in t.iter().enumerate().take(T::A) {
                        cols[xi][j] = *v;
                    }
                }
                for (xi, col) in cols.iter().enumerate().take(T::A) {
                    let t = T::weight(*col);
                    for (nu, v) in t.iter().enumerate().take(T::A) {
                        let dst = &mut row[(xi * T::A + nu) * c + c0..][..lanes];
                        dst.copy_from_slice(&v.0[..lanes]);
                    }
                }
            }
        });
    u
}

/// `Bᵀ d B` of every tile's patch of one channel `plane: [H, W]` into `out: [A², row]`
/// (position-major, one tile per column), zeros past `tiles`.
fn transform_plane<T: Tile>(
    plane: &[f32],
    g: &Geometry,
    tw: usize,
    tiles: usize,
    out: &mut [f32],
    row: usize,
) {
    let (m, a) = (T::M, T::A);
    let [ph, pw] = g.pad;
    for group in (0..tiles).step_by(LANES) {
        let mut d = [Lane::ZERO; 36];
        for l in 0..LANES.min(tiles - group) {
            let t = group + l;
            let (ty, tx) = (t / tw, t % tw);
            // Patch origin in input coordinates (may be negative: padding).
            let y0 = (ty * m) as isize - ph as isize;
            let x0 = (tx * m) as isize - pw as isize;
            let inside = y0 >= 0 && x0 >= 0 && y0 as usize + a <= g.h && x0 as usize + a <= g.w;
            if inside {
                let (y0, x0) = (y0 as usize, x0 as usize);
                for i in 0..a {
                    let src = &plane[(y0 + i) * g.w + x0..][..a];
                    for (j, val) in src.iter().enumerate() {
                        d[i * 6 + j].0[l] = *val;
                    }
                }
            } else {
                for i in 0..a {
                    let iy = y0 + i as isize;
                    if iy < 0 || iy >= g.h as isize {
                        continue;
                    }
                    for j in 0..a {
                        let ix = x0 + j as isize;
                        if ix < 0 || ix >= g.w as isize {
                            continue;
                        }
                        d[i * 6 + j].0[l] = plane[iy as usize * g.w + ix as usize];
                    }
                }
            }
        }
        // Columns (Bᵀ d), then rows ((Bᵀ d) B).
        let mut cols = [Lane::ZERO; 36];
        for j in 0..a {
            let t = T::input(std::array::from_fn(|i| d[i * 6 + j]));
            for (xi, val) in t.iter().enumerate().take(a) {
                cols[xi * 6 + j] = *val;
            }
        }
        for xi in 0..a {
            let t = T::input(std::array::from_fn(|j| cols[xi * 6 + j]));
            for (nu, val) in t.iter().enumerate().take(a) {
                out[(xi * a + nu) * row + group..][..LANES].copy_from_slice(&val.0);
            }
        }
    }
}

/// `Aᵀ M A` of `LANES` tiles' products `mm[k]` (`k = ξ·A + ν`): the `M x M` outputs at
/// `i·4 + j`.
#[inline(always)]
fn untransform<T: Tile>(mm: &[Lane; 36]) -> [Lane; 16] {
    let (m, a) = (T::M, T::A);
    let mut cols = [Lane::ZERO; 24]; // [M][A]
    for nu in 0..a {
        let t = T::output(std::array::from_fn(|xi| {
            if xi < a { mm[xi * a + nu] } else { Lane::ZERO }
        }));
        for (i, val) in t.iter().enumerate().take(m) {
            cols[i * 6 + nu] = *val;
        }
    }
    let mut out = [Lane::ZERO; 16];
    for i in 0..m {
        let t = T::output(std::array::from_fn(|nu| cols[i * 6 + nu]));
        for (j, val) in t.iter().enumerate().take(m) {
            out[i * 4 + j] = *val;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::ops::ConvOptions;

    /// The one-dimensional identity each variant rests on: for any `d` (A values) and `g`
    /// (3), `Aᵀ[(G g) ⊙ (Bᵀ d)]` is the correlation `y_i = Σ_u d_{i+u} g_u`.
    fn one_dimensional<T: Tile>() {
        let lane = |v: f32| Lane([v; LANES]);
        for seed in 0..20u32 {
            let value = |k: u32| ((seed * 31 + k * 17) % 13) as f32 - 6.0;
            let d: [f32; 6] = std::array::from_fn(|i| value(i as u32));
            let g: [f32; 3] = std::array::from_fn(|i| value(10 + i as u32) * 0.5);
            let vd = T::input(std::array::from_fn(|i| lane(d[i])));
            let ug = T::weight(std::array::from_fn(|i| lane(g[i])));
            let prod: [Lane; 6] = std::array::from_fn(|k| {
                if k < T::A {
                    Lane([vd[k].0[0] * ug[k].0[0]; LANES])
                } else {
                    Lane::ZERO
                }
            });
            let y = T::output(prod);
            for i in 0..T::M {
                let want: f32 = (0..3).map(|u| d[i + u] * g[u]).sum();
                assert!(
                    (y[i].0[0] - want).abs() <= 1e-4 * (1.0 + want.abs()),
                    "F{}: y{i} = {} want {want}",
                    T::M,
                    y[i].0[0]
                );
            }
        }
    }

    #[test]
    fn the_transforms_compute_a_correlation() {
        one_dimensional::<F2>();
        one_dimensional::<F4>();
    }

    /// The weight gradient's transforms are the adjoints of the forward ones:
    /// `⟨A d, p⟩ = ⟨d, Aᵀ p⟩` and `⟨Gᵀ u, g⟩ = ⟨u, G g⟩` for any vectors (integer data:
    /// exact up to the thirds and sixths of F(4x4)'s G).
    fn adjoints<T: Tile>() {
        let lane = |v: f32| Lane([v; LANES]);
        let dot = |a: &[Lane], b: &[Lane]| -> f64 {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.0[0] as f64 * y.0[0] as f64)
                .sum()
        };
        for seed in 0..20u32 {
            let value = |k: u32| lane(((seed * 37 + k * 11) % 15) as f32 - 7.0);
            let d: [Lane; 6] = std::array::from_fn(|i| {
                if i < T::M {
                    value(i as u32)
                } else {
                    Lane::ZERO
                }
            });
            let p: [Lane; 6] = std::array::from_fn(|i| {
                if i < T::A {
                    value(20 + i as u32)
                } else {
                    Lane::ZERO
                }
            });
            let (lhs, rhs) = (dot(&T::output_adjoint(d), &p), dot(&d, &T::output(p)));
            assert!((lhs - rhs).abs() <= 1e-9, "F{} A: {lhs} vs {rhs}", T::M);
            let g: [Lane; 3] = std::array::from_fn(|i| value(40 + i as u32));
            let (lhs, rhs) = (dot(&T::weight_adjoint(p), &g), dot(&p, &T::weight(g)));
            assert!(
                (lhs - rhs).abs() <= 1e-4 * (1.0 + rhs.abs()),
                "F{} G: {lhs} vs {rhs}",
                T::M
            );
        }
    }

    #[test]
    fn the_weight_gradient_transforms_are_the_adjoints() {
        adjoints::<F2>();
        adjoints::<F4>();
    }

    /// A deterministic pseudo-random value in [-1, 1).
    fn noise(seed: u64, len: usize) -> Vec<f32> {
        let mut rng = grasp_geom::rng::SplitMix64::new(seed);
        (0..len).map(|_| rng.uniform(-1.0, 1.0) as f32).collect()
    }

    /// `max |a − b| / max |b|`.
    fn relative(a: &[f32], b: &[f32]) -> f64 {
        assert_eq!(a.len(), b.len());
        let err = a
            .iter()
            .zip(b)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .fold(0.0, f64::max);
        let size = b.iter().map(|b| (*b as f64).abs()).fold(0.0, f64::max);
        err / size.max(f64::MIN_POSITIVE)
    }

    fn geometry(n: usize, c: usize, h: usize, w: usize, pad: usize) -> Geometry {
        Geometry::new(
            [n, c, h, w],
            [1, c, 3, 3],
            &ConvOptions::new([1, 1], [pad, pad], [1, 1], 1),
        )
    }

    #[test]
    fn small_odd_shapes_match_the_direct_convolution_with_every_epilogue() {
        // Sizes that leave partial tiles at the right and bottom edges, padding 0, 1 and 2,
        // two images, a channel count that is not a multiple of the lanes.
        for (n, c, o, h, w, pad) in [
            (2, 17, 19, 9, 11, 1),
            (1, 16, 16, 7, 5, 0),
            (1, 20, 18, 6, 13, 2),
            (2, 33, 40, 2, 3, 1),
        ] {
            let g = geometry(n, c, h, w, pad);
            let x = noise(1, n * c * h * w);
            let wt = noise(2, o * c * 9);
            let scale = noise(3, o);
            let bias = noise(4, o);
            let residual = noise(5, n * o * g.ho * g.wo);
            let dy = noise(6, n * o * g.ho * g.wo);
            let want = super::super::taps::backward(&x, n, &wt, &dy, &g, false, true).1;
            for variant in [Variant::F2, Variant::F4] {
                let got = weight_gradient(variant, &x, n, &dy, o, &g);
                let err = relative(&got, want.as_ref().unwrap());
                assert!(
                    err <= 1e-5,
                    "{variant:?} {n}x{c}x{h}x{w} pad {pad} -> {o} dw: {err:e}"
                );
            }
            for then in [Then::Nothing, Then::Relu, Then::AddRelu(&residual[..])] {
                let want = super::super::taps::forward(&x, n, &wt, &scale, &bias, &g, then);
                for variant in [Variant::F2, Variant::F4] {
                    let got = forward(variant, &x, n, &wt, None, &scale, &bias, &g, then);
                    let err = relative(&got, &want);
                    assert!(
                        err <= 1e-5,
                        "{variant:?} {n}x{c}x{h}x{w} pad {pad} -> {o}: {err:e}"
                    );
                    // With the transform made before (the weight cache's), bit for bit the same.
                    let u = transformed_weights(variant, &wt, c);
                    let prepared = forward(variant, &x, n, &wt, Some(&u), &scale, &bias, &g, then);
                    assert_eq!(
                        prepared, got,
                        "{variant:?} {n}x{c}x{h}x{w}: prepared weights"
                    );
                }
            }
        }
    }

    #[test]
    fn every_resnet50_shape_matches_the_direct_convolution() {
        // The 3x3 stride-1 convolutions of ResNet-50 C4 and the RPN at 512 px (layer1 64 ch
        // at 128x128, layer2 128 at 64x64, layer3 256 at 32x32, the RPN 1024 at 32x32), and
        // an odd-sized input (500x375 px: layer3 at 32x24): forward, input gradient and
        // weight gradient, against the shifted-tap products, within 1e-4 of the output's largest value.
        // Inputs like a network's: ReLU outputs (non-negative), weights ~ He init.
        for (c, o, h, w) in [
            (64, 64, 128, 128),
            (128, 128, 64, 64),
            (256, 256, 32, 32),
            (1024, 1024, 32, 32),
            (256, 256, 32, 24),
        ] {
            let g = geometry(1, c, h, w, 1);
            let x: Vec<f32> = noise(6, c * h * w).iter().map(|v| v.max(0.0)).collect();
            let std = (2.0 / (9.0 * c as f32)).sqrt();
            let wt: Vec<f32> = noise(7, o * c * 9).iter().map(|v| v * std * 1.7).collect();
            let ones = vec![1.0f32; o];
            let zeros = vec![0.0f32; o];
            let want = super::super::taps::forward(&x, 1, &wt, &ones, &zeros, &g, Then::Nothing);
            let dy = noise(8, o * g.ho * g.wo);
            let (dx_want, dw_want) = super::super::taps::backward(&x, 1, &wt, &dy, &g, true, true);
            let (dx_want, dw_want) = (dx_want.unwrap(), dw_want.unwrap());
            for variant in [Variant::F2, Variant::F4] {
                let got = forward(variant, &x, 1, &wt, None, &ones, &zeros, &g, Then::Nothing);
                let err = relative(&got, &want);
                assert!(err <= 1e-4, "{variant:?} {c}->{o} @{h}x{w}: {err:e}");
                // The transform made before (the weight cache's; the RPN's in several chunks
                // of output channels): the same values bit for bit.
                let u = transformed_weights(variant, &wt, c);
                let prepared = forward(
                    variant,
                    &x,
                    1,
                    &wt,
                    Some(&u),
                    &ones,
                    &zeros,
                    &g,
                    Then::Nothing,
                );
                assert_eq!(
                    prepared, got,
                    "{variant:?} {c}->{o} @{h}x{w}: prepared weights"
                );
                let dx = input_gradient(variant, &dy, 1, &wt, &g);
                let err = relative(&dx, &dx_want);
                assert!(err <= 1e-4, "{variant:?} {c}->{o} @{h}x{w} dx: {err:e}");
                let dw = weight_gradient(variant, &x, 1, &dy, o, &g);
                let err = relative(&dw, &dw_want);
                assert!(err <= 1e-4, "{variant:?} {c}->{o} @{h}x{w} dw: {err:e}");
            }
        }
    }

    #[test]
    fn any_thread_count_gives_the_same_result() {
        // The work split follows rayon's thread count (tasks, channel chunks, the
        // position-parallel mode of the RPN-like shape): 1, 2, 3 and 16 threads agree with
        // the direct convolution and with each other (forward and weight gradient), on a many-tile shape (layer1-like)
        // and a few-tile wide one (RPN-like, 8x8 output: one tile row of F(4x4)).
        for (c, o, h, w) in [(64, 64, 40, 36), (512, 320, 8, 8)] {
            let g = geometry(2, c, h, w, 1);
            let x = noise(9, 2 * c * h * w);
            let wt = noise(10, o * c * 9);
            let (ones, zeros) = (vec![1.0f32; o], vec![0.0f32; o]);
            let want = super::super::taps::forward(&x, 2, &wt, &ones, &zeros, &g, Then::Nothing);
            let dy = noise(11, 2 * o * g.ho * g.wo);
            let dw_want = super::super::taps::backward(&x, 2, &wt, &dy, &g, false, true)
                .1
                .unwrap();
            let mut first: Option<(Vec<f32>, Vec<f32>)> = None;
            for threads in [1, 2, 3, 16] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| {
                    forward(
                        Variant::F4,
                        &x,
                        2,
                        &wt,
                        None,
                        &ones,
                        &zeros,
                        &g,
                        Then::Nothing,
                    )
                });
                let err = relative(&got, &want);
                assert!(err <= 1e-4, "{threads} threads, {c}->{o}: {err:e}");
                let dw = pool.install(|| weight_gradient(Variant::F2, &x, 2, &dy, o, &g));
                let err = relative(&dw, &dw_want);
                assert!(err <= 1e-4, "{threads} threads, {c}->{o} dw: {err:e}");
                match &first {
                    Some((f, fw)) => {
                        assert!(relative(&got, f) <= 1e-6, "{threads} threads");
                        assert!(relative(&dw, fw) <= 1e-6, "{threads} threads dw");
                    }
                    None => first = Some((got, dw)),
                }
            }
        }
    }

    #[test]
    fn choose_takes_only_3x3_stride_1() {
        let g = geometry(1, 64, 32, 32, 1);
        assert!(choose(&g, 64).is_some() || override_from_env() == Some(None));
        let strided = Geometry::new(
            [1, 64, 32, 32],
            [64, 64, 3, 3],
            &ConvOptions::new([2, 2], [1, 1], [1, 1], 1),
        );
        assert_eq!(choose(&strided, 64), None);
        let one = Geometry::new(
            [1, 64, 32, 32],
            [64, 64, 1, 1],
            &ConvOptions::new([1, 1], [0, 0], [1, 1], 1),
        );
        assert_eq!(choose(&one, 64), None);
        assert_eq!(choose(&geometry(1, 8, 32, 32, 1), 64), None);
    }
}
