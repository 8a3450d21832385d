//! Convolutions: one function, [`conv2d`], that every convolution of the network calls, and
//! the kernels behind it.
//!
//! - [`flex`]: the flex op (forward and backward as shifted-tap products, its backward pass
//!   keeping only the input and the weight), and the fused op that applies a per-channel scale
//!   (a frozen batch norm's), the bias and what follows ([`Then`]) in the convolution's own
//!   output pass outside autodiff graphs;
//! - [`taps`]: its kernel, an implicit GEMM over the input's stride phase planes;
//! - [`narrow`]: convolutions of few input channels (the stem) as one product over im2col
//!   columns per tile of output rows;
//! - [`winograd`]: F(4x4, 3x3) for the 3x3 stride-1 convolutions, forward and input
//!   gradient (4x fewer multiplications than the taps), chosen by [`winograd::choose`];
//! - [`weight_cache`]: Winograd's transformed weights kept between inference calls
//!   ([`keep_transformed_weights`], off unless an inference entry point turns it on);
//! - [`columns`]: the generic path of other backends, one matrix product over im2col columns;
//! - Burn's own `conv2d` for what neither covers (groups, dilation, asymmetric padding) and
//!   for narrow layers of other backends.

mod columns;
pub(crate) mod flex;
mod geometry;
mod narrow;
mod taps;
mod weight_cache;
mod winograd;

pub use columns::conv2d_columns;
pub use weight_cache::{DEFAULT_TRANSFORMED_WEIGHT_BYTES, keep_transformed_weights};

use burn::backend::Dispatch;
use burn::prelude::*;
use burn::tensor::module::conv2d as burn_conv2d;
use burn::tensor::ops::ConvOptions;

use super::extension::R2cnnOps;
use super::{relu, supported};

/// Output channels from which a convolution with a kernel larger than 1x1 goes through
/// [`conv2d_columns`]. The columns cost one copy of `C·KH·KW` values per output position and
/// the product `2·C_out` operations per copied value, so narrow layers gain nothing: measured
/// with `benches/conv.rs` (flex, 2 threads, 512 px input), the 64-channel 3x3 convolutions of
/// `layer1` and the stem are 2-3x slower as columns, the 128-channel `layer2` ones equal in
/// training and 1.6x slower at inference, the 256-channel `layer3` ones 0.75x in training
/// (forward equal) and the RPN's 1024-channel one 0.67x (forward 0.87x). 1x1 convolutions
/// copy nothing and always gain (training 0.2-0.55x; the strided ones 0.42x at inference).
pub const COLUMNS_FROM_CHANNELS: usize = 256;

/// What follows a convolution: nothing, a ReLU, or a residual sum (`R`, the output's shape)
/// and a ReLU. One enum at every level: `Then<Tensor<4>>` for the seam, the flex op's
/// primitive tensors inside it, the kernel's slices in its output pass.
// A value lives for one call (built by the caller, consumed by the layer), so the tensor's
// size is no reason to box it.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Then<R> {
    /// Nothing.
    Nothing,
    /// A ReLU.
    Relu,
    /// A residual sum, then a ReLU.
    AddRelu(R),
}

impl<R> Then<R> {
    /// The same step with the residual mapped by `f`.
    pub fn map<S>(self, f: impl FnOnce(R) -> S) -> Then<S> {
        match self {
            Then::Nothing => Then::Nothing,
            Then::Relu => Then::Relu,
            Then::AddRelu(r) => Then::AddRelu(f(r)),
        }
    }

    /// The same step borrowing the residual.
    pub fn as_ref(&self) -> Then<&R> {
        match self {
            Then::Nothing => Then::Nothing,
            Then::Relu => Then::Relu,
            Then::AddRelu(r) => Then::AddRelu(r),
        }
    }
}

impl Then<Tensor<4>> {
    /// The step as separate operations on a convolution's output `y` (through [`relu`]).
    pub fn apply(self, y: Tensor<4>) -> Tensor<4> {
        match self {
            Then::Nothing => y,
            Then::Relu => relu(y),
            Then::AddRelu(r) => relu(y + r),
        }
    }

