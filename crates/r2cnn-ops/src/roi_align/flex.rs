//! RoIAlign on flex (f32) as plain loops over a channel-blocked copy of the map, forward and
//! backward. Bin `(i, j)` of box `r` is `Σ_a Σ_b wy_a·wx_b·F[:, y_a, x_b]` over the box's
//! sparse separable taps ([`RoiTaps`], at most `2·sampling_ratio` per bin and axis), so a bin
//! costs a few vector multiply-adds over a block of channels instead of products over the
//! whole map (the composed [`crate::roi_align::RoiAlign`] paths). The backward pass needs only
//! the taps and the map's shape — the features themselves are not kept.

use std::sync::Arc;

use burn::backend::Flex;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::tensor::FloatTensor;
use rayon::prelude::*;

use burn::backend::Dispatch;
use burn::tensor::Tensor;

use crate::extension::R2cnnOps;
use crate::{contiguous, dims4, f32s, from_vec};

type FlexTensor = FloatTensor<Flex>;

/// Channels per block: one block of one map cell is one 64-byte cache line.
const BLOCK: usize = 16;

/// The sampling taps of R boxes for one output shape: per box and output row `i`,
/// `per_bin` pairs (map row, weight), and likewise per output column. A bin's value is
/// `Σ_a Σ_b wy_a · wx_b · F[y_a, x_b]`; a pair may repeat a cell or carry weight 0.
#[derive(Debug, Clone, PartialEq)]
pub struct RoiTaps {
    /// Output bins per column.
    pub out_h: usize,
    /// Output bins per row.
    pub out_w: usize,
    /// Pairs per bin and axis.
    pub per_bin: usize,
    /// `[R, out_h, per_bin]` pairs (map row, weight).
    pub rows: Vec<(u32, f32)>,
    /// `[R, out_w, per_bin]` pairs (map column, weight).
    pub cols: Vec<(u32, f32)>,
}

impl RoiTaps {
    /// Boxes.
    pub fn boxes(&self) -> usize {
        self.rows.len() / (self.out_h * self.per_bin).max(1)
    }

    fn row(&self, r: usize, i: usize) -> &[(u32, f32)] {
        &self.rows[(r * self.out_h + i) * self.per_bin..][..self.per_bin]
    }

    fn col(&self, r: usize, j: usize) -> &[(u32, f32)] {
        &self.cols[(r * self.out_w + j) * self.per_bin..][..self.per_bin]
    }
}

/// The channel blocks of `c` channels: `(first channel, channels)`.
fn blocks(c: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..c).step_by(BLOCK).map(move |c0| (c0, BLOCK.min(c - c0)))
}

/// `[C, HW]` → blocked `[⌈C/BLOCK⌉][HW][BLOCK]`, the lanes past channel C zero: every block
/// is BLOCK wide, so the channel loops have a fixed length.
fn to_blocks(src: &[f32], c: usize, hw: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; c.div_ceil(BLOCK) * BLOCK * hw];
    for (c0, cb) in blocks(c) {
        let dst = &mut out[c0 * hw..][..BLOCK * hw];
        for q in 0..cb {
            let plane = &src[(c0 + q) * hw..][..hw];
            for (p, v) in plane.iter().enumerate() {
                dst[p * BLOCK + q] = *v;
            }
        }
    }
    out
}

/// The inverse of [`to_blocks`] (the padding lanes dropped).
fn from_blocks(src: &[f32], c: usize, hw: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; c * hw];
    for (c0, cb) in blocks(c) {
        let block = &src[c0 * hw..][..BLOCK * hw];
        for q in 0..cb {
            let plane = &mut out[(c0 + q) * hw..][..hw];
            for (p, v) in plane.iter_mut().enumerate() {
                *v = block[p * BLOCK + q];
            }
        }
    }
    out
}

/// Offset of map cell `(y, x)` in a block of a map `w` cells wide.
#[inline(always)]
fn at(y: u32, x: u32, w: usize) -> usize {
    (y as usize * w + x as usize) * BLOCK
}

/// Box `k`'s output `[C, out_h, out_w]` from the blocked map (`size = [C, W]`). Inlined into
/// `pulp`'s dispatch, so the fixed-length channel loops compile for the widest SIMD the CPU
/// has.
#[inline(always)]
fn pool_box(map: &[f32], taps: &RoiTaps, k: usize, [c, w]: [usize; 2], out_r: &mut [f32]) {
    let hw = map.len() / (c.div_ceil(BLOCK) * BLOCK);
    let (oh, ow) = (taps.out_h, taps.out_w);
    let bins = oh * ow;
    for (c0, cb) in blocks(c) {
        let block = &map[c0 * hw..][..BLOCK * hw];
        for i in 0..oh {
            for j in 0..ow {
                let mut acc = [0.0f32; BLOCK];
                for &(y, wy) in taps.row(k, i) {
                    for &(x, wx) in taps.col(k, j) {
                        let weight = wy * wx;
                        let cell: &[f32; BLOCK] = block[at(y, x, w)..][..BLOCK]
                            .try_into()
                            .expect("BLOCK lanes");
                        for (a, v) in acc.iter_mut().zip(cell) {
                            *a += weight * v;
                        }
                    }
                }
                for (q, a) in acc.iter().take(cb).enumerate() {
                    out_r[(c0 + q) * bins + i * ow + j] = *a;
                }
            }
        }
    }
}

