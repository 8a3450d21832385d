"""R2CNN for grasps in PyTorch/torchvision: the same architecture, configuration, targets,
losses and decoding as the Rust crate `r2cnn-model` (crates/r2cnn-model/src/), for side-by-side
benchmarks. Each piece names the Rust file it mirrors.

torchvision pieces used: resnet18/34/50/101 (conv1 .. layer3) with ops.misc.FrozenBatchNorm2d,
detection.rpn.RPNHead, detection._utils.BoxCoder and BalancedPositiveNegativeSampler,
ops.box_iou / nms / clip_boxes_to_image / roi_align. Written here: anchors (cell-centred, as
ours), the IoU matcher (ours), proposal selection, the RoI head, the losses, rotated box
coding and inclined NMS (rotated.py). Host-side box arithmetic is float64, as the Rust host
code; tensors entering the network are float32.

Devices: forward_train / forward_infer run where the images are (`images.device`, with the
model moved there too). Every tensor they make (anchors, labels, index tensors, targets) is
made on that device; the two pieces done in numpy on purpose, the ground truths' bounding
boxes and inclined NMS, run on the host and their results are moved explicitly.
`test_device.py` checks that nothing lands on the default device.
"""

import json
import math
import os
import struct
from collections import OrderedDict
from dataclasses import dataclass, fields

import numpy as np
import torch
import torch.nn.functional as F
import torchvision
from torch import nn
from torchvision.models.detection import _utils as det_utils
from torchvision.models.detection.rpn import RPNHead
from torchvision.ops import box_iou, clip_boxes_to_image, nms, roi_align
from torchvision.ops.misc import FrozenBatchNorm2d

from rotated import bounding_boxes, rotated_nms

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
BBOX_XFORM_CLIP = math.log(1000.0 / 16)


BACKBONES = ("resnet18", "resnet34", "resnet50", "resnet101")

# cornell_data::depth::InputKind: data.input -> channels of the network input (input.rs).
INPUTS = {"rgb": 3, "rgd": 3, "rgbd": 4, "depth": 1}
# cornell_data::depth::RGD_Z_RANGE: rgd maps z in [-3, 3] onto blue's [0, 1].
RGD_Z_RANGE = 3.0


@dataclass
class R2cnnConfig:
    """Defaults = R2cnnConfig::new() in model.rs (the paper's)."""

    # backbone/mod.rs ResNetC4Config
    backbone: str = "resnet50"  # ResNetDepth::torchvision_name
    # data.input (InputKind): which channels conv1 reads; optional in the `model` metadata
    # (files from before depth inputs were exported say nothing and are rgb).
    input: str = "rgb"
    norm_groups: int = 0  # 0 = FrozenBatchNorm2d everywhere (the only kind the peer builds)
    trainable_layers: int = 2  # layer2 + layer3 train
    # anchors.rs
    scales: tuple = (4.0, 8.0, 16.0, 32.0)
    ratios: tuple = (0.5, 1.0, 2.0)  # h / w
    stride: int = 16
    # rpn/mod.rs RpnConfig
    pre_nms_top_n_train: int = 2000
    post_nms_top_n_train: int = 2000
    pre_nms_top_n_test: int = 1000
    post_nms_top_n_test: int = 300
    rpn_nms_thresh: float = 0.7
    rpn_fg_iou_thresh: float = 0.7
    rpn_bg_iou_thresh: float = 0.3
    rpn_batch_size_per_image: int = 256
    rpn_positive_fraction: float = 0.5
    rpn_min_size: float = 1.0
    rpn_smooth_l1_beta: float = 1.0 / 9.0
    # roi_heads/mod.rs RoiHeadsConfig
    reduce_channels: int = 256
    hidden: int = 1024
    pooled_sizes: tuple = ((7, 7), (3, 11), (11, 3))  # (h, w)
    sampling_ratio: int = 2
    roi_fg_iou_thresh: float = 0.5
    roi_bg_iou_thresh: float = 0.5
    roi_batch_size_per_image: int = 128
    roi_positive_fraction: float = 0.25
    roi_smooth_l1_beta: float = 1.0 / 9.0
    score_thresh: float = 0.05
    nms_thresh: float = 0.3
    detections_per_img: int = 100
    # box_coder.rs
    rpn_weights: tuple = (1.0, 1.0, 1.0, 1.0)
    roi_weights: tuple = (10.0, 10.0, 5.0, 5.0)
    rotated_weights: tuple = (10.0, 10.0, 5.0, 5.0, 1.0)
    # model.rs
    lambda_rpn_reg: float = 1.0
    lambda_hbox: float = 1.0
    lambda_rbox: float = 1.0
    inclined_nms: bool = True

    @property
    def in_channels(self):
        """InputKind::channels: conv1's input channels."""
        if self.input not in INPUTS:
            raise ValueError(f"unknown input {self.input!r}: expected one of {', '.join(INPUTS)}")
        return INPUTS[self.input]

    @property
    def anchors_per_cell(self):
        return len(self.scales) * len(self.ratios)

    @property
    def c4_channels(self):
        """ResNetDepth::c4_channels: 256 for the basic-block nets, 1024 for the bottlenecks."""
        return c4_channels(self.backbone)