    fn is_tracked(&self) -> bool {
        matches!(self, Then::AddRelu(r) if r.is_tracked())
    }
}

/// Where a convolution's kernel goes: stride, padding resolved per side
/// `[(top, bottom), (left, right)]`, dilation and groups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvSpec {
    /// Stride `[h, w]`.
    pub stride: [usize; 2],
    /// Zero padding `[(top, bottom), (left, right)]`.
    pub padding: [(usize, usize); 2],
    /// Dilation `[h, w]`.
    pub dilation: [usize; 2],
    /// Groups.
    pub groups: usize,
}

impl ConvSpec {
    /// Groups 1, dilation 1 and symmetric padding: what the flex op and the columns take.
    fn plain(&self) -> bool {
        let [(top, bottom), (left, right)] = self.padding;
        self.groups == 1 && self.dilation == [1, 1] && top == bottom && left == right
    }

    fn options(&self) -> ConvOptions<2> {
        ConvOptions::new_with_padding(self.stride, self.padding, self.dilation, self.groups)
    }
}

/// `then` applied to `conv2d(x, weight·scale, bias)` (`scale: [O]` per output channel, a
/// frozen batch norm's; none: 1; no bias: 0). The one convolution of the network:
///
/// - on flex, when nothing is tracked by autodiff (inference, frozen stages): the fused op,
///   the scale, bias, residual and ReLU in the convolution's own output pass;
/// - on flex otherwise: the scale folded into the weight (one product over the weights
///   instead of a product and a sum over every activation, forward and backward), the flex op
///   with its lean backward pass (for the tracked 1x1 convolutions of a ResNet-50 training
///   step, against the composed product: batch 1 1.46 → 1.37 s, batch 2 2.46 → 2.32 s, peak
///   RSS 936 → 916 MiB), then `then` as separate steps;
/// - on other backends: the folded weight through [`conv2d_columns`] for 1x1 kernels and from
///   [`COLUMNS_FROM_CHANNELS`] output channels, Burn's `conv2d` otherwise and for what
///   neither covers (groups, dilation, asymmetric padding), then `then`.
///
/// # Shapes
/// `x: [N, C, H, W]`, `weight: [O, C, KH, KW]`, `scale`, `bias: [O]` → `[N, O, H', W']`;
/// the residual of `then` is the output's shape.
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Option<Tensor<1>>,
    bias: Option<Tensor<1>>,
    spec: &ConvSpec,
    then: Then<Tensor<4>>,
) -> Tensor<4> {
    let [cout, _, kh, kw] = weight.dims();
    let plain = spec.plain();
    let flex = plain && supported(&x);
    let tracked = x.is_tracked()
        || weight.is_tracked()
        || scale.as_ref().is_some_and(Tensor::is_tracked)
        || bias.as_ref().is_some_and(Tensor::is_tracked)
        || then.is_tracked();
    if flex && !tracked {
        let device = weight.device();
        let scale = scale.unwrap_or_else(|| Tensor::ones([cout], &device));
        let bias = bias.unwrap_or_else(|| Tensor::zeros([cout], &device));
        return fused_flex(x, weight, scale, bias, spec.options(), then);
    }
    let weight = match scale {
        Some(s) => weight * s.reshape([cout, 1, 1, 1]),
        None => weight,
    };
    let y = if flex {
        let bias = bias.unwrap_or_else(|| Tensor::zeros([cout], &weight.device()));
        tap_conv2d(x, weight, bias, spec.options())
    } else if plain && ((kh, kw) == (1, 1) || cout >= COLUMNS_FROM_CHANNELS) {
        let [(top, _), (left, _)] = spec.padding;
        conv2d_columns(x, weight, bias, spec.stride, [top, left])
    } else {
        burn_conv2d(x, weight, bias, spec.options())
    };
    then.apply(y)
}

