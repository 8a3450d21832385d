//! The convolution op on flex (f32): im2col columns written by a plain loop, one matrix
//! product, the columns dropped once the output exists (narrow layers: Burn's `conv2d`).
//! Backward, image by image over columns rebuilt from the saved input: weight gradient
//! `Σ_n dY_n · cols(x_n)ᵀ`; input gradient `col2im(Wᵀ · dY_n)` for wide inputs, Burn's
//! transposed convolution for narrow ones; bias gradient a sum.
//!
//! What it replaces: Burn's `conv2d` computes its weight gradient as a convolution with the
//! output gradient as kernel (on flex `C_in` skinny products) and its input gradient as a
//! transposed convolution; the composed [`crate::conv::conv2d_columns`] builds its columns
//! from Burn slices (two copies per kernel tap) and keeps every image's columns (`KH·KW` times
//! the input) from the forward to the backward pass.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::{Autodiff, NodeId};
use burn::backend::ops::{FloatTensorOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::tensor::Slice;
use burn::tensor::ops::ConvOptions;
use rayon::prelude::*;

use super::{contiguous, dims4, f32s, from_vec};

type FlexTensor = FloatTensor<Flex>;

/// Sizes of one convolution.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    c: usize,
    h: usize,
    w: usize,
    kh: usize,
    kw: usize,
    stride: [usize; 2],
    pad: [usize; 2],
    ho: usize,
    wo: usize,
}

impl Geometry {
    fn new(x: [usize; 4], weight: [usize; 4], options: &ConvOptions<2>) -> Self {
        let [_, c, h, w] = x;
        let [_, _, kh, kw] = weight;
        let stride = options.stride;
        let pad = options.padding_begin();
        Self {
            c,
            h,
            w,
            kh,
            kw,
            stride,
            pad,
            ho: (h + 2 * pad[0] - kh) / stride[0] + 1,
            wo: (w + 2 * pad[1] - kw) / stride[1] + 1,
        }
    }

    /// Rows of the column matrix: `C·KH·KW`.
    fn rows(&self) -> usize {
        self.c * self.kh * self.kw
    }

    /// Output positions: `H'·W'`.
    fn positions(&self) -> usize {
        self.ho * self.wo
    }

    /// The input column `x` of kernel tap `j` at output column `ox`, if inside the image.
    fn input_col(&self, ox: usize, j: usize) -> Option<usize> {
        (ox * self.stride[1] + j)
            .checked_sub(self.pad[1])
            .filter(|&ix| ix < self.w)
    }

    /// Output columns `ox` whose tap `j` lands inside the image: `lo..hi`.
    fn valid_cols(&self, j: usize) -> (usize, usize) {
        let lo = (0..self.wo)
            .find(|&ox| self.input_col(ox, j).is_some())
            .unwrap_or(self.wo);
        let hi = (lo..self.wo)
            .find(|&ox| self.input_col(ox, j).is_none())
            .unwrap_or(self.wo);
        (lo, hi)
    }

    /// The input row of kernel tap `i` at output row `oy`, if inside the image.
    fn input_row(&self, oy: usize, i: usize) -> Option<usize> {
        (oy * self.stride[0] + i)
            .checked_sub(self.pad[0])
            .filter(|&iy| iy < self.h)
    }
}

/// Columns of one image `[C, H, W]` → `[C·KH·KW, H'·W']`, row `(c, i, j)` holding channel `c`
/// at kernel tap `(i, j)` of every output position (the row order of the flattened weight).
fn im2col_image(x: &[f32], g: &Geometry) -> Vec<f32> {
    let (taps, positions) = (g.kh * g.kw, g.positions());
    let mut cols = vec![0.0f32; g.rows() * positions];
    cols.par_chunks_mut(taps * positions)
        .zip(x.par_chunks(g.h * g.w))
        .for_each(|(rows, plane)| {
            for i in 0..g.kh {
                for j in 0..g.kw {
                    let row = &mut rows[(i * g.kw + j) * positions..][..positions];
                    let (lo, hi) = g.valid_cols(j);
                    for oy in 0..g.ho {
                        let Some(iy) = g.input_row(oy, i) else {
                            continue;
                        };
                        let src = &plane[iy * g.w..][..g.w];
                        let dst = &mut row[oy * g.wo..][..g.wo];
                        if g.stride[1] == 1 {
                            let ix = lo + j - g.pad[1];
                            dst[lo..hi].copy_from_slice(&src[ix..ix + (hi - lo)]);
                        } else {
                            for (ox, d) in dst.iter_mut().enumerate().take(hi).skip(lo) {
                                *d = src[ox * g.stride[1] + j - g.pad[1]];
                            }
                        }
                    }
                }
            }
        });
    cols
}

