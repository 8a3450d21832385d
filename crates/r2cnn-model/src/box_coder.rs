//! Box coders: regression targets of boxes relative to reference boxes, and back.
//!
//! [`AxisBoxCoder`] is torchvision's `BoxCoder` (`det_utils.BoxCoder`): for a reference box
//! (anchor or proposal) with centre `(xa, ya)` and size `(wa, ha)` and a target box,
//! `t = (wx·(x − xa)/wa, wy·(y − ya)/ha, ww·ln(w/wa), wh·ln(h/ha))`.
//!
//! [`RotatedBoxCoder`] encodes an inclined grasp rectangle against an axis-aligned proposal the
//! same way, plus `δθ = wθ·θ` with θ in the geometry crate's convention (radians, screen
//! counter-clockwise, wrapped to [-π/2, π/2)); the proposal's own angle is 0. `w` (opening
//! edge) is normalised by the proposal width and `h` (jaw edge) by its height, whatever the
//! angle, as mmrotate's `DeltaXYWHA` does. Because θ and θ ± π are the same grasp, the angle
//! residual of the loss is wrapped (see [`crate::loss::angle_residual`]).

use grasp_geom::{AxisBox, GraspAngle, GraspRect};

/// `ln(1000 / 16)`: torchvision's clamp on decoded log-size deltas, so `exp` cannot overflow.
pub const BBOX_XFORM_CLIP: f64 = 4.135_166_556_742_356;

/// Axis-aligned box coder with weights `(wx, wy, ww, wh)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisBoxCoder {
    /// Weights of the centre and log-size deltas: RPN `(1, 1, 1, 1)`, RoI heads `(10, 10, 5, 5)`.
    pub weights: [f64; 4],
}

impl AxisBoxCoder {
    /// torchvision's RPN coder.
    pub const RPN: AxisBoxCoder = AxisBoxCoder {
        weights: [1.0, 1.0, 1.0, 1.0],
    };
    /// torchvision's RoI-head coder.
    pub const ROI: AxisBoxCoder = AxisBoxCoder {
        weights: [10.0, 10.0, 5.0, 5.0],
    };

    /// Regression target of `target` relative to `reference` (both with positive size).
    pub fn encode(&self, reference: &AxisBox, target: &AxisBox) -> [f64; 4] {
        let (xa, ya) = reference.center();
        let (wa, ha) = (reference.width(), reference.height());
        let (x, y) = target.center();
        let (w, h) = (target.width(), target.height());
        let [wx, wy, ww, wh] = self.weights;
        [
            wx * (x - xa) / wa,
            wy * (y - ya) / ha,
            ww * (w / wa).ln(),
            wh * (h / ha).ln(),
        ]
    }

    /// The box that `deltas` describe relative to `reference`.
    pub fn decode(&self, reference: &AxisBox, deltas: [f64; 4]) -> AxisBox {
        let (xa, ya) = reference.center();
        let (wa, ha) = (reference.width(), reference.height());
        let [wx, wy, ww, wh] = self.weights;
        let x = xa + deltas[0] / wx * wa;
        let y = ya + deltas[1] / wy * ha;
        let w = wa * (deltas[2] / ww).min(BBOX_XFORM_CLIP).exp();
        let h = ha * (deltas[3] / wh).min(BBOX_XFORM_CLIP).exp();
        AxisBox::new(x - w / 2.0, y - h / 2.0, x + w / 2.0, y + h / 2.0)
    }
}

/// Inclined-rectangle coder with weights `(wx, wy, ww, wh, wθ)`.
///
/// The centre is normalised by the proposal's width and height as for axis-aligned boxes,
/// but BOTH side lengths by the proposal's geometric mean side `s = √(w_p·h_p)`: an axis-aligned
/// proposal says nothing about which of its sides the grasp's opening edge follows, so
/// `ln(w / w_p)` would make the `w` target jump with the grasp's angle (a 60x20 grasp at 0° and
/// at 90° share one proposal side but not the other). With `s` the size targets do not depend
/// on the angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatedBoxCoder {
    /// Weights of centre, log-size and angle deltas.
    pub weights: [f64; 5],
}

