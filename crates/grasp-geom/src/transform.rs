use crate::Point;

/// A similarity transform of the image plane: rotate by `rotation` radians counter-clockwise
/// on screen about the origin, scale uniformly by `scale`, then translate by `(tx, ty)`:
///
/// ```text
/// x' = s·( x·cos φ + y·sin φ) + tx
/// y' = s·(−x·sin φ + y·cos φ) + ty        (y points down, so screen-CCW has this sign)
/// ```
///
/// Similarities map rectangles to rectangles, so grasp labels follow image augmentation
/// exactly: the centre maps as a point, sizes scale by `s`, θ grows by φ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    // Linear part [[a, b], [-b, a]] with a = s cos φ, b = s sin φ.
    a: f64,
    b: f64,
    tx: f64,
    ty: f64,
}

impl Default for Similarity {
    fn default() -> Self {
        Self::identity()
    }
}

impl Similarity {
    /// The identity map.
    pub const fn identity() -> Self {
        Similarity {
            a: 1.0,
            b: 0.0,
            tx: 0.0,
            ty: 0.0,
        }
    }

    /// A translation by `(tx, ty)`.
    pub const fn translation(tx: f64, ty: f64) -> Self {
        Similarity {
            a: 1.0,
            b: 0.0,
            tx,
            ty,
        }
    }

    /// A uniform scale by `s` about the origin.
    pub const fn scaling(s: f64) -> Self {
        Similarity {
            a: s,
            b: 0.0,
            tx: 0.0,
            ty: 0.0,
        }
    }

    /// A screen-counter-clockwise rotation by `phi` radians about `center`.
    pub fn rotation_about(center: Point, phi: f64) -> Self {
        Self::translation(-center.x, -center.y)
            .then(&Similarity {
                a: phi.cos(),
                b: phi.sin(),
                tx: 0.0,
                ty: 0.0,
            })
            .then(&Self::translation(center.x, center.y))
    }

    /// `self` followed by `next` (apply `self` first).
    pub fn then(&self, next: &Similarity) -> Similarity {
        // next(self(p)) with both linear parts of the form [[a, b], [-b, a]].
        let a = next.a * self.a - next.b * self.b;
        let b = next.a * self.b + next.b * self.a;
        let t = next.apply(Point::new(self.tx, self.ty));
        Similarity {
            a,
            b,
            tx: t.x,
            ty: t.y,
        }
    }

    /// The inverse map. Scale 0 has no inverse; the result is then non-finite.
    pub fn inverse(&self) -> Similarity {
        let d = self.a * self.a + self.b * self.b;
        let (a, b) = (self.a / d, -self.b / d);
        let inv_lin = Similarity {
            a,
            b,
            tx: 0.0,
            ty: 0.0,
        };
        let t = inv_lin.apply(Point::new(-self.tx, -self.ty));
        Similarity {
            a,
            b,
            tx: t.x,
            ty: t.y,
        }
    }

    /// Maps a point.
    pub fn apply(&self, p: Point) -> Point {
        Point::new(
            self.a * p.x + self.b * p.y + self.tx,
            -self.b * p.x + self.a * p.y + self.ty,
        )
    }

    /// The uniform scale factor `s`.
    pub fn scale(&self) -> f64 {
        self.a.hypot(self.b)
    }

    /// The screen-counter-clockwise rotation angle φ in radians, in `(-π, π]`.
    pub fn rotation(&self) -> f64 {
        self.b.atan2(self.a)
    }

    /// The map as a 2x3 matrix `[[m00, m01, m02], [m10, m11, m12]]` with
    /// `x' = m00·x + m01·y + m02`, `y' = m10·x + m11·y + m12`.
    pub fn matrix(&self) -> [[f64; 3]; 2] {
        [[self.a, self.b, self.tx], [-self.b, self.a, self.ty]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GraspRect;

    fn close(p: Point, q: Point) -> bool {
        (p.x - q.x).abs() < 1e-9 && (p.y - q.y).abs() < 1e-9
    }

    #[test]
    fn rotation_is_counter_clockwise_on_screen() {
        // +90° on screen sends the +x direction to "up", which is −y in image coordinates.
        let t = Similarity::rotation_about(Point::new(0.0, 0.0), 90f64.to_radians());
        assert!(close(t.apply(Point::new(1.0, 0.0)), Point::new(0.0, -1.0)));
        let t = Similarity::rotation_about(Point::new(10.0, 10.0), 90f64.to_radians());
        assert!(close(
            t.apply(Point::new(11.0, 10.0)),
            Point::new(10.0, 9.0)
        ));
    }

    #[test]
    fn compose_and_invert() {
        let t = Similarity::rotation_about(Point::new(3.0, -2.0), 0.7)
            .then(&Similarity::scaling(1.6))
            .then(&Similarity::translation(5.0, 7.0));
        let p = Point::new(12.0, 34.0);
        assert!(close(t.inverse().apply(t.apply(p)), p));
        assert!((t.scale() - 1.6).abs() < 1e-12);
        assert!((t.rotation() - 0.7).abs() < 1e-12);
        let m = t.matrix();
        let q = t.apply(p);
        assert!((m[0][0] * p.x + m[0][1] * p.y + m[0][2] - q.x).abs() < 1e-9);
        assert!((m[1][0] * p.x + m[1][1] * p.y + m[1][2] - q.y).abs() < 1e-9);
    }

    #[test]
    fn rectangles_follow_their_corners() {
        let t = Similarity::rotation_about(Point::new(210.0, 210.0), 2.3)
            .then(&Similarity::scaling(512.0 / 420.0));
        let r = GraspRect::from_degrees(200.0, 180.0, 40.0, 15.0, -35.0).unwrap();
        let moved = r.transformed(&t);
        // Positive scale preserves orientation, so corner k maps to corner k (up to the
        // 180° relabelling that angle wrapping may introduce).
        let mapped: Vec<Point> = r.corners().iter().map(|&c| t.apply(c)).collect();
        let mc = moved.corners();
        let direct = (0..4).all(|k| close(mc[k], mapped[k]));
        let flipped = (0..4).all(|k| close(mc[k], mapped[(k + 2) % 4]));
        assert!(direct || flipped, "{mc:?} vs {mapped:?}");
        let refit = GraspRect::from_corners([mapped[0], mapped[1], mapped[2], mapped[3]]).unwrap();
        assert!(refit.approx_eq(&moved, 1e-9));
    }
}
