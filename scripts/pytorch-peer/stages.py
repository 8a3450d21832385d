#!/usr/bin/env python3
"""Per-stage inference times of the PyTorch peer, at the granularity of
`cargo bench -p r2cnn-model --bench inference` (backbone layer by layer, RPN head, proposal
selection, RoI head split into the 1x1 reduction, RoIAlign x3 and fc1), so the two sides can be
compared stage by stage.

    /opt/torchenv/bin/python scripts/pytorch-peer/stages.py [--threads 2] [--weights W.safetensors]

Medians of --reps timed calls after 2 warm-up calls, under torch.no_grad(), on image 100 of the
embedded data at --size. With --weights (from `side_by_side --save-weights`) the peer holds our
seed-0 weights, so the proposal count matches ours.
"""

import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--weights", help="safetensors from `side_by_side --save-weights`")
    a = ap.parse_args()

    import torch
    import torch.nn.functional as F

    torch.set_num_threads(a.threads)
    torch.set_num_interop_threads(1)
    torch.manual_seed(0)
    import cornell_input
    import peer
    from r2cnn import R2cnn, anchor_grid, images_to_tensor, load_burn_weights

    model = R2cnn()
    if a.weights:
        load_burn_weights(model, a.weights)
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    image, _ = cornell_input.load(peer.DEFAULT_DATA, 100, a.size)
    x = images_to_tensor([image])
    b, rh = model.backbone, model.roi_heads

    def timed(f):
        for _ in range(2):
            f()
        times = []
        for _ in range(a.reps):
            t = time.perf_counter()
            f()
            times.append(time.perf_counter() - t)
        return statistics.median(times)

    def stem(t):
        return b.maxpool(b.relu(b.bn1(b.conv1(t))))

    with torch.no_grad():
        s = stem(x)
        l1 = b.layer1(s)
        l2 = b.layer2(l1)
        l3 = b.layer3(l2)
        obj, deltas, fh, fw = model._rpn(l3)
        anchors = anchor_grid(fh, fw, model.cfg)
        props = model._proposals(anchors, obj[0], deltas[0], (a.size, a.size), False)
        reduced = F.relu(rh.reduce(l3))

        def pooled():
            return rh.pool(reduced, [props.float()])

        flat = pooled()
        rows = [
            ("whole forward_infer", lambda: model.forward_infer(x)),
            ("backbone", lambda: b(x)),
            ("  stem (conv1, bn, relu, pool)", lambda: stem(x)),
            ("  layer1", lambda: b.layer1(s)),
            ("  layer2", lambda: b.layer2(l1)),
            ("  layer3", lambda: b.layer3(l2)),
            ("RPN head", lambda: model._rpn(l3)),
            ("proposal selection", lambda: model._proposals(anchors, obj[0], deltas[0], (a.size, a.size), False)),
            ("RoI head", lambda: rh(l3, [props.float()])),
            ("  1x1 reduction + relu", lambda: F.relu(rh.reduce(l3))),
            ("  RoIAlign x3", pooled),
            (f"  fc1 + relu ({flat.shape[0]} RoIs)", lambda: F.relu(rh.fc1(flat))),
        ]
        print(f"PyTorch peer inference stages, 1x3x{a.size}x{a.size}, {a.threads} threads, torch {torch.__version__}")
        for name, f in rows:
            print(f"  {name:<34} {timed(f):.3f} s")


if __name__ == "__main__":
    main()
