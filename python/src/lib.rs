//! The `r2grasp` Python module: a trained r2grasp network as `r2grasp.Detector`, with every
//! call going straight to the Rust [`detector::Detector`] (no Python code in the hot path; the
//! interpreter lock is released while the network runs).
//!
//! ```python
//! import numpy as np, r2grasp
//! det = r2grasp.Detector("runs/my-run")          # a run directory or a .ckpt file
//! grasps = det.detect(rgb, top=5)                # rgb: uint8 array of shape (H, W, 3)
//! # a model of data.input rgd / rgbd / depth also takes depth=, float32 (H, W) in metres
//! # [{"x": 312.4, "y": 240.1, "w": 58.2, "h": 21.0, "angle_deg": 31.5, "score": 0.97}, ...]
//! report = det.score(dataset="/data/cornell", split="object", fold=3)
//!
//! cam = r2grasp.Camera.from_realsense_json("d435.json")    # or from_ros_yaml, Camera(fx=...)
//! depth = r2grasp.read_depth("frame_depth.png", camera=cam)  # 16-bit mm -> metres, NaN holes
//! best = det.detect(rgb, depth=depth, camera=cam, gripper=r2grasp.Gripper(0.085, 0.02, 0.04))[0]
//! best["pose"]["position_m"], best["width_m"]                # metres, camera frame
//! ```
//!
//! Grasps are in the image's pixels, best first, in the convention of the predictions file
//! (`report::predictions`): centre `x, y`, opening width `w`, jaw size `h`, `angle_deg` the
//! opening edge's direction counter-clockwise from the image's x-axis as seen on screen.
//! Errors raise `r2grasp.R2graspError` with the message the command-line tools print.

use std::path::{Path, PathBuf};
use std::sync::{PoisonError, RwLock, RwLockReadGuard};

use cornell_data::camera_file::CameraFormat;
use detector::{PoseOptions, Which};
use grasp_geom::{Approach, Camera, Distortion, Gripper};
use image::RgbImage;
use numpy::{PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use report::predictions::{PredictedGrasp, Predictions};
use report::runner::{EvalImages, evaluate};
use report::score::{Protocol, Scope, score};

pyo3::create_exception!(
    r2grasp,
    R2graspError,
    PyException,
    "An error of r2grasp (a missing or damaged checkpoint, a bad dataset, an image too small), with the message the command-line tools print."
);

/// The message `eval` and `train` print after `error: `: the causes joined by `: `.
fn message(e: &anyhow::Error) -> String {
    e.chain()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(": ")
}

fn to_py(e: anyhow::Error) -> PyErr {
    R2graspError::new_err(message(&e))
}

/// A serde value as the Python object `json.loads` makes of it.
fn json_to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| R2graspError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

fn grasp_dict<'py>(py: Python<'py>, g: &PredictedGrasp) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", g.x)?;
    d.set_item("y", g.y)?;
    d.set_item("w", g.w)?;
    d.set_item("h", g.h)?;
    d.set_item("angle_deg", g.angle_deg)?;
    d.set_item("score", g.score)?;
    if !g.metric.is_empty() {
        d.update(json_to_py(py, &g.metric)?.cast::<pyo3::types::PyMapping>()?)?;
    }
    Ok(d)
}

/// A camera: pinhole intrinsics, depth unit, optional distortion and extrinsics.
///
/// `Camera(fx, fy, cx, cy, width, height, depth_unit=1.0, distortion=None, extrinsics=None)`:
/// `cx`, `cy` in OpenCV's pixel coordinates (as calibration tools write them), `depth_unit`
/// metres per depth unit (0.001 for 16-bit millimetre images), `distortion` the plumb_bob
/// `[k1, k2, p1, p2, k3]`, `extrinsics` the 4x4 camera-to-base transform (rows). Or read one:
/// `Camera.from_ros_yaml(path)`, `Camera.from_realsense_json(path)`, `Camera.from_toml(path)`,
/// `Camera.read(path)` (by extension).
#[pyclass(module = "r2grasp", name = "Camera", frozen)]
#[derive(Clone)]
struct PyCamera {
    inner: Camera,
}

