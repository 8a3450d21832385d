//! The convolution op on flex (f32), forward and backward as shifted-tap matrix products
//! over the input's phase planes ([`super::taps`]: no im2col columns); the 3x3 stride-1
//! convolutions' forward pass, input gradient and weight gradient by Winograd
//! ([`super::winograd`]), the stem's 3-channel input over im2col columns ([`super::narrow`]).
//! The tap products' backward, image by image: weight gradient
//! `Σ_n dY_n · X_n[:, shifted]ᵀ` per tap into the weight's own layout, input gradient
//! `W_tapᵀ · dY_n` added into the shifted planes; bias gradient a sum. The backward pass
//! keeps only the input and the weight.
//!
//! What it replaces: Burn's `conv2d` computes its weight gradient as a convolution with the
//! output gradient as kernel (on flex `C_in` skinny products) and its input gradient as a
//! transposed convolution; the composed [`super::columns::conv2d_columns`] builds its columns
//! from Burn slices (two copies per kernel tap) and keeps every image's columns (`KH·KW` times
//! the input) from the forward to the backward pass; the op before this one wrote and read
//! back such columns (`KH·KW` times the input) in both passes.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::{Autodiff, NodeId};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::tensor::ops::ConvOptions;

use super::Then;
use super::geometry::Geometry;
use crate::{contiguous, dims4, f32s, from_vec, profile};

type FlexTensor = FloatTensor<Flex>;

/// `conv2d(x, weight, options)·scale + bias` (per output channel; no scale: 1) on flex, then
/// `then`: below [`TAP_PRODUCTS_FROM_CHANNELS`] input channels one product over im2col
/// columns per tile ([`super::narrow`]), 3x3 stride-1 convolutions by Winograd
/// ([`super::winograd`]), the others by the shifted-tap products of [`super::taps`].
pub(crate) fn forward(
    x: FlexTensor,
    weight: FlexTensor,
    scale: Option<FlexTensor>,
    bias: FlexTensor,
    options: &ConvOptions<2>,
    then: Then<FlexTensor>,
) -> FlexTensor {
    let (xd, wd) = (dims4(&x), dims4(&weight));
    let g = Geometry::new(xd, wd, options);
    let (n, o) = (xd[0], wd[0]);
    let key = |kernel| profile::Key {
        op: "conv",
        kernel,
        input: xd,
        shape: [o, g.kh, g.kw, g.stride[0]],
        pass: profile::Pass::Forward,
    };
    let (x, weight, bias) = (contiguous(x), contiguous(weight), contiguous(bias));
    let scale = scale.map(contiguous);
    let ones;
    let scale = match &scale {
        Some(s) => f32s(s),
        None => {
            ones = vec![1.0f32; o];
            &ones
        }
    };
    let then = then.map(contiguous);
    let (x, w, b) = (f32s(&x), f32s(&weight), f32s(&bias));
    let then = then.as_ref().map(f32s);
    let y = match super::winograd::choose(&g, o) {
        _ if g.c < TAP_PRODUCTS_FROM_CHANNELS => profile::timed(
            || key("columns"),
            || super::narrow::forward(x, n, w, scale, b, &g, then),
        ),
        Some(variant) => profile::timed(
            || key(variant.name()),
            || {
                let kept = super::weight_cache::transformed(&weight, variant, || {
                    super::winograd::transformed_weights(variant, w, g.c)
                });
                let kept = kept.as_deref().map(Vec::as_slice);
                super::winograd::forward(variant, x, n, w, kept, scale, b, &g, then)
            },
        ),
        None => profile::timed(
            || key("taps"),
            || super::taps::forward(x, n, w, scale, b, &g, then),
        ),
    };
    from_vec(y, vec![n, o, g.ho, g.wo])
}

/// Input channels from which the forward pass goes through shifted-tap products: each
/// product's inner dimension is `C`, too short below this for the product kernels (the stem,
/// 3 channels, goes through [`super::narrow`]'s columns).
const TAP_PRODUCTS_FROM_CHANNELS: usize = 16;

#[derive(Debug)]
struct TapConvBackward;

impl Backward<Flex, 3> for TapConvBackward {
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
        let weight = contiguous(checkpointer.retrieve_node_output::<FlexTensor>(weight_state));
        let (xd, wd) = (dims4(&x), dims4(&weight));
        let g = Geometry::new(xd, wd, &options);
        let (n, o) = (xd[0], wd[0]);
        if let Some(node) = node_bias {
            let s = Flex::float_sum_dim(grad.clone(), 0); // [1, O, H', W']
            let s = Flex::float_sum_dim(Flex::float_reshape(s, [o, g.ho * g.wo].into()), 1);
            grads.register::<Flex>(node.id, Flex::float_reshape(s, [o].into()));
        }
        let key = |kernel, pass| profile::Key {
            op: "conv",
            kernel,
            input: xd,
            shape: [o, g.kh, g.kw, g.stride[0]],
            pass,
        };
        let (x, weight, grad) = (f32s(&x), f32s(&weight), f32s(&grad));
        // A 3x3 stride-1 convolution's gradients by Winograd (the input gradient is a
        // convolution again), the others' by the tap products.
        let dw = node_weight.as_ref().and_then(|_| {
            match super::winograd::choose_weight_gradient(&g, o) {
                Some(variant) => profile::timed(
                    || key(variant.name(), profile::Pass::BackwardWeights),
                    || Some(super::winograd::weight_gradient(variant, x, n, grad, o, &g)),
                ),
                None => profile::timed(
                    || key("taps", profile::Pass::BackwardWeights),
                    || super::taps::backward(x, n, weight, grad, &g, false, true).1,
                ),
            }
        });
        let dx = node_x
            .as_ref()
            .and_then(|_| match super::winograd::choose(&g, o) {
                Some(variant) => profile::timed(
                    || key(variant.name(), profile::Pass::BackwardData),
                    || {
                        Some(super::winograd::input_gradient(
                            variant, grad, n, weight, &g,
                        ))
                    },
                ),
                None => profile::timed(
                    || key("taps", profile::Pass::BackwardData),
                    || super::taps::backward(x, n, weight, grad, &g, true, false).0,
                ),
            });
        if let (Some(node), Some(dw)) = (node_weight, dw) {
            grads.register::<Flex>(node.id, from_vec(dw, wd.to_vec()));
        }
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<Flex>(node.id, from_vec(dx, xd.to_vec()));
        }
    }
}

