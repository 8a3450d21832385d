"""Input for the PyTorch peer: Cornell-format images and their grasps through the project's
test transform, written to give the same pixels and rectangles as
cornell_data::augment::TestTransform / PaperTransform in Rust.

Two versions:

- `test_transform` / `load` (the benchmark's, unchanged): centre crop 320, bilinear resize to
  `size`, no padding. Described below.
- `Similarity`, `PaperTransform`, `TestTransform` (for exported models, check_export.py): the
  Rust chain crop -> pad -> (shift, rotation) -> resize as one similarity, rendered exactly as
  PaperTransform::render, with the same float64 operations in the same order, and its
  inverse for mapping detections back to original pixels (Detector::detect).
- Depth (networks of data.input rgd, rgbd, depth): `read_depth`, `prepare_depth` (holes filled,
  standardised per image: cornell_data::depth) and `PaperTransform.render_depth`
  (nearest-neighbour, as PaperTransform::render_depth), each with the Rust side's operations
  in its order, so both sides hand the network the same depth values.

The benchmark's `test_transform`:

- Labels: `pcdNNNNcpos.txt`, 4 `x y` lines per rectangle, blank lines ignored, rectangles
  with a NaN dropped; corners fitted as grasp_geom::GraspRect::from_corners.
- Pixels: output pixel (u, v) samples the crop at ((u + 0.5) / s - 0.5, (v + 0.5) / s - 0.5)
  with s = size / 320, bilinear, indices clamped to the crop, rounded half away from zero,
  in float64, as PaperTransform::render.
- A rectangle is kept when its centre lies inside the crop; it is mapped by
  (p - crop origin) * s, sizes * s, angle unchanged.

`checksum` (sum over the HxWx3 bytes of (i + 1) * byte_i) is printed by both sides so the
bench script can check that they read the same input.
"""

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from rotated import wrap_angle


def read_rects(path):
    """Grasp rectangles [M, 5] (cx, cy, w, h, theta) from a Cornell rectangle file."""
    pts = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            x, y = line.split()[:2]
            pts.append((float(x), float(y)))
    if len(pts) % 4:
        raise ValueError(f"{path}: {len(pts)} point lines, not a multiple of 4")
    rects = []
    for k in range(0, len(pts), 4):
        p = np.array(pts[k : k + 4], dtype=np.float64)
        if not np.isfinite(p).all():
            continue  # NaN rectangles are dropped (and counted) in the Rust loader
        opening = ((p[1] - p[0]) + (p[2] - p[3])) / 2
        w = math.hypot(opening[0], opening[1])
        unit = opening / w
        jaw = ((p[2] - p[1]) + (p[3] - p[0])) / 2
        h = abs(unit[0] * jaw[1] - unit[1] * jaw[0])
        cx, cy = p[:, 0].mean(), p[:, 1].mean()
        theta = math.atan2(-opening[1], opening[0])
        rects.append([cx, cy, w, h, float(wrap_angle(theta))])
    return np.array(rects, dtype=np.float64).reshape(-1, 5)


def read_png_rgb(path):
    """HxWx3 uint8."""
    from torchvision.io import ImageReadMode, decode_png, read_file

    return decode_png(read_file(path), mode=ImageReadMode.RGB).permute(1, 2, 0).contiguous().numpy()


def test_transform(img, rects, crop=320, size=512):
    """Centre crop `crop`, resize to `size`: (uint8 [size, size, 3], rects [K, 5])."""
    h, w, _ = img.shape
    ox, oy = (w - crop) // 2, (h - crop) // 2
    c = img[oy : oy + crop, ox : ox + crop].astype(np.float64)
    s = float(size) / float(crop)
    inv = s / (s * s)  # as Similarity::inverse computes it (a / (a^2 + b^2))
    q = (np.arange(size, dtype=np.float64) + 0.5) * inv - 0.5
    q0 = np.floor(q)
    a = q - q0
    i0 = np.clip(q0.astype(np.int64), 0, crop - 1)
    i1 = np.clip(q0.astype(np.int64) + 1, 0, crop - 1)
    ax = a[None, :, None]
    ay = a[:, None, None]
    top = c[i0][:, i0] * (1 - ax) + c[i0][:, i1] * ax
    bottom = c[i1][:, i0] * (1 - ax) + c[i1][:, i1] * ax
    out = np.floor(top * (1 - ay) + bottom * ay + 0.5).astype(np.uint8)
    keep = (rects[:, 0] >= ox) & (rects[:, 0] < ox + crop) & (rects[:, 1] >= oy) & (rects[:, 1] < oy + crop)
    r = rects[keep].copy()
    r[:, 0] = (r[:, 0] - ox) * s
    r[:, 1] = (r[:, 1] - oy) * s
    r[:, 2] *= s
    r[:, 3] *= s
    return out, r