fn read_camera_file(path: &Path, format: Option<CameraFormat>) -> PyResult<PyCamera> {
    let camera = match format {
        Some(f) => cornell_data::camera_file::read_camera_as(path, f),
        None => cornell_data::camera_file::read_camera(path),
    }
    .map_err(|e| to_py(e.into()))?;
    Ok(PyCamera { inner: camera })
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, depth_unit = 1.0, distortion = None, extrinsics = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
        depth_unit: f64,
        distortion: Option<[f64; 5]>,
        extrinsics: Option<[[f64; 4]; 4]>,
    ) -> PyResult<Self> {
        let camera = Camera {
            depth_unit,
            distortion: distortion.map(|[k1, k2, p1, p2, k3]| Distortion { k1, k2, p1, p2, k3 }),
            extrinsics,
            ..Camera::pinhole(fx, fy, cx, cy, width, height)
        };
        camera
            .validate()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyCamera { inner: camera })
    }

    /// A ROS `CameraInfo` YAML file (what `camera_calibration` writes).
    #[staticmethod]
    fn from_ros_yaml(path: PathBuf) -> PyResult<Self> {
        read_camera_file(&path, Some(CameraFormat::RosYaml))
    }

    /// The RealSense SDK's stream intrinsics as JSON (`fx fy ppx ppy width height model
    /// coeffs`, optional `depth_scale`; depth unit 0.001 by default).
    #[staticmethod]
    fn from_realsense_json(path: PathBuf) -> PyResult<Self> {
        read_camera_file(&path, Some(CameraFormat::RealSenseJson))
    }

    /// r2grasp's camera TOML (`fx fy cx cy width height depth_unit`, optional `distortion`,
    /// `extrinsics`).
    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Self> {
        read_camera_file(&path, Some(CameraFormat::Toml))
    }

    /// Any of the three, by the file's extension (`.yaml`/`.yml`, `.json`, `.toml`).
    #[staticmethod]
    fn read(path: PathBuf) -> PyResult<Self> {
        read_camera_file(&path, None)
    }

    /// The same lens for a stream resized to `width` x `height`.
    fn scaled(&self, width: u32, height: u32) -> Self {
        PyCamera {
            inner: self.inner.scaled(width, height),
        }
    }

    #[getter]
    fn fx(&self) -> f64 {
        self.inner.intrinsics.fx
    }
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.intrinsics.fy
    }
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.intrinsics.cx
    }
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.intrinsics.cy
    }
    #[getter]
    fn width(&self) -> u32 {
        self.inner.intrinsics.width
    }
    #[getter]
    fn height(&self) -> u32 {
        self.inner.intrinsics.height
    }
    #[getter]
    fn depth_unit(&self) -> f64 {
        self.inner.depth_unit
    }
    /// `[k1, k2, p1, p2, k3]`, or None.
    #[getter]
    fn distortion(&self) -> Option<[f64; 5]> {
        self.inner
            .distortion
            .map(|d| [d.k1, d.k2, d.p1, d.p2, d.k3])
    }
    /// The 4x4 camera-to-base transform (rows), or None.
    #[getter]
    fn extrinsics(&self) -> Option<[[f64; 4]; 4]> {
        self.inner.extrinsics
    }

    fn __repr__(&self) -> String {
        let i = &self.inner.intrinsics;
        format!(
            "Camera(fx={}, fy={}, cx={}, cy={}, width={}, height={}, depth_unit={}{}{})",
            i.fx,
            i.fy,
            i.cx,
            i.cy,
            i.width,
            i.height,
            self.inner.depth_unit,
            if self.inner.distortion.is_some() {
                ", distortion=[...]"
            } else {
                ""
            },
            if self.inner.extrinsics.is_some() {
                ", extrinsics=[...]"
            } else {
                ""
            },
        )
    }
}

/// A parallel-jaw gripper in metres: `Gripper(max_opening, jaw_width, finger_depth)`, or
/// `Gripper.read(path)` (a TOML of those three keys).
#[pyclass(module = "r2grasp", name = "Gripper", frozen)]
#[derive(Clone)]
struct PyGripper {
    inner: Gripper,
}

#[pymethods]
impl PyGripper {
    #[new]
    fn new(max_opening: f64, jaw_width: f64, finger_depth: f64) -> PyResult<Self> {
        let g = Gripper {
            max_opening,
            jaw_width,
            finger_depth,
        };
        g.validate().map_err(|(key, v)| {
            PyValueError::new_err(format!(
                "{key} must be finite and positive (metres), got {v}"
            ))
        })?;
        Ok(PyGripper { inner: g })
    }

