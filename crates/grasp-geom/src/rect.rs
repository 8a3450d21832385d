use crate::{AxisBox, GraspAngle, Similarity};

/// A point in continuous image coordinates (`x` = column, `y` = row, `y` down).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// Column coordinate.
    pub x: f64,
    /// Row coordinate (grows downwards).
    pub y: f64,
}

impl Point {
    /// A point from its column and row coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Point { x, y }
    }

    pub(crate) fn sub(self, o: Point) -> Point {
        Point::new(self.x - o.x, self.y - o.y)
    }

    pub(crate) fn add(self, o: Point) -> Point {
        Point::new(self.x + o.x, self.y + o.y)
    }

    pub(crate) fn scale(self, s: f64) -> Point {
        Point::new(self.x * s, self.y * s)
    }

    pub(crate) fn cross(self, o: Point) -> f64 {
        self.x * o.y - self.y * o.x
    }

    pub(crate) fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
}

/// Why a set of corners or parameters is not a grasp rectangle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeomError {
    /// A coordinate or parameter is NaN or infinite.
    #[error("non-finite value in a grasp rectangle")]
    NonFinite,
    /// `p0` and `p1` coincide, so the opening direction (and θ) is undefined.
    #[error("opening edge p0→p1 has zero length, so its angle is undefined")]
    ZeroOpeningEdge,
    /// A width or height is negative.
    #[error("negative rectangle size w={w}, h={h}")]
    NegativeSize {
        /// The offending opening width.
        w: f64,
        /// The offending jaw height.
        h: f64,
    },
}

/// An oriented grasp rectangle `(cx, cy, w, h, θ)` in continuous image coordinates.
///
/// `w` is the opening edge `p0 → p1`, `h` the jaw edge `p1 → p2`, `θ` the screen
/// counter-clockwise angle of `p0 → p1` (see the crate docs for the picture).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspRect {
    /// Centre column.
    pub cx: f64,
    /// Centre row.
    pub cy: f64,
    /// Opening width: length of the edge `p0 → p1` (gripper opening direction).
    pub w: f64,
    /// Jaw size: length of the edge `p1 → p2`.
    pub h: f64,
    /// Orientation of `p0 → p1`, wrapped to `[-90°, 90°)`.
    pub angle: GraspAngle,
}

impl GraspRect {
    /// A rectangle from its centre, sizes and an angle in radians (wrapped on the way in).
    ///
    /// Fails on non-finite values and negative sizes; zero sizes are allowed (degenerate
    /// rectangles have zero area and zero IoU with everything).
    pub fn new(cx: f64, cy: f64, w: f64, h: f64, theta_rad: f64) -> Result<Self, GeomError> {
        if ![cx, cy, w, h, theta_rad].iter().all(|v| v.is_finite()) {
            return Err(GeomError::NonFinite);
        }
        if w < 0.0 || h < 0.0 {
            return Err(GeomError::NegativeSize { w, h });
        }
        Ok(GraspRect {
            cx,
            cy,
            w,
            h,
            angle: GraspAngle::from_radians(theta_rad),
        })
    }

    /// Like [`GraspRect::new`] with the angle in degrees.
    pub fn from_degrees(
        cx: f64,
        cy: f64,
        w: f64,
        h: f64,
        theta_deg: f64,
    ) -> Result<Self, GeomError> {
        Self::new(cx, cy, w, h, theta_deg.to_radians())
    }

    /// The centre point.
    pub fn center(&self) -> Point {
        Point::new(self.cx, self.cy)
    }

    /// Area `w · h`.
    pub fn area(&self) -> f64 {
        self.w * self.h
    }

    /// Unit vectors `(u, v)`: `u` along the opening edge `p0 → p1`, `v` along the jaw edge
    /// `p1 → p2` (`u` turned +90° on screen), in image coordinates.
    pub fn axes(&self) -> (Point, Point) {
        let (s, c) = self.angle.radians().sin_cos();
        // Screen counter-clockwise with y down: the y component flips sign.
        (Point::new(c, -s), Point::new(-s, -c))
    }

    /// The four corners `[p0, p1, p2, p3]`, counter-clockwise on screen, with `p0 → p1` the
    /// opening edge.
    pub fn corners(&self) -> [Point; 4] {
        let (u, v) = self.axes();
        let c = self.center();
        let hu = u.scale(self.w / 2.0);
        let hv = v.scale(self.h / 2.0);
        let p0 = c.sub(hu).sub(hv);
        let p1 = c.add(hu).sub(hv);
        let p2 = c.add(hu).add(hv);
        let p3 = c.sub(hu).add(hv);
        [p0, p1, p2, p3]
    }

