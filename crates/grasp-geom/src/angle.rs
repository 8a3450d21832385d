use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;

/// The orientation of a grasp: the angle of the opening edge `p0 → p1` against the image
/// x-axis, counter-clockwise as seen on screen (image `y` points down), in radians, always
/// wrapped to `[-π/2, π/2)`.
///
/// A parallel-jaw grasp is symmetric under a 180° turn, so angles are equivalence classes
/// modulo π; the wrapped value is their one representative. See the crate docs for a picture.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct GraspAngle(f64);

impl GraspAngle {
    /// Wraps any finite angle in radians into `[-π/2, π/2)`.
    ///
    /// Non-finite input yields NaN, which callers validate at their boundary.
    pub fn from_radians(theta: f64) -> Self {
        // rem_euclid maps into [0, π); shifting by π/2 first lands in [-π/2, π/2).
        let mut wrapped = (theta + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
        // rem_euclid can return exactly π for inputs a hair below a multiple of π.
        if wrapped >= FRAC_PI_2 {
            wrapped -= PI;
        }
        GraspAngle(wrapped)
    }

    /// Wraps an angle in degrees into `[-90°, 90°)`.
    pub fn from_degrees(theta_deg: f64) -> Self {
        Self::from_radians(theta_deg.to_radians())
    }

    /// The wrapped angle in radians, in `[-π/2, π/2)`.
    pub fn radians(self) -> f64 {
        self.0
    }

    /// The wrapped angle in degrees, in `[-90, 90)`.
    pub fn degrees(self) -> f64 {
        self.0.to_degrees()
    }

    /// This angle turned counter-clockwise on screen by `delta` radians, wrapped again.
    pub fn rotated(self, delta: f64) -> Self {
        Self::from_radians(self.0 + delta)
    }

    /// The unsigned difference between two grasp orientations modulo 180°, in radians,
    /// in `[0, π/2]`: 89° and -89° differ by 2°, 0° and 90° by 90°.
    pub fn difference(self, other: GraspAngle) -> f64 {
        let d = (self.0 - other.0).abs() % PI;
        d.min(PI - d)
    }

    /// [`GraspAngle::difference`] in degrees, in `[0, 90]`.
    pub fn difference_degrees(self, other: GraspAngle) -> f64 {
        self.difference(other).to_degrees()
    }
}

impl fmt::Display for GraspAngle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.2}°", self.degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(a: GraspAngle) -> f64 {
        a.degrees()
    }

    #[test]
    fn wraps_into_half_open_range() {
        // (input, expected) in degrees; 90 is the excluded end and maps to -90.
        let cases = [
            (0.0, 0.0),
            (45.0, 45.0),
            (89.0, 89.0),
            (90.0, -90.0),
            (-90.0, -90.0),
            (-91.0, 89.0),
            (135.0, -45.0),
            (180.0, 0.0),
            (270.0, -90.0),
            (360.0 + 30.0, 30.0),
            (-180.0 - 30.0, -30.0),
            (720.0 + 10.0, 10.0),
        ];
        for (input, expected) in cases {
            let got = deg(GraspAngle::from_degrees(input));
            assert!(
                (got - expected).abs() < 1e-9,
                "{input}° wrapped to {got}°, expected {expected}°"
            );
            assert!((-90.0..90.0).contains(&got));
        }
    }

    #[test]
    fn wrap_never_returns_the_excluded_end() {
        // Values a hair below multiples of π/2 are where rem_euclid rounding bites.
        for k in -8..8 {
            for eps in [0.0, 1e-15, -1e-15, 1e-12, -1e-12] {
                let a = GraspAngle::from_radians(k as f64 * FRAC_PI_2 + eps).radians();
                assert!(
                    (-FRAC_PI_2..FRAC_PI_2).contains(&a),
                    "k={k} eps={eps} gave {a}"
                );
            }
        }
    }

    #[test]
    fn difference_is_modulo_180() {
        let d = |a: f64, b: f64| {
            GraspAngle::from_degrees(a).difference_degrees(GraspAngle::from_degrees(b))
        };
        assert!((d(89.0, -89.0) - 2.0).abs() < 1e-9);
        assert!((d(0.0, 90.0) - 90.0).abs() < 1e-9);
        assert!((d(10.0, 190.0)).abs() < 1e-9);
        assert!((d(-80.0, 70.0) - 30.0).abs() < 1e-9);
        assert!((d(30.0, 0.0) - 30.0).abs() < 1e-9);
        assert!((d(0.0, 0.0)).abs() < 1e-12);
        // Symmetric.
        assert_eq!(d(12.0, -71.0), d(-71.0, 12.0));
    }

    #[test]
    fn rotation_wraps() {
        let a = GraspAngle::from_degrees(80.0).rotated(20f64.to_radians());
        assert!((a.degrees() - -80.0).abs() < 1e-9);
    }
}