def checksum(img):
    b = img.reshape(-1).astype(np.uint64)
    return int((b * np.arange(1, b.size + 1, dtype=np.uint64)).sum())


def load(data_dir, image_id, size=512):
    """(uint8 [size, size, 3], positive rects [K, 5]) of image pcd{image_id:04d}."""
    stem = os.path.join(data_dir, f"pcd{image_id:04d}")
    img = read_png_rgb(stem + "r.png")
    return test_transform(img, read_rects(stem + "cpos.txt"), size=size)


# ---------------------------------------------------------------- exported models: the exact chain


class Similarity:
    """grasp_geom::Similarity: x' = a·x + b·y + tx, y' = −b·x + a·y + ty (a = s·cos φ,
    b = s·sin φ, φ screen counter-clockwise). Every method does the Rust float64 operations in
    the Rust order, so results are bit-identical."""

    __slots__ = ("a", "b", "tx", "ty")

    def __init__(self, a=1.0, b=0.0, tx=0.0, ty=0.0):
        self.a, self.b, self.tx, self.ty = float(a), float(b), float(tx), float(ty)

    @staticmethod
    def translation(tx, ty):
        return Similarity(1.0, 0.0, tx, ty)

    @staticmethod
    def scaling(s):
        return Similarity(s, 0.0, 0.0, 0.0)

    @staticmethod
    def rotation_about(cx, cy, phi):
        return (
            Similarity.translation(-cx, -cy)
            .then(Similarity(math.cos(phi), math.sin(phi), 0.0, 0.0))
            .then(Similarity.translation(cx, cy))
        )

    def then(self, nxt):
        """self followed by nxt."""
        a = nxt.a * self.a - nxt.b * self.b
        b = nxt.a * self.b + nxt.b * self.a
        tx, ty = nxt.apply(self.tx, self.ty)
        return Similarity(a, b, tx, ty)

    def inverse(self):
        d = self.a * self.a + self.b * self.b
        a, b = self.a / d, -self.b / d
        tx, ty = Similarity(a, b).apply(-self.tx, -self.ty)
        return Similarity(a, b, tx, ty)

    def apply(self, x, y):
        """A point, or numpy arrays of points."""
        return self.a * x + self.b * y + self.tx, -self.b * x + self.a * y + self.ty

    def scale(self):
        return math.hypot(self.a, self.b)

    def rotation(self):
        return math.atan2(self.b, self.a)

    def matrix(self):
        return [[self.a, self.b, self.tx], [-self.b, self.a, self.ty]]

    def transform_rects(self, rects):
        """GraspRect::transformed for rects [M, 5] (cx, cy, w, h, θ radians): centre mapped,
        sizes times the scale, θ + rotation wrapped into [−π/2, π/2)."""
        r = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
        cx, cy = self.apply(r[:, 0], r[:, 1])
        s = self.scale()
        return np.stack([cx, cy, r[:, 2] * s, r[:, 3] * s, wrap_angle(r[:, 4] + self.rotation())], 1)

    def __repr__(self):
        return f"Similarity(a={self.a!r}, b={self.b!r}, tx={self.tx!r}, ty={self.ty!r})"


def _round_half_away(v):
    """f64::round (half away from zero) of non-negative values, exactly: v − floor(v) is exact
    in float64, so there is no floor(v + 0.5) double rounding."""
    f = np.floor(v)
    return np.where(v - f >= 0.5, f + 1.0, f)


