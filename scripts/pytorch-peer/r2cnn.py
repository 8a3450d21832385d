"""R2CNN for grasps in PyTorch/torchvision: the same architecture, configuration, targets,
losses and decoding as the Rust crate `r2cnn-model` (crates/r2cnn-model/src/), for side-by-side
benchmarks. Each piece names the Rust file it mirrors.

torchvision pieces used: resnet50 (conv1 .. layer3) with ops.misc.FrozenBatchNorm2d,
detection.rpn.RPNHead, detection._utils.BoxCoder and BalancedPositiveNegativeSampler,
ops.box_iou / nms / clip_boxes_to_image / roi_align. Written here: anchors (cell-centred, as
ours), the IoU matcher (ours), proposal selection, the RoI head, the losses, rotated box
coding and inclined NMS (rotated.py). Host-side box arithmetic is float64, as the Rust host
code; tensors entering the network are float32.
"""

import json
import math
import struct
from collections import OrderedDict
from dataclasses import dataclass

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


@dataclass
class R2cnnConfig:
    """Defaults = R2cnnConfig::new() in model.rs (the paper's)."""

    trainable_layers: int = 2  # backbone/mod.rs: layer2 + layer3 train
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
    def anchors_per_cell(self):
        return len(self.scales) * len(self.ratios)


def images_to_tensor(images):
    """uint8 [H, W, 3] arrays -> normalised float32 [N, 3, H, W] (input.rs; same f32 ops)."""
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255.0
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return ((x - mean) / std).contiguous()


# ---------------------------------------------------------------- backbone/mod.rs


def resnet_c4(trainable_layers=2):
    """torchvision ResNet-50 conv1 .. layer3 (stride 16, 1024 channels), FrozenBatchNorm2d
    everywhere. Convolutions get PyTorch's default init (kaiming-uniform, bound 1/sqrt(fan_in)),
    which is Burn's Conv2dConfig default and so what the Rust model starts from; torchvision's
    own ResNet init (kaiming-normal, fan-out) is replaced."""
    r = torchvision.models.resnet50(weights=None, norm_layer=FrozenBatchNorm2d)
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


def anchor_grid(height, width, cfg):
    """[H*W*A, 4] float64 anchors ordered (y, x, anchor); base anchors scale-major then ratio,
    side 16*s, w = side / sqrt(r), h = w * r; centred at ((x + 0.5) * stride, (y + 0.5) * stride).
    (torchvision's AnchorGenerator is not used: it centres on x * stride, rounds the base
    anchors and orders them ratio-major.)"""
    base = []
    for s in cfg.scales:
        side = 16.0 * s
        for r in cfg.ratios:
            w = side / math.sqrt(r)
            base.append((w, w * r))
    base = torch.tensor(base, dtype=torch.float64)  # [A, 2]
    st = float(cfg.stride)
    ys = (torch.arange(height, dtype=torch.float64) + 0.5) * st
    xs = (torch.arange(width, dtype=torch.float64) + 0.5) * st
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
        return torch.full((r,), -1, dtype=torch.int64)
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
        c = cfg.reduce_channels
        bins = sum(h * w for h, w in cfg.pooled_sizes)
        self.reduce = nn.Conv2d(in_channels, c, 1)  # Burn default init = PyTorch default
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
        x = self.pool(F.relu(self.reduce(features)), boxes)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.cls_score(x), self.hbox_pred(x), self.rbox_pred(x)


# ---------------------------------------------------------------- model.rs


class R2cnn(nn.Module):
    def __init__(self, cfg=None):
        super().__init__()
        self.cfg = cfg or R2cnnConfig()
        c4 = 1024
        self.backbone = resnet_c4(self.cfg.trainable_layers)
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
        features = self.backbone(images)
        obj, deltas, fh, fw = self._rpn(features)
        anchors = anchor_grid(fh, fw, cfg)
        k = anchors.shape[0]
        rpn_idx, rpn_lab, rpn_pos, rpn_tgt = [], [], [], []
        roi_boxes, labels, hbox_t, rbox_t = [], [], [], []
        for i, gts in enumerate(targets):
            gts = torch.as_tensor(gts, dtype=torch.float64).reshape(-1, 5)
            gt_boxes = torch.from_numpy(bounding_boxes(gts.numpy()))
            # rpn/targets.rs
            m = match(box_iou(gt_boxes, anchors), cfg.rpn_fg_iou_thresh, cfg.rpn_bg_iou_thresh, True)
            pos, neg = sample(m, cfg.rpn_batch_size_per_image, cfg.rpn_positive_fraction)
            rpn_idx += [pos + i * k, neg + i * k]
            rpn_lab += [torch.ones(len(pos)), torch.zeros(len(neg))]
            rpn_pos.append(pos + i * k)
            rpn_tgt.append(self.rpn_coder.encode_single(gt_boxes[m[pos]], anchors[pos]))
            # roi_heads/targets.rs: proposals plus the ground-truth boxes themselves
            props = self._proposals(anchors, obj[i], deltas[i], (img_w, img_h), True)
            cand = torch.cat([props, gt_boxes])
            m = match(box_iou(gt_boxes, cand), cfg.roi_fg_iou_thresh, cfg.roi_bg_iou_thresh, False)
            pos, neg = sample(m, cfg.roi_batch_size_per_image, cfg.roi_positive_fraction)
            g = m[pos]
            roi_boxes.append(torch.cat([cand[pos], cand[neg]]).float())
            labels.append(torch.cat([torch.ones(len(pos)), torch.zeros(len(neg))]).long())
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
        """image [1, 3, H, W] -> list of (rect [5] float64, hbox [4], score), best first after
        inclined NMS (model.rs forward_infer); the first is the single-grasp answer."""
        cfg = self.cfg
        n, _, img_h, img_w = image.shape
        assert n == 1, "forward_infer takes one image"
        features = self.backbone(image)
        obj, deltas, fh, fw = self._rpn(features)
        anchors = anchor_grid(fh, fw, cfg)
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
        rects_np, scores_np = rects.numpy(), scores.numpy()
        if cfg.inclined_nms:
            order = rotated_nms(rects_np, scores_np, cfg.nms_thresh, cfg.detections_per_img)
        else:
            order = list(np.argsort(-scores_np, kind="stable")[: cfg.detections_per_img])
        return [(rects_np[i], hb[i].numpy(), float(scores_np[i])) for i in order]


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
