//! The whole detector: backbone → RPN → multi-pooled RoI head, trained with
//! `L_RPN + L_GCD` and decoded with inclined NMS.

use burn::prelude::*;
use burn::tensor::activation::softmax;
use grasp_geom::rng::SplitMix64;
use grasp_geom::{AxisBox, GraspRect};

use crate::anchors::AnchorConfig;
use crate::backbone::{ResNetC4, ResNetC4Config};
use crate::box_coder::RotatedBoxCoder;
use crate::host::to_host;
use crate::loss::Losses;
pub use crate::roi_heads::Grasp;
use crate::roi_heads::{
    RoiBatchTargets, RoiHeads, RoiHeadsConfig, decode_detections, gcd_loss, roi_targets,
};
use crate::rpn::{RpnBatchTargets, RpnConfig, RpnHead, rpn_loss, rpn_targets, select_proposals};

/// Everything that defines the network; defaults are the paper's.
#[derive(Config, Debug, PartialEq)]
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

impl R2cnnConfig {
    /// [`R2cnnConfig::init`] with every weight drawn on the host CPU (flex, whose stream
    /// [`Device::seed`] on `Device::flex()` seeds) and then moved to `device`: a seeded
    /// network is the same on every backend, bit for bit. On flex nothing moves. With an
    /// autodiff `device` the parameters keep their trainable flags across the move.
    pub fn init_on_host(&self, device: &Device) -> R2cnn {
        let host = if device.is_autodiff() {
            Device::flex().autodiff()
        } else {
            Device::flex()
        };
        let model = self.init(&host);
        model.materialise();
        if *device == host {
            model
        } else {
            model.fork(device)
        }
    }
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
        let cfg = &self.config;
        let features = self.backbone.forward(images);
        let rpn = self.rpn_head.forward(features.clone());
        let anchors = cfg.anchors.grid(rpn.height, rpn.width);
        let k = anchors.len();
        let objectness = to_host(rpn.objectness.clone());
        let deltas = to_host(rpn.deltas.clone());
        let rotated = RotatedBoxCoder::default();

        // Image by image, the RPN's targets then the RoI head's (one RNG stream, in this
        // order), the proposals between them.
        let mut rpn_t = RpnBatchTargets::default();
        let mut roi_t = RoiBatchTargets::default();
        for (i, gts) in targets.iter().enumerate() {
            let gt_boxes: Vec<AxisBox> = gts.iter().map(GraspRect::bounding_box).collect();
            rpn_t.push(i, k, &rpn_targets(&anchors, &gt_boxes, &cfg.rpn, rng));
            let proposals: Vec<AxisBox> = select_proposals(
                &anchors,
                &objectness[i * k..(i + 1) * k],
                &deltas[i * k * 4..(i + 1) * k * 4],
                (img_w, img_h),
                &cfg.rpn,
                true,
            )
            .into_iter()
            .map(|(b, _)| b)
            .collect();
            roi_t.push(roi_targets(&proposals, gts, &cfg.roi_heads, &rotated, rng));
        }
        let (rpn_cls, rpn_reg) = rpn_loss(rpn, &rpn_t, &cfg.rpn, cfg.lambda_rpn_reg);
        let roi_samples = roi_t.samples();
        let out = self.roi_heads.forward(features, &roi_t.boxes);
        let gcd = gcd_loss(
            out,
            &roi_t,
            &cfg.roi_heads,
            (cfg.lambda_hbox, cfg.lambda_rbox),
            &rotated,
        );
        Losses {
            rpn_cls,
            rpn_reg,
            cls: gcd.cls,
            hbox: gcd.hbox,
            rbox: gcd.rbox,
            roi_samples,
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
        let objectness = to_host(rpn.objectness);
        let deltas = to_host(rpn.deltas);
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
        let scores = to_host(softmax(out.class_logits, 1));
        let hbox = to_host(out.hbox);
        let rbox = to_host(out.rbox);
        lap(&mut times.roi_heads);
        let grasps = decode_detections(
            &proposals,
            (&scores, &hbox, &rbox),
            (img_w, img_h),
            &cfg.roi_heads,
            cfg.inclined_nms,
        );
        lap(&mut times.decode_nms);
        (grasps, times)
    }
}
