//! Which path each convolution of the network takes (see [`forward_with`], [`forward_then`]),
//! and convolution as one matrix product over explicitly built columns (im2col), the path of
//! trainable convolutions that the flex ops do not take.
//!
//! Why not `burn::tensor::module::conv2d`: Burn's default backward pass computes the weight
//! gradient as *another convolution* whose kernel is the output gradient (batch and channel
//! axes swapped). On flex that becomes `C_in` separate products with only `kh·kw` rows each
//! (for a 1x1 convolution: `C_in` matrix–vector products), which is most of the backward
//! time of the network. Written as `W · cols(x)` with `cols` made of slices, the autodiff
//! graph holds a matrix product (whose backward is two well-shaped products) and slices
//! (whose backward scatters the gradient back), and every backend runs it.
//!
//! A 1x1 convolution needs no columns at all: `x` itself (strided when the stride is not 1)
//! is the `[C_in, H·W]` matrix.
//!
//! NB, memory: for a kernel larger than 1x1 the autodiff graph of [`conv2d_columns`] keeps
//! the columns (`KH·KW` times the input) for the weight gradient, where Burn's `conv2d` keeps
//! the input: ResNet-50 at 512 px held about 94 MB more per training image (layer3's six 3x3
//! convolutions and the RPN's), 130 MiB of peak RSS at batch 2. On flex, [`forward_with`]
//! therefore sends every kernel larger than 1x1 to [`crate::ops::gemm_conv2d`] instead, an op
//! with its own backward pass that keeps only the input and the weight and builds no columns
//! (shifted-tap products, [`crate::ops`]), 1x1 kernels included; `conv2d_columns` stays the
//! path of the other backends.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::Slice;
use burn::tensor::module::conv2d;
use burn::tensor::ops::{ConvOptions, PadMode};

use crate::ops;

/// Output channels from which a convolution with a kernel larger than 1x1 goes through
/// [`conv2d_columns`]. The columns cost one copy of `C·KH·KW` values per output position and
/// the product `2·C_out` operations per copied value, so narrow layers gain nothing: measured
/// with `benches/conv.rs` (flex, 2 threads, 512 px input), the 64-channel 3x3 convolutions of
/// `layer1` and the stem are 2-3x slower as columns, the 128-channel `layer2` ones equal in
/// training and 1.6x slower at inference, the 256-channel `layer3` ones 0.75x in training
/// (forward equal) and the RPN's 1024-channel one 0.67x (forward 0.87x). 1x1 convolutions
/// copy nothing and always gain (training 0.2-0.55x; the strided ones 0.42x at inference).
pub const COLUMNS_FROM_CHANNELS: usize = 256;

/// `conv.forward(x)` with the layer's own weight and bias.
pub fn forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    forward_with(
        conv,
        x,
        conv.weight.val(),
        conv.bias.as_ref().map(|b| b.val()),
    )
}

/// `relu(conv.forward(x))`, fused outside autodiff graphs on flex (see [`forward_then`]).
pub fn forward_relu(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    // Weight before bias: Burn initialises parameters lazily, on first use, from one random
    // stream, so the order of `val()` calls decides a seeded model's values.
    let weight = conv.weight.val();
    let bias = conv.bias.as_ref().map(|b| b.val());
    forward_then(conv, x, weight, None, bias, Then::Relu)
}