def images_to_tensor(images, device=None, depths=None, input="rgb"):
    """uint8 [H, W, 3] arrays (and, for a depth input, prepared float32 [H, W] depth `z`,
    cornell_input.prepare_depth) -> float32 [N, C, H, W] as detector::input::input_tensor
    does, with the same f32 operations:

    | input | channels |
    |---|---|
    | rgb | R, G, B, each (v / 255 - mean) / std (ImageNet) |
    | rgd | R, G, and blue <- (clamp(0.5 + z / 6, 0, 1) - mean_B) / std_B |
    | rgbd | R, G, B, z |
    | depth | z |

    Normalised on the host on purpose, then moved to `device` (default: stay on the CPU), so
    every device gets the very same input bits (a CUDA division by a scalar multiplies by
    its reciprocal, which can differ in the last place)."""
    if input not in INPUTS:
        raise ValueError(f"unknown input {input!r}: expected one of {', '.join(INPUTS)}")
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255.0
    mean = torch.tensor(IMAGENET_MEAN, device="cpu").view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device="cpu").view(1, 3, 1, 1)
    x = (x - mean) / std
    if input != "rgb":
        if depths is None or len(depths) != len(images):
            raise ValueError(f"input {input!r} needs one prepared depth image per colour image")
        z = np.stack([np.asarray(d, dtype=np.float32) for d in depths])
        if z.shape != (x.shape[0], x.shape[2], x.shape[3]):
            raise ValueError(f"depth images {list(z.shape[1:])} do not match the colour images {list(x.shape[2:])}")
        z = torch.from_numpy(z).unsqueeze(1)
        if input == "rgd":
            blue = (torch.clamp(0.5 + z / (2.0 * RGD_Z_RANGE), 0.0, 1.0) - IMAGENET_MEAN[2]) / IMAGENET_STD[2]
            x = torch.cat([x[:, :2], blue], 1)
        elif input == "rgbd":
            x = torch.cat([x, z], 1)
        else:
            x = z
    x = x.contiguous()
    return x if device is None else x.to(device)


# ---------------------------------------------------------------- backbone/mod.rs


def c4_channels(backbone):
    if backbone not in BACKBONES:
        raise ValueError(f"unknown backbone {backbone!r}: expected one of {', '.join(BACKBONES)}")
    return 256 if backbone in ("resnet18", "resnet34") else 1024


def resnet_c4(trainable_layers=2, backbone="resnet50", norm_groups=0, in_channels=3):
    """torchvision ResNet-18/34/50/101 conv1 .. layer3 (stride 16; 256 channels for the
    basic-block nets, 1024 for the bottleneck ones), FrozenBatchNorm2d everywhere (eps 1e-5,
    as backbone::Norm). Convolutions get PyTorch's default init (kaiming-uniform, bound
    1/sqrt(fan_in)), which is Burn's Conv2dConfig default and so what the Rust model starts
    from; torchvision's own ResNet init (kaiming-normal, fan-out) is replaced.

    Block layout as backbone/mod.rs: a downsample branch (1x1 conv + norm, torchvision's
    `downsample.0` / `.1`) where the stride or the channel count changes, so resnet18/34 have
    none in layer1 and resnet50/101 have one in layer1.0; bottlenecks carry the stride on the
    3x3 conv2 (v1.5), as torchvision. conv1 reads `in_channels` (InputKind::channels; torchvision's
    7x7 stride-2 conv without bias, its input channels changed)."""
    c4_channels(backbone)  # validates the name
    if norm_groups != 0:
        raise ValueError(
            f"norm_groups = {norm_groups}: the peer builds frozen batch norm only (norm_groups = 0); "
            "group norm is not mirrored here"
        )
    if not 0 <= trainable_layers <= 4:
        raise ValueError(f"trainable_layers is 0..=4, got {trainable_layers}")
    r = getattr(torchvision.models, backbone)(weights=None, norm_layer=FrozenBatchNorm2d)
    if in_channels != 3:
        r.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
    body = nn.Sequential(
        OrderedDict(
            conv1=r.conv1,
            bn1=r.bn1,
            relu=r.relu,
            maxpool=r.maxpool,
            layer1=r.layer1,
            layer2=r.layer2,
            layer3=r.layer3,
        )
    )
    for m in body.modules():
        if isinstance(m, nn.Conv2d):
            m.reset_parameters()
    # Stage k (0 = stem, 1..3 = layer k) trains iff k + trainable_layers >= 4.
    stages = {0: [body.conv1], 1: [body.layer1], 2: [body.layer2], 3: [body.layer3]}
    for k, mods in stages.items():
        if k + trainable_layers < 4:
            for m in mods:
                m.requires_grad_(False)
    return body