/// The adjoint of [`im2col_image`]: adds column gradients `[C·KH·KW, H'·W']` into the input
/// gradient of one image `[C, H, W]`.
fn col2im_image(cols: &[f32], g: &Geometry, dx: &mut [f32]) {
    let (taps, positions) = (g.kh * g.kw, g.positions());
    dx.par_chunks_mut(g.h * g.w)
        .zip(cols.par_chunks(taps * positions))
        .for_each(|(plane, rows)| {
            for i in 0..g.kh {
                for j in 0..g.kw {
                    let row = &rows[(i * g.kw + j) * positions..][..positions];
                    let (lo, hi) = g.valid_cols(j);
                    for oy in 0..g.ho {
                        let Some(iy) = g.input_row(oy, i) else {
                            continue;
                        };
                        let dst = &mut plane[iy * g.w..][..g.w];
                        let src = &row[oy * g.wo..][..g.wo];
                        for ox in lo..hi {
                            dst[ox * g.stride[1] + j - g.pad[1]] += src[ox];
                        }
                    }
                }
            }
        });
}

/// Image `i` of `t` (`[N, …]`) as a contiguous `[rows, cols]` matrix.
fn image(t: &FlexTensor, i: usize, [rows, cols]: [usize; 2]) -> FlexTensor {
    let [_, a, b, c] = dims4(t);
    let one = Flex::float_slice(
        t.clone(),
        &[
            Slice::from(i..i + 1),
            Slice::from(0..a),
            Slice::from(0..b),
            Slice::from(0..c),
        ],
    );
    Flex::float_reshape(contiguous(one), [rows, cols].into())
}

/// `conv2d(x, weight, bias, options)` on flex.
pub(super) fn forward(
    x: FlexTensor,
    weight: FlexTensor,
    bias: FlexTensor,
    options: &ConvOptions<2>,
) -> FlexTensor {
    let (xd, wd) = (dims4(&x), dims4(&weight));
    let g = Geometry::new(xd, wd, options);
    let (n, o) = (xd[0], wd[0]);
    if !use_columns(o) {
        return Flex::conv2d(x, weight, Some(bias), options.clone());
    }
    let x = contiguous(x);
    let chw = g.c * g.h * g.w;
    let weight = Flex::float_reshape(weight, [o, g.rows()].into());
    let outputs: Vec<FlexTensor> = (0..n)
        .map(|i| {
            let cols = im2col_image(&f32s(&x)[i * chw..][..chw], &g);
            let cols = from_vec(cols, vec![g.rows(), g.positions()]);
            let y = Flex::float_matmul(weight.clone(), cols);
            Flex::float_reshape(y, [1, o, g.ho, g.wo].into())
        })
        .collect();
    let y = if n == 1 {
        outputs.into_iter().next().expect("one image")
    } else {
        Flex::float_cat(outputs, 0)
    };
    Flex::float_add(y, Flex::float_reshape(bias, [1, o, 1, 1].into()))
}

/// Whether the forward pass goes through columns rather than Burn's `conv2d`. Measured with
/// `benches/conv.rs` (flex, 2 threads, 512 px, batch 1), forward time op / conv2d: stem 1.6,
/// layer1 3x3 2.0, layer2 3x3 1.0, layer3 3x3 0.75, RPN 0.83 — the columns pay off from 256
/// output channels ([`crate::conv::COLUMNS_FROM_CHANNELS`]).
fn use_columns(o: usize) -> bool {
    o >= crate::conv::COLUMNS_FROM_CHANNELS
}

/// Input channels from which the input gradient is `col2im(Wᵀ · dY)` rather than Burn's
/// `conv2d_x_backward` (a transposed convolution). Measured with `benches/conv.rs`, forward +
/// backward of the op, two alternating rounds: the transposed convolution is faster for
/// layer1-layer3 (layer2 3x3 0.038 / 0.041 s vs 0.058 / 0.059 s, layer3 3x3 0.027 / 0.028 vs
/// 0.033 / 0.040 s), the product for the RPN's 1024-channel input (0.386 / 0.361 vs 0.414 /
/// 0.421 s).
const GEMM_INPUT_GRADIENT_FROM_CHANNELS: usize = 512;

#[derive(Debug)]
struct GemmConvBackward;

