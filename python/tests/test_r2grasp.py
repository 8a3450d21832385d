"""pytest tests of the r2grasp Python package, against the command-line tools as reference.

A CI smoke network (configs/ci-smoke.toml, one step of training) is trained once with the
`train` binary; every answer of the package is compared with what `eval` prints or writes
for the same checkpoint and image, so the package and the CLI cannot drift apart.

Binaries: $BIN_DIR/train and $BIN_DIR/eval when BIN_DIR is set (CI: target/debug after the
test build), else `cargo run --release -p NAME --`.
"""

import json
import os
import platform
import shlex
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import r2grasp

ROOT = Path(__file__).resolve().parents[2]
IMAGE = ROOT / "data" / "cornell-synth" / "01" / "pcd0100r.png"


def tool(name):
    bin_dir = os.environ.get("BIN_DIR")
    if bin_dir:
        return [str((ROOT / bin_dir / name) if not os.path.isabs(bin_dir) else Path(bin_dir) / name)]
    return ["cargo", "run", "--quiet", "--release", "-p", name, "--"]


def run(name, *args, check=True):
    p = subprocess.run(tool(name) + [str(a) for a in args], cwd=ROOT, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"{shlex.join(tool(name) + [str(a) for a in args])} failed:\n{p.stderr}")
    return p


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke") / "run"
    run("train", "--config", "configs/ci-smoke.toml", "--set", "run.max_steps=1", "--out", out)
    return out


@pytest.fixture(scope="session")
def det(run_dir):
    return r2grasp.Detector(str(run_dir))


def cli_detect(run_dir, image, top):
    return json.loads(run("eval", "detect", "--checkpoint", run_dir, "--image", image, "--top", top).stdout)


def assert_same_grasps(ours, theirs):
    # Two empty lists would agree: the smoke network (seeded, one step) gives grasps on the
    # embedded image, and a comparison must compare some.
    assert ours, "no grasps to compare"
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert set(a) == {"x", "y", "w", "h", "angle_deg", "score"}
        for k in a:
            # Both print the same f64; the CLI goes through JSON, which round-trips f64 exactly.
            assert a[k] == b[k], (k, a, b)


def test_detect_matches_eval_detect(det, run_dir):
    rgb = r2grasp.read_image(IMAGE)
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    ours = det.detect(rgb, top=5)
    cli = cli_detect(run_dir, IMAGE, 5)
    # The seeded one-step network keeps more than five grasps above the score threshold.
    assert cli["detections"] > 5 and len(ours) == 5
    assert_same_grasps(ours, cli["grasps"])
    assert det.detect(rgb) == ours[:1]
    assert len(det.detect(rgb, top=None)) == cli["detections"]
    assert det.detect_file(IMAGE, top=5) == ours


def test_any_strides_and_threads_give_the_same_answer(det):
    rgb = r2grasp.read_image(IMAGE)
    want = det.detect(rgb, top=3)
    assert len(want) == 3
    # A Fortran-ordered copy and a BGR view flipped back: not C-contiguous, same pixels.
    assert det.detect(np.asfortranarray(rgb), top=3) == want
    bgr = rgb[:, :, ::-1]
    assert det.detect(bgr[:, :, ::-1], top=3) == want
    # The interpreter lock is released while the network runs: four threads at once.
    results = [None] * 4

    def work(i):
        results[i] = det.detect(rgb, top=3)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == [want] * 4


def test_tune_for_inference_keeps_the_grasps(det):
    # The settings change speed only: the same grasps before, on the call that fills the
    # weight cache and on one that reads it (bit for bit: the same transform, kept).
    rgb = r2grasp.read_image(IMAGE)
    want = det.detect(rgb, top=5)
    took = r2grasp.tune_for_inference()
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert took is True
    assert det.detect(rgb, top=5) == want
    assert det.detect(rgb, top=5) == want


def test_properties(det, run_dir):
    assert det.backend == "flex"
    assert Path(det.source) == run_dir / "last.ckpt"
    assert det.global_step == 1
    cfg = det.config
    assert cfg["model"]["backbone"]["depth"] == "resnet18"
    assert cfg["model"]["roi_heads"]["hidden"] == 32  # configs/ci-smoke.toml
    assert cfg["run"]["max_steps"] == 1
    assert "Detector(" in repr(det) and "resnet18" in repr(det)
    assert det.inclined_nms is True