@dataclass(frozen=True)
class PaperTransform:
    """cornell_data::augment::PaperTransform: centre crop `crop` → pad `pad` on every side with
    `fill` → translate the canvas by `shift` → rotate `rotation_deg` (screen CCW) about the
    canvas centre → resize the (crop + 2·pad) canvas to `out_size`."""

    crop: int = 320
    pad: int = 0
    shift: tuple = (0, 0)
    rotation_deg: float = 0.0
    out_size: int = 512
    fill: tuple = (0, 0, 0)

    def canvas(self):
        return float(self.crop + 2 * self.pad)

    def crop_origin(self, width, height):
        """Integer division of the u32 differences, as Rust (the image is at least crop wide)."""
        return (width - self.crop) // 2, (height - self.crop) // 2

    def canvas_to_output(self):
        s = self.canvas()
        return Similarity.rotation_about(s / 2.0, s / 2.0, math.radians(self.rotation_deg)).then(
            Similarity.scaling(float(self.out_size) / s)
        )

    def image_to_canvas(self, width, height):
        ox, oy = self.crop_origin(width, height)
        return Similarity.translation(float(self.pad - ox + self.shift[0]), float(self.pad - oy + self.shift[1]))

    def forward(self, width, height):
        """Original-image pixels → output pixels (PaperTransform::forward)."""
        return self.image_to_canvas(width, height).then(self.canvas_to_output())

    def validate(self, width, height):
        if self.crop <= 0 or self.out_size <= 0:
            raise ValueError(f"crop ({self.crop}) and output size ({self.out_size}) must be positive")
        if width < self.crop or height < self.crop:
            raise ValueError(f"a {width}x{height} image is smaller than the {self.crop} centre crop")
        if not math.isfinite(self.rotation_deg):
            raise ValueError("rotation is not finite")

    def on_content(self, x, y, width, height):
        """Whether original points (arrays) land on real content inside the output."""
        ox, oy = self.crop_origin(width, height)
        crop = float(self.crop)
        in_crop = (x >= ox) & (x < ox + crop) & (y >= oy) & (y < oy + crop)
        cx, cy = self.image_to_canvas(width, height).apply(x, y)
        s = self.canvas()
        in_canvas = (cx >= 0.0) & (cx < s) & (cy >= 0.0) & (cy < s)
        px, py = self.forward(width, height).apply(x, y)
        out = float(self.out_size)
        in_output = (px >= 0.0) & (px < out) & (py >= 0.0) & (py < out)
        return in_crop & in_canvas & in_output

    def render(self, src):
        """uint8 [H, W, 3] original → uint8 [out, out, 3] (PaperTransform::render): output pixel
        (u, v) samples the canvas at the centre (u + ½, v + ½) mapped back; outside the canvas
        it is fill; inside, bilinear over canvas pixels with indices clamped to the canvas,
        a canvas pixel being the crop's pixel or fill (padding, revealed area), float64,
        rounded half away from zero."""
        h, w, _ = src.shape
        self.validate(w, h)
        ox, oy = self.crop_origin(w, h)
        size = self.crop + 2 * self.pad
        pad, crop = self.pad, self.crop
        tx, ty = self.shift
        fill = np.asarray(self.fill, dtype=np.float64)
        inv = self.canvas_to_output().inverse().matrix()
        s = self.canvas()
        n = self.out_size
        xu = (np.arange(n, dtype=np.float64) + 0.5)[None, :]
        yv = (np.arange(n, dtype=np.float64) + 0.5)[:, None]
        qx = inv[0][0] * xu + inv[0][1] * yv + inv[0][2]  # [n, n]
        qy = inv[1][0] * xu + inv[1][1] * yv + inv[1][2]
        inside = (qx >= 0.0) & (qx < s) & (qy >= 0.0) & (qy < s)
        fx, fy = qx - 0.5, qy - 0.5
        x0f, y0f = np.floor(fx), np.floor(fy)
        ax, ay = fx - x0f, fy - y0f
        x0 = np.where(inside, x0f, 0).astype(np.int64)
        y0 = np.where(inside, y0f, 0).astype(np.int64)
        src64 = src.astype(np.float64)

        def pixel(i, j):
            ci, cj = i - tx - pad, j - ty - pad
            ok = (ci >= 0) & (ci < crop) & (cj >= 0) & (cj < crop)
            v = src64[np.clip(oy + cj, 0, h - 1), np.clip(ox + ci, 0, w - 1)]
            return np.where(ok[..., None], v, fill)

        def cl(k):
            return np.clip(k, 0, size - 1)

        p00 = pixel(cl(x0), cl(y0))
        p10 = pixel(cl(x0 + 1), cl(y0))
        p01 = pixel(cl(x0), cl(y0 + 1))
        p11 = pixel(cl(x0 + 1), cl(y0 + 1))
        ax, ay = ax[..., None], ay[..., None]
        top = p00 * (1.0 - ax) + p10 * ax
        bottom = p01 * (1.0 - ax) + p11 * ax
        v = _round_half_away(top * (1.0 - ay) + bottom * ay)
        out = np.where(inside[..., None], np.clip(v, 0, 255), fill)
        return out.astype(np.uint8)

    def render_depth(self, z):
        """Prepared float32 [H, W] depth (`prepare_depth`) → float32 [out, out]
        (PaperTransform::render_depth): output pixel (u, v) takes the value of the one canvas
        pixel whose square holds its centre mapped back (nearest neighbour: no depth blended
        across an object's edge); 0, the image's mean depth, outside the crop."""
        h, w = z.shape
        self.validate(w, h)
        ox, oy = self.crop_origin(w, h)
        pad, crop = self.pad, self.crop
        tx, ty = self.shift
        inv = self.canvas_to_output().inverse().matrix()
        s = self.canvas()
        n = self.out_size
        xu = (np.arange(n, dtype=np.float64) + 0.5)[None, :]
        yv = (np.arange(n, dtype=np.float64) + 0.5)[:, None]
        qx = inv[0][0] * xu + inv[0][1] * yv + inv[0][2]
        qy = inv[1][0] * xu + inv[1][1] * yv + inv[1][2]
        inside = (qx >= 0.0) & (qx < s) & (qy >= 0.0) & (qy < s)
        i = np.where(inside, np.floor(qx), 0).astype(np.int64)
        j = np.where(inside, np.floor(qy), 0).astype(np.int64)
        ci, cj = i - tx - pad, j - ty - pad
        ok = inside & (ci >= 0) & (ci < crop) & (cj >= 0) & (cj < crop)
        v = z[np.clip(oy + cj, 0, h - 1), np.clip(ox + ci, 0, w - 1)]
        return np.where(ok, v, np.float32(0.0)).astype(np.float32)

    def apply(self, src, rects=None):
        """(output image, kept rects mapped to output pixels, forward similarity): the
        PaperTransform::apply policy, a rectangle kept iff its centre is on content."""
        h, w, _ = src.shape
        self.validate(w, h)
        t = self.forward(w, h)
        kept = np.zeros((0, 5))
        if rects is not None:
            r = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
            kept = t.transform_rects(r[self.on_content(r[:, 0], r[:, 1], w, h)])
        return self.render(src), kept, t