    /// A gripper TOML file.
    #[staticmethod]
    fn read(path: PathBuf) -> PyResult<Self> {
        let g = cornell_data::camera_file::read_gripper(&path).map_err(|e| to_py(e.into()))?;
        Ok(PyGripper { inner: g })
    }

    #[getter]
    fn max_opening(&self) -> f64 {
        self.inner.max_opening
    }
    #[getter]
    fn jaw_width(&self) -> f64 {
        self.inner.jaw_width
    }
    #[getter]
    fn finger_depth(&self) -> f64 {
        self.inner.finger_depth
    }

    fn __repr__(&self) -> String {
        let g = &self.inner;
        format!(
            "Gripper(max_opening={}, jaw_width={}, finger_depth={})",
            g.max_opening, g.jaw_width, g.finger_depth
        )
    }
}

/// The pose options of `camera=`, `gripper=`, `normal=`, `only_fitting=`.
fn pose_options(
    camera: Option<&PyCamera>,
    gripper: Option<&PyGripper>,
    normal: bool,
    only_fitting: bool,
) -> PyResult<Option<PoseOptions>> {
    let Some(camera) = camera else {
        if gripper.is_some() || normal || only_fitting {
            return Err(PyValueError::new_err(
                "gripper=, normal= and only_fitting= need camera= (poses come from a camera and depth)",
            ));
        }
        return Ok(None);
    };
    if only_fitting && gripper.is_none() {
        return Err(PyValueError::new_err("only_fitting=True needs gripper="));
    }
    Ok(Some(PoseOptions {
        camera: camera.inner,
        gripper: gripper.map(|g| g.inner),
        approach: if normal {
            Approach::SurfaceNormal
        } else {
            Approach::OpticalAxis
        },
        only_fitting,
    }))
}

/// An RGB image from a numpy array of shape (H, W, 3) and dtype uint8 (any strides).
fn rgb_image(obj: &Bound<'_, PyAny>) -> PyResult<RgbImage> {
    let Ok(arr) = obj.extract::<PyReadonlyArray3<'_, u8>>() else {
        let what = match (obj.getattr("dtype"), obj.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("an array of dtype {d} and shape {s}"),
            _ => format!("a {}", obj.get_type().name()?),
        };
        return Err(PyTypeError::new_err(format!(
            "rgb must be a numpy uint8 array of shape (H, W, 3), got {what}"
        )));
    };
    let shape = arr.shape();
    let (h, w, c) = (shape[0], shape[1], shape[2]);
    if c != 3 || h == 0 || w == 0 {
        return Err(PyValueError::new_err(format!(
            "rgb must have shape (H, W, 3) with H, W > 0, got ({h}, {w}, {c})"
        )));
    }
    let (Ok(wu), Ok(hu)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(PyValueError::new_err(format!(
            "rgb is too large: ({h}, {w}, 3)"
        )));
    };
    // Row-major bytes: a C-contiguous array as it is, any other (Fortran order, views with
    // strides) read in logical order.
    let bytes: Vec<u8> = match arr.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => arr.as_array().iter().copied().collect(),
    };
    RgbImage::from_raw(wu, hu, bytes)
        .ok_or_else(|| PyValueError::new_err("rgb: the array's size does not match its shape"))
}

/// A depth image (metres) from a numpy array of shape (H, W), float32 or float64 (any
/// strides; float64 is rounded to float32, what the depth files hold). NaN and 0 are holes.
fn depth_image(obj: &Bound<'_, PyAny>) -> PyResult<cornell_data::DepthImage> {
    let (data, h, w): (Vec<f32>, usize, usize) = if let Ok(arr) =
        obj.extract::<PyReadonlyArray2<'_, f32>>()
    {
        let (h, w) = (arr.shape()[0], arr.shape()[1]);
        (arr.as_array().iter().copied().collect(), h, w)
    } else if let Ok(arr) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        let (h, w) = (arr.shape()[0], arr.shape()[1]);
        (arr.as_array().iter().map(|&v| v as f32).collect(), h, w)
    } else {
        let what = match (obj.getattr("dtype"), obj.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("an array of dtype {d} and shape {s}"),
            _ => format!("a {}", obj.get_type().name()?),
        };
        return Err(PyTypeError::new_err(format!(
            "depth must be a numpy float32 or float64 array of shape (H, W) in metres, got {what}"
        )));
    };
    let (Ok(width), Ok(height)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(PyValueError::new_err(format!(
            "depth is too large: ({h}, {w})"
        )));
    };
    Ok(cornell_data::DepthImage {
        width,
        height,
        data,
    })
}