impl Backward<Flex, 3> for GemmConvBackward {
    type State = (NodeId, NodeId, ConvOptions<2>);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = contiguous(grads.consume::<Flex>(&ops.node));
        let (x_state, weight_state, options) = ops.state;
        let x = contiguous(checkpointer.retrieve_node_output::<FlexTensor>(x_state));
        let weight = checkpointer.retrieve_node_output::<FlexTensor>(weight_state);
        let (xd, wd) = (dims4(&x), dims4(&weight));
        let g = Geometry::new(xd, wd, &options);
        let (n, o) = (xd[0], wd[0]);
        let chw = g.c * g.h * g.w;
        if let Some(node) = node_bias {
            let s = Flex::float_sum_dim(grad.clone(), 0); // [1, O, H', W']
            let s = Flex::float_sum_dim(Flex::float_reshape(s, [o, g.positions()].into()), 1);
            grads.register::<Flex>(node.id, Flex::float_reshape(s, [o].into()));
        }
        let gemm_x = g.c >= GEMM_INPUT_GRADIENT_FROM_CHANNELS;
        if let Some(node) = node_x.as_ref().filter(|_| !gemm_x) {
            let dx = Flex::conv2d_x_backward(x.clone(), weight.clone(), grad.clone(), options);
            grads.register::<Flex>(node.id, dx);
        }
        let weight_t = Flex::float_transpose(Flex::float_reshape(weight, [o, g.rows()].into()));
        let mut dw: Option<FlexTensor> = None;
        let mut dx = (node_x.is_some() && gemm_x).then(|| vec![0.0f32; n * chw]);
        for i in 0..n {
            let dy = image(&grad, i, [o, g.positions()]);
            if node_weight.is_some() {
                let cols = im2col_image(&f32s(&x)[i * chw..][..chw], &g);
                let cols = from_vec(cols, vec![g.rows(), g.positions()]);
                let part = Flex::float_matmul(dy.clone(), Flex::float_transpose(cols));
                dw = Some(match dw {
                    None => part,
                    Some(sum) => Flex::float_add(sum, part),
                });
            }
            if let Some(dx) = dx.as_mut() {
                let dcols = contiguous(Flex::float_matmul(weight_t.clone(), dy));
                col2im_image(f32s(&dcols), &g, &mut dx[i * chw..][..chw]);
            }
        }
        if let (Some(node), Some(dw)) = (node_weight, dw) {
            grads.register::<Flex>(node.id, Flex::float_reshape(dw, wd.into()));
        }
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<Flex>(node.id, from_vec(dx, xd.to_vec()));
        }
    }
}

/// The op on `Autodiff<Flex, C>`: the forward above, [`GemmConvBackward`] registered when
/// anything is tracked.
pub(super) fn autodiff<C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
    weight: FloatTensor<Autodiff<Flex, C>>,
    bias: FloatTensor<Autodiff<Flex, C>>,
    options: ConvOptions<2>,
) -> FloatTensor<Autodiff<Flex, C>> {
    match GemmConvBackward
        .prepare::<C>([x.node(), weight.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let x_state = prep.checkpoint(&x);
            let weight_state = prep.checkpoint(&weight);
            let output = forward(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                &options,
            );
            prep.finish((x_state, weight_state, options), output)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(
            x.into_primitive(),
            weight.into_primitive(),
            bias.into_primitive(),
            &options,
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn col2im_is_the_adjoint_of_im2col() {
        // <im2col(x), c> = <x, col2im(c)> for every geometry the network has (stride 1 and
        // 2, padding 0..3, odd sizes where strided windows end short of the border).
        for (c, h, w, k, s, p) in [
            (2, 7, 9, 3, 1, 1),
            (3, 9, 8, 3, 2, 1),
            (2, 15, 13, 7, 2, 3),
            (1, 6, 6, 3, 1, 0),
            (2, 5, 7, 1, 2, 0),
        ] {
            let options = ConvOptions::new([s, s], [p, p], [1, 1], 1);
            let g = Geometry::new([1, c, h, w], [1, c, k, k], &options);
            let x: Vec<f32> = (0..c * h * w)
                .map(|v| ((v * 7) % 11) as f32 - 5.0)
                .collect();
            let r: Vec<f32> = (0..g.rows() * g.positions())
                .map(|v| ((v * 5) % 13) as f32 - 6.0)
                .collect();
            let cols = im2col_image(&x, &g);
            let mut back = vec![0.0f32; x.len()];
            col2im_image(&r, &g, &mut back);
            let lhs: f64 = cols.iter().zip(&r).map(|(a, b)| (a * b) as f64).sum();
            let rhs: f64 = x.iter().zip(&back).map(|(a, b)| (a * b) as f64).sum();
            assert_eq!(lhs, rhs, "{c}x{h}x{w} k{k} s{s} p{p}");
        }
    }
}
