"""Rotated grasp rectangles for the PyTorch peer: corners, axis-aligned bounds, exact
rotated IoU (convex polygon intersection) and greedy inclined NMS, vectorised with numpy.

Conventions are the project's (README, "The angle convention"): a rectangle is
(cx, cy, w, h, theta), y points down, theta is the screen counter-clockwise angle of the
opening edge p0 -> p1 in radians, wrapped to [-pi/2, pi/2); w is the opening edge, h the jaw
edge.

numpy only (no torch), so the self-test runs anywhere.
"""

import math

import numpy as np


def wrap_angle(theta):
    """Wraps radians into [-pi/2, pi/2), as grasp_geom::GraspAngle::from_radians."""
    t = np.asarray(theta, dtype=np.float64)
    w = np.mod(t + math.pi / 2, math.pi) - math.pi / 2
    return np.where(w >= math.pi / 2, w - math.pi, w)


def axes(rects):
    """Unit vectors u (opening edge) and v (jaw edge) of rects [M, 5], each [M, 2]."""
    s, c = np.sin(rects[:, 4]), np.cos(rects[:, 4])
    # Screen counter-clockwise with y down: the y component flips sign.
    return np.stack([c, -s], 1), np.stack([-s, -c], 1)


def corners(rects):
    """[M, 5] -> [M, 4, 2]: p0, p1, p2, p3, counter-clockwise on screen."""
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
    u, v = axes(rects)
    c = rects[:, None, :2]
    hu = (u * rects[:, 2:3] / 2)[:, None, :]
    hv = (v * rects[:, 3:4] / 2)[:, None, :]
    signs_u = np.array([-1.0, 1.0, 1.0, -1.0])[None, :, None]
    signs_v = np.array([-1.0, -1.0, 1.0, 1.0])[None, :, None]
    return c + signs_u * hu + signs_v * hv


def bounding_boxes(rects):
    """[M, 5] -> [M, 4] (x1, y1, x2, y2): the tightest axis-aligned boxes."""
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
    u, v = axes(rects)
    w, h = rects[:, 2], rects[:, 3]
    ex = (np.abs(u[:, 0]) * w + np.abs(v[:, 0]) * h) / 2
    ey = (np.abs(u[:, 1]) * w + np.abs(v[:, 1]) * h) / 2
    cx, cy = rects[:, 0], rects[:, 1]
    return np.stack([cx - ex, cy - ey, cx + ex, cy + ey], 1)


def _inside(points, rects, eps):
    """points [M, P, 2] inside (or on the border of) rects [M, 5] -> [M, P] bool."""
    u, v = axes(rects)
    d = points - rects[:, None, :2]
    a = np.abs(np.einsum("mpk,mk->mp", d, u))
    b = np.abs(np.einsum("mpk,mk->mp", d, v))
    return (a <= rects[:, 2:3] / 2 + eps) & (b <= rects[:, 3:4] / 2 + eps)