/// A depth image of another size than its colour image: a ValueError naming both shapes.
fn check_depth_size(image: &RgbImage, depth: Option<&cornell_data::DepthImage>) -> PyResult<()> {
    match depth {
        Some(d) if (d.width, d.height) != image.dimensions() => {
            Err(PyValueError::new_err(format!(
                "depth has shape ({}, {}), rgb ({}, {}, 3): pass the image's own depth",
                d.height,
                d.width,
                image.height(),
                image.width()
            )))
        }
        _ => Ok(()),
    }
}

/// A trained grasp detector: the network of an r2grasp checkpoint with its test transform.
///
/// `Detector(path, device=None, last=False)`: `path` is a run directory (its best.ckpt, else
/// last.ckpt; `last=True` takes last.ckpt) or a .ckpt file; `device` a backend name
/// (`"flex"`, the default, or one this build has).
#[pyclass(module = "r2grasp", name = "Detector", frozen)]
struct PyDetector {
    /// Read-locked by every call (detections from several threads run at once), written only
    /// by the `inclined_nms` setter. Boxed: the network holds 64-byte-aligned data, and
    /// Python allocates a class's object with less alignment than that (PyO3 placed it
    /// misaligned, which debug builds catch).
    inner: Box<RwLock<detector::Detector>>,
}

impl PyDetector {
    fn get(&self) -> RwLockReadGuard<'_, detector::Detector> {
        self.inner.read().unwrap_or_else(PoisonError::into_inner)
    }

    /// Refuses a depth image for an rgb model (unless poses are asked for), and its absence
    /// for a model that reads depth or for poses.
    fn check_depth_given(&self, given: bool, poses: bool) -> PyResult<()> {
        let input = self.get().input();
        if poses && !given {
            return Err(PyValueError::new_err(
                "camera= gives poses from the image's depth: pass depth= too",
            ));
        }
        match (input.uses_depth(), given) {
            (false, true) if !poses => Err(R2graspError::new_err(format!(
                "this model takes RGB input (data.input = {input}): pass no depth (or camera=, \
                 for poses in metres)"
            ))),
            (true, false) => Err(R2graspError::new_err(format!(
                "this model reads data.input = \"{input}\": pass the image's depth too \
                 (depth=, a float32 (H, W) array in metres)"
            ))),
            _ => Ok(()),
        }
    }

    /// The end `detect` and `detect_file` share: `top` checked, the depth's size checked
    /// against the image's, the network run without the interpreter lock, the best `top`
    /// grasps as dicts.
    fn grasps<'py>(
        &self,
        py: Python<'py>,
        image: &RgbImage,
        depth: Option<&cornell_data::DepthImage>,
        top: Option<usize>,
        pose: Option<&PoseOptions>,
    ) -> PyResult<Bound<'py, PyList>> {
        if top == Some(0) {
            return Err(PyValueError::new_err(
                "top must be at least 1 (or None for all)",
            ));
        }
        check_depth_size(image, depth)?;
        let found: Vec<PredictedGrasp> = match (pose, depth) {
            (Some(opts), Some(depth)) => {
                opts.camera
                    .check_size(image.width(), image.height())
                    .map_err(|e| PyValueError::new_err(e.to_string()))?;
                py.detach(|| self.get().detect_posed(image, depth, opts))
                    .map_err(to_py)?
                    .iter()
                    .map(|p| {
                        PredictedGrasp::from_rect(&p.grasp.rect, p.grasp.score)
                            .with_metric(p.fields())
                    })
                    .collect()
            }
            _ => py
                .detach(|| self.get().detect_with_depth(image, depth))
                .map_err(to_py)?
                .iter()
                .map(|g| PredictedGrasp::from_rect(&g.rect, g.score))
                .collect(),
        };
        let list = PyList::empty(py);
        for g in found.iter().take(top.unwrap_or(usize::MAX)) {
            list.append(grasp_dict(py, g)?)?;
        }
        Ok(list)
    }
}

#[pymethods]
impl PyDetector {
    #[new]
    #[pyo3(signature = (path, device = None, last = false))]
    fn new(py: Python<'_>, path: PathBuf, device: Option<String>, last: bool) -> PyResult<Self> {
        let which = Which::last_if(last);
        let d = py
            .detach(|| detector::Detector::load(&path, which, device.as_deref()))
            .map_err(to_py)?;
        Ok(PyDetector {
            inner: Box::new(RwLock::new(d)),
        })
    }

