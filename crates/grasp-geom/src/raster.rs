//! Rasterised Jaccard index, the way ggcnn / GR-ConvNet score the rectangle metric: both
//! rectangles' corners rounded to integer pixels, each polygon turned into the set of integer
//! pixel coordinates inside it or on its boundary (as `skimage.draw.polygon` fills), and the
//! IoU of the two pixel sets. It is a protocol VARIANT for side-by-side reports; exact polygon
//! IoU ([`crate::rotated_iou`]) is the reference.

use crate::{GraspRect, Point};

/// Per integer row `y0 + i`, the inclusive integer column span `[a, b]` covered by a convex
/// polygon (empty rows have `a > b`).
struct Spans {
    y0: i64,
    rows: Vec<(i64, i64)>,
}

const EPS: f64 = 1e-9;

fn spans(corners: &[Point; 4]) -> Spans {
    let p: Vec<Point> = corners
        .iter()
        .map(|c| Point::new(c.x.round(), c.y.round()))
        .collect();
    let miny = p.iter().map(|q| q.y).fold(f64::INFINITY, f64::min) as i64;
    let maxy = p.iter().map(|q| q.y).fold(f64::NEG_INFINITY, f64::max) as i64;
    let mut rows = Vec::with_capacity((maxy - miny + 1).max(0) as usize);
    for y in miny..=maxy {
        let yf = y as f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..4 {
            let (a, b) = (p[i], p[(i + 1) % 4]);
            if (a.y - yf).abs() < EPS {
                lo = lo.min(a.x);
                hi = hi.max(a.x);
            }
            if (a.y - yf) * (b.y - yf) < 0.0 {
                let x = a.x + (yf - a.y) / (b.y - a.y) * (b.x - a.x);
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        rows.push(if lo <= hi {
            ((lo - EPS).ceil() as i64, (hi + EPS).floor() as i64)
        } else {
            (1, 0)
        });
    }
    Spans { y0: miny, rows }
}

impl Spans {
    fn count(&self) -> i64 {
        self.rows.iter().map(|&(a, b)| (b - a + 1).max(0)).sum()
    }

    fn row(&self, y: i64) -> (i64, i64) {
        let i = y - self.y0;
        if i < 0 || i >= self.rows.len() as i64 {
            (1, 0)
        } else {
            self.rows[i as usize]
        }
    }
}

/// Number of integer pixels inside (or on the boundary of) a rectangle with rounded corners.
pub fn raster_area(r: &GraspRect) -> i64 {
    spans(&r.corners()).count()
}

/// Rasterised IoU of two grasp rectangles (see the module docs); 0 when both are empty.
pub fn raster_iou(a: &GraspRect, b: &GraspRect) -> f64 {
    let (sa, sb) = (spans(&a.corners()), spans(&b.corners()));
    let y_lo = sa.y0.max(sb.y0);
    let y_hi = (sa.y0 + sa.rows.len() as i64).min(sb.y0 + sb.rows.len() as i64);
    let mut inter = 0i64;
    for y in y_lo..y_hi {
        let ((a0, a1), (b0, b1)) = (sa.row(y), sb.row(y));
        inter += (a1.min(b1) - a0.max(b0) + 1).max(0);
    }
    let union = sa.count() + sb.count() - inter;
    if union <= 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(x0: f64, y0: f64, x1: f64, y1: f64) -> GraspRect {
        GraspRect::from_degrees((x0 + x1) / 2.0, (y0 + y1) / 2.0, x1 - x0, y1 - y0, 0.0).unwrap()
    }

    #[test]
    fn axis_aligned_counts_are_exact() {
        // Corners (0,0)-(10,4): integer points 0..=10 x 0..=4 = 11 x 5.
        let a = axis(0.0, 0.0, 10.0, 4.0);
        assert_eq!(raster_area(&a), 55);
        assert_eq!(raster_iou(&a, &a), 1.0);
        // Shifted by 5: overlap columns 5..=10 (6) x 5 rows = 30; union 80.
        let b = axis(5.0, 0.0, 15.0, 4.0);
        assert!((raster_iou(&a, &b) - 30.0 / 80.0).abs() < 1e-12);
        // The exact polygon IoU of the same pair is 20 / 60: rasterising moves the number.
        assert!((crate::rotated_iou(&a, &b) - 1.0 / 3.0).abs() < 1e-12);
        let far = axis(100.0, 100.0, 110.0, 104.0);
        assert_eq!(raster_iou(&a, &far), 0.0);
    }

    #[test]
    fn rotated_square_is_a_diamond() {
        // A square of side 4·√2 at 45° centred on (10, 10): corners round to (10±4, 10) and
        // (10, 10±4); the diamond |x−10| + |y−10| ≤ 4 holds 2·4·5 + 1 = 41 integer points.
        let s = 4.0 * 2f64.sqrt();
        let d = GraspRect::from_degrees(10.0, 10.0, s, s, 45.0).unwrap();
        assert_eq!(raster_area(&d), 41);
    }

    #[test]
    fn close_to_exact_for_large_rectangles() {
        let a = GraspRect::from_degrees(200.0, 150.0, 80.0, 30.0, 20.0).unwrap();
        let b = GraspRect::from_degrees(210.0, 155.0, 70.0, 30.0, 35.0).unwrap();
        let (r, e) = (raster_iou(&a, &b), crate::rotated_iou(&a, &b));
        assert!((r - e).abs() < 0.03, "raster {r} exact {e}");
    }
}
