//! RoIAlign (He et al., Mask R-CNN), differentiable with respect to the features.
//!
//! Each output bin averages `sampling_ratio²` bilinear samples at regularly spaced points
//! inside the bin, as torchvision's `roi_align` with `aligned=True` (continuous coordinates:
//! a feature cell `i` covers `[i, i+1)` in feature units, like the project's pixels). Samples
//! are clamped to the feature map (`Border` padding), which equals torchvision's clamping for
//! boxes clipped to the image.
//!
//! Bilinear sampling and the bin average are separable: for a box, bin `(i, j)` of channel
//! `c` is `Σ_y Σ_x Wy[i, y]·Wx[j, x]·F[c, y, x]`, where row `i` of `Wy` holds the averaged
//! interpolation weights of the bin's sample rows (at most `2·sampling_ratio` non-zeros) and
//! likewise `Wx`; the weights are built on the host from the box coordinates. On flex,
//! [`RoiAlign::forward`] hands their non-zeros ([`RoiAlign::taps`]) to the flex op ([`flex`]:
//! plain loops, its own backward pass). Elsewhere
//! [`RoiAlign::forward_products`] runs two matrix products (`Wy·F`, then `·Wxᵀ` per box),
//! whose backward passes are matrix products too; outside autodiff on each box's window of
//! the map only (`pool_windowed`). [`RoiAlign::forward_grid_sample`] is the direct
//! formulation on Burn's `grid_sample_2d`, kept as the reference the tests compare against.
//! `benches/roi_align.rs` (flex, 2 threads, the three poolings, same session): 300 proposals
//! on a 256-channel 32x32 map: op 0.052 s, products 0.140 s, grid_sample 0.43 s; forward +
//! backward of 128 RoIs: op 0.048 s, products 0.138 s, grid_sample 2.0 s — under autodiff
//! Burn's generic `grid_sample_2d` is element-wise gathers and scatters with an integer index
//! per channel and sample.

use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::{
    AvgPoolOptions, GridSampleOptions, GridSamplePaddingMode, InterpolateMode,
};
use grasp_geom::AxisBox;

mod flex;

pub use flex::RoiTaps;
pub(crate) use flex::{autodiff, forward};

/// RoIAlign settings for one output shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoiAlign {
    /// Output height (bins).
    pub out_h: usize,
    /// Output width (bins).
    pub out_w: usize,
    /// Feature units per image pixel (1/16 for C4).
    pub spatial_scale: f64,
    /// Samples per bin along each axis (torchvision's Faster R-CNN uses 2).
    pub sampling_ratio: usize,
}

/// The sampling taps along one axis of a box starting at `start` with length `len` (feature
/// units) on an axis of `size` cells: for each bin `i` and each of its `sr` sample positions,
/// `put(i, cell, weight)` twice — the two cells of the sample's linear interpolation with
/// their weights divided by `sr` (the bin average) — in the order bin, sample, lower cell
/// first. Samples are clamped to `[0, size − 1]` in index space (a continuous coordinate `u`
/// is index `u − 0.5`).
fn axis_taps(
    start: f64,
    len: f64,
    bins: usize,
    size: usize,
    sr: usize,
    mut put: impl FnMut(usize, usize, f64),
) {
    let bin = len / bins as f64;
    let top = (size - 1) as f64;
    for i in 0..bins {
        for s in 0..sr {
            let u = start + (i as f64 + (s as f64 + 0.5) / sr as f64) * bin;
            let v = (u - 0.5).clamp(0.0, top);
            let lo = v.floor();
            let frac = v - lo;
            let lo = lo as usize;
            put(i, lo, (1.0 - frac) / sr as f64);
            put(i, (lo + 1).min(size - 1), frac / sr as f64);
        }
    }
}

/// Adds to `m` (`[bins, win]`, row-major) the interpolation weights along one axis
/// ([`axis_taps`]) over the map cells `lo_cell..lo_cell + win` (`cells = (lo_cell, win)`):
/// row `i` averages the linear interpolation weights of the `sr` sample positions of bin `i`.
/// The cells must hold every cell the box touches ([`window`]); the whole axis is `(0, size)`.
fn axis_weights(
    start: f64,
    len: f64,
    bins: usize,
    size: usize,
    sr: usize,
    (lo_cell, win): (usize, usize),
    m: &mut [f32],
) {
    axis_taps(start, len, bins, size, sr, |i, cell, weight| {
        m[i * win + cell - lo_cell] += weight as f32;
    });
}