    /// `detect(rgb, depth=None, top=1, camera=None, gripper=None, normal=False,
    /// only_fitting=False)`: grasps of one image, best first, as dicts with `x, y, w, h,
    /// angle_deg, score` in the image's pixels. `rgb`: uint8 (H, W, 3). `depth`: the image's
    /// depth in metres, float32 or float64 (H, W) (NaN or 0 = no reading), which a model of
    /// `input` rgd, rgbd or depth needs and an rgb model refuses without a camera. `top`: how
    /// many to return (1: the single-grasp answer; `None`: all after inclined NMS).
    ///
    /// With `camera` (an `r2grasp.Camera` of the image's size) and `depth`, each grasp also
    /// has its pose in metres: `pose` (`position_m`, `quaternion_xyzw`, `rotation`),
    /// `base_pose` with extrinsics, `width_m`, `jaw_m`, `depth_m`, `depth_readings`,
    /// `fits_gripper` with `gripper`, or `no_pose` with the reason. `normal=True`: the approach
    /// against the fitted surface normal, not the optical axis. `only_fitting=True`: the grasps
    /// too wide for the gripper are dropped before the top ones are taken.
    #[pyo3(signature = (rgb, depth = None, top = Some(1), camera = None, gripper = None, normal = false, only_fitting = false))]
    #[allow(clippy::too_many_arguments)]
    fn detect<'py>(
        &self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
        top: Option<usize>,
        camera: Option<PyRef<'py, PyCamera>>,
        gripper: Option<PyRef<'py, PyGripper>>,
        normal: bool,
        only_fitting: bool,
    ) -> PyResult<Bound<'py, PyList>> {
        let pose = pose_options(camera.as_deref(), gripper.as_deref(), normal, only_fitting)?;
        let depth = depth.filter(|d| !d.is_none());
        self.check_depth_given(depth.is_some(), pose.is_some())?;
        if top == Some(0) {
            return Err(PyValueError::new_err(
                "top must be at least 1 (or None for all)",
            ));
        }
        let image = rgb_image(rgb)?;
        let depth = depth.map(depth_image).transpose()?;
        self.grasps(py, &image, depth.as_ref(), top, pose.as_ref())
    }

    /// `detect_file(path, depth=None, top=1, camera=None, gripper=None, normal=False,
    /// only_fitting=False)`: as `detect` on a PNG or JPEG file. A model that reads depth, and
    /// `camera=`, take it from `depth` (a depth file: float32 TIFF in metres; with a camera
    /// also 16-bit PNG/TIFF and `.npy`, see `read_depth`), by default the dataset's file beside
    /// the image (Cornell's `pcdNNNNd.tiff`, Jacquard's `N_ID_perfect_depth.tiff`).
    #[pyo3(signature = (path, depth = None, top = Some(1), camera = None, gripper = None, normal = false, only_fitting = false))]
    #[allow(clippy::too_many_arguments)]
    fn detect_file<'py>(
        &self,
        py: Python<'py>,
        path: PathBuf,
        depth: Option<PathBuf>,
        top: Option<usize>,
        camera: Option<PyRef<'py, PyCamera>>,
        gripper: Option<PyRef<'py, PyGripper>>,
        normal: bool,
        only_fitting: bool,
    ) -> PyResult<Bound<'py, PyList>> {
        let pose = pose_options(camera.as_deref(), gripper.as_deref(), normal, only_fitting)?;
        // A depth model, and poses, read the file beside the image unless one is given.
        let depth = match depth {
            None if self.get().input().uses_depth() || pose.is_some() => {
                Some(detector::input::depth_beside(&path).map_err(to_py)?)
            }
            given => given,
        };
        self.check_depth_given(depth.is_some(), pose.is_some())?;
        let unit = pose.as_ref().map(|p| p.camera.depth_unit);
        let depth = depth
            .map(|f| {
                py.detach(|| match unit {
                    Some(u) => cornell_data::depth_file::read_depth(&f, u),
                    None => cornell_data::load_depth(&f),
                })
            })
            .transpose()
            .map_err(|e| to_py(e.into()))?;
        let image = py
            .detach(|| cornell_data::load_rgb(&path))
            .map_err(|e| to_py(e.into()))?;
        self.grasps(py, &image, depth.as_ref(), top, pose.as_ref())
    }

    /// `network_input(rgb, depth=None)`: what the network reads for this image, as `detect`
    /// would run it: a float32 array of shape (C, S, S), the test transform's output with the
    /// colour ImageNet-normalised and the depth prepared (holes filled, standardised), in the
    /// order of `input` (`rgb`: R, G, B; `rgd`: R, G, depth as blue; `rgbd`: R, G, B, depth;
    /// `depth`: depth).
    #[pyo3(signature = (rgb, depth = None))]
    fn network_input<'py>(
        &self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        let depth = depth.filter(|d| !d.is_none());
        self.check_depth_given(depth.is_some(), false)?;
        let image = rgb_image(rgb)?;
        let depth = depth.map(depth_image).transpose()?;
        check_depth_size(&image, depth.as_ref())?;
        let (data, [_, c, h, w]) = py
            .detach(|| -> anyhow::Result<_> {
                let (x, _) = self.get().network_input(&image, depth.as_ref())?;
                let dims = x.dims();
                let data = x
                    .into_data()
                    .try_into_vec::<f32>()
                    .map_err(|e| anyhow::anyhow!("{e:?}"))?;
                Ok((data, dims))
            })
            .map_err(to_py)?;
        numpy::PyArray1::from_vec(py, data).reshape([c, h, w])
    }

    /// `score(dataset=None, split=None, fold=None, all=False, angle_deg=30.0, iou=0.25)`:
    /// the network on a Cornell dataset's fold test images (default: the fold it was trained
    /// for, on its own dataset) or on all of them, scored with the rectangle metric (top-1,
    /// angle strictly within `angle_deg`, Jaccard strictly above `iou`). Returns the report
    /// `eval run` writes as results.json (`accuracy`, `correct`, `total`, `images`, …) plus
    /// `scope`.
    #[pyo3(signature = (dataset = None, split = None, fold = None, all = false, angle_deg = 30.0, iou = 0.25))]
    #[allow(clippy::too_many_arguments)]
    fn score<'py>(
        &self,
        py: Python<'py>,
        dataset: Option<PathBuf>,
        split: Option<String>,
        fold: Option<usize>,
        all: bool,
        angle_deg: f64,
        iou: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut cfg = self.get().config().clone();
        if let Some(d) = dataset {
            cfg.data.dataset = d.display().to_string();
        }
        if let Some(s) = split {
            cfg.data.split = s
                .parse()
                .map_err(|e: cornell_data::DataError| PyValueError::new_err(e.to_string()))?;
        }
        if let Some(f) = fold {
            cfg.data.fold = f;
        }
        let which = if all {
            EvalImages::All
        } else {
            EvalImages::FoldTest
        };
        let protocol = Protocol::with_thresholds(angle_deg, iou);
        let e = py
            .detach(|| {
                cfg.validate()?;
                evaluate(&self.get(), &cfg, which, &protocol, 0)
            })
            .map_err(to_py)?;
        let report = json_to_py(py, &e.report)?;
        report.set_item("scope", e.scope)?;
        Ok(report)
    }

    /// `export(path)`: the weights as safetensors with the PyTorch peer's key names (as
    /// `eval export`); returns the number of tensors.
    fn export(&self, py: Python<'_>, path: PathBuf) -> PyResult<usize> {
        py.detach(|| detector::export::export_safetensors(&self.get(), &path))
            .map_err(to_py)
    }

    /// What the network reads (`data.input`): `"rgb"`, `"rgd"`, `"rgbd"` or `"depth"`.
    #[getter]
    fn input(&self) -> String {
        self.get().input().to_string()
    }

    /// The backend the network runs on (`"flex"`, …).
    #[getter]
    fn backend(&self) -> &'static str {
        self.get().backend().name()
    }

    /// The checkpoint file the weights came from.
    #[getter]
    fn source(&self) -> Option<String> {
        self.get().source().map(|p| p.display().to_string())
    }

    /// The epoch the checkpoint was written in (0-based; the one training would continue in).
    #[getter]
    fn epoch(&self) -> Option<usize> {
        self.get().progress().map(|p| p.epoch)
    }

    /// Training steps done when the checkpoint was written.
    #[getter]
    fn global_step(&self) -> Option<usize> {
        self.get().progress().map(|p| p.global_step)
    }

    /// The run config the network was trained with, as a dict of its sections.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, self.get().config())
    }

    /// Whether inclined NMS runs on the final rectangles (settable: the Table 1 ablation).
    #[getter]
    fn inclined_nms(&self) -> bool {
        self.get().inclined_nms()
    }

    #[setter]
    fn set_inclined_nms(&self, on: bool) {
        self.inner
            .write()
            .unwrap_or_else(PoisonError::into_inner)
            .set_inclined_nms(on);
    }

    fn __repr__(&self) -> String {
        let d = self.get();
        format!(
            "Detector({}, backend={}, backbone={})",
            d.source()
                .map_or_else(|| "in memory".into(), |p| p.display().to_string()),
            d.backend(),
            d.config().model.net.backbone.depth.torchvision_name()
        )
    }
}

