"""r2grasp: grasp detection with R2CNN (Jiang et al.), running models trained by r2grasp.

Grasps are dicts ``{"x", "y", "w", "h", "angle_deg", "score"}`` in the image's pixels, best
first: centre ``x, y``; ``w`` the opening width (the gripper's stroke), ``h`` the jaw size;
``angle_deg`` the direction of the opening edge, counter-clockwise from the image's x-axis as
seen on screen (y points down), modulo 180 degrees. ``score`` is p(grasp).
"""

from os import PathLike
from typing import Any, Optional, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

class R2graspError(Exception):
    """A missing or damaged checkpoint, a bad dataset or predictions file, an image too small
    for the model's crop: the message the command-line tools print."""

class Pose(TypedDict):
    position_m: list[float]
    quaternion_xyzw: list[float]
    rotation: list[list[float]]

class Grasp(TypedDict, total=False):
    x: float
    y: float
    w: float
    h: float
    angle_deg: float
    score: float
    # With camera= (docs/metric-grasps.md): the pose in metres, or why there is none.
    pose: Pose
    base_pose: Pose
    width_m: float
    jaw_m: float
    depth_m: float
    depth_readings: int
    fits_gripper: bool
    no_pose: str

_Path = Union[str, "PathLike[str]"]

class Camera:
    """A calibrated camera: pinhole intrinsics (``cx``, ``cy`` in OpenCV's pixel coordinates),
    ``depth_unit`` (metres per depth unit: 0.001 for 16-bit millimetre images, 1 for float
    metres), optional plumb_bob ``distortion`` ``[k1, k2, p1, p2, k3]`` and ``extrinsics`` (the
    4x4 camera-to-base transform, rows)."""

    def __init__(
        self,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        depth_unit: float = 1.0,
        distortion: Optional[list[float]] = None,
        extrinsics: Optional[list[list[float]]] = None,
    ) -> None: ...
    @staticmethod
    def from_ros_yaml(path: _Path) -> "Camera":
        """A ROS ``CameraInfo`` YAML file (what ``camera_calibration`` writes)."""
    @staticmethod
    def from_realsense_json(path: _Path) -> "Camera":
        """The RealSense SDK's stream intrinsics as JSON (depth unit 0.001 unless
        ``depth_scale`` is given)."""
    @staticmethod
    def from_toml(path: _Path) -> "Camera":
        """r2grasp's camera TOML."""
    @staticmethod
    def read(path: _Path) -> "Camera":
        """Any of the three, by extension (``.yaml``/``.yml``, ``.json``, ``.toml``)."""
    def scaled(self, width: int, height: int) -> "Camera":
        """The same lens for a stream resized to ``width`` x ``height``."""
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_unit: float
    distortion: Optional[list[float]]
    extrinsics: Optional[list[list[float]]]

class Gripper:
    """A parallel-jaw gripper in metres."""

    def __init__(self, max_opening: float, jaw_width: float, finger_depth: float) -> None: ...
    @staticmethod
    def read(path: _Path) -> "Gripper":
        """A gripper TOML (``max_opening``, ``jaw_width``, ``finger_depth``)."""
    max_opening: float
    jaw_width: float
    finger_depth: float