@dataclass(frozen=True)
class TestTransform:
    """cornell_data::augment::TestTransform: centre crop, padding `pad` of `fill` on every side,
    resize to `out_size` (PaperTransform with shift (0, 0) and rotation 0). The network input
    shows the crop at a scale of out_size / (crop + 2·pad)."""

    crop: int = 320
    pad: int = 0
    out_size: int = 512
    fill: tuple = (0, 0, 0)

    KEYS = ("crop", "pad", "out_size", "fill")

    def transform(self):
        return PaperTransform(self.crop, self.pad, (0, 0), 0.0, self.out_size, tuple(self.fill))

    def apply(self, src, rects=None):
        return self.transform().apply(src, rects)

    def to_original(self, rects, width, height):
        """Rects [M, 5] in network-input pixels → original-image pixels, as Detector::detect:
        GraspRect::transformed by the inverse of the forward similarity."""
        return self.transform().forward(width, height).inverse().transform_rects(rects)

    @classmethod
    def from_json(cls, text, where="transform"):
        """From the export file's `transform` metadata: exactly the four keys."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{where}: not JSON: {e}") from None
        if not isinstance(d, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(d).__name__}")
        unknown = sorted(set(d) - set(cls.KEYS))
        missing = [k for k in cls.KEYS if k not in d]
        if unknown or missing:
            raise ValueError(f"{where}: unknown keys {unknown}, missing keys {missing}")

        def uint(k):
            v = d[k]
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"{where}: `{k}` must be a non-negative integer, got {v!r}")
            return v

        fill = d["fill"]
        if not (
            isinstance(fill, list)
            and len(fill) == 3
            and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in fill)
        ):
            raise ValueError(f"{where}: `fill` must be 3 integers in 0..=255, got {fill!r}")
        t = cls(uint("crop"), uint("pad"), uint("out_size"), tuple(fill))
        if t.crop == 0 or t.out_size == 0:
            raise ValueError(f"{where}: crop ({t.crop}) and out_size ({t.out_size}) must be positive")
        return t

    def to_json(self):
        return json.dumps({"crop": self.crop, "pad": self.pad, "out_size": self.out_size, "fill": list(self.fill)})


def read_image_rgb(path):
    """HxWx3 uint8 of a PNG or JPEG, as cornell_data::load_rgb (`into_rgb8`: grey replicated,
    alpha dropped). 16-bit images are refused (the two sides' 16 → 8 bit conversions are not
    checked to agree); JPEG decoders may differ by a grey level (see README)."""
    from torchvision.io import ImageReadMode, decode_image, read_file

    t = decode_image(read_file(path), mode=ImageReadMode.RGB)
    if t.dtype != __import__("torch").uint8:
        raise ValueError(f"{path}: {t.dtype} image; convert it to 8 bits per channel")
    return t.permute(1, 2, 0).contiguous().numpy()


# ---------------------------------------------------------------- depth (cornell_data::depth)

# cornell_data::depth::Z_CLIP: the largest |z| of a prepared depth image.
Z_CLIP = 4.0


def depth_path_beside(image_path):
    """cornell_data::depth_path_beside: Cornell's pcdNNNNd.tiff beside pcdNNNNr.png (any
    `…r.png` → `…d.tiff`), Jacquard's N_ID_perfect_depth.tiff beside N_ID_RGB.png; None for
    any other name."""
    d, name = os.path.split(image_path)
    if name.endswith("_RGB.png") and len(name) > len("_RGB.png"):
        return os.path.join(d, name[: -len("_RGB.png")] + "_perfect_depth.tiff")
    if name.endswith("r.png"):
        return os.path.join(d, name[: -len("r.png")] + "d.tiff")
    return None


def read_depth(path):
    """float32 [H, W] metres of a single-channel float32 TIFF (cornell_data::load_depth: any
    other kind of TIFF is refused, naming the file)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            if im.mode != "F":
                raise ValueError(f"{path}: expected a single-channel float32 depth image, found PIL mode {im.mode}")
            return np.asarray(im, dtype=np.float32).copy()
    except OSError as e:
        raise ValueError(f"{path}: cannot read the depth image: {e}") from None