/// `score(predictions, dataset=None, split="image", fold=None, seed=0, angle_deg=30.0,
/// iou=0.25)`: a predictions file (the format `eval detect --images` and `eval run` write)
/// scored against a Cornell or Jacquard dataset (default: the embedded one), over all its images or one
/// fold's test images; returns the report as a dict.
#[pyfunction]
#[pyo3(signature = (predictions, dataset = None, split = "image", fold = None, seed = 0, angle_deg = 30.0, iou = 0.25))]
#[allow(clippy::too_many_arguments)]
fn score_predictions<'py>(
    py: Python<'py>,
    predictions: PathBuf,
    dataset: Option<PathBuf>,
    split: &str,
    fold: Option<usize>,
    seed: u64,
    angle_deg: f64,
    iou: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let split: cornell_data::split::SplitKind = split
        .parse()
        .map_err(|e: cornell_data::DataError| PyValueError::new_err(e.to_string()))?;
    let report = py
        .detach(|| -> anyhow::Result<_> {
            let dir = dataset.unwrap_or_else(cornell_data::embedded_dataset_dir);
            let ds = cornell_data::GraspDataset::open(&dir, &Default::default())?;
            let preds = Predictions::read(&predictions)?;
            let scope = match fold {
                None => Scope::All,
                Some(f) => Scope::fold(&ds, split, f, seed)?,
            };
            let protocol = Protocol::with_thresholds(angle_deg, iou);
            Ok(score(
                &ds,
                &scope,
                &preds,
                &predictions.display().to_string(),
                &protocol,
            )?)
        })
        .map_err(to_py)?;
    json_to_py(py, &report)
}

