//! A pinhole camera: intrinsics, the depth unit, Brown–Conrady ("plumb_bob") distortion and
//! the camera-to-base transform, with back-projection of image points to metres.
//!
//! **Frames.** The camera frame is the one ROS and OpenCV use: `x` right, `y` down, `z` along
//! the optical axis into the scene, in metres. A pixel `(u, v)` in OpenCV's coordinates (the
//! centre of the first pixel is `(0, 0)`) sees the ray `((u − cx)/fx, (v − cy)/fy, 1)` before
//! distortion. r2grasp's image coordinates put pixel `(col, row)`'s centre at
//! `(col + 0.5, row + 0.5)` (see the crate docs), so `u = x − 0.5`, `v = y − 0.5`: the
//! camera's `cx`, `cy` are read as calibration tools write them, and this module converts.
//!
//! **Depth** is the `z` coordinate (what RealSense, Kinect and Asus depth images hold, not the
//! distance along the ray), in the camera's unit: metres = value × [`Camera::depth_unit`].
//!
//! **Distortion** (`k1 k2 p1 p2 k3`, OpenCV's and ROS `plumb_bob`'s order): a normalised
//! point `(x, y)`, `r² = x² + y²`, is seen at
//! `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)`,
//! `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y`;
//! [`Camera::undistort`] inverts it by fixed-point iteration, as OpenCV's `undistortPoints`
//! does, until the step is below 1e-12.

use crate::rect::Point;

/// Pinhole intrinsics in pixels, and the image size they belong to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point x (OpenCV's pixel coordinates: the first pixel's centre is 0).
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// Brown–Conrady distortion coefficients in OpenCV's order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r².
    pub k1: f64,
    /// Radial r⁴.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial r⁶.
    pub k3: f64,
}

/// A rigid transform as a row-major 4x4 matrix `[R t; 0 0 0 1]`.
pub type Transform = [[f64; 4]; 4];

/// The identity transform.
pub const IDENTITY: Transform = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// A calibrated camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The intrinsics.
    pub intrinsics: Intrinsics,
    /// Metres per depth unit: 0.001 for 16-bit millimetre images, 1 for float metres.
    pub depth_unit: f64,
    /// The lens distortion, when calibrated.
    pub distortion: Option<Distortion>,
    /// Camera-to-base transform (hand-eye calibration), when known.
    pub extrinsics: Option<Transform>,
}

/// What is wrong with a camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A value that must be finite and positive is not.
    #[error("{name} must be finite and positive, got {value}")]
    NotPositive {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A value that must be finite is not.
    #[error("{name} must be finite, got {value}")]
    NotFinite {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The lens model folds back inside the image: some pixels are where no ray is seen
    /// (strong barrel distortion at a wide angle), so they cannot be undistorted.
    #[error(
        "the distortion folds back inside the image: no ray is seen at the normalised radius \
         {corner:.3} of its farthest corner (the model reaches at most {reach:.3}); check the \
         calibration's k1, k2, k3"
    )]
    LensFolds {
        /// The farthest image corner's distorted normalised radius.
        corner: f64,
        /// The largest radius the radial model reaches before it turns back.
        reach: f64,
    },
    /// The extrinsics are not a rigid transform.
    #[error("the camera-to-base transform is not rigid: {0}")]
    NotRigid(String),
    /// The image is not the size the camera was calibrated at.
    #[error(
        "the image is {image_w}x{image_h} but the camera was calibrated at {camera_w}x{camera_h}; \
         scale the camera explicitly if the stream was resized"
    )]
    SizeMismatch {
        /// The image's width.
        image_w: u32,
        /// The image's height.
        image_h: u32,
        /// The camera's width.
        camera_w: u32,
        /// The camera's height.
        camera_h: u32,
    },
}

impl Camera {
    /// A camera without distortion or extrinsics, depth in metres.
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Camera {
        Camera {
            intrinsics: Intrinsics {
                fx,
                fy,
                cx,
                cy,
                width,
                height,
            },
            depth_unit: 1.0,
            distortion: None,
            extrinsics: None,
        }
    }

