#!/usr/bin/env python3
"""Self-test of the `eval export` reader and the exact test transform (needs torch,
torchvision, numpy and safetensors; no Rust; not part of the Rust CI).

    /work/torchenv/bin/python scripts/pytorch-peer/test_export.py

- A seeded resnet18 peer in configs/cpu-small.toml's shape (anchor scales 2, 4, 8, every stage
  trained, reduce 64, hidden 256, 600/600/100 proposals, 64/32 samples; test transform crop
  320, pad 50, out 320), frozen-BN buffers randomised, written in the export format by hand
  (r2cnn.save_exported) and read back by load_exported: same tensors bit for bit, same
  config and transform, eval mode, same detections; the file also reads with the
  `safetensors` package, and a file written by `safetensors.torch.save_file` reads with
  load_exported.
- Strictness: a missing tensor, an unexpected one, a wrong shape, a wrong dtype, a resnet50
  file under a resnet18 config, an unknown / missing / mistyped config key, norm_groups != 0,
  another format, a bad transform: each a ValueError naming the file and the key.
- The padded test transform against a hand-computed 6x4 case (padding, fill, bilinear
  weights, clamping, round half away from zero, pixels outside the crop never read), the
  rectangle mapping and keep policy, the inverse on the Cornell geometry, and the benchmark's
  unpadded 512 path (cornell_input.test_transform) pixel for pixel.
- check_export.py end to end against an expect file made from the peer itself: passes, and
  fails on a changed score, a changed count and a changed angle.
- Depth inputs (rgd, rgbd, depth): conv1's input channels, the export round trip with
  `input` in the metadata (a file without it is rgb, an unknown one is refused), the input
  tensor's channels, the hole fill and standardisation (planted holes on a flat and a tilted
  plane, every hole kind, a hand-computed layer order), nearest-neighbour rendering by hand
  (an edge stays an edge), and check_export.py on an RGB-D network with the depth found
  beside the image. Bit-for-bit agreement of the preparation with the Rust side is
  python/tests' (`test_peer_depth_preparation_is_rusts`).
"""

import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.dont_write_bytecode = True  # no __pycache__ in the repository

import numpy as np
import torch

import cornell_input
from cornell_input import TestTransform
from r2cnn import (
    EXPORT_FORMAT,
    IMAGENET_MEAN,
    IMAGENET_STD,
    R2cnn,
    R2cnnConfig,
    config_to_json,
    images_to_tensor,
    load_exported,
    read_safetensors_header,
    save_exported,
)

DATA = os.path.normpath(os.path.join(HERE, "..", "..", "data", "cornell-synth", "01"))
IMAGE = os.path.join(DATA, "pcd0100r.png")
DEPTH = os.path.join(DATA, "pcd0100d.tiff")

# configs/cpu-small.toml over the defaults (configs/README.md, model_config in
# crates/detector/src/network.rs).
CPU_SMALL = R2cnnConfig(
    backbone="resnet18",
    trainable_layers=4,
    scales=(2.0, 4.0, 8.0),
    reduce_channels=64,
    hidden=256,
    pre_nms_top_n_train=600,
    post_nms_top_n_train=600,
    post_nms_top_n_test=100,
    rpn_batch_size_per_image=64,
    roi_batch_size_per_image=32,
)
CPU_SMALL_TRANSFORM = TestTransform(crop=320, pad=50, out_size=320, fill=(0, 0, 0))

TESTS = []


def test(f):
    TESTS.append(f)
    return f


def seeded_model(cfg=CPU_SMALL, seed=0):
    torch.manual_seed(seed)
    m = R2cnn(cfg)
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for k, v in m.state_dict().items():
            if k.endswith("running_var"):
                v.copy_(torch.rand(v.shape, generator=g) * 1.5 + 0.5)
            elif k.endswith("running_mean"):
                v.copy_(torch.rand(v.shape, generator=g) * 0.2 - 0.1)
            elif k.startswith("backbone.") and "bn" in k or ".downsample.1." in k:
                if k.endswith("weight"):
                    v.copy_(torch.rand(v.shape, generator=g) + 0.5)
                elif k.endswith("bias"):
                    v.copy_(torch.rand(v.shape, generator=g) * 0.2 - 0.1)
    return m.eval()


def tmp(name):
    return os.path.join(TMP, name)