/// `tune_for_inference()`: the process settings `eval` makes for a program that detects and
/// trains nothing (`detector::tune_for_inference`): glibc keeps freed buffers for the next
/// image, and the Winograd convolutions keep their transformed weights (up to 256 MiB; about
/// 200 MB for ResNet-50) — 0.1 s less per 512 px image on 2 cores, the same grasps. Call it
/// once, before the first detection. Returns whether the allocator setting took (false where
/// the allocator is not glibc's).
#[pyfunction]
fn tune_for_inference() -> bool {
    detector::tune_for_inference()
}

/// `read_image(path)`: a PNG or JPEG file as a uint8 array of shape (H, W, 3), decoded as
/// the command-line tools decode it.
#[pyfunction]
fn read_image(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, numpy::PyArray3<u8>>> {
    let image = py
        .detach(|| cornell_data::load_rgb(&path))
        .map_err(|e| to_py(e.into()))?;
    let (w, h) = image.dimensions();
    numpy::PyArray1::from_vec(py, image.into_raw()).reshape([h as usize, w as usize, 3])
}

/// `read_depth(path, depth_unit=None, camera=None)`: a depth file in metres as a float32
/// array of shape (H, W), missing readings (0, NaN, infinity) as NaN: a float32 TIFF (metres;
/// Cornell's `pcdNNNNd.tiff`, Jacquard's `N_ID_perfect_depth.tiff`), a 16-bit PNG or TIFF
/// (units, times `depth_unit` or the camera's: 0.001 for the millimetres RealSense, Kinect and
/// Asus write), or a NumPy `.npy` (`<f4` metres, `<u2` units). An integer file without a unit
/// is refused.
#[pyfunction]
#[pyo3(signature = (path, depth_unit = None, camera = None))]
fn read_depth<'py>(
    py: Python<'py>,
    path: PathBuf,
    depth_unit: Option<f64>,
    camera: Option<PyRef<'py, PyCamera>>,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let unit = match (depth_unit, camera.as_deref()) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "pass depth_unit= or camera=, not both",
            ));
        }
        (Some(u), None) => Some(u),
        (None, Some(c)) => Some(c.inner.depth_unit),
        (None, None) => None,
    };
    let d = py
        .detach(|| -> anyhow::Result<cornell_data::DepthImage> {
            use cornell_data::depth_file::{Stored, read_depth_stored};
            let (d, stored) = read_depth_stored(&path, unit.unwrap_or(1.0))?;
            if unit.is_none() && stored == Stored::Units {
                anyhow::bail!(
                    "{}: the file holds integer depth units: pass depth_unit= (metres per unit, \
                     0.001 for millimetres) or camera=",
                    path.display()
                );
            }
            Ok(d)
        })
        .map_err(to_py)?;
    numpy::PyArray1::from_vec(py, d.data).reshape([d.height as usize, d.width as usize])
}