def intersection_area(a, bs):
    """Area of rect a [5] intersected with each of bs [M, 5] -> [M].

    The intersection of two convex polygons is the convex hull of (vertices of either inside
    the other) and (pairwise edge crossings). Those candidate points (4 + 4 + 16 per pair)
    are masked, sorted by angle about their centroid and summed with the shoelace formula;
    unused slots repeat the last valid point, which adds zero area.
    """
    bs = np.asarray(bs, dtype=np.float64).reshape(-1, 5)
    m = bs.shape[0]
    if m == 0:
        return np.zeros(0)
    a = np.asarray(a, dtype=np.float64).reshape(1, 5)
    ca = corners(a)[0]  # [4, 2]
    cb = corners(bs)  # [M, 4, 2]
    scale = max(1.0, float(np.abs(a).max()), float(np.abs(bs[:, :4]).max()))
    eps = 1e-9 * scale
    a_rep = np.repeat(a, m, 0)
    pa = np.broadcast_to(ca, (m, 4, 2))
    in_a = _inside(pa, bs, eps)  # a's corners inside each b
    in_b = _inside(cb, a_rep, eps)  # b's corners inside a
    # Edge crossings: a edge i (p + t r) against b edge j (q + s e), t, s in [0, 1].
    p = ca[None, :, None, :]  # [1, 4, 1, 2]
    r = (np.roll(ca, -1, 0) - ca)[None, :, None, :]
    q = cb[:, None, :, :]  # [M, 1, 4, 2]
    e = (np.roll(cb, -1, 1) - cb)[:, None, :, :]

    def cross(x, y):
        return x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]

    denom = cross(r, e)  # [M, 4, 4]
    qp = q - p
    ok = np.abs(denom) > 1e-12 * scale * scale
    safe = np.where(ok, denom, 1.0)
    t = cross(qp, e) / safe
    s = cross(qp, r) / safe
    tol = 1e-12
    hit = ok & (t >= -tol) & (t <= 1 + tol) & (s >= -tol) & (s <= 1 + tol)
    xpts = p + t[..., None] * r  # [M, 4, 4, 2]
    pts = np.concatenate([pa, cb, xpts.reshape(m, 16, 2)], 1)  # [M, 24, 2]
    mask = np.concatenate([in_a, in_b, hit.reshape(m, 16)], 1)
    count = mask.sum(1)
    cnt = np.maximum(count, 1)[:, None]
    centre = (pts * mask[..., None]).sum(1) / cnt
    ang = np.arctan2(pts[..., 1] - centre[:, 1:2], pts[..., 0] - centre[:, 0:1])
    ang = np.where(mask, ang, 10.0)  # invalid points sort last
    order = np.argsort(ang, 1, kind="stable")
    sp = np.take_along_axis(pts, order[..., None], 1)
    last = np.take_along_axis(sp, np.maximum(count - 1, 0)[:, None, None], 1)  # [M, 1, 2]
    slot = np.arange(24)[None, :]
    sp = np.where((slot < count[:, None])[..., None], sp, last)
    nxt = np.roll(sp, -1, 1)
    area = np.abs(cross(sp, nxt).sum(1)) / 2
    return np.where(count >= 3, area, 0.0)


def rotated_iou_one_to_many(a, bs):
    """Jaccard index of rect a [5] with each of bs [M, 5], as grasp_geom::rotated_iou."""
    bs = np.asarray(bs, dtype=np.float64).reshape(-1, 5)
    area_a = float(a[2] * a[3])
    area_b = bs[:, 2] * bs[:, 3]
    if area_a <= 0 or bs.shape[0] == 0:
        return np.zeros(bs.shape[0])
    inter = intersection_area(a, bs)
    union = area_a + area_b - inter
    good = (area_b > 0) & (union > 0)
    iou = np.where(good, inter / np.where(union > 0, union, 1.0), 0.0)
    return np.clip(iou, 0.0, 1.0)


def rotated_nms(rects, scores, iou_threshold, max_keep=None):
    """Greedy inclined NMS, as grasp_geom::rotated_nms: candidates by descending score
    (stable: ties keep input order), a candidate is kept when its rotated IoU with every kept
    one is at most the threshold, at most max_keep kept. Returns kept indices, best first."""
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
    scores = np.asarray(scores, dtype=np.float64)
    n = rects.shape[0]
    limit = n if max_keep is None else max_keep
    key = np.where(np.isnan(scores), np.inf, -scores)  # NaN last, as the Rust sort
    order = np.argsort(key, kind="stable")
    suppressed = np.zeros(n, dtype=bool)
    keep = []
    for pos, i in enumerate(order):
        if len(keep) >= limit:
            break
        if suppressed[i]:
            continue
        keep.append(int(i))
        rest = order[pos + 1 :]
        rest = rest[~suppressed[rest]]
        if rest.size:
            iou = rotated_iou_one_to_many(rects[i], rects[rest])
            suppressed[rest[iou > iou_threshold]] = True
    return keep