/// The cells `(first, count)` along an axis of `size` cells that the samples of a box from
/// `start` to `start + len` (feature units) can touch: every sample lies inside the box, so
/// its index `u − 0.5` lies in `[start − 0.5, start + len − 0.5]`, clamped to the map.
fn window(start: f64, len: f64, size: usize) -> (usize, usize) {
    let top = (size - 1) as f64;
    let first = (start - 0.5).clamp(0.0, top).floor() as usize;
    let last = ((start + len - 0.5).clamp(0.0, top).floor() as usize + 1).min(size - 1);
    (first, last - first + 1)
}

/// The window length boxes are grouped by: `count` rounded up to an even number, at most
/// the axis. Fewer groups means fewer (larger) products, coarser rounding more cells per box:
/// `benches/roi_align.rs` (300 boxes) took 0.099 s exact, 0.096 s even, 0.117 s at multiples
/// of 4 and 0.16 s at multiples of 8.
fn window_class(count: usize, size: usize) -> usize {
    count.div_ceil(2).saturating_mul(2).min(size)
}

impl RoiAlign {
    /// Pools every box from one image's feature map: on flex through the
    /// flex op (`roi_align::flex`) (plain loops over each box's taps), elsewhere through
    /// the separable matrix products.
    ///
    /// # Shapes
    /// `features: [1, C, H, W]`, `boxes`: R boxes in image pixels `→ [R, C, out_h, out_w]`
    pub fn forward(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [n, c, h, w] = features.dims();
        assert_eq!(n, 1, "RoiAlign::forward takes one image's features");
        if boxes.is_empty() {
            return Tensor::zeros([0, c, self.out_h, self.out_w], &features.device());
        }
        if crate::supported(&features) {
            return flex::roi_align_flex(features, self.taps(boxes, [h, w]));
        }
        self.forward_products(features, boxes)
    }

    /// The sparse sampling taps of `boxes` on a map of `size = [H, W]` cells.
    pub fn taps(&self, boxes: &[AxisBox], size: [usize; 2]) -> RoiTaps {
        let (s, sr) = (self.spatial_scale, self.sampling_ratio.max(1));
        let mut rows = Vec::with_capacity(boxes.len() * self.out_h * 2 * sr);
        let mut cols = Vec::with_capacity(boxes.len() * self.out_w * 2 * sr);
        let axis = |start: f64, len: f64, bins: usize, size: usize, out: &mut Vec<(u32, f32)>| {
            axis_taps(start, len, bins, size, sr, |_, cell, weight| {
                out.push((cell as u32, weight as f32));
            });
        };
        for b in boxes {
            axis(b.y1 * s, b.height() * s, self.out_h, size[0], &mut rows);
            axis(b.x1 * s, b.width() * s, self.out_w, size[1], &mut cols);
        }
        RoiTaps {
            out_h: self.out_h,
            out_w: self.out_w,
            per_bin: 2 * sr,
            rows,
            cols,
        }
    }

    /// The separable matrix products (the path of backends without the op): on each box's
    /// window outside autodiff, on the whole map inside. Same shapes as
    /// [`RoiAlign::forward`].
    pub fn forward_products(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [n, c, _, _] = features.dims();
        assert_eq!(
            n, 1,
            "RoiAlign::forward_products takes one image's features"
        );
        if boxes.is_empty() {
            return Tensor::zeros([0, c, self.out_h, self.out_w], &features.device());
        }
        if !features.is_tracked() {
            return self.pool_windowed(features, boxes);
        }
        if self.out_h > self.out_w {
            // The first product costs R·out_h·H·C·W: contract the axis with fewer bins first,
            // by pooling the transposed map with transposed boxes and transposing back.
            let flipped = RoiAlign {
                out_h: self.out_w,
                out_w: self.out_h,
                ..*self
            };
            let boxes: Vec<AxisBox> = boxes
                .iter()
                .map(|b| AxisBox::new(b.y1, b.x1, b.y2, b.x2))
                .collect();
            return flipped
                .pool_rows_first(features.swap_dims(2, 3), &boxes)
                .swap_dims(2, 3);
        }
        self.pool_rows_first(features, boxes)
    }

