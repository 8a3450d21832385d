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
//! ```
//!
//! Grasps are in the image's pixels, best first, in the convention of the predictions file
//! (`report::predictions`): centre `x, y`, opening width `w`, jaw size `h`, `angle_deg` the
//! opening edge's direction counter-clockwise from the image's x-axis as seen on screen.
//! Errors raise `r2grasp.R2graspError` with the message the command-line tools print.

use std::path::{Path, PathBuf};
use std::sync::{PoisonError, RwLock, RwLockReadGuard};

use detector::Which;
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
    Ok(d)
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

    /// Refuses a depth image for an rgb model, and its absence for a model that reads depth.
    fn check_depth_given(&self, given: bool) -> PyResult<()> {
        let input = self.get().input();
        match (input.uses_depth(), given) {
            (false, true) => Err(R2graspError::new_err(format!(
                "this model takes RGB input (data.input = {input}): pass no depth"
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
    ) -> PyResult<Bound<'py, PyList>> {
        if top == Some(0) {
            return Err(PyValueError::new_err(
                "top must be at least 1 (or None for all)",
            ));
        }
        check_depth_size(image, depth)?;
        let grasps = py
            .detach(|| self.get().detect_with_depth(image, depth))
            .map_err(to_py)?;
        let list = PyList::empty(py);
        for g in grasps.iter().take(top.unwrap_or(usize::MAX)) {
            list.append(grasp_dict(
                py,
                &PredictedGrasp::from_rect(&g.rect, g.score),
            )?)?;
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

    /// `detect(rgb, depth=None, top=1)`: grasps of one image, best first, as dicts with
    /// `x, y, w, h, angle_deg, score` in the image's pixels. `rgb`: uint8 (H, W, 3). `depth`:
    /// the image's depth in metres, float32 or float64 (H, W) (NaN or 0 = no reading), which a
    /// model of `input` rgd, rgbd or depth needs and an rgb model refuses. `top`: how many to
    /// return (1: the single-grasp answer; `None`: all after inclined NMS).
    #[pyo3(signature = (rgb, depth = None, top = Some(1)))]
    fn detect<'py>(
        &self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
        top: Option<usize>,
    ) -> PyResult<Bound<'py, PyList>> {
        let depth = depth.filter(|d| !d.is_none());
        self.check_depth_given(depth.is_some())?;
        if top == Some(0) {
            return Err(PyValueError::new_err(
                "top must be at least 1 (or None for all)",
            ));
        }
        let image = rgb_image(rgb)?;
        let depth = depth.map(depth_image).transpose()?;
        self.grasps(py, &image, depth.as_ref(), top)
    }

    /// `detect_file(path, depth=None, top=1)`: as `detect` on a PNG or JPEG file. A model that
    /// reads depth takes it from `depth` (a float32 TIFF in metres), by default the dataset's
    /// file beside the image (Cornell's `pcdNNNNd.tiff`, Jacquard's `N_ID_perfect_depth.tiff`).
    #[pyo3(signature = (path, depth = None, top = Some(1)))]
    fn detect_file<'py>(
        &self,
        py: Python<'py>,
        path: PathBuf,
        depth: Option<PathBuf>,
        top: Option<usize>,
    ) -> PyResult<Bound<'py, PyList>> {
        // A depth model reads the file beside the image unless one is given.
        let depth = match depth {
            None if self.get().input().uses_depth() => {
                Some(detector::input::depth_beside(&path).map_err(to_py)?)
            }
            given => given,
        };
        self.check_depth_given(depth.is_some())?;
        let depth = depth
            .map(|f| py.detach(|| cornell_data::load_depth(&f)))
            .transpose()
            .map_err(|e| to_py(e.into()))?;
        let image = py
            .detach(|| cornell_data::load_rgb(&path))
            .map_err(|e| to_py(e.into()))?;
        self.grasps(py, &image, depth.as_ref(), top)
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
        self.check_depth_given(depth.is_some())?;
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

/// `read_depth(path)`: a float32 TIFF depth image (metres; Cornell's `pcdNNNNd.tiff`,
/// Jacquard's `N_ID_perfect_depth.tiff`) as a float32 array of shape (H, W), as the
/// command-line tools read it.
#[pyfunction]
fn read_depth(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, numpy::PyArray2<f32>>> {
    let d = py
        .detach(|| cornell_data::load_depth(&path))
        .map_err(|e| to_py(e.into()))?;
    numpy::PyArray1::from_vec(py, d.data).reshape([d.height as usize, d.width as usize])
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
    m.add_function(wrap_pyfunction!(score_predictions, m)?)?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add_function(wrap_pyfunction!(read_depth, m)?)?;
    m.add_function(wrap_pyfunction!(prepare_depth, m)?)?;
    // `r2grasp.score(...)` as the issue and README name it.
    m.add("score", m.getattr("score_predictions")?)?;
    Ok(())
}