def test_errors_are_exceptions_with_the_cli_messages(det, tmp_path):
    missing = tmp_path / "no-such-run"
    cli = run("eval", "detect", "--checkpoint", missing, "--image", IMAGE, check=False)
    assert cli.returncode != 0
    with pytest.raises(r2grasp.R2graspError) as e:
        r2grasp.Detector(str(missing))
    assert cli.stderr.strip() == f"error: {e.value}"

    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"not a checkpoint at all")
    cli = run("eval", "detect", "--checkpoint", bad, "--image", IMAGE, check=False)
    with pytest.raises(r2grasp.R2graspError) as e:
        r2grasp.Detector(bad)
    assert cli.stderr.strip() == f"error: {e.value}"

    with pytest.raises(TypeError, match=r"uint8 array of shape \(H, W, 3\), got an array of dtype float32"):
        det.detect(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(TypeError, match="got a list"):
        det.detect([[1, 2, 3]])
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\) with H, W > 0, got \(480, 640, 4\)"):
        det.detect(np.zeros((480, 640, 4), np.uint8))
    with pytest.raises(r2grasp.R2graspError, match="takes RGB input"):
        det.detect(np.zeros((480, 640, 3), np.uint8), depth=np.zeros((480, 640), np.float32))
    with pytest.raises(ValueError, match="top must be at least 1"):
        det.detect(np.zeros((480, 640, 3), np.uint8), top=0)
    # An image smaller than the model's crop: the CLI's message, from the same code.
    small = np.zeros((100, 100, 3), np.uint8)
    with pytest.raises(r2grasp.R2graspError, match="100x100"):
        det.detect(small)
    with pytest.raises(r2grasp.R2graspError, match="no-such.png"):
        r2grasp.read_image(tmp_path / "no-such.png")


DEPTH = ROOT / "data" / "cornell-synth" / "01" / "pcd0100d.tiff"


@pytest.fixture(scope="session")
def rgbd_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rgbd") / "run"
    run("train", "--config", "configs/ci-smoke.toml", "--set", "run.max_steps=1", "--set", "data.input=rgbd", "--out", out)
    return out


def test_a_depth_model_takes_depth_arrays_and_files(rgbd_run, det):
    d = r2grasp.Detector(str(rgbd_run))
    assert (d.input, det.input) == ("rgbd", "rgb")
    rgb = r2grasp.read_image(IMAGE)
    depth = r2grasp.read_depth(DEPTH)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    # The embedded depth: the table 0.68-0.75 m away, holes missing (NaN, not 0).
    assert np.nanmax(depth) <= 0.75 and np.isnan(depth).any() and not (depth == 0).any()
    ours = d.detect(rgb, depth=depth, top=3)
    # eval detect finds pcd0100d.tiff beside the image.
    assert_same_grasps(ours, cli_detect(rgbd_run, IMAGE, 3)["grasps"])
    assert d.detect_file(IMAGE, top=3) == ours
    assert d.detect_file(IMAGE, depth=DEPTH, top=3) == ours
    # float64 and strided arrays: the same values, the same answer.
    assert d.detect(rgb, depth=depth.astype(np.float64), top=3) == ours
    assert d.detect(rgb, depth=np.asfortranarray(depth), top=3) == ours
    with pytest.raises(r2grasp.R2graspError, match=r'reads data.input = "rgbd": pass the image.s depth'):
        d.detect(rgb)
    with pytest.raises(ValueError, match=r"depth has shape \(240, 640\), rgb \(480, 640, 3\)"):
        d.detect(rgb, depth=depth[:240])
    with pytest.raises(TypeError, match=r"float32 or float64 array of shape \(H, W\)"):
        d.detect(rgb, depth=np.nan_to_num(depth).astype(np.int32))
    with pytest.raises(r2grasp.R2graspError, match="takes RGB input"):
        det.detect_file(IMAGE, depth=DEPTH)
    with pytest.raises(r2grasp.R2graspError, match="no-such.tiff"):
        r2grasp.read_depth(ROOT / "no-such.tiff")


def peer_input():
    """scripts/pytorch-peer/cornell_input.py, the PyTorch peer's input code (numpy only)."""
    import importlib
    import sys

    sys.path.insert(0, str(ROOT / "scripts" / "pytorch-peer"))
    sys.dont_write_bytecode = True
    try:
        return importlib.import_module("cornell_input")
    finally:
        sys.path.pop(0)


