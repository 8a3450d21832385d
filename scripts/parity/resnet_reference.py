#!/usr/bin/env python3
"""Reference outputs for the ResNet C4 parity test (crates/r2cnn-model/tests/resnet_parity.rs).

Builds torchvision's resnet18 and resnet50 with DETERMINISTIC weights from a formula that the
Rust test re-implements bit for bit (so no weights are committed), runs the C4 trunk
(conv1 .. layer3, eval mode = frozen batch norm) on a formula input, and writes:

  crates/r2cnn-model/tests/fixtures/resnet_parity.json   key list with shapes, torch versions,
                                                         output shapes and summary statistics
  crates/r2cnn-model/tests/fixtures/resnet{18,50}_c4.f32 the C4 outputs, little-endian float32
  crates/r2cnn-model/tests/fixtures/resnet18_partial.pth a real torch.save() checkpoint with a
                                                         few formula tensors, to test .pth reading

Run (torch is only needed here, never in CI):
    python3 -m venv /opt/torchenv && /opt/torchenv/bin/pip install torch torchvision
    /opt/torchenv/bin/python scripts/parity/resnet_reference.py

The formula, for a tensor named KEY with n elements (C order), i = 0..n-1:
    seed = FNV-1a 32-bit hash of KEY's UTF-8 bytes
    x    = fmix32((i * 0x9E3779B1 + seed) mod 2^32)          (MurmurHash3's finaliser)
    f    = x / 2^32 * 2 - 1                                  in [-1, 1), float64
    conv weight [o, i, kh, kw]: sqrt(6 / (i*kh*kw)) * f      (Kaiming-uniform scale)
    *.weight (1-D, batch norm): 1 + 0.2 f     *.bias: 0.1 f
    *.running_mean: 0.1 f                     *.running_var: 1 + 0.25 f
    fc.weight / fc.bias: 0.01 f               input (key "input"): f
each computed in float64 and rounded once to float32.
"""
import json
import os
import sys

import numpy as np
import torch
import torchvision

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
OUT = os.path.join(ROOT, "crates", "r2cnn-model", "tests", "fixtures")
INPUT_SHAPE = (1, 3, 64, 80)


def fnv1a32(key: str) -> int:
    h = 0x811C9DC5
    for b in key.encode("utf-8"):
        h ^= b
        h = (h * 0x01000193) & 0xFFFFFFFF
    return h


def unit(key: str, n: int) -> np.ndarray:
    i = np.arange(n, dtype=np.uint64)
    m = np.uint64(0xFFFFFFFF)
    x = (i * np.uint64(0x9E3779B1) + np.uint64(fnv1a32(key))) & m
    x ^= x >> np.uint64(16)
    x = (x * np.uint64(0x85EBCA6B)) & m
    x ^= x >> np.uint64(13)
    x = (x * np.uint64(0xC2B2AE35)) & m
    x ^= x >> np.uint64(16)
    return x.astype(np.float64) / 4294967296.0 * 2.0 - 1.0


def formula(key: str, shape) -> np.ndarray:
    n = int(np.prod(shape)) if len(shape) else 1
    f = unit(key, n)
    if key == "input":
        v = f
    elif key.startswith("fc."):
        v = 0.01 * f
    elif len(shape) == 4:
        fan_in = shape[1] * shape[2] * shape[3]
        v = np.sqrt(6.0 / fan_in) * f
    elif key.endswith("running_mean"):
        v = 0.1 * f
    elif key.endswith("running_var"):
        v = 1.0 + 0.25 * f
    elif key.endswith(".weight"):
        v = 1.0 + 0.2 * f
    elif key.endswith(".bias"):
        v = 0.1 * f
    else:
        raise ValueError(f"no formula for {key} {shape}")
    return v.astype(np.float32).reshape(shape)


def formula_model(name: str):
    model = getattr(torchvision.models, name)(weights=None)
    sd = model.state_dict()
    new = {}
    for k, t in sd.items():
        if k.endswith("num_batches_tracked"):
            new[k] = t
        else:
            new[k] = torch.from_numpy(formula(k, tuple(t.shape)))
    model.load_state_dict(new)
    return model.eval(), new


def c4(model, x):
    m = model
    with torch.no_grad():
        y = m.maxpool(m.relu(m.bn1(m.conv1(x))))
        return m.layer3(m.layer2(m.layer1(y)))


def main():
    torch.set_num_threads(1)
    os.makedirs(OUT, exist_ok=True)
    x = torch.from_numpy(formula("input", INPUT_SHAPE))
    meta = {
        "generator": "scripts/parity/resnet_reference.py",
        "torch": torch.__version__,
        "torchvision": torchvision.__version__,
        "input_shape": list(INPUT_SHAPE),
        "models": {},
    }
    for name in ["resnet18", "resnet50"]:
        model, sd = formula_model(name)
        y = c4(model, x)
        y.numpy().astype("<f4").tofile(os.path.join(OUT, f"{name}_c4.f32"))
        keys = [[k, list(t.shape)] for k, t in sd.items() if not k.endswith("num_batches_tracked")
                and not k.startswith("layer4.")]
        # fc is not part of C4: keep it in the key list so the loader must ignore it.
        meta["models"][name] = {
            "keys": keys,
            "output_shape": list(y.shape),
            "output_mean": float(y.mean()),
            "output_std": float(y.std()),
            "output_max_abs": float(y.abs().max()),
        }
        print(name, tuple(y.shape), "mean %.5f std %.5f max %.5f" % (y.mean(), y.std(), y.abs().max()))
        if name == "resnet18":
            partial = {k: sd[k] for k in ["conv1.weight", "bn1.weight", "bn1.bias", "bn1.running_mean",
                                          "bn1.running_var", "bn1.num_batches_tracked",
                                          "layer2.0.downsample.0.weight", "layer2.0.downsample.1.weight",
                                          "layer2.0.downsample.1.bias", "layer2.0.downsample.1.running_mean",
                                          "layer2.0.downsample.1.running_var"]}
            torch.save(partial, os.path.join(OUT, "resnet18_partial.pth"))
    with open(os.path.join(OUT, "resnet_parity.json"), "w") as f:
        json.dump(meta, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
