//! Max pooling on flex (f32) as plain loops, for the stem's 3x3 / 2 pooling outside autodiff
//! graphs: per channel plane and output row, the maximum of the window's input rows (a
//! vectorisable element-wise pass), then of each window's columns. Flex's `max_pool2d` is a
//! 3-D pooling that also tracks indices (`benches/conv.rs`-style measurement in the README:
//! 0.031 s against PyTorch's 0.020 s on the 512 px stem output).
//!
//! Padding counts as −∞ (a window always holds at least one input cell, as PyTorch requires
//! `padding ≤ kernel / 2`); NaN follows `f32::max` (dropped unless the whole window is NaN).

use burn::backend::Flex;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ops::ModuleOps;
use burn::backend::tensor::FloatTensor;
use rayon::prelude::*;

use burn::backend::Dispatch;
use burn::tensor::Tensor;

use super::extension::R2cnnOps;
use super::{contiguous, dims4, f32s, from_vec, supported};

type FlexTensor = FloatTensor<Flex>;

/// The pooling's geometry: kernel, stride and symmetric padding, each `[rows, columns]`.
pub type Pool2d = [[usize; 2]; 3];

/// The input cells `lo..hi` that output cell `o` covers along an axis of `size` cells.
fn span(o: usize, kernel: usize, stride: usize, pad: usize, size: usize) -> (usize, usize) {
    let start = o * stride;
    (start.saturating_sub(pad), (start + kernel - pad).min(size))
}

/// `[N, C, H, W]` → `[N, C, H', W']`, `H' = (H + 2·pad − kernel) / stride + 1`.
pub(super) fn forward(x: FlexTensor, [kernel, stride, pad]: Pool2d) -> FlexTensor {
    let [n, c, h, w] = dims4(&x);
    assert!(
        pad[0] <= kernel[0] / 2 && pad[1] <= kernel[1] / 2,
        "max_pool2d: padding {pad:?} larger than half the kernel {kernel:?}"
    );
    let ho = (h + 2 * pad[0] - kernel[0]) / stride[0] + 1;
    let wo = (w + 2 * pad[1] - kernel[1]) / stride[1] + 1;
    let x = contiguous(x);
    let src = f32s(&x);
    let mut out = vec![0.0f32; n * c * ho * wo];
    let arch = pulp::Arch::new();
    out.par_chunks_mut(ho * wo)
        .zip(src.par_chunks(h * w))
        .for_each(|(dst, plane)| {
            arch.dispatch(|| {
                let mut rows = vec![f32::NEG_INFINITY; w];
                for oy in 0..ho {
                    let (y0, y1) = span(oy, kernel[0], stride[0], pad[0], h);
                    rows.copy_from_slice(&plane[y0 * w..][..w]);
                    for y in y0 + 1..y1 {
                        for (m, v) in rows.iter_mut().zip(&plane[y * w..][..w]) {
                            *m = m.max(*v);
                        }
                    }
                    for (ox, d) in dst[oy * wo..][..wo].iter_mut().enumerate() {
                        let (x0, x1) = span(ox, kernel[1], stride[1], pad[1], w);
                        *d = rows[x0..x1]
                            .iter()
                            .fold(f32::NEG_INFINITY, |m, v| m.max(*v));
                    }
                }
            })
        });
    from_vec(out, vec![n, c, ho, wo])
}

/// The untracked-only step: never registered for a tracked input (those go to Burn's op).
#[derive(Debug)]
struct MaxPoolUntracked;

impl Backward<Flex, 1> for MaxPoolUntracked {
    type State = ();

    fn backward(self, _: Ops<(), 1>, _: &mut Gradients, _: &mut Checkpointer) {}
}

/// The op on `Autodiff<Flex, C>`: untracked inputs take the loops above; a tracked one (a
/// trainable stem) takes Burn's differentiable `max_pool2d`.
pub(super) fn autodiff<C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
    [kernel, stride, pad]: Pool2d,
) -> FloatTensor<Autodiff<Flex, C>> {
    match MaxPoolUntracked
        .prepare::<C>([x.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::UnTracked(prep) => prep.finish(forward(x.into_primitive(), [kernel, stride, pad])),
        OpsKind::Tracked(prep) => {
            drop(prep);
            <Autodiff<Flex, C> as ModuleOps<Autodiff<Flex, C>>>::max_pool2d(
                x,
                kernel,
                stride,
                pad,
                [1, 1],
                false,
            )
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution};

    #[test]
    fn windows_at_the_border_hold_only_input_cells() {
        // 3x3 / 2 with padding 1 on 5 cells: outputs 0..3 cover cells 0..2, 1..4, 3..5.
        assert_eq!(span(0, 3, 2, 1, 5), (0, 2));
        assert_eq!(span(1, 3, 2, 1, 5), (1, 4));
        assert_eq!(span(2, 3, 2, 1, 5), (3, 5));
        // No padding, stride 1.
        assert_eq!(span(3, 2, 1, 0, 5), (3, 5));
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
