//! Burn backend ops of this project (Burn's `#[backend_extension]`), with their own backward
//! passes where they train:
//!
//! - [`gemm_conv2d`]: a convolution as shifted-tap matrix products over the input's stride
//!   phase planes, one per kernel tap, accumulated in cache-sized tiles (`tap_conv`; no
//!   im2col columns); its backward pass keeps only its input and weight and computes the
//!   weight and input gradients as tap products too (`gemm_conv`); the products go through
//!   the bounds-checked wrapper over the `gemm` crate (`gemm`, the crate's only unsafe code);
//! - [`conv2d_scaled`]: the convolution with what follows it — a per-channel scale (a frozen
//!   batch norm), the bias, a residual sum, a ReLU — in the convolution's own output pass
//!   outside autodiff graphs (inference, frozen stages); tracked inputs take the scaled
//!   weight, the convolution op, the sum and [`relu`] in turn;
//! - [`relu`]: a ReLU whose backward pass keeps its *output*. Burn's ReLU keeps its input,
//!   which nothing else needs — the next layer keeps the output — so every rectified tensor
//!   of a trainable layer was held twice until its gradient was computed; and the input,
//!   no longer shared, can be rectified in place;
//! - [`roi_align`]: RoIAlign as loops over each box's sparse sampling taps (`roi_align`);
//! - [`max_pool2d`]: max pooling as loops, outside autodiff graphs (`max_pool`);
//! - [`scale_add`]: `a·y + b·x (+ c·z)` in one pass in `y`'s buffer, the element-wise steps
//!   of train's SGD update (`sgd`).
//!
//! Only flex implements them (`Flex` and `Autodiff<Flex>`, f32); tensors of other backends
//! go to Burn's own `relu` and `max_pool2d`, the composed [`crate::conv::conv2d_columns`]
//! (see [`crate::conv::forward_with`]), [`crate::roi_align::RoiAlign::forward_products`] and
//! Burn's tensor arithmetic (for [`scale_add`]).

mod gemm;
mod gemm_conv;
mod max_pool;
mod roi_align;
mod sgd;
mod tap_conv;

pub use roi_align::RoiTaps;

use burn::backend::autodiff::Autodiff;
use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::ops::ActivationOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, DispatchDevice, Flex, backend_extension};
use burn::tensor::ops::ConvOptions;
use burn::tensor::{DType, Tensor, TensorData};

/// The ops. `gemm_conv2d`'s `options` must have groups 1, dilation 1 and symmetric padding.
#[backend_extension(Flex, Autodiff)]
pub trait R2cnnOps: Backend {
    /// `conv2d(x, weight, bias, options)`.
    ///
    /// # Shapes
    /// `x: [N, C, H, W]`, `weight: [O, C, KH, KW]`, `bias: [O]` → `[N, O, H', W']`
    fn gemm_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `conv2d(x, weight, options)·scale + bias` (`scale: [O]` per output channel, a frozen
    /// batch norm's), rectified if `relu`: one output pass outside autodiff graphs.
    ///
    /// # Shapes
    /// as [`R2cnnOps::gemm_conv2d`]
    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self>;

    /// `relu(conv2d(x, weight, options)·scale + bias + residual)`: one output pass outside
    /// autodiff graphs.
    ///
    /// # Shapes
    /// as [`R2cnnOps::gemm_conv2d`], `residual` the output's shape
    fn conv2d_scaled_add_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `max(x, 0)`, any shape.
    fn relu_keeping_output(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// RoIAlign of one image's features `[1, C, H, W]` → `[R, C, out_h, out_w]`.
    fn roi_align(features: FloatTensor<Self>, taps: Arc<RoiTaps>) -> FloatTensor<Self>;

    /// Max pooling `[N, C, H, W]` → `[N, C, H', W']` with `pool = [kernel, stride, padding]`
    /// (symmetric padding counting as −∞, dilation 1, floor mode).
    fn max_pool2d(x: FloatTensor<Self>, pool: [[usize; 2]; 3]) -> FloatTensor<Self>;

    /// `a·y + b·x` in `y`'s buffer, outside autodiff graphs; same shapes, any shape.
    fn scale_add(y: FloatTensor<Self>, a: f32, x: FloatTensor<Self>, b: f32) -> FloatTensor<Self>;

    /// `a·y + b·x + c·z` in `y`'s buffer, outside autodiff graphs; same shapes, any shape.
    fn scale_add3(
        y: FloatTensor<Self>,
        a: f32,
        x: FloatTensor<Self>,
        b: f32,
        z: FloatTensor<Self>,
        c: f32,
    ) -> FloatTensor<Self>;
}

impl R2cnnOps for Flex {
    fn gemm_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        gemm_conv::forward(x, weight, None, bias, &options, gemm_conv::Then::None)
    }

    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self> {
        let then = if relu {
            gemm_conv::Then::Relu
        } else {
            gemm_conv::Then::None
        };
        gemm_conv::forward(x, weight, Some(scale), bias, &options, then)
    }

    fn conv2d_scaled_add_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        let then = gemm_conv::Then::AddRelu(residual);
        gemm_conv::forward(x, weight, Some(scale), bias, &options, then)
    }

