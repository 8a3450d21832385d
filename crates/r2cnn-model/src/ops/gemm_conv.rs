//! The convolution op: forward by Burn's `conv2d` below [`crate::conv::COLUMNS_FROM_CHANNELS`]
//! output channels and by one product over im2col columns above (the faster of the two on
//! flex, `benches/conv.rs`), the columns dropped once the output exists. Backward: the input
//! gradient is Burn's (`conv2d_x_backward`, a transposed convolution), the bias gradient a
//! sum, the weight gradient `Σ_n dY_n · cols(x_n)ᵀ`, one well-shaped product per image over
//! columns rebuilt from the saved input. Burn's own weight gradient is a convolution with the
//! output gradient as kernel (on flex `C_in` skinny products); the composed
//! [`crate::conv::conv2d_columns`] keeps every image's columns (`KH·KW` times the input)
//! from the forward to the backward pass.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::{Autodiff, NodeId};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, TensorMetadata};
use burn::tensor::Slice;
use burn::tensor::ops::{ConvOptions, PadMode};

use super::R2cnnOps;

fn dims4<B: Backend>(t: &FloatTensor<B>) -> [usize; 4] {
    t.shape().dims()
}

pub(super) fn forward<B: Backend>(
    x: FloatTensor<B>,
    weight: FloatTensor<B>,
    bias: FloatTensor<B>,
    options: &ConvOptions<2>,
) -> FloatTensor<B> {
    let [n, _, h, w] = dims4::<B>(&x);
    let [o, c, kh, kw] = dims4::<B>(&weight);
    if o < crate::conv::COLUMNS_FROM_CHANNELS {
        return B::conv2d(x, weight, Some(bias), options.clone());
    }
    let [ho, wo] = out_size(options, [h, w], [kh, kw]);
    let cols = im2col::<B>(x, [kh, kw], options); // [N, C·KH·KW, H'·W']
    let weight = B::float_reshape(weight, [1, o, c * kh * kw].into());
    let y = B::float_matmul(weight, cols);
    let y = B::float_add(y, B::float_reshape(bias, [1, o, 1].into()));
    B::float_reshape(y, [n, o, ho, wo].into())
}

fn out_size(options: &ConvOptions<2>, [h, w]: [usize; 2], [kh, kw]: [usize; 2]) -> [usize; 2] {
    let [sh, sw] = options.stride;
    let [ph, pw] = options.padding_begin();
    [(h + 2 * ph - kh) / sh + 1, (w + 2 * pw - kw) / sw + 1]
}

/// `[N, C, H, W] → [N, C·KH·KW, H'·W']`, rows in the order `(c, i, j)` of the flattened
/// weight: row `(c, i, j)` holds input channel `c` at kernel tap `(i, j)` of every output
/// position.
fn im2col<B: Backend>(
    x: FloatTensor<B>,
    [kh, kw]: [usize; 2],
    options: &ConvOptions<2>,
) -> FloatTensor<B> {
    let [n, c, h, w] = dims4::<B>(&x);
    let [sh, sw] = options.stride;
    let [ph, pw] = options.padding_begin();
    let [ho, wo] = out_size(options, [h, w], [kh, kw]);
    let x = if ph == 0 && pw == 0 {
        x
    } else {
        B::float_pad(
            x,
            &[(0, 0), (0, 0), (ph, ph), (pw, pw)],
            PadMode::Constant(0.0),
        )
    };
    let axis = |start: usize, step: usize, len: usize| {
        Slice::with_step(
            start as isize,
            Some((start + step * (len - 1) + 1) as isize),
            step as isize,
        )
    };
    let taps: Vec<FloatTensor<B>> = (0..kh)
        .flat_map(|i| (0..kw).map(move |j| (i, j)))
        .map(|(i, j)| {
            let tap = B::float_slice(
                x.clone(),
                &[
                    Slice::from(0..n),
                    Slice::from(0..c),
                    axis(i, sh, ho),
                    axis(j, sw, wo),
                ],
            );
            B::float_reshape(tap, [n, c, 1, ho * wo].into())
        })
        .collect();
    let cols = B::float_cat(taps, 2); // [N, C, KH·KW, H'·W']
    B::float_reshape(cols, [n, c * kh * kw, ho * wo].into())
}