# ---------------------------------------------------------------- anchors.rs


def anchor_grid(height, width, cfg, device=None):
    """[H*W*A, 4] float64 anchors ordered (y, x, anchor); base anchors scale-major then ratio,
    side 16*s, w = side / sqrt(r), h = w * r; centred at ((x + 0.5) * stride, (y + 0.5) * stride).
    (torchvision's AnchorGenerator is not used: it centres on x * stride, rounds the base
    anchors and orders them ratio-major.) Made on `device` (the model passes its input's)."""
    base = []
    for s in cfg.scales:
        side = 16.0 * s
        for r in cfg.ratios:
            w = side / math.sqrt(r)
            base.append((w, w * r))
    base = torch.tensor(base, dtype=torch.float64, device=device)  # [A, 2]
    st = float(cfg.stride)
    ys = (torch.arange(height, dtype=torch.float64, device=device) + 0.5) * st
    xs = (torch.arange(width, dtype=torch.float64, device=device) + 0.5) * st
    cy, cx = torch.meshgrid(ys, xs, indexing="ij")
    c = torch.stack([cx, cy], -1).reshape(-1, 1, 2)  # [H*W, 1, 2]
    half = base[None] / 2
    return torch.cat([c - half, c + half], -1).reshape(-1, 4)


# ---------------------------------------------------------------- matcher.rs


def match(iou, fg_thresh, bg_thresh, allow_low_quality):
    """iou [G, R] -> [R] int64: ground-truth index, -1 background, -2 ignored. As ours (and
    torchvision's Matcher), except that a ground truth whose best overlap is 0 promotes
    nothing under allow_low_quality (torchvision would promote every box it touches at 0)."""
    r = iou.shape[1]
    if iou.shape[0] == 0:
        return torch.full((r,), -1, dtype=torch.int64, device=iou.device)
    best, best_gt = iou.max(0)  # ties: first (lowest) ground truth
    m = best_gt.clone()
    m[best < bg_thresh] = -1
    m[(best >= bg_thresh) & (best < fg_thresh)] = -2
    if allow_low_quality:
        hq = iou.max(1).values[:, None]
        promote = ((iou == hq) & (hq > 0)).any(0)
        m[promote] = best_gt[promote]
    return m


def sample(matches, batch_size, positive_fraction):
    """torchvision's BalancedPositiveNegativeSampler (sampler.rs): (positive idx, negative idx)."""
    labels = torch.where(matches >= 0, 1, torch.where(matches == -1, 0, -1))
    sampler = det_utils.BalancedPositiveNegativeSampler(batch_size, positive_fraction)
    pos, neg = sampler([labels])
    return torch.where(pos[0])[0], torch.where(neg[0])[0]


# ---------------------------------------------------------------- box_coder.rs


def encode_rotated(ref, rects, weights):
    """Rotated targets of rects [K, 5] against axis-aligned ref [K, 4] (float64): centre by
    the proposal's width and height, both sides by its mean side s = sqrt(w_p * h_p), theta in
    radians (box_coder.rs RotatedBoxCoder)."""
    wx, wy, ww, wh, wt = weights
    wa, ha = ref[:, 2] - ref[:, 0], ref[:, 3] - ref[:, 1]
    xa, ya = ref[:, 0] + 0.5 * wa, ref[:, 1] + 0.5 * ha
    s = torch.sqrt(wa * ha)
    return torch.stack(
        [
            wx * (rects[:, 0] - xa) / wa,
            wy * (rects[:, 1] - ya) / ha,
            ww * torch.log(rects[:, 2] / s),
            wh * torch.log(rects[:, 3] / s),
            wt * rects[:, 4],
        ],
        1,
    )


