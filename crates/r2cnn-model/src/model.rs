//! The whole detector: backbone → RPN → multi-pooled RoI head, trained with
//! `L_RPN + L_GCD` and decoded with inclined NMS.

use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::softmax;
use grasp_geom::rng::SplitMix64;
use grasp_geom::{AxisBox, GraspRect, ScoredGrasp, rotated_nms};

use crate::anchors::AnchorConfig;
use crate::backbone::{ResNetC4, ResNetC4Config};
use crate::box_coder::{AxisBoxCoder, RotatedBoxCoder};
use crate::loss::{
    Losses, angle_residual, binary_cross_entropy_with_logits, cross_entropy_one_hot, smooth_l1,
};
use crate::roi_heads::{RoiHeads, RoiHeadsConfig, roi_targets};
use crate::rpn::{RpnConfig, RpnHead, rpn_targets, select_proposals};

/// Everything that defines the network; defaults are the paper's.
#[derive(Config, Debug)]
pub struct R2cnnConfig {
    /// Backbone (ResNet-50 C4, stem + layer1 frozen).
    #[config(default = "ResNetC4Config::new()")]
    pub backbone: ResNetC4Config,
    /// Anchors: scales (4, 8, 16, 32), ratios (0.5, 1, 2).
    #[config(default = "AnchorConfig::new()")]
    pub anchors: AnchorConfig,
    /// RPN settings.
    #[config(default = "RpnConfig::new()")]
    pub rpn: RpnConfig,
    /// RoI-head settings.
    #[config(default = "RoiHeadsConfig::new()")]
    pub roi_heads: RoiHeadsConfig,
    /// λ1: weight of the RPN box loss.
    #[config(default = 1.0)]
    pub lambda_rpn_reg: f64,
    /// λ2: weight of the axis-aligned box loss.
    #[config(default = 1.0)]
    pub lambda_hbox: f64,
    /// λ3: weight of the inclined box loss.
    #[config(default = 1.0)]
    pub lambda_rbox: f64,
    /// Inclined NMS on the final rectangles (the paper's; off for the Table 1 ablation).
    #[config(default = true)]
    pub inclined_nms: bool,
}

/// One detected grasp, in the pixels of the network input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// The inclined grasp rectangle.
    pub rect: GraspRect,
    /// The axis-aligned box the head regressed alongside.
    pub hbox: AxisBox,
    /// Grasp probability.
    pub score: f64,
}

/// Wall time of each inference stage, seconds ([`R2cnn::forward_infer_timed`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    /// ResNet C4.
    pub backbone: f64,
    /// RPN head, its outputs read back to the host.
    pub rpn_head: f64,
    /// Proposal selection on the host (decode, clip, top-n, NMS).
    pub proposals: f64,
    /// RoIAlign at the three pooled sizes and the fully connected head, read back.
    pub roi_heads: f64,
    /// Decoding the grasps and inclined NMS.
    pub decode_nms: f64,
}

/// R2CNN for grasps.
#[derive(Module, Debug)]
pub struct R2cnn {
    /// ResNet C4.
    pub backbone: ResNetC4,
    /// RPN head.
    pub rpn_head: RpnHead,
    /// Triple-task RoI head.
    pub roi_heads: RoiHeads,
    /// The configuration (not a parameter, not saved with the weights).
    #[module(skip)]
    pub config: R2cnnConfig,
}

impl R2cnnConfig {
    /// Builds the network with random weights (load ImageNet weights into `backbone` with
    /// [`crate::backbone::weights::load_torchvision`]).
    pub fn init(&self, device: &Device) -> R2cnn {
        let backbone = self.backbone.init(device);
        let c = self.backbone.depth.c4_channels();
        R2cnn {
            backbone,
            rpn_head: RpnHead::new(c, self.anchors.per_cell(), device),
            roi_heads: self.roi_heads.init(c, self.anchors.stride, device),
            config: self.clone(),
        }
    }
}

/// A float tensor's values on the host, row-major.
fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.detach()
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .expect("float data")
}

fn int_tensor(v: &[usize], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|&i| i as i64).collect::<Vec<_>>(), [v.len()]),
        device,
    )
}

