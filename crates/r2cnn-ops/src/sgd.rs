//! The element-wise step of an SGD update on flex: `y ← a·y + b·x (+ c·z)` in `y`'s own
//! buffer, one pass over the operands.
//!
//! Burn's tensor arithmetic makes one pass per operation (`v·μ`, `+ g`, `p·λ`, `+`, `v·lr`,
//! `p −`: six passes over parameter-sized buffers for one momentum step, two of them into
//! new buffers). Written as two of these steps — the velocity `v ← μ·v + g + λ·p`, then
//! `p ← p − lr·v` — the update reads and writes each buffer about once. Each element is
//! computed in the order the composed operations use (`((a·y) + (b·x)) + (c·z)` in f32, no
//! fused multiply-add), so the result is bit for bit the composed one.
//!
//! `y` is written in place when the tensor owns its buffer alone (flex's copy on write
//! otherwise copies it first); `x` and `z` are only read. The tensors are split into chunks
//! over the threads.

use burn::backend::Flex;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::tensor::FloatTensor;
use burn::tensor::Shape;
use rayon::prelude::*;

use burn::backend::Dispatch;
use burn::tensor::Tensor;

use super::extension::R2cnnOps;
use super::{contiguous, f32s, f32s_mut, supported};

type FlexTensor = FloatTensor<Flex>;

/// Elements per parallel chunk: large enough that the split costs nothing next to the pass.
const CHUNK: usize = 1 << 16;

/// `a·y + b·x (+ c·z)` in `y`'s buffer; `x` and `z` have `y`'s shape.
pub(super) fn scale_add_flex(
    y: FlexTensor,
    a: f32,
    x: &FlexTensor,
    b: f32,
    z: Option<(&FlexTensor, f32)>,
) -> FlexTensor {
    let shape: Shape = burn::backend::TensorMetadata::shape(&y);
    for t in std::iter::once(x).chain(z.map(|(t, _)| t)) {
        assert_eq!(
            burn::backend::TensorMetadata::shape(t),
            shape,
            "ops::scale_add: operands of different shapes"
        );
    }
    let x = contiguous(x.clone());
    let z = z.map(|(t, c)| (contiguous(t.clone()), c));
    let mut y = contiguous(y);
    let ys = f32s_mut(&mut y);
    let xs = f32s(&x);
    match &z {
        None => ys
            .par_chunks_mut(CHUNK)
            .zip(xs.par_chunks(CHUNK))
            .for_each(|(ys, xs)| {
                for (y, &x) in ys.iter_mut().zip(xs) {
                    *y = a * *y + b * x;
                }
            }),
        Some((z, c)) => {
            let (zs, c) = (f32s(z), *c);
            ys.par_chunks_mut(CHUNK)
                .zip(xs.par_chunks(CHUNK))
                .zip(zs.par_chunks(CHUNK))
                .for_each(|((ys, xs), zs)| {
                    for ((y, &x), &z) in ys.iter_mut().zip(xs).zip(zs) {
                        *y = a * *y + b * x + c * z;
                    }
                });
        }
    }
    y
}

/// [`scale_add`] for tensors of `Autodiff<Flex>` outside autodiff graphs (an optimiser's
/// tensors are never tracked): on the inner tensors.
pub(super) fn autodiff<C: CheckpointStrategy>(
    y: FloatTensor<Autodiff<Flex, C>>,
    a: f32,
    x: &FloatTensor<Autodiff<Flex, C>>,
    b: f32,
    z: Option<(&FloatTensor<Autodiff<Flex, C>>, f32)>,
) -> FloatTensor<Autodiff<Flex, C>> {
    let out = scale_add_flex(
        y.into_primitive(),
        a,
        x.primitive(),
        b,
        z.map(|(t, c)| (t.primitive(), c)),
    );
    FloatTensor::<Autodiff<Flex, C>>::new(out)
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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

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
}