def decode_rotated(ref, d, weights):
    """Inverse of encode_rotated; theta wrapped into [-pi/2, pi/2)."""
    wx, wy, ww, wh, wt = weights
    wa, ha = ref[:, 2] - ref[:, 0], ref[:, 3] - ref[:, 1]
    xa, ya = ref[:, 0] + 0.5 * wa, ref[:, 1] + 0.5 * ha
    s = torch.sqrt(wa * ha)
    t = d[:, 4] / wt
    t = torch.remainder(t + math.pi / 2, math.pi) - math.pi / 2
    t = torch.where(t >= math.pi / 2, t - math.pi, t)
    return torch.stack(
        [
            xa + d[:, 0] / wx * wa,
            ya + d[:, 1] / wy * ha,
            s * torch.exp(torch.clamp(d[:, 2] / ww, max=BBOX_XFORM_CLIP)),
            s * torch.exp(torch.clamp(d[:, 3] / wh, max=BBOX_XFORM_CLIP)),
            t,
        ],
        1,
    )


# ---------------------------------------------------------------- loss.rs


def angle_residual(pred, target, weight):
    period = math.pi * weight
    d = pred - target
    return d - torch.round(d / period).detach() * period


def smooth_l1_sum(diff, beta):
    return F.smooth_l1_loss(diff, torch.zeros_like(diff), beta=beta, reduction="sum")


# ---------------------------------------------------------------- roi_heads/mod.rs


class RoiHeads(nn.Module):
    def __init__(self, in_channels, cfg):
        super().__init__()
        # reduce_channels 0 = no 1x1 reduction (and no ReLU): RoIAlign on C4 itself, as
        # RoiHeadsConfig::init (then there are no roi_heads.reduce.* keys).
        c = cfg.reduce_channels or in_channels
        bins = sum(h * w for h, w in cfg.pooled_sizes)
        # Burn default init = PyTorch default
        self.reduce = nn.Conv2d(in_channels, c, 1) if cfg.reduce_channels else None
        self.fc1 = nn.Linear(c * bins, cfg.hidden)
        self.fc2 = nn.Linear(cfg.hidden, cfg.hidden)
        self.cls_score = nn.Linear(cfg.hidden, 2)
        self.hbox_pred = nn.Linear(cfg.hidden, 4)
        self.rbox_pred = nn.Linear(cfg.hidden, 5)
        # Ours: Initializer::Normal for the three predictors, weight and bias alike.
        for lin, std in ((self.cls_score, 0.01), (self.hbox_pred, 0.001), (self.rbox_pred, 0.001)):
            nn.init.normal_(lin.weight, std=std)
            nn.init.normal_(lin.bias, std=std)
        self.pooled_sizes = cfg.pooled_sizes
        self.sampling_ratio = cfg.sampling_ratio
        self.spatial_scale = 1.0 / cfg.stride

    def pool(self, f, boxes):
        """RoIAlign of the reduced features f at each pooled size, flattened and concatenated:
        [R, C·Σ h·w] (roi_align.rs, RoiHeads::forward)."""
        pooled = [
            roi_align(
                f,
                boxes,
                output_size=(ph, pw),
                spatial_scale=self.spatial_scale,
                sampling_ratio=self.sampling_ratio,
                aligned=True,
            ).flatten(1)
            for ph, pw in self.pooled_sizes
        ]
        return torch.cat(pooled, 1)

    def forward(self, features, boxes):
        """features [N, C4, H, W], boxes: N float32 [R_i, 4] -> logits [R, 2], hbox [R, 4],
        rbox [R, 5], rows image-major."""
        if self.reduce is not None:
            features = F.relu(self.reduce(features))
        x = self.pool(features, boxes)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.cls_score(x), self.hbox_pred(x), self.rbox_pred(x)


# ---------------------------------------------------------------- model.rs