    /// Checks every parameter: focal lengths, size and depth unit finite and positive, the
    /// principal point and distortion finite, the extrinsics rigid (orthonormal rotation of
    /// determinant 1 within 1e-6, last row `0 0 0 1`).
    pub fn validate(&self) -> Result<(), CameraError> {
        let i = &self.intrinsics;
        for (name, value) in [
            ("fx", i.fx),
            ("fy", i.fy),
            ("width", f64::from(i.width)),
            ("height", f64::from(i.height)),
            ("depth_unit", self.depth_unit),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CameraError::NotPositive { name, value });
            }
        }
        let mut finite = vec![("cx", i.cx), ("cy", i.cy)];
        if let Some(d) = &self.distortion {
            finite.extend([
                ("k1", d.k1),
                ("k2", d.k2),
                ("p1", d.p1),
                ("p2", d.p2),
                ("k3", d.k3),
            ]);
        }
        for (name, value) in finite {
            if !value.is_finite() {
                return Err(CameraError::NotFinite { name, value });
            }
        }
        if let Some(d) = &self.distortion {
            self.check_lens(d)?;
        }
        if let Some(t) = &self.extrinsics {
            check_rigid(t).map_err(CameraError::NotRigid)?;
        }
        Ok(())
    }

    /// Refuses a lens whose radial map `r ↦ r·(1 + k1 r² + k2 r⁴ + k3 r⁶)` turns back before it
    /// reaches the image's farthest corner: past the turn, pixels have no undistorted ray, and
    /// [`Camera::undistort`] would return a point that does not project back onto them. (A
    /// property test's random lens of 90° with k1 = −0.1 was one, 2026-12-18.)
    fn check_lens(&self, d: &Distortion) -> Result<(), CameraError> {
        let i = &self.intrinsics;
        let (w, h) = (f64::from(i.width), f64::from(i.height));
        let corner = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
            .iter()
            .map(|&(u, v)| ((u - 0.5 - i.cx) / i.fx).hypot((v - 0.5 - i.cy) / i.fy))
            .fold(0.0, f64::max);
        let radial = |r: f64| {
            let r2 = r * r;
            r * (1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3)))
        };
        // Rays up to 84° off the axis (r = 10), in steps of 1e-3.
        let mut reach = 0.0;
        for step in 1..=10_000 {
            let g = radial(f64::from(step) * 1e-3);
            if g <= reach {
                break;
            }
            reach = g;
            if reach >= corner {
                return Ok(());
            }
        }
        Err(CameraError::LensFolds { corner, reach })
    }

    /// Refuses an image of another size than the calibration's.
    pub fn check_size(&self, width: u32, height: u32) -> Result<(), CameraError> {
        let i = &self.intrinsics;
        if (width, height) != (i.width, i.height) {
            return Err(CameraError::SizeMismatch {
                image_w: width,
                image_h: height,
                camera_w: i.width,
                camera_h: i.height,
            });
        }
        Ok(())
    }

    /// The camera of the same lens for a stream resized to `width` x `height`: focal lengths
    /// and principal point scaled per axis (about the image corner, in r2grasp's continuous
    /// coordinates, so a pixel centre maps to a pixel centre). Distortion is unchanged (it
    /// acts on normalised coordinates).
    pub fn scaled(&self, width: u32, height: u32) -> Camera {
        let i = &self.intrinsics;
        let sx = f64::from(width) / f64::from(i.width);
        let sy = f64::from(height) / f64::from(i.height);
        Camera {
            intrinsics: Intrinsics {
                fx: i.fx * sx,
                fy: i.fy * sy,
                cx: (i.cx + 0.5) * sx - 0.5,
                cy: (i.cy + 0.5) * sy - 0.5,
                width,
                height,
            },
            ..*self
        }
    }

    /// The normalised, undistorted ray `(x, y)` (at `z = 1`) of an image point in r2grasp's
    /// coordinates.
    pub fn undistort(&self, p: Point) -> (f64, f64) {
        let i = &self.intrinsics;
        let xd = (p.x - 0.5 - i.cx) / i.fx;
        let yd = (p.y - 0.5 - i.cy) / i.fy;
        let Some(d) = &self.distortion else {
            return (xd, yd);
        };
        let (mut x, mut y) = (xd, yd);
        for _ in 0..100 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
            let dx = 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
            let dy = d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let step = (nx - x).abs().max((ny - y).abs());
            (x, y) = (nx, ny);
            if step < 1e-12 {
                break;
            }
        }
        (x, y)
    }

    /// The image point (r2grasp's coordinates) where a camera-frame point is seen, with
    /// distortion; `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<Point> {
        if p[2] <= 0.0 {
            return None;
        }
        let (mut x, mut y) = (p[0] / p[2], p[1] / p[2]);
        if let Some(d) = &self.distortion {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
            (x, y) = (
                x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
                y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y,
            );
        }
        let i = &self.intrinsics;
        Some(Point::new(x * i.fx + i.cx + 0.5, y * i.fy + i.cy + 0.5))
    }

    /// The camera-frame point (metres) seen at image point `p` at depth `z` metres.
    pub fn back_project(&self, p: Point, z: f64) -> [f64; 3] {
        let (x, y) = self.undistort(p);
        [x * z, y * z, z]
    }
}