impl Default for RotatedBoxCoder {
    fn default() -> Self {
        // The RoI-head weights for (x, y, w, h), and θ in radians.
        RotatedBoxCoder {
            weights: [10.0, 10.0, 5.0, 5.0, 1.0],
        }
    }
}

impl RotatedBoxCoder {
    /// Regression target `δ = (δx, δy, δw, δh, δθ)` of a grasp relative to a proposal.
    pub fn encode(&self, reference: &AxisBox, target: &GraspRect) -> [f64; 5] {
        let (xa, ya) = reference.center();
        let (wa, ha) = (reference.width(), reference.height());
        let s = (wa * ha).sqrt();
        let [wx, wy, ww, wh, wt] = self.weights;
        [
            wx * (target.cx - xa) / wa,
            wy * (target.cy - ya) / ha,
            ww * (target.w / s).ln(),
            wh * (target.h / s).ln(),
            wt * target.angle.radians(),
        ]
    }

    /// The grasp rectangle that `deltas` describe relative to `reference`.
    pub fn decode(&self, reference: &AxisBox, deltas: [f64; 5]) -> GraspRect {
        let (xa, ya) = reference.center();
        let (wa, ha) = (reference.width(), reference.height());
        let s = (wa * ha).sqrt();
        let [wx, wy, ww, wh, wt] = self.weights;
        GraspRect {
            cx: xa + deltas[0] / wx * wa,
            cy: ya + deltas[1] / wy * ha,
            w: s * (deltas[2] / ww).min(BBOX_XFORM_CLIP).exp(),
            h: s * (deltas[3] / wh).min(BBOX_XFORM_CLIP).exp(),
            angle: GraspAngle::from_radians(deltas[4] / wt),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_round_trip_and_known_values() {
        let anchor = AxisBox::new(10.0, 20.0, 50.0, 40.0); // centre (30, 30), 40 x 20
        let gt = AxisBox::new(20.0, 25.0, 100.0, 45.0); // centre (60, 35), 80 x 20
        let t = AxisBoxCoder::RPN.encode(&anchor, &gt);
        // (60 − 30)/40 = 0.75, (35 − 30)/20 = 0.25, ln 2, ln 1.
        let expected = [0.75, 0.25, 2f64.ln(), 0.0];
        for (a, b) in t.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{t:?}");
        }
        for coder in [AxisBoxCoder::RPN, AxisBoxCoder::ROI] {
            let back = coder.decode(&anchor, coder.encode(&anchor, &gt));
            assert!(
                (back.x1 - gt.x1).abs() < 1e-9 && (back.y2 - gt.y2).abs() < 1e-9,
                "{back:?}"
            );
        }
        // Huge log-size deltas are clamped, not infinite.
        let b = AxisBoxCoder::RPN.decode(&anchor, [0.0, 0.0, 1e6, 1e6]);
        assert!((b.width() - 40.0 * 1000.0 / 16.0).abs() < 1e-6);
    }

    #[test]
    fn rotated_round_trip_over_angles() {
        let proposal = AxisBox::new(100.0, 80.0, 180.0, 120.0);
        let coder = RotatedBoxCoder::default();
        for deg in [-90.0, -45.0, -3.0, 0.0, 30.0, 89.0] {
            let g = GraspRect::from_degrees(150.0, 95.0, 60.0, 18.0, deg).unwrap();
            let d = coder.encode(&proposal, &g);
            // δθ is θ in radians (weight 1), in [-π/2, π/2); the size deltas are against
            // s = √(80·40) whatever the angle: 5·ln(60/s), 5·ln(18/s).
            assert!((d[4] - g.angle.radians()).abs() < 1e-12);
            let s = (80.0f64 * 40.0).sqrt();
            assert!((d[2] - 5.0 * (60.0 / s).ln()).abs() < 1e-12);
            assert!((d[3] - 5.0 * (18.0 / s).ln()).abs() < 1e-12);
            let back = coder.decode(&proposal, d);
            assert!(back.approx_eq(&g, 1e-9), "{deg}: {back:?} vs {g:?}");
        }
        // Decoding wraps the angle back into the convention's range.
        let r = coder.decode(&proposal, [0.0, 0.0, 0.0, 0.0, 2.0]);
        assert!((r.angle.radians() - (2.0 - std::f64::consts::PI)).abs() < 1e-12);
    }
}