def depth_files():
    """The embedded depth images, and the real ones of $CORNELL_SAMPLE (holes of real scans)."""
    files = sorted((ROOT / "data" / "cornell-synth").glob("*/pcd*d.tiff"))[:6]
    sample = os.environ.get("CORNELL_SAMPLE")
    if sample:
        real = sorted((ROOT / sample).rglob("pcd*d.tiff"))
        assert real, f"CORNELL_SAMPLE={sample} has no depth images"
        files += real
    elif os.environ.get("CI") == "true":
        # As in the Rust tests: CI must not pass without the real data it was meant to test.
        pytest.fail("CORNELL_SAMPLE is not set; CI=true requires the real sample")
    return files


def test_prepare_depth_is_the_peers_bit_for_bit():
    # The PyTorch peer's preparation (hole fill, standardisation), written from
    # cornell_data::depth, gives the very same float32 values as the Rust side: an exported
    # depth network sees the same input on both sides.
    ci = peer_input()
    for f in depth_files():
        raw = r2grasp.read_depth(f)
        ours = r2grasp.prepare_depth(raw)
        assert ours.shape == raw.shape and ours.dtype == np.float32
        assert np.array_equal(ours, ci.prepare_depth(raw)), f
        assert np.abs(ours).max() <= 4.0 and not np.isnan(ours).any()
    with pytest.raises(r2grasp.R2graspError, match="has no valid depth"):
        r2grasp.prepare_depth(np.zeros((4, 4), dtype=np.float32))


def test_network_input_is_the_peers(rgbd_run, det, tmp_path):
    # What the network reads, channel by channel: the colour as the test transform renders it
    # and ImageNet-normalised (as detect runs it), the depth prepared and rendered by nearest
    # neighbour; the peer's depth rendering (cornell_input.PaperTransform.render_depth) gives
    # the same values.
    ci = peer_input()
    d = r2grasp.Detector(str(rgbd_run))
    rgb, depth = r2grasp.read_image(IMAGE), r2grasp.read_depth(DEPTH)
    x = d.network_input(rgb, depth=depth)
    t = d.config["data"]
    assert x.shape == (4, t["out_size"], t["out_size"]) and x.dtype == np.float32
    transform = ci.TestTransform(t["crop"], t["test_pad"], t["out_size"], (0, 0, 0))
    z = transform.transform().render_depth(ci.prepare_depth(depth))
    assert np.array_equal(x[3], z)
    colour = det.network_input(rgb)
    assert colour.shape == (3,) + x.shape[1:] and np.array_equal(colour, x[:3])
    shown = transform.apply(rgb)[0].astype(np.float32) / np.float32(255.0)
    mean, std = np.float32([0.485, 0.456, 0.406]), np.float32([0.229, 0.224, 0.225])
    for ch in range(3):
        assert np.array_equal(colour[ch], (shown[..., ch] - mean[ch]) / std[ch]), ch
    # Exported with what it reads (scripts/pytorch-peer builds conv1 from it).
    out = tmp_path / "rgbd.safetensors"
    d.export(out)
    header, _ = read_safetensors(out)
    assert json.loads(header["__metadata__"]["model"])["input"] == "rgbd"
    assert header["backbone.conv1.weight"]["shape"] == [64, 4, 7, 7]
    with pytest.raises(r2grasp.R2graspError, match="pass the image.s depth"):
        d.network_input(rgb)
    with pytest.raises(r2grasp.R2graspError, match="takes RGB input"):
        det.network_input(rgb, depth=depth)


def test_score_matches_eval_run(det, run_dir, tmp_path):
    out = tmp_path / "eval"
    run("eval", "run", "--checkpoint", run_dir, "--out", out)
    cli = json.loads((out / "results.json").read_text())
    ours = det.score()
    for k in ("accuracy", "correct", "total", "missing", "no_grasps", "images", "protocol"):
        assert ours[k] == cli[k], k
    assert ours["scope"] == "fold 1 (image-wise) test"
    everything = det.score(all=True)
    assert everything["total"] == 40 and everything["scope"] == "all 40 images"
    # The predictions file eval run wrote, scored by the package as `eval score` does.
    s = r2grasp.score(out / "predictions.json", fold=1)
    scored = tmp_path / "scored.json"
    cli_score = run("eval", "score", "--predictions", out / "predictions.json", "--fold", "1", "--out", scored)
    assert f"({s['correct']}/{s['total']})" in cli_score.stdout
    assert s == json.loads(scored.read_text())
    with pytest.raises(ValueError, match="unknown split `diagonal`"):
        det.score(split="diagonal")
    with pytest.raises(r2grasp.R2graspError, match="no-such-dataset"):
        det.score(dataset=tmp_path / "no-such-dataset")