/// Why `t` is not a rigid transform, if it is not.
fn check_rigid(t: &Transform) -> Result<(), String> {
    if t.iter().flatten().any(|v| !v.is_finite()) {
        return Err("a value is not finite".into());
    }
    if t[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(format!("the last row is {:?}, not [0, 0, 0, 1]", t[3]));
    }
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| t[k][a] * t[k][b]).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            if (dot - want).abs() > 1e-6 {
                return Err(format!(
                    "the rotation's columns {a} and {b} have dot product {dot}"
                ));
            }
        }
    }
    let r = |i: usize, j: usize| t[i][j];
    let det = r(0, 0) * (r(1, 1) * r(2, 2) - r(1, 2) * r(2, 1))
        - r(0, 1) * (r(1, 0) * r(2, 2) - r(1, 2) * r(2, 0))
        + r(0, 2) * (r(1, 0) * r(2, 1) - r(1, 1) * r(2, 0));
    if (det - 1.0).abs() > 1e-6 {
        return Err(format!("the rotation's determinant is {det}, not 1"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinect() -> Camera {
        // A Kinect-like 640x480 camera.
        Camera::pinhole(525.0, 525.0, 319.5, 239.5, 640, 480)
    }

    /// The image centre of r2grasp's coordinates, (320, 240), is OpenCV's (319.5, 239.5):
    /// the optical axis.
    #[test]
    fn the_principal_point_is_on_the_optical_axis() {
        let c = kinect();
        assert_eq!(
            c.back_project(Point::new(320.0, 240.0), 0.8),
            [0.0, 0.0, 0.8]
        );
        // 52.5 px right of it at 1 m is 0.1 m right: x = (u − cx) z / fx.
        let p = c.back_project(Point::new(372.5, 240.0), 1.0);
        assert!((p[0] - 0.1).abs() < 1e-12 && p[1] == 0.0);
        let q = c.project([0.1, -0.05, 0.5]).unwrap();
        assert!((q.x - (320.0 + 525.0 * 0.2)).abs() < 1e-9);
        assert!((q.y - (240.0 - 525.0 * 0.1)).abs() < 1e-9);
        assert_eq!(c.project([0.0, 0.0, -1.0]), None);
    }

    /// Undistortion inverts the documented distortion model (coefficients of a real
    /// RealSense-class lens), over the whole image.
    #[test]
    fn undistortion_inverts_the_model() {
        let mut c = kinect();
        c.distortion = Some(Distortion {
            k1: 0.12,
            k2: -0.25,
            p1: 0.001,
            p2: -0.0007,
            k3: 0.09,
        });
        for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-0.55, 0.4), (0.6, 0.45)] {
            let z = 0.7;
            let seen = c.project([x * z, y * z, z]).unwrap();
            let (ux, uy) = c.undistort(seen);
            assert!(
                (ux - x).abs() < 1e-10 && (uy - y).abs() < 1e-10,
                "{x} {y}: {ux} {uy}"
            );
            let back = c.back_project(seen, z);
            assert!((back[0] - x * z).abs() < 1e-10 && (back[1] - y * z).abs() < 1e-10);
        }
    }

    /// A lens that folds back inside the image is refused; the same lens on a narrower view,
    /// whose corners it still reaches, is accepted (k1 = −0.1: the radial map peaks at
    /// r = 1.826, radius 1.217; a 90° view's corners lie at 1.25, a 76° view's at 0.98).
    #[test]
    fn lenses_that_fold_back_inside_the_image_are_refused() {
        let lens = Some(Distortion {
            k1: -0.1,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
        });
        let mut wide = Camera::pinhole(80.0, 80.0, 79.5, 59.5, 160, 120);
        wide.distortion = lens;
        let e = wide.validate().unwrap_err().to_string();
        assert!(
            e.contains("folds back") && e.contains("1.250") && e.contains("1.217"),
            "{e}"
        );
        let mut narrower = Camera::pinhole(102.0, 102.0, 79.5, 59.5, 160, 120);
        narrower.distortion = lens;
        narrower.validate().unwrap();
        for (u, v) in [(0.0, 0.0), (160.0, 120.0)] {
            let q = narrower
                .project(narrower.back_project(Point::new(u, v), 1.0))
                .unwrap();
            assert!((q.x - u).abs() < 1e-9 && (q.y - v).abs() < 1e-9, "{q:?}");
        }
    }

    /// A stream at half the resolution: the same ray through the same scene point.
    #[test]
    fn a_scaled_camera_sees_the_same_rays() {
        let c = kinect();
        let half = c.scaled(320, 240);
        assert_eq!((half.intrinsics.fx, half.intrinsics.cx), (262.5, 159.5));
        let p = [0.12, -0.07, 0.9];
        let full = c.project(p).unwrap();
        let small = half.project(p).unwrap();
        assert!((small.x - full.x / 2.0).abs() < 1e-9 && (small.y - full.y / 2.0).abs() < 1e-9);
        assert!(c.check_size(640, 480).is_ok());
        assert_eq!(
            c.check_size(320, 240).unwrap_err().to_string(),
            "the image is 320x240 but the camera was calibrated at 640x480; scale the camera \
             explicitly if the stream was resized"
        );
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut c = kinect();
        c.intrinsics.fx = 0.0;
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "fx must be finite and positive, got 0"
        );
        let mut c = kinect();
        c.distortion = Some(Distortion {
            k2: f64::NAN,
            ..Distortion::default()
        });
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .starts_with("k2 must be finite")
        );
        let mut c = kinect();
        let mut t = IDENTITY;
        t[0][0] = 2.0;
        c.extrinsics = Some(t);
        assert!(c.validate().unwrap_err().to_string().contains("not rigid"));
        // A mirror is orthonormal but not a rotation.
        let mut t = IDENTITY;
        t[2][2] = -1.0;
        c.extrinsics = Some(t);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("determinant is -1")
        );
        c.extrinsics = Some(IDENTITY);
        assert!(c.validate().is_ok());
    }
}