    /// The rectangle described by four corners `p0..p3` in Cornell's order: `p0 → p1` (and
    /// `p3 → p2`) is the opening edge, `p1 → p2` the jaw edge; either winding.
    ///
    /// Hand-labelled quadrilaterals are not exact rectangles, so the fit averages the two
    /// opening edges `p0→p1` and `p3→p2` to get θ and `w`, and takes `h` as the mean distance
    /// between those two edges measured perpendicular to the opening direction. The centre is
    /// the mean of the corners. For an exact rectangle this is exact.
    pub fn from_corners(p: [Point; 4]) -> Result<Self, GeomError> {
        if !p.iter().all(|q| q.x.is_finite() && q.y.is_finite()) {
            return Err(GeomError::NonFinite);
        }
        let opening = p[1].sub(p[0]).add(p[2].sub(p[3])).scale(0.5);
        let w = opening.norm();
        if w == 0.0 {
            return Err(GeomError::ZeroOpeningEdge);
        }
        let unit = opening.scale(1.0 / w);
        // Jaw edges p1→p2 and p0→p3; their component across the opening direction is h
        // (sign depends on winding).
        let jaw = p[2].sub(p[1]).add(p[3].sub(p[0])).scale(0.5);
        let h = unit.cross(jaw).abs();
        let cx = (p[0].x + p[1].x + p[2].x + p[3].x) / 4.0;
        let cy = (p[0].y + p[1].y + p[2].y + p[3].y) / 4.0;
        // Screen angle: atan2 of (-dy, dx) because y points down.
        let theta = (-opening.y).atan2(opening.x);
        GraspRect::new(cx, cy, w, h, theta)
    }

    /// The tightest axis-aligned box around the rectangle.
    pub fn bounding_box(&self) -> AxisBox {
        let (u, v) = self.axes();
        // Half extents of a rotated rectangle: |u|·w/2 + |v|·h/2 per axis.
        let ex = (u.x.abs() * self.w + v.x.abs() * self.h) / 2.0;
        let ey = (u.y.abs() * self.w + v.y.abs() * self.h) / 2.0;
        AxisBox::new(self.cx - ex, self.cy - ey, self.cx + ex, self.cy + ey)
    }

    /// The rectangle mapped by a similarity transform (rotation, uniform scale, translation).
    pub fn transformed(&self, t: &Similarity) -> GraspRect {
        let c = t.apply(self.center());
        GraspRect {
            cx: c.x,
            cy: c.y,
            w: self.w * t.scale(),
            h: self.h * t.scale(),
            angle: self.angle.rotated(t.rotation()),
        }
    }