class R2cnn(nn.Module):
    def __init__(self, cfg=None):
        super().__init__()
        self.cfg = cfg or R2cnnConfig()
        c4 = self.cfg.c4_channels
        self.backbone = resnet_c4(
            self.cfg.trainable_layers, self.cfg.backbone, self.cfg.norm_groups, self.cfg.in_channels
        )
        # torchvision's RPNHead: conv3x3 + ReLU, 1x1 cls_logits and bbox_pred, normal(0.01)
        # weights and zero biases, as rpn/mod.rs RpnHead::new.
        self.rpn_head = RPNHead(c4, self.cfg.anchors_per_cell)
        self.roi_heads = RoiHeads(c4, self.cfg)
        self.rpn_coder = det_utils.BoxCoder(self.cfg.rpn_weights, BBOX_XFORM_CLIP)
        self.roi_coder = det_utils.BoxCoder(self.cfg.roi_weights, BBOX_XFORM_CLIP)

    def _rpn(self, features):
        n, _, h, w = features.shape
        logits, deltas = self.rpn_head([features])
        a = logits[0].shape[1]
        obj = logits[0].permute(0, 2, 3, 1).reshape(n, h * w * a)
        d = deltas[0].reshape(n, a, 4, h, w).permute(0, 3, 4, 1, 2).reshape(n, h * w * a, 4)
        return obj, d, h, w

    def _proposals(self, anchors, obj, deltas, image_size, training):
        """rpn/mod.rs select_proposals on one image: float64 [P, 4], best first."""
        cfg = self.cfg
        pre, post = (
            (cfg.pre_nms_top_n_train, cfg.post_nms_top_n_train)
            if training
            else (cfg.pre_nms_top_n_test, cfg.post_nms_top_n_test)
        )
        scores = obj.detach().double()
        top = torch.topk(scores, min(pre, scores.numel())).indices
        scores = scores[top]
        boxes = self.rpn_coder.decode_single(deltas.detach().double()[top], anchors[top])
        img_w, img_h = image_size
        boxes = clip_boxes_to_image(boxes, (img_h, img_w))
        bw, bh = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        ok = (bw >= cfg.rpn_min_size) & (bh >= cfg.rpn_min_size) & torch.isfinite(scores)
        boxes, scores = boxes[ok], scores[ok]
        keep = nms(boxes, scores, cfg.rpn_nms_thresh)[:post]
        return boxes[keep]

    def forward_train(self, images, targets):
        """images [N, 3, H, W] normalised; targets: N float64 [G_i, 5] grasp rects.
        Returns the five named losses (loss.rs Losses)."""
        cfg = self.cfg
        n, _, img_h, img_w = images.shape
        dev = images.device
        features = self.backbone(images)
        obj, deltas, fh, fw = self._rpn(features)
        anchors = anchor_grid(fh, fw, cfg, device=dev)
        k = anchors.shape[0]
        rpn_idx, rpn_lab, rpn_pos, rpn_tgt = [], [], [], []
        roi_boxes, labels, hbox_t, rbox_t = [], [], [], []
        for i, gts in enumerate(targets):
            # Host on purpose: the bounding boxes are numpy (rotated.py); both moved to dev.
            gts_host = torch.as_tensor(gts, dtype=torch.float64, device="cpu").reshape(-1, 5)
            gt_boxes = torch.from_numpy(bounding_boxes(gts_host.numpy())).to(dev)
            gts = gts_host.to(dev)
            # rpn/targets.rs
            m = match(box_iou(gt_boxes, anchors), cfg.rpn_fg_iou_thresh, cfg.rpn_bg_iou_thresh, True)
            pos, neg = sample(m, cfg.rpn_batch_size_per_image, cfg.rpn_positive_fraction)
            rpn_idx += [pos + i * k, neg + i * k]
            rpn_lab += [torch.ones(len(pos), device=dev), torch.zeros(len(neg), device=dev)]
            rpn_pos.append(pos + i * k)
            rpn_tgt.append(self.rpn_coder.encode_single(gt_boxes[m[pos]], anchors[pos]))
            # roi_heads/targets.rs: proposals plus the ground-truth boxes themselves
            props = self._proposals(anchors, obj[i], deltas[i], (img_w, img_h), True)
            cand = torch.cat([props, gt_boxes])
            m = match(box_iou(gt_boxes, cand), cfg.roi_fg_iou_thresh, cfg.roi_bg_iou_thresh, False)
            pos, neg = sample(m, cfg.roi_batch_size_per_image, cfg.roi_positive_fraction)
            g = m[pos]
            roi_boxes.append(torch.cat([cand[pos], cand[neg]]).float())
            labels.append(torch.cat([torch.ones(len(pos), device=dev), torch.zeros(len(neg), device=dev)]).long())
            hbox_t.append(self.roi_coder.encode_single(gt_boxes[g], cand[pos]))
            rbox_t.append(encode_rotated(cand[pos], gts[g], cfg.rotated_weights))

        # L_RPN
        rpn_idx = torch.cat(rpn_idx)
        sampled = max(len(rpn_idx), 1)
        rpn_cls = F.binary_cross_entropy_with_logits(obj.reshape(-1)[rpn_idx], torch.cat(rpn_lab))
        rpn_pos = torch.cat(rpn_pos)
        if len(rpn_pos):
            diff = deltas.reshape(-1, 4)[rpn_pos] - torch.cat(rpn_tgt).float()
            rpn_reg = smooth_l1_sum(diff, cfg.rpn_smooth_l1_beta) * (cfg.lambda_rpn_reg / sampled)
        else:
            rpn_reg = obj.sum() * 0

        # L_GCD
        logits, hbox, rbox = self.roi_heads(features, roi_boxes)
        labels = torch.cat(labels)
        r = len(labels)
        cls = F.cross_entropy(logits, labels)
        fg = torch.where(labels == 1)[0]
        if len(fg):
            beta = cfg.roi_smooth_l1_beta
            h = hbox[fg] - torch.cat(hbox_t).float()
            hbox_loss = smooth_l1_sum(h, beta) * (cfg.lambda_hbox / r)
            pred, target = rbox[fg], torch.cat(rbox_t).float()
            theta = angle_residual(pred[:, 4], target[:, 4], cfg.rotated_weights[4])
            rsum = smooth_l1_sum(pred[:, :4] - target[:, :4], beta) + smooth_l1_sum(theta, beta)
            rbox_loss = rsum * (cfg.lambda_rbox / r)
        else:
            hbox_loss = rbox_loss = logits.sum() * 0
        return OrderedDict(rpn_cls=rpn_cls, rpn_reg=rpn_reg, cls=cls, hbox=hbox_loss, rbox=rbox_loss)

    @torch.no_grad()
    def forward_infer(self, image):
        """image [1, C, H, W] (images_to_tensor) -> list of (rect [5] float64, hbox [4], score), best first after
        inclined NMS (model.rs forward_infer); the first is the single-grasp answer."""
        cfg = self.cfg
        n, _, img_h, img_w = image.shape
        assert n == 1, "forward_infer takes one image"
        features = self.backbone(image)
        obj, deltas, fh, fw = self._rpn(features)
        anchors = anchor_grid(fh, fw, cfg, device=image.device)
        props = self._proposals(anchors, obj[0], deltas[0], (img_w, img_h), False)
        if len(props) == 0:
            return []
        logits, hbox, rbox = self.roi_heads(features, [props.float()])
        scores = F.softmax(logits, 1)[:, 1].double()
        keep = scores > cfg.score_thresh  # NaN fails too
        props, scores = props[keep], scores[keep]
        rects = decode_rotated(props, rbox[keep].double(), cfg.rotated_weights)
        finite = torch.isfinite(rects[:, :4]).all(1)
        props, scores, rects = props[finite], scores[finite], rects[finite]
        hb = clip_boxes_to_image(self.roi_coder.decode_single(hbox[keep][finite].double(), props), (img_h, img_w))
        # Inclined NMS is numpy (rotated.py): the candidates go to the host (no-op on the CPU).
        rects_np, scores_np, hb_np = rects.cpu().numpy(), scores.cpu().numpy(), hb.cpu().numpy()
        if cfg.inclined_nms:
            order = rotated_nms(rects_np, scores_np, cfg.nms_thresh, cfg.detections_per_img)
        else:
            order = list(np.argsort(-scores_np, kind="stable")[: cfg.detections_per_img])
        return [(rects_np[i], hb_np[i], float(scores_np[i])) for i in order]


