"""pytest tests of the r2grasp Python package, against the command-line tools as reference.

A CI smoke network (configs/ci-smoke.toml, one step of training) is trained once with the
`train` binary; every answer of the package is compared with what `eval` prints or writes
for the same checkpoint and image, so the package and the CLI cannot drift apart.

Binaries: $BIN_DIR/train and $BIN_DIR/eval when BIN_DIR is set (CI: target/debug after the
test build), else `cargo run --release -p NAME --`.
"""

import json
import os
import shlex
import struct
import subprocess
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
    # The embedded depth: the table 0.68-0.74 m away, holes 0.
    assert depth.max() <= 0.74 and (depth == 0).any()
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
        d.detect(rgb, depth=depth.astype(np.int32))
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