    /// Fills the row weights `[out_h, rows]` and column weights `[out_w, cols]` of box `b`
    /// over the map cells `first..first + count` of each axis (`window = [(first, count)
    /// of rows, (first, count) of columns]`) of a map of `size = [H, W]` cells.
    fn box_weights(
        &self,
        b: &AxisBox,
        size: [usize; 2],
        window: [(usize, usize); 2],
        wy: &mut [f32],
        wx: &mut [f32],
    ) {
        let (s, sr) = (self.spatial_scale, self.sampling_ratio.max(1));
        let [rows, cols] = window;
        axis_weights(b.y1 * s, b.height() * s, self.out_h, size[0], sr, rows, wy);
        axis_weights(b.x1 * s, b.width() * s, self.out_w, size[1], sr, cols, wx);
    }

    /// The separable pooling, contracting rows (H) first. Same shapes as [`RoiAlign::forward`].
    fn pool_rows_first(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [_, c, h, w] = features.dims();
        let (ph, pw, r) = (self.out_h, self.out_w, boxes.len());
        let device = features.device();
        let mut wy = vec![0f32; r * ph * h];
        let mut wx = vec![0f32; r * pw * w];
        for (k, b) in boxes.iter().enumerate() {
            self.box_weights(
                b,
                [h, w],
                [(0, h), (0, w)],
                &mut wy[k * ph * h..(k + 1) * ph * h],
                &mut wx[k * pw * w..(k + 1) * pw * w],
            );
        }
        let wy = Tensor::<2>::from_data(TensorData::new(wy, [r * ph, h]), &device);
        let wx = Tensor::<3>::from_data(TensorData::new(wx, [r, pw, w]), &device);
        // F as [H, C·W]; Wy·F = [R·ph, C·W] = [R, ph·C, W]; · Wxᵀ per box = [R, ph·C, pw].
        let f = features
            .reshape([c, h, w])
            .swap_dims(0, 1)
            .reshape([h, c * w]);
        let rows = wy.matmul(f).reshape([r, ph * c, w]);
        rows.matmul(wx.swap_dims(1, 2))
            .reshape([r, ph, c, pw])
            .swap_dims(1, 2)
    }