    fn relu_keeping_output(x: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::relu(x)
    }

    fn roi_align(features: FloatTensor<Self>, taps: Arc<RoiTaps>) -> FloatTensor<Self> {
        roi_align::forward(features, &taps)
    }

    fn max_pool2d(x: FloatTensor<Self>, pool: [[usize; 2]; 3]) -> FloatTensor<Self> {
        max_pool::forward(x, pool)
    }

    fn scale_add(y: FloatTensor<Self>, a: f32, x: FloatTensor<Self>, b: f32) -> FloatTensor<Self> {
        sgd::scale_add(y, a, &x, b, None)
    }

    fn scale_add3(
        y: FloatTensor<Self>,
        a: f32,
        x: FloatTensor<Self>,
        b: f32,
        z: FloatTensor<Self>,
        c: f32,
    ) -> FloatTensor<Self> {
        sgd::scale_add(y, a, &x, b, Some((&z, c)))
    }
}

/// Whether `x` can take the ops of this module: an f32 tensor on flex (with or without
/// autodiff).
pub fn supported<const D: usize>(x: &Tensor<D>) -> bool {
    let flex = match x.device().as_dispatch() {
        DispatchDevice::Flex(_) => true,
        DispatchDevice::Autodiff(inner) => matches!(**inner, DispatchDevice::Flex(_)),
        #[allow(unreachable_patterns)]
        _ => false,
    };
    flex && x.dtype() == DType::F32
}

/// [`R2cnnOps::gemm_conv2d`] on high-level tensors; the caller checks [`supported`] for `x`
/// (the weight and bias are on its device, of its dtype).
pub fn gemm_conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Tensor<1>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::gemm_conv2d(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        options,
    ))
}

/// [`R2cnnOps::conv2d_scaled`] (`residual: None`) or [`R2cnnOps::conv2d_scaled_add_relu`]
/// on high-level tensors; the caller checks [`supported`] for `x`.
pub fn conv2d_scaled(
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Tensor<1>,
    bias: Tensor<1>,
    residual: Option<Tensor<4>>,
    relu: bool,
    options: ConvOptions<2>,
) -> Tensor<4> {
    let (x, w) = (x.into_dispatch(), weight.into_dispatch());
    let (s, b) = (scale.into_dispatch(), bias.into_dispatch());
    Tensor::from_dispatch(match residual {
        None => <Dispatch as R2cnnOps>::conv2d_scaled(x, w, s, b, options, relu),
        Some(r) => {
            <Dispatch as R2cnnOps>::conv2d_scaled_add_relu(x, w, s, b, r.into_dispatch(), options)
        }
    })
}

/// [`R2cnnOps::roi_align`] on high-level tensors; the caller checks [`supported`].
pub fn roi_align(features: Tensor<4>, taps: RoiTaps) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::roi_align(
        features.into_dispatch(),
        Arc::new(taps),
    ))
}