def is_hole(d):
    """cornell_data::depth::is_hole: not finite, or not above zero."""
    return ~(np.isfinite(d) & (d > 0))


# The 8 neighbours in the order fill_holes sums them (dy outer, dx inner, both -1..=1).
_NEIGHBOURS = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)]


def _shifted(a, dx, dy, empty):
    """b[y, x] = a[y + dy, x + dx], `empty` where that is outside the image."""
    h, w = a.shape
    b = np.full_like(a, empty)
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    b[yd, xd] = a[ys, xs]
    return b


def fill_holes(depth, source="the depth image"):
    """cornell_data::depth::fill_holes on a copy: layer by layer from a hole's border inward,
    every hole pixel with known 8-neighbours takes their mean (float64 sum in the neighbours'
    order, divided by their count, rounded to float32); a layer reads only pixels known before
    it. Returns (filled float32 [H, W], number of pixels filled)."""
    d = np.array(depth, dtype=np.float32)
    known = ~is_hole(d)
    holes = int((~known).sum())
    if holes == 0:
        return d, 0
    if holes == d.size:
        raise ValueError(f"{source}: has no valid depth (every pixel is 0, negative or NaN)")
    while True:
        total = np.zeros(d.shape, dtype=np.float64)
        count = np.zeros(d.shape, dtype=np.int64)
        for dx, dy in _NEIGHBOURS:
            k = _shifted(known, dx, dy, False)
            v = _shifted(d, dx, dy, np.float32(0.0)).astype(np.float64)
            total = np.where(k, total + v, total)
            count += k
        layer = ~known & (count > 0)
        if not layer.any():
            return d, holes
        d[layer] = (total[layer] / count[layer]).astype(np.float32)
        known |= layer


def prepare_depth(raw, source="the depth image"):
    """cornell_data::depth::prepare_depth: holes filled, then z = (d - mean) / std over the
    image (float64, summed in pixel order as the Rust side's iterator, population std),
    rounded to float32 and clipped to ±Z_CLIP; one depth everywhere gives z = 0."""
    d, _ = fill_holes(raw, source)
    v = d.astype(np.float64).ravel()
    n = float(v.size)
    mean = np.cumsum(v)[-1] / n  # a left-to-right sum, not numpy's pairwise one
    var = np.cumsum((v - mean) ** 2)[-1] / n
    std = math.sqrt(var)
    if not std > 1e-9:
        return np.zeros(d.shape, dtype=np.float32)
    z = ((d.astype(np.float64) - mean) / std).astype(np.float32)
    return np.clip(z, np.float32(-Z_CLIP), np.float32(Z_CLIP)).astype(np.float32)