def raw_write(path, header, blobs):
    """A safetensors file from a header dict (with data_offsets) and byte blobs, by hand."""
    raw = json.dumps(header).encode()
    raw += b" " * (-len(raw) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(raw)))
        f.write(raw)
        for b in blobs:
            f.write(b)


def rewrite(src, dst, edit_meta=None, edit_tensors=None):
    """Copy of export file src with its metadata and/or tensor table edited."""
    header, base, _ = read_safetensors_header(src)
    meta = header.pop("__metadata__")
    with open(src, "rb") as f:
        f.seek(base)
        data = f.read()
    tensors = {k: (v["dtype"], v["shape"], data[v["data_offsets"][0] : v["data_offsets"][1]]) for k, v in header.items()}
    if edit_meta:
        edit_meta(meta)
    if edit_tensors:
        edit_tensors(tensors)
    out, blobs, off = {"__metadata__": meta}, [], 0
    for k, (dt, shape, b) in tensors.items():
        out[k] = {"dtype": dt, "shape": shape, "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    raw_write(dst, out, blobs)
    return dst


def edit_model(f):
    def edit(meta):
        d = json.loads(meta["model"])
        f(d)
        meta["model"] = json.dumps(d)

    return edit


def expect_error(path, *needles):
    try:
        load_exported(path)
    except ValueError as e:
        msg = str(e)
        for n in (path,) + needles:
            assert n in msg, f"error lacks {n!r}: {msg}"
        return msg
    raise AssertionError(f"{path}: loaded without an error")


# ---------------------------------------------------------------- round trip


@test
def export_round_trip():
    m = seeded_model()
    n = save_exported(m, tmp("model.safetensors"), CPU_SMALL_TRANSFORM, config_toml="[model]\nbackbone = \"resnet18\"\n",
                      extra={"epoch": "2"})
    loaded, cfg, transform = load_exported(tmp("model.safetensors"))
    assert n == len(m.state_dict()) == 93, n
    assert cfg == CPU_SMALL, cfg
    assert transform == CPU_SMALL_TRANSFORM, transform
    assert loaded.export_metadata["epoch"] == "2" and loaded.export_metadata["format"] == EXPORT_FORMAT
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    a, b = m.state_dict(), loaded.state_dict()
    assert list(a) == list(b)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    # The resnet18 keys: no downsample in layer1 (BasicBlock, 64 -> 64), one in layer2.0.
    assert "backbone.layer1.0.downsample.0.weight" not in a
    assert list(a["backbone.layer2.0.downsample.0.weight"].shape) == [128, 64, 1, 1]
    assert list(a["rpn_head.conv.0.0.weight"].shape) == [256, 256, 3, 3]  # C4 = 256 for resnet18
    assert list(a["roi_heads.reduce.weight"].shape) == [64, 256, 1, 1]
    assert list(a["roi_heads.fc1.weight"].shape) == [256, 64 * 115]  # torch layout [out, in]
    # Same detections from both.
    img = cornell_input.read_image_rgb(IMAGE)
    x = images_to_tensor([transform.apply(img)[0]])
    d1, d2 = m.forward_infer(x), loaded.forward_infer(x)
    assert len(d1) == len(d2) > 0
    for (r1, _, s1), (r2, _, s2) in zip(d1, d2):
        assert np.array_equal(r1, r2) and s1 == s2


@test
def safetensors_package_agrees():
    from safetensors import safe_open
    from safetensors.torch import save_file

    m = seeded_model()
    path = tmp("hand.safetensors")
    save_exported(m, path, CPU_SMALL_TRANSFORM)
    state = m.state_dict()
    with safe_open(path, framework="pt") as f:  # our hand-written file, read by the package
        meta = f.metadata()
        assert meta["format"] == EXPORT_FORMAT and json.loads(meta["model"]) == config_to_json(CPU_SMALL)
        assert sorted(f.keys()) == sorted(state)
        for k in state:
            assert torch.equal(f.get_tensor(k), state[k]), k
    # A file written by the package, read by load_exported.
    other = seeded_model(seed=5)
    path2 = tmp("package.safetensors")
    save_file({k: v.contiguous() for k, v in other.state_dict().items()}, path2, metadata=meta)
    loaded, _, _ = load_exported(path2)
    for k, v in other.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v), k


