#!/usr/bin/env python3
"""Does the PyTorch peer, holding a network exported by `eval export`, give the same grasps
as the Rust side on the same original image?

    # Rust side (the run's checkpoint):
    eval export --checkpoint RUN --out model.safetensors
    eval detect --checkpoint RUN --image IMG.png --top 5 > rust.json
    # PyTorch side:
    /work/torchenv/bin/python scripts/pytorch-peer/check_export.py \\
        --weights model.safetensors --image IMG.png --expect rust.json

Loads the file with r2cnn.load_exported (config and test transform from its metadata), reads
the image as cornell_data::load_rgb does, renders the file's test transform exactly as
PaperTransform::render, runs R2cnn.forward_infer, maps the grasps back to original pixels as
Detector::detect (the inverse similarity; θ wrapped to [-90°, 90°), in degrees as
PredictedGrasp::from_rect) and compares them rank by rank with rust.json (the stdout of
`eval detect`): a table of both sides, the largest |Δ| of x, y, w, h (px), angle (degrees,
modulo 180) and score, the detection counts. Exit 0 only if the counts match, inclined NMS is
on or off on both sides and each of the top N pairs agrees within the tolerances.

Default tolerances: 1e-2 px, 1e-2 degrees, 1e-4 in score. The two sides run the network in
float32 with different kernels (summation order), so their outputs differ by float32
rounding: ~1e-5 in a logit or a delta, i.e. ~1e-4 px and ~1e-3 degrees for a 100 px
proposal and ~1e-6 in a score. The defaults leave a margin of ~100x over that and are still
far below anything a changed weight, a wrong key or a different transform produces (pixels,
degrees, percent). What float32 cannot promise: two detections whose scores differ by less
than the rounding may come out in either order, and one within rounding of score_thresh or of
the NMS IoU threshold may be kept on one side only; the report says when a mismatch looks
like that.

Without --expect the peer's grasps are printed in eval detect's JSON format.
"""

import argparse
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.dont_write_bytecode = True  # no __pycache__ in the repository

FIELDS = ("x", "y", "w", "h", "angle_deg", "score")


def angle_diff_deg(a, b):
    """|a − b| modulo 180, in [0, 90] (GraspAngle::difference_degrees)."""
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def diffs(r, p):
    return {
        "x": abs(r["x"] - p["x"]),
        "y": abs(r["y"] - p["y"]),
        "w": abs(r["w"] - p["w"]),
        "h": abs(r["h"] - p["h"]),
        "angle_deg": angle_diff_deg(r["angle_deg"], p["angle_deg"]),
        "score": abs(r["score"] - p["score"]),
    }


def within(d, tol):
    return (
        all(d[k] <= tol["px"] for k in ("x", "y", "w", "h"))
        and d["angle_deg"] <= tol["deg"]
        and d["score"] <= tol["score"]
    )


def read_expect(path):
    """rust.json: eval detect's stdout."""
    try:
        with open(path) as f:
            e = json.load(f)
    except (OSError, json.JSONDecodeError) as err:
        raise SystemExit(f"{path}: cannot read eval detect's JSON: {err}")
    if not isinstance(e, dict) or not isinstance(e.get("grasps"), list) or not isinstance(e.get("detections"), int):
        raise SystemExit(f"{path}: expected eval detect's output: an object with `detections` and `grasps`")
    for i, g in enumerate(e["grasps"]):
        if not isinstance(g, dict) or any(not isinstance(g.get(k), (int, float)) for k in FIELDS):
            raise SystemExit(f"{path}: grasps[{i}] lacks one of {', '.join(FIELDS)}")
    return e


