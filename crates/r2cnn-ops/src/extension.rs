//! The backend extension (Burn's `#[backend_extension]`) through which the seam reaches the
//! flex kernels: one trait method per kernel entry point, implemented for `Flex` and
//! `Autodiff<Flex>` (f32). Boilerplate: what each method does is in its op's module.

use std::sync::Arc;

use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::ops::ActivationOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, backend_extension};
use burn::tensor::ops::ConvOptions;

use super::RoiTaps;
use super::conv::Then;
use super::conv::flex;

/// The ops. The convolutions' `options` must have groups 1, dilation 1 and symmetric padding.
#[backend_extension(Flex, Autodiff)]
pub trait R2cnnOps: Backend {
    /// `conv2d(x, weight, bias, options)`.
    ///
    /// # Shapes
    /// `x: [N, C, H, W]`, `weight: [O, C, KH, KW]`, `bias: [O]` → `[N, O, H', W']`
    fn tap_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `conv2d(x, weight, options)·scale + bias` (`scale: [O]` per output channel, a frozen
    /// batch norm's): one output pass outside autodiff graphs ([`Then::Nothing`]).
    ///
    /// # Shapes
    /// as [`R2cnnOps::tap_conv2d`]
    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `relu(conv2d(x, weight, options)·scale + bias)` ([`Then::Relu`]).
    ///
    /// # Shapes
    /// as [`R2cnnOps::tap_conv2d`]
    fn conv2d_scaled_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self>;

    /// `relu(conv2d(x, weight, options)·scale + bias + residual)` ([`Then::AddRelu`]).
    ///
    /// # Shapes
    /// as [`R2cnnOps::tap_conv2d`], `residual` the output's shape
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

    /// `acc + x · weight[first_row..first_row + K]` in `acc`'s buffer, outside autodiff graphs
    /// (the rows of a fully connected layer's weight that one part of its input meets).
    ///
    /// # Shapes
    /// `acc: [R, N]`, `x: [R, K]`, `weight: [K_all, N]` → `[R, N]`
    fn matmul_add_rows(
        acc: FloatTensor<Self>,
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        first_row: usize,
    ) -> FloatTensor<Self>;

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
    fn tap_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::forward(x, weight, None, bias, &options, Then::Nothing)
    }

    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::forward(x, weight, Some(scale), bias, &options, Then::Nothing)
    }

    fn conv2d_scaled_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::forward(x, weight, Some(scale), bias, &options, Then::Relu)
    }

    fn conv2d_scaled_add_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        let then = Then::AddRelu(residual);
        flex::forward(x, weight, Some(scale), bias, &options, then)
    }

    fn relu_keeping_output(x: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::relu(x)
    }

    fn roi_align(features: FloatTensor<Self>, taps: Arc<RoiTaps>) -> FloatTensor<Self> {
        super::roi_align::forward(features, &taps)
    }

    fn matmul_add_rows(
        acc: FloatTensor<Self>,
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        first_row: usize,
    ) -> FloatTensor<Self> {
        super::linear::matmul_add_rows_flex(acc, &x, &weight, first_row)
    }

    fn max_pool2d(x: FloatTensor<Self>, pool: [[usize; 2]; 3]) -> FloatTensor<Self> {
        super::max_pool::forward(x, pool)
    }

    fn scale_add(y: FloatTensor<Self>, a: f32, x: FloatTensor<Self>, b: f32) -> FloatTensor<Self> {
        super::sgd::scale_add_flex(y, a, &x, b, None)
    }

    fn scale_add3(
        y: FloatTensor<Self>,
        a: f32,
        x: FloatTensor<Self>,
        b: f32,
        z: FloatTensor<Self>,
        c: f32,
    ) -> FloatTensor<Self> {
        super::sgd::scale_add_flex(y, a, &x, b, Some((&z, c)))
    }
}

impl<C: CheckpointStrategy> R2cnnOps for Autodiff<Flex, C> {
    fn tap_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::autodiff::<C>(x, weight, bias, options)
    }

    fn conv2d_scaled(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::fused_autodiff::<C>(x, weight, scale, bias, Then::Nothing, options)
    }

    fn conv2d_scaled_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        flex::fused_autodiff::<C>(x, weight, scale, bias, Then::Relu, options)
    }

    fn conv2d_scaled_add_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        let then = Then::AddRelu(residual);
        flex::fused_autodiff::<C>(x, weight, scale, bias, then, options)
    }

    fn relu_keeping_output(x: FloatTensor<Self>) -> FloatTensor<Self> {
        super::relu::autodiff::<C>(x)
    }

    fn roi_align(features: FloatTensor<Self>, taps: Arc<RoiTaps>) -> FloatTensor<Self> {
        super::roi_align::autodiff::<C>(features, taps)
    }

    fn matmul_add_rows(
        acc: FloatTensor<Self>,
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        first_row: usize,
    ) -> FloatTensor<Self> {
        // Outside autodiff graphs, as `scale_add`: the values, untracked.
        let out = super::linear::matmul_add_rows_flex(
            acc.into_primitive(),
            x.primitive(),
            weight.primitive(),
            first_row,
        );
        FloatTensor::<Self>::new(out)
    }

    fn max_pool2d(x: FloatTensor<Self>, pool: [[usize; 2]; 3]) -> FloatTensor<Self> {
        super::max_pool::autodiff::<C>(x, pool)
    }

    fn scale_add(y: FloatTensor<Self>, a: f32, x: FloatTensor<Self>, b: f32) -> FloatTensor<Self> {
        super::sgd::autodiff::<C>(y, a, &x, b, None)
    }

    fn scale_add3(
        y: FloatTensor<Self>,
        a: f32,
        x: FloatTensor<Self>,
        b: f32,
        z: FloatTensor<Self>,
        c: f32,
    ) -> FloatTensor<Self> {
        super::sgd::autodiff::<C>(y, a, &x, b, Some((&z, c)))
    }
}
