//! Anchors on the stride-16 feature map, as torchvision's `AnchorGenerator` with one feature
//! level.
//!
//! An anchor "scale" `s` is the paper's (Faster R-CNN's) unit: a square anchor of side
//! `16·s` pixels, so scales (4, 8, 16, 32) are 64 … 512 px and (8, 16, 32) the original
//! Faster R-CNN set. Each scale comes in aspect ratios `h/w` (0.5, 1, 2) at equal area.
//!
//! NB: anchors are centred on the feature cells, `((x + ½)·stride, (y + ½)·stride)`, in the
//! project's continuous coordinates; torchvision centres them on `(x·stride, y·stride)`.

use burn::prelude::*;
use grasp_geom::AxisBox;

/// Anchor settings.
#[derive(Config, Debug, PartialEq)]
pub struct AnchorConfig {
    /// Anchor scales in units of 16 px (the paper's best: 4, 8, 16, 32).
    #[config(default = "vec![4.0, 8.0, 16.0, 32.0]")]
    pub scales: Vec<f64>,
    /// Aspect ratios `h / w`.
    #[config(default = "vec![0.5, 1.0, 2.0]")]
    pub ratios: Vec<f64>,
    /// Feature stride in pixels.
    #[config(default = 16)]
    pub stride: usize,
}

impl AnchorConfig {
    /// Anchors per feature-map cell.
    pub fn per_cell(&self) -> usize {
        self.scales.len() * self.ratios.len()
    }

    /// The cell-centred base anchors as `(w, h)`, scale-major then ratio.
    pub fn base_sizes(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::with_capacity(self.per_cell());
        for &s in &self.scales {
            let side = 16.0 * s;
            for &r in &self.ratios {
                // Equal area side², h / w = r.
                let w = side / r.sqrt();
                out.push((w, w * r));
            }
        }
        out
    }

    /// All anchors of a `height x width` feature map, ordered `(y, x, anchor)` to match the RPN
    /// head's output after `[N, A, H, W] → [N, H, W, A]`.
    pub fn grid(&self, height: usize, width: usize) -> Vec<AxisBox> {
        let base = self.base_sizes();
        let s = self.stride as f64;
        let mut out = Vec::with_capacity(height * width * base.len());
        for y in 0..height {
            for x in 0..width {
                let (cx, cy) = ((x as f64 + 0.5) * s, (y as f64 + 0.5) * s);
                for &(w, h) in &base {
                    out.push(AxisBox::new(
                        cx - w / 2.0,
                        cy - h / 2.0,
                        cx + w / 2.0,
                        cy + h / 2.0,
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_order() {
        let c = AnchorConfig::new();
        assert_eq!(c.per_cell(), 12);
        let base = c.base_sizes();
        // Scale 4, ratio 1: 64 x 64; ratio 2: 64/√2 wide, twice as tall, same area.
        assert!((base[1].0 - 64.0).abs() < 1e-9 && (base[1].1 - 64.0).abs() < 1e-9);
        assert!((base[2].1 / base[2].0 - 2.0).abs() < 1e-12);
        assert!((base[2].0 * base[2].1 - 4096.0).abs() < 1e-6);
        let g = c.grid(2, 3);
        assert_eq!(g.len(), 2 * 3 * 12);
        // Anchor 12 is cell (y 0, x 1): centre (24, 8).
        assert_eq!(g[12].center(), (24.0, 8.0));
        // Anchor 36 is cell (y 1, x 0): centre (8, 24).
        assert_eq!(g[36].center(), (8.0, 24.0));
        let ablation = AnchorConfig::new().with_scales(vec![8.0, 16.0, 32.0]);
        assert_eq!(ablation.per_cell(), 9);
    }
}