@test
def every_backbone_builds_and_round_trips():
    for name, c4, layer1_downsample in (("resnet18", 256, False), ("resnet34", 256, False), ("resnet50", 1024, True)):
        cfg = R2cnnConfig(backbone=name, reduce_channels=16, hidden=32)
        torch.manual_seed(0)
        m = R2cnn(cfg)
        sd = m.state_dict()
        assert list(sd["rpn_head.cls_logits.weight"].shape) == [12, c4, 1, 1], name
        assert ("backbone.layer1.0.downsample.0.weight" in sd) == layer1_downsample, name
        save_exported(m, tmp(f"{name}.safetensors"), TestTransform())
        _, got, _ = load_exported(tmp(f"{name}.safetensors"))
        assert got == cfg
    # resnet101: layer3 has 23 blocks.
    sd = R2cnn(R2cnnConfig(backbone="resnet101", reduce_channels=16, hidden=32)).state_dict()
    assert "backbone.layer3.22.conv3.weight" in sd and "backbone.layer3.23.conv1.weight" not in sd
    # reduce_channels 0: no 1x1 reduction, fc1 over C4 itself.
    sd = R2cnn(R2cnnConfig(backbone="resnet18", reduce_channels=0, hidden=32)).state_dict()
    assert not any(k.startswith("roi_heads.reduce.") for k in sd)
    assert list(sd["roi_heads.fc1.weight"].shape) == [32, 256 * 115]


# ---------------------------------------------------------------- strictness


@test
def missing_tensor_is_named():
    src = tmp("model.safetensors")
    save_exported(seeded_model(), src, CPU_SMALL_TRANSFORM)
    bad = rewrite(src, tmp("missing.safetensors"), edit_tensors=lambda t: t.pop("roi_heads.fc2.bias"))
    expect_error(bad, "1 missing", "roi_heads.fc2.bias")


@test
def unexpected_tensor_is_named():
    src = tmp("model.safetensors")

    def add(t):
        t["roi_heads.extra.weight"] = ("F32", [2], b"\0" * 8)

    bad = rewrite(src, tmp("unexpected.safetensors"), edit_tensors=add)
    expect_error(bad, "1 unexpected", "roi_heads.extra.weight")


@test
def wrong_shape_is_named():
    src = tmp("model.safetensors")

    def reshape(t):
        dt, shape, b = t["rpn_head.cls_logits.weight"]  # [9, 256, 1, 1]
        t["rpn_head.cls_logits.weight"] = (dt, [256, 9, 1, 1], b)

    bad = rewrite(src, tmp("shape.safetensors"), edit_tensors=reshape)
    expect_error(bad, "rpn_head.cls_logits.weight", "shape [256, 9, 1, 1], expected [9, 256, 1, 1]")

    def transpose_linear(t):  # Burn's [in, out] layout in an export file
        dt, shape, b = t["roi_heads.fc2.weight"]
        t["roi_heads.fc2.weight"] = (dt, shape[::-1], b)
        dt, shape, b = t["roi_heads.fc1.weight"]
        t["roi_heads.fc1.weight"] = (dt, shape[::-1], b)

    bad = rewrite(src, tmp("burn-layout.safetensors"), edit_tensors=transpose_linear)
    expect_error(bad, "roi_heads.fc1.weight: shape [7360, 256], expected [256, 7360]")


