"""Self-test of the peer's rotated IoU and NMS (numpy only; not part of the Rust CI).

    python scripts/pytorch-peer/test_rotated.py

Checks analytic cases and, on random rectangles, agreement with a plain scalar
Sutherland-Hodgman clip written here independently of the vectorised code.
"""

import math
import random
import sys

import numpy as np

sys.dont_write_bytecode = True  # no __pycache__ in the repository
from rotated import bounding_boxes, corners, rotated_iou_one_to_many, rotated_nms, wrap_angle


def clip_area(a, b):
    """Scalar reference: clip polygon a by convex polygon b (both counter-clockwise on
    screen, i.e. clockwise in y-down maths coordinates), shoelace area."""

    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    # Orientation of b decides which side is "inside".
    sign = 1.0 if side(b[0], b[1], b[2]) > 0 else -1.0
    out = list(a)
    for k in range(len(b)):
        p, q = b[k], b[(k + 1) % len(b)]
        inp, out = out, []
        if not inp:
            break
        for i in range(len(inp)):
            cur, prev = inp[i], inp[i - 1]
            cin = sign * side(p, q, cur) >= 0
            pin = sign * side(p, q, prev) >= 0
            if cin != pin:
                d1, d2 = side(p, q, prev), side(p, q, cur)
                t = d1 / (d1 - d2)
                out.append((prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])))
            if cin:
                out.append(cur)
    if len(out) < 3:
        return 0.0
    s = 0.0
    for i in range(len(out)):
        x1, y1 = out[i]
        x2, y2 = out[(i + 1) % len(out)]
        s += x1 * y2 - x2 * y1
    return abs(s) / 2


def ref_iou(a, b):
    pa = [tuple(p) for p in corners(np.array([a]))[0]]
    pb = [tuple(p) for p in corners(np.array([b]))[0]]
    inter = clip_area(pa, pb)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return 0.0 if union <= 0 else inter / union


def r(cx, cy, w, h, deg):
    return [cx, cy, w, h, float(wrap_angle(math.radians(deg)))]


def main():
    failures = 0

    def check(name, got, want, tol=1e-9):
        nonlocal failures
        if abs(got - want) > tol:
            failures += 1
            print(f"FAIL {name}: got {got}, want {want}")

    a = r(50, 40, 30, 10, 17)
    check("identical", rotated_iou_one_to_many(np.array(a), [a])[0], 1.0)
    check("half overlap", rotated_iou_one_to_many(np.array(r(0, 0, 2, 2, 0)), [r(1, 0, 2, 2, 0)])[0], 1 / 3)
    check("touching", rotated_iou_one_to_many(np.array(r(0, 0, 2, 2, 0)), [r(2, 0, 2, 2, 0)])[0], 0.0)
    check("180 turn", rotated_iou_one_to_many(np.array(r(5, 5, 8, 3, 30)), [r(5, 5, 8, 3, 210)])[0], 1.0)
    # A square inside a square: area ratio.
    check("contained", rotated_iou_one_to_many(np.array(r(0, 0, 4, 4, 0)), [r(0, 0, 2, 2, 45)])[0], 4 / 16)
    # A square and itself turned 45 degrees: the octagon has area 8 (sqrt2 - 1) for side 2.
    octagon = 8 * (math.sqrt(2) - 1)
    check("45 deg", rotated_iou_one_to_many(np.array(r(0, 0, 2, 2, 0)), [r(0, 0, 2, 2, 45)])[0], octagon / (8 - octagon))
    check("degenerate", rotated_iou_one_to_many(np.array(r(0, 0, 0, 2, 0)), [r(0, 0, 2, 2, 0)])[0], 0.0)
    # Angle from corners and bounding box of a 90-degree rectangle.
    bb = bounding_boxes(np.array([r(10, 20, 8, 2, 90)]))[0]
    for got, want in zip(bb, [9, 16, 11, 24]):
        check("bbox", got, want)

    rng = random.Random(0)
    worst = 0.0
    for _ in range(2000):
        a = [rng.uniform(0, 20), rng.uniform(0, 20), rng.uniform(0.5, 15), rng.uniform(0.5, 15), rng.uniform(-1.6, 1.6)]
        bs = [[rng.uniform(0, 20), rng.uniform(0, 20), rng.uniform(0.5, 15), rng.uniform(0.5, 15), rng.uniform(-1.6, 1.6)] for _ in range(3)]
        got = rotated_iou_one_to_many(np.array(a), np.array(bs))
        for g, b in zip(got, bs):
            worst = max(worst, abs(g - ref_iou(a, b)))
    check("random vs scalar clip (max abs error)", worst, 0.0, 1e-9)

    # NMS: two overlapping (suppressed), one apart, one tie keeps input order.
    rects = np.array([r(0, 0, 10, 4, 0), r(0.5, 0, 10, 4, 5), r(40, 0, 10, 4, 0), r(80, 0, 10, 4, 0)])
    keep = rotated_nms(rects, [0.9, 0.8, 0.7, 0.7], 0.3)
    if keep != [0, 2, 3]:
        failures += 1
        print(f"FAIL nms: {keep}")
    if rotated_nms(rects, [0.9, 0.8, 0.7, 0.7], 0.3, max_keep=1) != [0]:
        failures += 1
        print("FAIL nms max_keep")

    print(f"rotated IoU / NMS self-test: {'ok' if failures == 0 else f'{failures} failures'}"
          f" (random max abs error {worst:.2e})")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
