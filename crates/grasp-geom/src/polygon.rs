use crate::Point;

/// Enough room for any intersection of two convex quadrilaterals, including the extra
/// vertices that near-collinear edges can produce under floating point (each clipping pass
/// grows a polygon by at most half its vertex count: 4 → 6 → 9 → 13 → 19).
const CAPACITY: usize = 24;

/// A small convex polygon on the stack (no allocation in the IoU hot path).
#[derive(Debug, Clone, Copy)]
pub struct ConvexPolygon {
    pts: [Point; CAPACITY],
    len: usize,
}

impl ConvexPolygon {
    /// A polygon from up to 24 vertices in either winding. The caller guarantees convexity.
    ///
    /// # Panics
    /// If more than 24 vertices are given (a programming error, not a data error).
    pub fn from_points(points: &[Point]) -> Self {
        assert!(
            points.len() <= CAPACITY,
            "ConvexPolygon holds at most {CAPACITY} vertices"
        );
        let mut p = ConvexPolygon {
            pts: [Point::default(); CAPACITY],
            len: points.len(),
        };
        p.pts[..points.len()].copy_from_slice(points);
        p
    }

    /// The vertices.
    pub fn points(&self) -> &[Point] {
        &self.pts[..self.len]
    }

    /// Signed area by the shoelace formula: positive when the vertices run counter-clockwise
    /// in the (x right, y down) frame as *numbers*, i.e. clockwise on screen.
    pub fn signed_area(&self) -> f64 {
        let pts = self.points();
        let n = pts.len();
        if n < 3 {
            return 0.0;
        }
        let mut s = 0.0;
        for i in 0..n {
            s += pts[i].cross(pts[(i + 1) % n]);
        }
        s / 2.0
    }

    /// The unsigned area.
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }

    fn push(&mut self, p: Point) {
        // Cannot overflow for convex inputs (see CAPACITY); saturating keeps release builds
        // panic-free even on adversarial near-degenerate input.
        if self.len < CAPACITY {
            self.pts[self.len] = p;
            self.len += 1;
        }
    }

    /// The intersection of two convex polygons (Sutherland–Hodgman: `self` clipped by each
    /// edge of `clip`). Either winding is accepted for both.
    pub fn intersection(&self, clip: &ConvexPolygon) -> ConvexPolygon {
        let mut out = *self;
        let cp = clip.points();
        let n = cp.len();
        if n < 3 || out.len < 3 {
            out.len = 0;
            return out;
        }
        // Inside of each clip edge is the side the polygon's interior lies on.
        let orient = if clip.signed_area() >= 0.0 { 1.0 } else { -1.0 };
        for i in 0..n {
            let a = cp[i];
            let b = cp[(i + 1) % n];
            let edge = b.sub(a);
            let side = |p: Point| orient * edge.cross(p.sub(a));
            let input = out;
            out.len = 0;
            let pts = input.points();
            let m = pts.len();
            for j in 0..m {
                let cur = pts[j];
                let prev = pts[(j + m - 1) % m];
                let (sc, sp) = (side(cur), side(prev));
                if sc >= 0.0 {
                    if sp < 0.0 {
                        out.push(crossing(prev, cur, sp, sc));
                    }
                    out.push(cur);
                } else if sp >= 0.0 {
                    out.push(crossing(prev, cur, sp, sc));
                }
            }
            if out.len < 3 {
                out.len = 0;
                return out;
            }
        }
        out
    }
}

/// Where segment `p → q` crosses the clip line, given the signed distances-times-length
/// `sp` and `sq` of its ends (opposite signs).
fn crossing(p: Point, q: Point, sp: f64, sq: f64) -> Point {
    let t = sp / (sp - sq);
    p.add(q.sub(p).scale(t))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f64, y: f64, s: f64) -> ConvexPolygon {
        ConvexPolygon::from_points(&[
            Point::new(x, y),
            Point::new(x + s, y),
            Point::new(x + s, y + s),
            Point::new(x, y + s),
        ])
    }

    #[test]
    fn shoelace() {
        assert_eq!(square(0.0, 0.0, 3.0).area(), 9.0);
        let tri = ConvexPolygon::from_points(&[
            Point::new(0.0, 0.0),
            Point::new(4.0, 0.0),
            Point::new(0.0, 3.0),
        ]);
        assert_eq!(tri.area(), 6.0);
        // Reversed winding flips the sign only.
        let rev = ConvexPolygon::from_points(&[
            Point::new(0.0, 3.0),
            Point::new(4.0, 0.0),
            Point::new(0.0, 0.0),
        ]);
        assert_eq!(rev.signed_area(), -tri.signed_area());
    }

    #[test]
    fn clip_overlapping_squares_both_windings() {
        let a = square(0.0, 0.0, 2.0);
        let b = square(1.0, 1.0, 2.0);
        assert!((a.intersection(&b).area() - 1.0).abs() < 1e-12);
        let mut rev: Vec<Point> = b.points().to_vec();
        rev.reverse();
        let b_rev = ConvexPolygon::from_points(&rev);
        assert!((a.intersection(&b_rev).area() - 1.0).abs() < 1e-12);
        assert!((b_rev.intersection(&a).area() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn disjoint_is_empty() {
        let a = square(0.0, 0.0, 1.0);
        let b = square(5.0, 5.0, 1.0);
        assert_eq!(a.intersection(&b).points().len(), 0);
    }
}