@test
def wrong_dtype_is_named():
    src = tmp("model.safetensors")

    def half(t):
        dt, shape, b = t["roi_heads.cls_score.bias"]
        t["roi_heads.cls_score.bias"] = ("F16", shape, b[: len(b) // 2])

    bad = rewrite(src, tmp("dtype.safetensors"), edit_tensors=half)
    expect_error(bad, "roi_heads.cls_score.bias: dtype F16, expected F32")


@test
def other_backbone_lists_the_differences():
    cfg50 = R2cnnConfig(backbone="resnet50", reduce_channels=16, hidden=32)
    torch.manual_seed(0)
    save_exported(R2cnn(cfg50), tmp("r50.safetensors"), TestTransform())
    bad = rewrite(tmp("r50.safetensors"), tmp("r50-as-r18.safetensors"), edit_meta=edit_model(lambda d: d.update(backbone="resnet18")))
    # resnet18's keys are a subset of resnet50's: nothing missing, the bottleneck extras
    # unexpected, the shared ones of the wrong shape.
    msg = expect_error(
        bad,
        "unexpected",
        "backbone.layer1.0.downsample.0.weight",
        "backbone.layer1.0.conv3.weight",
        "backbone.layer1.0.conv1.weight: shape [64, 64, 1, 1], expected [64, 64, 3, 3]",
        "rpn_head.conv.0.0.weight: shape [1024, 1024, 3, 3], expected [256, 256, 3, 3]",
    )
    assert "... and 110 more" in msg  # long lists are cut


@test
def config_keys_are_strict():
    src = tmp("model.safetensors")
    bad = rewrite(src, tmp("unknown-key.safetensors"), edit_meta=edit_model(lambda d: d.update(anchor_sizes=[32])))
    expect_error(bad, "unknown key", "anchor_sizes")
    bad = rewrite(src, tmp("missing-key.safetensors"), edit_meta=edit_model(lambda d: d.pop("hidden")))
    expect_error(bad, "missing key", "hidden")
    bad = rewrite(src, tmp("no-backbone.safetensors"), edit_meta=edit_model(lambda d: d.pop("backbone")))
    expect_error(bad, "missing key", "backbone")
    bad = rewrite(src, tmp("typed.safetensors"), edit_meta=edit_model(lambda d: d.update(hidden=256.5)))
    expect_error(bad, "`hidden` must be a non-negative integer")
    bad = rewrite(src, tmp("pooled.safetensors"), edit_meta=edit_model(lambda d: d.update(pooled_sizes=[7, 7])))
    expect_error(bad, "`pooled_sizes`")
    bad = rewrite(src, tmp("weights.safetensors"), edit_meta=edit_model(lambda d: d.update(rotated_weights=[10, 10, 5, 5])))
    expect_error(bad, "`rotated_weights`")
    bad = rewrite(src, tmp("depth.safetensors"), edit_meta=edit_model(lambda d: d.update(backbone="resnet51")))
    expect_error(bad, "`backbone` must be one of resnet18, resnet34, resnet50, resnet101")
    bad = rewrite(src, tmp("gn.safetensors"), edit_meta=edit_model(lambda d: d.update(norm_groups=32)))
    expect_error(bad, "norm_groups = 32", "group norm is not supported")
    # Ints where floats are expected are fine (serde writes 1.0, a hand-written file may say 1).
    ok = rewrite(src, tmp("int-float.safetensors"), edit_meta=edit_model(lambda d: d.update(lambda_hbox=1, scales=[2, 4, 8])))
    _, cfg, _ = load_exported(ok)
    assert cfg == CPU_SMALL


@test
def metadata_is_checked():
    src = tmp("model.safetensors")

    def fmt(meta):
        meta["format"] = "r2grasp-torch/2"

    expect_error(rewrite(src, tmp("format.safetensors"), edit_meta=fmt), "format 'r2grasp-torch/2'", EXPORT_FORMAT)
    expect_error(rewrite(src, tmp("no-model.safetensors"), edit_meta=lambda m: m.pop("model")), "no `model`")

    def transform(value):
        def edit(meta):
            meta["transform"] = value

        return edit

    expect_error(rewrite(src, tmp("t1.safetensors"), edit_meta=transform('{"crop": 320, "pad": 50, "out_size": 320}')), "missing keys ['fill']")
    expect_error(
        rewrite(src, tmp("t2.safetensors"), edit_meta=transform('{"crop": 320, "pad": 50, "out_size": 320, "fill": [0, 0, 0], "shift": 1}')),
        "unknown keys ['shift']",
    )
    expect_error(rewrite(src, tmp("t3.safetensors"), edit_meta=transform('{"crop": 320, "pad": -1, "out_size": 320, "fill": [0, 0, 0]}')), "`pad`")
    # Not a safetensors file at all / a Burn --save-weights file (no export metadata).
    with open(tmp("junk.safetensors"), "wb") as f:
        f.write(b"\xff" * 64)
    expect_error(tmp("junk.safetensors"), "not a safetensors file")
    raw_write(tmp("plain.safetensors"), {"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, [b"\0" * 4])
    expect_error(tmp("plain.safetensors"), "no __metadata__")


# ---------------------------------------------------------------- the test transform


@test
def padded_transform_by_hand():
    # A 6x4 image, crop 2 (origin ((6-2)/2, (4-2)/2) = (2, 1)), pad 1: a 4x4 canvas whose
    # border is fill and whose middle 2x2 is the crop; out_size 3, so the scale is 3/4 and
    # output pixel u samples canvas x = (u + 0.5) * 4/3 - 0.5 = 1/6, 3/2, 17/6: canvas
    # pixels (0, 1), (1, 2), (2, 3) with weights 1/6, 1/2, 5/6 on the second.
    fill = (12, 0, 255)
    src = np.zeros((4, 6, 3), dtype=np.uint8)
    src[:, :] = (255, 255, 0)  # outside the crop: must never be read
    src[1, 2] = (100, 60, 255)
    src[1, 3] = (200, 60, 255)
    src[2, 2] = (32, 60, 255)
    src[2, 3] = (86, 60, 255)
    t = TestTransform(crop=2, pad=1, out_size=3, fill=fill)
    out, _, fwd = t.apply(src)
    # Red, canvas rows [12]*4, [12 100 200 12], [12 32 86 12], [12]*4. Across: row 1 ->
    # (5*12 + 100)/6 = 26.67, (100 + 200)/2 = 150, (200 + 5*12)/6 = 43.33; row 2 -> 15.33, 59,
    # 24.33; rows 0, 3 -> 12. Down: (5*12 + 26.67)/6 = 14.44 -> 14, (60 + 150)/6 = 35,
    # (60 + 43.33)/6 = 17.22 -> 17; (26.67 + 15.33)/2 = 21, (150 + 59)/2 = 104.5 -> 105 (half
    # away from zero, exact in float64; round-half-even would give 104), (43.33 + 24.33)/2 =
    # 33.83 -> 34; (15.33 + 60)/6 = 12.56 -> 13, (59 + 60)/6 = 19.83 -> 20, (24.33 + 60)/6 =
    # 14.06 -> 14.
    want_r = [[14, 35, 17], [21, 105, 34], [13, 20, 14]]
    # Green: 60 in the crop, fill 0: 60/6 = 10 next to the border, 60/36 = 1.67 -> 2 in the corners.
    want_g = [[2, 10, 2], [10, 60, 10], [2, 10, 2]]
    assert out[..., 0].tolist() == want_r, out[..., 0].tolist()
    assert out[..., 1].tolist() == want_g, out[..., 1].tolist()
    assert (out[..., 2] == 255).all(), out[..., 2].tolist()  # fill 255 and crop 255: no leak of the 0s
    # Forward similarity: (x, y) -> 3/4 * (x + pad - ox, y + pad - oy) = 3/4 * (x - 1, y).
    assert (fwd.a, fwd.b, fwd.tx, fwd.ty) == (0.75, 0.0, -0.75, 0.0), fwd
    # Rectangles: the crop centre (3, 2) -> the output centre (1.5, 1.5), sizes x 3/4, angle
    # unchanged; a centre left of the crop (x < 2) is dropped, one on its left edge kept.
    rects = np.array([[3.0, 2.0, 2.0, 1.0, 0.3], [1.9, 2.0, 1.0, 1.0, 0.0], [2.0, 1.0, 1.0, 1.0, -0.2]])
    _, kept, _ = t.apply(src, rects)
    assert np.allclose(kept, [[1.5, 1.5, 1.5, 0.75, 0.3], [0.75, 0.75, 0.75, 0.75, -0.2]], atol=1e-15), kept
    back = t.to_original(kept, 6, 4)
    assert np.allclose(back, rects[[0, 2]], atol=1e-12), back


@test
def cornell_geometry_and_inverse():
    # 640x480, crop 320 at (160, 80), pad 50, out 320: scale 320/420, image centre ->
    # output centre, and to_original undoes forward for a grasp at any angle.
    t = CPU_SMALL_TRANSFORM
    fwd = t.transform().forward(640, 480)
    k = 320 / 420
    assert fwd.a == k and fwd.b == 0.0 and fwd.tx == k * -110.0 and fwd.ty == k * -30.0
    x, y = fwd.apply(320.0, 240.0)
    assert abs(x - 160) < 1e-12 and abs(y - 160) < 1e-12
    # The canvas corner (crop origin - pad) is the output's corner.
    assert fwd.apply(110.0, 30.0) == (0.0, 0.0)
    r = np.array([[300.0, 250.0, 60.0, 25.0, math.radians(-89.5)]])
    net = fwd.transform_rects(r)
    assert abs(net[0, 2] - 60 * k) < 1e-12 and net[0, 4] == r[0, 4]
    assert np.allclose(t.to_original(net, 640, 480), r, atol=1e-12)
    # Padding is fill (black) on a real image: the output's border rows are 0, the middle not.
    img = cornell_input.read_image_rgb(IMAGE)
    out, _, _ = t.apply(img)
    assert out.shape == (320, 320, 3)
    assert (out[:37] == 0).all() and (out[:, :37] == 0).all() and (out[-37:] == 0).all()
    assert out[100:220, 100:220].mean() > 10


@test
def unpadded_path_matches_the_benchmark_transform():
    # pad 0, out 512: the exact PaperTransform renderer agrees pixel for pixel with
    # cornell_input.test_transform, whose checksum the benchmark compares with the Rust side.
    img = cornell_input.read_image_rgb(IMAGE)
    old, _ = cornell_input.test_transform(img, np.zeros((0, 5)), size=512)
    new, _, _ = TestTransform(320, 0, 512).apply(img)
    assert np.array_equal(old, new)
    rects = cornell_input.read_rects(os.path.join(DATA, "pcd0100cpos.txt"))
    _, old_r = cornell_input.test_transform(img, rects, size=512)
    _, new_r, _ = TestTransform(320, 0, 512).apply(img, rects)
    assert old_r.shape == new_r.shape and np.allclose(old_r, new_r, atol=1e-9)


# ---------------------------------------------------------------- check_export.py end to end


@test
def check_export_end_to_end():
    import check_export

    path = tmp("model.safetensors")
    save_exported(seeded_model(), path, CPU_SMALL_TRANSFORM)
    grasps, info = check_export.detect(path, IMAGE)
    assert len(grasps) > 3 and info["inclined_nms"] is True
    expect = {"image": IMAGE, "checkpoint": "x", "inclined_nms": True, "detections": len(grasps), "grasps": grasps[:3]}

    def run(e, *extra):
        p = tmp("rust.json")
        with open(p, "w") as f:
            json.dump(e, f)
        cmd = [sys.executable, os.path.join(HERE, "check_export.py"), "--weights", path, "--image", IMAGE, "--expect", p, *extra]
        return subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})

    r = run(expect)
    assert r.returncode == 0 and "PASS" in r.stdout, r.stdout + r.stderr
    r = run(expect, "--json")
    rep = json.loads(r.stdout)
    assert r.returncode == 0 and rep["pass"] and rep["top"] == 3 and rep["max_abs_diff"]["x"] == 0.0, rep
    e = json.loads(json.dumps(expect))
    e["grasps"][1]["score"] += 2e-4
    r = run(e)
    assert r.returncode == 1 and "rank 2: outside the tolerances" in r.stdout, r.stdout
    assert run(e, "--tol-score", "1e-3").returncode == 0
    e = json.loads(json.dumps(expect))
    e["grasps"][0]["angle_deg"] += 180.0 - 1e-3  # modulo 180: a 1e-3 degree difference
    assert run(e).returncode == 0
    e["grasps"][0]["angle_deg"] += 0.1
    assert run(e).returncode == 1
    e = json.loads(json.dumps(expect))
    e["detections"] += 1
    r = run(e)
    assert r.returncode == 1 and "detections: rust" in r.stdout, r.stdout
    e = json.loads(json.dumps(expect))
    e["grasps"][0], e["grasps"][1] = e["grasps"][1], e["grasps"][0]
    r = run(e)
    assert r.returncode == 1 and "order of near-equal scores" in r.stdout, r.stdout
    r = run(expect, "--top", "5")
    assert r.returncode == 1 and "lists 3 grasps" in r.stdout, r.stdout


@test
def depth_inputs_build_and_round_trip():
    for inp, c in (("rgd", 3), ("rgbd", 4), ("depth", 1)):
        cfg = R2cnnConfig(**{**CPU_SMALL.__dict__, "input": inp})
        m = seeded_model(cfg)
        assert list(m.state_dict()["backbone.conv1.weight"].shape) == [64, c, 7, 7], inp
        path = tmp(f"{inp}.safetensors")
        save_exported(m, path, CPU_SMALL_TRANSFORM)
        assert json.loads(read_safetensors_header(path)[0]["__metadata__"]["model"])["input"] == inp
        loaded, got, _ = load_exported(path)
        assert got == cfg and got.in_channels == c
        assert torch.equal(loaded.state_dict()["backbone.conv1.weight"], m.state_dict()["backbone.conv1.weight"])
    # A 4-channel file under a colour config: conv1's shape is named.
    bad = rewrite(tmp("rgbd.safetensors"), tmp("rgbd-as-rgb.safetensors"), edit_meta=edit_model(lambda d: d.update(input="rgb")))
    expect_error(bad, "backbone.conv1.weight: shape [64, 4, 7, 7], expected [64, 3, 7, 7]")
    bad = rewrite(tmp("rgbd.safetensors"), tmp("rgbd-typo.safetensors"), edit_meta=edit_model(lambda d: d.update(input="rgb-d")))
    expect_error(bad, "`input` must be one of rgb, rgd, rgbd, depth")
    # Files written before depth inputs were exported have no `input`: they are colour.
    old = rewrite(tmp("model.safetensors"), tmp("no-input.safetensors"), edit_meta=edit_model(lambda d: d.pop("input")))
    assert load_exported(old)[1] == CPU_SMALL


@test
def input_tensor_channels():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (5, 6, 3), dtype=np.uint8)
    z = rng.uniform(-5, 5, (5, 6)).astype(np.float32)
    colour = images_to_tensor([rgb])[0]
    for ch in range(3):  # (v / 255 - mean) / std in float32, as input.rs
        want = (rgb[..., ch].astype(np.float32) / np.float32(255.0) - np.float32(IMAGENET_MEAN[ch])) / np.float32(IMAGENET_STD[ch])
        assert np.array_equal(colour[ch].numpy(), want), ch
    x = images_to_tensor([rgb], depths=[z], input="rgbd")[0]
    assert x.shape == (4, 5, 6) and torch.equal(x[:3], colour) and np.array_equal(x[3].numpy(), z)
    x = images_to_tensor([rgb], depths=[z], input="depth")[0]
    assert x.shape == (1, 5, 6) and np.array_equal(x[0].numpy(), z)
    x = images_to_tensor([rgb], depths=[z], input="rgd")[0]
    blue = np.clip(np.float32(0.5) + z / np.float32(6.0), np.float32(0), np.float32(1))
    want = (blue - np.float32(IMAGENET_MEAN[2])) / np.float32(IMAGENET_STD[2])
    assert torch.equal(x[:2], colour[:2]) and np.array_equal(x[2].numpy(), want)
    assert x[2].min() == (0 - IMAGENET_MEAN[2]) / np.float32(IMAGENET_STD[2])  # z < -3 is blue 0
    for bad, needle in (({"input": "rgbd"}, "needs one prepared depth"), ({"input": "x"}, "unknown input")):
        try:
            images_to_tensor([rgb], **bad)
        except ValueError as e:
            assert needle in str(e), e
        else:
            raise AssertionError(bad)


@test
def depth_hole_fill_and_standardisation():
    # A flat table at 0.7 m with a 5x4 hole of every hole kind: filled with 0.7 exactly.
    d = np.full((12, 16), 0.7, dtype=np.float32)
    d[3:7, 5:10] = [0.0, np.nan, -1.0, np.inf, -np.inf]
    filled, n = cornell_input.fill_holes(d)
    assert n == 20 and np.array_equal(filled, np.full_like(d, 0.7))
    # A tilted plane: every filled value lies between the plane's values on the hole's border.
    y, x = np.mgrid[0:12, 0:16]
    d = (0.5 + 0.01 * x + 0.002 * y).astype(np.float32)
    hole = (slice(2, 9), slice(3, 12))
    lo, hi = d[1:10, 2:13].min(), d[1:10, 2:13].max()
    d[hole] = 0.0
    filled, n = cornell_input.fill_holes(d)
    assert n == 63 and (filled[hole] >= lo).all() and (filled[hole] <= hi).all()
    assert np.array_equal(filled[~cornell_input.is_hole(d)], d[~cornell_input.is_hole(d)])
    # By hand: a 1x4 row [1, 0, 0, 4]. Layer 1: pixel 1 <- mean(1) = 1, pixel 2 <- mean(4) = 4
    # (each reads only pixels known before its layer, so pixel 2 does not see pixel 1).
    filled, _ = cornell_input.fill_holes(np.array([[1.0, 0.0, 0.0, 4.0]], dtype=np.float32))
    assert filled.tolist() == [[1.0, 1.0, 4.0, 4.0]], filled
    # A 3x3 hole in a 5x5 ring of known values: the corner takes the mean of its 5 known
    # neighbours, the centre (layer 2) the mean of the 8 values of layer 1.
    d = np.arange(25, dtype=np.float32).reshape(5, 5) + 1
    d[1:4, 1:4] = 0
    filled, _ = cornell_input.fill_holes(d)
    assert filled[1, 1] == np.float32((1 + 2 + 3 + 6 + 11) / 5), filled[1, 1]
    ring = [filled[1, 1], filled[1, 2], filled[1, 3], filled[2, 1], filled[2, 3], filled[3, 1], filled[3, 2], filled[3, 3]]
    assert filled[2, 2] == np.float32(sum(float(v) for v in ring) / 8)
    try:
        cornell_input.fill_holes(np.zeros((3, 3), dtype=np.float32), "a.tiff")
    except ValueError as e:
        assert "a.tiff: has no valid depth" in str(e), e
    else:
        raise AssertionError("an all-hole image was filled")
    # Standardised: mean 0, std 1, clipped at ±4; one depth everywhere is z = 0.
    d = np.random.default_rng(1).normal(0.8, 0.05, (40, 50)).astype(np.float32)
    z = cornell_input.prepare_depth(d)
    assert z.dtype == np.float32 and abs(float(z.mean())) < 1e-6 and abs(float(z.std()) - 1.0) < 1e-6
    d[0, 0] = 5.0  # a far outlier: z ≈ 44 before the clip
    z = cornell_input.prepare_depth(d)
    assert z[0, 0] == 4.0 and float(np.abs(z[1:]).max()) < 4.0
    assert not cornell_input.prepare_depth(np.full((4, 4), 0.9, dtype=np.float32)).any()


@test
def depth_render_nearest_by_hand():
    # A 6x4 depth image, crop 4 (columns 1..5), pad 1, out 3: the 6x6 canvas is shown at 1/2,
    # output pixel (u, v) holds the canvas pixel at (2u + 1, 2v + 1) (centre (u + ½)·2).
    z = np.arange(24, dtype=np.float32).reshape(4, 6)
    t = cornell_input.PaperTransform(crop=4, pad=1, shift=(0, 0), rotation_deg=0.0, out_size=3)
    out = t.render_depth(z)
    want = np.zeros((3, 3), dtype=np.float32)
    for v in range(3):
        for u in range(3):
            ci, cj = 2 * u + 1 - 1, 2 * v + 1 - 1  # canvas → crop (pad 1)
            if 0 <= ci < 4 and 0 <= cj < 4:
                want[v, u] = z[cj, 1 + ci]
    assert np.array_equal(out, want), out
    # A step edge through a 3x upscale and a rotation: only the two depths, never a blend.
    z = np.where(np.arange(20)[None, :] < 9, np.float32(-1.5), np.float32(2.0)).repeat(20, 0).astype(np.float32)
    out = cornell_input.PaperTransform(crop=20, pad=4, shift=(3, -2), rotation_deg=33.0, out_size=60).render_depth(z)
    assert set(np.unique(out).tolist()) == {-1.5, 0.0, 2.0}


@test
def check_export_with_depth_end_to_end():
    import check_export

    cfg = R2cnnConfig(**{**CPU_SMALL.__dict__, "input": "rgbd"})
    path = tmp("rgbd-e2e.safetensors")
    save_exported(seeded_model(cfg), path, CPU_SMALL_TRANSFORM)
    grasps, info = check_export.detect(path, IMAGE)
    assert info["input"] == "rgbd" and info["depth"] == DEPTH and len(grasps) > 0, info
    # The depth matters: the same network on a flat depth answers otherwise.
    flat = tmp("flat.tiff")
    from PIL import Image

    Image.fromarray(np.full((480, 640), 0.8, dtype=np.float32), mode="F").save(flat)
    other, _ = check_export.detect(path, IMAGE, depth_path=flat)
    assert [g["score"] for g in other] != [g["score"] for g in grasps]
    import shutil

    shutil.copy(IMAGE, tmp("photo.png"))  # a name with no depth file beside it
    try:
        check_export.detect(path, tmp("photo.png"))
    except ValueError as e:
        assert "give --depth" in str(e), e
    else:
        raise AssertionError("no depth was found but none was asked for")


def main():
    global TMP
    torch.set_num_threads(1)
    failures = 0
    with tempfile.TemporaryDirectory() as TMP:
        for f in TESTS:
            try:
                f()
                print(f"ok   {f.__name__}")
            except Exception:
                failures += 1
                print(f"FAIL {f.__name__}")
                traceback.print_exc()
    print(f"{len(TESTS) - failures} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
