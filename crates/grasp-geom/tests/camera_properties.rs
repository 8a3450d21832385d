//! Property tests of the camera model and the metric pose over random cameras, lenses,
//! transforms, planes and rectangles: projection and back-projection invert each other (with
//! Brown–Conrady distortion too), base-frame poses compose as their transforms do, and every
//! pose is a proper rotation (orthonormal, determinant +1) whose quaternion is the same
//! rotation.

use grasp_geom::camera::{Distortion, Transform};
use grasp_geom::{Approach, Camera, DepthMap, GraspRect, Point, grasp_pose};
use proptest::prelude::*;

const W: u32 = 160;
const H: u32 = 120;

/// A camera of the test image size: focal lengths 80–400 px (horizontal fields of view
/// 22°–90°), the principal point within 10 % of the centre, and a lens of moderate distortion
/// (a webcam's or a depth camera's colour lens: |k1| ≤ 0.25) or none — among those
/// `Camera::validate` accepts: a lens whose model folds back inside the image has pixels no
/// ray is seen at (this test drew one on CI, 2026-12-18: 90°, k1 = −0.1), and is refused.
fn camera() -> impl Strategy<Value = Camera> {
    (
        80.0..400.0f64,
        0.95..1.05f64,
        -8.0..8.0f64,
        -6.0..6.0f64,
        proptest::option::of((
            -0.25..0.25f64,
            -0.05..0.05f64,
            -0.002..0.002f64,
            -0.002..0.002f64,
            -0.01..0.01f64,
        )),
    )
        .prop_map(|(f, aspect, dx, dy, d)| {
            let mut c = Camera::pinhole(
                f,
                f * aspect,
                (f64::from(W) - 1.0) / 2.0 + dx,
                (f64::from(H) - 1.0) / 2.0 + dy,
                W,
                H,
            );
            c.distortion = d.map(|(k1, k2, p1, p2, k3)| Distortion { k1, k2, p1, p2, k3 });
            c
        })
        .prop_filter("a calibration Camera::validate accepts", |c| {
            c.validate().is_ok()
        })
}

/// A rigid transform: a rotation about a random axis by any angle, and a translation within
/// 2 m.
fn rigid() -> impl Strategy<Value = Transform> {
    (
        -1.0..1.0f64,
        -1.0..1.0f64,
        0.1..1.0f64,
        -3.2..3.2f64,
        -2.0..2.0f64,
        -2.0..2.0f64,
        -2.0..2.0f64,
    )
        .prop_map(|(ax, ay, az, angle, tx, ty, tz)| {
            let n = (ax * ax + ay * ay + az * az).sqrt();
            let (x, y, z) = (ax / n, ay / n, az / n);
            let (s, c) = angle.sin_cos();
            let t = 1.0 - c;
            // Rodrigues' formula.
            [
                [t * x * x + c, t * x * y - s * z, t * x * z + s * y, tx],
                [t * x * y + s * z, t * y * y + c, t * y * z - s * x, ty],
                [t * x * z - s * y, t * y * z + s * x, t * z * z + c, tz],
                [0.0, 0.0, 0.0, 1.0],
            ]
        })
}

fn compose(a: &Transform, b: &Transform) -> Transform {
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// The rotation of a unit quaternion `(x, y, z, w)`.
fn from_quaternion([x, y, z, w]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The depth image of the plane `z = z0 + a·x + b·y` (camera frame) seen by `camera`: each
/// pixel centre's ray `(x', y', 1)` meets it at `z = z0 / (1 − a·x' − b·y')`.
fn plane(camera: &Camera, z0: f64, a: f64, b: f64) -> Vec<f32> {
    (0..H)
        .flat_map(|r| (0..W).map(move |c| (c, r)))
        .map(|(c, r)| {
            let (x, y) = camera.undistort(Point::new(f64::from(c) + 0.5, f64::from(r) + 0.5));
            (z0 / (1.0 - a * x - b * y)) as f32
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// An image point back-projected at any depth projects back onto itself (distortion
    /// removed by the iterative undistortion, put back by the forward model).
    #[test]
    fn projection_inverts_back_projection(
        cam in camera(),
        u in 0.0..f64::from(W),
        v in 0.0..f64::from(H),
        z in 0.2..3.0f64,
    ) {
        let p = Point::new(u, v);
        let q = cam.project(cam.back_project(p, z)).unwrap();
        prop_assert!((q.x - u).abs() < 1e-6 && (q.y - v).abs() < 1e-6, "{p:?} -> {q:?}");
    }

    /// A point in front of the camera and inside its view back-projects, at its own depth,
    /// onto itself.
    #[test]
    fn back_projection_inverts_projection(
        cam in camera(),
        fx in 0.1..0.9f64,
        fy in 0.1..0.9f64,
        z in 0.2..3.0f64,
    ) {
        // A point seen inside the image: the ray through an image point, at depth z.
        let p = Point::new(fx * f64::from(W), fy * f64::from(H));
        let x = cam.back_project(p, z);
        let q = cam.project(x).unwrap();
        let y = cam.back_project(q, z);
        for k in 0..3 {
            prop_assert!((x[k] - y[k]).abs() < 1e-9, "{x:?} vs {y:?}");
        }
        prop_assert!(cam.project([x[0], x[1], -z]).is_none());
    }

    /// The pose of any rectangle on any plane facing the camera is a proper rotation, its
    /// quaternion the same rotation with w ≥ 0, the closing axis orthogonal to the approach;
    /// seen from a base frame through two transforms in turn it is the pose seen through
    /// their product.
    #[test]
    fn poses_are_proper_rotations_and_compose(
        cam in camera(),
        z0 in 0.3..2.0f64,
        a in -0.4..0.4f64,
        b in -0.4..0.4f64,
        cx in 40.0..120.0f64,
        cy in 30.0..90.0f64,
        w in 8.0..50.0f64,
        h in 4.0..30.0f64,
        angle in -90.0..90.0f64,
        normal in any::<bool>(),
        t1 in rigid(),
        t2 in rigid(),
    ) {
        let depth = plane(&cam, z0, a, b);
        let map = DepthMap { width: W, height: H, metres: &depth };
        let rect = GraspRect::from_degrees(cx, cy, w, h, angle).unwrap();
        let approach = if normal { Approach::SurfaceNormal } else { Approach::OpticalAxis };
        let g = grasp_pose(&rect, &map, &cam, approach, None).unwrap();
        let r = g.camera.rotation;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                prop_assert!((dot - want).abs() < 1e-9, "columns {i}, {j}: {dot}");
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        prop_assert!((det - 1.0).abs() < 1e-9, "det {det}");
        let q = g.camera.quaternion;
        prop_assert!(q[3] >= 0.0);
        prop_assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-9);
        let back = from_quaternion(q);
        for i in 0..3 {
            for j in 0..3 {
                prop_assert!((back[i][j] - r[i][j]).abs() < 1e-9, "{back:?} vs {r:?}");
            }
        }
        // The approach faces into the scene (positive z in the camera frame).
        prop_assert!(r[2][2] > 0.0);
        let twice = g.camera.transformed(&t1).transformed(&t2);
        let once = g.camera.transformed(&compose(&t2, &t1));
        for k in 0..3 {
            prop_assert!((twice.position[k] - once.position[k]).abs() < 1e-9);
            for j in 0..3 {
                prop_assert!((twice.rotation[k][j] - once.rotation[k][j]).abs() < 1e-9);
            }
        }
    }
}