/// `pose(grasp, depth, camera, gripper=None, normal=False)`: the metric pose of one grasp
/// rectangle (a dict with `x, y, w, h, angle_deg` in the image's pixels, as `detect` returns
/// or a label), from `depth` (metres, float32/float64 (H, W), NaN or 0 = no reading) and the
/// camera of that image: the pose fields `detect(..., camera=)` adds (`pose`, `width_m`, …,
/// or `no_pose` with the reason).
#[pyfunction]
#[pyo3(signature = (grasp, depth, camera, gripper = None, normal = false))]
fn pose<'py>(
    py: Python<'py>,
    grasp: &Bound<'py, PyAny>,
    depth: &Bound<'py, PyAny>,
    camera: PyRef<'py, PyCamera>,
    gripper: Option<PyRef<'py, PyGripper>>,
    normal: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let field = |k: &str| -> PyResult<f64> {
        grasp
            .get_item(k)
            .map_err(|_| {
                PyValueError::new_err(format!("grasp has no `{k}` (x, y, w, h, angle_deg)"))
            })?
            .extract::<f64>()
    };
    let rect = grasp_geom::GraspRect::from_degrees(
        field("x")?,
        field("y")?,
        field("w")?,
        field("h")?,
        field("angle_deg")?,
    )
    .map_err(|e| PyValueError::new_err(format!("grasp: {e}")))?;
    let d = depth_image(depth)?;
    let cam = &camera.inner;
    if (d.width, d.height) != (cam.intrinsics.width, cam.intrinsics.height) {
        return Err(PyValueError::new_err(format!(
            "depth has shape ({}, {}), the camera is {}x{}: pass the camera's own depth",
            d.height, d.width, cam.intrinsics.width, cam.intrinsics.height
        )));
    }
    let map = grasp_geom::DepthMap {
        width: d.width,
        height: d.height,
        metres: &d.data,
    };
    let approach = if normal {
        Approach::SurfaceNormal
    } else {
        Approach::OpticalAxis
    };
    let result = grasp_geom::grasp_pose(
        &rect,
        &map,
        cam,
        approach,
        gripper.as_deref().map(|g| &g.inner),
    );
    json_to_py(py, &cornell_data::pose_json::PoseFields::of(&result))
}

/// `prepare_depth(depth)`: a raw depth image (metres, float32 or float64 of shape (H, W); NaN,
/// 0 or negative = no reading) as depth networks read it, before the test transform: holes
/// filled layer by layer with the mean of their known neighbours, then standardised over the
/// image and clipped to ±4 (float32, same shape).
#[pyfunction]
fn prepare_depth<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let raw = depth_image(depth)?;
    let d = py
        .detach(|| cornell_data::depth::prepare_depth(&raw, Path::new("depth")))
        .map_err(|e| to_py(e.into()))?;
    numpy::PyArray1::from_vec(py, d.data).reshape([d.height as usize, d.width as usize])
}

/// r2grasp: grasp detection with R2CNN, models trained by the r2grasp command-line tools.
#[pymodule]
fn r2grasp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("R2graspError", m.py().get_type::<R2graspError>())?;
    m.add_class::<PyDetector>()?;
    m.add_class::<PyCamera>()?;
    m.add_class::<PyGripper>()?;
    m.add_function(wrap_pyfunction!(pose, m)?)?;
    m.add_function(wrap_pyfunction!(score_predictions, m)?)?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add_function(wrap_pyfunction!(tune_for_inference, m)?)?;
    m.add_function(wrap_pyfunction!(read_depth, m)?)?;
    m.add_function(wrap_pyfunction!(prepare_depth, m)?)?;
    // `r2grasp.score(...)` as the issue and README name it.
    m.add("score", m.getattr("score_predictions")?)?;
    Ok(())
}