class Detector:
    """A trained grasp detector: the network of an r2grasp checkpoint with its test transform.

    ``path``: a run directory (its best.ckpt, else last.ckpt; ``last=True``: last.ckpt) or a
    .ckpt file. ``device``: a backend name (``"flex"``, the default CPU backend, or one this
    build has); default: the run's.
    """

    def __init__(self, path: _Path, device: Optional[str] = None, last: bool = False) -> None: ...
    def detect(
        self,
        rgb: npt.NDArray[np.uint8],
        depth: Optional[npt.NDArray[Any]] = None,
        top: Optional[int] = 1,
        camera: Optional[Camera] = None,
        gripper: Optional[Gripper] = None,
        normal: bool = False,
        only_fitting: bool = False,
    ) -> list[Grasp]:
        """Grasps of one RGB image (uint8, shape (H, W, 3), any strides), best first; ``top``
        of them (``None``: all after inclined NMS). The interpreter lock is released while
        the network runs. ``depth``: the image's depth in metres, float32 or float64 of
        shape (H, W) (NaN or 0: no reading), needed by a model whose ``input`` is ``"rgd"``,
        ``"rgbd"`` or ``"depth"`` and refused by an ``"rgb"`` one unless ``camera`` is given.

        With ``camera`` and ``depth`` each grasp also carries its pose in metres (``pose``,
        ``width_m``, …, or ``no_pose``); ``gripper`` adds ``fits_gripper``; ``normal=True``
        approaches against the fitted surface normal; ``only_fitting=True`` drops the grasps
        too wide for the gripper before the top ones are taken."""
    def detect_file(
        self,
        path: _Path,
        depth: Optional[_Path] = None,
        top: Optional[int] = 1,
        camera: Optional[Camera] = None,
        gripper: Optional[Gripper] = None,
        normal: bool = False,
        only_fitting: bool = False,
    ) -> list[Grasp]:
        """``detect`` on a PNG or JPEG file; a depth model, and ``camera``, read ``depth`` (a
        float32 TIFF in metres; with a camera also 16-bit PNG/TIFF and ``.npy``), by default
        the file beside the image (Cornell's ``pcdNNNNd.tiff``, Jacquard's
        ``N_ID_perfect_depth.tiff``)."""
    def network_input(
        self, rgb: npt.NDArray[np.uint8], depth: Optional[npt.NDArray[Any]] = None
    ) -> npt.NDArray[np.float32]:
        """What the network reads for this image, as ``detect`` runs it: float32 of shape
        (C, S, S), the test transform's output with the colour ImageNet-normalised and the
        depth prepared (``prepare_depth``) and resampled by nearest neighbour, in the order of
        ``input`` (``"rgb"``: R, G, B; ``"rgd"``: R, G, depth as blue; ``"rgbd"``: R, G, B,
        depth; ``"depth"``: depth)."""
    def score(
        self,
        dataset: Optional[_Path] = None,
        split: Optional[str] = None,
        fold: Optional[int] = None,
        all: bool = False,
        angle_deg: float = 30.0,
        iou: float = 0.25,
    ) -> dict[str, Any]:
        """The network on a Cornell or Jacquard dataset's fold test images (default: its own fold and
        dataset) or on all images, scored with the rectangle metric: ``accuracy``,
        ``correct``, ``total``, ``images`` (per image, with ``correct_rank``), ``top_k`` (k = 1,
        3, 5), ``per_object`` (worst first, when the dataset knows its objects), ``protocol``,
        ``scope``, …"""
    def export(self, path: _Path) -> int:
        """The weights as safetensors with the PyTorch peer's key names (``eval export``);
        returns the number of tensors."""
    @property
    def input(self) -> str:
        """What the network reads (``data.input``): ``"rgb"``, ``"rgd"``, ``"rgbd"`` or ``"depth"``."""
    @property
    def backend(self) -> str: ...
    @property
    def source(self) -> Optional[str]: ...
    @property
    def epoch(self) -> Optional[int]: ...
    @property
    def global_step(self) -> Optional[int]: ...
    @property
    def config(self) -> dict[str, Any]: ...
    inclined_nms: bool

def tune_for_inference() -> bool:
    """The process settings ``eval`` makes for a program that detects and trains nothing:
    freed buffers kept for the next image (glibc) and the Winograd convolutions' transformed
    weights kept (up to 256 MiB). Call it once, before the first detection; the grasps are the
    same. False where the allocator is not glibc's."""

def read_image(path: _Path) -> npt.NDArray[np.uint8]:
    """A PNG or JPEG file as uint8 (H, W, 3), decoded as the command-line tools decode it."""

def read_depth(
    path: _Path, depth_unit: Optional[float] = None, camera: Optional[Camera] = None
) -> npt.NDArray[np.float32]:
    """A depth file in metres as float32 (H, W), missing readings (0, NaN, inf) as NaN: a
    float32 TIFF (metres; Cornell's ``pcdNNNNd.tiff``, Jacquard's ``N_ID_perfect_depth.tiff``),
    a 16-bit PNG or TIFF (units times ``depth_unit`` or the camera's), or a ``.npy`` (``<f4``
    metres, ``<u2`` units). Integer units without a unit are refused."""

def pose(
    grasp: dict[str, Any],
    depth: npt.NDArray[Any],
    camera: Camera,
    gripper: Optional[Gripper] = None,
    normal: bool = False,
) -> dict[str, Any]:
    """The metric pose of one rectangle (``x, y, w, h, angle_deg`` in pixels: a detection or
    a label) from the image's depth (metres) and camera: ``pose``, ``width_m``, ``jaw_m``,
    ``depth_m``, ``depth_readings`` (``base_pose`` with extrinsics, ``fits_gripper`` with a
    gripper), or ``no_pose`` with the reason."""

def score(
    predictions: _Path,
    dataset: Optional[_Path] = None,
    split: str = "image",
    fold: Optional[int] = None,
    seed: int = 0,
    angle_deg: float = 30.0,
    iou: float = 0.25,
) -> dict[str, Any]:
    """A predictions file scored against a Cornell dataset (default: the embedded one), over
    all images or one fold's test images (``fold``, ``split``, ``seed`` as in training)."""

score_predictions = score

def prepare_depth(depth: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    """A raw depth image (metres, float32 or float64 of shape (H, W); NaN, 0 or negative: no
    reading) as depth networks read it before the test transform: holes filled layer by
    layer with the mean of their known neighbours, then standardised over the image and
    clipped to ±4."""