    /// The separable pooling on each box's window of the map instead of the whole map, for
    /// features outside an autodiff graph (inference). Boxes are grouped by window size
    /// ([`window_class`]); a group's windows are cut out of the map and stacked, and the two
    /// products run on them. A box covering a few cells of a 32x32 map then costs a few
    /// cells, not 32² (`benches/roi_align.rs`). Under autodiff the cut-outs would each
    /// scatter a map-sized gradient back, so training keeps the whole-map products.
    /// Same shapes as [`RoiAlign::forward`].
    fn pool_windowed(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [_, c, h, w] = features.dims();
        let (ph, pw) = (self.out_h, self.out_w);
        let s = self.spatial_scale;
        let device = features.device();
        // [H, C, W], so that a window's rows are the rows of the first product.
        let f = features.reshape([c, h, w]).swap_dims(0, 1);
        // (row window, column window) per box, grouped by (row class, column class).
        let mut groups: std::collections::BTreeMap<(usize, usize), Vec<usize>> = Default::default();
        let mut windows = Vec::with_capacity(boxes.len());
        for (k, b) in boxes.iter().enumerate() {
            let (ry, ny) = window(b.y1 * s, b.height() * s, h);
            let (rx, nx) = window(b.x1 * s, b.width() * s, w);
            let (hy, wx) = (window_class(ny, h), window_class(nx, w));
            // Grown windows stay inside the map.
            windows.push((ry.min(h - hy), rx.min(w - wx)));
            groups.entry((hy, wx)).or_default().push(k);
        }
        let mut parts = Vec::with_capacity(groups.len());
        let mut order = Vec::with_capacity(boxes.len());
        for (&(hy, wx), members) in &groups {
            let rg = members.len();
            let mut wy = vec![0f32; rg * ph * hy];
            let mut wxt = vec![0f32; rg * pw * wx];
            let mut crops = Vec::with_capacity(rg);
            for (g, &k) in members.iter().enumerate() {
                let (y_lo, x_lo) = windows[k];
                self.box_weights(
                    &boxes[k],
                    [h, w],
                    [(y_lo, hy), (x_lo, wx)],
                    &mut wy[g * ph * hy..][..ph * hy],
                    &mut wxt[g * pw * wx..][..pw * wx],
                );
                crops.push(f.clone().slice([y_lo..y_lo + hy, 0..c, x_lo..x_lo + wx]));
                order.push(k);
            }
            let wy = Tensor::<3>::from_data(TensorData::new(wy, [rg, ph, hy]), &device);
            let wxt = Tensor::<3>::from_data(TensorData::new(wxt, [rg, pw, wx]), &device);
            // [rg, hy, C·wx] → Wy· = [rg, ph, C·wx] = [rg, ph·C, wx] → ·Wxᵀ = [rg, ph·C, pw].
            let crops = Tensor::stack::<4>(crops, 0).reshape([rg, hy, c * wx]);
            let rows = wy.matmul(crops).reshape([rg, ph * c, wx]);
            parts.push(
                rows.matmul(wxt.swap_dims(1, 2))
                    .reshape([rg, ph, c, pw])
                    .swap_dims(1, 2),
            );
        }
        let pooled = Tensor::cat(parts, 0);
        // Back to the boxes' order: output k is row position[k] of the grouped result.
        let mut position = vec![0i64; boxes.len()];
        for (i, &k) in order.iter().enumerate() {
            position[k] = i as i64;
        }
        let position =
            Tensor::<1, Int>::from_data(TensorData::new(position, [boxes.len()]), &device);
        pooled.select(0, position)
    }

