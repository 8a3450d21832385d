//! Drawing grasp rectangles on images, for people to check labels and predictions.
//!
//! As in the paper's Fig. 3, the two opening edges (`p0→p1`, `p2→p3`: the direction the
//! gripper opens) are drawn in a colour of their own; the jaw edges in another.

use grasp_geom::{GraspRect, Point};
use image::{Rgb, RgbImage};

/// The colours of one rectangle style.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectStyle {
    /// Colour of the opening edges `p0→p1` and `p2→p3`.
    pub opening: [u8; 3],
    /// Colour of the jaw edges `p1→p2` and `p3→p0`.
    pub jaw: [u8; 3],
    /// Line thickness in pixels.
    pub thickness: f64,
}

/// Ground-truth positives: red opening edges, green jaws.
pub const POSITIVE: RectStyle = RectStyle {
    opening: [230, 20, 20],
    jaw: [30, 200, 40],
    thickness: 2.0,
};
/// Negatives: orange opening edges, grey jaws, thinner.
pub const NEGATIVE: RectStyle = RectStyle {
    opening: [255, 150, 0],
    jaw: [140, 140, 140],
    thickness: 1.2,
};

/// Draws an anti-aliased thick segment.
pub fn draw_segment(img: &mut RgbImage, a: Point, b: Point, color: [u8; 3], thickness: f64) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let r = thickness / 2.0;
    let (minx, maxx) = (a.x.min(b.x) - r - 1.0, a.x.max(b.x) + r + 1.0);
    let (miny, maxy) = (a.y.min(b.y) - r - 1.0, a.y.max(b.y) + r + 1.0);
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len2 = dx * dx + dy * dy;
    for y in (miny.max(0.0) as u32)..(maxy.min(h).max(0.0) as u32) {
        for x in (minx.max(0.0) as u32)..(maxx.min(w).max(0.0) as u32) {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let t = if len2 > 0.0 {
                (((px - a.x) * dx + (py - a.y) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist = (px - (a.x + t * dx)).hypot(py - (a.y + t * dy));
            // Coverage falls off linearly over the last pixel.
            let alpha = (r + 0.5 - dist).clamp(0.0, 1.0);
            if alpha > 0.0 {
                let p = img.get_pixel_mut(x, y);
                for (ch, &target) in p.0.iter_mut().zip(&color) {
                    *ch =
                        (f64::from(*ch) * (1.0 - alpha) + f64::from(target) * alpha).round() as u8;
                }
            }
        }
    }
}

/// Draws one grasp rectangle: opening edges in `style.opening`, jaw edges in `style.jaw`.
pub fn draw_grasp(img: &mut RgbImage, rect: &GraspRect, style: RectStyle) {
    let [p0, p1, p2, p3] = rect.corners();
    // Jaw edges first so the opening edges stay on top at the corners.
    draw_segment(img, p1, p2, style.jaw, style.thickness);
    draw_segment(img, p3, p0, style.jaw, style.thickness);
    draw_segment(img, p0, p1, style.opening, style.thickness);
    draw_segment(img, p2, p3, style.opening, style.thickness);
}

/// Lays out equally sized tiles in a grid with `cols` columns and a 4 px dark gap.
pub fn grid(tiles: &[RgbImage], cols: usize) -> RgbImage {
    const GAP: u32 = 4;
    let cols = cols.max(1).min(tiles.len().max(1));
    let rows = tiles.len().div_ceil(cols);
    let (tw, th) = tiles.first().map_or((1, 1), |t| t.dimensions());
    let mut out = RgbImage::from_pixel(
        cols as u32 * (tw + GAP) + GAP,
        rows.max(1) as u32 * (th + GAP) + GAP,
        Rgb([25, 25, 25]),
    );
    for (i, t) in tiles.iter().enumerate() {
        let (c, r) = ((i % cols) as u32, (i / cols) as u32);
        image::imageops::replace(
            &mut out,
            t,
            i64::from(GAP + c * (tw + GAP)),
            i64::from(GAP + r * (th + GAP)),
        );
    }
    out
}

/// A prepared depth image ([`crate::depth::prepare_depth`]) as a grey picture: near is
/// bright, far is dark, ±3 standard deviations of the image's depth span black to white.
pub fn depth_picture(z: &crate::DepthImage) -> RgbImage {
    RgbImage::from_fn(z.width, z.height, |x, y| {
        let v = z.data[(y * z.width + x) as usize];
        let g = (255.0 * (0.5 - v / 6.0)).round().clamp(0.0, 255.0) as u8;
        Rgb([g, g, g])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_and_jaw_edges_get_their_colours() {
        let mut img = RgbImage::from_pixel(100, 100, Rgb([0, 0, 0]));
        // θ = 0: opening edges are horizontal (y = 60 and y = 40), jaws vertical (x = 30, 70).
        let r = GraspRect::from_degrees(50.0, 50.0, 40.0, 20.0, 0.0).unwrap();
        draw_grasp(&mut img, &r, POSITIVE);
        assert_eq!(img.get_pixel(50, 59).0, POSITIVE.opening);
        assert_eq!(img.get_pixel(50, 40).0, POSITIVE.opening);
        assert_eq!(img.get_pixel(30, 50).0, POSITIVE.jaw);
        assert_eq!(img.get_pixel(69, 50).0, POSITIVE.jaw);
        assert_eq!(img.get_pixel(50, 50).0, [0, 0, 0]);
    }

    #[test]
    fn grid_layout() {
        let tiles = vec![RgbImage::from_pixel(10, 8, Rgb([200, 0, 0])); 5];
        let g = grid(&tiles, 3);
        assert_eq!(g.dimensions(), (3 * 14 + 4, 2 * 12 + 4));
        assert_eq!(g.get_pixel(4, 4).0, [200, 0, 0]);
        assert_eq!(g.get_pixel(2, 2).0, [25, 25, 25]);
        // Sixth slot is empty.
        assert_eq!(g.get_pixel(4 + 2 * 14 + 5, 4 + 12 + 4).0, [25, 25, 25]);
    }

    #[test]
    fn drawing_off_the_image_is_clipped_not_a_panic() {
        // Wholly outside (corners at x < -100, y > 190): no pixel changes.
        let mut img = RgbImage::new(20, 20);
        let r = GraspRect::from_degrees(-50.0, 300.0, 400.0, 90.0, 33.0).unwrap();
        draw_grasp(&mut img, &r, NEGATIVE);
        assert!(img.pixels().all(|p| p.0 == [0, 0, 0]));

        // Half outside: θ = 0 at (0, 10), 20 x 10, so the corners are (-10, 5), (10, 5),
        // (10, 15), (-10, 15). The opening edges y = 5 and y = 15 run in from the left border,
        // the jaw x = 10 lies inside, the jaw x = -10 is cut off. Thickness 2: pixels whose
        // centre is within 0.5 px of a line get its colour exactly (coverage 1.5 - distance),
        // and those 1.5 px or more away stay black.
        let mut img = RgbImage::new(20, 20);
        let r = GraspRect::from_degrees(0.0, 10.0, 20.0, 10.0, 0.0).unwrap();
        draw_grasp(&mut img, &r, POSITIVE);
        for x in 0..10 {
            for y in [4, 5, 14, 15] {
                assert_eq!(img.get_pixel(x, y).0, POSITIVE.opening, "({x}, {y})");
            }
        }
        for y in 6..14 {
            for x in [9, 10] {
                assert_eq!(img.get_pixel(x, y).0, POSITIVE.jaw, "({x}, {y})");
            }
            // Inside the rectangle, beside the cut-off jaw, and right of the inner one.
            for x in (0..8).chain(12..20) {
                assert_eq!(img.get_pixel(x, y).0, [0, 0, 0], "({x}, {y})");
            }
        }
        for y in (0..3).chain(17..20) {
            assert!(
                (0..20).all(|x| img.get_pixel(x, y).0 == [0, 0, 0]),
                "row {y}"
            );
        }
        assert!((12..20).all(|x| img.get_pixel(x, 4).0 == [0, 0, 0]));
    }
}