/// `Σ_n dY_n · cols(x_n)ᵀ`, one image's columns alive at a time.
fn weight_grad<B: Backend>(
    x: FloatTensor<B>,
    grad: FloatTensor<B>,
    weight_dims: [usize; 4],
    options: &ConvOptions<2>,
) -> FloatTensor<B> {
    let [n, c, h, w] = dims4::<B>(&x);
    let [o, _, kh, kw] = weight_dims;
    let [ho, wo] = out_size(options, [h, w], [kh, kw]);
    let mut sum: Option<FloatTensor<B>> = None;
    for i in 0..n {
        let one = |t: FloatTensor<B>, channels: usize, side: [usize; 2]| {
            B::float_slice(
                t,
                &[
                    Slice::from(i..i + 1),
                    Slice::from(0..channels),
                    Slice::from(0..side[0]),
                    Slice::from(0..side[1]),
                ],
            )
        };
        let cols = im2col::<B>(one(x.clone(), c, [h, w]), [kh, kw], options);
        let cols = B::float_reshape(cols, [c * kh * kw, ho * wo].into());
        let g = B::float_reshape(one(grad.clone(), o, [ho, wo]), [o, ho * wo].into());
        let part = B::float_matmul(g, B::float_transpose(cols));
        sum = Some(match sum {
            None => part,
            Some(s) => B::float_add(s, part),
        });
    }
    B::float_reshape(sum.expect("batch of at least one"), weight_dims.into())
}

#[derive(Debug)]
struct GemmConvBackward;

impl<B: Backend> Backward<B, 3> for GemmConvBackward {
    type State = (NodeId, NodeId, [usize; 4], ConvOptions<2>);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x_state, weight_state, weight_dims, options) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
        let weight = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(weight_state);
        if let Some(node) = node_bias {
            let [_, o, ho, wo] = dims4::<B>(&grad);
            let g = B::float_sum_dim(grad.clone(), 0); // [1, O, H', W']
            let g = B::float_sum_dim(B::float_reshape(g, [o, ho * wo].into()), 1);
            grads.register::<B>(node.id, B::float_reshape(g, [o].into()));
        }
        if let Some(node) = node_weight {
            let g = weight_grad::<B>(x.clone(), grad.clone(), weight_dims, &options);
            grads.register::<B>(node.id, g);
        }
        if let Some(node) = node_x {
            grads.register::<B>(node.id, B::conv2d_x_backward(x, weight, grad, options));
        }
    }
}

/// The op on `Autodiff<B, C>`: `B`'s forward, [`GemmConvBackward`] registered when anything
/// is tracked.
pub(super) fn autodiff<B: Backend + R2cnnOps, C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<B, C>>,
    weight: FloatTensor<Autodiff<B, C>>,
    bias: FloatTensor<Autodiff<B, C>>,
    options: ConvOptions<2>,
) -> FloatTensor<Autodiff<B, C>> {
    match GemmConvBackward
        .prepare::<C>([x.node(), weight.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let x_state = prep.checkpoint(&x);
            let weight_state = prep.checkpoint(&weight);
            let weight_dims = dims4::<B>(weight.primitive());
            let output = B::gemm_conv2d(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                options.clone(),
            );
            prep.finish((x_state, weight_state, weight_dims, options), output)
        }
        OpsKind::UnTracked(prep) => prep.finish(B::gemm_conv2d(
            x.into_primitive(),
            weight.into_primitive(),
            bias.into_primitive(),
            options,
        )),
    }
}