/// The flex op (its own backward pass) on high-level tensors on flex (what [`conv2d`] takes
/// for tracked inputs; public for `benches/conv.rs`).
pub fn tap_conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Tensor<1>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::tap_conv2d(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        options,
    ))
}

/// The fused flex op on high-level tensors outside autodiff graphs.
fn fused_flex(
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Tensor<1>,
    bias: Tensor<1>,
    options: ConvOptions<2>,
    then: Then<Tensor<4>>,
) -> Tensor<4> {
    let (x, w) = (x.into_dispatch(), weight.into_dispatch());
    let (s, b) = (scale.into_dispatch(), bias.into_dispatch());
    Tensor::from_dispatch(match then {
        Then::Nothing => <Dispatch as R2cnnOps>::conv2d_scaled(x, w, s, b, options),
        Then::Relu => <Dispatch as R2cnnOps>::conv2d_scaled_relu(x, w, s, b, options),
        Then::AddRelu(r) => {
            <Dispatch as R2cnnOps>::conv2d_scaled_add_relu(x, w, s, b, r.into_dispatch(), options)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv_layer::{forward, forward_then};
    use burn::nn::PaddingConfig2d;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::{Distribution, Tolerance};

    /// A convolution under test: `(x, weight, bias, stride, padding)`.
    type ConvFn = fn(Tensor<4>, Tensor<4>, Tensor<1>, usize, usize) -> Tensor<4>;

    fn columns(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, stride: usize, pad: usize) -> Tensor<4> {
        conv2d_columns(x, w, Some(b), [stride; 2], [pad; 2])
    }

    fn tap_op(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, stride: usize, pad: usize) -> Tensor<4> {
        tap_conv2d(x, w, b, ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1))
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
        let expected = burn_conv2d(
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
    fn the_tap_op_matches_burns_convolution_values_and_gradients() {
        // Both forward paths (Burn's conv2d below 16 input channels, the shifted-tap products
        // from 16), the backward pass's tap products for both gradients,
        // batch 1 and 2 (the weight gradient sums images), strides 1 and 2, padded 3x3, 1x1
        // and the stem's 7x7.
        check(tap_op, 2, 4, 6, 3, 8, 1, 1);
        check(tap_op, 1, 3, 5, 3, 9, 2, 1);
        check(tap_op, 1, 3, 4, 7, 15, 2, 3);
        check(tap_op, 2, 16, 6, 3, 8, 1, 1);
        check(tap_op, 2, 16, 5, 3, 9, 2, 1);
        check(tap_op, 1, 16, 4, 7, 15, 2, 3);
        check(tap_op, 2, 24, 7, 1, 6, 1, 0);
        check(tap_op, 1, 24, 7, 1, 7, 2, 0);
        // 1x1 below 16 input channels (Burn's forward, the op's backward), stride 1 and 2.
        check(tap_op, 2, 5, 7, 1, 9, 1, 0);
        check(tap_op, 1, 6, 4, 1, 9, 2, 0);
        // Wide inputs (512 channels).
        check(tap_op, 2, 512, 4, 3, 5, 1, 1);
        check(tap_op, 2, 512, 8, 3, 6, 2, 1);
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
                let want = burn_conv2d(x.clone(), w, bias.clone(), options.clone());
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
    fn the_tap_op_differentiates_only_what_is_tracked() {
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
            let got = tap_conv2d(x.clone(), w.clone(), b.clone(), options.clone());
            let want = burn_conv2d(x.clone(), w.clone(), Some(b), options.clone());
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
            let doubled = forward_then(
                &conv,
                x.clone(),
                conv.weight.val() * 2.0,
                None,
                conv.bias.as_ref().map(|b| b.val() * 2.0),
                Then::Nothing,
            );
            doubled
                .to_data()
                .assert_approx_eq::<f32>(&(want * 2.0).to_data(), Tolerance::rel_abs(1e-4, 1e-4));
        }
    }
}