def detect(weights, image_path, threads=1, depth_path=None):
    """(peer grasps in original pixels as eval detect's dicts, all of them; info dict). A
    network of a depth input reads `depth_path` (default: the depth file beside the image, as
    eval detect finds it), prepared and transformed as Detector::detect_with_depth."""
    import numpy as np
    import torch

    torch.set_num_threads(threads)
    import cornell_input
    from r2cnn import images_to_tensor, load_exported

    model, cfg, transform = load_exported(weights)
    img = cornell_input.read_image_rgb(image_path)
    h, w, _ = img.shape
    net_input, _, forward = transform.apply(img)
    depths, z_sum = None, None
    if cfg.input != "rgb":
        if depth_path is None:
            depth_path = cornell_input.depth_path_beside(image_path)
        if depth_path is None:
            raise ValueError(
                f"{weights} reads data.input = {cfg.input!r}: give --depth (no depth file name is known beside {image_path})"
            )
        raw = cornell_input.read_depth(depth_path)
        if raw.shape != (h, w):
            raise ValueError(f"{depth_path}: depth is {raw.shape[1]}x{raw.shape[0]}, the image {w}x{h}")
        z = transform.transform().render_depth(cornell_input.prepare_depth(raw, depth_path))
        depths, z_sum = [z], float(np.sum(z, dtype=np.float64))
    dets = model.forward_infer(images_to_tensor([net_input], depths=depths, input=cfg.input))
    rects = np.array([d[0] for d in dets], dtype=np.float64).reshape(-1, 5)
    orig = forward.inverse().transform_rects(rects)
    grasps = [
        {
            "x": float(r[0]),
            "y": float(r[1]),
            "w": float(r[2]),
            "h": float(r[3]),
            "angle_deg": math.degrees(float(r[4])),
            "score": float(d[2]),
        }
        for r, d in zip(orig, dets)
    ]
    info = {
        "weights": weights,
        "writer": model.export_metadata.get("writer"),
        "backbone": cfg.backbone,
        "input": cfg.input,
        "depth": depth_path if cfg.input != "rgb" else None,
        "depth_sum": z_sum,
        "inclined_nms": cfg.inclined_nms,
        "score_thresh": cfg.score_thresh,
        "transform": json.loads(transform.to_json()),
        "image_size": [w, h],
        "input_checksum": cornell_input.checksum(net_input),
        "torch": torch.__version__,
        "threads": threads,
    }
    return grasps, info