/// The convolution `conv` describes (stride, padding, dilation, groups) with `weight` and
/// `bias` in place of the layer's own (a frozen batch norm folded in, say): on flex through
/// [`crate::ops::gemm_conv2d`], every kernel size (for the tracked 1x1 convolutions of a
/// ResNet-50 training step, the op's backward pass against the composed product's: batch 1
/// 1.46 → 1.37 s, batch 2 2.46 → 2.32 s, peak RSS 936 → 916 MiB); on other backends through
/// [`conv2d_columns`] for 1x1 kernels and from [`COLUMNS_FROM_CHANNELS`] output channels;
/// through Burn's `conv2d` otherwise and for what neither covers (groups, dilation,
/// asymmetric padding).
pub fn forward_with(
    conv: &Conv2d,
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
) -> Tensor<4> {
    let [cout, _, kh, kw] = weight.dims();
    let [_, _, h, w] = x.dims();
    let ((top, bottom), (left, right)) = padding_pairs(conv, h, w);
    let plain = conv.groups == 1 && conv.dilation == [1, 1] && top == bottom && left == right;
    let options = ConvOptions::new_with_padding(
        conv.stride,
        [(top, bottom), (left, right)],
        conv.dilation,
        conv.groups,
    );
    if plain && ops::supported(&x) {
        let bias = bias.unwrap_or_else(|| Tensor::zeros([cout], &weight.device()));
        return ops::gemm_conv2d(x, weight, bias, options);
    }
    if plain && ((kh, kw) == (1, 1) || cout >= COLUMNS_FROM_CHANNELS) {
        return conv2d_columns(x, weight, bias, conv.stride, [top, left]);
    }
    conv2d(x, weight, bias, options)
}

/// What follows a convolution in [`forward_then`].
// A value lives for one call (built by the caller, consumed by the layer), so the tensor's
// size is no reason to box it.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Then {
    /// Nothing.
    Nothing,
    /// A ReLU.
    Relu,
    /// A residual sum (the output's shape), then a ReLU.
    AddRelu(Tensor<4>),
}