def read_safetensors(path):
    """(header dict, tensor bytes) of a safetensors file."""
    raw = Path(path).read_bytes()
    (size,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8 : 8 + size]), raw[8 + size :]


def test_export_matches_eval_export(det, run_dir, tmp_path):
    ours, theirs = tmp_path / "py.safetensors", tmp_path / "cli.safetensors"
    n = det.export(ours)
    run("eval", "export", "--checkpoint", run_dir, "--out", theirs)
    header, data = read_safetensors(ours)
    cli_header, cli_data = read_safetensors(theirs)
    # The same file but for the order of the header's keys (a hash map on the Rust side).
    assert header == cli_header and data == cli_data
    meta = header.pop("__metadata__")
    assert meta["format"] == "r2grasp-torch/1"
    assert json.loads(meta["model"])["backbone"] == "resnet18"
    assert len(header) == n
    # torchvision's names (scripts/pytorch-peer loads them); Linear weights as [out, in].
    assert header["backbone.layer2.0.downsample.0.weight"]["shape"] == [128, 64, 1, 1]
    assert "rpn_head.conv.0.0.weight" in header
    fc1 = [k for k in header if k.startswith("roi_heads.") and k.endswith("fc1.weight")]
    assert len(fc1) == 1 and header[fc1[0]]["shape"][0] == 32


def png16(path, values):
    """A 16-bit greyscale PNG of a uint16 (H, W) array, written by hand after the PNG
    specification (IHDR bit depth 16, colour type 0; big-endian samples; filter 0 rows)."""
    import zlib

    h, w = values.shape

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    rows = b"".join(b"\0" + values[r].astype(">u2").tobytes() for r in range(h))
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
    Path(path).write_bytes(png)


CAMERA_TOML = "fx = 600.0\nfy = 600.0\ncx = 319.5\ncy = 239.5\nwidth = 640\nheight = 480\ndepth_unit = 0.001\n"


