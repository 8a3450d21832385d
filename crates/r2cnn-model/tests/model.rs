//! The whole detector: gradients reach exactly the trainable parameters, and a full
//! forward/backward pass runs on a 512x512 Cornell image. (The pinned losses live in
//! `golden_losses.rs`, alone in their binary: Burn's seeded initialiser is one global stream
//! per device, which tests running in parallel would share.)

mod common;

use burn::module::{ModuleVisitor, Param};
use burn::prelude::*;
use common::{grasps, pattern_input, small_config};
use cornell_data::augment::TestTransform;
use cornell_data::{GraspDataset, ImageId, OpenOptions};
use grasp_geom::GraspRect;
use grasp_geom::rng::SplitMix64;
use r2cnn_model::input::images_to_tensor;
use r2cnn_model::{R2cnn, R2cnnConfig};

/// Every float parameter's dotted path and the L1 norm of its gradient (None: no gradient).
struct GradNorms<'a> {
    grads: &'a burn::tensor::Gradients,
    path: Vec<String>,
    norms: Vec<(String, Option<f32>)>,
}

impl ModuleVisitor for GradNorms<'_> {
    fn enter_module(&mut self, name: &str, _container: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let norm = param
            .val()
            .grad(self.grads)
            .map(|g| g.abs().sum().into_scalar::<f32>());
        self.norms.push((self.path.join("."), norm));
    }
}

fn grad_norms(model: &R2cnn, grads: &burn::tensor::Gradients) -> Vec<(String, Option<f32>)> {
    let mut v = GradNorms {
        grads,
        path: Vec::new(),
        norms: Vec::new(),
    };
    model.visit(&mut v);
    v.norms
}

#[test]
fn gradients_reach_trainable_parameters_and_no_frozen_one() {
    let device = Device::flex().autodiff();
    device.seed(11);
    let model = small_config().init(&device);
    let losses = model.forward_train(pattern_input(&device), &[grasps()], &mut SplitMix64::new(0));
    let grads = losses.total().backward();
    let (mut trained, mut frozen) = (0, 0);
    for (path, norm) in grad_norms(&model, &grads) {
        // Frozen: the stem and layer1 (trainable_layers = 2) and every batch norm.
        let is_frozen = path.starts_with("backbone.conv1")
            || path.starts_with("backbone.bn1")
            || path.starts_with("backbone.layer1")
            || path.contains(".bn")
            || path.contains("downsample.bn");
        if is_frozen {
            assert_eq!(
                norm.unwrap_or(0.0),
                0.0,
                "frozen {path} received a gradient"
            );
            frozen += 1;
        } else {
            let norm = norm.unwrap_or_else(|| panic!("trainable {path} received no gradient"));
            assert!(
                norm > 0.0 && norm.is_finite(),
                "trainable {path} gradient norm {norm}"
            );
            trained += 1;
        }
    }
    // ResNet-18 C4: layer2 + layer3 convolutions (2 x (4 + 1)) = 10 conv weights train;
    // RPN 3 convs x (weight, bias) = 6; RoI head: reduce (2) + 5 linears x 2 = 12.
    assert_eq!(trained, 10 + 6 + 12, "trainable parameter count");
    assert!(frozen > 40, "{frozen} frozen tensors");
}

fn cornell_image() -> (image::RgbImage, Vec<GraspRect>) {
    let dir = test_support::cornell_sample_or(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/cornell-synth"),
    );
    let ds = GraspDataset::open(&dir, &OpenOptions::default()).unwrap();
    let s = ds.get(ImageId(100)).unwrap();
    let out = TestTransform::default()
        .apply(&s.load_image().unwrap(), &s.positives, &s.negatives)
        .unwrap();
    (out.image, out.positives)
}

#[test]
fn full_forward_backward_and_inference_on_a_512_cornell_image() {
    let (img, gts) = cornell_image();
    assert_eq!(img.dimensions(), (512, 512));
    let device = Device::flex().autodiff();
    device.seed(5);
    let model = R2cnnConfig::new().init(&device); // ResNet-50, the paper's configuration
    let x = images_to_tensor(&[&img], &device);
    let losses = model.forward_train(x.clone(), &[gts], &mut SplitMix64::new(1));
    for (name, v) in losses.values() {
        assert!(v.is_finite() && v >= 0.0, "{name} = {v}");
    }
    let grads = losses.total().backward();
    let g = model
        .roi_heads
        .rbox_pred
        .weight
        .val()
        .grad(&grads)
        .expect("rbox head gradient");
    assert!(g.abs().sum().into_scalar::<f32>() > 0.0);

    let eval = model.valid();
    let dets = eval.forward_infer(images_to_tensor(&[&img], &Device::flex()));
    // A seeded random head scores its proposals near 0.5, above the 0.05 threshold: the
    // checks below see grasps (they would hold on an empty list).
    assert!(
        !dets.is_empty() && dets.len() <= 100,
        "{} detections",
        dets.len()
    );
    for w in dets.windows(2) {
        assert!(w[0].score >= w[1].score);
    }
    for d in &dets {
        assert!(d.score > 0.05 && d.score <= 1.0 && d.rect.w.is_finite() && d.rect.cx.is_finite());
    }
}

#[test]
fn inclined_nms_switch() {
    let device = Device::flex();
    let keep_all = |nms: bool| {
        let mut cfg = small_config().with_inclined_nms(nms);
        cfg.roi_heads.score_thresh = 0.0;
        cfg
    };
    device.seed(3);
    let with_nms = keep_all(true).init(&device);
    // Same weights, NMS off: only the flag differs.
    let mut without = with_nms.clone();
    without.config.inclined_nms = false;
    let a = with_nms.forward_infer(pattern_input(&device));
    let b = without.forward_infer(pattern_input(&device));
    assert!(
        !b.is_empty() && a.len() <= b.len(),
        "{} with NMS, {} without",
        a.len(),
        b.len()
    );
    // Without NMS the output is the sorted top-100; with it, no two kept grasps overlap above
    // the threshold, and the best grasp is the same.
    assert!(b.len() <= 100);
    for w in b.windows(2) {
        assert!(w[0].score >= w[1].score);
    }
    assert_eq!(a[0].rect, b[0].rect);
    let t = with_nms.config.roi_heads.nms_thresh;
    for (i, x) in a.iter().enumerate() {
        for y in &a[i + 1..] {
            assert!(grasp_geom::rotated_iou(&x.rect, &y.rect) <= t);
        }
    }
}
