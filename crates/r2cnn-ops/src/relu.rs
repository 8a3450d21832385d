//! ReLU keeping its *output* for the backward pass (flex), Burn's `relu` elsewhere. Burn's
//! ReLU keeps its input, which nothing else needs — the next layer keeps the output — so every
//! rectified tensor of a trainable layer was held twice until its gradient was computed; and
//! the input, no longer shared, can be rectified in place.

use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::ops::ActivationOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, Flex};
use burn::tensor::Tensor;

use super::extension::R2cnnOps;
use super::supported;

/// `max(x, 0)`, any shape: the op keeping its output on flex, Burn's `relu` elsewhere.
pub fn relu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !supported(&x) {
        return burn::tensor::activation::relu(x);
    }
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::relu_keeping_output(
        x.into_dispatch(),
    ))
}

#[derive(Debug)]
struct ReluBackward;

impl<B: Backend> Backward<B, 1> for ReluBackward {
    /// The output.
    type State = FloatTensor<B>;

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        // The output is positive exactly where the input is: Burn's `relu_backward` masks by
        // `≤ 0` either way.
        let output = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::relu_backward(output, grad)
        });
    }
}

/// The op on `Autodiff<Flex, C>`: [`ReluBackward`] with the output as its state when the
/// input is tracked.
pub(super) fn autodiff<C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
) -> FloatTensor<Autodiff<Flex, C>> {
    match ReluBackward
        .prepare::<C>([x.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let y = Flex::relu(x.into_primitive());
            prep.finish(y.clone(), y)
        }
        OpsKind::UnTracked(prep) => prep.finish(Flex::relu(x.into_primitive())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution, TensorData};

    #[test]
    fn relu_matches_burns_values_and_gradients() {
        // Through a product before and after (so the gradient reaching the ReLU and the one
        // it passes on both matter), with exact zeros in the input: Burn passes no gradient
        // at 0, and neither does the output-based mask.
        let device = Device::flex().autodiff();
        let a = Tensor::<2>::random([5, 6], Distribution::Normal(0.0, 1.0), &device);
        let a = a
            .clone()
            .mask_fill(a.abs().lower_elem(0.3), 0.0)
            .require_grad();
        let m = Tensor::<2>::random([6, 4], Distribution::Normal(0.0, 1.0), &device);
        let probe = Tensor::<2>::random([5, 4], Distribution::Normal(0.0, 1.0), &device);
        let run = |ours: bool| {
            let x = a.clone() * 2.0;
            let y = if ours {
                relu(x)
            } else {
                burn::tensor::activation::relu(x)
            };
            let out = y.clone().matmul(m.clone()) * probe.clone();
            let grads = out.sum().backward();
            (y.into_data(), a.grad(&grads).unwrap().into_data())
        };
        let (y_ours, g_ours) = run(true);
        let (y_burn, g_burn) = run(false);
        y_ours.assert_eq(&y_burn, true);
        g_ours.assert_eq(&g_burn, true);
        let zeros = a.clone().equal_elem(0.0).int().sum().into_scalar::<i64>();
        assert!(zeros > 0, "the input has exact zeros");
        // Untracked tensors and other shapes: plain max(x, 0).
        let x = Tensor::<3>::from_data(
            TensorData::new(vec![-1.0f32, 0.0, 2.5, -0.0], [1, 2, 2]),
            &Device::flex(),
        );
        relu(x).into_data().assert_eq(
            &TensorData::new(vec![0.0f32, 0.0, 2.5, 0.0], [1, 2, 2]),
            true,
        );
    }
}