/// The op on `Autodiff<Flex, C>`: the forward above, [`TapConvBackward`] registered when
/// anything is tracked.
pub(crate) fn autodiff<C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
    weight: FloatTensor<Autodiff<Flex, C>>,
    bias: FloatTensor<Autodiff<Flex, C>>,
    options: ConvOptions<2>,
) -> FloatTensor<Autodiff<Flex, C>> {
    type Float<C> = FloatTensor<Autodiff<Flex, C>>;
    let plain = |x: Float<C>, w: Float<C>, b: Float<C>, options: &ConvOptions<2>| {
        let (x, w, b) = (x.into_primitive(), w.into_primitive(), b.into_primitive());
        forward(x, w, None, b, options, Then::Nothing)
    };
    match TapConvBackward
        .prepare::<C>([x.node(), weight.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let x_state = prep.checkpoint(&x);
            let weight_state = prep.checkpoint(&weight);
            let output = plain(x, weight, bias, &options);
            prep.finish((x_state, weight_state, options), output)
        }
        OpsKind::UnTracked(prep) => prep.finish(plain(x, weight, bias, &options)),
    }
}

/// The untracked-only steps of the fused ops: never registered for a tracked input (those
/// take the differentiable composition in [`fused_autodiff`]).
#[derive(Debug)]
struct FusedUntracked;

impl<const N: usize> Backward<Flex, N> for FusedUntracked {
    type State = ();

    fn backward(self, _: Ops<(), N>, _: &mut Gradients, _: &mut Checkpointer) {}
}

/// The fused ops on `Autodiff<Flex, C>`: `conv2d(x, weight)·scale + bias`, then `then`, in
/// one output pass when nothing is tracked; otherwise the weight times the scale, the tracked
/// op above, Burn's addition and [`crate::relu`]'s op, each with its own backward step.
pub(crate) fn fused_autodiff<C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
    weight: FloatTensor<Autodiff<Flex, C>>,
    scale: FloatTensor<Autodiff<Flex, C>>,
    bias: FloatTensor<Autodiff<Flex, C>>,
    then: Then<FloatTensor<Autodiff<Flex, C>>>,
    options: ConvOptions<2>,
) -> FloatTensor<Autodiff<Flex, C>> {
    type Ad<C> = Autodiff<Flex, C>;
    type Float<C> = FloatTensor<Ad<C>>;
    let fused = |x: Float<C>, w: Float<C>, s: Float<C>, b: Float<C>, then| {
        let (x, w, s, b) = (
            x.into_primitive(),
            w.into_primitive(),
            s.into_primitive(),
            b.into_primitive(),
        );
        forward(x, w, Some(s), b, &options, then)
    };
    // The tracked composition.
    let composed = |x: Float<C>, w: Float<C>, s: Float<C>, b: Float<C>, then: Then<Float<C>>| {
        let o = dims4(&w.clone().into_primitive())[0];
        let s = <Ad<C> as FloatTensorOps<Ad<C>>>::float_reshape(s, [o, 1, 1, 1].into());
        let w = <Ad<C> as FloatTensorOps<Ad<C>>>::float_mul(w, s);
        let y = autodiff::<C>(x, w, b, options.clone());
        let relu = <Ad<C> as crate::extension::R2cnnOps>::relu_keeping_output;
        match then {
            Then::Nothing => y,
            Then::Relu => relu(y),
            Then::AddRelu(r) => relu(<Ad<C> as FloatTensorOps<Ad<C>>>::float_add(y, r)),
        }
    };
    match then {
        Then::Nothing | Then::Relu => match FusedUntracked
            .prepare::<C>([x.node(), weight.node(), scale.node(), bias.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::UnTracked(prep) => {
                let then = then.map(|_| unreachable!("no residual"));
                prep.finish(fused(x, weight, scale, bias, then))
            }
            OpsKind::Tracked(prep) => {
                drop(prep);
                composed(x, weight, scale, bias, then)
            }
        },
        Then::AddRelu(r) => match FusedUntracked
            .prepare::<C>([x.node(), weight.node(), scale.node(), bias.node(), r.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::UnTracked(prep) => {
                let then = Then::AddRelu(r.into_primitive());
                prep.finish(fused(x, weight, scale, bias, then))
            }
            OpsKind::Tracked(prep) => {
                drop(prep);
                composed(x, weight, scale, bias, Then::AddRelu(r))
            }
        },
    }
}