/// Max pooling with `kernel`, `stride` and symmetric `padding` (dilation 1, floor mode): on
/// flex the loops of `max_pool` for inputs outside autodiff graphs, Burn's `max_pool2d`
/// otherwise.
pub fn max_pool2d(
    x: Tensor<4>,
    kernel: [usize; 2],
    stride: [usize; 2],
    padding: [usize; 2],
) -> Tensor<4> {
    if !supported(&x) || x.is_tracked() {
        let options = burn::tensor::ops::MaxPoolOptions::new(kernel)
            .with_stride(stride)
            .with_padding(padding);
        return burn::tensor::module::max_pool2d(x, options);
    }
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::max_pool2d(
        x.into_dispatch(),
        [kernel, stride, padding],
    ))
}

/// `a·y + b·x (+ c·z)`, the element-wise step of an SGD update (see `sgd`): on flex one pass
/// in `y`'s buffer, computed in the order of the composed operations (bit for bit their
/// result); Burn's arithmetic elsewhere and for tensors in an autodiff graph.
pub fn scale_add<const D: usize>(
    y: Tensor<D>,
    a: f64,
    x: Tensor<D>,
    b: f64,
    z: Option<(Tensor<D>, f64)>,
) -> Tensor<D> {
    let tracked =
        y.is_tracked() || x.is_tracked() || z.as_ref().is_some_and(|(t, _)| t.is_tracked());
    if !supported(&y) || tracked {
        let scaled = |t: Tensor<D>, f: f64| if f == 1.0 { t } else { t.mul_scalar(f) };
        let sum = scaled(y, a) + scaled(x, b);
        return match z {
            Some((z, c)) => sum + scaled(z, c),
            None => sum,
        };
    }
    let (a, b) = (a as f32, b as f32);
    Tensor::from_dispatch(match z {
        None => <Dispatch as R2cnnOps>::scale_add(y.into_dispatch(), a, x.into_dispatch(), b),
        Some((z, c)) => <Dispatch as R2cnnOps>::scale_add3(
            y.into_dispatch(),
            a,
            x.into_dispatch(),
            b,
            z.into_dispatch(),
            c as f32,
        ),
    })
}

/// ReLU keeping its output for the backward pass (flex), Burn's `relu` elsewhere.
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

impl<C: CheckpointStrategy> R2cnnOps for Autodiff<Flex, C> {
    fn gemm_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        gemm_conv::autodiff::<C>(x, weight, bias, options)
    }

    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self> {
        gemm_conv::fused_autodiff::<C>(x, weight, scale, bias, None, relu, options)
    }

    fn conv2d_scaled_add_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        let r = Some(residual);
        gemm_conv::fused_autodiff::<C>(x, weight, scale, bias, r, true, options)
    }

    fn relu_keeping_output(x: FloatTensor<Self>) -> FloatTensor<Self> {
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

    fn roi_align(features: FloatTensor<Self>, taps: Arc<RoiTaps>) -> FloatTensor<Self> {
        roi_align::autodiff::<C>(features, taps)
    }

    fn max_pool2d(x: FloatTensor<Self>, pool: [[usize; 2]; 3]) -> FloatTensor<Self> {
        max_pool::autodiff::<C>(x, pool)
    }

    fn scale_add(y: FloatTensor<Self>, a: f32, x: FloatTensor<Self>, b: f32) -> FloatTensor<Self> {
        sgd::autodiff::<C>(y, a, &x, b, None)
    }

    fn scale_add3(
        y: FloatTensor<Self>,
        a: f32,
        x: FloatTensor<Self>,
        b: f32,
        z: FloatTensor<Self>,
        c: f32,
    ) -> FloatTensor<Self> {
        sgd::autodiff::<C>(y, a, &x, b, Some((&z, c)))
    }
}

fn dims4(t: &FloatTensor<Flex>) -> [usize; 4] {
    burn::backend::TensorMetadata::shape(t).dims()
}

fn f32s(t: &FloatTensor<Flex>) -> &[f32] {
    t.as_slice::<f32>()
        .expect("r2cnn ops: f32 tensors (checked by ops::supported)")
}

fn contiguous(t: FloatTensor<Flex>) -> FloatTensor<Flex> {
    if t.as_slice::<f32>().is_some() {
        t
    } else {
        t.to_contiguous()
    }
}