    /// Whether two rectangles are the same grasp within `tol` (position/size in pixels,
    /// angle in radians modulo π).
    pub fn approx_eq(&self, other: &GraspRect, tol: f64) -> bool {
        (self.cx - other.cx).abs() <= tol
            && (self.cy - other.cy).abs() <= tol
            && (self.w - other.w).abs() <= tol
            && (self.h - other.h).abs() <= tol
            && self.angle.difference(other.angle) <= tol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Point, b: Point) -> bool {
        (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9
    }

    #[test]
    fn corners_at_zero_angle() {
        // w = 4 along +x, h = 2; screen-CCW winding means p2, p3 lie ABOVE (smaller y).
        let r = GraspRect::from_degrees(10.0, 20.0, 4.0, 2.0, 0.0).unwrap();
        let [p0, p1, p2, p3] = r.corners();
        assert!(close(p0, Point::new(8.0, 21.0)));
        assert!(close(p1, Point::new(12.0, 21.0)));
        assert!(close(p2, Point::new(12.0, 19.0)));
        assert!(close(p3, Point::new(8.0, 19.0)));
    }

    #[test]
    fn positive_angle_turns_counter_clockwise_on_screen() {
        // θ = 90°... wraps to -90°, so use 60°: p0→p1 must point right and UP (dy < 0).
        let r = GraspRect::from_degrees(0.0, 0.0, 2.0, 1.0, 60.0).unwrap();
        let [p0, p1, ..] = r.corners();
        let d = p1.sub(p0);
        assert!((d.x - 1.0).abs() < 1e-9, "dx = 2 cos 60° = 1, got {}", d.x);
        assert!(
            (d.y + 3f64.sqrt()).abs() < 1e-9,
            "dy = -2 sin 60° = -√3, got {}",
            d.y
        );
    }

    #[test]
    fn corner_round_trip_both_windings() {
        for deg in [-90.0, -60.0, -1.0, 0.0, 17.0, 45.0, 89.5] {
            let r = GraspRect::from_degrees(100.0, 50.0, 30.0, 12.0, deg).unwrap();
            let ccw = r.corners();
            let back = GraspRect::from_corners(ccw).unwrap();
            assert!(back.approx_eq(&r, 1e-9), "ccw {deg}: {back:?} vs {r:?}");
            // Clockwise winding: same opening edge p0→p1, jaw edge goes the other way.
            let [p0, p1, _, _] = ccw;
            let (_, v) = r.axes();
            let cw = [p0, p1, p1.sub(v.scale(12.0)), p0.sub(v.scale(12.0))];
            let back_cw = GraspRect::from_corners(cw).unwrap();
            // The centre moves to the other side of the opening edge, everything else is equal.
            let mirrored_center = r.center().sub(v.scale(12.0));
            assert!((back_cw.cx - mirrored_center.x).abs() < 1e-9);
            assert!((back_cw.cy - mirrored_center.y).abs() < 1e-9);
            assert!((back_cw.w - 30.0).abs() < 1e-9 && (back_cw.h - 12.0).abs() < 1e-9);
            assert!(back_cw.angle.difference(r.angle) < 1e-9);
        }
    }

    #[test]
    fn corner_list_starting_at_p2_is_the_same_grasp() {
        // Starting the list at p2 makes p2→p3 the "opening" edge: same grasp, θ + 180°.
        let r = GraspRect::from_degrees(5.0, 5.0, 8.0, 3.0, 25.0).unwrap();
        let [p0, p1, p2, p3] = r.corners();
        let back = GraspRect::from_corners([p2, p3, p0, p1]).unwrap();
        assert!(back.approx_eq(&r, 1e-9));
    }

    #[test]
    fn cornell_quadrilateral_fit() {
        // pcd0100cpos.txt, first rectangle, as published.
        let p = [
            Point::new(253.0, 319.7),
            Point::new(309.0, 324.0),
            Point::new(307.0, 350.0),
            Point::new(251.0, 345.7),
        ];
        let r = GraspRect::from_corners(p).unwrap();
        // Opening edge (56, 4.3) both times: w = √(56² + 4.3²) = 56.165, θ = atan2(-4.3, 56) = -4.39°.
        assert!((r.w - 56.0f64.hypot(4.3)).abs() < 1e-9);
        assert!((r.angle.degrees() - (-4.3f64).atan2(56.0).to_degrees()).abs() < 1e-9);
        // Jaw (-2, 26): its component across the opening direction, |u × jaw|.
        let expected_h = (56.0 * 26.0 - 4.3 * -2.0f64).abs() / 56.0f64.hypot(4.3);
        assert!((r.h - expected_h).abs() < 1e-9);
        assert!((r.cx - 280.0).abs() < 1e-9 && (r.cy - 334.85).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_input() {
        let nan = Point::new(f64::NAN, 0.0);
        let o = Point::new(0.0, 0.0);
        assert_eq!(
            GraspRect::from_corners([nan, o, o, o]),
            Err(GeomError::NonFinite)
        );
        assert_eq!(
            GraspRect::from_corners([o, o, o, o]),
            Err(GeomError::ZeroOpeningEdge)
        );
        assert!(matches!(
            GraspRect::new(0.0, 0.0, -1.0, 1.0, 0.0),
            Err(GeomError::NegativeSize { .. })
        ));
        assert_eq!(
            GraspRect::new(0.0, f64::INFINITY, 1.0, 1.0, 0.0),
            Err(GeomError::NonFinite)
        );
    }

    #[test]
    fn bounding_box_matches_corner_extremes() {
        for deg in [-90.0, -33.0, 0.0, 12.5, 45.0, 71.0] {
            let r = GraspRect::from_degrees(40.0, 30.0, 20.0, 6.0, deg).unwrap();
            let b = r.bounding_box();
            let cs = r.corners();
            let min_x = cs.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
            let max_y = cs.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (b.x1 - min_x).abs() < 1e-9 && (b.y2 - max_y).abs() < 1e-9,
                "{deg}"
            );
        }
        // 45°: a 20x6 rectangle spans (20 + 6)/√2 = 18.385 on both axes.
        let b = GraspRect::from_degrees(0.0, 0.0, 20.0, 6.0, 45.0)
            .unwrap()
            .bounding_box();
        assert!((b.width() - 26.0 / 2f64.sqrt()).abs() < 1e-9);
        assert!((b.height() - 26.0 / 2f64.sqrt()).abs() < 1e-9);
    }
}
