//! Golden losses: a seeded tiny input (ResNet-18, 128x128, two grasps) pins the five loss
//! components. This file holds ONE test on purpose: `device.seed` seeds a per-device global
//! stream that parallel tests in the same binary would consume in a racy order.

use burn::prelude::*;
use burn::tensor::TensorData;
use grasp_geom::GraspRect;
use grasp_geom::rng::SplitMix64;
use r2cnn_model::roi_heads::RoiHeadsConfig;
use r2cnn_model::{R2cnnConfig, ResNetC4Config, ResNetDepth};

fn small_config() -> R2cnnConfig {
    R2cnnConfig::new()
        .with_backbone(ResNetC4Config::new().with_depth(ResNetDepth::R18))
        .with_roi_heads(
            RoiHeadsConfig::new()
                .with_reduce_channels(32)
                .with_hidden(64),
        )
}

fn grasps() -> Vec<GraspRect> {
    vec![
        GraspRect::from_degrees(60.0, 64.0, 50.0, 20.0, 30.0).unwrap(),
        GraspRect::from_degrees(80.0, 70.0, 40.0, 16.0, -60.0).unwrap(),
    ]
}

/// A deterministic 1x3x128x128 input: a smooth pattern, no RNG involved.
fn pattern_input(device: &Device) -> Tensor<4> {
    let mut v = Vec::with_capacity(3 * 128 * 128);
    for c in 0..3 {
        for y in 0..128 {
            for x in 0..128 {
                v.push(((x as f32 * 0.11 + c as f32).sin() * (y as f32 * 0.07).cos()) * 1.5);
            }
        }
    }
    Tensor::from_data(TensorData::new(v, [1, 3, 128, 128]), device)
}

#[test]
fn losses_of_a_seeded_tiny_input_are_pinned() {
    let device = Device::flex().autodiff();
    device.seed(11);
    let model = small_config().init(&device);
    let losses = model.forward_train(pattern_input(&device), &[grasps()], &mut SplitMix64::new(0));
    let got = losses.values();
    println!("{got:?}");
    // Every component is finite and positive for this input.
    for (name, v) in &got {
        assert!(v.is_finite() && *v > 0.0, "{name} = {v}");
    }
    // Classification losses start near ln 2 (RPN: zero-init bias, std-0.01 weights;
    // RoI head: std-0.01 class weights) — an independent check on the log losses.
    assert!((got[0].1 - 2f64.ln()).abs() < 0.05, "rpn_cls {}", got[0].1);
    assert!((got[2].1 - 2f64.ln()).abs() < 0.05, "cls {}", got[2].1);
    // Pinned: recorded from this implementation (flex backend, Burn 0.22.1, seed 11);
    // a change here means the model, the targets or the sampling changed.
    let pinned = [
        ("rpn_cls", 0.692_433_24),
        ("rpn_reg", 0.010_960_883),
        ("cls", 0.699_384_1),
        ("hbox", 0.074_570_72),
        ("rbox", 0.238_068_91),
    ];
    for ((name, v), (pname, p)) in got.iter().zip(pinned) {
        assert_eq!(*name, pname);
        assert!(
            (v - p).abs() <= 1e-4 * p.abs().max(1e-3),
            "{name}: {v} vs pinned {p}"
        );
    }
}