fn float2(v: Vec<f32>, cols: usize, device: &Device) -> Tensor<2> {
    let rows = v.len() / cols;
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

impl R2cnn {
    /// Draws every parameter now, in module order. Burn initialises parameters lazily, at
    /// first use, from the device's (process-wide) RNG; materialising right after seeding
    /// makes the same seed give the same weights whatever runs later.
    pub fn materialise(&self) {
        struct Touch;
        impl burn::module::ModuleVisitor for Touch {
            fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
                let _ = param.val();
            }
        }
        self.visit(&mut Touch);
    }

    /// The training forward pass: the five named losses for a batch.
    ///
    /// `images` are normalised ([`crate::input::images_to_tensor`]); `targets[i]` are the
    /// positive grasp rectangles of image `i` in its pixels. Sampling of anchors and
    /// proposals draws from `rng`.
    ///
    /// # Shapes
    /// `images: [N, 3, H, W]`, `targets.len() == N`
    pub fn forward_train(
        &self,
        images: Tensor<4>,
        targets: &[Vec<GraspRect>],
        rng: &mut SplitMix64,
    ) -> Losses {
        let [n, _, img_h, img_w] = images.dims();
        assert_eq!(n, targets.len(), "one target list per image");
        let device = images.device();
        let cfg = &self.config;
        let features = self.backbone.forward(images);
        let rpn = self.rpn_head.forward(features.clone());
        let anchors = cfg.anchors.grid(rpn.height, rpn.width);
        let k = anchors.len();
        let obj = host(rpn.objectness.clone());
        let del = host(rpn.deltas.clone());
        let rotated = RotatedBoxCoder::default();

        let (mut rpn_idx, mut rpn_lab, mut rpn_pos, mut rpn_tgt) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut roi_boxes = Vec::with_capacity(n);
        let (mut labels, mut fg_rows, mut hbox_t, mut rbox_t) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, gts) in targets.iter().enumerate() {
            let gt_boxes: Vec<AxisBox> = gts.iter().map(GraspRect::bounding_box).collect();
            let t = rpn_targets(&anchors, &gt_boxes, &cfg.rpn, rng);
            rpn_idx.extend(t.indices.iter().map(|&a| i * k + a));
            rpn_lab.extend(t.labels.iter().copied());
            for (j, d) in t.regression {
                rpn_pos.push(i * k + t.indices[j]);
                rpn_tgt.extend(d.map(|v| v as f32));
            }
            let proposals: Vec<AxisBox> = select_proposals(
                &anchors,
                &obj[i * k..(i + 1) * k],
                &del[i * k * 4..(i + 1) * k * 4],
                (img_w, img_h),
                &cfg.rpn,
                true,
            )
            .into_iter()
            .map(|(b, _)| b)
            .collect();
            let rt = roi_targets(&proposals, gts, &cfg.roi_heads, &rotated, rng);
            let row0 = labels.len();
            for (j, &l) in rt.labels.iter().enumerate() {
                if l == 1 {
                    fg_rows.push(row0 + j);
                }
            }
            labels.extend(rt.labels.iter().copied());
            hbox_t.extend(rt.hbox.iter().flat_map(|d| d.map(|v| v as f32)));
            rbox_t.extend(rt.rbox.iter().flat_map(|d| d.map(|v| v as f32)));
            roi_boxes.push(rt.boxes);
        }

        // L_RPN: log loss over the sampled anchors, smooth-L1 over the positives.
        let sampled = rpn_idx.len().max(1) as f64;
        let logits = rpn
            .objectness
            .reshape([n * k])
            .select(0, int_tensor(&rpn_idx, &device));
        let lab = Tensor::<1>::from_data(TensorData::new(rpn_lab, [rpn_idx.len()]), &device);
        let rpn_cls = binary_cross_entropy_with_logits(logits, lab)
            .mean()
            .reshape([1]);
        let rpn_reg = if rpn_pos.is_empty() {
            Tensor::zeros([1], &device)
        } else {
            let pred = rpn
                .deltas
                .reshape([n * k, 4])
                .select(0, int_tensor(&rpn_pos, &device));
            let diff = pred - float2(rpn_tgt, 4, &device);
            smooth_l1(diff, cfg.rpn.smooth_l1_beta).sum().reshape([1])
                * (cfg.lambda_rpn_reg / sampled)
        };

        // L_GCD: grasp log loss over sampled proposals, box losses over the grasp ones.
        let out = self.roi_heads.forward(features, &roi_boxes);
        let r = labels.len();
        let one_hot: Vec<f32> = labels
            .iter()
            .flat_map(|&l| if l == 1 { [0.0, 1.0] } else { [1.0, 0.0] })
            .collect();
        let cls = cross_entropy_one_hot(out.class_logits, float2(one_hot, 2, &device))
            .mean()
            .reshape([1]);
        let (hbox, rbox) = if fg_rows.is_empty() {
            (Tensor::zeros([1], &device), Tensor::zeros([1], &device))
        } else {
            let rows = int_tensor(&fg_rows, &device);
            let beta = cfg.roi_heads.smooth_l1_beta;
            let h = out.hbox.select(0, rows.clone()) - float2(hbox_t, 4, &device);
            let hbox = smooth_l1(h, beta).sum().reshape([1]) * (cfg.lambda_hbox / r as f64);
            let pred = out.rbox.select(0, rows);
            let target = float2(rbox_t, 5, &device);
            let nf = fg_rows.len();
            let xywh = pred.clone().slice([0..nf, 0..4]) - target.clone().slice([0..nf, 0..4]);
            let theta = angle_residual(
                pred.slice([0..nf, 4..5]).reshape([nf]),
                target.slice([0..nf, 4..5]).reshape([nf]),
                rotated.weights[4],
            );
            let rsum = smooth_l1(xywh, beta).sum() + smooth_l1(theta, beta).sum();
            (hbox, rsum.reshape([1]) * (cfg.lambda_rbox / r as f64))
        };
        Losses {
            rpn_cls,
            rpn_reg,
            cls,
            hbox,
            rbox,
        }
    }

    /// Inference on one normalised image: grasps in the pixels of `image`, best first, after
    /// inclined NMS when [`R2cnnConfig::inclined_nms`] is on. The first is the single-grasp
    /// answer.
    ///
    /// # Shapes
    /// `image: [1, 3, H, W]`
    pub fn forward_infer(&self, image: Tensor<4>) -> Vec<Grasp> {
        self.forward_infer_timed(image).0
    }

    /// [`R2cnn::forward_infer`] with the wall time of each stage. The CPU backends run
    /// eagerly, so a stage's time ends when its last operation returns; on an asynchronous
    /// backend (GPU) a stage's work may be counted in the next one that reads data back.
    pub fn forward_infer_timed(&self, image: Tensor<4>) -> (Vec<Grasp>, StageTimes) {
        let [n, _, img_h, img_w] = image.dims();
        assert_eq!(n, 1, "forward_infer takes one image");
        let cfg = &self.config;
        let mut times = StageTimes::default();
        let mut clock = std::time::Instant::now();
        let mut lap = |slot: &mut f64| {
            *slot = clock.elapsed().as_secs_f64();
            clock = std::time::Instant::now();
        };
        let features = self.backbone.forward(image);
        lap(&mut times.backbone);
        let rpn = self.rpn_head.forward(features.clone());
        let objectness = host(rpn.objectness);
        let deltas = host(rpn.deltas);
        lap(&mut times.rpn_head);
        let anchors = cfg.anchors.grid(rpn.height, rpn.width);
        let proposals: Vec<AxisBox> = select_proposals(
            &anchors,
            &objectness,
            &deltas,
            (img_w, img_h),
            &cfg.rpn,
            false,
        )
        .into_iter()
        .map(|(b, _)| b)
        .collect();
        lap(&mut times.proposals);
        if proposals.is_empty() {
            return (Vec::new(), times);
        }
        let out = self
            .roi_heads
            .forward(features, std::slice::from_ref(&proposals));
        let scores = host(softmax(out.class_logits, 1));
        let hbox = host(out.hbox);
        let rbox = host(out.rbox);
        lap(&mut times.roi_heads);
        let rotated = RotatedBoxCoder::default();
        let mut grasps: Vec<Grasp> = Vec::new();
        for (i, p) in proposals.iter().enumerate() {
            let score = f64::from(scores[2 * i + 1]);
            if score.is_nan() || score <= cfg.roi_heads.score_thresh {
                continue;
            }
            let d5 = [0, 1, 2, 3, 4].map(|j| f64::from(rbox[5 * i + j]));
            let d4 = [0, 1, 2, 3].map(|j| f64::from(hbox[4 * i + j]));
            let rect = rotated.decode(p, d5);
            if rect.cx.is_finite()
                && rect.cy.is_finite()
                && rect.w.is_finite()
                && rect.h.is_finite()
            {
                grasps.push(Grasp {
                    rect,
                    hbox: AxisBoxCoder::ROI
                        .decode(p, d4)
                        .clipped(img_w as f64, img_h as f64),
                    score,
                });
            }
        }
        let limit = cfg.roi_heads.detections_per_img;
        let grasps = if cfg.inclined_nms {
            let scored: Vec<ScoredGrasp> = grasps
                .iter()
                .map(|g| ScoredGrasp {
                    rect: g.rect,
                    score: g.score,
                })
                .collect();
            rotated_nms(&scored, cfg.roi_heads.nms_thresh, Some(limit))
                .into_iter()
                .map(|i| grasps[i])
                .collect()
        } else {
            grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
            grasps.truncate(limit);
            grasps
        };
        lap(&mut times.decode_nms);
        (grasps, times)
    }
}