/// Channel block `(c0, cb)` of the features' gradient (`part`, one BLOCK-wide block of the
/// blocked layout) from the output gradient `g` (`[R, C, out_h, out_w]`; `size = [C, W]`).
/// Inlined into `pulp`'s dispatch like [`pool_box`].
#[inline(always)]
fn scatter_block(
    g: &[f32],
    taps: &RoiTaps,
    (c0, cb): (usize, usize),
    [c, w]: [usize; 2],
    part: &mut [f32],
) {
    let (oh, ow) = (taps.out_h, taps.out_w);
    let bins = oh * ow;
    let mut gv = [0.0f32; BLOCK];
    for k in 0..taps.boxes() {
        let slab = &g[(k * c + c0) * bins..][..cb * bins];
        for i in 0..oh {
            for j in 0..ow {
                for (q, v) in gv.iter_mut().take(cb).enumerate() {
                    *v = slab[q * bins + i * ow + j];
                }
                for &(y, wy) in taps.row(k, i) {
                    for &(x, wx) in taps.col(k, j) {
                        let weight = wy * wx;
                        let cell: &mut [f32; BLOCK] = (&mut part[at(y, x, w)..][..BLOCK])
                            .try_into()
                            .expect("BLOCK lanes");
                        for (d, v) in cell.iter_mut().zip(&gv) {
                            *d += weight * v;
                        }
                    }
                }
            }
        }
    }
}

/// `features [1, C, H, W]` → `[R, C, out_h, out_w]`.
pub(crate) fn forward(features: FlexTensor, taps: &RoiTaps) -> FlexTensor {
    let input = dims4(&features);
    crate::profile::timed(
        || key(input, taps, crate::profile::Pass::Forward),
        || pool(features, taps),
    )
}

/// The profile's key of one call.
fn key(input: [usize; 4], taps: &RoiTaps, pass: crate::profile::Pass) -> crate::profile::Key {
    crate::profile::Key {
        op: "roi_align",
        kernel: "loops",
        input,
        shape: [taps.boxes(), taps.out_h, taps.out_w, 0],
        pass,
    }
}

fn pool(features: FlexTensor, taps: &RoiTaps) -> FlexTensor {
    let [n, c, h, w] = dims4(&features);
    assert_eq!(n, 1, "roi_align takes one image's features");
    let features = contiguous(features);
    let map = to_blocks(f32s(&features), c, h * w);
    let (oh, ow) = (taps.out_h, taps.out_w);
    let r = taps.boxes();
    let mut out = vec![0.0f32; r * c * oh * ow];
    let arch = pulp::Arch::new();
    out.par_chunks_mut(c * oh * ow)
        .enumerate()
        .for_each(|(k, out_r)| arch.dispatch(|| pool_box(&map, taps, k, [c, w], out_r)));
    from_vec(out, vec![r, c, oh, ow])
}

/// The gradient of the features `[1, C, H, W]` from the output gradient `[R, C, out_h,
/// out_w]`: each channel block scatters into its own part of the map (no two threads write
/// the same cell).
fn backward(grad: FlexTensor, taps: &RoiTaps, input: [usize; 4]) -> FlexTensor {
    crate::profile::timed(
        || key(input, taps, crate::profile::Pass::BackwardData),
        || scatter(grad, taps, input),
    )
}

fn scatter(grad: FlexTensor, taps: &RoiTaps, [_, c, h, w]: [usize; 4]) -> FlexTensor {
    let grad = contiguous(grad);
    let g = f32s(&grad);
    let hw = h * w;
    let mut map = vec![0.0f32; c.div_ceil(BLOCK) * BLOCK * hw];
    let mut parts = Vec::new();
    let mut rest = map.as_mut_slice();
    for (c0, cb) in blocks(c) {
        let (part, tail) = rest.split_at_mut(BLOCK * hw);
        parts.push((c0, cb, part));
        rest = tail;
    }
    let arch = pulp::Arch::new();
    parts.into_par_iter().for_each(|(c0, cb, part)| {
        arch.dispatch(|| scatter_block(g, taps, (c0, cb), [c, w], part))
    });
    from_vec(from_blocks(&map, c, hw), vec![1, c, h, w])
}

#[derive(Debug)]
struct RoiAlignBackward;

impl Backward<Flex, 1> for RoiAlignBackward {
    type State = (Arc<RoiTaps>, [usize; 4]);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let (taps, dims) = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            backward(grad, &taps, dims)
        });
    }
}

/// The op on `Autodiff<Flex, C>`.
pub(crate) fn autodiff<C: CheckpointStrategy>(
    features: FloatTensor<Autodiff<Flex, C>>,
    taps: Arc<RoiTaps>,
) -> FloatTensor<Autodiff<Flex, C>> {
    match RoiAlignBackward
        .prepare::<C>([features.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let dims = dims4(features.primitive());
            let out = forward(features.into_primitive(), &taps);
            prep.finish((taps, dims), out)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(features.into_primitive(), &taps)),
    }
}

/// The op on high-level tensors on flex ([`super::RoiAlign::forward`] checks the device).
pub(crate) fn roi_align_flex(features: Tensor<4>, taps: RoiTaps) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as R2cnnOps>::roi_align(
        features.into_dispatch(),
        Arc::new(taps),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_blocks_round_trip() {
        // 37 channels: two full blocks and one of 5 channels and 11 zero lanes.
        let (c, hw) = (37, 6);
        let v: Vec<f32> = (0..c * hw).map(|i| i as f32 + 1.0).collect();
        let blocked = to_blocks(&v, c, hw);
        assert_eq!(blocked.len(), 48 * hw);
        // Channel 17 (block 1, lane 1) at position 4.
        assert_eq!(blocked[16 * hw + 4 * 16 + 1], v[17 * hw + 4]);
        // Channel 33 (block 2, lane 1) at position 2; lane 5 of block 2 is padding.
        assert_eq!(blocked[32 * hw + 2 * 16 + 1], v[33 * hw + 2]);
        assert_eq!(blocked[32 * hw + 2 * 16 + 5], 0.0);
        assert_eq!(from_blocks(&blocked, c, hw), v);
    }
}
