//! RoIAlign (He et al., Mask R-CNN) written on Burn's `grid_sample_2d`, differentiable with
//! respect to the features.
//!
//! Each output bin averages `sampling_ratio²` bilinear samples at regularly spaced points
//! inside the bin, as torchvision's `roi_align` with `aligned=True` (continuous coordinates:
//! a feature cell `i` covers `[i, i+1)` in feature units, like the project's pixels). Samples
//! are clamped to the feature map (`Border` padding), which equals torchvision's clamping for
//! boxes clipped to the image.

use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::{
    AvgPoolOptions, GridSampleOptions, GridSamplePaddingMode, InterpolateMode,
};
use grasp_geom::AxisBox;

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

impl RoiAlign {
    /// Pools every box from one image's feature map.
    ///
    /// # Shapes
    /// `features: [1, C, H, W]`, `boxes`: R boxes in image pixels `→ [R, C, out_h, out_w]`
    pub fn forward(&self, features: Tensor<4>, boxes: &[AxisBox]) -> Tensor<4> {
        let [n, c, h, w] = features.dims();
        assert_eq!(n, 1, "RoiAlign::forward takes one image's features");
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