    /// The same pooling on Burn's `grid_sample_2d` (the direct formulation; the reference
    /// [`RoiAlign::forward`] is tested against).
    ///
    /// # Shapes
    /// `features: [1, C, H, W]`, `boxes`: R boxes in image pixels `→ [R, C, out_h, out_w]`
    pub fn forward_grid_sample(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [n, c, h, w] = features.dims();
        assert_eq!(
            n, 1,
            "RoiAlign::forward_grid_sample takes one image's features"
        );
        let r = boxes.len();
        let sr = self.sampling_ratio.max(1);
        let (gh, gw) = (self.out_h * sr, self.out_w * sr);
        let device = features.device();
        if r == 0 {
            return Tensor::zeros([0, c, self.out_h, self.out_w], &device);
        }
        // Grid [1, R·gh, gw, 2] of normalised (x, y): with align_corners = false,
        // −1 is the left edge of cell 0 and +1 the right edge of cell W − 1, so a continuous
        // feature coordinate u maps to 2u/W − 1.
        let mut grid = Vec::with_capacity(r * gh * gw * 2);
        for b in boxes {
            let (x1, y1) = (b.x1 * self.spatial_scale, b.y1 * self.spatial_scale);
            let bin_w = (b.width() * self.spatial_scale) / self.out_w as f64;
            let bin_h = (b.height() * self.spatial_scale) / self.out_h as f64;
            for gy in 0..gh {
                let y = y1 + (gy as f64 + 0.5) * bin_h / sr as f64;
                for gx in 0..gw {
                    let x = x1 + (gx as f64 + 0.5) * bin_w / sr as f64;
                    grid.push((2.0 * x / w as f64 - 1.0) as f32);
                    grid.push((2.0 * y / h as f64 - 1.0) as f32);
                }
            }
        }
        let grid = Tensor::<4>::from_data(TensorData::new(grid, [1, r * gh, gw, 2]), &device);
        let options = GridSampleOptions {
            mode: InterpolateMode::Bilinear,
            padding_mode: GridSamplePaddingMode::Border,
            align_corners: false,
        };
        let samples = features.grid_sample_2d(grid, options); // [1, C, R·gh, gw]
        let pooled = if sr > 1 {
            avg_pool2d(samples, AvgPoolOptions::new([sr, sr]))
        } else {
            samples
        };
        // [1, C, R·out_h, out_w] → [C, R, out_h, out_w] → [R, C, out_h, out_w]
        pooled
            .reshape([c, r, self.out_h, self.out_w])
            .swap_dims(0, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(c: usize, h: usize, w: usize) -> Tensor<4> {
        // Channel k holds f(x, y) = k·100 + 10·y + x at cell (y, x).
        let mut v = Vec::new();
        for k in 0..c {
            for y in 0..h {
                for x in 0..w {
                    v.push((k * 100 + 10 * y + x) as f32);
                }
            }
        }
        Tensor::from_data(TensorData::new(v, [1, c, h, w]), &Device::flex())
    }

    /// The network's three shapes and an odd one, each at sampling ratios 1–3 (stride 16).
    fn every_setting() -> Vec<RoiAlign> {
        [(7, 7), (3, 11), (11, 3), (2, 5)]
            .into_iter()
            .flat_map(|(out_h, out_w)| {
                (1..=3).map(move |sampling_ratio| RoiAlign {
                    out_h,
                    out_w,
                    spatial_scale: 1.0 / 16.0,
                    sampling_ratio,
                })
            })
            .collect()
    }

    #[test]
    fn pools_a_linear_ramp_exactly() {
        // Bilinear sampling of a linear function is exact, and so is the bin average: the bin
        // value is f at the bin centre in index space (continuous centre − 0.5).
        let f = ramp(2, 8, 8);
        let align = RoiAlign {
            out_h: 2,
            out_w: 2,
            spatial_scale: 1.0 / 16.0,
            sampling_ratio: 2,
        };
        // Box 16..80 px = feature 1..5; bins 2 wide; bin centres at feature 2 and 4 →
        // index 1.5 and 3.5.
        let out = align.forward(f, &[AxisBox::new(16.0, 16.0, 80.0, 80.0)]);
        assert_eq!(out.dims(), [1, 2, 2, 2]);
        let v: Vec<f32> = out.into_data().try_to_vec().unwrap();
        let expect = |k: f32, y: f32, x: f32| k * 100.0 + 10.0 * y + x;
        let want = [
            expect(0.0, 1.5, 1.5),
            expect(0.0, 1.5, 3.5),
            expect(0.0, 3.5, 1.5),
            expect(0.0, 3.5, 3.5),
            expect(1.0, 1.5, 1.5),
            expect(1.0, 1.5, 3.5),
            expect(1.0, 3.5, 1.5),
            expect(1.0, 3.5, 3.5),
        ];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-4, "{v:?}");
        }
    }

