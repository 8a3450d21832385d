//! Moving small arrays between the host and the device: a float tensor's values read back,
//! index lists and row-major target matrices uploaded. The stages sample and decode on the
//! host, so these are their one crossing point.

use burn::prelude::*;
use burn::tensor::TensorData;

/// A float tensor's values on the host, row-major (detached from any autodiff graph).
pub fn to_host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.detach()
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .expect("float data")
}

/// An index list as a `[len]` integer tensor (for `select`).
pub fn index_tensor(v: &[usize], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|&i| i as i64).collect::<Vec<_>>(), [v.len()]),
        device,
    )
}

/// Row-major values as a `[len / cols, cols]` float tensor.
pub fn rows_tensor(v: Vec<f32>, cols: usize, device: &Device) -> Tensor<2> {
    let rows = v.len() / cols;
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}