def fmt_row(g):
    return " ".join(f"{g[k]:10.4f}" for k in ("x", "y", "w", "h", "angle_deg")) + f" {g['score']:8.6f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True, help="safetensors file written by `eval export`")
    ap.add_argument("--image", required=True, help="the original image (PNG; JPEG decoders may differ)")
    ap.add_argument("--depth", help="the image's depth TIFF, for a network of a depth input (default: beside the image)")
    ap.add_argument("--expect", help="stdout of `eval detect --checkpoint RUN --image IMG --top N`")
    ap.add_argument("--top", type=int, help="grasps to compare (default: all that --expect lists)")
    ap.add_argument("--json", action="store_true", help="print one JSON report instead of the table")
    ap.add_argument("--tol-px", type=float, default=1e-2, help="x, y, w, h in original pixels (1e-2)")
    ap.add_argument("--tol-deg", type=float, default=1e-2, help="angle in degrees, modulo 180 (1e-2)")
    ap.add_argument("--tol-score", type=float, default=1e-4, help="grasp probability (1e-4)")
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (1)")
    a = ap.parse_args()
    if a.top is not None and a.top < 1:
        ap.error("--top must be at least 1")
    if not a.image.lower().endswith(".png"):
        print(
            f"warning: {a.image} is not a PNG: the Rust side's JPEG decoder and torchvision's can differ by a grey level",
            file=sys.stderr,
        )
    try:
        peer, info = detect(a.weights, a.image, a.threads, a.depth)
    except (ValueError, OSError, RuntimeError) as e:
        raise SystemExit(f"error: {e}")

    if not a.expect:
        shown = peer[: a.top] if a.top else peer
        out = {
            "image": a.image,
            "weights": a.weights,
            "inclined_nms": info["inclined_nms"],
            "detections": len(peer),
            "grasps": shown,
        }
        print(json.dumps(out, indent=2))
        return 0

    rust = read_expect(a.expect)
    listed = len(rust["grasps"])
    n = a.top if a.top is not None else listed
    problems = []
    if n > listed:
        problems.append(f"--top {n} but {a.expect} lists {listed} grasps (rerun eval detect with --top {n})")
        n = listed
    tol = {"px": a.tol_px, "deg": a.tol_deg, "score": a.tol_score}
    if rust.get("inclined_nms") is not None and rust["inclined_nms"] != info["inclined_nms"]:
        problems.append(
            f"inclined NMS is {'on' if rust['inclined_nms'] else 'off'} in {a.expect} but "
            f"{'on' if info['inclined_nms'] else 'off'} in {a.weights}: not the same model"
        )
    if rust["detections"] != len(peer):
        problems.append(f"detections: rust {rust['detections']}, pytorch {len(peer)}")
        if peer:
            low = min(g["score"] for g in peer)
            if low - info["score_thresh"] < 10 * a.tol_score:
                problems.append(
                    f"  (the peer's lowest score {low:.7f} is within rounding of score_thresh {info['score_thresh']}: "
                    "a detection at the threshold may be kept on one side only)"
                )
    rows, worst = [], {k: 0.0 for k in FIELDS}
    for i in range(n):
        r = rust["grasps"][i]
        p = peer[i] if i < len(peer) else None
        if p is None:
            problems.append(f"rank {i + 1}: the peer has only {len(peer)} detections")
            rows.append({"rank": i + 1, "rust": r, "pytorch": None, "diff": None, "ok": False})
            continue
        d = diffs(r, p)
        for k in FIELDS:
            worst[k] = max(worst[k], d[k])
        ok = within(d, tol)
        if not ok:
            # A swap of near-equal scores: the peer's grasp is another listed Rust grasp.
            other = [j + 1 for j, q in enumerate(rust["grasps"]) if j != i and within(diffs(q, p), tol)]
            hint = f" (it matches rust rank {other[0]}: order of near-equal scores)" if other else ""
            problems.append(f"rank {i + 1}: outside the tolerances{hint}")
        rows.append({"rank": i + 1, "rust": r, "pytorch": p, "diff": d, "ok": ok})
    ok = not problems

    if a.json:
        print(
            json.dumps(
                {
                    **info,
                    "image": a.image,
                    "expect": a.expect,
                    "top": n,
                    "detections": {"rust": rust["detections"], "pytorch": len(peer)},
                    "max_abs_diff": worst,
                    "tolerances": tol,
                    "rows": rows,
                    "problems": problems,
                    "pass": ok,
                }
            )
        )
        return 0 if ok else 1

    print(f"weights {a.weights} ({info['writer']}), {info['backbone']}, input {info['input']}, transform {info['transform']}")
    if info["depth"]:
        print(f"depth {info['depth']}, sum of the prepared network-input depth {info['depth_sum']:.6f}")
    print(f"image {a.image} {info['image_size'][0]}x{info['image_size'][1]}, network input checksum {info['input_checksum']}")
    print(f"torch {info['torch']}, {info['threads']} thread(s); comparing the top {n} of {a.expect}")
    head = " ".join(f"{k:>10}" for k in ("x", "y", "w", "h", "angle°")) + f" {'score':>8}"
    print(f"{'rank':>4} {'side':<7} {head}")
    for row in rows:
        print(f"{row['rank']:>4} {'rust':<7} {fmt_row(row['rust'])}")
        if row["pytorch"] is not None:
            print(f"{'':>4} {'pytorch':<7} {fmt_row(row['pytorch'])}{'' if row['ok'] else '   <- differs'}")
            d = row["diff"]
            print(f"{'':>4} {'|Δ|':<7} " + " ".join(f"{d[k]:10.2e}" for k in ("x", "y", "w", "h", "angle_deg")) + f" {d['score']:8.1e}")
    print(
        "max |Δ|: "
        + ", ".join(f"{k} {worst[k]:.3e} px" for k in ("x", "y", "w", "h"))
        + f", angle {worst['angle_deg']:.3e}°, score {worst['score']:.3e}"
        + f"  (tolerances {tol['px']:g} px, {tol['deg']:g}°, {tol['score']:g})"
    )
    print(f"detections: rust {rust['detections']}, pytorch {len(peer)}")
    for p in problems:
        print(f"MISMATCH: {p}")
    print("PASS: same detections" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