fn from_vec(values: Vec<f32>, shape: Vec<usize>) -> FloatTensor<Flex> {
    FloatTensor::<Flex>::from_data(TensorData::new(values, shape))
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

    #[test]
    fn scale_add_is_the_composed_arithmetic_bit_for_bit() {
        // On flex, with and without autodiff (untracked tensors, as an optimiser's are): the
        // composed `y·a + x·b + z·c` (the products by 1 skipped, as the SGD step does) to the
        // bit, over more elements than one parallel chunk, with a transposed (non-contiguous)
        // `x`, and a `y` whose buffer is shared, which must stay as it was.
        for device in [Device::flex(), Device::flex().autodiff()] {
            let n = 5 * ((1 << 16) + 3);
            let t = |seed: u64| {
                let v: Vec<f32> = (0..n)
                    .map(|i| ((i as u64 * 2654435761 + seed) % 1000) as f32 / 37.0 - 13.0)
                    .collect();
                Tensor::<2>::from_data(TensorData::new(v, [n / 5, 5]), &device)
            };
            let (y, z) = (t(1), t(3));
            let x = t(2).reshape([5, n / 5]).transpose();
            let composed = |y: Tensor<2>, a: f64, x: Tensor<2>, b: f64, z: Option<f64>| {
                let y = if a == 1.0 { y } else { y.mul_scalar(a) };
                let x = if b == 1.0 { x } else { x.mul_scalar(b) };
                match z {
                    Some(c) => y + x + t(3).mul_scalar(c),
                    None => y + x,
                }
            };
            for (a, b, c) in [
                (0.9, 1.0, Some(0.0005)),
                (0.8, 0.7, Some(0.007)),
                (1.0, 0.0005, None),
                (1.0, -0.001, None),
            ] {
                let want = composed(y.clone(), a, x.clone(), b, c).into_data();
                let kept = y.clone();
                let got = scale_add(y.clone(), a, x.clone(), b, c.map(|c| (z.clone(), c)));
                got.into_data().assert_eq(&want, true);
                kept.into_data().assert_eq(&t(1).into_data(), true);
            }
            // In place when `y` owns its buffer: the result is correct all the same.
            let want = composed(t(1), 0.5, t(2), 2.0, None).into_data();
            scale_add(t(1), 0.5, t(2), 2.0, None)
                .into_data()
                .assert_eq(&want, true);
        }
    }

    #[test]
    fn max_pool_matches_burns() {
        // The stem's 3x3 / 2 with padding 1 on odd and even sizes, a 2x2 / 2 without padding
        // and a 3x2 / 1: values against Burn's max_pool2d on random inputs (batch 2); on an
        // autodiff device a tracked input takes Burn's op and its gradient.
        let device = Device::flex();
        for (shape, kernel, stride, padding) in [
            ([2, 3, 9, 8], [3, 3], [2, 2], [1, 1]),
            ([1, 2, 10, 11], [3, 3], [2, 2], [1, 1]),
            ([1, 4, 6, 8], [2, 2], [2, 2], [0, 0]),
            ([1, 1, 5, 7], [3, 2], [1, 1], [1, 0]),
        ] {
            let x = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
            let options = burn::tensor::ops::MaxPoolOptions::new(kernel)
                .with_stride(stride)
                .with_padding(padding);
            let want = burn::tensor::module::max_pool2d(x.clone(), options);
            let got = max_pool2d(x.clone(), kernel, stride, padding);
            got.into_data().assert_eq(&want.into_data(), true);
        }
        let x = Tensor::<4>::random([1, 2, 7, 7], Distribution::Normal(0.0, 1.0), &device);
        let ad = Device::flex().autodiff();
        let frozen = Tensor::<4>::from_data(x.to_data(), &ad);
        let tracked = frozen.clone().require_grad();
        let want = max_pool2d(x, [3, 3], [2, 2], [1, 1]).into_data();
        max_pool2d(frozen, [3, 3], [2, 2], [1, 1])
            .into_data()
            .assert_eq(&want, true);
        let y = max_pool2d(tracked.clone(), [3, 3], [2, 2], [1, 1]);
        y.to_data().assert_eq(&want, true);
        let grads = y.sum().backward();
        let g = tracked
            .grad(&grads)
            .expect("a tracked input gets a gradient");
        // Each of the 2 x 16 outputs sends 1 to its window's maximum.
        assert_eq!(g.sum().into_scalar::<f32>(), 32.0);
    }
}
