//! Shared by the integration tests and the bench: an independent IoU through parry2d-f64.

use grasp_geom::GraspRect;
use parry2d_f64::math::Vector2;
use parry2d_f64::transformation::convex_polygons_intersection_points;

/// Rotated IoU computed by parry2d-f64's convex polygon intersection (an independent oracle).
pub fn parry_iou(a: &GraspRect, b: &GraspRect) -> f64 {
    // parry wants counter-clockwise polygons in the y-up sense; our corners are
    // counter-clockwise on screen (y down), i.e. clockwise as numbers: reverse them.
    let poly = |r: &GraspRect| -> Vec<Vector2> {
        r.corners()
            .iter()
            .rev()
            .map(|p| Vector2::new(p.x, p.y))
            .collect()
    };
    let (pa, pb) = (poly(a), poly(b));
    let mut out = Vec::new();
    convex_polygons_intersection_points(&pa, &pb, &mut out);
    let mut inter = 0.0;
    for i in 0..out.len() {
        let (p, q) = (out[i], out[(i + 1) % out.len()]);
        inter += p.x * q.y - p.y * q.x;
    }
    let inter = (inter / 2.0).abs();
    let union = a.area() + b.area() - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}
