//! The compute under r2grasp's network: one function per operation the network and its
//! training run, each deciding here — never in model code — which kernel serves the tensor's
//! backend, and the devices those tensors live on.
//!
//! - [`conv2d`] (`conv/`): every convolution, with what follows it ([`Then`]); on flex the
//!   shifted-tap op with its own backward pass and the fused output pass, elsewhere the
//!   columns product or Burn's `conv2d`; [`conv_layer`] runs Burn's `Conv2d` layers through it;
//! - [`linear::forward_cat`]: a fully connected layer over concatenated inputs, part by part
//!   outside autodiff devices (no concatenated copy), over the concatenation otherwise;
//! - [`relu`]: a ReLU keeping its output for the backward pass on flex, Burn's elsewhere;
//! - [`max_pool2d`]: plain loops on flex outside autodiff graphs, Burn's otherwise;
//! - [`RoiAlign::forward`] (`roi_align/`): the flex op (plain loops over each box's sparse
//!   taps, its own backward pass), the separable matrix products elsewhere;
//! - [`scale_add`]: `a·y + b·x (+ c·z)` in one pass in `y`'s buffer on flex (the
//!   element-wise steps of train's SGD update), Burn's arithmetic elsewhere;
//! - [`profile`]: seconds per kernel, shape and pass, opt-in, for the benches' tables;
//! - [`memory`]: the allocator setting the inference entry points make (freed buffers kept
//!   for the next call instead of fresh pages from the kernel);
//! - [`backend`]: devices by name (`--device cuda:1`, `wgpu:cpu`…), opened with clear errors
//!   ([`cuda_driver`] asks the NVIDIA driver first).
//!
//! Only flex has the kernels (`Flex` and `Autodiff<Flex>`, f32), reached through one backend
//! extension (`extension`); the matrix products go through a bounds-checked wrapper over the
//! `gemm` crate (`gemm`). That wrapper, the driver probe and the two `mallopt` calls of
//! [`memory`] are the workspace's only unsafe code. Each op's tests sit beside it and run
//! the kernel against the generic path. The network itself (`r2cnn-model`) calls these functions and holds no
//! kernel, no device code and no unsafe code.

pub mod backend;
pub mod conv;
pub mod conv_layer;
pub mod cuda_driver;
mod extension;
mod gemm;
pub mod linear;
mod max_pool;
pub mod memory;
pub mod profile;
mod relu;
pub mod roi_align;
mod sgd;

pub use conv::{COLUMNS_FROM_CHANNELS, ConvSpec, Then, conv2d, conv2d_columns};
pub use max_pool::max_pool2d;
pub use relu::relu;
pub use roi_align::{RoiAlign, RoiTaps};
pub use sgd::scale_add;

use burn::backend::tensor::FloatTensor;
use burn::backend::{DispatchDevice, Flex};
use burn::tensor::{DType, Tensor, TensorData};

/// Whether `x` can take the flex kernels: an f32 tensor on flex (with or without autodiff).
pub(crate) fn supported<const D: usize>(x: &Tensor<D>) -> bool {
    let flex = match x.device().as_dispatch() {
        DispatchDevice::Flex(_) => true,
        DispatchDevice::Autodiff(inner) => matches!(**inner, DispatchDevice::Flex(_)),
        #[allow(unreachable_patterns)]
        _ => false,
    };
    flex && x.dtype() == DType::F32
}

fn dims4(t: &FloatTensor<Flex>) -> [usize; 4] {
    burn::backend::TensorMetadata::shape(t).dims()
}

fn f32s(t: &FloatTensor<Flex>) -> &[f32] {
    t.as_slice::<f32>()
        .expect("r2cnn ops: f32 tensors (checked by ops::supported)")
}

/// The values of a contiguous f32 tensor ([`contiguous`]) to write in place: flex copies a
/// buffer that other tensors share first, so no other tensor sees the writes.
fn f32s_mut(t: &mut FloatTensor<Flex>) -> &mut [f32] {
    let (start, end) = t
        .layout()
        .contiguous_offsets()
        .expect("r2cnn ops: a contiguous tensor (ops::contiguous)");
    &mut t.storage_mut::<f32>()[start..end]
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