# ---------------------------------------------------------------- weights from the Rust side


def _burn_key_to_torch(key):
    """Burn's module path -> this model's state-dict key (weights.rs maps the other way)."""
    key = key.replace(".downsample.conv.", ".downsample.0.").replace(".downsample.bn.", ".downsample.1.")
    if key.startswith("rpn_head.conv."):
        key = "rpn_head.conv.0.0." + key[len("rpn_head.conv.") :]
    return key


def load_burn_weights(model, path, chunk_rows=1024):
    """Loads the safetensors file `side_by_side --save-weights` writes (Burn's names; Linear
    weights stored [in, out], transposed here) into `model`, reading each tensor straight into
    its parameter or buffer (in row chunks for the transposed ones), so loading adds little to
    the peak RSS. Every key must match both ways, with equal shapes."""
    state = model.state_dict()
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        base = 8 + n
        header.pop("__metadata__", None)
        keys = {_burn_key_to_torch(k): k for k in header}
        missing = sorted(set(state) - set(keys))
        unexpected = sorted(set(keys) - set(state))
        if missing or unexpected:
            raise ValueError(f"{path}: missing {missing}, unexpected {unexpected}")
        with torch.no_grad():
            for tk, bk in keys.items():
                meta = header[bk]
                if meta["dtype"] != "F32":
                    raise ValueError(f"{path}: {bk} is {meta['dtype']}, not F32")
                dst = state[tk]
                shape = list(meta["shape"])
                transpose = dst.dim() == 2 and tk.startswith("roi_heads.")
                want = list(dst.shape[::-1]) if transpose else list(dst.shape)
                if shape != want:
                    raise ValueError(f"{path}: {bk} has shape {shape}, expected {want} for {tk}")
                start, end = meta["data_offsets"]
                f.seek(base + start)
                if not transpose:
                    buf = np.empty(dst.numel(), dtype="<f4")
                    f.readinto(memoryview(buf).cast("B"))
                    dst.copy_(torch.from_numpy(buf).view(dst.shape))
                    continue
                rows, cols = shape
                view = dst.t()  # [in, out], Burn's layout
                for r0 in range(0, rows, chunk_rows):
                    r1 = min(rows, r0 + chunk_rows)
                    buf = np.empty((r1 - r0) * cols, dtype="<f4")
                    f.readinto(memoryview(buf).cast("B"))
                    view[r0:r1].copy_(torch.from_numpy(buf).view(r1 - r0, cols))
    return len(keys)


