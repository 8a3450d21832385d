/// An axis-aligned box `[x1, x2] x [y1, y2]` in continuous image coordinates
/// (no `+1` pixel convention: width is `x2 - x1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisBox {
    /// Left edge.
    pub x1: f64,
    /// Top edge.
    pub y1: f64,
    /// Right edge.
    pub x2: f64,
    /// Bottom edge.
    pub y2: f64,
}

impl AxisBox {
    /// A box from its corner coordinates.
    pub const fn new(x1: f64, y1: f64, x2: f64, y2: f64) -> Self {
        AxisBox { x1, y1, x2, y2 }
    }

    /// `x2 - x1`, never negative.
    pub fn width(&self) -> f64 {
        (self.x2 - self.x1).max(0.0)
    }

    /// `y2 - y1`, never negative.
    pub fn height(&self) -> f64 {
        (self.y2 - self.y1).max(0.0)
    }

    /// Area of the box.
    pub fn area(&self) -> f64 {
        self.width() * self.height()
    }

    /// Centre `(x, y)`.
    pub fn center(&self) -> (f64, f64) {
        ((self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0)
    }

    /// Intersection over union of two axis-aligned boxes; 0 when the union is empty.
    pub fn iou(&self, other: &AxisBox) -> f64 {
        let iw = (self.x2.min(other.x2) - self.x1.max(other.x1)).max(0.0);
        let ih = (self.y2.min(other.y2) - self.y1.max(other.y1)).max(0.0);
        let inter = iw * ih;
        let union = self.area() + other.area() - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }

    /// The box clipped to `[0, width] x [0, height]`.
    pub fn clipped(&self, width: f64, height: f64) -> AxisBox {
        AxisBox::new(
            self.x1.clamp(0.0, width),
            self.y1.clamp(0.0, height),
            self.x2.clamp(0.0, width),
            self.y2.clamp(0.0, height),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_cases() {
        let a = AxisBox::new(0.0, 0.0, 2.0, 2.0);
        assert_eq!(a.iou(&a), 1.0);
        // Shifted by half its width: inter 2, union 6.
        assert!((a.iou(&AxisBox::new(1.0, 0.0, 3.0, 2.0)) - 1.0 / 3.0).abs() < 1e-12);
        // Touching edges only: zero.
        assert_eq!(a.iou(&AxisBox::new(2.0, 0.0, 4.0, 2.0)), 0.0);
        // Degenerate boxes.
        let z = AxisBox::new(1.0, 1.0, 1.0, 1.0);
        assert_eq!(z.iou(&z), 0.0);
        // Inverted box has zero area rather than negative.
        assert_eq!(AxisBox::new(3.0, 3.0, 1.0, 1.0).area(), 0.0);
    }

    #[test]
    fn clipping() {
        let b = AxisBox::new(-5.0, 10.0, 700.0, 30.0).clipped(640.0, 480.0);
        assert_eq!(b, AxisBox::new(0.0, 10.0, 640.0, 30.0));
    }
}
