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

use super::{contiguous, f32s};

type FlexTensor = FloatTensor<Flex>;

/// Elements per parallel chunk: large enough that the split costs nothing next to the pass.
const CHUNK: usize = 1 << 16;

/// `a·y + b·x (+ c·z)` in `y`'s buffer; `x` and `z` have `y`'s shape.
pub(super) fn scale_add(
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
    let (start, end) = y
        .layout()
        .contiguous_offsets()
        .expect("contiguous after ops::contiguous");
    let ys = &mut y.storage_mut::<f32>()[start..end];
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
    let out = scale_add(
        y.into_primitive(),
        a,
        x.primitive(),
        b,
        z.map(|(t, c)| (t.primitive(), c)),
    );
    FloatTensor::<Autodiff<Flex, C>>::new(out)
}
