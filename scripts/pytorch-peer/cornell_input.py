"""Benchmark input for the PyTorch peer: one Cornell-format image and its positive grasps,
through the project's test transform (centre crop 320, bilinear resize to `size`), written
to give the same pixels and rectangles as cornell_data::augment::TestTransform in Rust.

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

import math
import os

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
