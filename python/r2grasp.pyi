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

class Grasp(TypedDict):
    x: float
    y: float
    w: float
    h: float
    angle_deg: float
    score: float

_Path = Union[str, "PathLike[str]"]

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
    ) -> list[Grasp]:
        """Grasps of one RGB image (uint8, shape (H, W, 3), any strides), best first; ``top``
        of them (``None``: all after inclined NMS). The interpreter lock is released while
        the network runs. ``depth``: the image's depth in metres, float32 or float64 of
        shape (H, W) (NaN or 0: no reading), needed by a model whose ``input`` is ``"rgd"``,
        ``"rgbd"`` or ``"depth"`` and refused by an ``"rgb"`` one."""
    def detect_file(
        self, path: _Path, depth: Optional[_Path] = None, top: Optional[int] = 1
    ) -> list[Grasp]:
        """``detect`` on a PNG or JPEG file; a depth model reads ``depth`` (a float32 TIFF in
        metres), by default the file beside the image (Cornell's ``pcdNNNNd.tiff``,
        Jacquard's ``N_ID_perfect_depth.tiff``)."""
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
        ``correct``, ``total``, ``images`` (per image), ``protocol``, ``scope``, …"""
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

def read_image(path: _Path) -> npt.NDArray[np.uint8]:
    """A PNG or JPEG file as uint8 (H, W, 3), decoded as the command-line tools decode it."""

def read_depth(path: _Path) -> npt.NDArray[np.float32]:
    """A float32 TIFF depth image (metres; Cornell's ``pcdNNNNd.tiff``, Jacquard's
    ``N_ID_perfect_depth.tiff``) as float32 (H, W), read as the command-line tools read it."""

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