/// `then` applied to [`forward_with`]`(conv, x, weight·scale, bias)` (`scale: [O]` per output
/// channel, a frozen batch norm's; none: 1). On flex, when no input is tracked by autodiff
/// (inference, frozen stages), the convolution — 1x1 kernels included — goes through
/// [`crate::ops::conv2d_scaled`], which applies the scale, the bias, the residual and the ReLU
/// in the convolution's own output pass instead of one more pass over the weights or the
/// output each. Tracked inputs keep the differentiable steps (the scale folded into the
/// weight: one product over the weights instead of a product and a sum over every activation,
/// in the forward and in the backward pass).
pub fn forward_then(
    conv: &Conv2d,
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Option<Tensor<1>>,
    bias: Option<Tensor<1>>,
    then: Then,
) -> Tensor<4> {
    let [cout, _, _, _] = weight.dims();
    let [_, _, h, w] = x.dims();
    let ((top, bottom), (left, right)) = padding_pairs(conv, h, w);
    let plain = conv.groups == 1 && conv.dilation == [1, 1] && top == bottom && left == right;
    let tracked = x.is_tracked()
        || weight.is_tracked()
        || scale.as_ref().is_some_and(Tensor::is_tracked)
        || bias.as_ref().is_some_and(Tensor::is_tracked)
        || matches!(&then, Then::AddRelu(r) if r.is_tracked());
    if plain && !tracked && ops::supported(&x) {
        let options = ConvOptions::new(conv.stride, [top, left], conv.dilation, conv.groups);
        let device = weight.device();
        let scale = scale.unwrap_or_else(|| Tensor::ones([cout], &device));
        let bias = bias.unwrap_or_else(|| Tensor::zeros([cout], &device));
        let (residual, relu) = match then {
            Then::Nothing => (None, false),
            Then::Relu => (None, true),
            Then::AddRelu(r) => (Some(r), true),
        };
        return ops::conv2d_scaled(x, weight, scale, bias, residual, relu, options);
    }
    let weight = match scale {
        Some(s) => weight * s.reshape([cout, 1, 1, 1]),
        None => weight,
    };
    let y = forward_with(conv, x, weight, bias);
    match then {
        Then::Nothing => y,
        Then::Relu => ops::relu(y),
        Then::AddRelu(r) => ops::relu(y + r),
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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::{Distribution, Tolerance};

    /// A convolution under test: `(x, weight, bias, stride, padding)`.
    type ConvFn = fn(Tensor<4>, Tensor<4>, Tensor<1>, usize, usize) -> Tensor<4>;

    fn columns(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, stride: usize, pad: usize) -> Tensor<4> {
        conv2d_columns(x, w, Some(b), [stride; 2], [pad; 2])
    }

    fn gemm_op(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, stride: usize, pad: usize) -> Tensor<4> {
        ops::gemm_conv2d(x, w, b, ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1))
    }

    #[allow(clippy::too_many_arguments)]
    fn check(
        conv: ConvFn,
        n: usize,
        c: usize,
        o: usize,
        k: usize,
        side: usize,
        stride: usize,
        pad: usize,
    ) {
        let device = Device::flex().autodiff();
        let x = Tensor::<4>::random([n, c, side, side], Distribution::Normal(0.0, 1.0), &device)
            .require_grad();
        let w = Tensor::<4>::random([o, c, k, k], Distribution::Normal(0.0, 0.3), &device)
            .require_grad();
        let b = Tensor::<1>::random([o], Distribution::Normal(0.0, 1.0), &device).require_grad();
        // Burn's own convolution is the reference.
        let expected = conv2d(
            x.clone(),
            w.clone(),
            Some(b.clone()),
            ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1),
        );
        let got = conv(x.clone(), w.clone(), b.clone(), stride, pad);
        assert_eq!(got.dims(), expected.dims());
        got.to_data()
            .assert_approx_eq::<f32>(&expected.to_data(), Tolerance::rel_abs(1e-4, 1e-4));
        // Gradients of a weighted sum (weights that differ per element, so a permuted
        // output would not pass).
        let probe = Tensor::<4>::random(got.dims(), Distribution::Normal(0.0, 1.0), &device);
        let g_got = (got * probe.clone()).sum().backward();
        let g_exp = (expected * probe).sum().backward();
        for (name, t) in [("x", &x), ("weight", &w)] {
            let a = t.grad(&g_got).unwrap();
            let e = t.grad(&g_exp).unwrap();
            assert_eq!(a.dims(), e.dims(), "{name}");
            a.to_data()
                .assert_approx_eq::<f32>(&e.to_data(), Tolerance::rel_abs(1e-4, 1e-3));
        }
        let (a, e) = (b.grad(&g_got).unwrap(), b.grad(&g_exp).unwrap());
        a.to_data()
            .assert_approx_eq::<f32>(&e.to_data(), Tolerance::rel_abs(1e-4, 1e-3));
    }

    #[test]
    fn matches_burns_convolution_values_and_gradients() {
        // 1x1 (stride 1 and 2), 3x3 padded (stride 1 and 2), 7x7 stride 2 (the stem),
        // odd sizes so strided windows end short of the border, batch 2.
        check(columns, 2, 5, 7, 1, 9, 1, 0);
        check(columns, 1, 6, 4, 1, 9, 2, 0);
        check(columns, 2, 4, 6, 3, 8, 1, 1);
        check(columns, 1, 3, 5, 3, 9, 2, 1);
        check(columns, 1, 3, 4, 7, 15, 2, 3);
    }

    #[test]
    fn the_gemm_op_matches_burns_convolution_values_and_gradients() {
        // Both forward paths (Burn's conv2d below 16 input channels, the shifted-tap products
        // from 16), both input gradients (Burn's below 512 input channels, col2im above),
        // batch 1 and 2 (the weight gradient sums images), strides 1 and 2, padded 3x3, 1x1
        // and the stem's 7x7.
        check(gemm_op, 2, 4, 6, 3, 8, 1, 1);
        check(gemm_op, 1, 3, 5, 3, 9, 2, 1);
        check(gemm_op, 1, 3, 4, 7, 15, 2, 3);
        check(gemm_op, 2, 16, 6, 3, 8, 1, 1);
        check(gemm_op, 2, 16, 5, 3, 9, 2, 1);
        check(gemm_op, 1, 16, 4, 7, 15, 2, 3);
        check(gemm_op, 2, 24, 7, 1, 6, 1, 0);
        check(gemm_op, 1, 24, 7, 1, 7, 2, 0);
        // 1x1 below 16 input channels (Burn's forward, the op's backward), stride 1 and 2.
        check(gemm_op, 2, 5, 7, 1, 9, 1, 0);
        check(gemm_op, 1, 6, 4, 1, 9, 2, 0);
        // Wide inputs take the col2im input gradient.
        check(gemm_op, 2, 512, 4, 3, 5, 1, 1);
        check(gemm_op, 2, 512, 8, 3, 6, 2, 1);
    }

    #[test]
    fn fused_relu_and_residual_match_the_separate_steps() {
        // Outside autodiff graphs (flex) the per-channel scale, the ReLU and the residual sum
        // run in the convolution's output pass; inside (tracked input) they are separate
        // steps. Both against Burn's conv2d (weight times scale) + add + relu, for the fused
        // paths (16+ input channels: 1x1 and 3x3, strides 1 and 2) and the fallback (3
        // channels, the stem's 7x7), with and without a scale.
        for (c, o, k, side, stride, pad) in [
            (16, 6, 1, 9, 1, 0),
            (16, 6, 1, 9, 2, 0),
            (16, 5, 3, 8, 1, 1),
            (20, 5, 3, 9, 2, 1),
            (3, 4, 7, 15, 2, 3),
        ] {
            let conv = Conv2dConfig::new([c, o], [k, k])
                .with_stride([stride, stride])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad));
            let flex = Device::flex();
            let ad = Device::flex().autodiff();
            let layer = conv.init(&flex);
            let x = Tensor::<4>::random([2, c, side, side], Distribution::Normal(0.0, 1.0), &flex);
            let options = ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1);
            let bias = layer.bias.as_ref().map(|b| b.val());
            for scale in [
                None,
                Some(Tensor::<1>::random(
                    [o],
                    Distribution::Uniform(0.5, 2.0),
                    &flex,
                )),
            ] {
                let w = match &scale {
                    Some(s) => layer.weight.val() * s.clone().reshape([o, 1, 1, 1]),
                    None => layer.weight.val(),
                };
                let want = conv2d(x.clone(), w, bias.clone(), options.clone());
                let residual =
                    Tensor::<4>::random(want.dims(), Distribution::Normal(0.0, 1.0), &flex);
                let relu = burn::tensor::activation::relu;
                let cases = [
                    (Then::Nothing, want.clone()),
                    (Then::Relu, relu(want.clone())),
                    (
                        Then::AddRelu(residual.clone()),
                        relu(want + residual.clone()),
                    ),
                ];
                for (then, want) in cases {
                    let w = layer.weight.val();
                    let got = forward_then(
                        &layer,
                        x.clone(),
                        w,
                        scale.clone(),
                        bias.clone(),
                        then.clone(),
                    );
                    let tol = Tolerance::rel_abs(1e-4, 1e-4);
                    got.to_data().assert_approx_eq::<f32>(&want.to_data(), tol);
                    // The tracked composition gives the same values.
                    let tracked_layer = conv.init(&ad).load_record(layer.clone().into_record());
                    let on_ad = |t: Tensor<4>| Tensor::<4>::from_data(t.to_data(), &ad);
                    let then = match then {
                        Then::AddRelu(r) => Then::AddRelu(on_ad(r)),
                        other => other,
                    };
                    let xt = on_ad(x.clone()).require_grad();
                    let bias_t = tracked_layer.bias.as_ref().map(|b| b.val());
                    let scale_t = scale
                        .as_ref()
                        .map(|s| Tensor::<1>::from_data(s.to_data(), &ad));
                    let w = tracked_layer.weight.val();
                    let got = forward_then(&tracked_layer, xt, w, scale_t, bias_t, then);
                    assert!(got.is_tracked());
                    got.to_data().assert_approx_eq::<f32>(&want.to_data(), tol);
                }
            }
        }
    }

    #[test]
    fn the_gemm_op_differentiates_only_what_is_tracked() {
        // A trainable layer after frozen ones (untracked input) and a frozen layer inside a
        // tracked graph (untracked weight): each gets the gradient Burn's conv2d gives.
        let device = Device::flex().autodiff();
        let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        for (track_x, track_w) in [(false, true), (true, false), (false, false)] {
            let x = Tensor::<4>::random([2, 3, 6, 7], Distribution::Normal(0.0, 1.0), &device);
            let w = Tensor::<4>::random([4, 3, 3, 3], Distribution::Normal(0.0, 1.0), &device);
            let b = Tensor::<1>::zeros([4], &device);
            let (x, w) = (
                if track_x { x.require_grad() } else { x },
                if track_w { w.require_grad() } else { w },
            );
            let got = ops::gemm_conv2d(x.clone(), w.clone(), b.clone(), options.clone());
            let want = conv2d(x.clone(), w.clone(), Some(b), options.clone());
            got.to_data()
                .assert_approx_eq::<f32>(&want.to_data(), Tolerance::rel_abs(1e-4, 1e-4));
            if !(track_x || track_w) {
                continue;
            }
            let (g_got, g_want) = (got.sum().backward(), want.sum().backward());
            for (tracked, t) in [(track_x, &x), (track_w, &w)] {
                assert_eq!(t.grad(&g_got).is_some(), tracked);
                if let (Some(a), Some(e)) = (t.grad(&g_got), t.grad(&g_want)) {
                    a.to_data()
                        .assert_approx_eq::<f32>(&e.to_data(), Tolerance::rel_abs(1e-4, 1e-3));
                }
            }
        }
    }

    #[test]
    fn layers_take_the_path_their_shape_calls_for_and_agree_with_burn() {
        // On flex: the op (every symmetric padding, 1x1 included) and conv2d (even kernels'
        // asymmetric `Same` padding), under every padding config Burn has.
        let device = Device::flex();
        let x = Tensor::<4>::random([1, 8, 10, 11], Distribution::Normal(0.0, 1.0), &device);
        for (k, cout, stride, padding) in [
            (1, 4, 2, PaddingConfig2d::Explicit(0, 0, 0, 0)),
            (3, 4, 1, PaddingConfig2d::Explicit(1, 1, 1, 1)),
            (
                3,
                COLUMNS_FROM_CHANNELS,
                2,
                PaddingConfig2d::Explicit(1, 1, 1, 1),
            ),
            (3, COLUMNS_FROM_CHANNELS, 1, PaddingConfig2d::Same),
            (2, 4, 1, PaddingConfig2d::Same),
            (3, 4, 2, PaddingConfig2d::Valid),
        ] {
            let conv = Conv2dConfig::new([8, cout], [k, k])
                .with_stride([stride, stride])
                .with_padding(padding.clone())
                .init(&device);
            let want = conv.forward(x.clone());
            let got = forward(&conv, x.clone());
            assert_eq!(got.dims(), want.dims(), "{k}x{k} /{stride} {padding:?}");
            got.to_data()
                .assert_approx_eq::<f32>(&want.to_data(), Tolerance::rel_abs(1e-4, 1e-4));
            // Weights passed in (a folded batch norm) are the ones used, whatever the padding.
            let doubled = forward_with(
                &conv,
                x.clone(),
                conv.weight.val() * 2.0,
                conv.bias.as_ref().map(|b| b.val() * 2.0),
            );
            doubled
                .to_data()
                .assert_approx_eq::<f32>(&(want * 2.0).to_data(), Tolerance::rel_abs(1e-4, 1e-4));
        }
    }
}