def test_cameras_from_every_file_and_from_numbers(tmp_path):
    (tmp_path / "cam.toml").write_text(CAMERA_TOML)
    # ROS camera_calibration's ost.yaml layout; the RealSense SDK's rs2_intrinsics fields.
    (tmp_path / "ost.yaml").write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: cam\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [600.0, 0.0, 319.5, 0.0, 600.0, 239.5, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.001, 0.002, 0.05]\n"
    )
    (tmp_path / "d435.json").write_text(
        json.dumps({"width": 640, "height": 480, "ppx": 319.5, "ppy": 239.5, "fx": 600.0, "fy": 600.0,
                    "model": "Brown Conrady", "coeffs": [0, 0, 0, 0, 0]})
    )
    toml = r2grasp.Camera.from_toml(tmp_path / "cam.toml")
    ros = r2grasp.Camera.from_ros_yaml(tmp_path / "ost.yaml")
    rs = r2grasp.Camera.from_realsense_json(tmp_path / "d435.json")
    for c in (toml, ros, rs, r2grasp.Camera.read(tmp_path / "ost.yaml")):
        assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (600.0, 600.0, 319.5, 239.5, 640, 480)
    assert (toml.depth_unit, ros.depth_unit, rs.depth_unit) == (0.001, 1.0, 0.001)
    assert ros.distortion == [0.1, -0.2, 0.001, 0.002, 0.05] and toml.distortion is None
    c = r2grasp.Camera(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480, depth_unit=0.001)
    assert repr(c) == "Camera(fx=600, fy=600, cx=319.5, cy=239.5, width=640, height=480, depth_unit=0.001)"
    half = c.scaled(320, 240)
    assert (half.width, half.fx) == (320, 300.0)
    lift = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.0], [0, 0, 0, 1]]
    assert r2grasp.Camera(600, 600, 319.5, 239.5, 640, 480, extrinsics=lift).extrinsics[2][3] == 1.0
    with pytest.raises(ValueError, match="fx"):
        r2grasp.Camera(fx=0.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)
    with pytest.raises(ValueError, match="rigid"):
        r2grasp.Camera(600, 600, 319.5, 239.5, 640, 480, extrinsics=[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    (tmp_path / "bad.toml").write_text(CAMERA_TOML.replace("fx = 600.0\n", ""))
    with pytest.raises(r2grasp.R2graspError, match=r"bad.toml.*fx"):
        r2grasp.Camera.from_toml(tmp_path / "bad.toml")
    g = r2grasp.Gripper(0.085, 0.02, 0.04)
    assert (g.max_opening, g.jaw_width, g.finger_depth) == (0.085, 0.02, 0.04)
    (tmp_path / "g.toml").write_text("max_opening = 0.085\njaw_width = 0.02\nfinger_depth = 0.04\n")
    assert r2grasp.Gripper.read(tmp_path / "g.toml").max_opening == 0.085
    with pytest.raises(ValueError, match="max_opening must be finite and positive"):
        r2grasp.Gripper(-1.0, 0.02, 0.04)


def test_read_depth_in_the_units_cameras_write(tmp_path):
    mm = np.full((480, 640), 700, np.uint16)
    mm[:10, :10] = 0
    png16(tmp_path / "d.png", mm)
    # NumPy's own .npy writer, for both dtypes the reader takes.
    np.save(tmp_path / "u.npy", mm)
    np.save(tmp_path / "f.npy", (mm * 0.001).astype(np.float32))
    cam = r2grasp.Camera(600, 600, 319.5, 239.5, 640, 480, depth_unit=0.001)
    for path in ("d.png", "u.npy"):
        d = r2grasp.read_depth(tmp_path / path, camera=cam)
        assert d.dtype == np.float32 and d.shape == (480, 640)
        assert d[100, 100] == np.float32(0.7) and np.isnan(d[:10, :10]).all()
        assert np.isnan(d).sum() == 100
        assert np.array_equal(r2grasp.read_depth(tmp_path / path, depth_unit=0.001), d, equal_nan=True)
        with pytest.raises(r2grasp.R2graspError, match="integer depth units: pass depth_unit="):
            r2grasp.read_depth(tmp_path / path)
    f = r2grasp.read_depth(tmp_path / "f.npy")
    assert f[100, 100] == np.float32(0.7) and np.isnan(f[:10, :10]).all()
    with pytest.raises(ValueError, match="not both"):
        r2grasp.read_depth(tmp_path / "f.npy", depth_unit=0.001, camera=cam)
    (tmp_path / "x.jpg").write_bytes(b"x")
    with pytest.raises(r2grasp.R2graspError, match=r"x.jpg.*not a depth format"):
        r2grasp.read_depth(tmp_path / "x.jpg")


def test_pose_of_a_rectangle_is_the_pinhole_closed_form():
    # A table 0.8 m from a camera of fx = fy = 600 without distortion: a 60 px opening at
    # pixel centre (320.5, 240.5) (OpenCV's (320, 240)) is 0.08 m wide, at
    # ((320 - 319.5)·0.8/600, (240 - 239.5)·0.8/600, 0.8), turned about the optical axis only.
    cam = r2grasp.Camera(600, 600, 319.5, 239.5, 640, 480)
    depth = np.full((480, 640), 0.8, np.float32)
    g = {"x": 320.5, "y": 240.5, "w": 60.0, "h": 20.0, "angle_deg": 0.0}
    p = r2grasp.pose(g, depth, cam, gripper=r2grasp.Gripper(0.05, 0.02, 0.04))
    z = float(np.float32(0.8))
    assert p["depth_m"] == z
    assert abs(p["width_m"] - 60 * z / 600) < 1e-12
    assert np.allclose(p["pose"]["position_m"], [0.5 * z / 600, 0.5 * z / 600, z], atol=1e-12)
    assert np.allclose(p["pose"]["rotation"], np.eye(3), atol=1e-12)
    assert p["fits_gripper"] is False
    # Any turn on screen is a turn about the optical axis: the closing axis follows it.
    p30 = r2grasp.pose(dict(g, angle_deg=30.0), depth, cam, normal=True)
    x_col = np.array(p30["pose"]["rotation"])[:, 0]
    # 30° counter-clockwise on screen, y down: (cos 30°, −sin 30°, 0).
    assert np.allclose(x_col, [np.cos(np.pi / 6), -np.sin(np.pi / 6), 0], atol=1e-6)
    holes = depth.copy()
    holes[:] = np.nan
    assert r2grasp.pose(g, holes, cam)["no_pose"].startswith("no valid depth reading")
    with pytest.raises(ValueError, match=r"depth has shape \(240, 640\), the camera is 640x480"):
        r2grasp.pose(g, depth[:240], cam)
    with pytest.raises(ValueError, match="grasp has no `w`"):
        r2grasp.pose({"x": 1, "y": 2}, depth, cam)


def test_detect_with_a_camera_matches_eval_detect(det, run_dir, tmp_path):
    rgb = r2grasp.read_image(IMAGE)
    (tmp_path / "cam.toml").write_text(CAMERA_TOML)
    mm = np.full((480, 640), 700, np.uint16)
    mm[200:220, 300:330] = 0  # a hole under the middle of the image
    png16(tmp_path / "d.png", mm)
    cam = r2grasp.Camera.from_toml(tmp_path / "cam.toml")
    depth = r2grasp.read_depth(tmp_path / "d.png", camera=cam)
    # A gripper that opens to the median width of all the grasps: some fit, some do not.
    widths = sorted(g["width_m"] for g in det.detect(rgb, depth=depth, top=None, camera=cam))
    max_opening = widths[len(widths) // 2]
    (tmp_path / "g.toml").write_text(f"max_opening = {max_opening!r}\njaw_width = 0.02\nfinger_depth = 0.04\n")
    grip = r2grasp.Gripper.read(tmp_path / "g.toml")
    ours = det.detect(rgb, depth=depth, top=5, camera=cam, gripper=grip)
    cli = json.loads(run("eval", "detect", "--checkpoint", run_dir, "--image", IMAGE, "--top", 5,
                         "--camera", tmp_path / "cam.toml", "--depth", tmp_path / "d.png",
                         "--gripper", tmp_path / "g.toml").stdout)
    assert len(ours) == 5 and ours == cli["grasps"]
    plain = det.detect(rgb, top=5)
    for g, p in zip(ours, plain):
        assert {k: g[k] for k in p} == p
        assert abs(g["width_m"] - g["w"] * g["depth_m"] / 600.0) < 1e-12
        assert g["fits_gripper"] == (g["width_m"] <= max_opening)
    assert det.detect_file(IMAGE, depth=tmp_path / "d.png", top=5, camera=cam, gripper=grip) == ours
    # only_fitting: the ones that fit, in order, before the top 5 are taken.
    everything = det.detect(rgb, depth=depth, top=None, camera=cam, gripper=grip)
    fitting = [g for g in everything if g.get("fits_gripper") is not False]
    assert 0 < len(fitting) < len(everything)
    assert det.detect(rgb, depth=depth, top=5, camera=cam, gripper=grip, only_fitting=True) == fitting[:5]
    # Refusals.
    with pytest.raises(ValueError, match="pass depth= too"):
        det.detect(rgb, camera=cam)
    with pytest.raises(ValueError, match="need camera="):
        det.detect(rgb, gripper=grip)
    with pytest.raises(ValueError, match="only_fitting=True needs gripper="):
        det.detect(rgb, depth=depth, camera=cam, only_fitting=True)
    with pytest.raises(ValueError, match="640x480 but the camera was calibrated at 320x240"):
        det.detect(rgb, depth=depth, camera=cam.scaled(320, 240))


def robot_move_to(matrix):
    """Stands in for a robot's "move the gripper to this pose" call (no robot SDK needed)."""
    m = np.asarray(matrix)
    assert m.shape == (4, 4) and np.allclose(m[3], [0, 0, 0, 1])
    return m


def test_the_readme_hand_to_robot_example(det, tmp_path):
    # The README's example, run: the best pose as a 4x4 matrix, in the base frame with
    # extrinsics (here a camera 1 m above the base looking straight down).
    down = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    cam = r2grasp.Camera(600, 600, 319.5, 239.5, 640, 480, depth_unit=0.001, extrinsics=down)
    rgb = r2grasp.read_image(IMAGE)
    depth = np.full((480, 640), 0.7, np.float32)
    best = det.detect(rgb, depth=depth, camera=cam)[0]
    p = best["base_pose"]
    matrix = np.eye(4)
    matrix[:3, :3] = p["rotation"]
    matrix[:3, 3] = p["position_m"]
    m = robot_move_to(matrix)
    # The table point 0.7 m below the camera is 0.3 m above the base; the approach points down.
    assert abs(m[2, 3] - (1.0 - float(np.float32(0.7)))) < 1e-9
    assert np.allclose(m[:3, 2], [0, 0, -1], atol=1e-12)
