//! Convolution as one matrix product over explicitly built columns (im2col by Burn slices):
//! the generic path of trainable convolutions on backends without the flex op.
//!
//! Why not `burn::tensor::module::conv2d`: Burn's default backward pass computes the weight
//! gradient as *another convolution* whose kernel is the output gradient (batch and channel
//! axes swapped); on a CPU backend that becomes `C_in` separate products with only `kh·kw`
//! rows each (for a 1x1 convolution: `C_in` matrix–vector products). Written as
//! `W · cols(x)` with `cols` made of slices, the autodiff graph holds a matrix product (whose
//! backward is two well-shaped products) and slices (whose backward scatters the gradient
//! back), and every backend runs it. A 1x1 convolution needs no columns at all: `x` itself
//! (strided when the stride is not 1) is the `[C_in, H·W]` matrix.
//!
//! NB, memory: for a kernel larger than 1x1 the autodiff graph keeps the columns (`KH·KW`
//! times the input) for the weight gradient, where Burn's `conv2d` keeps the input: ResNet-50
//! at 512 px held about 94 MB more per training image. The flex op ([`super::flex`]) keeps
//! only the input and the weight.

use burn::prelude::*;
use burn::tensor::Slice;
use burn::tensor::ops::PadMode;

/// `conv2d(x, weight, bias)` with `stride` and symmetric zero `padding`, groups 1, dilation 1.
///
/// # Shapes
/// `x: [N, C, H, W]`, `weight: [O, C, KH, KW]`, `bias: [O]` → `[N, O, H', W']` with
/// `H' = (H + 2·pad − KH) / stride + 1` (same for W).
pub fn conv2d_columns(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    stride: [usize; 2],
    padding: [usize; 2],
) -> Tensor<4> {
    let [n, c, h, w] = x.dims();
    let [o, ci, kh, kw] = weight.dims();
    assert_eq!(
        c, ci,
        "conv2d_columns: input has {c} channels, weight expects {ci}"
    );
    let (hp, wp) = (h + 2 * padding[0], w + 2 * padding[1]);
    assert!(
        hp >= kh && wp >= kw,
        "conv2d_columns: kernel {kh}x{kw} larger than padded input {hp}x{wp}"
    );
    let ho = (hp - kh) / stride[0] + 1;
    let wo = (wp - kw) / stride[1] + 1;
    let x = if padding == [0, 0] {
        x
    } else {
        x.pad(
            [(padding[0], padding[0]), (padding[1], padding[1])],
            PadMode::Constant(0.0),
        )
    };
    // The window of kernel tap (i, j): rows i, i+s, …, i+s·(H'−1) (same for columns).
    let tap = |x: Tensor<4>, i: usize, j: usize| -> Tensor<4> {
        if stride == [1, 1] && (ho, wo) == (hp, wp) {
            return x;
        }
        let rows = Slice::with_step(
            i as isize,
            Some((i + stride[0] * (ho - 1) + 1) as isize),
            stride[0] as isize,
        );
        let cols = Slice::with_step(
            j as isize,
            Some((j + stride[1] * (wo - 1) + 1) as isize),
            stride[1] as isize,
        );
        x.slice([Slice::from(0..n), Slice::from(0..c), rows, cols])
    };
    let columns: Tensor<3> = if kh == 1 && kw == 1 {
        tap(x, 0, 0).reshape([n, c, ho * wo])
    } else {
        let taps: Vec<Tensor<4>> = (0..kh)
            .flat_map(|i| (0..kw).map(move |j| (i, j)))
            .map(|(i, j)| tap(x.clone(), i, j))
            .collect();
        // [N, C, KH·KW, H', W']: the row order (c, i, j) of the flattened weight.
        Tensor::stack::<5>(taps, 2).reshape([n, c * kh * kw, ho * wo])
    };
    let mut y = weight.reshape([1, o, c * kh * kw]).matmul(columns);
    if let Some(b) = bias {
        y = y + b.reshape([1, o, 1]);
    }
    y.reshape([n, o, ho, wo])
}