# ---------------------------------------------------------------- `eval export` files

EXPORT_FORMAT = "r2grasp-torch/1"

# R2cnnConfig fields that are sequences: (element kind, fixed length or None).
_SEQUENCE_FIELDS = {
    "scales": ("float", None),
    "ratios": ("float", None),
    "pooled_sizes": ("pair", None),
    "rpn_weights": ("float", 4),
    "roi_weights": ("float", 4),
    "rotated_weights": ("float", 5),
}


def config_to_json(cfg):
    """R2cnnConfig -> the `model` metadata object (tuples as JSON lists)."""
    out = {}
    for f in fields(R2cnnConfig):
        v = getattr(cfg, f.name)
        if f.name == "pooled_sizes":
            v = [[int(h), int(w)] for h, w in v]
        elif f.name in _SEQUENCE_FIELDS:
            v = [float(x) for x in v]
        out[f.name] = v
    return out


def config_from_json(d, where="model"):
    """The `model` metadata object -> R2cnnConfig. Its keys must be exactly the dataclass's
    fields and each value of the field's type; anything else is a ValueError naming `where`
    and the key."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object, got {type(d).__name__}")
    names = [f.name for f in fields(R2cnnConfig)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)} (the peer's R2cnnConfig has no such field)")
    if "input" not in d:  # written before depth networks were exported: colour
        d = {**d, "input": "rgb"}
    missing = [k for k in names if k not in d]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")

    def bad(k, what):
        return ValueError(f"{where}: `{k}` must be {what}, got {d[k]!r}")

    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)

    def is_num(v):
        return (isinstance(v, (int, float)) and not isinstance(v, bool)) and math.isfinite(v)

    kw = {}
    for f in fields(R2cnnConfig):
        k, v = f.name, d[f.name]
        if k in _SEQUENCE_FIELDS:
            kind, n = _SEQUENCE_FIELDS[k]
            if not isinstance(v, list) or (n is not None and len(v) != n) or not v:
                raise bad(k, f"a list of {n or 'one or more'} {'[h, w] pairs' if kind == 'pair' else 'numbers'}")
            if kind == "pair":
                if not all(isinstance(p, list) and len(p) == 2 and all(is_int(x) and x > 0 for x in p) for p in v):
                    raise bad(k, "a list of [h, w] pairs of positive integers")
                kw[k] = tuple((int(h), int(w)) for h, w in v)
            else:
                if not all(is_num(x) for x in v):
                    raise bad(k, "a list of finite numbers")
                kw[k] = tuple(float(x) for x in v)
        elif f.type is bool or f.type == "bool":
            if not isinstance(v, bool):
                raise bad(k, "true or false")
            kw[k] = v
        elif f.type is int or f.type == "int":
            if not is_int(v) or v < 0:
                raise bad(k, "a non-negative integer")
            kw[k] = v
        elif f.type is float or f.type == "float":
            if not is_num(v):
                raise bad(k, "a finite number")
            kw[k] = float(v)
        elif k == "backbone":
            if v not in BACKBONES:
                raise bad(k, f"one of {', '.join(BACKBONES)}")
            kw[k] = v
        elif k == "input":
            if v not in INPUTS:
                raise bad(k, f"one of {', '.join(INPUTS)}")
            kw[k] = v
        else:  # pragma: no cover - a new field needs a rule here
            raise ValueError(f"{where}: no reading rule for `{k}`")
    return R2cnnConfig(**kw)


def read_safetensors_header(path):
    """(header dict, offset of the data block, file size); ValueError naming the file for
    anything that is not a safetensors header."""
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) < 8:
            raise ValueError(f"{path}: not a safetensors file (shorter than 8 bytes)")
        n = struct.unpack("<Q", head)[0]
        if n > size - 8 or n > 100 * 2**20:
            raise ValueError(f"{path}: not a safetensors file (header length {n}, file size {size})")
        raw = f.read(n)
    try:
        header = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a safetensors file (header is not JSON: {e})") from None
    if not isinstance(header, dict):
        raise ValueError(f"{path}: not a safetensors file (header is not a JSON object)")
    return header, 8 + n, size


def _check_tensors(path, header, state, data_len, key_map=None, transposed=()):
    """Every state key in the file and no other, F32, the expected shape, data in range;
    one ValueError listing every problem. key_map: file key -> state key (default: same)."""
    keys = {(key_map(k) if key_map else k): k for k in header}
    missing = sorted(set(state) - set(keys))
    unexpected = sorted(keys[k] for k in set(keys) - set(state))
    wrong = []
    for sk in sorted(set(state) & set(keys)):
        fk = keys[sk]
        meta = header[fk]
        if not isinstance(meta, dict) or not {"dtype", "shape", "data_offsets"} <= set(meta):
            wrong.append(f"{fk}: not a tensor entry")
            continue
        want = list(state[sk].shape)
        if sk in transposed:
            want = want[::-1]
        if meta["dtype"] != "F32":
            wrong.append(f"{fk}: dtype {meta['dtype']}, expected F32")
        elif list(meta["shape"]) != want:
            wrong.append(f"{fk}: shape {list(meta['shape'])}, expected {want}")
        else:
            start, end = meta["data_offsets"]
            if not (0 <= start <= end <= data_len) or end - start != 4 * state[sk].numel():
                wrong.append(f"{fk}: data_offsets [{start}, {end}] do not hold {state[sk].numel()} F32 values")
    if missing or unexpected or wrong:
        parts = []
        for title, ks in (("missing", missing), ("unexpected", unexpected), ("wrong", wrong)):
            if ks:
                shown = ", ".join(ks[:30]) + (f" ... and {len(ks) - 30} more" if len(ks) > 30 else "")
                parts.append(f"{len(ks)} {title}: {shown}")
        raise ValueError(f"{path}: tensors do not fit the model: " + "; ".join(parts))
    return keys


def _read_tensor(f, base, meta, dst):
    start, _ = meta["data_offsets"]
    f.seek(base + start)
    buf = np.empty(dst.numel(), dtype="<f4")
    if f.readinto(memoryview(buf).cast("B")) != buf.nbytes:
        raise ValueError(f"{f.name}: truncated tensor data")
    dst.copy_(torch.from_numpy(buf).view(dst.shape))


def load_exported(path):
    """Reads a file written by `eval export` (README: "Exported models"): the config from its
    `model` metadata, the test transform from `transform`, every tensor by its state-dict key
    with strict key, dtype and shape checks. Returns (model in eval mode, R2cnnConfig,
    cornell_input.TestTransform); the whole metadata is kept as `model.export_metadata`."""
    from cornell_input import TestTransform

    header, base, size = read_safetensors_header(path)
    meta = header.pop("__metadata__", None)
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: no __metadata__: not written by `eval export`")
    fmt = meta.get("format")
    if fmt != EXPORT_FORMAT:
        raise ValueError(f"{path}: format {fmt!r}, expected {EXPORT_FORMAT!r} (written by {meta.get('writer', 'unknown')})")
    for k in ("model", "transform"):
        if not isinstance(meta.get(k), str):
            raise ValueError(f"{path}: __metadata__ has no `{k}`")
    try:
        model_json = json.loads(meta["model"])
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: `model` metadata is not JSON: {e}") from None
    ng = model_json.get("norm_groups") if isinstance(model_json, dict) else None
    if ng not in (0, None):
        raise ValueError(
            f"{path}: norm_groups = {ng!r}: group norm is not supported by the PyTorch peer "
            "(only norm_groups = 0, frozen batch norm)"
        )
    cfg = config_from_json(model_json, where=f"{path}: `model` metadata")
    transform = TestTransform.from_json(meta["transform"], where=f"{path}: `transform` metadata")
    try:
        model = R2cnn(cfg)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    state = model.state_dict()
    keys = _check_tensors(path, header, state, size - base)
    with open(path, "rb") as f, torch.no_grad():
        for sk, fk in keys.items():
            _read_tensor(f, base, header[fk], state[sk])
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    model.export_metadata = dict(meta)
    return model, cfg, transform


def save_exported(model, path, transform, writer="r2grasp pytorch-peer save_exported", config_toml="", extra=None):
    """Writes `model` in the `eval export` format (for tests and round trips; the real writer
    is the Rust side's): safetensors, F32 tensors named by the state dict, in state-dict
    order, header padded with spaces to a multiple of 8 bytes."""
    meta = {
        "format": EXPORT_FORMAT,
        "writer": writer,
        "model": json.dumps(config_to_json(model.cfg)),
        "transform": transform.to_json(),
        "config_toml": config_toml,
        **(extra or {}),
    }
    header = {"__metadata__": meta}
    blobs, offset = [], 0
    for k, v in model.state_dict().items():
        b = v.detach().to(torch.float32).contiguous().cpu().numpy().astype("<f4").tobytes()
        header[k] = {"dtype": "F32", "shape": list(v.shape), "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    raw = json.dumps(header, separators=(",", ":")).encode()
    raw += b" " * (-len(raw) % 8)
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(raw)))
        f.write(raw)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)
    return len(blobs)