    #[test]
    fn separable_pooling_equals_grid_sample_in_values_and_gradients() {
        // Pseudo-random features and boxes inside, across and outside the map's edges; every
        // pooled shape; the gradient of a weighted sum of the output w.r.t. the features.
        let device = Device::flex().autodiff();
        // 19 channels: a full channel block of the op and a narrower one.
        let (c, h, w) = (19, 9, 13);
        let mut rng = grasp_geom::rng::SplitMix64::new(17);
        let v: Vec<f32> = (0..c * h * w)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let boxes = [
            AxisBox::new(16.0, 16.0, 80.0, 80.0),
            AxisBox::new(0.0, 0.0, 208.0, 144.0),
            AxisBox::new(-20.0, 100.0, 37.5, 170.0),
            AxisBox::new(150.0, 3.0, 151.0, 9.0),
            AxisBox::new(33.3, 47.1, 129.9, 90.2),
        ];
        for align in every_setting() {
            let (oh, ow, sr) = (align.out_h, align.out_w, align.sampling_ratio);
            // 0: the grid_sample reference, 1: the products, 2: the flex op.
            let run = |path: u8| {
                let f = Tensor::<4>::from_data(TensorData::new(v.clone(), [1, c, h, w]), &device)
                    .require_grad();
                let out = match path {
                    0 => align.forward_grid_sample(f.clone(), &boxes),
                    1 => align.forward_products(f.clone(), &boxes),
                    _ => align.forward(f.clone(), &boxes),
                };
                let n = out.dims().iter().product::<usize>();
                let weights: Vec<f32> = (0..n).map(|i| (i as f32).sin()).collect();
                let weights = Tensor::<1>::from_data(TensorData::new(weights, [n]), &device)
                    .reshape(out.dims());
                let grads = (out.clone() * weights).sum().backward();
                let grad = f.grad(&grads).expect("features get a gradient");
                let vals = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
                (out.dims(), vals(out), vals(grad))
            };
            let (want_dims, want_out, want_grad) = run(0);
            for (path, name) in [(1, "products"), (2, "op")] {
                let (dims, out, grad) = run(path);
                assert_eq!(dims, want_dims);
                for (what, a, b) in [("values", &out, &want_out), ("gradient", &grad, &want_grad)] {
                    let worst = a
                        .iter()
                        .zip(b)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f32::max);
                    assert!(
                        worst < 1e-5,
                        "{name} {oh}x{ow} sr {sr} {what}: max difference {worst}"
                    );
                }
            }
        }
    }

    #[test]
    fn windowed_pooling_equals_the_whole_map_products() {
        // Inference pools each box's window (boxes grouped by window size, then put back in
        // order); it must give what the whole-map products give: random boxes from one cell
        // to larger than the map, some across or outside the edges, every shape and ratio.
        let (c, h, w) = (6, 20, 27);
        let mut rng = grasp_geom::rng::SplitMix64::new(5);
        let v: Vec<f32> = (0..c * h * w)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let f = Tensor::<4>::from_data(TensorData::new(v, [1, c, h, w]), &Device::flex());
        let boxes: Vec<AxisBox> = (0..60)
            .map(|_| {
                let (bw, bh) = (rng.uniform(4.0, 500.0), rng.uniform(4.0, 380.0));
                let (x, y) = (rng.uniform(-60.0, 440.0), rng.uniform(-60.0, 330.0));
                AxisBox::new(x, y, x + bw, y + bh)
            })
            .collect();
        let mut classes = std::collections::BTreeSet::new();
        for b in &boxes {
            let s = 1.0 / 16.0;
            let (_, ny) = window(b.y1 * s, b.height() * s, h);
            let (_, nx) = window(b.x1 * s, b.width() * s, w);
            classes.insert((window_class(ny, h), window_class(nx, w)));
        }
        assert!(
            classes.len() > 5,
            "the boxes should fall into several groups"
        );
        for align in every_setting() {
            let (oh, ow, sr) = (align.out_h, align.out_w, align.sampling_ratio);
            let a = align.pool_windowed(f.clone(), &boxes);
            let b = align.pool_rows_first(f.clone(), &boxes);
            assert_eq!(a.dims(), [boxes.len(), c, oh, ow]);
            assert_eq!(a.dims(), b.dims());
            let a: Vec<f32> = a.into_data().try_to_vec().unwrap();
            let b: Vec<f32> = b.into_data().try_to_vec().unwrap();
            let worst = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "{oh}x{ow} sr {sr}: max difference {worst}");
        }
    }

    #[test]
    fn several_boxes_and_shapes() {
        let f = ramp(3, 10, 12);
        let boxes = [
            AxisBox::new(0.0, 0.0, 64.0, 32.0),
            AxisBox::new(32.0, 48.0, 160.0, 96.0),
        ];
        for (oh, ow) in [(7, 7), (3, 11), (11, 3)] {
            let out = RoiAlign {
                out_h: oh,
                out_w: ow,
                spatial_scale: 1.0 / 16.0,
                sampling_ratio: 2,
            }
            .forward(f.clone(), &boxes);
            assert_eq!(out.dims(), [2, 3, oh, ow]);
        }
        // Box 2, channel 1, first bin: box in feature units x 2..10, y 3..6; 3x11 → bins
        // 8/11 wide, 1 tall; centre (2 + 4/11, 3.5) → index (1.8636, 3.0).
        let out = RoiAlign {
            out_h: 3,
            out_w: 11,
            spatial_scale: 1.0 / 16.0,
            sampling_ratio: 2,
        }
        .forward(f, &boxes);
        let v: Vec<f32> = out
            .slice([1..2, 1..2, 0..1, 0..1])
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(
            (v[0] - (100.0 + 30.0 + (2.0 + 4.0 / 11.0 - 0.5))).abs() < 1e-3,
            "{v:?}"
        );
    }
}
