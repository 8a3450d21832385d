//! The network's `Conv2d` layers through the compute seam: each layer's stride, padding
//! (resolved as Burn's `Conv2d::forward` resolves it), dilation and groups become
//! a [`ConvSpec`], and [`crate::conv2d`] decides which kernel runs.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;

use crate::{ConvSpec, Then, conv2d};

/// `conv.forward(x)` with the layer's own weight and bias.
pub fn forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let weight = conv.weight.val();
    let bias = conv.bias.as_ref().map(|b| b.val());
    forward_then(conv, x, weight, None, bias, Then::Nothing)
}

/// `relu(conv.forward(x))`, fused outside autodiff graphs on flex (see [`crate::conv2d`]).
pub fn forward_relu(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    // Weight before bias: Burn initialises parameters lazily, on first use, from one random
    // stream, so the order of `val()` calls decides a seeded model's values.
    let weight = conv.weight.val();
    let bias = conv.bias.as_ref().map(|b| b.val());
    forward_then(conv, x, weight, None, bias, Then::Relu)
}

/// `then` applied to the convolution `conv` describes with `weight·scale` and `bias` in
/// place of the layer's own (a frozen batch norm folded in, say): [`crate::conv2d`] with the
/// layer's [`spec`].
pub fn forward_then(
    conv: &Conv2d,
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Option<Tensor<1>>,
    bias: Option<Tensor<1>>,
    then: Then<Tensor<4>>,
) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    conv2d(x, weight, scale, bias, &spec(conv, h, w), then)
}

/// The layer's geometry on an `h x w` input.
pub fn spec(conv: &Conv2d, h: usize, w: usize) -> ConvSpec {
    let (rows, cols) = padding_pairs(conv, h, w);
    ConvSpec {
        stride: conv.stride,
        padding: [rows, cols],
        dilation: conv.dilation,
        groups: conv.groups,
    }
}

/// The padding `conv` applies to an `h x w` input, `((top, bottom), (left, right))`, resolved
/// as Burn's `Conv2d::forward` resolves it (its resolver is private to burn-nn): `Same` pads
/// `(⌈size / stride⌉ − 1)·stride + kernel − size` cells in all, the smaller half first.
fn padding_pairs(conv: &Conv2d, h: usize, w: usize) -> ((usize, usize), (usize, usize)) {
    let same = |size: usize, kernel: usize, stride: usize| {
        let total = match size.div_ceil(stride) {
            0 => 0,
            out => ((out - 1) * stride + kernel).saturating_sub(size),
        };
        (total / 2, total - total / 2)
    };
    match conv.padding {
        PaddingConfig2d::Valid => ((0, 0), (0, 0)),
        PaddingConfig2d::Same => (
            same(h, conv.kernel_size[0], conv.stride[0]),
            same(w, conv.kernel_size[1], conv.stride[1]),
        ),
        PaddingConfig2d::Explicit(top, left, bottom, right) => ((top, bottom), (left, right)),
    }
}
